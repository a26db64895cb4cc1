"""Helpers for the add-on tests: load the repository as a package, build tiny scenes, render, read
EXRs (all parts of Blender's multi-part multilayer files)."""
from __future__ import annotations

import importlib.util
import math
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
PACKAGE = "rowcol"
SCENES = ROOT / "examples" / "scenes"


def blend_module():
    """examples/scenes/blend.py: the world and Cycles set-up the benchmarks use too."""
    if str(SCENES) not in sys.path:
        sys.path.insert(0, str(SCENES))
    import blend
    return blend


def load_package():
    """Import the repository root as the package ``rowcol`` (once) and return it."""
    pkg = sys.modules.get(PACKAGE)
    if pkg is not None and Path(getattr(pkg, "__file__", "") or "").resolve().parent == ROOT:
        return pkg
    spec = importlib.util.spec_from_file_location(PACKAGE, ROOT / "__init__.py",
                                                  submodule_search_locations=[str(ROOT)])
    pkg = importlib.util.module_from_spec(spec)
    sys.modules[PACKAGE] = pkg
    spec.loader.exec_module(pkg)
    return pkg


def is_registered() -> bool:
    pkg = load_package()
    return bool(pkg.addon.properties.RowColSettings.is_registered
                and pkg.addon.engine.RowColRenderEngine.is_registered)


def ensure_registered():
    if not is_registered():
        load_package().register()


def ensure_unregistered():
    if is_registered():
        load_package().unregister()


def reset_scene(width=32, height=24):
    """Factory-empty file with one scene set to ROWCOL at width × height, 100 %."""
    import bpy
    bpy.ops.wm.read_factory_settings(use_empty=True)
    ensure_registered()
    scene = bpy.context.scene
    scene.render.engine = 'ROWCOL'
    scene.render.resolution_x = width
    scene.render.resolution_y = height
    scene.render.resolution_percentage = 100
    return scene


# -- scene building ------------------------------------------------------------------------------

def link(obj, scene=None):
    import bpy
    (scene or bpy.context.scene).collection.objects.link(obj)
    return obj


def look_at(obj, target, up=(0.0, 0.0, 1.0)):
    """Point obj's −Z at target with +Y as close to ``up`` as possible."""
    from mathutils import Vector
    direction = Vector(target) - obj.location
    obj.rotation_euler = direction.to_track_quat('-Z', 'Y').to_euler()


def add_camera(location=(0.0, 0.0, 5.0), target=(0.0, 0.0, 0.0), name="Camera", scene=None, **data):
    import bpy
    cam_data = bpy.data.cameras.new(name)
    for k, v in data.items():
        setattr(cam_data, k, v)
    cam = link(bpy.data.objects.new(name, cam_data), scene)
    cam.location = location
    look_at(cam, target)
    (scene or bpy.context.scene).camera = cam
    return cam


def add_light(kind="POINT", location=(0.0, 0.0, 3.0), energy=100.0, name=None, target=None, **data):
    import bpy
    light = bpy.data.lights.new(name or kind.title(), kind)
    light.energy = energy
    for k, v in data.items():
        setattr(light, k, v)
    ob = link(bpy.data.objects.new(name or kind.title(), light))
    ob.location = location
    if target is not None:
        look_at(ob, target)
    return ob


def add_mesh(name, vertices, faces, material=None, location=(0.0, 0.0, 0.0)):
    import bpy
    me = bpy.data.meshes.new(name)
    me.from_pydata([tuple(v) for v in vertices], [], [tuple(f) for f in faces])
    me.update()
    if material is not None:
        me.materials.append(material)
    ob = link(bpy.data.objects.new(name, me))
    ob.location = location
    return ob


def add_plane(size=4.0, name="Plane", material=None, location=(0.0, 0.0, 0.0)):
    h = size / 2
    return add_mesh(name, [(-h, -h, 0), (h, -h, 0), (h, h, 0), (-h, h, 0)], [(0, 1, 2, 3)],
                    material, location)


def add_cube(name="Cube", size=2.0, material=None, location=(0.0, 0.0, 0.0)):
    h = size / 2
    v = [(x, y, z) for x in (-h, h) for y in (-h, h) for z in (-h, h)]
    faces = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    return add_mesh(name, v, faces, material, location)


def _node_tree(idblock):
    """The node tree of a new material or world (Blender 5 creates one; older files may not)."""
    if idblock.node_tree is None:
        idblock.use_nodes = True
    return idblock.node_tree


