"""Blender side of the example scenes: a core ``Scene`` written into a Blender file, and the Cycles
settings the benchmarks compare against. Needs the ``bpy`` module.

``write(core_scene, path)`` builds, in a factory-empty file, what the add-on's export reads back
as the same scene (``addon/export/`` is the inverse):

- one mesh object per material, flat shaded, with a Diffuse BSDF of the material's albedo;
- point and spot lights of the same power [W] (Blender colour × energy), radius and soft falloff;
- suns of the same strength [W/m²], direction and angle;
- the world: an Environment Texture with the scene's equirectangular map (a float image, so
  Blender reads it as linear) or a Background of the uniform colour;
- the camera (vertical sensor fit, the same vertical field of view) and the resolution.

Only what the benchmark scenes use is supported; anything else (glossy, coated, emissive, holdout
or textured materials, area lights, orthographic or thin-lens cameras, shadow catchers, per-object
visibility flags, a render border) raises ``NotImplementedError`` rather than writing a file that
renders differently. Specular Tint and Coat Tint are not written: they tint
only a glossy lobe or a coat, which are refused, so a Diffuse BSDF renders the same without them.

``configure_cycles`` sets Cycles up as the reference renderer: CPU, a fixed thread count, no
denoising, adaptive sampling, light threshold or clamping, the given diffuse bounces and no
others. ``render_still`` renders the file's scene (any engine) and returns the image.
"""
from __future__ import annotations

import os
import tempfile
import time

import bpy
import numpy as np

# Pixel filter of the benchmark files: (almost) the pixel centre, so that RowCol's one gather
# point per pixel and Cycles' converged image see the same thing and the comparison measures
# lighting, not anti-aliasing (Blender's minimum Blackman–Harris width is 0.01 px).
BENCH_FILTER_WIDTH = 0.01


def new_file():
    """Reset to a factory-empty file; returns its scene."""
    bpy.ops.wm.read_factory_settings(use_empty=True)
    return bpy.context.scene


def _check_supported(s) -> None:
    m = s.materials
    if np.any(m.metallic > 0) or np.any(m.specular_f0 > 0):
        raise NotImplementedError("blend.write: glossy materials are not written (Diffuse BSDF only)")
    if np.any(m.coat_weight > 0):
        raise NotImplementedError("blend.write: coated materials are not written (Diffuse BSDF only)")
    if np.any(np.asarray(m.emission) > 0):
        raise NotImplementedError("blend.write: emissive materials are not written")
    if len(s.area_lights):
        raise NotImplementedError("blend.write: area lights are not written")
    if s.camera.ortho:
        raise NotImplementedError("blend.write: orthographic cameras are not written")
    if s.camera.has_dof:
        raise NotImplementedError("blend.write: depth of field (a thin-lens camera) is not written")
    if np.any(m.holdout > 0):
        raise NotImplementedError("blend.write: holdout materials are not written")
    if np.any(m.albedo_texture >= 0) or np.any(m.emission_texture >= 0):
        raise NotImplementedError("blend.write: textured materials are not written")
    flags = (("shadow_catcher", True, "shadow catchers"), ("camera_visible", False, "objects hidden from the camera"),
             ("casts_shadow", False, "objects that cast no shadow"))
    for name, bad, what in flags:
        if np.any(np.asarray(getattr(s, name)) == bad):
            raise NotImplementedError(f"blend.write: {what} are not written (one mesh per material)")
    if s.border is not None:
        raise NotImplementedError("blend.write: a render border is not written")


def _mesh(name, vertices, triangles):
    """A flat-shaded mesh of (v, 3) float32 vertices and (t, 3) int triangles (foreach_set, so a
    few hundred thousand triangles take well under a second)."""
    me = bpy.data.meshes.new(name)
    nv, nt = len(vertices), len(triangles)
    me.vertices.add(nv)
    me.vertices.foreach_set("co", np.ascontiguousarray(vertices, np.float32).ravel())
    me.loops.add(3 * nt)
    me.loops.foreach_set("vertex_index", np.ascontiguousarray(triangles, np.int32).ravel())
    me.polygons.add(nt)
    me.polygons.foreach_set("loop_start", np.arange(0, 3 * nt, 3, dtype=np.int32))
    # flat, as core's triangles without corner normals (a mesh built this way is smooth by default)
    me.polygons.foreach_set("use_smooth", np.zeros(nt, bool))
    me.update(calc_edges=True)
    me.validate(verbose=False)
    return me


def _empty_node_tree(idblock):
    """The material's or world's node tree, created if needed (Blender 5 always has one), emptied."""
    if idblock.node_tree is None:
        idblock.use_nodes = True
    tree = idblock.node_tree
    tree.nodes.clear()
    return tree


