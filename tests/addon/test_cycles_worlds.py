"""Worlds RowCol bakes with Blender, and light node trees, against Cycles (issue 10, Blender fidelity).

- a Sky Texture world of every sky type this Blender offers, lighting a grey floor and a box and
  seen by the camera above the horizon: the export bakes it with Cycles (``addon/bake.py``) into an
  equirectangular map that ``core.environment`` importance-samples;
- a procedural gradient world (Gradient Texture through a Mix), baked the same way;
- a point light whose Emission colour is a Blackbody node, and an area light whose Emission
  strength and colour come from Math and Mix nodes: folded to constants as Cycles evaluates them;
- the bake cache: hit on a second F12 (no child process), missed when a sky setting changes;
- what keeps its exact path (a constant Background, an Environment Texture with a Mapping), and
  the warnings for what RowCol does not evaluate (a textured light, a failed bake).

Tolerances follow ``test_cycles_units``: ‖R − C‖/‖C‖ ≤ 3 σ + model and |mean R/mean C − 1| ≤
3 σ_mean + mean model, σ the relative noise of Cycles' two-seed mean. The model terms are stated
per case; the baked map itself is within 0.1 % (irradiance, sun refined) and 0.2 % (texels, away
from the sun) of a bake with 4× the samples (``addon/bake.py``).
"""
import math
import os

import numpy as np
import pytest

import addon_util as au

pytestmark = pytest.mark.usefixtures("rowcol")

RES = (40, 30)
CYCLES_SAMPLES = 256


@pytest.fixture(autouse=True, scope="module")
def bake_cache(tmp_path_factory):
    """A private bake cache for this module (``ROWCOL_CACHE_DIR``)."""
    path = tmp_path_factory.mktemp("bake-cache")
    old = os.environ.get("ROWCOL_CACHE_DIR")
    os.environ["ROWCOL_CACHE_DIR"] = str(path)
    yield path
    if old is None:
        os.environ.pop("ROWCOL_CACHE_DIR", None)
    else:
        os.environ["ROWCOL_CACHE_DIR"] = old


def sky_types():
    """The sky types of this Blender's Sky Texture (Blender 5.0–5.3: single and multiple scattering
    (Nishita), Preetham, Hosek / Wilkie; whatever the running version lists)."""
    import bpy
    return [item.identifier for item in bpy.types.ShaderNodeTexSky.bl_rna.properties['sky_type'].enum_items]


def export_baked(scene):
    """The scene's export with worlds baked, as F12 exports it."""
    import bpy

    from rowcol.addon import export
    from rowcol.addon.bake import Baker
    scene.render.engine = 'ROWCOL'
    return export.export_scene(bpy.context.evaluated_depsgraph_get(), bake=Baker())


def rowcol_baked(scene, light_budget=256, pixel_samples=1, environment_lights=1024):
    """RowCol's brute force of the baked export: ((h, w, 3) float64, ExportResult)."""
    from rowcol.core.render import render
    from rowcol.core.settings import RenderSettings
    ex = export_baked(scene)
    out = render(ex.scene, RenderSettings(solver="BRUTE_FORCE", light_budget=light_budget,
                                          pixel_samples=pixel_samples, environment_lights=environment_lights))
    img = out.combined[..., :3].astype(np.float64)
    assert np.all(np.isfinite(img))
    return img, ex


def compare(scene, tmp_path, model, mean_model, **kw):
    """Cycles (two seeds) against RowCol's baked export; returns (rel L2, mean ratio, export)."""
    c1, c2 = au.cycles_pair(scene, tmp_path, "cycles", CYCLES_SAMPLES)
    r, ex = rowcol_baked(scene, **kw)
    return (*au.assert_close_to_cycles(r, c1, c2, model, mean_model), ex)


def background_node(world):
    return next(n for n in world.node_tree.nodes if n.bl_idname == 'ShaderNodeBackground')