def diffuse_material(name, color=(0.8, 0.8, 0.8)):
    import bpy
    mat = bpy.data.materials.new(name)
    tree = _node_tree(mat)
    tree.nodes.clear()
    out = tree.nodes.new('ShaderNodeOutputMaterial')
    bsdf = tree.nodes.new('ShaderNodeBsdfDiffuse')
    bsdf.inputs['Color'].default_value = (*color, 1.0)
    tree.links.new(bsdf.outputs['BSDF'], out.inputs['Surface'])
    return mat


def emission_material(name, color=(1.0, 1.0, 1.0), strength=1.0):
    import bpy
    mat = bpy.data.materials.new(name)
    tree = _node_tree(mat)
    tree.nodes.clear()
    out = tree.nodes.new('ShaderNodeOutputMaterial')
    em = tree.nodes.new('ShaderNodeEmission')
    em.inputs['Color'].default_value = (*color, 1.0)
    em.inputs['Strength'].default_value = strength
    tree.links.new(em.outputs['Emission'], out.inputs['Surface'])
    return mat


def set_world(color=(0.0, 0.0, 0.0), strength=1.0, scene=None):
    """A world whose node tree is one Background node of colour × strength."""
    import bpy
    return blend_module().set_world_color(scene or bpy.context.scene, color, strength)


def lit_plane_scene(width=32, height=24, energy=200.0):
    """A grey plane under a point light, seen from above: the smallest scene with an image."""
    scene = reset_scene(width, height)
    add_plane(6.0, material=diffuse_material("Grey"))
    add_light('POINT', (0.5, 0.3, 2.0), energy, shadow_soft_size=0.0)
    add_camera((0.0, -2.0, 4.0), (0.0, 0.0, 0.0))
    set_world((0.0, 0.0, 0.0))
    return scene


# -- export and render ---------------------------------------------------------------------------

def export_current(scene=None):
    """Export the scene's current (viewport) evaluated depsgraph."""
    import bpy

    from rowcol.addon import export
    depsgraph = bpy.context.evaluated_depsgraph_get()
    return export.export_scene(depsgraph)


def set_exr_output(scene, path, multilayer=False):
    im = scene.render.image_settings
    if multilayer:
        if hasattr(im, "media_type"):
            im.media_type = 'MULTI_LAYER_IMAGE'
        im.file_format = 'OPEN_EXR_MULTILAYER'
    else:
        if hasattr(im, "media_type"):
            im.media_type = 'IMAGE'
        im.file_format = 'OPEN_EXR'
    im.color_depth = '32'
    im.color_mode = 'RGBA'
    scene.render.filepath = str(path)


def render_still(scene, path, multilayer=False):
    """F12-style render to an EXR at ``path``; returns the file's channels (see read_exr)."""
    import bpy
    set_exr_output(scene, path, multilayer)
    bpy.ops.render.render(write_still=True)
    return read_exr(path)


def read_exr(path) -> dict:
    """All channels of every part of an EXR as {name: (h, w) float32}, row 0 at the BOTTOM
    (Blender's order). Blender writes multilayer EXRs as multi-part files, one part per pass."""
    import OpenEXR
    out = {}
    with OpenEXR.File(str(path), separate_channels=True) as f:
        for part in f.parts:
            for name, ch in part.channels.items():
                out[name] = np.asarray(ch.pixels, np.float32)[::-1].copy()
    return out


def rgba(channels, prefix=""):
    """(h, w, 4) array of the R, G, B, A channels with an optional 'Layer.Pass.' prefix."""
    return np.stack([channels[prefix + c] for c in "RGBA"], axis=-1)


def matrix_np(m) -> np.ndarray:
    return np.array([list(row) for row in m], np.float64)


def radians(deg):
    return math.radians(deg)


# -- Cycles references ----------------------------------------------------------------------------

CORNELL_BOX = ROOT / "examples" / "data" / "cornell-box" / "CornellBox-Original.obj"


