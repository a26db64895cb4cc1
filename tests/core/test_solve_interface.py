"""The solver interface (core/solve_context.py) and registry (core/solvers.py): one signature, one
table, no per-solver code in the pipeline."""
import dataclasses
import os
import subprocess
import sys

import numpy as np
import pytest

from core import solvers
from core.render import ray_offset, render
from core.scene import PointLights
from core.settings import RenderSettings
from core.solve_context import SolveContext

from scenes import Prepared, occluded_scene, plane_scene

ROOT = os.path.join(os.path.dirname(__file__), "..", "..")


def test_every_solver_is_registered_with_a_solve_and_its_settings():
    assert set(solvers.SOLVERS) == {"MRCS", "VISIBILITY_CLUSTERING", "LIGHTSLICE", "LIGHTCUTS", "BRUTE_FORCE", "AUTO"}
    fields = {f.name for f in dataclasses.fields(RenderSettings)}
    for key, info in solvers.SOLVERS.items():
        assert info.id == key and info.label and info.description and callable(info.solve)
        assert set(info.settings) <= fields
    assert solvers.SOLVERS["BRUTE_FORCE"].budget is None


def test_budgets_are_the_brute_force_shortcut():
    s = RenderSettings(rows=7, columns=11, visibility_clusters=13, slice_columns=17, cut_size=19)
    assert {k: i.budget(s) for k, i in solvers.SOLVERS.items() if i.budget} == {
        "MRCS": 18, "VISIBILITY_CLUSTERING": 13, "LIGHTSLICE": 17, "LIGHTCUTS": 19}
    scene = occluded_scene(18, 8)
    assert render(scene, RenderSettings(solver="MRCS", rows=7, columns=11)).stats.solver == "BRUTE_FORCE"
    assert render(scene, RenderSettings(solver="MRCS", rows=7, columns=10)).stats.solver == "MRCS"


@pytest.mark.parametrize("solver", sorted(solvers.SOLVERS))
def test_every_solve_takes_a_context_and_returns_radiance_and_warnings(solver):
    p = Prepared(occluded_scene(60, 12))
    calls = []
    ctx = p.context(seed=2, rows=10, columns=60, visibility_clusters=60, slices=1, global_clusters=60,
                    slice_columns=60)
    ctx = dataclasses.replace(ctx, progress=lambda f, m: calls.append((f, m)))
    res = solvers.SOLVERS[solver].solve(ctx)
    assert res.radiance.shape == (len(p.gp), 3) and res.radiance.dtype == np.float64
    assert res.warnings == []
    # a cluster (or column) per light: every solver is brute force here
    np.testing.assert_allclose(res.radiance, p.reference, rtol=1e-5, atol=1e-10)
    assert calls and calls[-1][0] == pytest.approx(1.0) and all(0 <= f <= 1 for f, _ in calls)


def test_render_calls_the_registered_solve_and_passes_its_warnings_on(monkeypatch):
    seen = {}

    def fake(ctx: SolveContext):
        seen["ctx"] = ctx
        return type("R", (), {"radiance": np.full((len(ctx.gp), 3), 0.25), "warnings": ["fake: a warning"]})()

    monkeypatch.setitem(solvers.SOLVERS, "MRCS", dataclasses.replace(solvers.SOLVERS["MRCS"], solve=fake))
    scene = occluded_scene(200, 8)
    out = render(scene, RenderSettings(solver="MRCS", rows=5, columns=9, seed=3))
    ctx = seen["ctx"]
    assert out.stats.solver == "MRCS" and "fake: a warning" in out.warnings
    assert ctx.settings.rows == 5 and ctx.streams.seed == 3 and ctx.stats is out.stats
    assert len(ctx.lights) == out.stats.lights == 200 and len(ctx.gp) == out.stats.gather_points
    assert ctx.scale == pytest.approx(scene.diagonal()) and ctx.delta == pytest.approx(ray_offset(scene))
    assert ctx.window.as_tuple() == out.window


def test_mrcs_warns_on_its_result_when_the_rows_see_no_light():
    # lights under the floor: the rows see none of them (tests/core/test_stress.py renders this)
    n = 30
    rng = np.random.default_rng(0)
    lights = PointLights(position=np.c_[rng.uniform(-2, 2, (n, 2)), -rng.uniform(0.1, 1, n)],
                         power=np.full((n, 3), 50.0))
    res = solvers.SOLVERS["MRCS"].solve(Prepared(plane_scene(8, point_lights=lights)).context(rows=4, columns=8))
    assert len(res.warnings) == 1 and "see none of the 30 lights" in res.warnings[0]


def test_the_registry_imports_neither_settings_nor_render():
    # core.settings imports the registry at module level: no cycle back
    code = ("import sys; import core.solvers, core.solve_context, core.streams; "
            "bad = [m for m in ('core.settings', 'core.render') if m in sys.modules]; "
            "sys.exit(f'imported {bad}' if bad else 0)")
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr + r.stdout