def sky_world(sky_type, strength=1.0, **props):
    """World: Sky Texture (``sky_type``, its other settings Blender's defaults or ``props``) →
    Background × strength."""
    world = au.set_world((0.0, 0.0, 0.0), strength)
    world.color = (0.05, 0.05, 0.05)
    tree = world.node_tree
    sky = tree.nodes.new('ShaderNodeTexSky')
    sky.sky_type = sky_type
    for k, v in props.items():
        setattr(sky, k, v)
    tree.links.new(sky.outputs['Color'], background_node(world).inputs['Color'])
    return world, sky


def outdoor_scene():
    """A 40 m grey floor with a 0.8 m box, the camera 1.6 m up looking along +X a little down, the
    horizon and sky in the upper third of the frame (the default sun, toward +Y at 15°, is out of
    view but lights the floor and casts the box's shadow toward −Y)."""
    scene = au.reset_scene(*RES)
    au.add_plane(400.0, material=au.diffuse_material("Floor", (0.5, 0.5, 0.5)))
    au.add_cube("Box", 0.8, material=au.diffuse_material("BoxMat", (0.6, 0.6, 0.6)), location=(3.0, 0.3, 0.4))
    au.add_camera((0.0, 0.0, 1.6), (5.0, 0.0, 0.6), angle=math.radians(60.0))
    return scene


@pytest.mark.parametrize("sky_type", sky_types())
def test_sky_texture_world_matches_cycles(tmp_path, sky_type):
    """Every sky type lights the floor and the box and fills the top of the frame as in Cycles.
    Model term 3 % relative L2: nearly all of the error is the horizon (the floor's edge against
    the bright sky) and the box's silhouette aliasing with 6 × 6 sub-pixel points; 4096
    importance-sampled environment lights hold the floor's irradiance to ~0.3 % (1024: ±1.5 %
    between seeds, the sun and the sky sharing the lights); 1 % on the mean. Measured 1.8–2.6 %
    relative L2 and mean ratios 0.9987–1.0018. Before the bake the world was the viewport colour."""
    from rowcol.addon import bake
    scene = outdoor_scene()
    sky_world(sky_type)
    n = len(bake.HISTORY)
    err, ratio, ex = compare(scene, tmp_path, model=0.03, mean_model=0.01, pixel_samples=6, environment_lights=4096)
    assert ex.scene.world_texture >= 0 and not any("Sky" in w for w in ex.warnings), ex.warnings
    record = bake.HISTORY[n]
    print(f"{sky_type}: bake {record.seconds:.1f} s ({'cached' if record.cached else 'rendered'}, "
          f"{record.settings.width}×{record.settings.height}, {record.settings.samples} samples)")


def gradient_world(strength=1.5):
    """World: Texture Coordinate Generated → Gradient Texture (linear: bright toward +X) → the factor
    of a Mix between a warm ground and a blue sky → Background."""
    world = au.set_world((0.0, 0.0, 0.0), strength)
    tree = world.node_tree
    coords = tree.nodes.new('ShaderNodeTexCoord')
    gradient = tree.nodes.new('ShaderNodeTexGradient')
    gradient.gradient_type = 'LINEAR'
    mix = tree.nodes.new('ShaderNodeMix')
    mix.data_type = 'RGBA'
    ins = {s.identifier: s for s in mix.inputs}
    ins['A_Color'].default_value = (0.25, 0.15, 0.05, 1.0)
    ins['B_Color'].default_value = (0.3, 0.6, 1.2, 1.0)
    tree.links.new(coords.outputs['Generated'], gradient.inputs['Vector'])
    tree.links.new(gradient.outputs['Fac'], ins['Factor_Float'])
    tree.links.new(mix.outputs[2], background_node(world).inputs['Color'])
    return world


def test_gradient_world_matches_cycles(tmp_path):
    """A procedural gradient, lit floor and seen sky (before the bake: black, the Background's own
    colour). Model term 3 %, 1 % on the mean, as above: measured 2.7 % (98 % of the squared error
    in the two rows of the horizon), mean ratio 0.999."""
    scene = outdoor_scene()
    gradient_world()
    compare(scene, tmp_path, model=0.03, mean_model=0.01, pixel_samples=6, environment_lights=4096)


