"""Visibility clustering and LightSlice against brute force and MRCS (issue: the two solvers beyond MRCS)."""
import numpy as np
import pytest

from core import clustering, lightslice, matrix
from core import visibility_clustering as vc
from core.render import render
from core.scene import Materials, PointLights
from core.settings import RenderSettings

from scenes import Prepared, mixed_scene, occluded_scene, plane_scene


def rel(a, b):
    return float(np.linalg.norm(a - b) / np.linalg.norm(b))


@pytest.fixture(scope="module")
def occluded():
    return Prepared(occluded_scene(300, 32))


# -- visibility clustering ------------------------------------------------------------------------

@pytest.mark.parametrize("clusters", [1, 7, 60])
def test_visibility_clustering_is_exact_without_occluders(clusters):
    rng = np.random.default_rng(4)
    n = 200
    pos = np.stack([rng.uniform(-3, 3, n), rng.uniform(-3, 3, n), rng.uniform(0.5, 3, n)], 1)
    s = Prepared(plane_scene(res=24, point_lights=PointLights(position=pos, power=rng.uniform(1, 30, (n, 3)))))
    res = s.vc(20, clusters, seed=1)
    # nothing is occluded, so sharing visibility costs nothing and no split is needed
    assert res.cost == 0 and 1 <= len(res.representatives) <= clusters
    np.testing.assert_allclose(res.radiance, s.reference, rtol=1e-5, atol=1e-10)


def test_visibility_clustering_equals_brute_force_with_singleton_clusters(occluded):
    res = occluded.vc(20, len(occluded.lights), seed=2)
    np.testing.assert_allclose(res.radiance, occluded.reference, rtol=1e-5, atol=1e-10)


def test_visibility_cost_matches_direct_evaluation(occluded):
    gp = occluded.gp.subset(np.arange(0, len(occluded.gp), 40))
    S, V = vc.rows_split(gp, occluded.lights, occluded.tracer, occluded.delta)
    assert 0 < V.mean() < 1  # the box shadows some of these rows
    t = vc.RowTerms.from_rows(S, V)
    rng = np.random.default_rng(0)
    for _ in range(5):
        m = np.sort(rng.choice(len(occluded.lights), size=25, replace=False))
        assert vc.cluster_cost(t, m) == pytest.approx(vc.direct_cost(S, V, m), rel=1e-9, abs=1e-12)


def test_split_costs_equal_each_side_cluster_cost(occluded, monkeypatch):
    """The prefix-sum split costs (chunked: several chunks of split points and of prefix sums)
    are the cost of each side evaluated on its own, at every split point."""
    gp = occluded.gp.subset(np.arange(0, len(occluded.gp), 40))
    S, V = vc.rows_split(gp, occluded.lights, occluded.tracer, occluded.delta)
    monkeypatch.setattr(vc, "TERM_CHUNK", 37)
    t = vc.RowTerms.from_rows(S, V)
    monkeypatch.setattr(vc, "SPLIT_CHUNK", 29)
    order = np.random.default_rng(3).permutation(len(occluded.lights))[:120]
    cl, cr = vc._split_costs(t, order)
    for s in (0, 7, 60, 118):
        assert cl[s] == pytest.approx(vc.cluster_cost(t, order[:s + 1]), rel=1e-9, abs=1e-12)
        assert cr[s] == pytest.approx(vc.cluster_cost(t, order[s + 1:]), rel=1e-9, abs=1e-12)
    x = np.random.default_rng(4).random((3000, 400))  # chunks of 327 rows
    y = x.copy()
    clustering.prefix_sums(y)
    np.testing.assert_array_equal(y, np.cumsum(x, 0))  # the same sums in the same order


def _dense_clustered_shading(gp, lights, labels, reps, tracer, delta):
    """The definition with every light shaded at every gather point: cluster sums of S by
    reduceat over the members in cluster order, a ray to the representative where a sum is
    positive, Σ_C V_{i,k(C)} Σ_{j∈C} S_ij."""
    order = np.argsort(labels, kind="stable")
    sl = lights.subset(order)
    start = np.r_[0, np.flatnonzero(np.diff(labels[order])) + 1]
    pos, nrm, off = gp.position, gp.normal, gp.offset_normal
    g, seg = matrix.geometry_term(pos, nrm, sl)
    cs = np.zeros((len(gp), len(start), 3))
    for weight, colour in matrix.lobes(gp, np.arange(len(gp)), g, seg):
        for c in range(3):
            cs[:, :, c] += colour[:, None, c] * np.add.reduceat(weight * sl.intensity[None, :, c], start, axis=1)
    _, seg = matrix.geometry_term(pos, nrm, lights.subset(reps[labels[order][start]]), exact=False)
    idx = np.flatnonzero(np.any(cs > 0, axis=2).reshape(-1))
    vis = np.ones(cs.shape[0] * cs.shape[1], bool)
    vis[idx[matrix.occluded_here(tracer, pos, off, seg, idx, delta)]] = False
    return np.einsum("bkc,bk->bc", cs, vis.reshape(cs.shape[:2])), cs


