"""Adaptive pixel samples (core/adaptive.py, core.render): pass 0 at every pixel, the later passes
only at the pixels the probe and the contrast flag, each pixel the mean of its own samples."""
import dataclasses

import numpy as np
import pytest

from core import adaptive as A
from core import mrcs, shapes
from core import render as R
from core.errors import RenderCancelled
from core.render import render
from core.scene import Camera, Materials, Scene, SunLights
from core.settings import RenderSettings
from core.streams import Streams

from scenes import Prepared, mixed_scene, occluded_scene


def posts_scene(res=(32, 24), filter_width=0.01) -> Scene:
    """Six thin posts and a low box (a step in depth, the ground's material) on a ground under a
    hard sun (angle 0: one light), against a black world: every edge is a silhouette, a step or a
    sun shadow, and nothing else in the image varies. filter_width 0.01 px: the benchmark files'."""
    meshes = [(*shapes.plane(8), 0)]
    for i in range(6):
        x = -2.5 + i
        meshes.append((*shapes.box((x - 0.04, -0.04, 0), (x + 0.04, 0.04, 1.5)), 1))
    meshes.append((*shapes.box((-1.0, 1.0, 0), (1.0, 2.0, 0.4)), 0))
    v, t, m = shapes.merge(meshes)
    s = Scene(vertices=v, triangles=t, material_index=m,
              materials=Materials([[0.6, 0.6, 0.6], [0.8, 0.3, 0.2]], [[0, 0, 0]] * 2, ["ground", "post"]),
              sun_lights=SunLights(direction=[[0.5, 0.3, -1]], strength=[[3, 3, 3]], angle=[0.0]),
              camera=Camera.look_at([0, -5, 3], [0, 0, 0.5], fov_y=0.9, aspect=res[0] / res[1]), resolution=res)
    s.filter_width = filter_width
    return s


def _rel(a, b):
    return float(np.linalg.norm(a[..., :3] - b[..., :3]) / np.linalg.norm(b[..., :3]))


def force_mask(monkeypatch, make):
    """Replace the detector by make(p) → (p,) bool; returns the list of masks it gave."""
    given = []

    def fixed(scene, tracer, cam_sel, pattern, window, image, threshold, *rest):
        m = np.asarray(make(window.pixels), bool)
        given.append(m)
        return m

    monkeypatch.setattr(R.adaptive_mask, "mask", fixed)
    return given


BF = dict(solver="BRUTE_FORCE", light_budget=4)


def test_one_sample_is_unchanged():
    s = occluded_scene(60, 16)
    for solver in ("BRUTE_FORCE", "MRCS"):
        base = dict(solver=solver, rows=10, columns=20, seed=2)
        off = render(s, RenderSettings(**base))
        on = render(s, RenderSettings(**base, adaptive_samples=True))
        np.testing.assert_array_equal(on.combined, off.combined)
        np.testing.assert_array_equal(on.depth, off.depth)
        np.testing.assert_array_equal(on.normal, off.normal)
        assert on.stats.summary().split(" | ")[1:] == off.stats.summary().split(" | ")[1:]


@pytest.mark.parametrize("solver, border", [("BRUTE_FORCE", None), ("MRCS", None), ("MRCS", (0.2, 0.1, 0.8, 0.7))])
def test_the_mask_of_every_pixel_is_the_uniform_render(monkeypatch, solver, border):
    s = occluded_scene(60, 16)
    s.border = border
    base = dict(solver=solver, rows=10, columns=20, pixel_samples=4, seed=1)
    uniform = render(s, RenderSettings(**base))
    force_mask(monkeypatch, lambda p: np.ones(p, bool))
    every = render(s, RenderSettings(**base, adaptive_samples=True))
    np.testing.assert_array_equal(every.combined, uniform.combined)
    np.testing.assert_array_equal(every.depth, uniform.depth)
    np.testing.assert_array_equal(every.normal, uniform.normal)
    assert every.stats.gather_points == uniform.stats.gather_points
    assert every.stats.error_estimate == uniform.stats.error_estimate