# -- light node trees ---------------------------------------------------------------------------------

def floor_scene():
    scene = au.reset_scene(*RES)
    au.add_plane(40.0, material=au.diffuse_material("Floor", (0.5, 0.5, 0.5)))
    au.add_camera((0.0, -1.5, 5.0), (0.0, 0.5, 0.0))
    au.set_world((0.0, 0.0, 0.0))
    return scene


def light_tree(ob):
    """The light's node tree (made with Use Nodes in Blender 5.0) and its Emission node."""
    light = ob.data
    if light.node_tree is None:
        light.use_nodes = True
    tree = light.node_tree
    return tree, next(n for n in tree.nodes if n.bl_idname == 'ShaderNodeEmission')


def test_blackbody_colour_is_cycles_own():
    """RowCol's Planck × CIE 1931 colour against Blender's Light.temperature_color (the fit Cycles'
    Blackbody node and light Temperature share): within 0.2 % (+ 0.002 absolute for components
    near 0) from 800 K to 20000 K, including both clamped ends."""
    import bpy

    from rowcol.addon.export.folding import blackbody_color
    light = bpy.data.lights.new("T", 'POINT')
    light.use_temperature = True
    for t in [800, 900, 1000, 1200, 1500, 1900, 2500, 2700, 3300, 4000, 5000, 6500, 8000, 10000, 12000, 20000]:
        light.temperature = t
        ref = np.float64(light.temperature_color[:3])
        np.testing.assert_allclose(blackbody_color(t), ref, rtol=2e-3, atol=2e-3, err_msg=f"{t} K")
    np.testing.assert_allclose(blackbody_color(300.0), blackbody_color(800.0))
    np.testing.assert_allclose(blackbody_color(1e6), blackbody_color(12000.0))
    bpy.data.lights.remove(light)


def test_blackbody_point_light_matches_cycles(tmp_path):
    """A 300 W point light whose Emission colour is a Blackbody node at 2700 K, (1.94, 0.80, 0.19).
    The earlier export ignored the node and lit with white: red 0.52×, green 1.24×, blue 5.2×
    Cycles'. Model term 1 % (the point light's own, test_cycles_units); measured 0.11 %."""
    from test_cycles_units import compare as compare_plain
    scene = floor_scene()
    ob = au.add_light('POINT', (0.5, 0.3, 1.5), 300.0, shadow_soft_size=0.0)
    tree, emission = light_tree(ob)
    bb = tree.nodes.new('ShaderNodeBlackbody')
    bb.inputs['Temperature'].default_value = 2700.0
    tree.links.new(bb.outputs['Color'], emission.inputs['Color'])
    compare_plain(scene, tmp_path, model=0.01)
    import bpy
    probe = bpy.data.lights.new("Probe", 'POINT')
    probe.use_temperature, probe.temperature = True, 2700.0
    ex = au.export_current(scene)
    assert not ex.warnings, ex.warnings
    np.testing.assert_allclose(ex.scene.point_lights.power[0], 300.0 * np.float64(probe.temperature_color[:3]),
                               rtol=2e-3)


