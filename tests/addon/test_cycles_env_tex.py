"""Environment maps and image textures against Cycles (issue #3): the same images made in Blender,
rendered by Cycles and by RowCol's brute force through the add-on's export.

- the camera sees the environment: Blender's equirectangular convention, the Mapping node's
  rotation and the Background strength, pixel by pixel;
- a plane (and a box) under an HDRI with one bright spot: the importance-sampled directional
  lights give Cycles' direct light from the world;
- a plane with an image texture on its base colour, lit by a sun: UVs, bilinear and nearest
  lookups, REPEAT, and 8-bit sRGB and float images.

Tolerances follow ``test_cycles_units``: 3 σ of Cycles' own noise (two seeds) plus a model term
stated per case.
"""
import math

import numpy as np
import pytest

import addon_util as au
from test_cycles_units import compare, cycles_image, rowcol_image

pytestmark = pytest.mark.usefixtures("rowcol")

RES = (40, 30)


def make_image(name, rgb, float_buffer=True, colorspace=None, pack=False):
    """A Blender image (h, w) from an (h, w, 3) array whose row 0 is the bottom (Blender's order)."""
    import bpy
    h, w = rgb.shape[:2]
    im = bpy.data.images.new(name, w, h, alpha=False, float_buffer=float_buffer)
    if colorspace is not None:
        im.colorspace_settings.name = colorspace
    rgba = np.concatenate([np.asarray(rgb, np.float32), np.ones((h, w, 1), np.float32)], axis=2)
    im.pixels.foreach_set(rgba.ravel())
    im.update()
    if pack:
        im.pack()
    return im


def sky_pixels(h=32, w=64, spot=None):
    """Smooth, asymmetric in u and v (a mirrored or flipped lookup fails), optional bright spot
    (row, col, size, value)."""
    v = (np.arange(h) + 0.5) / h
    u = (np.arange(w) + 0.5) / w
    img = np.empty((h, w, 3), np.float32)
    img[..., 0] = 0.2 + 0.6 * v[:, None] + 0.15 * np.sin(2 * np.pi * u)[None]
    img[..., 1] = 0.3 + 0.4 * v[:, None] ** 2 + 0.1 * np.cos(2 * np.pi * u)[None]
    img[..., 2] = 0.4 + 0.3 * np.clip(np.sin(4 * np.pi * u), 0, 1)[None] * v[:, None]
    if spot is not None:
        r, c, size, value = spot
        img[r:r + size, c:c + size] = value
    return img


def environment_world(image, strength=1.0, rotation_z=None, scene=None):
    """World: [Texture Coordinate → Mapping (Z rotation) →] Environment Texture → Background."""
    import bpy
    scene = scene or bpy.context.scene
    world = au.set_world((0.0, 0.0, 0.0), strength, scene)
    tree = world.node_tree
    bg = next(n for n in tree.nodes if n.bl_idname == 'ShaderNodeBackground')
    env = tree.nodes.new('ShaderNodeTexEnvironment')
    env.image = image
    tree.links.new(env.outputs['Color'], bg.inputs['Color'])
    if rotation_z is not None:
        coords = tree.nodes.new('ShaderNodeTexCoord')
        mapping = tree.nodes.new('ShaderNodeMapping')
        mapping.inputs['Rotation'].default_value = (0.0, 0.0, math.radians(rotation_z))
        tree.links.new(coords.outputs['Generated'], mapping.inputs['Vector'])
        tree.links.new(mapping.outputs['Vector'], env.inputs['Vector'])
    return world


def pixel_error(r, c):
    return float(np.linalg.norm(r - c) / np.linalg.norm(c))


