"""AUTO (core/auto.py): refinements until the estimated error is below the target, or the time
limit; brute force where cheaper; the solver the first refinement measures to be more efficient."""
import dataclasses

import numpy as np
import pytest
from kinds import KINDS, refining, rel_l2

from core import auto
from core.render import render
from core.settings import RenderSettings
from core.solvers import DEFAULT_SOLVER, SOLVERS

from scenes import occluded_scene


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
    """MRCS and Lightcuts each refine once; the one that bought more precision per work, 1/(e² ·
    work) on the held-out pixels, is kept: Lightcuts on local lights (the hall)."""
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
        first = results[-1].refinements[:2]
        assert [r.solver for r in first] == ["MRCS", "LIGHTCUTS"]
        best = max(first, key=lambda r: 1.0 / (r.error2 * r.work))
        assert out.stats.auto.startswith(f"AUTO: {best.solver}"), (name, out.stats.auto)
        assert all(r.solver in (best.solver, "BRUTE_FORCE") for r in results[-1].refinements[2:])
        if name == "local lights":
            assert best.solver == "LIGHTCUTS"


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


def test_the_time_limit_cuts_the_same_refinements_short(monkeypatch):
    """With a limit the refinements are a prefix of the unlimited run's, and each started only
    when the time it was predicted to take (twice the last one's) fitted."""
    scene, light_set = refining("local lights")
    results = {}
    original = auto.solve

    def spy(ctx):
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


def test_brute_force_where_the_cost_model_says_the_first_refinements_cost_more(monkeypatch):
    """The local-lights kind (1500 lights, 48×36): brute force's m · n rays cost less CPU than
    MRCS 100 × 300 and Lightcuts 100 are predicted to (Lightcuts' overhead per gather point alone
    is hundreds of brute-force rays), so AUTO brute-forces it from the start, where by rays alone
    it would refine; the predictions are counts."""
    monkeypatch.setattr(auto, "BRUTE_FORCE_SHARE", 2.0)
    scene, light_set = refining("local lights")
    m, n = 48 * 36, 1500
    first = [("MRCS", auto.mrcs_budget(0, n)), ("LIGHTCUTS", auto.lightcuts_budget(0, n))]
    rays = sum(auto.predicted_rays(s, b, m, n) for s, b in first)
    work = sum(auto.predicted_work(s, b, m, n) for s, b in first)
    assert 2.0 * rays < m * n <= 2.0 * work  # by rays alone AUTO would refine
    out = _auto(scene, light_set, target_error=0.02)
    ref = render(scene, RenderSettings(solver="BRUTE_FORCE", **light_set))
    np.testing.assert_array_equal(out.combined, ref.combined)
    assert "brute force" in out.stats.auto and out.stats.error_estimate == 0.0


def test_the_cost_model_weighs_what_a_refinement_counted():
    """work = Σ weight · count (core/auto.py's calibrated constants): Lightcuts' rays and its
    overhead per gather point (and per gather point and analytic emitter), MRCS's rays at their
    weight and its clustering, brute force's rays at 1; a refinement's predicted work from its
    budget is the same sum over its predicted counts."""
    assert auto.cost("BRUTE_FORCE", dict(rays=1000, points=10)) == 1000
    assert auto.cost("MRCS", dict(rays=1000, cluster=10 ** 6)) == pytest.approx(
        auto.RAY_COST["MRCS"] * 1000 + auto.CLUSTER_COST * 10 ** 6)
    lc = auto.cost("LIGHTCUTS", dict(rays=1000, bounds=500, points=10, emitter_points=20))
    assert lc == pytest.approx(auto.RAY_COST["LIGHTCUTS"] * 1000 + auto.BOUND_COST * 500
                               + auto.POINT_COST["LIGHTCUTS"] * 10 + auto.EMITTER_POINT_COST["LIGHTCUTS"] * 20)
    assert auto.RAY_COST["MRCS"] > 1.0 and auto.POINT_COST["LIGHTCUTS"] > 0  # dearer than a brute-force ray
    m, n, budget = 1000, 5000, auto.lightcuts_budget(0)
    assert auto.predicted_work("LIGHTCUTS", budget, m, n, 2) == pytest.approx(auto.cost(
        "LIGHTCUTS", dict(rays=auto.predicted_rays("LIGHTCUTS", budget, m, n), points=m, emitter_points=2 * m)))