def import_cornell_box(width=32, height=32, hide_lamp=True):
    """A factory scene holding the imported Cornell box (one object per OBJ group), its customary
    camera (file (0, 1, 3.9) looking at (0, 1, 0), 39°) and a black world; the lamp quad hidden
    from the camera when hide_lamp (its light, not its silhouette)."""
    import bpy
    scene = reset_scene(width, height)
    bpy.ops.wm.obj_import(filepath=str(CORNELL_BOX), forward_axis='NEGATIVE_Z', up_axis='Y',
                          use_split_groups=True)
    lamp = [ob for ob in bpy.data.objects if ob.type == 'MESH' and "light" in ob.name.lower()]
    assert len(lamp) == 1, [ob.name for ob in bpy.data.objects]
    if hide_lamp:
        lamp[0].visible_camera = False
    add_camera((0.0, -3.9, 1.0), (0.0, 0.0, 1.0), angle=math.radians(39.0))
    set_world((0.0, 0.0, 0.0))
    return scene


def cycles_render(scene, path, samples, seed, diffuse_bounces=0, filter_width=1.5):
    """Render ``scene`` with Cycles on the CPU as the reference for RowCol: ``diffuse_bounces``
    diffuse bounces and no others (0 = direct light only), no denoising, adaptive sampling, light
    threshold or clamping, Blackman–Harris filter, Standard view, 2 threads. Returns (h, w, 3)
    float64 linear RGB (row 0 at the bottom)."""
    blend_module().configure_cycles(scene, samples, seed, diffuse_bounces, threads=2, filter_width=filter_width)
    return rgba(render_still(scene, path))[..., :3].astype(np.float64)


def cycles_pair(scene, tmp_path, name, samples, diffuse_bounces=0, filter_width=1.5):
    """Cycles' reference as two independent renders (seeds 1 and 2, ``cycles_render``'s settings),
    written to ``tmp_path``/``name``_1.exr and _2.exr: ((h, w, 3), (h, w, 3)) float64, whose mean is
    the reference and whose difference is its noise (``cycles_noise``)."""
    return tuple(cycles_render(scene, tmp_path / f"{name}_{seed}.exr", samples, seed, diffuse_bounces, filter_width)
                 for seed in (1, 2))


def cycles_noise(c1, c2) -> tuple[float, float]:
    """The noise of the mean c of two independent Cycles renders ``c1``, ``c2`` (h, w, 3):
    (σ_rel = ‖c1 − c2‖ / (2‖c‖), σ_mean of its mean brightness, relative)."""
    c = 0.5 * (c1 + c2)
    sigma = np.linalg.norm(c1 - c2) / (2 * np.linalg.norm(c))
    return sigma, abs(c1.mean() - c2.mean()) / (2 * c.mean()) + sigma / math.sqrt(c.size)


def rowcol_export_render(scene, **settings):
    """Export ``scene`` through the add-on (engine set to RowCol) and render it with ``core.render``:
    brute force unless ``settings`` (RenderSettings fields) say otherwise. Returns ((h, w, 3) float64
    linear RGB, row 0 at the bottom; the ExportResult)."""
    from rowcol.core.render import render
    from rowcol.core.settings import RenderSettings
    scene.render.engine = 'ROWCOL'
    ex = export_current(scene)
    out = render(ex.scene, RenderSettings(**{"solver": "BRUTE_FORCE", **settings}))
    return out.combined[..., :3].astype(np.float64), ex


def assert_close_to_cycles(r, c1, c2, model, mean_model=None, digits=4):
    """Assert RowCol's image ``r`` matches Cycles, whose two seeds ``c1``, ``c2`` (h, w, 3) give
    its noise: σ_rel = ‖c1 − c2‖ / (2‖c‖) of their mean c, σ_mean of the mean brightness. Passes
    when ‖r − c‖/‖c‖ ≤ 3σ_rel + model and |mean r / mean c − 1| ≤ 3σ_mean + mean_model (default
    model), ``model`` being what the case's approximations are stated to cost. Returns (rel L2,
    mean ratio)."""
    c = 0.5 * (c1 + c2)
    assert c.mean() > 1e-4, "Cycles rendered a black image: the test scene is wrong"
    assert r.shape == c.shape, (r.shape, c.shape)
    sigma, sigma_mean = cycles_noise(c1, c2)
    err = np.linalg.norm(r - c) / np.linalg.norm(c)
    ratio = r.mean() / c.mean()
    msg = (f"rel L2 {err:.{digits}f} (Cycles noise {sigma:.{digits}f}, model {model}), "
           f"mean ratio {ratio:.{digits}f}")
    print(msg)
    assert err <= 3 * sigma + model, msg
    assert abs(ratio - 1) <= 3 * sigma_mean + (model if mean_model is None else mean_model), msg
    return err, ratio
