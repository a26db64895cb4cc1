"""A scene of many lights of every kind the light export reads, for the bulk-export tests and the
export benchmark (examples/bench/export.py): point, spot, sun and area lights (all four shapes)
with varied colour, energy, exposure, temperature, radius, soft falloff and Normalize; rotated,
scaled and mirrored transforms; light datablocks shared by several objects; lights instanced by
collection instances; hidden, excluded and viewport-disabled lights; zero, negative and non-finite
power; Cast Shadow off and a narrow spread (warnings); node trees that fold (Emission strength,
Blackbody, Mix Shader, a muted node, no link) and one that does not (a texture). Needs ``bpy``."""
from __future__ import annotations

import math

import numpy as np


def _tree(light):
    """The light's node tree (Blender 5.0 may have none until Use Nodes is set)."""
    if light.node_tree is None:
        light.use_nodes = True
    return light.node_tree


def _emission_node(light):
    tree = _tree(light)
    return tree, next(n for n in tree.nodes if n.bl_idname == 'ShaderNodeEmission')


def _special_trees(lights, rng):
    """Node trees other than the default Emission → Light Output on a few of ``lights``."""
    kinds = ["strength", "blackbody", "mix", "muted", "unlinked", "texture", "add"]
    for i, light in enumerate(lights):
        kind = kinds[i % len(kinds)]
        tree, em = _emission_node(light)
        out = next(n for n in tree.nodes if n.bl_idname == 'ShaderNodeOutputLight')
        if kind == "strength":
            em.inputs['Strength'].default_value = float(rng.uniform(0.5, 3.0))
            em.inputs['Color'].default_value = (*rng.uniform(0.2, 1.0, 3), 1.0)
        elif kind == "blackbody":
            bb = tree.nodes.new('ShaderNodeBlackbody')
            bb.inputs['Temperature'].default_value = float(rng.uniform(2000, 9000))
            tree.links.new(bb.outputs[0], em.inputs['Color'])
        elif kind == "mix":
            em2 = tree.nodes.new('ShaderNodeEmission')
            em2.inputs['Color'].default_value = (0.2, 0.4, 1.0, 1.0)
            mix = tree.nodes.new('ShaderNodeMixShader')
            mix.inputs['Fac'].default_value = 0.3
            tree.links.new(em.outputs[0], mix.inputs[1])
            tree.links.new(em2.outputs[0], mix.inputs[2])
            tree.links.new(mix.outputs[0], out.inputs['Surface'])
        elif kind == "muted":
            em.mute = True
        elif kind == "unlinked":
            for link in list(tree.links):
                tree.links.remove(link)
        elif kind == "texture":
            tex = tree.nodes.new('ShaderNodeTexNoise')
            tree.links.new(tex.outputs['Color'], em.inputs['Color'])
        elif kind == "add":
            em2 = tree.nodes.new('ShaderNodeEmission')
            em2.inputs['Strength'].default_value = 0.5
            add = tree.nodes.new('ShaderNodeAddShader')
            tree.links.new(em.outputs[0], add.inputs[0])
            tree.links.new(em2.outputs[0], add.inputs[1])
            tree.links.new(add.outputs[0], out.inputs['Surface'])