@pytest.mark.parametrize("camera", ["horizon", "zenith"])
def test_background_seen_by_the_camera_matches_cycles(tmp_path, camera):
    """The camera sees only the world: an HDR map rotated 30° about Z by a Mapping node, at
    strength 1.7. Cycles' only noise is the pixel filter's sub-pixel jitter (256 samples); RowCol
    filters with 8 × 8 importance-sampled sub-pixel points. A mirrored u, a flipped v or the
    rotation the wrong way is ≥ 20 % off; measured 0.02 % (horizon) and 0.05 % (zenith)."""
    scene = au.reset_scene(*RES)
    environment_world(make_image("Sky", sky_pixels()), strength=1.7, rotation_z=30.0)
    target = {"horizon": (1.0, 0.4, 0.25), "zenith": (0.3, 0.2, 1.0)}[camera]
    au.add_camera((0.0, 0.0, 0.0), target, angle=math.radians(100.0))
    c = cycles_image(scene, tmp_path, 1)
    r = rowcol_image(scene, pixel_samples=64)
    err = pixel_error(r, c)
    print(f"background rel L2 {err:.4f}")
    assert err < 0.01, err
    # the same scene through the export: the map, its rotation and strength
    ex = au.export_current(scene)
    s = ex.scene
    assert s.world_texture == 0 and len(s.textures) == 1 and not ex.warnings, ex.warnings
    np.testing.assert_allclose(s.world_strength, 1.7, rtol=1e-6)
    a = math.radians(30.0)
    np.testing.assert_allclose(s.world_rotation, [[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0],
                                                  [0, 0, 1]], atol=1e-6)


def test_plane_under_an_hdri_with_a_bright_spot_matches_cycles(tmp_path):
    """A grey floor with a box under a sky whose bright 3 × 3 texel spot (value 300, 40° up)
    gives most of the light and the box's shadow. Model term 2 %: the default 1024 environment
    lights estimate the sky's irradiance within ~0.5 % (mean ratio 1.004; 1.001 with 16384), and
    the box's silhouette aliases with 4 × 4 sub-pixel points (measured 1.1 % relative L2 with 4 × 4,
    2.5 % with 2 × 2, whatever the number of environment lights)."""
    scene = au.reset_scene(*RES)
    au.add_plane(40.0, material=au.diffuse_material("Floor", (0.5, 0.5, 0.5)))
    au.add_cube("Box", 0.8, material=au.diffuse_material("BoxMat", (0.6, 0.6, 0.6)), location=(0.3, 0.6, 0.4))
    au.add_camera((0.0, -3.0, 4.0), (0.0, 0.5, 0.0))
    environment_world(make_image("HDRI", sky_pixels(spot=(22, 40, 3, 300.0))))
    compare(scene, tmp_path, model=0.02, mean_model=0.01, pixel_samples=16)


def uv_plane(name, size, material, uv_scale=1.0):
    """A square plane at z = 0 with UVs (0, 0) … (uv_scale, uv_scale) over its corners."""
    ob = au.add_plane(size, name=name, material=material)
    layer = ob.data.uv_layers.new(name="UVMap")
    corners = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], np.float32) * uv_scale
    layer.uv.foreach_set('vector', corners[[lp.vertex_index for lp in ob.data.loops]].ravel())
    return ob


def textured_material(name, image, interpolation='Linear', mix=None):
    """Principled BSDF (no specular) whose Base Color is the image, or Mix(factor, colour, image)."""
    import bpy
    mat = bpy.data.materials.new(name)
    tree = mat.node_tree
    tree.nodes.clear()
    out = tree.nodes.new('ShaderNodeOutputMaterial')
    bsdf = tree.nodes.new('ShaderNodeBsdfPrincipled')
    bsdf.inputs['Specular IOR Level'].default_value = 0.0
    bsdf.inputs['Roughness'].default_value = 1.0
    tex = tree.nodes.new('ShaderNodeTexImage')
    tex.image = image
    tex.interpolation = interpolation
    if mix is None:
        tree.links.new(tex.outputs['Color'], bsdf.inputs['Base Color'])
    else:
        factor, color = mix
        m = tree.nodes.new('ShaderNodeMix')
        m.data_type = 'RGBA'
        ins = {s.identifier: s for s in m.inputs}
        ins['Factor_Float'].default_value = factor
        ins['A_Color'].default_value = (*color, 1.0)
        tree.links.new(tex.outputs['Color'], ins['B_Color'])
        tree.links.new(m.outputs[2], bsdf.inputs['Base Color'])
    tree.links.new(bsdf.outputs['BSDF'], out.inputs['Surface'])
    return mat


