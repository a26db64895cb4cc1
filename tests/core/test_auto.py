"""AUTO (core/auto.py): refinements until the estimated error is below the target, or the time
limit; brute force where cheaper; the solver the first refinement measures to be more efficient."""
import dataclasses
import time

import numpy as np
import pytest
from kinds import KINDS, refining, rel_l2

from core import auto
from core.render import render
from core.settings import RenderSettings
from core.solvers import DEFAULT_SOLVER, SOLVERS

from scenes import occluded_scene

SHARE = auto.BRUTE_FORCE_SHARE  # the module's own, before the fixture below sets it to 0

@pytest.fixture(scope="module", params=list(KINDS))
def kind(request):
    scene, light_set = refining(request.param)
    ref = render(scene, RenderSettings(solver="BRUTE_FORCE", **light_set)).combined
    return request.param, scene, light_set, ref


@pytest.fixture(autouse=True)
def refine(monkeypatch):
    """The small scenes of these tests are cheaper by brute force than by AUTO's two first
    refinements under the CPU cost model (``auto.cost``), so AUTO would brute-force them from the
    start: the tests of the refinements make it refine (the brute-force tests put it back)."""
    monkeypatch.setattr(auto, "BRUTE_FORCE_SHARE", 0.0)


def _auto(scene, light_set, **kw):
    return render(scene, RenderSettings(solver="AUTO", **light_set, **kw))


def test_auto_is_the_default_and_registered_last():
    assert DEFAULT_SOLVER == "AUTO" and RenderSettings().solver == "AUTO"
    assert list(SOLVERS)[-1] == "AUTO"  # Blender keeps an enum's index: the others keep theirs
    assert SOLVERS["AUTO"].settings == ("target_error", "time_limit")


def test_auto_reaches_its_target_and_a_tighter_one_never_gives_a_larger_error(kind):
    name, scene, light_set, ref = kind
    errors = []
    for target in (0.08, 0.04, 0.02):
        out = _auto(scene, light_set, target_error=target)
        true = rel_l2(out.combined, ref)
        assert true <= 1.5 * target, (name, target, true, out.stats.summary())
        assert out.stats.error_estimate <= target and not out.stats.stopped
        errors.append(true)
    assert all(b <= a for a, b in zip(errors, errors[1:])), (name, errors)


def test_the_refinements_of_a_tighter_target_extend_those_of_a_looser_one(monkeypatch):
    scene, light_set = refining("local lights")
    runs = {}
    original = auto.solve

    def spy(ctx):
        res = original(ctx)
        runs[ctx.settings.target_error] = [(r.solver, r.budget) for r in res.refinements]
        return res

    monkeypatch.setitem(SOLVERS, "AUTO", dataclasses.replace(SOLVERS["AUTO"], solve=spy))
    for target in (0.1, 0.03):
        _auto(scene, light_set, target_error=target)
    loose, tight = runs[0.1], runs[0.03]
    assert len(tight) > len(loose) >= 1 and tight[:len(loose)] == loose