def _diffuse_material(name, colour):
    mat = bpy.data.materials.new(name)
    tree = _empty_node_tree(mat)
    out = tree.nodes.new('ShaderNodeOutputMaterial')
    bsdf = tree.nodes.new('ShaderNodeBsdfDiffuse')
    bsdf.inputs['Color'].default_value = (*[float(c) for c in colour], 1.0)
    tree.links.new(bsdf.outputs[0], out.inputs['Surface'])
    mat.diffuse_color = (*[float(c) for c in colour], 1.0)
    return mat


def _aim(ob, direction):
    """Point the object's local −Z along ``direction`` (world)."""
    from mathutils import Vector
    ob.rotation_euler = Vector([float(x) for x in direction]).to_track_quat('-Z', 'Y').to_euler()


def _colour_energy(rgb):
    rgb = np.asarray(rgb, np.float64)
    e = float(rgb.max())
    return ((rgb / e).tolist() if e > 0 else [1.0, 1.0, 1.0]), e


def set_world_color(scene, rgb, strength=1.0, name="World"):
    """A Background of uniform radiance ``rgb`` × ``strength`` [W/(m²·sr)]; returns the world."""
    world = bpy.data.worlds.new(name)
    tree = _empty_node_tree(world)
    out = tree.nodes.new('ShaderNodeOutputWorld')
    bg = tree.nodes.new('ShaderNodeBackground')
    bg.inputs['Color'].default_value = (*[float(c) for c in rgb], 1.0)
    bg.inputs['Strength'].default_value = float(strength)
    tree.links.new(bg.outputs['Background'], out.inputs['Surface'])
    world.color = tuple(float(c) for c in rgb)
    scene.world = world
    return world


def set_world_texture(scene, image, strength=(1.0, 1.0, 1.0), name="World"):
    """An Environment Texture of the (h, w, 3) linear equirectangular ``image`` (row 0 at the
    bottom, packed into the file) times a grey ``strength``; returns the world."""
    h, w = image.shape[:2]
    im = bpy.data.images.new(name + " Sky", w, h, alpha=False, float_buffer=True)
    im.pixels.foreach_set(np.concatenate([image, np.ones((h, w, 1), np.float32)], 2).astype(np.float32).ravel())
    im.update()
    im.pack()
    world = bpy.data.worlds.new(name)
    tree = _empty_node_tree(world)
    out = tree.nodes.new('ShaderNodeOutputWorld')
    bg = tree.nodes.new('ShaderNodeBackground')
    env = tree.nodes.new('ShaderNodeTexEnvironment')
    env.image = im
    env.interpolation = 'Linear'
    s = np.asarray(strength, np.float64).reshape(-1)
    if not np.allclose(s, s[0]):
        raise NotImplementedError("blend.write: a coloured environment strength is not written")
    bg.inputs['Strength'].default_value = float(s[0])
    tree.links.new(env.outputs['Color'], bg.inputs['Color'])
    tree.links.new(bg.outputs[0], out.inputs['Surface'])
    scene.world = world
    return world


def _camera(scene, cam_core):
    from mathutils import Matrix
    vp = np.asarray(cam_core.viewplane, np.float64)
    if not (np.isclose(vp[0], -vp[1]) and np.isclose(vp[2], -vp[3])):
        raise NotImplementedError("blend.write: shifted cameras are not written")
    cam = bpy.data.cameras.new("Camera")
    cam.sensor_fit = 'VERTICAL'
    cam.angle_y = 2 * float(np.arctan(vp[3]))
    cam.clip_start, cam.clip_end = float(cam_core.clip_start), float(cam_core.clip_end)
    ob = bpy.data.objects.new("Camera", cam)
    ob.matrix_world = Matrix(np.asarray(cam_core.matrix, np.float64).tolist())
    scene.collection.objects.link(ob)
    scene.camera = ob
    return ob


