"""Light paths per pixel-sample pass (issue 11): each pass traces its own VPLs from its own stream
(``core.streams.vpl_pass_rng``), the first pass the render's ``vpl`` stream, so a one-sample
render is what it was and the VPLs' noise falls as 1/√passes; each pass's clamp compensation is
built from that pass's VPLs."""
import numpy as np
import pytest
from test_vpl import closed_box

from core import render as R
from core import vpl, vpl_compensation
from core.render import render
from core.scene import PointLights
from core.settings import RenderSettings
from core.streams import vpl_pass_rng, vpl_rng

LIGHTS = PointLights(position=[[0.3, 0.1, 0.5], [-0.5, 0.2, -0.2]], power=[[100, 80, 60], [20, 30, 40]])


def box(res=16):
    """The closed box of test_vpl, a point light inside, a 0.01 px pixel filter: every gather point of
    a pixel is at its centre to 1/100 px, so more pixel samples change nothing but the light set."""
    s = closed_box(point_lights=LIGHTS)
    s.resolution = (res, res)
    s.filter_width = 0.01
    return s


def spy_trace(monkeypatch):
    """Record (rng state before the draw, VPLs) of every vpl.trace call render() makes."""
    calls = []
    original = vpl.trace

    def spy(scene, tracer, tris, n, bounces, clamp, delta, rng, *a, **kw):
        state = rng.bit_generator.state
        out = original(scene, tracer, tris, n, bounces, clamp, delta, rng, *a, **kw)
        calls.append((state, n, out))
        return out

    monkeypatch.setattr(vpl, "trace", spy)
    return calls


def test_vpl_pass_rng_first_pass_is_the_vpl_stream_and_later_passes_are_their_own():
    a = vpl_pass_rng(7, 0).random(8)
    np.testing.assert_array_equal(a, vpl_rng(7).random(8))
    later = [vpl_pass_rng(7, s).random(8) for s in (1, 2, 3)]
    np.testing.assert_array_equal(later[0], vpl_pass_rng(7, 1).random(8))  # a fresh stream each time
    for i, x in enumerate(later):
        assert not np.array_equal(x, a)
        for y in later[i + 1:]:
            assert not np.array_equal(x, y)
    assert not np.array_equal(vpl_pass_rng(8, 1).random(8), later[0])  # and the seed moves them


def test_every_pass_traces_its_own_light_paths_and_the_first_is_the_one_sample_renders(monkeypatch):
    s = box()
    calls = spy_trace(monkeypatch)
    kw = dict(solver="BRUTE_FORCE", indirect_bounces=1, vpl_count=600, seed=3)
    one = render(s, RenderSettings(**kw))
    four = render(s, RenderSettings(pixel_samples=4, **kw))
    assert len(calls) == 5
    states = [c[0] for c in calls]
    assert states[0] == states[1] == vpl_rng(3).bit_generator.state  # pass 0: the render's vpl stream
    for k in (1, 2, 3):
        assert states[1 + k] == vpl_pass_rng(3, k).bit_generator.state
        assert calls[1 + k][1] == 600  # vpl_count paths in every pass (core.render.pass_vpl_paths)
    vpls = [c[2] for c in calls[1:]]
    np.testing.assert_array_equal(vpls[0].lights.position, calls[0][2].lights.position)
    for k in (1, 2, 3):
        assert not np.array_equal(vpls[k].lights.position[:50], vpls[0].lights.position[:50])
    # the one-sample render's stats count one pass's paths, the four passes' four times as many
    assert one.stats.vpl_paths == 600 and four.stats.vpl_paths == 4 * 600
    assert one.stats.vpls == len(vpls[0].lights) == four.stats.vpls
    assert four.stats.lights == len(s.point_lights) + len(vpls[0].lights)


def test_one_sample_image_is_the_renders_of_the_vpl_streams_light_set(monkeypatch):
    """A one-sample render shades the direct lights and the VPLs of ``vpl.trace`` from
    ``vpl_rng(seed)``: the image of before per-pass light paths. Rendered again with that light set
    handed to the solver by hand, the image is bit-identical."""
    s = box()
    kw = dict(solver="BRUTE_FORCE", indirect_bounces=1, vpl_count=800, seed=4, clamp_compensation=0)
    a = render(s, RenderSettings(**kw))
    seen = []
    original = R._solve_pass

    def spy(gp, film, lights, *args, **kwargs):
        seen.append(lights)
        return original(gp, film, lights, *args, **kwargs)

    monkeypatch.setattr(R, "_solve_pass", spy)
    b = render(s, RenderSettings(**kw))
    np.testing.assert_array_equal(a.combined, b.combined)
    from core.visibility import RayTracer
    tracer = RayTracer(s.vertices, s.triangles, 1)
    try:
        ref = vpl.trace(s, tracer, np.arange(len(s.triangles)), 800, 1, RenderSettings().clamp,
                        R.ray_offset(s, np.arange(len(s.triangles))), vpl_rng(4), None, s.diagonal())
    finally:
        tracer.close()
    np.testing.assert_array_equal(seen[0].position[len(s.point_lights):], ref.lights.position)
    np.testing.assert_array_equal(seen[0].intensity[len(s.point_lights):], ref.lights.intensity)