def test_emission_strength_node_light_matches_cycles(tmp_path):
    """An area light whose Emission strength is Value 2 × Math (Multiply by 1.5) and whose colour is a
    Mix (0.25) of white and orange: 3 × (0.75 white + 0.25 orange); the earlier export gave 0.33–0.43
    of Cycles' per channel. Model term 2 % (the area light's samples); measured 0.21 %."""
    from test_cycles_units import compare as compare_plain
    scene = floor_scene()
    ob = au.add_light('AREA', (0.2, 0.4, 1.2), 50.0, size=0.8)
    tree, emission = light_tree(ob)
    value = tree.nodes.new('ShaderNodeValue')
    value.outputs[0].default_value = 2.0
    math_node = tree.nodes.new('ShaderNodeMath')
    math_node.operation = 'MULTIPLY'
    math_node.inputs[1].default_value = 1.5
    tree.links.new(value.outputs[0], math_node.inputs[0])
    tree.links.new(math_node.outputs[0], emission.inputs['Strength'])
    mix = tree.nodes.new('ShaderNodeMix')
    mix.data_type = 'RGBA'
    ins = {s.identifier: s for s in mix.inputs}
    ins['Factor_Float'].default_value = 0.25
    ins['A_Color'].default_value = (1.0, 1.0, 1.0, 1.0)
    ins['B_Color'].default_value = (1.0, 0.5, 0.1, 1.0)
    tree.links.new(mix.outputs[2], emission.inputs['Color'])
    compare_plain(scene, tmp_path, model=0.02)
    ex = au.export_current(scene)
    assert not ex.warnings, ex.warnings
    np.testing.assert_allclose(ex.scene.area_lights.power[0], 50.0 * 3.0 * np.float64([1.0, 0.875, 0.775]),
                               rtol=1e-6)


def test_textured_light_warns_naming_the_light():
    """A Noise Texture on a light's Emission colour: the socket's own colour, and a warning that
    names the light, the node and what RowCol did instead."""
    au.reset_scene(8, 6)
    au.add_camera()
    ob = au.add_light('POINT', (0, 0, 2), 100.0, name="Flicker")
    tree, emission = light_tree(ob)
    emission.inputs['Color'].default_value = (1.0, 0.5, 0.25, 1.0)
    noise = tree.nodes.new('ShaderNodeTexNoise')
    tree.links.new(noise.outputs['Color'], emission.inputs['Color'])
    ex = au.export_current()
    np.testing.assert_allclose(ex.scene.point_lights.power[0], [100.0, 50.0, 25.0], rtol=1e-6)
    assert any("Light 'Flicker'" in w and "Noise Texture" in w and "own value" in w for w in ex.warnings), \
        ex.warnings


def test_light_tree_shaders_fold_as_cycles():
    """Add Shader sums, Mix Shader blends, nothing connected is black (the light is not exported);
    a muted Math node passes its first input; Light Falloff's Quadratic output is the strength."""
    au.reset_scene(8, 6)
    au.add_camera()
    ob = au.add_light('POINT', (0, 0, 2), 10.0, name="Folded")
    tree, emission = light_tree(ob)
    out = next(n for n in tree.nodes if n.bl_idname == 'ShaderNodeOutputLight')
    add = tree.nodes.new('ShaderNodeAddShader')
    second = tree.nodes.new('ShaderNodeEmission')
    second.inputs['Strength'].default_value = 2.0
    falloff = tree.nodes.new('ShaderNodeLightFalloff')
    falloff.inputs['Strength'].default_value = 3.0
    muted = tree.nodes.new('ShaderNodeMath')
    muted.operation = 'MULTIPLY'
    muted.inputs[0].default_value = 4.0
    muted.inputs[1].default_value = 100.0
    muted.mute = True
    tree.links.new(muted.outputs[0], falloff.inputs['Strength'])
    tree.links.new(falloff.outputs['Quadratic'], emission.inputs['Strength'])
    tree.links.new(emission.outputs[0], add.inputs[0])
    tree.links.new(second.outputs[0], add.inputs[1])
    tree.links.new(add.outputs[0], out.inputs['Surface'])
    ex = au.export_current()
    np.testing.assert_allclose(ex.scene.point_lights.power[0], 10.0 * (4.0 + 2.0), rtol=1e-6)
    assert not ex.warnings, ex.warnings
    for link in list(out.inputs['Surface'].links):
        tree.links.remove(link)
    assert len(au.export_current().scene.point_lights) == 0


# -- the bake: cache, exact paths kept, failures ------------------------------------------------------

def f12(scene, tmp_path, name):
    """F12 through the engine with a tiny brute-force render; returns the engine's warnings."""
    scene.render.engine = 'ROWCOL'
    scene.rowcol.solver = 'BRUTE_FORCE'
    scene.rowcol.light_budget = 16
    scene.rowcol.environment_lights = 64
    au.render_still(scene, tmp_path / f"{name}.exr")


