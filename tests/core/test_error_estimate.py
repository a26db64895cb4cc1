"""The error estimate every render reports (core/error_estimate.py): its relative L2 error against
brute force of its own light set, from held-out pixels shaded exactly."""
import numpy as np
import pytest
from kinds import KINDS, rel_l2

from core import error_estimate
from core.render import render
from core.settings import RenderSettings

from scenes import occluded_scene

SWEEP = [("MRCS", dict(rows=20, columns=40)), ("MRCS", dict(rows=60, columns=120)),
         ("LIGHTCUTS", dict(cut_size=40, cut_error=0.04)),
         ("VISIBILITY_CLUSTERING", dict(rows=40, visibility_clusters=40))]


@pytest.fixture(scope="module", params=list(KINDS))
def kind(request):
    """(name, scene, light set, ref(seed)): brute force of the same seed, so of the same light set
    (the seed also draws the light paths: the error estimated is the solver's against its own)."""
    scene, light_set = KINDS[request.param]()
    refs = {}

    def ref(seed):
        if seed not in refs:
            refs[seed] = render(scene, RenderSettings(solver="BRUTE_FORCE", seed=seed, **light_set)).combined
        return refs[seed]
    return request.param, scene, light_set, ref


@pytest.mark.parametrize("solver,budget", SWEEP)
def test_the_estimate_is_within_2x_of_the_true_error_over_seeds(kind, solver, budget):
    name, scene, light_set, ref = kind
    for seed in range(3):
        out = render(scene, RenderSettings(solver=solver, seed=seed, **budget, **light_set))
        true = rel_l2(out.combined, ref(seed))
        est = out.stats.error_estimate
        assert true > 1e-3, (name, solver, seed)  # a sweep point with an error to estimate
        assert 0.5 * true <= est <= 2.0 * true, (name, solver, budget, seed, est, true)


def test_with_every_lit_pixel_held_out_the_estimate_is_the_true_error():
    scene = occluded_scene(300, 12)  # 144 pixels ≤ HELD_OUT: every gather point is shaded exactly
    ref = render(scene, RenderSettings(solver="BRUTE_FORCE")).combined
    out = render(scene, RenderSettings(solver="MRCS", rows=10, columns=30))
    assert out.stats.gather_points <= error_estimate.HELD_OUT
    assert out.stats.error_estimate == pytest.approx(rel_l2(out.combined, ref), rel=1e-5)


def test_brute_force_is_exact_and_pays_nothing_for_its_estimate():
    out = render(occluded_scene(50, 16), RenderSettings(solver="BRUTE_FORCE"))
    assert out.stats.error_estimate == 0.0 and out.stats.estimate_rays == 0
    assert "est. error 0.0 %" in out.stats.summary()


def test_passes_share_the_held_out_pixels_so_a_bias_is_not_averaged_away():
    """Visibility clustering's shared visibility is biased, so its error over 4 passes is not the
    single pass's / √4: the held-out pixels are the same in every pass and the estimate sums the
    passes' differences there, as the image does."""
    scene, light_set = KINDS["area light + bounce"]()
    ref = render(scene, RenderSettings(solver="BRUTE_FORCE", pixel_samples=4, **light_set)).combined
    out = render(scene, RenderSettings(solver="VISIBILITY_CLUSTERING", rows=40, visibility_clusters=40,
                                       pixel_samples=4, **light_set))
    true = rel_l2(out.combined, ref)
    assert 0.5 * true <= out.stats.error_estimate <= 2.0 * true, (out.stats.error_estimate, true)


def test_the_estimate_is_on_the_stats_line_and_its_rays_apart_from_the_solver_s():
    scene = occluded_scene(400, 32)
    settings = RenderSettings(solver="MRCS", rows=20, columns=40)
    out = render(scene, settings)
    st = out.stats
    assert f"est. error {100 * st.error_estimate:.1f} %" in st.summary()
    m, n = st.gather_points, st.lights
    # the solver's rays as MRCS's formula says (rows × lights + columns × pixels at most), the
    # held-out pixels' at most HELD_OUT × lights on their own
    assert st.rays_cast + st.rays_skipped <= 20 * n + 40 * m
    assert 0 < st.estimate_rays <= error_estimate.HELD_OUT * n
    assert "error estimate" in st.report()
    # the stats line's shadow-ray total names the estimate's rays beside the solver's
    assert (f"{st.rays_cast / 1e6:.2f} M rays + {st.estimate_rays / 1e6:.2f} M estimate rays "
            f"({st.rays_skipped / 1e6:.2f} M skipped)") in st.summary()


