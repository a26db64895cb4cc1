"""The automatic light budget (issue 11, part 2): light_budget = 0 gives each emitter its own
sample count from its solid angle and brightness (core.lights.auto_budgets)."""
import numpy as np
from test_analytic import plate_reference, plate_scene

from core import lights
from core.render import render
from core.scene import AREA_DISK, AREA_SQUARE, AreaLights, PointLights, SunLights
from core.settings import RenderSettings

from scenes import plane_scene


def two_area_lights(big=1.0, small=0.2):
    """Two square lights 1.5 m above the plane's centre, equally bright there (power ∝ area)."""
    m1, m2 = np.eye(4), np.eye(4)
    m1[:3, 3], m2[:3, 3] = [-1, 0, 1.5], [1, 0, 1.5]
    return plane_scene(res=8, area_lights=AreaLights(matrix=[m1, m2], shape=[AREA_SQUARE, AREA_DISK],
                                                     size=[[big, big], [small, small]],
                                                     power=[[30 * big ** 2] * 3, [30 * small ** 2 * np.pi / 4] * 3]))


def test_each_emitter_gets_its_own_budget():
    s = two_area_lights()
    s.world_color = np.float32([0.2, 0.2, 0.2])
    s.sun_lights = SunLights(direction=[[0.3, 0, -1]], strength=[[3] * 3], angle=[np.radians(0.5)])
    s.point_lights = PointLights(position=[[0, 1, 1]], power=[[50] * 3], radius=[0.05])
    b = lights.auto_budgets(s)
    k = dict(b["labels"])
    assert set(k) == {"area 0", "area 1", "sun 0", "point 0", "world"}
    assert all(lights.AUTO_MIN <= v <= lights.AUTO_FULL for v in k.values())
    assert k["area 0"] > k["area 1"]  # the larger light, as bright at the scene's centre
    assert k["world"] == lights.AUTO_FULL or k["world"] > max(k["area 0"], k["area 1"])
    out = render(s, RenderSettings(solver="BRUTE_FORCE", light_budget=0))
    assert not out.warnings and out.stats.lights == sum(k.values())
    ls = lights.build_light_set(s, 0, np.random.default_rng(0))
    assert dict(ls.budgets) == k
    # a fixed budget is the override: every emitter gets it, and no automatic choice is listed
    ls = lights.build_light_set(s, 32, np.random.default_rng(0))
    assert ls.budgets == () and len(ls) == 5 * 32


def test_the_brightest_emitter_keeps_the_fixed_default():
    s = two_area_lights(0.05, 0.05)  # two small lights: the angular term alone would give them ~30
    k = dict(lights.auto_budgets(s)["labels"])
    assert k["area 0"] == lights.AUTO_BASE  # the brighter one (the disk is π/4 as bright at the centre)
    assert k["area 1"] == round(lights.AUTO_BASE * np.sqrt(np.pi / 4))


def test_the_automatic_budget_resolves_the_penumbra_better_than_the_default():
    ref = plate_reference()[0]
    errs = {}
    for budget in (0, 64):
        img = render(plate_scene(), RenderSettings(solver="BRUTE_FORCE", light_budget=budget)).combined[..., 0]
        errs[budget] = float(np.linalg.norm(img - ref) / np.linalg.norm(ref))
    # measured: 0.87 % with the 218 samples chosen for the 0.4 m light, 4.2 % with 64
    assert errs[0] < 0.5 * errs[64], errs


def test_the_stats_list_each_emitters_samples():
    s = two_area_lights()
    s.world_color = np.float32([0.2, 0.2, 0.2])
    k = dict(lights.auto_budgets(s)["labels"])
    out = render(s, RenderSettings(solver="BRUTE_FORCE", light_budget=0))
    assert dict(out.stats.budgets) == k
    report = out.stats.report()
    for label, v in k.items():
        assert f"{label} {v}" in report
    ks = sorted(k.values())
    assert f"K auto {ks[0]}–{ks[-1]}" in out.stats.summary()
    fixed = render(s, RenderSettings(solver="BRUTE_FORCE", light_budget=32)).stats
    assert fixed.budgets == () and "K 32" in fixed.summary() and "32 samples per emitter" in fixed.report()


def test_many_emitters_of_a_kind_are_summarised_by_their_range():
    from core.stats import BUDGET_LINES, RenderStats
    st = RenderStats(light_budget=0, budgets=tuple((f"mesh {i}", 4 + i) for i in range(BUDGET_LINES + 2))
                     + (("world", 1024),))
    line = [x for x in st.report().splitlines() if "light budget" in x][0]
    assert f"{BUDGET_LINES + 2} mesh 4–{4 + BUDGET_LINES + 1}" in line and "world 1024" in line
    assert "K auto 4–1024" in st.summary()
