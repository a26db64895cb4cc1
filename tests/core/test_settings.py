"""core.settings: each setting declared once; RenderSettings, validate() and the panels' rows from it."""
import dataclasses
import math
import pickle

import pytest

from core import settings as S
from core.settings import SETTING, SETTINGS, RenderSettings
from core.solvers import DEFAULT_SOLVER, SOLVERS

# scene.rowcol is a stable interface for batch scripts: these names, types and defaults do not change.
# Two sanctioned changes, both on 2026-12-15 (README, migration notes): light_budget's default went
# from 64 to 0, automatic (issue 11), and the default solver became AUTO, was "MRCS" (issue 13).
STABLE = {
    "solver": (str, "AUTO"), "rows": (int, 300), "columns": (int, 900), "visibility_clusters": (int, 300),
    "slices": (int, 300), "slice_neighbors": (int, 8), "global_clusters": (int, 300),
    "slice_columns": (int, 900), "light_budget": (int, 0), "environment_lights": (int, 1024),
    "pixel_samples": (int, 1), "seed": (int, 0), "threads": (int, 0), "indirect_bounces": (int, 0),
    "vpl_count": (int, 10000), "clamp": (float, 0.01), "temporal": (str, "PER_FRAME"), "frame_chunk": (int, 8),
}
NUMERIC = [s for s in SETTINGS if s.items is None and s.type is not bool]


def test_the_dataclass_is_the_declarations():
    fields = dataclasses.fields(RenderSettings)
    assert [f.name for f in fields] == [s.name for s in SETTINGS]
    assert [(f.type, f.default) for f in fields] == [(s.type, s.default) for s in SETTINGS]
    s = RenderSettings()
    assert all(getattr(s, d.name) == d.default for d in SETTINGS)
    assert RenderSettings(rows=5).rows == 5 and RenderSettings(rows=5) != s
    assert RenderSettings(clamp=0.5, solver="LIGHTSLICE") == RenderSettings(solver="LIGHTSLICE", clamp=0.5)
    assert pickle.loads(pickle.dumps(s)) == s and RenderSettings.__module__ == "core.settings"
    assert all(d.name in RenderSettings.__doc__ for d in SETTINGS)


def test_the_stable_interface_is_unchanged():
    # new settings may be added; none of these may be renamed, retyped, given another default or hidden
    exposed = {s.name: (s.type, s.default) for s in S.EXPOSED}
    assert {name: exposed.get(name) for name in STABLE} == STABLE
    assert [s.name for s in S.EXPOSED if s.name in STABLE] == list(STABLE)  # their order too
    assert [s.name for s in SETTINGS if not s.exposed] == ["chunk_rays"]
    assert RenderSettings().chunk_rays == 1 << 18


def test_declarations_are_consistent():
    assert len(SETTING) == len(SETTINGS)
    for s in SETTINGS:
        assert s.type in (int, float, str, bool), s.name
        assert isinstance(s.default, s.type) and (s.type is bool) == isinstance(s.default, bool), s.name
        assert s.label and len(s.tooltip) > 40, s.name
        assert s.problem(s.default) is None, s.name
        if s.type is bool:  # a checkbox: no bounds, and only True or False
            assert s.min is s.max is s.soft_min is s.soft_max is s.step is s.items is None, s.name
            assert s.problem(not s.default) is None and s.problem(1) and s.problem("yes"), s.name
            continue
        if s.type is str:
            assert s.items and all(len(item) == 3 for item in s.items), s.name
            continue
        lo = -math.inf if s.min is None else s.min
        hi = math.inf if s.max is None else s.max
        soft_lo = lo if s.soft_min is None else s.soft_min
        soft_hi = hi if s.soft_max is None else s.soft_max
        assert lo <= soft_lo <= s.default <= soft_hi <= hi, s.name
        if s.type is int:
            assert s.step is s.precision is s.subtype is None, s.name
            assert all(isinstance(b, int) for b in (s.min, s.max, s.soft_min, s.soft_max) if b is not None)
            # Blender's IntProperty holds a 32-bit int
            assert -2 ** 31 <= lo and (s.max is None or s.max < 2 ** 31), s.name
        if s.exposed:
            assert s.panel in S.PANELS, s.name
        else:
            assert s.panel is None and s.active_when is None, s.name
        if s.active_when is not None:
            other = SETTING[s.active_when]
            assert other.panel == s.panel and other.order < s.order and other.active_when is None, s.name
    for panel in S.PANELS:
        fixed = [s for s in SETTINGS if s.panel == panel and s.name not in S._SOLVER_READS]
        assert fixed, panel
        assert len({s.order for s in fixed}) == len(fixed), f"two settings share a place in {panel}"