def test_the_estimate_does_not_depend_on_the_thread_count():
    scene = occluded_scene(400, 32)
    a = render(scene, RenderSettings(solver="MRCS", rows=20, columns=40, threads=1))
    b = render(scene, RenderSettings(solver="MRCS", rows=20, columns=40, threads=2))
    assert a.stats.error_estimate == b.stats.error_estimate
    np.testing.assert_array_equal(a.combined, b.combined)


def test_held_out_draws_are_unbiased_horvitz_thompson_weights():
    """Σ weight · y over the draws is an unbiased estimate of Σ y (here y = 1 per point: m), for
    importance from any radiance, and every draw lands on a gather point."""
    from core.gather import GatherPoints
    m, w = 5000, 100
    rng = np.random.default_rng(1)
    pix = np.sort(rng.choice(w * 80, m, replace=False))
    z = np.zeros((m, 3), np.float32)
    gp = GatherPoints(z, z, z, z, pix, 1.0)
    radiance = rng.lognormal(0, 2, (m, 3))
    totals = []
    for seed in range(200):
        index, count, q, draws = error_estimate.draw(gp, radiance, w, np.random.default_rng(seed))
        assert count.sum() == draws == error_estimate.HELD_OUT and np.all(np.diff(index) > 0)
        totals.append(np.sum(count / (draws * q)))
    assert np.mean(totals) == pytest.approx(m, rel=0.03)


def test_subsampled_rows_are_unbiased_and_their_halves_measure_their_own_noise():
    """The held-out pixels' exact radiance from a subsample of the lights (every emitter kind,
    occluders): over seeds its mean is brute force's (within 4 standard errors), it casts at most
    per_point rays a point, and the halves' noise² is on average the estimate's own variance."""
    from scenes import Prepared, mixed_scene
    p = Prepared(mixed_scene(24), budget=64)
    idx = np.arange(0, len(p.gp), 5)[:48]
    gp, ref = p.gp.subset(idx), p.reference[idx]
    per_point = 16
    assert len(p.lights) > 4 * per_point
    runs = [error_estimate.subsampled_radiance(gp, p.lights, p.tracer, p.delta, np.random.default_rng(s), per_point)
            for s in range(120)]
    exact = np.array([r[0] for r in runs])
    noise2 = np.array([np.sum(r[1] ** 2) for r in runs])
    assert all(0 < r[2] <= per_point * len(idx) for r in runs)
    assert runs[0][3].sum() > 4 * per_point * len(idx)  # brute force of these points casts far more
    var = exact.var(0, ddof=1)  # (k, 3) over the seeds
    bias2 = np.sum((exact.mean(0) - ref) ** 2)
    assert bias2 <= 4 * np.sum(var) / len(runs), (bias2, np.sum(var) / len(runs))
    assert np.mean(noise2) == pytest.approx(np.sum(var), rel=0.25)


def test_subsampled_rows_with_a_ray_per_light_are_exact():
    from scenes import Prepared, mixed_scene
    p = Prepared(mixed_scene(16), budget=16)
    exact, noise, rays, full = error_estimate.subsampled_radiance(p.gp, p.lights, p.tracer, p.delta,
                                                                  np.random.default_rng(0), len(p.lights))
    np.testing.assert_allclose(exact, p.reference, rtol=1e-6, atol=1e-9 * np.abs(p.reference).max())
    assert not np.any(noise) and rays == full.sum()


def test_the_held_out_pixels_cost_a_tenth_of_the_solver_s_rays():
    """On the hall with 20,000 lights the held-out pixels' rays are at most RAY_SHARE of the
    solver's (brute force of 256 pixels would be 5 M), and the estimate still within 2×."""
    import hall
    scene = hall.build(20000, 48, 36)
    ref = render(scene, RenderSettings(solver="BRUTE_FORCE")).combined
    out = render(scene, RenderSettings(solver="LIGHTCUTS", cut_size=100, cut_error=0.04))
    st = out.stats
    assert st.estimate_rays <= max(error_estimate.MIN_RAYS, error_estimate.RAY_SHARE * st.rays_cast)
    assert st.estimate_rays < 0.02 * error_estimate.HELD_OUT * st.lights
    true = rel_l2(out.combined, ref)
    assert 0.5 * true <= st.error_estimate <= 2.0 * true, (st.error_estimate, true)