def texture_pixels(h=6, w=8):
    """A coloured gradient with a checker on top: neighbours differ strongly (bilinear and the
    sRGB-after-interpolation order show), rows differ from columns (a transposed UV fails)."""
    ii, jj = np.meshgrid(np.arange(h), np.arange(w), indexing="ij")
    img = np.empty((h, w, 3), np.float32)
    img[..., 0] = 0.1 + 0.8 * jj / (w - 1)
    img[..., 1] = 0.1 + 0.8 * ii / (h - 1)
    img[..., 2] = np.where((ii + jj) % 2 == 0, 0.9, 0.05)
    return img


@pytest.mark.parametrize("float_buffer,interpolation,uv_scale,mirror", [
    (False, 'Linear', 1.0, False), (True, 'Linear', 2.0, True), (False, 'Closest', 1.0, False),
    (True, 'Closest', 1.5, False)],
    ids=["byte_srgb_linear", "float_linear_repeat_mirrored", "byte_srgb_closest", "float_closest_repeat"])
def test_textured_plane_under_a_sun_matches_cycles(tmp_path, float_buffer, interpolation, uv_scale, mirror):
    """A 6 × 8 texel image on a plane seen from above, a sun at 30°. Cycles' noise is only the
    pixel filter's jitter over the texture; RowCol filters with 6 × 6 sub-pixel points. Model
    term 2 % (4 % with Closest, whose hard texel edges alias with 36 sub-pixel samples). Reading
    an sRGB byte image as linear (87 %), decoding it before interpolation (36 %), flipping v or
    swapping u and v (≥ 45 %) fails; measured 0.2–0.4 % (Linear) and 2 % (Closest). The mirrored
    case (object scale −1 in x) checks that UVs follow the corners the export swaps."""
    scene = au.reset_scene(*RES)
    image = make_image("Tex", texture_pixels(), float_buffer=float_buffer)
    assert image.colorspace_settings.name == ('Linear Rec.709' if float_buffer else 'sRGB')
    plane = uv_plane("Plane", 3.0, textured_material("Textured", image, interpolation), uv_scale)
    if mirror:
        plane.scale = (-1.0, 1.0, 1.0)
    au.add_camera((0.0, 0.0, 3.2), (0.0, 0.0, 0.0))
    sun = au.add_light('SUN', (0, 0, 3), 3.0)
    sun.rotation_euler = (math.radians(30), 0.0, math.radians(20))
    model = 0.02 if interpolation == 'Linear' else 0.04
    compare(scene, tmp_path, model=model, mean_model=0.01, pixel_samples=36)
    s = au.export_current(scene).scene
    assert s.uv is not None and len(s.textures) == 1 and bool(s.textures.srgb[0]) == (not float_buffer)
    assert bool(s.textures.closest[0]) == (interpolation == 'Closest')


def test_texture_through_a_mix_node_matches_cycles(tmp_path):
    """Base Color = Mix(0.6, orange, image): constant 0.4 · orange + 0.6 · texel."""
    scene = au.reset_scene(*RES)
    image = make_image("Tex", texture_pixels(), float_buffer=True)
    uv_plane("Plane", 3.0, textured_material("Mixed", image, mix=(0.6, (0.9, 0.5, 0.1))))
    au.add_camera((0.0, 0.0, 3.2), (0.0, 0.0, 0.0))
    au.add_light('SUN', (0, 0, 3), 3.0)
    compare(scene, tmp_path, model=0.02, mean_model=0.01, pixel_samples=36)
    s = au.export_current(scene).scene
    m = s.materials.names.index("Mixed")
    np.testing.assert_allclose(s.materials.albedo[m], 0.4 * np.float32([0.9, 0.5, 0.1]), rtol=1e-5)
    np.testing.assert_allclose(s.materials.albedo_texture_scale[m], 0.6, rtol=1e-6)


# -- export: what is read, what falls back (no Cycles render) -------------------------------------