def test_the_solver_enum_is_the_registry():
    solver = SETTING["solver"]
    assert solver.type is str and solver.default == "AUTO" and solver.panel == S.SAMPLING
    assert solver.items == tuple((i.id, i.label, i.description) for i in SOLVERS.values())
    assert [item[0] for item in solver.items] == list(SOLVERS)
    for info in SOLVERS.values():
        assert RenderSettings(solver=info.id).validate() == []


@pytest.mark.parametrize("solver", list(SOLVERS))
def test_every_solver_reads_declared_sampling_settings(solver):
    info = SOLVERS[solver]
    assert len(set(info.settings)) == len(info.settings)
    for name in info.settings:
        assert name in SETTING, f"{solver} reads {name!r}, which is not declared"
        s = SETTING[name]
        assert s.exposed and s.panel == S.SAMPLING and s.type is not str, name


def test_every_sampling_setting_is_drawn_by_some_solver_or_is_common_to_all():
    sampling = {s.name for s in SETTINGS if s.panel == S.SAMPLING}
    assert sampling == S._SOLVER_READS | {"solver", "pixel_samples", "adaptive_samples", "adaptive_threshold"}


def test_defaults_and_bounds_are_accepted():
    assert RenderSettings().validate() == []
    for s in NUMERIC:
        for value in (s.min, s.max, s.soft_min, s.soft_max):
            if value is not None:
                assert RenderSettings(**{s.name: value}).validate() == [], (s.name, value)


@pytest.mark.parametrize("s", [s for s in NUMERIC if s.min is not None or s.max is not None], ids=lambda s: s.name)
def test_out_of_range_is_refused_with_the_allowed_range(s):
    step = 1 if s.type is int else 1e-3
    outside = [v for v in ((s.min - step) if s.min is not None else None,
                           (s.max + step) if s.max is not None else None) if v is not None]
    for value in outside:
        problems = RenderSettings(**{s.name: value}).validate()
        assert len(problems) == 1, problems
        p = problems[0]
        assert p.startswith(f"{s.name} = {value!r} ") and "outside" in p, p
        assert (s.min is None or f"[{S._number(s.min)}," in p) and (s.max is None or f" {S._number(s.max)}]" in p), p


def test_messages_read_like_before():
    assert RenderSettings(rows=0).validate() == ["rows = 0 is outside [1, 1000000]"]
    assert RenderSettings(clamp=1.5).validate() == ["clamp = 1.5 is outside [0, 1]"]
    assert RenderSettings(seed=-1).validate() == ["seed = -1 is outside [0, ∞)"]
    assert RenderSettings(rows="many").validate() == ["rows = 'many' is not an integer in [1, 1000000]"]
    assert RenderSettings(solver="NOPE").validate() == [
        "unknown solver 'NOPE'; choose one of " + ", ".join(SOLVERS)]


@pytest.mark.parametrize("s", NUMERIC, ids=lambda s: s.name)
@pytest.mark.parametrize("value", [True, False, None, "1", [1], 1 + 0j])
def test_wrong_types_and_bools_are_refused(s, value):
    problems = RenderSettings(**{s.name: value}).validate()
    assert len(problems) == 1 and problems[0].startswith(f"{s.name} = {value!r} is not "), problems


@pytest.mark.parametrize("s", [s for s in NUMERIC if s.type is int], ids=lambda s: s.name)
def test_integer_settings_refuse_floats(s):
    assert RenderSettings(**{s.name: float(s.default)}).validate()


