"""Lightcuts (issue 12: local lights without hot spots): core/light_tree.py and core/lightcuts.py.

Each light that matters at a slice of pixels is shaded on its own, the others in clusters by one
randomly drawn light each: unbiased, exact where the budget covers every light, no pixel of a
scene of hidden local lights brighter than brute force, and a per-pixel cost that follows the
lights that matter, not their number.
"""
import dataclasses
import os
import sys

import numpy as np
import pytest

from core import brdf, light_tree, lightcuts, matrix, shapes
from core.errors import RenderCancelled
from core.lights import LUMINANCE
from core.render import render
from core.scene import Camera, Materials, PointLights, Scene
from core.settings import RenderSettings

from scenes import Prepared, mixed_scene, occluded_scene

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "..", "examples", "scenes"))
import hall  # noqa: E402


def rel(a, b):
    return float(np.linalg.norm(a - b) / np.linalg.norm(b))


def niche_scene(cells=10, per_cell=4, res=48, seed=5) -> Scene:
    """A shelf of cells × cells open niches (1 m cubes, their partitions reaching the front) seen
    from the front, ``per_cell`` point lights inside each niche: every light lights its own niche
    and nothing else (the partitions hide it from every other niche, the open front faces nothing),
    so it reaches a few pixels only, and a light one partition away is bright there but hidden."""
    rng = np.random.default_rng(seed)
    w, t = 0.04, 1.0  # partition thickness, niche depth [m]
    meshes = [(*shapes.box((0, t, 0), (cells, t + 0.1, cells)), 0)]  # the back wall
    for k in range(cells + 1):
        meshes.append((*shapes.box((k - w / 2, 0, 0), (k + w / 2, t, cells)), 0))  # vertical partitions
        meshes.append((*shapes.box((0, 0, k - w / 2), (cells, t, k + w / 2)), 0))  # shelves
    v, tri, m = shapes.merge(meshes)
    cell = np.repeat(np.arange(cells * cells), per_cell)
    pos = np.stack([cell % cells + rng.uniform(0.15, 0.85, len(cell)), rng.uniform(0.3, 0.8, len(cell)),
                    cell // cells + rng.uniform(0.15, 0.85, len(cell))], 1)
    power = rng.uniform(1, 30, (len(cell), 1)) * np.array([[1.0, 0.8, 0.6]])
    cam = Camera.look_at((cells / 2, -3 * cells, cells / 2), (cells / 2, 0, cells / 2), fov_y=0.4)
    return Scene(vertices=v, triangles=tri, material_index=m,
                 materials=Materials([[0.7, 0.7, 0.7]], [[0, 0, 0]], ["shelf"]),
                 point_lights=PointLights(position=pos, power=power), camera=cam, resolution=(res, res))


@pytest.fixture(scope="module")
def niches():
    return Prepared(niche_scene())


@pytest.fixture(scope="module")
def occluded():
    return Prepared(occluded_scene(400, 32))


def solve(p, seed=0, **settings):
    return lightcuts.solve(p.context(seed, **settings))


# -- the tree and its bounds ---------------------------------------------------------------------

def test_the_tree_partitions_the_lights_and_sums_their_power():
    p = Prepared(mixed_scene(16))
    tree = light_tree.build(p.lights)
    assert sorted(tree.order) == list(range(len(p.lights)))
    inner = ~tree.leaf
    assert np.all(tree.start[tree.left[inner]] == tree.start[inner])
    assert np.all(tree.stop[tree.right[inner]] == tree.stop[inner])
    assert np.all(tree.stop[tree.left[inner]] == tree.start[tree.right[inner]])
    assert np.all(tree.stop[tree.leaf] - tree.start[tree.leaf] == 1)
    assert tree.power[tree.roots].sum() == pytest.approx(p.lights.power_luminance().sum(), rel=1e-12)
    assert tree.depth.max() <= int(np.ceil(np.log2(len(p.lights)))) + 1  # balanced (+1: the kinds' roots)
    # the positional and the directional lights are separate subtrees
    kinds = [set(p.lights.kind[tree.order[tree.start[r]:tree.stop[r]]] == 2) for r in tree.roots]
    assert sorted(map(sorted, kinds)) == [[False], [True]]


def test_bounds_hold_every_unshadowed_term_of_every_light_at_every_point_of_a_slice():
    p = Prepared(mixed_scene(20))  # point, area, sun-disc and world lights
    tree = light_tree.build(p.lights)
    labels = light_tree.make_slices(p.gp.position, p.gp.normal, p.scale, 8)
    sb = light_tree.slice_bounds(p.gp, labels)
    cut = light_tree.select_cut(tree, sb, np.zeros(len(sb)), 60)
    g, _ = matrix.geometry_term(p.gp.position, p.gp.normal, p.lights, exact=False)
    term = g * p.lights.power_luminance()[None] * (p.gp.albedo.max(1)[:, None] / np.pi)
    worst = 0.0
    for s, node, bound in zip(cut.slice_, cut.node, cut.bound):
        members = tree.order[tree.start[node]:tree.stop[node]]
        worst = max(worst, term[np.ix_(labels == s, members)].max() / bound if bound > 0 else 0.0)
    assert 0.1 < worst <= 1 + 1e-5


def glossy_scene(res=24, n_lights=300, seed=7) -> Scene:
    """The occluded scene with polished receivers: a dielectric plane (roughness 0.05, so α =
    0.0025: a highlight a fraction of a degree wide), a brushed metal box, and a coated one."""
    rng = np.random.default_rng(seed)
    v, t, m = shapes.merge([(*shapes.plane(6), 0), (*shapes.box((-0.5, -0.5, 0), (0.5, 0.5, 1)), 1),
                            (*shapes.box((1.0, 1.0, 0), (1.8, 1.8, 0.6)), 2)])
    pos = np.stack([rng.uniform(-3, 3, n_lights), rng.uniform(-3, 3, n_lights), rng.uniform(0.3, 3, n_lights)], 1)
    mats = Materials([[0.5, 0.5, 0.5], [0.9, 0.7, 0.4], [0.2, 0.3, 0.6]], np.zeros((3, 3)), ["floor", "metal", "coat"],
                     roughness=[0.05, 0.3, 0.5], metallic=[0.0, 1.0, 0.0], specular_f0=[0.04, 0.04, 0.04],
                     coat_weight=[0.0, 0.0, 1.0], coat_roughness=[0.03, 0.03, 0.1])
    return Scene(vertices=v, triangles=t, material_index=m, materials=mats,
                 point_lights=PointLights(position=pos, power=rng.uniform(1, 20, (n_lights, 3))),
                 camera=Camera.look_at([0, -6, 3], [0, 0, 0], fov_y=0.8), resolution=(res, res))


@pytest.mark.parametrize("fresnel_at_c_min", [False, True])
def test_glossy_bounds_hold_every_lobe_of_every_light_at_every_point_of_a_slice(fresnel_at_c_min, monkeypatch):
    # the GGX lobes' bound (light_tree.glossy_bound) over the node's cone of directions: every
    # element's f·G (Lambert, base lobe and coat, light by light) is at most its node's bound at its
    # slice, and the bound is not loose everywhere (the worst ratio is near 1: measured 0.9998 and
    # 0.995 on the first two scenes; the diffuse bound alone is exceeded 2834× and 54×), with the
    # Fresnel factors at their maxima or at each entry's smallest h·ω_o
    default = glossy_scene()
    default.materials.roughness[:], default.materials.metallic[:] = 0.5, 0  # Principled's defaults: the
    default.materials.coat_weight[:] = 0  # Fresnel factors' bound at the pair's smallest h·ω_o matters most
    monkeypatch.setattr(light_tree, "FRESNEL_AT_C_MIN", fresnel_at_c_min)
    for scene in (glossy_scene(), hall.build(400, 24, 18, glossy=True), default):
        p = Prepared(scene)
        assert p.gp.glossy
        tree = light_tree.build(p.lights)
        labels = light_tree.make_slices(p.gp.position, p.gp.normal, p.scale, 8)
        sb = light_tree.slice_bounds(p.gp, labels)
        cut = light_tree.select_cut(tree, sb, np.zeros(len(sb)), 120)
        g, seg = matrix.geometry_term(p.gp.position, p.gp.normal, p.lights, exact=False)
        every = np.arange(len(p.gp))
        term = sum(w * np.maximum(c, 0).max(1)[:, None] for w, c in matrix.lobes(p.gp, every, g, seg))
        term = term * p.lights.power_luminance()[None]
        worst = 0.0
        for s, node, bound in zip(cut.slice_, cut.node, cut.bound):
            members = tree.order[tree.start[node]:tree.stop[node]]
            worst = max(worst, term[np.ix_(labels == s, members)].max() / bound if bound > 0 else 0.0)
        assert 0.2 < worst <= 1 + 1e-4, worst


def test_the_glossy_bound_follows_the_lobe():
    # a node in the mirror direction of a slice's view bounds far more than the same node beside it,
    # and a node off the highlight is bounded near the diffuse part alone (a heuristic factor of the
    # F0 for every node, as before, would leave the two equal)
    p = Prepared(glossy_scene())
    tree = light_tree.build(p.lights)
    labels = light_tree.make_slices(p.gp.position, p.gp.normal, p.scale, 8)
    sb = light_tree.slice_bounds(p.gp, labels)
    leaves = np.flatnonzero(tree.leaf)
    fs = np.repeat(np.arange(len(sb)), len(leaves))
    fn = np.tile(leaves, len(sb))
    glossy = light_tree.glossy_bound(tree, sb, fs, fn).reshape(len(sb), len(leaves))
    floor = sb.glossy.k[:, 0] > 0  # the polished floor's slices (and the metal's)
    ratio = glossy[floor].max(1) / np.maximum(np.median(glossy[floor], 1), 1e-300)
    assert np.median(ratio) > 50, np.median(ratio)


def test_every_light_above_the_threshold_is_a_leaf_of_the_cut(niches):
    tree = light_tree.build(niches.lights)
    labels = light_tree.make_slices(niches.gp.position, niches.gp.normal, niches.scale, 16)
    sb = light_tree.slice_bounds(niches.gp, labels)
    threshold = np.full(len(sb), 1e-3)
    cut = light_tree.select_cut(tree, sb, threshold, 10_000)
    leaves = tree.leaf[cut.node]
    assert np.all(cut.bound[~leaves] <= threshold[cut.slice_[~leaves]])
    # any light's own bound above the threshold: it is a leaf of that slice's cut
    every = light_tree.node_bound(tree, sb, np.repeat(np.arange(len(sb)), len(tree)), np.tile(np.arange(len(tree)),
                                                                                             len(sb)))
    single = np.flatnonzero(tree.leaf)
    big = every.reshape(len(sb), len(tree))[:, single] > threshold[:, None]
    s, k = np.nonzero(big)
    in_cut = set(zip(cut.slice_[leaves].tolist(), cut.node[leaves].tolist()))
    assert len(s) and all((a, b) in in_cut for a, b in zip(s.tolist(), single[k].tolist()))


def test_representatives_are_drawn_with_the_probability_they_are_weighted_by():
    p = Prepared(mixed_scene(8))
    tree = light_tree.build(p.lights)
    labels = light_tree.make_slices(p.gp.position, p.gp.normal, p.scale, 8)
    sb = light_tree.slice_bounds(p.gp, labels)
    rng = np.random.default_rng(3)
    draws = 100_000
    for root in tree.roots:
        for with_importance in (False, True):
            args = (sb, np.zeros(draws, np.int64)) if with_importance else ()
            light, weight = light_tree.draw_representatives(tree, np.full(draws, root), rng, *args)
            members = tree.order[tree.start[root]:tree.stop[root]]
            # E[w · 1{j}] = 1 for every light of the node: each light's weight is 1/p_j
            mean = np.bincount(light, weights=weight, minlength=len(p.lights))[members] / draws
            count = np.bincount(light, minlength=len(p.lights))[members]
            se = mean / np.sqrt(np.maximum(count, 1))
            assert np.all(np.abs(mean - 1) < 5 * se + 1e-9), (mean.min(), mean.max())
    leaf = np.flatnonzero(tree.leaf)[:5]
    light, weight = light_tree.draw_representatives(tree, leaf, rng)
    assert np.array_equal(light, tree.light_of(leaf)) and np.all(weight == 1)


def test_slices_are_small_and_do_not_straddle_depth_edges():
    p = Prepared(hall.build(300, 40, 30))
    labels = light_tree.make_slices(p.gp.position, p.gp.normal, p.scale, 16)
    assert np.bincount(labels).max() <= 16
    for s in range(labels.max() + 1):
        pts = p.gp.position[labels == s]
        assert np.ptp(pts, axis=0).max() <= light_tree.SLICE_EXTENT * p.scale + 1e-6 or len(pts) == 1


def test_sharp_glossy_receivers_get_smaller_slices():
    # a slice holds at most the smallest size of its points: GLOSSY_SLICE_POINTS where it holds a
    # receiver with a GGX lobe sharper than SHARP_ALPHA, SLICE_POINTS elsewhere
    scene = glossy_scene(res=32)
    scene.materials.roughness[0] = 0.6  # a rough floor (α 0.36), the sharp metal and coated boxes
    p = Prepared(scene)
    sizes = lightcuts.slice_points(p.gp)
    sharp = sizes == lightcuts.GLOSSY_SLICE_POINTS
    coat_alpha = brdf.lobe_rows(p.gp.f0)[1]  # the coated box: base α 0.25, coat α 0.01
    assert np.array_equal(sharp, (p.gp.alpha < lightcuts.SHARP_ALPHA) | (coat_alpha > 0))
    assert np.any(p.gp.alpha[sharp] >= lightcuts.SHARP_ALPHA) and not np.all(sharp)
    labels = light_tree.make_slices(p.gp.position, p.gp.normal, p.scale, sizes, extent=1.0)  # sizes alone
    count = np.bincount(labels)
    holds_sharp = np.bincount(labels, weights=sharp) > 0
    assert count[holds_sharp].max() <= lightcuts.GLOSSY_SLICE_POINTS < count[~holds_sharp].max()
    assert count.max() <= lightcuts.SLICE_POINTS
    assert lightcuts.slice_points(Prepared(occluded_scene(20, 16)).gp) == lightcuts.SLICE_POINTS  # Lambert only
    rough = glossy_scene(res=16)
    rough.materials.roughness[:] = 0.5  # Principled's default roughness: α 0.25, no smaller slices
    rough.materials.coat_weight[:] = 0
    assert lightcuts.slice_points(Prepared(rough).gp) == lightcuts.SLICE_POINTS


# -- the solver ------------------------------------------------------------------------------------

def test_no_pixel_of_the_niches_is_brighter_than_brute_force(niches):
    # each light reaches its own niche only; lights one partition away are as near and hidden.
    # Every light whose bound exceeds a slice's threshold is shaded with its own ray, and the
    # clusters left are far and hidden: no pixel above brute force by more than 2 % of the mean
    # lit pixel (measured: 8e-16, exact to rounding, at every seed, with 78 nodes per cut of the 400
    # lights; with a budget of 40 the cuts of slices across niches no longer hold every near light
    # and the worst pixel is 30 % above)
    ref = niches.reference @ LUMINANCE
    lit = ref[ref > 0].mean()
    for seed in range(6):
        out = solve(niches, seed, cut_size=80, cut_error=0.02).radiance @ LUMINANCE
        assert np.max(out - ref) <= 0.02 * lit, (seed, np.max(out - ref) / lit)
    # the scene is one where a representative stands in for hidden lights: MRCS has hot spots
    mrcs = niches.mrcs(40, 80, seed=0).radiance @ LUMINANCE
    assert np.max(mrcs - ref) > 1.0 * lit


def test_unbiased_over_seeds(occluded):
    seeds = 40
    runs = np.array([solve(occluded, s, cut_size=40, cut_error=0.05).radiance for s in range(seeds)])
    ref = occluded.reference
    totals, total = runs.sum(1), ref.sum(0)
    mean, se = totals.mean(0), totals.std(0, ddof=1) / np.sqrt(seeds)
    assert np.all(np.abs(mean - total) < 4 * se + 1e-3 * total), (mean / total, se / total)
    # per pixel: the mean of 40 seeds is √40 times closer than one seed (a bias would floor it)
    single = np.mean([rel(r, ref) for r in runs])
    assert single > 0.02 and rel(runs.mean(0), ref) < 1.5 * single / np.sqrt(seeds)


def test_error_falls_as_the_budget_grows(occluded):
    errs = [np.mean([rel(solve(occluded, s, cut_size=k, cut_error=e).radiance, occluded.reference)
                     for s in range(4)]) for k, e in ((20, 0.1), (60, 0.03), (200, 0.005))]
    assert errs[0] > errs[1] > errs[2], errs


def test_equal_to_brute_force_when_the_budget_covers_every_light(occluded):
    n = len(occluded.lights)
    assert np.array_equal(solve(occluded, 1, cut_size=n).radiance, occluded.reference)
    # the cut machinery itself: a threshold of 0 and room for every light gives every light its
    # own node (or a node whose bound is 0, whose lights shade nothing there): exact
    for p in (occluded, Prepared(mixed_scene(16))):
        ctx = p.context(2)
        tree = light_tree.build(p.lights)
        labels = light_tree.make_slices(p.gp.position, p.gp.normal, p.scale, 16)
        sb = light_tree.slice_bounds(p.gp, labels)
        order, first = lightcuts._members(labels, len(sb))
        out, sizes, _ = lightcuts._cut_pass(ctx, tree, sb, order, first, np.zeros(len(sb)), len(p.lights),
                                            ctx.streams.representatives, None, 0, 1, "")
        np.testing.assert_allclose(out, p.reference, rtol=1e-9, atol=1e-12)
    # through the pipeline: brute force takes over, and says so
    s = occluded_scene(50, 12)
    out = render(s, RenderSettings(solver="LIGHTCUTS", cut_size=50))
    assert out.stats.solver == "BRUTE_FORCE"
    assert render(s, RenderSettings(solver="LIGHTCUTS", cut_size=49)).stats.solver == "LIGHTCUTS"


def test_batched_shading_is_shade_sum_tasks(monkeypatch):
    p = Prepared(mixed_scene(16))  # analytic emitters split across tasks too
    rng = np.random.default_rng(0)
    tasks = [(np.sort(rng.choice(len(p.gp), rng.integers(1, 30), replace=False)),
              p.lights.subset(np.sort(rng.choice(len(p.lights), rng.integers(1, 60), replace=False))))
             for _ in range(40)]
    monkeypatch.setattr(lightcuts, "BATCH_ELEMENTS", 3000)
    a = matrix.shade_sum_tasks(p.gp, tasks, p.tracer, p.delta)
    b = lightcuts.shade_slices(p.gp, tasks, p.tracer, p.delta)
    assert np.array_equal(a, b)


def test_analytic_emitters_agree_with_brute_force():
    p = Prepared(mixed_scene(24))
    errs = [rel(solve(p, s, cut_size=60, cut_error=0.01).radiance, p.reference) for s in range(3)]
    assert np.mean(errs) < 0.05, errs


def test_cost_per_gather_point_grows_sublinearly_with_the_lights():
    # the same hall with 1k, 10k and 100k lights of the same total power, at the same relative
    # error bound and a budget that never binds: shadow rays and bound evaluations per gather point
    # (measured: 352, 588, 763 rays and 362, 570, 662 bounds: 100× the lights cost 2.2× the rays)
    costs = {}
    for n in (1000, 10_000, 100_000):
        out = render(hall.build(n, 24, 18), RenderSettings(solver="LIGHTCUTS", cut_size=n - 1, cut_error=0.01))
        st = out.stats
        assert st.solver == "LIGHTCUTS" and st.lights == n
        costs[n] = (st.rays_cast / st.gather_points, st.bound_evaluations / st.gather_points)
    rays = {n: c[0] for n, c in costs.items()}
    work = {n: c[0] + c[1] for n, c in costs.items()}
    assert rays[100_000] < 10 * rays[1000] and rays[100_000] < 3 * rays[10_000], costs
    assert work[100_000] < 10 * work[1000], costs  # √100 = 10: well below linear (100×)


def test_stats_progress_and_determinism():
    s = occluded_scene(300, 16)
    calls = []
    a = render(s, RenderSettings(solver="LIGHTCUTS", cut_size=60, threads=1, seed=4),
               progress=lambda f, m: calls.append(f))
    b = render(s, RenderSettings(solver="LIGHTCUTS", cut_size=60, threads=2, seed=4))
    c = render(s, RenderSettings(solver="LIGHTCUTS", cut_size=60, seed=5))
    assert np.array_equal(a.combined, b.combined) and not np.array_equal(a.combined, c.combined)
    st = a.stats
    assert st.solver == "LIGHTCUTS" and st.rows > 0 and 0 < st.clusters <= 60
    assert "slices" in st.summary() and "nodes per cut" in st.summary()
    assert {"tree", "pilot", "columns"} <= set(st.phase_seconds)
    assert 0 < st.rays_cast <= st.gather_points * (60 + lightcuts.PILOT_SIZE)
    assert calls == sorted(calls) and calls[-1] == pytest.approx(1.0)


def test_cancel_is_polled_while_cutting(monkeypatch):
    # Esc while the first cut is refined stops there, before any shadow ray of the solve
    state = {"cutting": False, "shading": False}
    select, shade = light_tree.select_cut, lightcuts.shade_slices

    def cutting(*a, **k):
        state["cutting"] = True
        return select(*a, **k)

    def shading(*a, **k):
        state["shading"] = True
        return shade(*a, **k)

    monkeypatch.setattr(light_tree, "select_cut", cutting)
    monkeypatch.setattr(lightcuts, "shade_slices", shading)
    with pytest.raises(RenderCancelled):
        render(occluded_scene(300, 16), RenderSettings(solver="LIGHTCUTS", cut_size=60),
               cancelled=lambda: state["cutting"])
    assert state["cutting"] and not state["shading"]


def test_preview_and_no_lit_pixels():
    p = Prepared(occluded_scene(200, 16))
    seen = []
    ctx = dataclasses.replace(p.context(0, cut_size=40), preview=lambda r: seen.append(r.copy()))
    monkey = matrix.Throttle.__init__.__defaults__
    try:
        matrix.Throttle.__init__.__defaults__ = (0.0,)
        res = lightcuts.solve(ctx)
    finally:
        matrix.Throttle.__init__.__defaults__ = monkey
    assert seen and np.array_equal(seen[-1], res.radiance)
    assert res.warnings == [] and np.all(np.isfinite(res.radiance))


def test_the_tree_is_built_once_per_light_set(monkeypatch):
    calls = []
    build = light_tree.build
    monkeypatch.setattr(light_tree, "build", lambda *a, **k: calls.append(1) or build(*a, **k))
    out = render(occluded_scene(200, 12), RenderSettings(solver="LIGHTCUTS", cut_size=40, pixel_samples=3))
    assert out.stats.passes == 3 and len(calls) == 1  # the passes share the light set, so its tree
    p = Prepared(occluded_scene(200, 12))
    first = solve(p, 0, cut_size=40).radiance
    assert len(calls) == 2 and np.array_equal(solve(p, 0, cut_size=40).radiance, first) and len(calls) == 2
    p.lights.intensity *= 2  # the same object, other lights: a new tree
    assert np.allclose(solve(p, 0, cut_size=40).radiance, 2 * first) and len(calls) == 3


def test_column_locality_is_the_energy_weighted_reach_of_the_lights():
    r = 10
    rho = np.zeros((4, 3 * r), np.float32)
    by_row = rho.reshape(4, r, 3)
    by_row[0, :, 0] = 1.0  # the same on every row: reach 1, energy 10
    by_row[1, :2, :] = 5.0  # the same on 2 rows of 10: reach 0.2, energy 30
    by_row[2, :5, 1] = [4, 1, 1, 1, 1]  # on 5 rows, but mostly on one: reach 8² / (10 · 20) = 0.32, energy 8
    # light 3 reaches nothing (energy 0: no weight)
    expected = (10 * 1.0 + 30 * 0.2 + 8 * 0.32) / 48
    assert lightcuts.column_locality(rho) == pytest.approx(expected, rel=1e-12)
    assert lightcuts.column_locality(rho, chunk=1) == pytest.approx(expected, rel=1e-12)  # chunks change nothing
    assert lightcuts.column_locality(np.zeros((4, 3 * r), np.float32)) == 1.0  # no light seen: no evidence
    assert lightcuts.column_locality(np.zeros((0, 0), np.float32)) == 1.0


def test_directional_share_is_the_directional_lights_share_of_the_rows_energy():
    from core.lights import DIRECTIONAL
    lights = Prepared(mixed_scene(16)).lights
    kinds = np.unique(lights.kind)
    assert DIRECTIONAL in kinds and len(kinds) > 1  # the mixed scene has both
    rng = np.random.default_rng(1)
    rho = rng.uniform(0, 1, (len(lights), 3 * 7)).astype(np.float32)
    e = rho.sum(1, dtype=np.float64)
    expected = e[lights.kind == DIRECTIONAL].sum() / e.sum()
    assert lightcuts.directional_share(rho, lights) == pytest.approx(expected, rel=1e-12)
    assert lightcuts.directional_share(rho, lights, chunk=3) == pytest.approx(expected, rel=1e-12)
    assert lightcuts.directional_share(np.zeros_like(rho), lights) == 0.0


def test_column_locality_separates_the_hall_from_an_open_room():
    """Measured on real reduced matrices: the hall's lights (hidden between blocks) reach a small
    share of its rows; as many lights high over an empty floor light all of it nearly alike."""
    def locality(scene):
        p = Prepared(scene)
        rows = np.linspace(0, len(p.gp) - 1, 200).astype(np.int64)
        rho = matrix.reduced_matrix(p.gp.subset(rows), p.lights, p.tracer, p.delta)
        return lightcuts.column_locality(rho)
    rng = np.random.default_rng(3)
    v, tri, m = shapes.merge([(*shapes.box((-10, -10, -0.1), (10, 10, 0)), 0)])
    pos = np.c_[rng.uniform(-8, 8, (2000, 2)), rng.uniform(20, 30, 2000)]
    open_room = Scene(vertices=v, triangles=tri, material_index=m,
                      materials=Materials([[0.7, 0.7, 0.7]], [[0, 0, 0]], ["floor"]),
                      point_lights=PointLights(position=pos, power=np.full((2000, 3), 5.0)),
                      camera=Camera.look_at((0, -12, 8), (0, 0, 0), fov_y=0.9), resolution=(48, 36))
    local, spread = locality(hall.build(2000, 48, 36)), locality(open_room)
    assert local < 0.1 and spread > 0.8, (local, spread)


def test_the_image_does_not_depend_on_the_chunks_of_slices(occluded, monkeypatch):
    # the next chunk's cut and draws overlap this chunk's shading; the draws come from the stream
    # chunk after chunk, so one chunk or one slice per chunk gives the same image bit for bit
    monkeypatch.setattr(lightcuts, "CUT_CHUNKS", 1)
    whole = solve(occluded, 3, cut_size=40, cut_error=0.02)
    monkeypatch.setattr(lightcuts, "CUT_CHUNKS", 10_000)
    monkeypatch.setattr(lightcuts, "CUT_CHUNK_SLICES", 1)
    sliced = solve(occluded, 3, cut_size=40, cut_error=0.02)
    assert len(whole.cut_size) > 1 and np.array_equal(whole.cut_size, sliced.cut_size)
    assert np.array_equal(whole.radiance, sliced.radiance)
