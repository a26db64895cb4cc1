"""Occluders near a receiver against Cycles: the cause of the trees' light leaks (issue 11).

Cycles starts a shadow ray at the hit point itself and skips the triangle it left, so an occluder
any distance above a surface shadows it. RowCol moves the origin by δ along the normal
(core.render.ray_offset) and misses every occluder nearer than δ. With δ = 1e-5 · D, the trees'
200 m ground made δ 2.8 mm: sunlight passed through leaves that cross or touch, and brute force
was 8.1 % from converged Cycles on the sun's light alone (5.6 % with δ at 32 float32 steps of the
box's largest coordinate, 0.38 mm there; the rest is the leaves' sub-pixel edges). The smallest
scene that shows it: a 1 m sheet 1 mm over a 200 m ground (D = 283 m), hidden from the camera,
under a hard sun. Cycles (2 seeds, pixel filter 0.01 px: the pixel centre, as RowCol's one gather
point) has no noise here but at the shadow's edge; the tolerance is 3σ + 0.5 % (float32 against
Cycles' own rounding and the edge pixels' filter footprint). With the former δ the ground under
the sheet was sunlit: 100 % off there, 58 % over the image.
"""
import numpy as np
import pytest

import addon_util as au

pytestmark = pytest.mark.usefixtures("rowcol")

RES = 32
MODEL = 0.005


def sheet_scene():
    scene = au.reset_scene(RES, RES)
    au.add_plane(200.0, "Ground", au.diffuse_material("Grey", (0.5, 0.5, 0.5)))
    sheet = au.add_plane(1.0, "Sheet", au.diffuse_material("Leaf", (0.5, 0.5, 0.5)), location=(0.1, 0.0, 1e-3))
    sheet.visible_camera = False  # it casts its shadow; the camera sees the ground under it
    au.add_light('SUN', (0.0, 0.0, 5.0), 3.0, angle=0.0)  # a light object shines along its −Z: down
    au.add_camera((0.0, 0.0, 10.0), (0.0, 0.0, 0.0), type='ORTHO', ortho_scale=2.0)
    au.set_world((0.0, 0.0, 0.0))
    return scene


def test_a_sheet_a_millimetre_over_a_large_ground_shadows_it_as_in_cycles(tmp_path):
    scene = sheet_scene()
    c1, c2 = au.cycles_pair(scene, tmp_path, "sheet", 16, filter_width=0.01)
    r, _ = au.rowcol_export_render(scene)
    centre = slice(RES // 2 - 4, RES // 2 + 4)
    lit = r[:, :3].mean()
    assert lit > 0.4, "the ground around the sheet is sunlit (ρ E / π = 0.48)"
    assert np.all(r[centre, centre] == 0), "the ground under the sheet is in its shadow"
    au.assert_close_to_cycles(r, c1, c2, MODEL)
