"""A glossy Principled plane 5 cm under an area light against Cycles (issue 11, core/ltc.py).

A 1 m square area light (300 W, hidden from the camera) hangs 5 cm over a 20 m plane of one
Principled BSDF, seen from 1.6 m away at 40–60° from the normal: the plane under the light
reflects it in the near field, where the mirror direction of most pixels points into the light.
Cycles renders it on the CPU with direct light only, no denoising, adaptive sampling or light
threshold, and a 0.01 px pixel filter (every sample at the pixel centre, where RowCol's one gather
point per pixel is), twice with different seeds; RowCol renders it by brute force with the
default 64 samples per light through the add-on's export. The tolerance is

    ‖R − C‖ / ‖C‖  ≤  3 σ_rel + MODEL,   and   |mean R / mean C − 1| ≤ 3 σ_mean + MODEL,

σ_rel = ‖C₁ − C₂‖ / (2‖C‖) Cycles' own noise at CYCLES_SAMPLES (0.2–0.3 % here) and MODEL = 2.5 %
what RowCol's model costs on purpose: the LTC fit of the GGX lobe (within 2 % of quadrature from
above and in the near field, tests/core/test_ltc.py), the whole lobe's Fresnel means where the
samples miss the lobe, and the samples' mean of F82's c(1 − c)⁶ term. Measured (relative L2, mean
ratio): metal r = 0.2 0.46 %, 0.999; gold r = 0.4 1.80 %, 0.988; blue dielectric r = 0.3 0.47 %,
1.002. Before the glossy lobes had their own ratio (the samples' D·Vis-weighted mean times the
exact irradiance) they were 566 %, 134 % and 37 % off; with the LTC but the samples' Fresnel means
the dielectric was 4.5 % off (mean 1.029).
"""

import numpy as np
import pytest

import addon_util as au

pytestmark = pytest.mark.usefixtures("rowcol")

RES = (40, 30)
CYCLES_SAMPLES = 256
FILTER_WIDTH = 0.01
MODEL = 0.025


def principled_material(name, base, roughness, metallic):
    import bpy
    mat = bpy.data.materials.new(name)
    if mat.node_tree is None:
        mat.use_nodes = True
    tree = mat.node_tree
    tree.nodes.clear()
    out = tree.nodes.new('ShaderNodeOutputMaterial')
    bsdf = tree.nodes.new('ShaderNodeBsdfPrincipled')
    bsdf.inputs['Base Color'].default_value = (*base, 1.0)
    bsdf.inputs['Roughness'].default_value = roughness
    bsdf.inputs['Metallic'].default_value = metallic
    tree.links.new(bsdf.outputs['BSDF'], out.inputs['Surface'])
    return mat


def near_light_scene(base, roughness, metallic):
    scene = au.reset_scene(*RES)
    au.add_plane(20.0, material=principled_material("Floor", base, roughness, metallic))
    au.add_camera((0.0, -1.3, 1.1), (0.0, 0.05, 0.0))
    au.set_world((0.0, 0.0, 0.0))
    ob = au.add_light('AREA', (0.0, 0.0, 0.05), 300.0)
    ob.data.shape = 'SQUARE'
    ob.data.size = 1.0
    ob.visible_camera = False
    return scene


def rowcol_image(scene, glossy_ratio=True, pixel_samples=1):
    """RowCol's brute force at 64 lamp samples, with the glossy lobes' own ratio (ltc.ENABLED) or
    without."""
    from rowcol.core import ltc
    old = ltc.ENABLED
    ltc.ENABLED = glossy_ratio
    try:
        return au.rowcol_export_render(scene, light_budget=64, pixel_samples=pixel_samples)[0]
    finally:
        ltc.ENABLED = old


CASES = {
    "metal r=0.2": ((0.9, 0.9, 0.9), 0.2, 1.0),
    "metal r=0.4": ((0.95, 0.7, 0.4), 0.4, 1.0),
    "dielectric r=0.3": ((0.2, 0.3, 0.5), 0.3, 0.0),
    "default material": ((0.8, 0.8, 0.8), 0.5, 0.0),
}


@pytest.mark.parametrize("case", list(CASES))
def test_glossy_plane_near_an_area_light(tmp_path, case):
    scene = near_light_scene(*CASES[case])
    c1, c2 = au.cycles_pair(scene, tmp_path, "c", CYCLES_SAMPLES, filter_width=FILTER_WIDTH)
    before = rowcol_image(scene, glossy_ratio=False)
    c = 0.5 * (c1 + c2)
    print(f"{case}: before (one ratio for both lobes) rel L2 {np.linalg.norm(before - c) / np.linalg.norm(c):.4f}, "
          f"mean ratio {before.mean() / c.mean():.4f}")
    au.assert_close_to_cycles(rowcol_image(scene), c1, c2, MODEL)


def test_cornell_box_with_glossy_objects(tmp_path):
    """The imported Cornell box (its lamp quad 1 cm under the ceiling, two-sided) with a gold metal
    tall block (roughness 0.3) and a glossy dielectric floor (roughness 0.2), direct light only,
    brute force with the default 64 lamp samples and 64 gather points per pixel (the box's test in
    test_cycles_units.py says why: the ceiling's bright strip is a sliver of a pixel) against
    Cycles' 1.5 px Blackman–Harris filter. MODEL as above."""
    import bpy
    scene = au.import_cornell_box(32, 32)
    gold = principled_material("Gold", (0.95, 0.7, 0.4), 0.3, 1.0)
    glossy_floor = principled_material("GlossyFloor", (0.7, 0.7, 0.7), 0.2, 0.0)
    for name, mat in (("tallBox", gold), ("floor", glossy_floor)):
        ob = bpy.data.objects[name]
        for slot in range(len(ob.data.materials)):
            ob.data.materials[slot] = mat
    c1, c2 = au.cycles_pair(scene, tmp_path, "c", CYCLES_SAMPLES)
    c = 0.5 * (c1 + c2)
    images = {glossy: rowcol_image(scene, glossy, pixel_samples=64) for glossy in (False, True)}
    before = images[False]
    print(f"cornell: before (one ratio for both lobes) rel L2 {np.linalg.norm(before - c) / np.linalg.norm(c):.4f}, "
          f"mean ratio {before.mean() / c.mean():.4f}")
    au.assert_close_to_cycles(images[True], c1, c2, MODEL)