def test_the_first_two_refinements_measure_which_solver_to_keep(monkeypatch):
    """MRCS refines once, then Lightcuts once unless the trial is predicted not to pay
    (``lightcuts_trial_pays``, by counts and MRCS's rows' column locality); with both run, the one
    that bought more precision per work, 1/(e² · work) on the held-out pixels, is kept: Lightcuts
    on local lights (the hall)."""
    results = []
    original = auto.solve

    def spy(ctx):
        res = original(ctx)
        results.append(res)
        return res

    monkeypatch.setitem(SOLVERS, "AUTO", dataclasses.replace(SOLVERS["AUTO"], solve=spy))
    for name in ("local lights", "sky"):
        scene, light_set = refining(name)
        out = _auto(scene, light_set, target_error=0.01)
        res = results[-1]
        first = res.refinements[:2]
        assert first[0].solver == "MRCS"
        m, n = out.stats.gather_points, out.stats.lights
        emitters = first[0].counts["emitter_points"] // first[0].counts["points"]
        ray_ns = auto.ray_cost(auto.scene_features(scene.vertices, scene.triangles[scene.casts_shadow]))
        trial = auto.predicted_work("LIGHTCUTS", auto.lightcuts_budget(0, n), m, n, emitters, ray_ns)
        locality = res.measure.get("locality", 0.0)
        if first[1].solver == "LIGHTCUTS":
            best = max(first, key=lambda r: 1.0 / (r.error2 * r.work))
            assert out.stats.auto.startswith(f"AUTO: {best.solver}"), (name, out.stats.auto)
            assert all(r.solver in (best.solver, "BRUTE_FORCE") for r in res.refinements[2:])
        else:  # the trial skipped: predicted not to pay
            assert first[1].solver in ("MRCS", "BRUTE_FORCE"), name  # MRCS's next, or finished by brute force
            assert not auto.lightcuts_trial_pays(first[0], trial, locality), name
            assert out.stats.auto.startswith("AUTO: MRCS")
        if name == "local lights":
            assert [r.solver for r in first] == ["MRCS", "LIGHTCUTS"]
            assert out.stats.auto.startswith("AUTO: LIGHTCUTS")


def test_lightcuts_trial_is_skipped_only_where_it_cannot_pay():
    """``lightcuts_trial_pays``: MRCS's first refinement of work W and estimated error e against
    the trial's work: skipped when the trial costs more than GROWTH · W and more than the doubling
    schedule's 2 W (e / TRIAL_ERROR)² − W, or, where MRCS's rows show wide lights (column locality
    ≥ WIDE_ABOVE), more than GROWTH · W alone; the target plays no part."""
    w = 1e6
    accurate = auto.Refinement("MRCS", {}, 0, 0.0, 0.0, work=w, relative=0.5 * auto.TRIAL_ERROR)
    assert auto.lightcuts_trial_pays(accurate, auto.GROWTH * w)
    assert not auto.lightcuts_trial_pays(accurate, 1.01 * auto.GROWTH * w)
    rough = auto.Refinement("MRCS", {}, 0, 0.0, 0.0, work=w, relative=10 * auto.TRIAL_ERROR)
    assert auto.lightcuts_trial_pays(rough, 150 * w) and not auto.lightcuts_trial_pays(rough, 200 * w)
    local, wide = 0.5 * auto.WIDE_ABOVE, auto.WIDE_ABOVE
    assert auto.lightcuts_trial_pays(rough, 150 * w, local) and not auto.lightcuts_trial_pays(rough, 150 * w, wide)
    assert auto.lightcuts_trial_pays(rough, auto.GROWTH * w, wide)
    assert auto.lightcuts_trial_pays(auto.Refinement("MRCS", {}, 0, 0.0, 0.0, work=w), 1e30)  # e unknown


def test_brute_force_where_it_is_cheaper_than_refining(monkeypatch):
    monkeypatch.setattr(auto, "BRUTE_FORCE_SHARE", 2.0)
    scene = occluded_scene(60, 24)  # 60 lights: one column each is less than the first refinement
    out = render(scene, RenderSettings(solver="AUTO"))
    ref = render(scene, RenderSettings(solver="BRUTE_FORCE"))
    np.testing.assert_array_equal(out.combined, ref.combined)
    assert out.stats.error_estimate == 0.0 and out.stats.estimate_rays == 0 and "brute force" in out.stats.auto


def test_a_time_limit_is_honoured_within_one_refinement():
    """A limit no refinement fits in: the first refinement only (always complete), stopped at it;
    the stats line says so and at what estimated error."""
    scene, light_set = refining("local lights")
    out = _auto(scene, light_set, target_error=0.001, time_limit=1e-6)
    assert out.stats.auto.split(", ")[1] == "1 refinement", out.stats.auto
    assert out.stats.stopped == "time limit"
    assert f"stopped (time limit) at est. error {100 * out.stats.error_estimate:.1f} %" in out.stats.summary()
    assert np.all(np.isfinite(out.combined))