@pytest.mark.parametrize("s", [s for s in NUMERIC if s.type is float], ids=lambda s: s.name)
def test_float_settings_take_ints_and_refuse_nan(s):
    assert RenderSettings(**{s.name: int(s.min)}).validate() == []
    for value in (math.nan, math.inf, -math.inf):
        assert RenderSettings(**{s.name: value}).validate(), value


@pytest.mark.parametrize("value", ["NOPE", "mrcs", "", None, 1, ["MRCS"], ("MRCS",)])
def test_unknown_solvers_are_refused(value):
    problems = RenderSettings(solver=value).validate()
    assert len(problems) == 1 and problems[0].startswith(f"unknown solver {value!r}; choose one of ")
    assert all(i in problems[0] for i in SOLVERS)


def test_every_problem_is_listed():
    problems = RenderSettings(rows=0, solver="NOPE", clamp=-1.0, threads=True).validate()
    assert len(problems) == 4
    assert [p.split()[0] for p in problems] == ["unknown", "rows", "threads", "clamp"]  # declared order


# -- the panels ----------------------------------------------------------------------------------

def _names(groups):
    return [name for _, names in groups for name in names]


@pytest.mark.parametrize("solver", list(SOLVERS))
def test_sampling_shows_the_solver_then_its_settings_then_pixel_samples(solver):
    groups = S.panel_groups(S.SAMPLING, RenderSettings(solver=solver))
    info = SOLVERS[solver]
    assert groups[0] == (True, ("solver",))
    # as Cycles' samples, in Sampling, for every solver; the adaptive threshold greyed out while adaptive is off
    assert groups[-2:] == [(True, ("pixel_samples", "adaptive_samples")), (False, ("adaptive_threshold",))]
    if info.settings:
        assert groups[1:-2] == [(True, info.settings)]
    else:  # nothing of its own: the default solver's settings, greyed out
        assert groups[1:-2] == [(False, SOLVERS[DEFAULT_SOLVER].settings)]
    on = S.panel_groups(S.SAMPLING, RenderSettings(solver=solver, adaptive_samples=True))
    assert on[-1] == (True, ("adaptive_threshold",))


def test_sampling_copes_with_an_unknown_solver():
    groups = S.panel_groups(S.SAMPLING, RenderSettings(solver="NOPE"))
    assert groups == [(True, ("solver",)), (True, SOLVERS[DEFAULT_SOLVER].settings),
                      (True, ("pixel_samples", "adaptive_samples")), (False, ("adaptive_threshold",))]


def test_other_panels_show_their_settings_in_declared_order():
    for panel in (S.LIGHTS, S.INDIRECT, S.PERFORMANCE):
        declared = sorted((s for s in SETTINGS if s.panel == panel), key=lambda s: s.order)
        assert _names(S.panel_groups(panel, RenderSettings())) == [s.name for s in declared]
    assert _names(S.panel_groups(S.LIGHTS, RenderSettings())) == ["light_budget", "environment_lights"]
    assert _names(S.panel_groups(S.PERFORMANCE, RenderSettings())) == ["threads", "seed"]


def test_indirect_greys_out_vpls_without_bounces():
    assert S.panel_groups(S.INDIRECT, RenderSettings(indirect_bounces=0)) == [
        (True, ("indirect_bounces",)), (False, ("vpl_count", "clamp", "clamp_compensation"))]
    assert S.panel_groups(S.INDIRECT, RenderSettings(indirect_bounces=2)) == [
        (True, ("indirect_bounces",)), (True, ("vpl_count", "clamp", "clamp_compensation"))]


def test_every_exposed_setting_is_drawn_once_somewhere():
    drawn = []
    for panel in S.PANELS:
        drawn += [n for n in _names(S.panel_groups(panel, RenderSettings())) if n not in S._SOLVER_READS]
    for info in SOLVERS.values():
        drawn += [n for n in info.settings if n not in drawn]
    assert sorted(drawn) == sorted(s.name for s in S.EXPOSED)