def test_bake_cache_is_hit_on_a_second_render_and_missed_when_the_sky_changes(tmp_path, keep_last_render):
    """Two F12 renders of the same Sky Texture world bake once (the second reads the cache, no child
    process); changing the sun's elevation is a new key and a new bake; the map follows the world."""
    from rowcol.addon import bake
    scene = au.reset_scene(16, 12)
    au.add_plane(10.0, material=au.diffuse_material("Floor"))
    au.add_camera((0.0, 0.0, 1.6), (5.0, 0.0, 0.6))
    world, sky = sky_world(sky_types()[0], sun_elevation=math.radians(40.0))
    n = len(bake.HISTORY)
    f12(scene, tmp_path, "first")
    first = keep_last_render["scene"]
    f12(scene, tmp_path, "second")
    records = bake.HISTORY[n:]
    assert [r.cached for r in records] == [False, True], records
    assert records[0].key == records[1].key
    assert records[1].seconds < records[0].seconds
    assert first.world_texture >= 0 and not any("Sky" in w for w in keep_last_render["warnings"])
    sky.sun_elevation = math.radians(20.0)
    f12(scene, tmp_path, "third")
    third = bake.HISTORY[-1]
    assert not third.cached and third.key != records[0].key
    a = first.textures.images[first.world_texture]
    b = keep_last_render["scene"].textures.images[keep_last_render["scene"].world_texture]
    assert a.shape == b.shape and not np.array_equal(a, b)
    print(f"bake {records[0].seconds:.1f} s, cached {records[1].seconds:.3f} s, rebake {third.seconds:.1f} s")


def test_exact_worlds_are_not_baked():
    """A constant Background (its colour folded through RGB and Math nodes) and an Environment
    Texture with a Mapping rotation keep their exact paths: no bake, no warning."""
    from rowcol.addon import bake

    from test_cycles_env_tex import environment_world, make_image, sky_pixels
    scene = au.reset_scene(8, 6)
    au.add_camera()
    world = au.set_world((0.0, 0.0, 0.0), 1.0)
    tree = world.node_tree
    rgb = tree.nodes.new('ShaderNodeRGB')
    rgb.outputs[0].default_value = (0.2, 0.4, 0.6, 1.0)
    half = tree.nodes.new('ShaderNodeMath')
    half.operation = 'DIVIDE'
    half.inputs[0].default_value = 3.0
    half.inputs[1].default_value = 2.0
    tree.links.new(rgb.outputs[0], background_node(world).inputs['Color'])
    tree.links.new(half.outputs[0], background_node(world).inputs['Strength'])
    n = len(bake.HISTORY)
    ex = export_baked(scene)
    assert len(bake.HISTORY) == n and not ex.warnings, ex.warnings
    np.testing.assert_allclose(ex.scene.world_color, [0.3, 0.6, 0.9], rtol=1e-6)
    assert ex.scene.world_texture == -1
    environment_world(make_image("Sky", sky_pixels()), strength=1.7, rotation_z=30.0)
    ex = export_baked(scene)
    assert len(bake.HISTORY) == n and not ex.warnings, ex.warnings
    assert ex.scene.world_texture == 0 and ex.scene.textures.images[0].shape == (32, 64, 3)


def test_a_failed_bake_falls_back_with_a_warning(monkeypatch):
    """When the child process fails, the world takes its old fallback (the viewport colour for a
    Sky Texture) and the warnings say both that the bake failed and what RowCol did instead."""
    import sys

    from rowcol.addon import bake
    monkeypatch.setattr(bake, "_command", lambda script, args: [sys.executable, "-c", "raise SystemExit(3)"])
    monkeypatch.setenv("ROWCOL_CACHE_DIR", os.path.join(os.environ["ROWCOL_CACHE_DIR"], "failing"))
    scene = au.reset_scene(8, 6)
    au.add_camera()
    sky_world(sky_types()[0], strength=2.0)
    ex = export_baked(scene)
    assert ex.scene.world_texture == -1
    np.testing.assert_allclose(ex.scene.world_color, 0.1, rtol=1e-6)
    assert any("baking the world with Blender failed" in w and "exit code 3" in w for w in ex.warnings), ex.warnings
    assert any("Sky Texture" in w and "viewport colour" in w for w in ex.warnings), ex.warnings


