"""The VPL clamp's compensation (core.vpl_compensation): the furnace's closed form at large clamps,
the same term after every solver, nothing where no surface is within the clamp, the light subset
of the secondary points, determinism, cancellation and extreme values."""
import numpy as np
import pytest
from test_vpl import FURNACE_LE, FURNACE_RHO, closed_box, partial_sum

from core import shapes, vpl_compensation
from core.errors import RenderCancelled
from core.lights import ORIENTED, LightSet
from core.render import render
from core.scene import AreaLights, Camera, Materials, PointLights, Scene
from core.settings import RenderSettings
from core.solvers import REFERENCE_SOLVER, SOLVERS
from core.vpl import VPLs


def furnace(bounces, clamp, compensation, seed=0, n=20000, **kw):
    s = closed_box(albedo=FURNACE_RHO, emission=FURNACE_LE)
    kw = {"solver": "BRUTE_FORCE", **kw}
    return render(s, RenderSettings(light_budget=4096, indirect_bounces=bounces, vpl_count=n, clamp=clamp,
                                    clamp_compensation=compensation, seed=seed, **kw))


def mean(out):
    return float(out.combined[..., :3].mean())


def test_furnace_first_bounce_is_exact_again_at_large_clamps():
    """The closed box's first bounce, ρ²L_e = 0.25. At d_clamp = 16 % of the diagonal the clamp
    loses 11 % of it; with 16 compensation rays per gather point the loss is within 1 % (the
    direct part is 0.25 % dark, the VPLs' noise ~0.3 %, the compensation's ~0.3 %), at every
    clamp, while without it the error grows with the clamp (test_vpl.py)."""
    direct = mean(furnace(0, 0.01, 0))
    target = FURNACE_LE * FURNACE_RHO ** 2
    for clamp in (0.16, 0.08):
        off = (mean(furnace(1, clamp, 0)) - direct) / target - 1
        on = furnace(1, clamp, 16)
        err = (mean(on) - direct) / target - 1
        print(f"clamp {clamp}: first-bounce error {off:+.4f} without, {err:+.4f} with compensation")
        assert off < -0.04
        assert abs(err) < 0.01, err
        assert on.stats.compensation_rays > 0 and 0 < on.stats.compensation_points < on.stats.compensation_rays
        assert "compensation" in on.stats.phase_seconds and "clamp compensation" in on.stats.report()


def test_furnace_two_bounces_with_compensation():
    """Two bounces at clamp 0.16: the indirect part, ρ²L_e + ρ³L_e = 0.375. The second bounce's
    clamped VPLs are compensated with what lights y (the direct light and the first bounce's VPLs,
    ~10 000 subsampled to 4096); not recursive: the first-bounce VPLs that light y are clamped there
    too, a second-order loss of about ρ · 11 % of the second bounce, ~1.5 % of the indirect part.
    Tolerance 2.5 %: that, and the noise of 1 % (test_vpl.py's furnace) over a third of the image."""
    direct = mean(furnace(0, 0.01, 0))
    target = partial_sum(2) - partial_sum(0)
    off = (mean(furnace(2, 0.16, 0)) - direct) / target - 1
    on = (mean(furnace(2, 0.16, 16)) - direct) / target - 1
    print(f"two bounces at clamp 0.16: indirect light {off:+.4f} without, {on:+.4f} with compensation")
    assert off < -0.08
    assert abs(on) < 0.025, on


def test_the_same_term_is_added_after_every_solver():
    # the compensation is per gather point and draws from its own stream: what it adds does not
    # depend on the solver (the gather points are the same, so are its rays and their hits)
    kw = dict(rows=64, columns=200, visibility_clusters=100, slices=16, global_clusters=60, slice_columns=120,
              cut_size=100, n=3000)
    ref_on, ref_off = furnace(1, 0.08, 4, **kw).combined, furnace(1, 0.08, 0, **kw).combined
    added = ref_on - ref_off
    assert added[..., :3].mean() > 0.005
    for solver in (s for s in SOLVERS if s != REFERENCE_SOLVER):  # every registered solver
        on, off = furnace(1, 0.08, 4, solver=solver, **kw), furnace(1, 0.08, 0, solver=solver, **kw)
        assert on.stats.solver == solver
        np.testing.assert_allclose(on.combined - off.combined, added, atol=2e-6)


