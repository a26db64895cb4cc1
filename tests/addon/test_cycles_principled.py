"""RowCol's Principled BSDF against Cycles' (issue 10): a plane under a point light or a sun.

Each case is a 60 m plane with one Principled BSDF, a point light (1.5 m up) or a sun (35° from
the zenith), seen from above (view 0–25° from the normal) or at grazing angles (a camera 0.7 m
above the plane: 70–89° from the normal). Cycles renders it on the CPU with direct light only
(max_bounces = 0), no denoising, adaptive sampling or light threshold, and a 0.01 px pixel filter
(``blend.BENCH_FILTER_WIDTH``: every sample at the pixel centre, where RowCol's one gather point
per pixel is), twice with different seeds; RowCol renders it by brute force through the add-on's
export. The tolerance is

    ‖R − C‖ / ‖C‖  ≤  3 σ_rel + MODEL,   and   |mean R / mean C − 1| ≤ 3 σ_mean + MODEL_MEAN,

with σ_rel = ‖C₁ − C₂‖ / (2‖C‖) Cycles' own noise (a point light or a sun at the pixel centre is
nearly noise-free: σ_rel ≤ 0.06 %) and MODEL = 0.3 %, MODEL_MEAN = 0.2 % what remains between the
two models: our tables against Cycles' (both on Cycles' nodes with its interpolation; they agree
to < 10⁻³) and float32. Measured: ≤ 0.06 % relative L2 and ≤ 0.02 % on the mean in every case.

Before this model (Schlick's Fresnel, a separable Kulla–Conty multiple-scattering lobe and the
lobe's own albedo taken from the diffuse), the default material was right from above (+0.1 %) but
3.4 % too dark at grazing view (5.6 % L2: its specular −18 %, its diffuse +1.6 %), roughness 0.2
at grazing view −8 % (16 % L2), and rough metals up to +14 % (18 % L2).

Specular Tint and the coat go through the exporter (``addon/export/materials.py``) like every
other input: those cases check the values it exports, then the render.
"""
import math

import numpy as np
import pytest

import addon_util as au

pytestmark = pytest.mark.usefixtures("rowcol")

RES = 48
CYCLES_SAMPLES = 32
FILTER_WIDTH = 0.01
MODEL = 0.003
MODEL_MEAN = 0.002


def principled_material(name, base=(0.8, 0.8, 0.8), roughness=0.5, ior=1.5, metallic=0.0, level=0.5,
                        **inputs):
    """A Principled BSDF with Blender's defaults except for the given inputs (input name with
    spaces as underscores, e.g. coat_weight=1.0)."""
    import bpy
    mat = bpy.data.materials.new(name)
    if mat.node_tree is None:
        mat.use_nodes = True
    tree = mat.node_tree
    tree.nodes.clear()
    out = tree.nodes.new('ShaderNodeOutputMaterial')
    bsdf = tree.nodes.new('ShaderNodeBsdfPrincipled')
    values = {'Base Color': (*base, 1.0), 'Roughness': roughness, 'IOR': ior, 'Metallic': metallic,
              'Specular IOR Level': level}
    values.update({k.replace("_", " ").title().replace("Ior", "IOR"): v for k, v in inputs.items()})
    for key, value in values.items():
        bsdf.inputs[key].default_value = value
    tree.links.new(bsdf.outputs['BSDF'], out.inputs['Surface'])
    return mat


def plane_scene(light, view, **material):
    scene = au.reset_scene(RES, RES)
    au.add_plane(60.0, material=principled_material("Floor", **material))
    if view == "above":
        au.add_camera((0.0, -0.5, 4.0), (0.0, 0.0, 0.0))
    else:
        au.add_camera((0.0, -4.0, 0.7), (0.0, 0.0, 0.0))
    au.set_world((0.0, 0.0, 0.0))
    if light == "point":
        au.add_light('POINT', (0.0, 0.6, 1.5), 300.0, shadow_soft_size=0.0)
    else:
        ob = au.add_light('SUN', (0.0, 0.0, 3.0), 3.0)
        ob.rotation_euler = (math.radians(35), 0.0, math.radians(160))
        ob.data.angle = 0.0
    return scene


def rowcol_image(scene):
    return au.rowcol_export_render(scene, light_budget=64, pixel_samples=1)[0]


