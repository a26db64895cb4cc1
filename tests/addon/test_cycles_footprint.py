"""The pixel's footprint against Cycles at the benchmarks' 0.01 px filter (issue 11's other cause).

The benchmark files narrow the Blackman–Harris filter to 0.01 px so that Cycles sees "the pixel
centre", as RowCol's single gather point does. But Cycles' converged pixel is the filter's
integral over ±0.01 px, and one gather point is a single point: where a hard shadow edge or a
silhouette crosses that footprint, the two differ by a share of the edge's whole contrast. On
sub-pixel geometry (the trees' leaves and twigs, 2 % of the quick image's pixels) and hard sun
shadows (the temple) that decided the brute-force error against converged Cycles: the temple's
sun alone was 2.10 % off with one gather point and 0.23 % with 64 through the same filter.

Here: 32 thin posts on a ground under a hard sun, 48 × 36 pixels, direct light. Cycles, 2 seeds of
64 spp, has σ ≈ 0.11 %. RowCol's brute force with 64 gather points per pixel (pixel_samples,
drawn through the same filter) must match it within 3σ + 0.2 % (its own footprint noise; measured
0.15 % in all), and one gather point per pixel must be more than 4× further off (measured 1.1 %):
the difference is the footprint, not the light.
"""
import math

import numpy as np
import pytest

import addon_util as au

pytestmark = pytest.mark.usefixtures("rowcol")

RES = (48, 36)
MODEL = 0.002


def posts_scene():
    scene = au.reset_scene(*RES)
    grey = au.diffuse_material("Grey", (0.5, 0.5, 0.5))
    au.add_plane(6.0, "Ground", grey)
    rng = np.random.default_rng(1)
    for i, (x, y) in enumerate(rng.uniform(-2, 2, (32, 2))):
        post = au.add_cube(f"Post{i}", 1.0, grey, location=(x, y, 0.5))
        post.scale = (0.03, 0.03, 1.0)
    sun = au.add_light('SUN', (0.0, 0.0, 5.0), 3.0, angle=0.0)  # hard: its shadows' edges are sharp
    sun.rotation_euler = (math.radians(50), 0.0, math.radians(30))
    au.add_camera((0.0, -5.0, 4.0), (0.0, 0.0, 0.0), angle=math.radians(50))
    au.set_world((0.0, 0.0, 0.0))
    return scene


def test_gather_points_through_the_narrow_filter_converge_to_cycles_pixel(tmp_path):
    scene = posts_scene()
    c1, c2 = au.cycles_pair(scene, tmp_path, "posts", 64, filter_width=0.01)
    (one, ex), (many, _) = (au.rowcol_export_render(scene, pixel_samples=n) for n in (1, 64))
    assert ex.scene.filter_width == pytest.approx(0.01)
    err_many, _ = au.assert_close_to_cycles(many, c1, c2, MODEL)
    c = 0.5 * (c1 + c2)
    err_one = np.linalg.norm(one - c) / np.linalg.norm(c)
    print(f"one gather point per pixel: rel L2 {err_one:.4f}; 64: {err_many:.4f}")
    assert err_one > 4 * err_many, "one point per pixel is not the filter's footprint"