def add_core_scene(scene, s) -> None:
    """Build core scene ``s`` into the bpy ``scene`` (see the module docstring)."""
    _check_supported(s)
    names = list(s.materials.names) or [f"material{k}" for k in range(len(s.materials.albedo))]
    for k, name in enumerate(names):
        sel = s.triangles[s.material_index == k]
        if not len(sel):
            continue
        used, inverse = np.unique(sel, return_inverse=True)
        me = _mesh(name, s.vertices[used], inverse.reshape(-1, 3))
        me.materials.append(_diffuse_material(name, s.materials.albedo[k]))
        scene.collection.objects.link(bpy.data.objects.new(name, me))

    p = s.point_lights
    if len(p):
        # one collection for the lights keeps the outliner usable with thousands of them
        coll = bpy.data.collections.new("Lights")
        scene.collection.children.link(coll)
        for i in range(len(p)):
            spot = float(p.spot_size[i]) < np.pi
            light = bpy.data.lights.new(f"Light.{i:06d}", 'SPOT' if spot else 'POINT')
            light.color, light.energy = _colour_energy(p.power[i])
            light.shadow_soft_size = float(p.radius[i])
            if hasattr(light, "use_soft_falloff"):
                light.use_soft_falloff = bool(p.soft_falloff[i])
            if spot:
                light.spot_size = float(p.spot_size[i])
                light.spot_blend = float(p.spot_blend[i])
            ob = bpy.data.objects.new(light.name, light)
            ob.location = [float(x) for x in p.position[i]]
            if spot:
                _aim(ob, p.direction[i])
            coll.objects.link(ob)
    for i in range(len(s.sun_lights)):
        sun = bpy.data.lights.new(f"Sun.{i:03d}", 'SUN')
        sun.color, sun.energy = _colour_energy(s.sun_lights.strength[i])
        sun.angle = float(s.sun_lights.angle[i])
        ob = bpy.data.objects.new(sun.name, sun)
        _aim(ob, s.sun_lights.direction[i])
        scene.collection.objects.link(ob)

    if s.world_texture >= 0:
        if not np.allclose(s.world_rotation, np.eye(3)):
            raise NotImplementedError("blend.write: rotated environment maps are not written")
        set_world_texture(scene, s.textures.images[s.world_texture], s.world_strength)
    else:
        set_world_color(scene, s.world_color)

    _camera(scene, s.camera)
    scene.render.resolution_x, scene.render.resolution_y = (int(x) for x in s.resolution)
    scene.render.resolution_percentage = 100
    scene.render.film_transparent = bool(s.film_transparent)
    scene.cycles.filter_width = float(s.filter_width)
    try:
        scene.render.engine = 'ROWCOL'
    except TypeError:  # the add-on is not registered: keep Blender's default engine
        pass


def write(s, path, filter_width: float | None = BENCH_FILTER_WIDTH) -> str:
    """Write core scene ``s`` as a new .blend at ``path`` (the pixel filter set to
    ``filter_width`` px unless None); returns the absolute path."""
    scene = new_file()
    if filter_width is not None:
        import dataclasses
        s = dataclasses.replace(s, filter_width=filter_width)
    add_core_scene(scene, s)
    path = os.path.abspath(path)
    os.makedirs(os.path.dirname(path), exist_ok=True)
    bpy.ops.wm.save_as_mainfile(filepath=path, compress=True)
    return path


def configure_cycles(scene, samples: int, seed: int = 1, diffuse_bounces: int = 0, threads: int = 2,
                     filter_width: float | None = None) -> None:
    """Cycles on the CPU as the reference for RowCol: ``diffuse_bounces`` diffuse bounces and no
    others (0 = direct light only), no denoising, adaptive sampling, light threshold or clamping,
    Blackman–Harris filter (``filter_width`` px, default: the file's), Standard view, ``threads``
    threads."""
    scene.render.engine = 'CYCLES'
    c = scene.cycles
    c.device = 'CPU'
    c.samples = samples
    c.seed = seed
    c.use_denoising = False
    c.use_adaptive_sampling = False
    c.light_sampling_threshold = 0.0
    c.sample_clamp_direct = c.sample_clamp_indirect = 0.0
    c.max_bounces = c.diffuse_bounces = diffuse_bounces
    c.glossy_bounces = c.transmission_bounces = c.volume_bounces = c.transparent_max_bounces = 0
    c.pixel_filter_type = 'BLACKMAN_HARRIS'
    if filter_width is not None:
        c.filter_width = filter_width
    scene.view_settings.view_transform = 'Standard'
    scene.render.threads_mode = 'FIXED'
    scene.render.threads = threads


def render_still(scene, path: str | None = None) -> tuple[np.ndarray, float]:
    """Render ``scene`` with its engine (F12 as ``blender -b`` does) into an EXR at ``path`` (a
    temporary file if None); returns (linear RGB (h, w, 3) float32, row 0 at the bottom;
    seconds of ``bpy.ops.render.render``, i.e. including the engine's scene export/sync)."""
    import OpenEXR
    im = scene.render.image_settings
    if hasattr(im, "media_type"):
        im.media_type = 'IMAGE'
    im.file_format = 'OPEN_EXR'
    im.color_depth = '32'
    im.color_mode = 'RGB'
    if path is None:
        path = os.path.join(tempfile.mkdtemp(prefix="rowcol-still-"), "still.exr")
    scene.render.filepath = path
    scene.render.use_file_extension = False
    t = time.perf_counter()
    result = bpy.ops.render.render(write_still=True, scene=scene.name)
    sec = time.perf_counter() - t
    if 'FINISHED' not in result or not os.path.exists(path):
        raise RuntimeError(f"rendering {scene.name!r} with {scene.render.engine} failed: {result}")
    with OpenEXR.File(path, separate_channels=True) as f:
        ch = f.parts[0].channels
        img = np.stack([np.asarray(ch[k].pixels, np.float32) for k in "RGB"], -1)[::-1].copy()
    return img, sec