def build(n_lights: int = 400, seed: int = 1):
    """Add about ``n_lights`` light objects (plus instanced ones) and a floor to the current scene,
    with a camera; returns the number of light objects made."""
    import bpy

    rng = np.random.default_rng(seed)
    scene = bpy.context.scene
    root = scene.collection
    me = bpy.data.meshes.new("Floor")
    me.from_pydata([(-20, -20, 0), (20, -20, 0), (20, 20, 0), (-20, 20, 0)], [], [(0, 1, 2, 3)])
    root.objects.link(bpy.data.objects.new("Floor", me))
    cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    cam.location = (0, -30, 20)
    cam.rotation_euler = (math.radians(55), 0, 0)
    root.objects.link(cam)
    scene.camera = cam

    coll = bpy.data.collections.new("ManyLights")
    root.children.link(coll)
    made = 0
    kinds = rng.choice(['POINT', 'SPOT', 'SUN', 'AREA'], size=n_lights, p=[0.55, 0.3, 0.01, 0.14])
    shapes = ['SQUARE', 'RECTANGLE', 'DISK', 'ELLIPSE']
    shared = {}
    special = []
    for i, kind in enumerate(kinds):
        share = i % 17 == 5 and kind in shared  # a datablock another object uses too
        if share:
            light = shared[kind]
        else:
            light = bpy.data.lights.new(f"L{i:06d}", kind)
            light.color = tuple(rng.uniform(0.1, 1.0, 3))
            light.energy = float(rng.uniform(1, 500)) if kind != 'SUN' else float(rng.uniform(0.5, 5))
            if i % 11 == 3:
                light.exposure = float(rng.uniform(-2, 2))
            if i % 13 == 4:
                light.use_temperature = True
                light.temperature = float(rng.uniform(2500, 8000))
            if i % 7 == 2:
                light.normalize = False
            if kind in {'POINT', 'SPOT'}:
                light.shadow_soft_size = float(rng.choice([0.0, rng.uniform(0.01, 0.5)]))
                light.use_soft_falloff = bool(i % 3)
            if kind == 'SPOT':
                light.spot_size = float(rng.uniform(0.2, 2.5))
                light.spot_blend = float(rng.uniform(0, 1))
            if kind == 'SUN':
                light.angle = float(rng.uniform(0, 0.2))
            if kind == 'AREA':
                light.shape = shapes[i % 4]
                light.size = float(rng.uniform(0.1, 2))
                light.size_y = float(rng.uniform(0.1, 2))
            if i % 29 == 7 and kind != 'SUN':
                special.append(light)
            shared.setdefault(kind, light)
        ob = bpy.data.objects.new(f"O{i:06d}", light)
        ob.location = tuple(rng.uniform(-15, 15, 2)) + (float(rng.uniform(0.5, 6)),)
        ob.rotation_euler = tuple(rng.uniform(-math.pi, math.pi, 3))
        if kind == 'AREA' or i % 23 == 1:
            ob.scale = tuple(rng.uniform(0.3, 2.5, 3) * np.where(rng.random(3) < 0.1, -1, 1))
        if i % 97 == 13:
            ob.hide_render = True
        if i % 89 == 17:
            ob.hide_viewport = True
        coll.objects.link(ob)
        made += 1
    _special_trees(special, rng)

    # lights with warnings: Cast Shadow off (one datablock on two objects), narrow spread, bad power
    off = bpy.data.lights.new("NoShadow", 'POINT')
    off.use_shadow = False
    for j in range(2):
        ob = bpy.data.objects.new(f"NoShadow{j}", off)
        ob.location = (j, 0, 3)
        coll.objects.link(ob)
    narrow = bpy.data.lights.new("Narrow", 'AREA')
    narrow.spread = 0.5
    neg = bpy.data.lights.new("Negative", 'POINT')
    neg.energy = -10.0
    zero = bpy.data.lights.new("Zero", 'SPOT')
    zero.energy = 0.0
    black = bpy.data.lights.new("Black", 'SUN')
    black.color = (0, 0, 0)
    for light in (narrow, neg, zero, black):
        ob = bpy.data.objects.new("Ob" + light.name, light)
        ob.location = (0, 2, 3)
        coll.objects.link(ob)
    made += 6

    # an excluded collection: not rendered itself, instanced by empties (rotated, scaled, mirrored)
    src = bpy.data.collections.new("LightRig")
    root.children.link(src)
    for j, kind in enumerate(['POINT', 'SPOT', 'AREA', 'SUN']):
        light = bpy.data.lights.new(f"Rig{kind}", kind)
        light.energy = 20.0 + j
        ob = bpy.data.objects.new(f"Rig{kind}", light)
        ob.location = (0.5 * j, 0, 1)
        ob.rotation_euler = (0.3 * j, 0.2, 0.1)
        src.objects.link(ob)
    bpy.context.view_layer.layer_collection.children["LightRig"].exclude = True
    for k in range(max(n_lights // 20, 2)):
        e = bpy.data.objects.new(f"Rig{k}", None)
        e.instance_type = 'COLLECTION'
        e.instance_collection = src
        e.location = tuple(rng.uniform(-15, 15, 2)) + (2.0,)
        e.rotation_euler = (0.0, 0.0, float(rng.uniform(0, 2 * math.pi)))
        e.scale = (1.0, -1.0, 1.0) if k % 5 == 0 else (1.5, 1.5, 0.5)
        root.objects.link(e)
    bpy.context.view_layer.update()
    return made