def _glossy_mixed_scene():
    s = mixed_scene(20)
    s.materials = Materials([[0.7, 0.6, 0.5]], [[0, 0, 0]], ["m"], roughness=[0.3], metallic=[0.4],
                            specular_f0=[0.04])
    return s


@pytest.mark.parametrize("make", [lambda: occluded_scene(300, 24), _glossy_mixed_scene])
def test_clustered_shading_of_the_visible_clusters_equals_shading_every_light(make, monkeypatch):
    """Shading only the clusters whose representative a tile of gather points sees gives the
    image of shading every light, bit for bit, with tiles and pieces far smaller than the scene
    or whole blocks (where most clusters are seen), and shades fewer terms; every cluster sum it
    leaves out is at a point that cannot see it."""
    s = Prepared(make(), budget=8)
    n = len(s.lights)
    rng = np.random.default_rng(5)
    terms = vc.RowTerms.from_rows(*vc.rows_split(s.gp.subset(np.arange(0, len(s.gp), 7)), s.lights, s.tracer,
                                                 s.delta))
    labels = vc.cluster_visibility(terms, 25, vc.split_features(s.lights, s.scale), rng)
    reps = vc.pick_representatives(terms, labels, s.lights, rng)
    ref, cs = _dense_clustered_shading(s.gp, s.lights, labels, reps, s.tracer, s.delta)
    assert ref.max() > 0
    for tile, elements, dense in ((vc.TILE_POINTS, matrix.BLOCK_ELEMENTS, 2.0), (3, 40, 2.0), (3, 400, 0.0),
                                  (vc.TILE_POINTS, matrix.BLOCK_ELEMENTS, 0.0)):
        monkeypatch.setattr(vc, "TILE_POINTS", tile)
        monkeypatch.setattr(vc, "TILE_ELEMENTS", 1)
        monkeypatch.setattr(vc, "DENSE_SHARE", dense)  # 2: always small tiles, 0: always blocks
        out, shaded = vc.shade_with_clustered_visibility(s.gp, s.lights, labels, reps, s.tracer, s.delta,
                                                         block_elements=elements)
        np.testing.assert_array_equal(out, ref)
        assert 0 < shaded <= len(s.gp) * n and (dense == 0 or shaded < len(s.gp) * n)
    # the bound never rules out a cluster that shades a point
    order = np.argsort(labels, kind="stable")
    start = np.r_[0, np.flatnonzero(np.diff(labels[order])) + 1]
    bound = vc.ClusterBounds(s.lights.subset(order), start, np.diff(np.r_[start, n]))
    lit = bound.maybe_lit(s.gp.position, s.gp.normal, s.delta)
    assert np.all(lit[np.any(cs > 0, axis=2)])


def test_cluster_bounds_rule_out_clusters_below_the_tangent_plane():
    """Lights all under a receiver's plane (or directions below it) cannot shade it; above, or
    one light of the cluster above, they may."""
    from core.lights import DIRECTIONAL, LightSet
    pos = np.float32([[0, 0, -1], [1, 0, -2], [0, 0, -1], [0, 0, 3], [0.6, 0, -0.8], [0, 0.6, 0.8]])
    kind = np.zeros(6, np.int8)
    kind[4:] = DIRECTIONAL
    lights = LightSet.make(kind, pos, np.ones((6, 3)))
    bound = vc.ClusterBounds(lights, np.array([0, 2, 4, 5]), np.array([2, 2, 1, 1]))
    lit = bound.maybe_lit(np.float32([[0, 0, 0], [0, 0, -5]]), np.float32([[0, 0, 1], [0, 0, 1]]), 1e-4)
    np.testing.assert_array_equal(lit, [[False, True, False, True], [True, True, False, True]])


def test_visibility_clustering_error_falls_with_clusters(occluded):
    errs = [np.mean([rel(occluded.vc(30, c, s).radiance, occluded.reference) for s in range(3)])
            for c in (2, 20, 100)]
    assert errs[0] > errs[1] > errs[2], errs


# -- LightSlice -----------------------------------------------------------------------------------

def test_lightslice_with_one_slice_is_mrcs_with_one_row(occluded):
    a = occluded.ls(1, 0, 40, 40, seed=5)
    b = occluded.mrcs(1, 40, seed=5)
    np.testing.assert_array_equal(a.radiance, b.radiance)
    np.testing.assert_array_equal(a.global_labels, b.labels)


