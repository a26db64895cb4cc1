"""Blender's default startup scene, F12 as a new user presses it, against Cycles.

The factory startup file: a cube with Blender's default Principled BSDF, a 1000 W point light of
radius 0.1 m (a sphere light), the default grey world (0.05, strength 1) and the camera, at a
small resolution. RowCol renders it through the add-on's export with its default settings except
brute force (the light set's discretisation is what is measured here, not a solver) and
``pixel_samples`` as Cycles' samples; Cycles renders direct light only (max_bounces = 0, as
RowCol without indirect bounces). Two Cycles seeds give Cycles' noise σ; the tolerance is
3σ + MODEL on the relative L2 and 3σ_mean + MODEL_MEAN on the mean, where MODEL covers the sphere
light split into ``light_budget`` point samples and the world split into directions (the
light-set issue's discretisation) and what one-sample-per-pass anti-aliasing leaves at edges.
"""

import numpy as np
import pytest

import addon_util as au

pytestmark = pytest.mark.usefixtures("rowcol")

SCALE = 5  # percent of the startup file's 1920 × 1080: 96 × 54 pixels
CYCLES_SAMPLES = 64
PIXEL_SAMPLES = 16
# measured on bpy 5.3.1 (2026-12-15): rel L2 2.2 %, mean −0.02 %, Cycles' σ 0.54 %; on the cube's
# lit faces the median |R/C − 1| is 0.3 % and the 95th percentile 3.3 % (edges)
MODEL = 0.02
MODEL_MEAN = 0.01


def startup_scene():
    import bpy
    bpy.ops.wm.read_factory_settings(use_empty=False)
    au.ensure_registered()
    scene = bpy.context.scene
    scene.render.resolution_percentage = SCALE
    return scene


def test_startup_scene_matches_cycles(tmp_path):
    from rowcol.core.render import render
    from rowcol.core.settings import RenderSettings
    scene = startup_scene()
    assert {ob.type for ob in scene.objects} == {'MESH', 'LIGHT', 'CAMERA'}, "not the startup file"
    c1, c2 = au.cycles_pair(scene, tmp_path, "c", CYCLES_SAMPLES)
    c = 0.5 * (c1 + c2)
    sigma = np.linalg.norm(c1 - c2) / (2 * np.linalg.norm(c))
    scene.render.engine = 'ROWCOL'
    ex = au.export_current(scene)
    assert not [w for w in ex.warnings if "fall" in w.lower() or "not supported" in w.lower()], ex.warnings
    out = render(ex.scene, RenderSettings(solver="BRUTE_FORCE", pixel_samples=PIXEL_SAMPLES))
    r = out.combined[..., :3].astype(np.float64)
    au.assert_close_to_cycles(r, c1, c2, MODEL, MODEL_MEAN)
    # the cube's lit faces, where the sphere light's gradient showed (issue 10 item 8)
    lit = c.sum(2) > 0.5 * c.sum(2).max()
    local = np.abs(r[lit].sum(1) / c[lit].sum(1) - 1)
    print(f"lit pixels: {int(lit.sum())}, median |R/C − 1| {np.median(local):.4f}, "
          f"95th {np.percentile(local, 95):.4f}")
    assert np.median(local) <= 3 * sigma + MODEL / 2, f"median {np.median(local):.4f} (σ {sigma:.4f})"