def test_each_pass_compensates_the_clamp_of_its_own_light_paths(monkeypatch):
    s = box()
    traced = spy_trace(monkeypatch)
    built = []
    original = vpl_compensation.ClampCompensation.build

    def spy(scene, direct, vpls, *a, **kw):
        out = original(scene, direct, vpls, *a, **kw)
        built.append((vpls, out))
        return out

    monkeypatch.setattr(vpl_compensation.ClampCompensation, "build", staticmethod(spy))
    out = render(s, RenderSettings(solver="BRUTE_FORCE", indirect_bounces=2, vpl_count=500, clamp=0.1,
                                   clamp_compensation=4, pixel_samples=3, seed=1))
    assert len(built) == 3 and out.stats.compensation_points > 0
    for (_, _, v), (w, comp) in zip(traced, built):
        assert w is v and comp is not None
        # two bounces: the secondary points are lit by the pass's own first-bounce VPLs
        lower = v.lights.subset(np.flatnonzero(v.bounce < 2))
        np.testing.assert_array_equal(comp.lights.position[len(s.point_lights):], lower.position)


def test_passes_only_trace_their_own_light_paths(monkeypatch):
    """core.tensor renders one pass at a time (``passes=[k]``): pass k's VPLs are the same as in a
    render of every pass, so a VPL's identity (bounce, path) names the same light path in every
    frame and pass k's image share is the same."""
    s = box()
    calls = spy_trace(monkeypatch)
    kw = dict(solver="BRUTE_FORCE", indirect_bounces=1, vpl_count=400, pixel_samples=3, seed=2)
    render(s, RenderSettings(**kw))
    full = [c[2] for c in calls]
    calls.clear()
    render(s, RenderSettings(**kw), passes=[2])
    assert len(calls) == 1
    np.testing.assert_array_equal(calls[0][2].lights.position, full[2].lights.position)
    np.testing.assert_array_equal(vpl.light_identities(2, calls[0][2]), vpl.light_identities(2, full[2]))


def rel_l2(a, b):
    return float(np.linalg.norm(a - b) / np.linalg.norm(b))


def test_indirect_light_converges_with_pixel_samples():
    """The VPLs' error against a many-VPL reference falls as 1/√passes. Brute force, one bounce,
    no clamp compensation (its own noise is not the VPLs'), the same clamp in all: the reference
    draws 256 × 250 paths in one pass (its own error ≈ 1/16 of one pass of 250), the renders 250
    paths per pass at 1, 4 and 16 passes. The indirect part alone is compared (the direct light
    is exact and the same at every gather point of a pixel), its RMS error over three seeds:
    expected ratios √((1/n + 1/256) / (1 + 1/256)), 0.50 and 0.26 with the reference's own error
    (measured 0.47 and 0.22); with the VPLs drawn once for all passes they would stay near 1."""
    s = box()
    base = dict(solver="BRUTE_FORCE", clamp_compensation=0, clamp=0.02)

    def img(**kw):
        return render(s, RenderSettings(**base, **kw)).combined[..., :3].astype(np.float64)

    direct = img(indirect_bounces=0)
    ref = img(indirect_bounces=1, vpl_count=256 * 250, seed=99) - direct
    err = {}
    for n in (1, 4, 16):
        err[n] = np.sqrt(np.mean([rel_l2(img(indirect_bounces=1, vpl_count=250, pixel_samples=n, seed=seed)
                                         - direct, ref) ** 2 for seed in (0, 1, 2)]))
    print({n: round(e, 4) for n, e in err.items()})
    assert err[1] > 0.02  # 250 paths are noisy enough to measure the fall
    for n, tol in ((4, 0.12), (16, 0.08)):
        expected = np.sqrt((1 / n + 1 / 256) / (1 + 1 / 256))
        assert err[n] / err[1] == pytest.approx(expected, abs=tol), (n, err)