class RayClock:
    """``auto``'s clock made of the rays a solve has cast (1 µs a ray, the estimate's too), so that
    a test of the time limit does not depend on the machine's load: the wall clock of two runs of
    the same refinements can differ by 1.5× on a shared machine, and a limit set from one run's
    times then lets the other fit one more refinement."""

    def __init__(self, stats):
        self.stats = stats

    def perf_counter(self) -> float:
        return 1e-6 * (self.stats.rays_cast + self.stats.estimate_rays)

    def process_time(self) -> float:
        return time.process_time()


def test_the_time_limit_cuts_the_same_refinements_short(monkeypatch):
    """With a limit the refinements are a prefix of the unlimited run's, and each started only
    when the time it was predicted to take (twice the last one's) fitted; timed by the rays cast
    (``RayClock``), so the same on any machine."""
    scene, light_set = refining("local lights")
    results = {}
    original = auto.solve

    def spy(ctx):
        with monkeypatch.context() as m:
            m.setattr(auto, "time", RayClock(ctx.stats))
            res = original(ctx)
        results[ctx.settings.time_limit] = res
        return res

    monkeypatch.setitem(SOLVERS, "AUTO", dataclasses.replace(SOLVERS["AUTO"], solve=spy))
    _auto(scene, light_set, target_error=0.005)
    free = results[0.0].refinements
    limit = 1.2 * sum(r.seconds for r in free[:2])
    _auto(scene, light_set, target_error=0.005, time_limit=limit)
    limited = results[limit].refinements
    assert 1 <= len(limited) < len(free)
    assert [(r.solver, r.budget) for r in limited] == [(r.solver, r.budget) for r in free[:len(limited)]]
    assert results[limit].stopped == "time limit"
    # no refinement started that was predicted to end after the limit (the last one's time × 2)
    elapsed = 0.0
    for before, r in zip(limited, limited[1:]):
        elapsed += before.seconds
        assert elapsed + auto.GROWTH * before.seconds <= limit + 1e-9


def test_esc_after_a_refinement_keeps_it_as_the_result():
    scene, light_set = refining("local lights")
    shown, state = [], {"esc": False}

    def image(img):
        shown.append(img.copy())
        state["esc"] = len(shown) >= 2  # the background, then the first refinement: press Esc

    out = render(scene, RenderSettings(solver="AUTO", target_error=0.001, **light_set), image=image,
                 cancelled=lambda: state["esc"])
    assert out.stats.stopped == "Esc" and "stopped (Esc) at est. error" in out.stats.summary()
    np.testing.assert_array_equal(out.combined, shown[-1])  # the last refinement shown is the result
    assert np.any(out.combined[..., :3] > 0)


def test_auto_does_not_depend_on_the_thread_count():
    scene, light_set = refining("area light + bounce")
    a = _auto(scene, light_set, target_error=0.02, threads=1)
    b = _auto(scene, light_set, target_error=0.02, threads=2)
    np.testing.assert_array_equal(a.combined, b.combined)
    assert a.stats.auto == b.stats.auto and a.stats.error_estimate == b.stats.error_estimate


def test_brute_force_where_the_cost_model_says_refining_costs_more(monkeypatch):
    """The occluded box of 60 lights: brute force's m · n rays cost less CPU than the least that
    refining costs (``refining_floor``: MRCS 100 × 300 and then the cheaper of Lightcuts' trial
    and MRCS's second refinement, whose columns alone are more than 60 per pixel), so AUTO
    brute-forces it from the start; the prediction is counts and the scene's triangles."""
    monkeypatch.setattr(auto, "BRUTE_FORCE_SHARE", SHARE)
    scene = occluded_scene(60, 24)
    out = _auto(scene, {}, target_error=0.02)
    m, n = out.stats.gather_points, out.stats.lights
    ray_ns = auto.ray_cost(auto.scene_features(scene.vertices, scene.triangles[scene.casts_shadow]))
    assert auto.cost("BRUTE_FORCE", dict(rays=m * n), ray_ns) <= SHARE * auto.refining_floor(m, n, 0, ray_ns)
    ref = render(scene, RenderSettings(solver="BRUTE_FORCE"))
    np.testing.assert_array_equal(out.combined, ref.combined)
    assert "brute force" in out.stats.auto and out.stats.error_estimate == 0.0