def parallel_planes(gap=1.0) -> Scene:
    """A floor and a ceiling 2 m wide, ``gap`` apart and facing each other, lit by a point light
    between them: every point's nearest surface along any direction above it is ≥ gap away."""
    fv, ft = shapes.plane(2.0)
    cv = fv.copy()
    cv[:, 2] = gap
    return Scene(vertices=np.concatenate([fv, cv]), triangles=np.concatenate([ft, ft[:, ::-1] + len(fv)]),
                 materials=Materials([[0.7, 0.6, 0.5]], [[0, 0, 0]], ["grey"]),
                 point_lights=PointLights(position=[[0.2, 0.1, 0.5 * gap]], power=[[200, 200, 200]]),
                 camera=Camera.look_at([0, -0.2, 0.6 * gap], [0.1, 0, 0], fov_y=1.2), resolution=(24, 24))


def test_nothing_is_added_where_no_surface_is_within_the_clamp():
    s = parallel_planes()
    kw = dict(solver="BRUTE_FORCE", indirect_bounces=1, vpl_count=2000, clamp=0.05)  # d_clamp 0.15 m < 1 m
    on = render(s, RenderSettings(clamp_compensation=8, **kw))
    off = render(s, RenderSettings(clamp_compensation=0, **kw))
    assert on.stats.compensation_rays >= 8 * on.stats.gather_points // 2 and on.stats.compensation_points == 0
    assert off.stats.compensation_rays == 0 and "compensation" not in off.stats.phase_seconds
    np.testing.assert_array_equal(on.combined, off.combined)  # today's image, bit for bit
    # no bounce or no clamp: nothing is built, not a ray cast
    for settings in (RenderSettings(clamp_compensation=8, solver="BRUTE_FORCE"),
                     RenderSettings(clamp_compensation=8, **{**kw, "clamp": 0.0})):
        assert render(s, settings).stats.compensation_rays == 0


def test_a_corner_gets_light_back_near_its_edge_only():
    # a wall standing on the floor: the compensation brightens pixels near the edge, where the
    # clamp darkens them, and adds nothing a clamp distance away from it
    fv, ft = shapes.plane(2.0)
    wv = np.array([[-1, 0.5, 0], [1, 0.5, 0], [1, 0.5, 2], [-1, 0.5, 2]], np.float32)
    wt = np.array([[0, 2, 1], [0, 3, 2]], np.int32) + len(fv)
    s = Scene(vertices=np.concatenate([fv, wv]), triangles=np.concatenate([ft, wt]),
              materials=Materials([[0.7, 0.7, 0.7]], [[0, 0, 0]], ["grey"]),
              point_lights=PointLights(position=[[0.0, -0.3, 0.8]], power=[[300, 300, 300]]),
              camera=Camera.look_at([0, -1.2, 0.35], [0, 0.5, 0.1], fov_y=1.0), resolution=(32, 32))
    kw = dict(solver="BRUTE_FORCE", indirect_bounces=1, vpl_count=4000, clamp=0.05, seed=2)
    on = render(s, RenderSettings(clamp_compensation=16, **kw)).combined[..., :3].astype(np.float64)
    off = render(s, RenderSettings(clamp_compensation=0, **kw)).combined[..., :3].astype(np.float64)
    added = (on - off).mean(-1)
    assert np.all(added >= -1e-7)  # it only adds light
    assert added.max() > 0.02 * off.mean()
    assert np.mean(added > 0) < 0.5  # near the edge only


def test_deterministic_across_thread_counts_and_seeds():
    s = closed_box(point_lights=PointLights(position=[[0.3, 0, 0.5], [-0.5, 0.2, -0.2]],
                                            power=[[100, 80, 60], [20, 30, 40]], radius=[0.0, 0.2]))
    for solver in ("BRUTE_FORCE", "MRCS"):
        kw = dict(solver=solver, indirect_bounces=2, vpl_count=3000, rows=64, columns=200, seed=5, clamp=0.05,
                  clamp_compensation=4, pixel_samples=2)
        a = render(s, RenderSettings(threads=1, **kw))
        b = render(s, RenderSettings(threads=2, **kw))
        assert a.stats.compensation_points > 0
        assert np.array_equal(a.combined, b.combined)
    c = render(s, RenderSettings(threads=2, **{**kw, "seed": 6}))
    assert not np.array_equal(a.combined, c.combined)


def test_esc_during_the_compensation_cancels():
    s = closed_box(point_lights=PointLights(position=[[0.3, 0, 0.5]], power=[[100, 80, 60]]))
    seen = []

    def progress(f, message):
        seen.append(message)

    def cancelled():
        return bool(seen) and "Clamp compensation" in seen[-1]

    with pytest.raises(RenderCancelled):
        render(s, RenderSettings(solver="BRUTE_FORCE", indirect_bounces=1, vpl_count=500, clamp=0.05,
                                 clamp_compensation=4), progress=progress, cancelled=cancelled)
    assert "Clamp compensation" in seen[-1]