@pytest.fixture(scope="module")
def hot_spot():
    """The box room of AUTO's bench (``kinds.refining``: 64×48, 3000 light paths) under MRCS 300×900,
    whose error sits in a few pixels by the walls where a light path ended near the surface (the
    worst pixel carries 86 % of the squared error, seed 0): (scene, light set, the pass's gather
    points, the solver's radiance of them, its lights, the window width, each point's true
    squared error against brute force)."""
    import kinds
    scene, light_set = kinds.refining("area light + bounce")
    seen = {}
    add_pass = error_estimate.ErrorEstimate.add_pass

    def spy(self, gp, radiance, lights, *args, **kw):
        seen.update(gp=gp, radiance=np.asarray(radiance), lights=lights, width=self.width)
        return add_pass(self, gp, radiance, lights, *args, **kw)

    ref = render(scene, RenderSettings(solver="BRUTE_FORCE", **light_set)).combined
    mp = pytest.MonkeyPatch()
    mp.setattr(error_estimate.ErrorEstimate, "add_pass", spy)
    try:
        out = render(scene, RenderSettings(solver="MRCS", rows=300, columns=900, **light_set))
    finally:
        mp.undo()
    gp = seen["gp"]
    err2 = np.sum((out.combined[..., :3].reshape(-1, 3)[gp.pixel].astype(np.float64)
                   - ref[..., :3].reshape(-1, 3)[gp.pixel]) ** 2, 1)
    return scene, light_set, gp, seen["radiance"], seen["lights"], seen["width"], err2


def _pixel_estimates(hot_spot, seeds):
    """Σ count/(h q) · err² over the held-out draws of each seed, ÷ the true Σ err²."""
    _, _, gp, radiance, lights, width, err2 = hot_spot
    out = []
    for seed in seeds:
        pick, q, n = error_estimate.picks(gp, radiance, width, np.random.default_rng(seed), lights=lights)
        out.append(np.sum(err2[pick] / (n * q[pick])) / err2.sum())
    return np.array(out)


def test_near_light_draws_are_unbiased_and_find_the_hot_spots(hot_spot, monkeypatch):
    """The held-out pixels' squared error with q's near-light part: over 300 draws its mean is the
    true squared error (within 4 standard errors) and every draw is within 4× of it (the error
    within 2×). Without that part (uniform and the solver's luminance², the draws before) the
    mean is unbiased too but the hot spot is missed or over-counted: fewer than 1 draw in 5 is
    within 4×."""
    *_, err2 = hot_spot
    assert np.sort(err2)[-1] > 0.5 * err2.sum()  # one pixel carries most of the squared error
    est = _pixel_estimates(hot_spot, range(300))
    assert abs(est.mean() - 1) <= 4 * est.std(ddof=1) / np.sqrt(len(est)), (est.mean(), est.std())
    assert np.all((est >= 0.25) & (est <= 4)), (est.min(), est.max())
    monkeypatch.setattr(error_estimate, "NEAR_SHARE", 0.0)  # ½ uniform, ½ luminance²: the draws of before
    monkeypatch.setattr(error_estimate, "RADIANCE_SHARE", 0.5)
    before = _pixel_estimates(hot_spot, range(100))
    assert np.mean((before >= 0.25) & (before <= 4)) < 0.2


def test_near_light_sees_the_light_paths_by_the_walls(hot_spot):
    """``near_light`` is 0 away from every light and largest where a light sits by the surface:
    the hot pixel has one of the largest values."""
    _, _, gp, _, lights, _, err2 = hot_spot
    near = error_estimate.near_light(gp, lights)
    assert np.all(np.isfinite(near)) and np.all(near >= 0) and np.any(near == 0)
    assert np.mean(near > near[np.argmax(err2)]) < 0.02


def test_the_estimate_brackets_a_hot_spot_error_within_2x_over_seeds(hot_spot):
    """The whole render's estimate (held-out pixels, their light subsample) on the hot-spot box for
    three seeds, each against brute force of its own light set; the draws before q's near-light
    part gave 0.32× and 2.25× of the truth at seeds 0 and 2."""
    scene, light_set = hot_spot[:2]
    for seed in range(3):
        ref = render(scene, RenderSettings(solver="BRUTE_FORCE", seed=seed, **light_set)).combined
        out = render(scene, RenderSettings(solver="MRCS", rows=300, columns=900, seed=seed, **light_set))
        true = rel_l2(out.combined, ref)
        assert 0.5 * true <= out.stats.error_estimate <= 2.0 * true, (seed, out.stats.error_estimate, true)