def test_auto_refines_an_area_light_scene_where_mrcs_is_cheaper_by_the_model(monkeypatch):
    """The box room with an area light (an analytic emitter) and one bounce (80×60, 8000 light
    paths), at AUTO's own brute-force share: by the model's counts refining is cheaper than brute force (the regression
    of session 6: Lightcuts' per-point overhead made every such scene brute force), so AUTO
    refines, with MRCS first, and it makes the same choices and image at 1 and 2 threads."""
    monkeypatch.setattr(auto, "BRUTE_FORCE_SHARE", SHARE)
    results, emitters = [], []
    original = auto.solve

    def spy(ctx):
        emitters.append(len(np.unique(ctx.lights.emitter[ctx.lights.emitter >= 0])))
        res = original(ctx)
        results.append(res)
        return res

    monkeypatch.setitem(SOLVERS, "AUTO", dataclasses.replace(SOLVERS["AUTO"], solve=spy))
    scene, light_set = refining("area light + bounce")
    scene.resolution, light_set = (80, 60), dict(light_set, vpl_count=8000)
    out = [_auto(scene, light_set, target_error=0.02, threads=t) for t in (1, 2)]
    m, n = out[0].stats.gather_points, out[0].stats.lights
    assert emitters[0] >= 1  # the area light is an analytic emitter
    ray_ns = auto.ray_cost(auto.scene_features(scene.vertices, scene.triangles[scene.casts_shadow]))
    assert auto.cost("BRUTE_FORCE", dict(rays=m * n), ray_ns) > SHARE * auto.refining_floor(m, n, emitters[0], ray_ns)
    assert not results[0].exact or results[0].refinements[-1].solver == "BRUTE_FORCE"
    assert results[0].refinements[0].solver == "MRCS" and len(results[0].refinements) >= 2
    assert "is cheaper than refining" not in out[0].stats.auto
    np.testing.assert_array_equal(out[0].combined, out[1].combined)
    assert [(r.solver, r.budget, r.work) for r in results[0].refinements] == \
        [(r.solver, r.budget, r.work) for r in results[1].refinements]
    assert out[0].stats.auto == out[1].stats.auto and out[0].stats.error_estimate == out[1].stats.error_estimate


def test_scene_features_and_the_ray_cost():
    """``scene_features``: the shadow casters' count and depth 2A/S (Cauchy–Crofton: a closed box's
    walls are crossed twice by every line through it, depth 2; a plane halving it, once more);
    the ray cost grows with the triangles."""
    cube = np.array([[x, y, z] for x in (0, 1) for y in (0, 2) for z in (0, 3)], np.float32)
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    tris = np.array([t for a, b, c, d in quads for t in ((a, b, c), (a, c, d))], np.int32)
    f = auto.scene_features(cube, tris)
    assert f["triangles"] == 12 and f["depth"] == pytest.approx(2.0)
    mid = np.array([[0, 0, 1.5], [1, 0, 1.5], [1, 2, 1.5], [0, 2, 1.5]], np.float32)
    with_plane = auto.scene_features(np.concatenate([cube, mid]), np.concatenate([tris, [[8, 9, 10], [8, 10, 11]]]))
    assert with_plane["depth"] == pytest.approx(2.0 + 2 * 2.0 / (2 * (2 + 6 + 3)))
    assert auto.scene_features(cube, np.zeros((0, 3), np.int32)) == dict(triangles=0, depth=0.0)
    assert auto.ray_cost(dict(triangles=10)) < auto.ray_cost(dict(triangles=300_000))