def test_light_path_world_is_baked_with_a_warning():
    """A world that mixes two Backgrounds by Light Path ▸ Is Camera Ray is baked as the camera sees
    it, with a warning that lighting uses the same map."""
    scene = au.reset_scene(8, 6)
    au.add_camera()
    world = au.set_world((0.0, 0.0, 0.0), 1.0)
    tree = world.node_tree
    out = next(n for n in tree.nodes if n.bl_idname == 'ShaderNodeOutputWorld')
    bg = background_node(world)
    bg.inputs['Color'].default_value = (1.0, 1.0, 1.0, 1.0)
    other = tree.nodes.new('ShaderNodeBackground')
    other.inputs['Color'].default_value = (0.0, 0.5, 0.0, 1.0)
    path = tree.nodes.new('ShaderNodeLightPath')
    mix = tree.nodes.new('ShaderNodeMixShader')
    tree.links.new(path.outputs['Is Camera Ray'], mix.inputs['Fac'])
    tree.links.new(bg.outputs[0], mix.inputs[1])
    tree.links.new(other.outputs[0], mix.inputs[2])
    tree.links.new(mix.outputs[0], out.inputs['Surface'])
    ex = export_baked(scene)
    assert ex.scene.world_texture >= 0
    np.testing.assert_allclose(ex.scene.world_color, [0.0, 0.5, 0.0], atol=1e-4)  # the camera's world
    assert any("Light Path" in w for w in ex.warnings), ex.warnings


def test_esc_during_a_bake_stops_the_child_and_cancels(monkeypatch):
    """Esc while the child process bakes: the child is killed, the render cancelled, nothing cached."""
    import sys
    import time

    from rowcol.addon import bake
    from rowcol.core.errors import RenderCancelled
    folder = os.path.join(os.environ["ROWCOL_CACHE_DIR"], "cancelled")
    monkeypatch.setenv("ROWCOL_CACHE_DIR", folder)
    monkeypatch.setattr(bake, "_command", lambda script, args: [sys.executable, "-c", "import time; time.sleep(60)"])
    au.reset_scene(8, 6)
    world, _ = sky_world(sky_types()[0])
    polls = []

    def cancelled():
        polls.append(1)
        return len(polls) > 3

    t = time.perf_counter()
    with pytest.raises(RenderCancelled):
        bake.Baker(cancelled=cancelled).world(world, "World 'World'", [])
    assert time.perf_counter() - t < 20
    assert not os.path.isdir(folder) or not os.listdir(folder)


@pytest.mark.parametrize("packed", [False, True], ids=["in_memory_image", "packed_image"])
def test_mirror_ball_environment_is_baked(packed):
    """An Environment Texture with the Mirror Ball projection (RowCol reads only equirectangular
    maps) is baked; the image reaches the child process whether it is packed or exists only in
    memory. A uniform 0.5 image at strength 2 bakes to 1.0 everywhere."""
    from test_cycles_env_tex import make_image
    scene = au.reset_scene(8, 6)
    au.add_camera()
    world = au.set_world((0.0, 0.0, 0.0), 2.0)
    tree = world.node_tree
    env = tree.nodes.new('ShaderNodeTexEnvironment')
    env.image = make_image("Ball", np.full((8, 8, 3), 0.5, np.float32), pack=packed)
    env.projection = 'MIRROR_BALL'
    tree.links.new(env.outputs['Color'], background_node(world).inputs['Color'])
    ex = export_baked(scene)
    assert ex.scene.world_texture >= 0 and not ex.warnings, ex.warnings
    texels = ex.scene.textures.images[ex.scene.world_texture]
    np.testing.assert_allclose(texels, 1.0, rtol=1e-3)
