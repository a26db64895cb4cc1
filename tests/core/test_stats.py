"""The stats line's phase breakdown: every phase a render ran, in order, each with its wall time,
and an outside phase (the add-on's export) put first and counted in the total."""
import re

from core.render import render
from core.settings import RenderSettings
from core.stats import RenderStats

from scenes import occluded_scene


def _breakdown(summary):
    """{phase label: seconds} and the total from '<solver> <t> s (<label> <t>, ...) | ...'."""
    m = re.match(r"(\w+) ([\d.]+) s \(([^)]*)\)", summary)
    assert m, summary
    phases = dict((label, float(t)) for label, t in (p.rsplit(" ", 1) for p in m.group(3).split(", ")))
    return float(m.group(2)), phases


def test_the_summary_breaks_an_mrcs_render_into_its_phases():
    out = render(occluded_scene(n_lights=200, res=24), RenderSettings(solver="MRCS", rows=20, columns=40))
    st = out.stats
    total, phases = _breakdown(st.summary())
    assert list(phases)[:2] == ["setup", "lights"]  # in the order they ran
    assert {"lights", "gather", "rows", "clustering", "columns", "film"} <= set(phases)
    assert "cluster" in st.phase_seconds  # the key stays; only the label says "clustering"
    assert len(phases) == len(st.phase_seconds)
    # each shown time is its phase's, rounded; together they make up the total
    for key, seconds in st.phase_seconds.items():
        label = {"cluster": "clustering"}.get(key, key)
        assert abs(phases[label] - seconds) <= 0.005 + 1e-9
    assert abs(sum(st.phase_seconds.values()) - st.total_seconds) < 1e-12
    assert abs(total - st.total_seconds) <= 0.005 + 1e-9


def test_an_outside_phase_comes_first_and_counts_in_the_total():
    st = RenderStats(solver="MRCS")
    st.phase_seconds.update(gather=0.25, rows=1.5)
    st.add_phase("export", 0.75, first=True)
    assert list(st.phase_seconds) == ["export", "gather", "rows"]
    assert st.total_seconds == 2.5
    assert st.summary().startswith("MRCS 2.50 s (export 0.75, gather 0.25, rows 1.50) | ")
    st.add_phase("export", 0.25, first=True)  # added to, still first
    assert list(st.phase_seconds) == ["export", "gather", "rows"] and st.phase_seconds["export"] == 1.0
    st.add_phase("film", 120.0)  # later, at the end; long phases with fewer decimals
    assert "rows 1.50, film 120)" in st.summary()