def test_the_cost_model_weighs_what_a_refinement_counted():
    """work [ns] = Σ weight · count (core/auto.py's calibrated constants), rays × the scene's ray
    cost: Lightcuts' rays and its overheads per gather point (more where analytic emitters are lit,
    and per gather point and analytic emitter: both 0 since pure cuts), per analytic emitter and per
    refinement, MRCS's rays at their weight and its clustering,
    brute force's rays at 1; a refinement's predicted work from its budget is the same sum over
    its predicted counts."""
    r = 300.0
    assert auto.cost("BRUTE_FORCE", dict(rays=1000, points=10), r) == pytest.approx(1000 * r)
    assert auto.cost("MRCS", dict(rays=1000, cluster=10 ** 6), r) == pytest.approx(
        auto.RAY_COST["MRCS"] * 1000 * r + auto.CLUSTER_COST * 10 ** 6)
    lc = auto.cost("LIGHTCUTS", dict(rays=1000, bounds=500, points=10, analytic_points=10, emitter_points=20,
                                     emitters=2, refinements=1), r)
    assert lc == pytest.approx(auto.RAY_COST["LIGHTCUTS"] * 1000 * r + auto.BOUND_COST * 500
                               + (auto.POINT_COST["LIGHTCUTS"] + auto.ANALYTIC_POINT_COST["LIGHTCUTS"]) * 10
                               + auto.EMITTER_POINT_COST["LIGHTCUTS"] * 20 + auto.EMITTER_COST["LIGHTCUTS"] * 2
                               + auto.REFINEMENT_COST["LIGHTCUTS"])
    assert auto.POINT_COST["LIGHTCUTS"] > 0 and auto.EMITTER_COST["LIGHTCUTS"] > 0
    m, n, budget = 1000, 5000, auto.lightcuts_budget(0)
    assert auto.predicted_work("LIGHTCUTS", budget, m, n, 2, r) == pytest.approx(auto.cost(
        "LIGHTCUTS", dict(rays=auto.predicted_rays("LIGHTCUTS", budget, m, n), points=m, analytic_points=m,
                          emitter_points=2 * m, emitters=2, refinements=1), r))
    assert auto.predicted_work("LIGHTCUTS", budget, m, n, 0, r) == pytest.approx(auto.cost(
        "LIGHTCUTS", dict(rays=auto.predicted_rays("LIGHTCUTS", budget, m, n), points=m, refinements=1), r))


def test_remaining_work_follows_the_measured_growth_and_convergence():
    """``remaining_work``: the next refinements at the kept solver's measured work growth g and
    convergence α, AUTO's combined error (1/E² + Σ 1/e_k²)^(−½), summed until it reaches the
    target: here g = 1.2 and α = 2 (e falls by g a step), by hand; 0 at the target, more for a
    tighter one, inf out of reach; brute force is then chosen only when it costs no more than
    that (what was spent, the MRCS refinement, does not count)."""
    a = auto.Refinement("LIGHTCUTS", {}, 0, 0.0, 0.0, work=1.0e9, relative=0.04)
    b = auto.Refinement("LIGHTCUTS", {}, 0, 0.0, 0.0, work=1.2e9, relative=0.04 / 1.2)
    assert auto.convergence([a, b]) == pytest.approx(2.0)
    e = b.relative
    inv2, work, k = 1 / 0.03 ** 2, 0.0, 0
    while inv2 < 1 / 0.01 ** 2:
        k += 1
        work += b.work * 1.2 ** k
        inv2 += 1.2 ** (2 * k) / e ** 2
    assert k >= 2 and auto.remaining_work([a, b], 0.03, 0.01, 12) == pytest.approx(work)
    assert auto.remaining_work([a, b], 0.01, 0.01, 12) == 0.0
    assert auto.remaining_work([a, b], 0.03, 0.005, 12) > work
    assert auto.remaining_work([a, b], 0.03, 0.01, k - 1) == np.inf
    done = [auto.Refinement("MRCS", {}, 0, 0.0, 0.0, work=0.5e9, relative=0.3), a, b]
    assert auto._brute_force_is_cheaper(done, "LIGHTCUTS", 0.01, 0.99 * work, 0.03, 12)
    assert not auto._brute_force_is_cheaper(done, "LIGHTCUTS", 0.01, 1.01 * work, 0.03, 12)