def compare(scene, tmp_path, model=MODEL, model_mean=MODEL_MEAN):
    c1, c2 = au.cycles_pair(scene, tmp_path, "c", CYCLES_SAMPLES, filter_width=FILTER_WIDTH)
    assert (0.5 * (c1 + c2)).mean() > 1e-3, "Cycles rendered a black image: the test scene is wrong"
    return au.assert_close_to_cycles(rowcol_image(scene), c1, c2, model, model_mean, digits=5)


@pytest.mark.parametrize("view", ["above", "grazing"])
@pytest.mark.parametrize("light", ["point", "sun"])
def test_default_material(tmp_path, light, view):
    """Blender's default material: base 0.8, roughness 0.5, IOR 1.5, Specular IOR Level 0.5."""
    scene = plane_scene(light, view)
    mats = au.export_current(scene).scene.materials
    i = mats.names.index("Floor")
    np.testing.assert_allclose([mats.roughness[i], mats.metallic[i], mats.specular_f0[i]], [0.5, 0, 0.04], rtol=1e-5)
    compare(scene, tmp_path)


@pytest.mark.parametrize("roughness", [0.2, 1.0])
@pytest.mark.parametrize("view", ["above", "grazing"])
def test_roughness(tmp_path, roughness, view):
    compare(plane_scene("point", view, roughness=roughness), tmp_path)


@pytest.mark.parametrize("ior", [1.33, 2.0])
def test_ior(tmp_path, ior):
    compare(plane_scene("point", "grazing", ior=ior), tmp_path)


def test_specular_ior_level(tmp_path):
    """Level 1 doubles F0 (0.08): Cycles then uses the IOR whose F0 that is, so does RowCol."""
    compare(plane_scene("sun", "grazing", level=1.0, roughness=0.35), tmp_path)


@pytest.mark.parametrize("roughness", [0.2, 0.5, 1.0])
@pytest.mark.parametrize("view", ["above", "grazing"])
def test_metal(tmp_path, roughness, view):
    """Metallic 1 with a gold base: F82-tint (white tint: Schlick) and multiscatter scaling."""
    compare(plane_scene("point", view, base=(0.9, 0.6, 0.3), roughness=roughness, metallic=1.0), tmp_path)


def test_half_metallic(tmp_path):
    """Metallic 0.5: a metal and a dielectric closure of half weight each."""
    compare(plane_scene("point", "grazing", base=(0.2, 0.5, 0.8), roughness=0.4, metallic=0.5), tmp_path)


def _exported(scene):
    """The floor's row of the exported materials (name → value)."""
    mats = au.export_current(scene).scene.materials
    i = mats.names.index("Floor")
    return {name: getattr(mats, name)[i] for name in ("specular_tint", "coat_weight", "coat_roughness", "coat_ior",
                                                       "coat_tint")}


@pytest.mark.parametrize("metallic", [0.0, 1.0])
def test_specular_tint(tmp_path, metallic):
    """Specular Tint: the dielectric's F0 (real Fresnel toward white) or the metal's F82 tint."""
    tint = (0.9, 0.4, 0.1)
    scene = plane_scene("point", "grazing", base=(0.3, 0.6, 0.9), roughness=0.3, metallic=metallic,
                        specular_tint=(*tint, 1.0), level=1.0)
    got = _exported(scene)
    np.testing.assert_allclose(got["specular_tint"], tint, rtol=1e-6)
    assert got["coat_weight"] == 0
    compare(scene, tmp_path)


@pytest.mark.parametrize("view", ["above", "grazing"])
def test_coat(tmp_path, view):
    """A tinted coat (weight 0.8, roughness 0.15, IOR 1.6) over the default material."""
    coat = dict(coat_weight=0.8, coat_roughness=0.15, coat_ior=1.6)
    tint = (0.9, 0.7, 0.4)
    scene = plane_scene("point", view, coat_tint=(*tint, 1.0), **coat)
    got = _exported(scene)
    np.testing.assert_allclose([got[k] for k in coat], list(coat.values()), rtol=1e-6)
    np.testing.assert_allclose(got["coat_tint"], tint, rtol=1e-6)
    np.testing.assert_array_equal(got["specular_tint"], 1)
    import bpy
    if bpy.app.version >= (5, 3, 0):
        compare(scene, tmp_path)
    else:
        # RowCol layers the coat as Cycles 5.3 does (the coat's tint and 1 − F̄ passed to the
        # layers below); Cycles 5.0 does it differently: measured on bpy 5.0.1, 0.37 % / 0.71 %
        # L2 and a mean +0.4 % / +1.7 % (above / grazing). The model term covers that difference.
        compare(scene, tmp_path, model=0.01, model_mean=0.02)