def test_slices_split_by_position_and_normal():
    f = np.concatenate([np.random.default_rng(0).random((100, 3)) * 0.1, np.tile([0, 0, 1.0], (100, 1))], 1)
    f[50:, 3:] = [1.0, 0, 0]  # half the points face another way
    lab = lightslice.make_slices(f, 2)
    assert len(np.unique(lab[:50])) == 1 and len(np.unique(lab[50:])) == 1 and lab[0] != lab[99]


def _slices_leaf_by_leaf(features, n_slices):
    """make_slices' definition, one leaf at a time: the most populous (lowest-numbered of equal
    ones) split at the median of its widest dimension by a stable sort, its second half numbered next."""
    leaves = [np.arange(len(features))] if len(features) else []
    while len(leaves) < n_slices:
        big = max(range(len(leaves)), key=lambda i: (len(leaves[i]), -i))
        pts = leaves[big]
        if len(pts) < 2:
            break
        f = features[pts]
        order = np.argsort(f[:, int(np.argmax(np.ptp(f, axis=0)))], kind="stable")
        leaves[big], tail = pts[order[:len(pts) // 2]], pts[order[len(pts) // 2:]]
        leaves.append(tail)
    labels = np.empty(len(features), np.int64)
    for k, p in enumerate(leaves):
        labels[p] = k
    return labels


def test_slices_equal_the_leaf_by_leaf_kd_tree(monkeypatch):
    """The level-by-level build gives the leaf-by-leaf tree's labels exactly, with ties (points on a
    grid, equal normals), sizes that are not powers of two, more slices than points, and blocks of
    leaves split in several pieces (a small SLICE_CHUNK)."""
    rng = np.random.default_rng(3)
    for chunk in (1 << 20, 7):
        monkeypatch.setattr(lightslice, "SLICE_CHUNK", chunk)
        for m in (1, 2, 3, 10, 77, 1000):
            for n_slices in (1, 2, 3, 13, 64, 300):
                f = rng.random((m, 6))
                g = np.round(f * 3) / 3  # many ties
                for x in (f, g):
                    np.testing.assert_array_equal(lightslice.make_slices(x, n_slices),
                                                  _slices_leaf_by_leaf(x, n_slices))
    assert len(lightslice.make_slices(np.zeros((0, 6)), 4)) == 0


def test_slice_rows_are_each_slices_point_of_least_key():
    """One row per slice in slice order: the first point of each slice in a lexsort by (slice,
    key), also where keys tie (the lowest index wins)."""
    labels = np.random.default_rng(5).integers(0, 40, 5000)

    class Ties:
        def random(self, n):
            return np.round(np.random.default_rng(6).random(n) * 4) / 4

    for rng in (np.random.default_rng(8), Ties()):
        key = (np.random.default_rng(8) if isinstance(rng, np.random.Generator) else Ties()).random(len(labels))
        order = np.lexsort((key, labels))
        want = order[np.r_[True, labels[order][1:] != labels[order][:-1]]]
        np.testing.assert_array_equal(lightslice.slice_rows(labels, rng), want)


def test_refinement_never_increases_the_local_cost(occluded):
    res = occluded.ls(16, 3, 10, 40, seed=1)
    assert res.cost_after <= res.cost_before + 1e-12
    assert res.cost_after < res.cost_before  # and here it helps


def test_split_rounds_never_increase_cost():
    rng = np.random.default_rng(9)
    rho = np.abs(rng.standard_normal((300, 12))) ** 2
    norms = clustering.column_norms(rho)
    lab = clustering.cluster_columns(rho, 10, np.random.default_rng(1), norms)
    before = clustering.total_cost(rho, lab, norms)
    out = clustering.split_in_rounds(rho, norms, lab, 60, np.random.default_rng(2))
    assert out.max() + 1 <= 60 and out.max() + 1 > 10
    assert clustering.total_cost(rho, out, norms) < before


def test_lightslice_ignores_lights_no_row_sees_bit_for_bit(monkeypatch):
    """Lights no sampled row sees (here under the plane) leave LightSlice's image, clusters and
    columns as they are without them: ρ's seen rows are compacted in place, and the slices
    refine and draw over the seen lights alone, in the same order."""
    base = occluded_scene(300, 24)
    hidden = occluded_scene(300, 24)
    rng = np.random.default_rng(8)
    under = np.stack([rng.uniform(-2, 2, 200), rng.uniform(-2, 2, 200), np.full(200, -0.5)], 1)
    hidden.point_lights = PointLights(position=np.concatenate([base.point_lights.position, under]),
                                      power=np.concatenate([base.point_lights.power, rng.uniform(1, 20, (200, 3))]))
    a, b = Prepared(base), Prepared(hidden)
    assert len(b.lights) == len(a.lights) + 200
    np.testing.assert_array_equal(b.lights.position[:len(a.lights)], a.lights.position)
    ra = a.ls(16, 3, 20, 60, seed=4)
    compacted, compact = [], clustering.compact
    monkeypatch.setattr(clustering, "compact", lambda rho, keep: compacted.append(len(keep)) or compact(rho, keep))
    rb = b.ls(16, 3, 20, 60, seed=4)
    assert compacted == [len(a.lights)]  # in place, once
    np.testing.assert_array_equal(rb.radiance, ra.radiance)
    np.testing.assert_array_equal(rb.global_labels[:len(a.lights)], ra.global_labels)
    assert np.all(rb.global_labels[len(a.lights):] == -1) and rb.columns == ra.columns


def test_lightslice_unbiased_over_seeds(occluded):
    seeds = 60
    totals = np.array([occluded.ls(8, 2, 10, 25, seed=s).radiance.sum(0) for s in range(seeds)])
    ref = occluded.reference.sum(0)
    mean, se = totals.mean(0), totals.std(0, ddof=1) / np.sqrt(seeds)
    assert np.all(np.abs(mean - ref) < 4 * se + 1e-3 * ref), (mean, ref, se)


# -- all solvers ----------------------------------------------------------------------------------

def test_mrcs_cluster_cost_predicts_its_error_on_the_sampled_rows(occluded):
    # E‖estimate − truth‖² on the sampled rows is Σ_C cost(C)/2 given the clustering
    errs, preds = [], []
    for s in range(30):
        r = occluded.mrcs(24, 30, seed=s)
        errs.append(np.sum((r.radiance[r.rows] - occluded.reference[r.rows]) ** 2))
        preds.append(r.cost / 2)
    assert np.mean(errs) == pytest.approx(np.mean(preds), rel=0.5)


@pytest.mark.parametrize("solver,extra", [
    ("MRCS", dict(rows=40, columns=120)),
    ("VISIBILITY_CLUSTERING", dict(rows=40, visibility_clusters=120)),
    ("LIGHTSLICE", dict(slices=40, slice_neighbors=4, global_clusters=40, slice_columns=120)),
])
def test_every_solver_agrees_with_brute_force_on_an_occluded_scene(solver, extra):
    s = occluded_scene(400, 32)
    ref = render(s, RenderSettings(solver="BRUTE_FORCE")).combined[..., :3]
    errs = []
    for seed in range(3):
        out = render(s, RenderSettings(solver=solver, seed=seed, **extra))
        assert out.stats.solver == solver
        errs.append(rel(out.combined[..., :3], ref))
    assert np.mean(errs) < 0.1, errs


def test_solvers_report_what_they_did():
    s = occluded_scene(400, 24)
    v = render(s, RenderSettings(solver="VISIBILITY_CLUSTERING", rows=20, visibility_clusters=30)).stats
    # only the lights of the clusters seen from a tile of gather points are shaded
    assert 0 < v.shading_evaluations <= v.gather_points * v.lights and v.clusters == 30
    assert "shading terms" in v.summary()
    ls = render(s, RenderSettings(solver="LIGHTSLICE", slices=20, global_clusters=10, slice_columns=30)).stats
    assert ls.rows == 20 and 0 < ls.clusters <= 30
    assert "20 slices" in ls.summary()


def test_keep_unseen_gives_every_globally_seen_light_a_chance():
    glabels = np.array([0, 0, 0, 1, 1, 2, -1])
    gnorms = np.array([1.0, 2.0, 3.0, 1.0, 1.0, 5.0, 0.0])
    local = np.array([0, -1, 1, -1, -1, -1, -1])  # the slice's rows see lights 0 and 2 only
    lnorms = np.array([0.5, 0.0, 0.7, 0.0, 0.0, 0.0, 0.0])
    lab, p = lightslice.keep_unseen(local, lnorms, glabels, gnorms)
    assert lab[6] == -1 and p[6] == 0  # dropped globally stays dropped
    assert np.all(p[:6] > 0)
    assert lab[1] == 0  # joins a local cluster of its global cluster
    assert lab[3] == lab[4] != lab[5]  # unseen global clusters stay apart
    for c in np.unique(lab[lab >= 0]):
        assert p[lab == c].sum() == pytest.approx(1.0)


def test_lightslice_unbiased_where_slices_miss_lights():
    import os
    import sys
    sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "..", "examples", "scenes"))
    import hall
    s = Prepared(hall.build(1500, 48, 36))
    seeds = 40
    totals = np.array([s.ls(40, 2, 20, 60, seed=k).radiance.sum(0) for k in range(seeds)])
    ref = s.reference.sum(0)
    mean, se = totals.mean(0), totals.std(0, ddof=1) / np.sqrt(seeds)
    assert np.all(np.abs(mean - ref) < 4 * se + 1e-3 * ref), (mean / ref, se / ref)