def test_extreme_powers_give_no_nan():
    m = np.eye(4)
    m[:3, 3] = [0, 0, 0.9]
    s = closed_box(point_lights=PointLights(position=[[0.5, 0, 0], [-0.5, 0, 0]], power=[[1e6] * 3, [1e-6] * 3]),
                   area_lights=AreaLights(matrix=[m], shape=[0], size=[[0.3, 0.3]], power=[[1e-6, 1e6, 1e-6]]))
    out = render(s, RenderSettings(solver="BRUTE_FORCE", indirect_bounces=3, vpl_count=2000, clamp=0.1,
                                   clamp_compensation=8))
    assert out.stats.compensation_points > 0
    assert np.all(np.isfinite(out.combined)) and out.stats.nonfinite_values == 0


def test_secondary_lights_and_their_unbiased_subset():
    direct = LightSet.make(ORIENTED, np.zeros((2, 3)), np.ones((2, 3)), normal=[[0, 0, 1]] * 2)
    n = 10000
    rng = np.random.default_rng(3)
    lum = rng.random(n) ** 4
    bounce = np.where(np.arange(n) < n // 2, 1, 2).astype(np.int16)
    colour = rng.random((n, 3)) + 0.1
    v = VPLs(LightSet.make(ORIENTED, rng.random((n, 3)), lum[:, None] * colour, normal=[[0, 0, 1]] * n),
             bounce, np.zeros((n, 3)))
    assert vpl_compensation.secondary_lights(direct, v, 1) is direct  # one bounce: the direct light only
    assert len(vpl_compensation.secondary_lights(direct, v, 2)) == 2 + n // 2  # and the first bounce's VPLs
    pool = vpl_compensation.secondary_lights(direct, v, 3)
    assert len(pool) == 2 + n
    assert vpl_compensation.light_subset(pool, rng, limit=len(pool)) is pool
    # 512 of 10 002: each distinct pick once, the luminance sum exact, RGB sums unbiased over draws
    sums = []
    for _ in range(200):
        sub = vpl_compensation.light_subset(pool, rng, limit=512)
        assert len(sub) <= 512 and len(np.unique(sub.position, axis=0)) == len(sub)
        np.testing.assert_allclose(vpl_compensation.luminance(sub.intensity).sum(),
                                   vpl_compensation.luminance(pool.intensity).sum(), rtol=1e-9)
        sums.append(sub.intensity.sum(0))
    sums = np.array(sums)
    stderr = sums.std(0) / np.sqrt(len(sums))
    assert np.all(np.abs(sums.mean(0) - pool.intensity.sum(0)) < 4 * stderr + 1e-9)


def test_settings():
    s = RenderSettings()
    assert s.clamp_compensation == 16 and not s.validate()
    assert RenderSettings(clamp_compensation=-1).validate()


def test_a_subset_of_an_analytic_emitters_samples_keeps_its_unshadowed_light_exact():
    # an area light of 4096 samples (its unshadowed light exact, core/analytic.py) and a point light
    # over a plane, no occluder: 64 of the 4097 lights shade the plane points as all of them do
    from core.gather import GatherPoints
    from core.lights import build_light_set
    from core.matrix import shade_sum
    from core.streams import lights_rng
    from core.visibility import RayTracer
    v, t = shapes.plane(4.0)
    m = np.eye(4)
    m[:3, 3] = [0.3, 0.0, 0.4]
    s = Scene(vertices=v, triangles=t, area_lights=AreaLights(matrix=[m], shape=[0], size=[[0.5, 0.5]],
                                                               power=[[40, 40, 40]]),
              point_lights=PointLights(position=[[-0.5, 0.2, 1.0]], power=[[100, 100, 100]]))
    lights = build_light_set(s, 4096, lights_rng(0))
    assert len(lights) == 4097 and lights.emitters is not None
    xy = np.random.default_rng(1).uniform(-1.5, 1.5, (300, 2))
    pos = np.c_[xy, np.zeros(len(xy))].astype(np.float32)
    up = np.tile(np.float32([0, 0, 1]), (len(pos), 1))
    gp = GatherPoints(pos, up, up, np.full((len(pos), 3), 0.5, np.float32), np.zeros(len(pos), np.int64), 1.0)
    tracer = RayTracer(v, t, 1)
    try:
        full = shade_sum(gp, lights, tracer, 1e-5)
        for seed in range(3):
            sub = vpl_compensation.light_subset(lights, np.random.default_rng(seed), limit=64)
            assert len(sub) <= 64
            np.testing.assert_allclose(shade_sum(gp, sub, tracer, 1e-5), full, rtol=1e-5)
    finally:
        tracer.close()