def test_a_pixel_is_the_mean_of_its_samples_and_unflagged_pixels_keep_pass_0(monkeypatch):
    # brute force: a pixel's samples do not depend on which other pixels a pass traces, so a
    # flagged pixel is the uniform render's and an unflagged one the first pass's alone
    s = occluded_scene(60, 16)
    base = dict(BF, pixel_samples=4, seed=1)
    uniform = render(s, RenderSettings(**base))
    first = render(s, RenderSettings(**base), passes=[0])  # pass 0's share (1/4) of the image
    flag = (np.arange(16 * 16) % 3 == 0)
    force_mask(monkeypatch, lambda p: flag)
    out = render(s, RenderSettings(**base, adaptive_samples=True))
    img = out.combined.reshape(-1, 4)
    np.testing.assert_allclose(img[flag], uniform.combined.reshape(-1, 4)[flag], rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(img[~flag], 4 * first.combined.reshape(-1, 4)[~flag], rtol=1e-6, atol=1e-9)
    np.testing.assert_array_equal(out.depth.reshape(-1)[flag], uniform.depth.reshape(-1)[flag])
    np.testing.assert_array_equal(out.depth.reshape(-1)[~flag], first.depth.reshape(-1)[~flag])
    np.testing.assert_allclose(out.normal.reshape(-1, 3)[flag], uniform.normal.reshape(-1, 3)[flag], atol=1e-6)
    np.testing.assert_allclose(out.normal.reshape(-1, 3)[~flag], first.normal.reshape(-1, 3)[~flag], atol=1e-6)
    lit = int(np.count_nonzero(first.depth.reshape(-1) < 1e9))
    assert out.stats.gather_points < lit + 3 * int(flag.sum()) + 1
    assert f"4 samples at {int(flag.sum())} of 256 pixels (adaptive)" in out.stats.summary()


def flagged_and_error(s, monkeypatch, samples=64):
    """(the mask an adaptive brute-force render of ``samples`` flags (p,) bool, each pixel's squared
    error (p,) of one sample against ``samples`` uniform ones)."""
    ref = render(s, RenderSettings(**BF, pixel_samples=samples))
    one = render(s, RenderSettings(**BF, pixel_samples=samples), passes=[0])
    err2 = np.sum((ref.combined[..., :3] - samples * one.combined[..., :3]) ** 2, -1).reshape(-1)
    flagged = {}
    original = A.mask

    def spy(*args, **kwargs):
        flagged["m"] = original(*args, **kwargs)
        return flagged["m"]

    monkeypatch.setattr(R.adaptive_mask, "mask", spy)
    render(s, RenderSettings(**BF, pixel_samples=samples, adaptive_samples=True))
    monkeypatch.setattr(R.adaptive_mask, "mask", original)
    return flagged["m"], err2


@pytest.mark.parametrize("filter_width", [0.01, 1.5])
def test_the_flagged_pixels_hold_the_error_of_one_sample(filter_width, monkeypatch):
    # posts, a step and their sun shadows: the pixels the detector flags (probe; with the 1.5 px
    # filter the contrast too) hold nearly all of one sample's squared error against 64 samples
    s = posts_scene(filter_width=filter_width)
    w, h = s.resolution
    m, err2 = flagged_and_error(s, monkeypatch)
    print(filter_width, m.sum(), err2[m].sum() / err2.sum(), np.count_nonzero(err2 > 1e-8))
    assert err2[m].sum() >= 0.99 * err2.sum()
    assert m.sum() < 0.35 * w * h  # and few others


@pytest.mark.parametrize("filter_width, share", [(0.01, 0.1), (1.5, 0.45)])
def test_adaptive_reaches_the_uniform_error_at_a_fraction_of_the_gather_points(filter_width, share):
    # posts under a hard sun: all the error of few samples is at edges, so adaptive N = 16 is
    # within 5 % of uniform N = 16's error against a 256-sample reference with a fraction of its
    # gather points. Measured: at the benchmarks' 0.01 px filter 0.26 % for both against 2.17 % at
    # one sample, with 6.8 % of the gather points; at Blender's 1.5 px 2.89 % for both
    # (17.8 % at one sample), with 37 %
    s = posts_scene(filter_width=filter_width)
    ref = render(s, RenderSettings(**BF, pixel_samples=256)).combined
    uniform = render(s, RenderSettings(**BF, pixel_samples=16))
    adaptive = render(s, RenderSettings(**BF, pixel_samples=16, adaptive_samples=True))
    one = render(s, RenderSettings(**BF))
    e_u, e_a, e_1 = _rel(uniform.combined, ref), _rel(adaptive.combined, ref), _rel(one.combined, ref)
    ratio = adaptive.stats.gather_points / uniform.stats.gather_points
    print(e_1, e_u, e_a, ratio)
    assert e_a <= 1.05 * e_u and e_u < 0.3 * e_1
    assert ratio < share


def test_contrast_flags_both_sides_of_a_step_and_not_a_gentle_ramp():
    img = np.ones((6, 8, 3))
    img[:, 4:] = 2.0
    img[:, :4] *= np.linspace(1.0, 1.03, 4)[None, :, None]  # a 1 % ramp per pixel
    flag = A.contrast(img, 0.05).reshape(6, 8)
    assert flag[:, 3:5].all() and not flag[:, :3].any() and not flag[:, 5:].any()
    np.testing.assert_array_equal(A.dilate(flag.reshape(-1), 8, 6, 1).reshape(6, 8), np.abs(
        np.arange(8) - 3.5)[None, :].repeat(6, 0) < 2)


def test_same_image_at_any_thread_count(monkeypatch):
    s = occluded_scene(400, 20)
    base = dict(solver="MRCS", rows=20, columns=30, pixel_samples=8, adaptive_samples=True, seed=3)
    a = render(s, RenderSettings(threads=1, chunk_rays=4096, **base))
    b = render(s, RenderSettings(threads=2, **base))
    assert a.stats.adaptive_pixels == b.stats.adaptive_pixels > 0 and a.stats.solver == "MRCS"
    np.testing.assert_array_equal(a.combined, b.combined)
    np.testing.assert_array_equal(a.depth, b.depth)
    np.testing.assert_array_equal(a.normal, b.normal)


def test_esc_and_previews_with_adaptive_passes(monkeypatch):
    s = posts_scene((24, 16), filter_width=1.5)
    monkeypatch.setattr(R, "PREVIEW_SECONDS", 0.0)
    images = []
    out = render(s, RenderSettings(**BF, pixel_samples=6, adaptive_samples=True), image=lambda im: images.append(im))
    assert len(images) >= 1 + 5
    for im in images[-4:]:  # every preview as bright as the finished image
        assert im[..., :3].mean() == pytest.approx(out.combined[..., :3].mean(), rel=0.05)
    passes = []
    original = R._solve_pass

    def solve_then_press_esc(*args, **kwargs):
        passes.append(len(args[0]))
        return original(*args, **kwargs)

    monkeypatch.setattr(R, "_solve_pass", solve_then_press_esc)
    with pytest.raises(RenderCancelled):
        render(s, RenderSettings(**BF, pixel_samples=6, adaptive_samples=True), cancelled=lambda: len(passes) >= 2)
    assert len(passes) == 2 and passes[1] < passes[0]  # the second pass: the flagged pixels only


def test_tensor_animations_take_adaptive_passes(monkeypatch):
    # core.tensor samples each pass's rows over every pixel (render(passes=[k]) traces no pass 0, so
    # no mask), then each frame's render shades its adaptive passes with the chunk's pass-0
    # representatives (the adaptive passes reuse pass 0's light set)
    import copy

    from core import tensor
    frames = [copy.deepcopy(occluded_scene(200, 24)) for _ in range(2)]
    base = dict(solver="MRCS", rows=16, columns=24, temporal="TENSOR", frame_chunk=2, pixel_samples=4,
                adaptive_threshold=0.3)
    adaptive = tensor.render_animation(frames, RenderSettings(**base, adaptive_samples=True))
    uniform = tensor.render_animation(frames, RenderSettings(**base))
    for a, u in zip(adaptive, uniform):
        assert 0 < a.stats.adaptive_pixels < 400 and a.stats.gather_points < u.stats.gather_points
        assert np.all(np.isfinite(a.combined)) and _rel(a.combined, u.combined) < 0.2
    # the adaptive passes shade with pass 0's representatives (as with its light set)
    calls = []
    original = tensor.FrameColumns.__call__
    monkeypatch.setattr(tensor.FrameColumns, "__call__", lambda self, ctx, k: calls.append(k) or original(self, ctx, k))
    tensor.render_animation(frames, RenderSettings(**base, adaptive_samples=True))
    assert calls and set(calls) == {0}


def test_the_adaptive_passes_reuse_pass_0s_light_set_and_light_paths(monkeypatch):
    # a pass at a few pixels costs about its share: no light set, light paths or clamp compensation of
    # its own (pass 0's are the flagged pixels' neighbours' too, so the image's noise stays alike)
    from core import vpl
    s = posts_scene((24, 16), filter_width=1.5)
    s.sun_lights.angle = np.float32([0.05])  # a sun disc: sampled, so the uniform passes draw their own
    traced, drawn = [], []
    vpl_trace, light_set = vpl.trace, R.pass_light_set
    monkeypatch.setattr(R.vpl, "trace", lambda *a, **k: traced.append(1) or vpl_trace(*a, **k))
    monkeypatch.setattr(R, "pass_light_set", lambda *a, **k: drawn.append(1) or light_set(*a, **k))
    base = dict(solver="BRUTE_FORCE", light_budget=4, indirect_bounces=1, vpl_count=200, pixel_samples=6)
    out = render(s, RenderSettings(**base, adaptive_samples=True))
    assert out.stats.adaptive_pixels > 0 and (len(traced), len(drawn)) == (1, 0)
    render(s, RenderSettings(**base))
    assert (len(traced), len(drawn)) == (1 + 6, 5)


def test_after_an_auto_pass_0_the_adaptive_passes_take_what_auto_reached(monkeypatch):
    # AUTO refines pass 0; a pass at a few pixels then renders with the solver and budget AUTO kept
    # (or brute force where AUTO made pass 0 exact) instead of refining again
    from core import auto
    from core.solvers import SOLVERS
    s = occluded_scene(2000, 24)
    calls = []
    original = SOLVERS["AUTO"].solve
    monkeypatch.setitem(SOLVERS, "AUTO", dataclasses.replace(
        SOLVERS["AUTO"], solve=lambda ctx: calls.append(len(ctx.gp)) or original(ctx)))
    out = render(s, RenderSettings(solver="AUTO", target_error=0.05, pixel_samples=4, adaptive_samples=True))
    assert len(calls) == 1 and out.stats.solver == "AUTO" and out.stats.adaptive_pixels > 0
    assert out.stats.auto.startswith("AUTO:") and np.all(np.isfinite(out.combined))
    res = auto.AutoResult(np.zeros((0, 3)), None, 0.1, False, "MRCS",
                          [auto.Refinement("MRCS", dict(rows=100, columns=300), 0, 0.0, 0.0),
                           auto.Refinement("LIGHTCUTS", dict(cut_size=64, cut_error=0.02), 0, 0.0, 0.0),
                           auto.Refinement("MRCS", dict(rows=200, columns=600), 0, 0.0, 0.0)])
    chosen = R._adaptive_settings(RenderSettings(solver="AUTO"), res)
    assert (chosen.solver, chosen.rows, chosen.columns) == ("MRCS", 200, 600) and chosen.validate() == []
    res.exact = True
    assert R._adaptive_settings(RenderSettings(solver="AUTO"), res).solver == "BRUTE_FORCE"
    assert R._adaptive_settings(RenderSettings(solver="MRCS"), res) is None


def test_shadow_catchers_sum_their_layers_over_the_adaptive_passes(monkeypatch):
    # the catcher's layers are sums over the passes like the RGBA: every pixel's mean of its own
    from test_film import catcher_scene
    s, floor = catcher_scene(occluder_seen=False, res=24, light="sun")
    s.shadow_catcher = floor
    s.film_transparent = True
    base = dict(solver="BRUTE_FORCE", pixel_samples=4)
    out = render(s, RenderSettings(**base, adaptive_samples=True))
    assert 0 < out.stats.adaptive_pixels < 24 * 24  # the box's sun shadow edge
    assert np.all(np.isfinite(out.combined)) and out.combined[..., 3].min() >= 0 and out.combined[..., 3].max() <= 1
    uniform = render(s, RenderSettings(**base))
    force_mask(monkeypatch, lambda p: np.ones(p, bool))
    np.testing.assert_array_equal(render(s, RenderSettings(**base, adaptive_samples=True)).combined, uniform.combined)


def test_the_probe_follows_depth_of_field(monkeypatch):
    # out of focus, a post's silhouette spreads over many pixels' apertures: the probe's rays leave
    # from the samples' own aperture points, so it flags them where pinhole rays would not
    s = posts_scene(filter_width=0.01)
    s.camera.aperture_size, s.camera.focal_distance = 0.15, 2.0
    assert s.camera.has_dof
    m, err2 = flagged_and_error(s, monkeypatch)
    print(m.sum(), err2[m].sum() / err2.sum())
    assert m.sum() > 20 and err2[m].sum() >= 0.95 * err2.sum()


def test_columns_from_a_kept_clustering_are_exact_with_a_column_per_light():
    # mrcs.columns shades other gather points from a solve's clustering: with a column per light
    # every light is its own cluster of weight 1, so it is brute force, as a fresh MRCS solve is
    for scene in (occluded_scene(120, 16), mixed_scene(16)):  # mixed: analytic emitters' ratio too
        s = Prepared(scene)
        n = len(s.lights)
        first = mrcs.solve(s.context(1, rows=12, columns=n + 3))
        part = np.arange(0, len(s.gp), 3)
        ctx = dataclasses.replace(s.context(2, rows=12, columns=n + 3), gp=s.gp.subset(part))
        out = mrcs.columns(ctx, first.clustering)
        fresh = mrcs.solve(ctx)
        np.testing.assert_allclose(out.radiance, fresh.radiance, rtol=1e-5, atol=1e-9)
        np.testing.assert_allclose(out.radiance, s.reference[part], rtol=1e-5, atol=1e-9)
        with pytest.raises(ValueError):
            mrcs.columns(dataclasses.replace(ctx, lights=s.lights.scaled(np.arange(n - 1), np.ones(n - 1))),
                         first.clustering)


def test_columns_from_a_kept_clustering_are_unbiased_given_it():
    # fresh representatives per call: the mean over their draws is brute force of the gather points,
    # whatever the (coarse) clustering they come from
    s = Prepared(occluded_scene(300, 24))
    kept = mrcs.solve(s.context(0, rows=16, columns=12)).clustering
    part = np.arange(1, len(s.gp), 5)
    ref = s.reference[part]
    base = dataclasses.replace(s.context(0, rows=16, columns=12), gp=s.gp.subset(part))
    draws = np.array([mrcs.columns(dataclasses.replace(base, streams=Streams.from_seed(seed)), kept).radiance
                      for seed in range(80)])
    totals = draws.sum(1)
    mean, se = totals.mean(0), totals.std(0, ddof=1) / np.sqrt(len(totals))
    assert np.all(se > 0) and np.all(np.abs(mean - ref.sum(0)) < 4 * se), (mean, ref.sum(0), se)
    assert _rel(draws.mean(0), ref) < 0.5 * _rel(draws[0], ref)
    same = mrcs.columns(base, kept, fresh=False)  # pass 0's own representatives
    np.testing.assert_array_equal(same.representatives.position, kept_reps(s, kept).position)


def kept_reps(s, kept):
    return mrcs.column_lights(s.lights, kept.labels, kept.chosen, kept.weight, kept.light_sums)


@pytest.mark.parametrize("solver", ["MRCS", "AUTO"])
def test_the_adaptive_passes_cast_no_row_rays_and_do_not_cluster(monkeypatch, solver):
    # with MRCS (and AUTO settled on it) the adaptive passes shade pass 0's clustering: every row ray
    # and clustering of the render is pass 0's
    from core import auto
    monkeypatch.setattr(auto, "BRUTE_FORCE_SHARE", 0.0)  # AUTO refines (this scene is small)
    s = occluded_scene(4000, 32)
    base = dict(solver=solver, rows=40, columns=60, target_error=0.1, pixel_samples=4, seed=1)
    first = render(s, RenderSettings(**base), passes=[0])  # pass 0 alone, as the adaptive render traces it
    out = render(s, RenderSettings(**base, adaptive_samples=True))
    assert out.stats.adaptive_pixels > 0 and first.stats.row_rays > 0
    assert solver == "MRCS" or out.stats.auto.startswith("AUTO: MRCS") and "brute" not in out.stats.auto
    assert out.stats.row_rays == first.stats.row_rays and out.stats.clusterings == first.stats.clusterings == 1
    assert out.stats.rays_cast > first.stats.rays_cast  # the passes' columns
    assert out.stats.reused_clusterings == 3 and "clusters in the adaptive passes" in out.stats.summary()
    assert solver == "AUTO" or out.stats.rows == first.stats.rows  # pass 0's rows (AUTO: its last MRCS's)
    monkeypatch.setattr(R.adaptive_mask, "REUSE_FIRST_PASS_CLUSTERING", False)
    again = render(s, RenderSettings(**base, adaptive_samples=True))
    assert again.stats.row_rays > first.stats.row_rays and again.stats.clusterings > 1


def test_adaptive_mrcs_with_the_kept_clustering_is_unbiased():
    # at each seed the adaptive MRCS render traces the gather points adaptive brute force does (the
    # probe decides the mask: filter 0.01 px); their difference averages to zero over the seeds
    s = occluded_scene(200, 12)
    diffs = []
    for seed in range(24):
        base = dict(pixel_samples=4, adaptive_samples=True, seed=seed, light_budget=4)
        m = render(s, RenderSettings(solver="MRCS", rows=8, columns=10, **base))
        b = render(s, RenderSettings(solver="BRUTE_FORCE", **base))
        assert m.stats.adaptive_pixels == b.stats.adaptive_pixels > 0
        diffs.append((m.combined[..., :3].astype(np.float64) - b.combined[..., :3]).sum((0, 1)))
    diffs = np.array(diffs)
    mean, se = diffs.mean(0), diffs.std(0, ddof=1) / np.sqrt(len(diffs))
    assert np.all(se > 0) and np.all(np.abs(mean) < 4 * se), (mean, se)