def _world_with(node_type, **props):
    world = au.set_world((0.0, 0.0, 0.0), 2.0)
    world.color = (0.1, 0.2, 0.3)
    tree = world.node_tree
    bg = next(n for n in tree.nodes if n.bl_idname == 'ShaderNodeBackground')
    node = tree.nodes.new(node_type)
    for k, v in props.items():
        setattr(node, k, v)
    tree.links.new(node.outputs['Color'], bg.inputs['Color'])
    return world, node


def test_sky_texture_falls_back_to_a_uniform_colour_with_a_warning():
    au.reset_scene(8, 6)
    au.add_camera()
    _world_with('ShaderNodeTexSky')
    ex = au.export_current()
    assert ex.scene.world_texture == -1
    np.testing.assert_allclose(ex.scene.world_color, [0.2, 0.4, 0.6], rtol=1e-6)
    assert any("World 'World'" in w and "Sky Texture" in w for w in ex.warnings), ex.warnings


def test_environment_fallbacks_warn():
    au.reset_scene(8, 6)
    au.add_camera()
    world, env = _world_with('ShaderNodeTexEnvironment')  # no image: Cycles' magenta
    ex = au.export_current()
    np.testing.assert_allclose(ex.scene.world_color, [2, 0, 2])
    assert any("magenta" in w for w in ex.warnings), ex.warnings
    env.image = make_image("Sky", np.full((4, 8, 3), 0.5, np.float32))
    env.projection = 'MIRROR_BALL'
    ex = au.export_current()
    assert ex.scene.world_texture == -1
    np.testing.assert_allclose(ex.scene.world_color, 1.0, rtol=1e-5)  # the map's mean × strength 2
    assert any("mirror ball" in w for w in ex.warnings), ex.warnings
    env.projection = 'EQUIRECTANGULAR'
    env.interpolation = 'Cubic'
    tree = world.node_tree
    mapping = tree.nodes.new('ShaderNodeMapping')
    mapping.inputs['Scale'].default_value = (1.0, 2.0, 1.0)
    mapping.inputs['Rotation'].default_value = (0.0, 0.0, math.radians(90))
    tree.links.new(tree.nodes.new('ShaderNodeTexCoord').outputs['Generated'], mapping.inputs['Vector'])
    tree.links.new(mapping.outputs['Vector'], env.inputs['Vector'])
    ex = au.export_current()
    assert ex.scene.world_texture == 0
    np.testing.assert_allclose(ex.scene.world_rotation, [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-6)
    assert any("Cubic" in w for w in ex.warnings) and any("non-uniform" in w for w in ex.warnings), ex.warnings
    np.testing.assert_allclose(ex.scene.world_color, 1.0, rtol=1e-5)  # mean radiance for other code


def test_unsupported_texture_set_ups_fall_back_with_a_warning_naming_the_material():
    au.reset_scene(8, 6)
    au.add_camera()
    image = make_image("Tex", texture_pixels(), float_buffer=False)
    mat = textured_material("Boxy", image)
    tex = next(n for n in mat.node_tree.nodes if n.bl_idname == 'ShaderNodeTexImage')
    tex.projection = 'BOX'
    uv_plane("Plane", 2.0, mat)
    ex = au.export_current()
    m = ex.scene.materials.names.index("Boxy")
    assert ex.scene.materials.albedo_texture[m] == -1 and ex.scene.uv is None
    assert any("Material 'Boxy'" in w and "box image projection" in w for w in ex.warnings), ex.warnings
    # texture coordinates through a Mapping node: not evaluated, same fallback
    tex.projection = 'FLAT'
    tree = mat.node_tree
    mapping = tree.nodes.new('ShaderNodeMapping')
    tree.links.new(mapping.outputs['Vector'], tex.inputs['Vector'])
    ex = au.export_current()
    assert ex.scene.materials.albedo_texture[m] == -1
    assert any("Material 'Boxy'" in w and "Mapping" in w for w in ex.warnings), ex.warnings
    # a UV Map node naming a map the mesh lacks: the active render map, with a warning
    uvnode = tree.nodes.new('ShaderNodeUVMap')
    uvnode.uv_map = "Other"
    tree.links.new(uvnode.outputs['UV'], tex.inputs['Vector'])
    ex = au.export_current()
    assert ex.scene.materials.albedo_texture[m] == 0 and ex.scene.uv is not None
    assert any("no UV map 'Other'" in w for w in ex.warnings), ex.warnings
    np.testing.assert_allclose(ex.scene.uv.reshape(-1, 2).min(0), 0)
    np.testing.assert_allclose(ex.scene.uv.reshape(-1, 2).max(0), 1)


def test_missing_image_is_magenta_and_untextured_scenes_export_no_uvs():
    au.reset_scene(8, 6)
    au.add_camera()
    mat = textured_material("Missing", None)
    uv_plane("Plane", 2.0, mat)
    au.add_plane(1.0, name="Grey", material=au.diffuse_material("Grey"))
    ex = au.export_current()
    m = ex.scene.materials.names.index("Missing")
    np.testing.assert_allclose(ex.scene.materials.albedo[m], [1, 0, 1])
    assert ex.scene.uv is None and len(ex.scene.textures) == 0
    assert any("Material 'Missing'" in w and "magenta" in w for w in ex.warnings), ex.warnings


def test_environment_lights_property():
    import bpy
    props = bpy.context.scene.rowcol
    assert props.environment_lights == 1024
    rna = props.bl_rna.properties["environment_lights"]
    assert "cost" in rna.description and "noise" in rna.description
    props.environment_lights = 300
    s = props.to_render_settings()
    assert s.environment_lights == 300 and s.validate() == []
    props.environment_lights = 1024


def studio_world(name):
    """One of bpy's own studio-light worlds (``datafiles/studiolights/world/``), loaded as an image."""
    import os

    import bpy
    path = os.path.join(bpy.utils.system_resource('DATAFILES', path=os.path.join("studiolights", "world")), name)
    if not os.path.isfile(path):
        pytest.skip(f"this bpy has no studiolights/world/{name}")
    return bpy.data.images.load(path, check_existing=True)


@pytest.mark.parametrize("name", ["courtyard.exr", "sunset.exr"])
def test_a_real_hdri_matches_cycles_in_every_colour_channel(tmp_path, name):
    """A grey floor and a white box under a real captured sky from bpy's own files: the map's light
    is exact unshadowed per colour channel (one analytic emitter per channel) and its samples
    estimate the box's shadow. Each channel is held to 3σ of Cycles' noise (two seeds at 256 spp)
    plus a model term of 1 % in relative L2 (the box's silhouette aliasing with 16 sub-pixel points,
    about 1.1 % in the bright-spot case above, and the shadow's sampling noise with ~340 directions
    a channel) and 0.3 % in the mean (the unshadowed light is exact, the shadow's estimate
    unbiased). Measured, R/G/B: courtyard 1.58/1.42/1.60 % with Cycles' noise 1.37/1.21/1.36 %,
    means 0.9992/0.9998/1.0003; sunset 1.44/0.90/0.80 % (noise 0.96/0.59/0.55 %), means
    1.0003/0.9999/1.0000: RowCol's own share, √(e² − σ²), is 0.6–0.8 %."""
    scene = au.reset_scene(*RES)
    au.add_plane(40.0, material=au.diffuse_material("Floor", (0.5, 0.5, 0.5)))
    au.add_cube("Box", 0.8, material=au.diffuse_material("BoxMat", (0.8, 0.8, 0.8)), location=(0.3, 0.6, 0.4))
    au.add_camera((0.0, -3.0, 4.0), (0.0, 0.5, 0.0))
    environment_world(studio_world(name))
    c1, c2 = cycles_image(scene, tmp_path, 1), cycles_image(scene, tmp_path, 2)
    r = rowcol_image(scene, pixel_samples=16)
    for ch in range(3):
        au.assert_close_to_cycles(r[..., ch], c1[..., ch], c2[..., ch], model=0.01, mean_model=0.003)
