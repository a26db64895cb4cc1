"""LightSlice's per-slice refinement (core/lightslice.py): splits searched on a sample of the
lights, the slice's lights found from per-row bits, its columns gathered without a pass over ρ."""
import tracemalloc

import numpy as np
import pytest

from core import clustering, lightslice
from core.scene import PointLights

from scenes import Prepared, plane_scene


def _columns(n=3000, rows=9, seed=4, hidden=0.3):
    """(n, 3·rows) float32 reduced columns in a few directions, a share ``hidden`` of them zero."""
    rng = np.random.default_rng(seed)
    base = np.abs(rng.standard_normal((12, 3 * rows)))
    rho = (base[rng.integers(0, 12, n)] * rng.uniform(0.2, 1.0, (n, 1))
           + 0.05 * np.abs(rng.standard_normal((n, 3 * rows)))) * rng.lognormal(0, 1, (n, 1))
    rho[rng.random(n) < hidden] = 0
    return rho.astype(np.float32)


@pytest.mark.parametrize("draws", [32, 10_000])  # 320 draws of 2100 seen lights; all of them (exact search)
def test_refine_lowers_the_exact_local_cost_and_keeps_to_its_budget(draws):
    rho = _columns()
    norms = clustering.column_norms(rho)
    glabels = np.full(len(rho), -1, np.int64)
    nz = np.flatnonzero(norms > 0)
    glabels[nz] = clustering.cluster_columns(rho[nz], 10, np.random.default_rng(1), norms[nz])
    lab, lnorm, before, after = lightslice.refine(rho, glabels, 60, np.random.default_rng(2), draws)
    np.testing.assert_array_equal(lnorm, norms)
    assert np.all((lab >= 0) == (norms > 0))  # lights the rows do not see are left to keep_unseen
    k = lab.max() + 1
    assert 10 < k <= 60
    # every refined cluster lies inside one global cluster
    assert all(len(np.unique(glabels[lab == c])) == 1 for c in range(k))
    exact_before = clustering.total_cost(rho[nz], glabels[nz], norms[nz])
    exact_after = clustering.total_cost(rho[nz], lab[nz], norms[nz])
    assert exact_after < 0.5 * exact_before
    # the sample's costs (what refine reports) estimate the exact ones
    assert after < before and before == pytest.approx(exact_before, rel=0.3)
    if draws > len(nz):  # the sample is every light: its costs are the exact ones
        assert before == pytest.approx(exact_before, rel=1e-9) and after == pytest.approx(exact_after, rel=1e-6)
    # as good as the exact split search (clustering.split_in_rounds), within a factor
    start = np.unique(glabels[nz], return_inverse=True)[1].ravel()
    exact_rounds = clustering.split_in_rounds(rho[nz].astype(np.float64), norms[nz], start, 60,
                                              np.random.default_rng(2))
    assert exact_after < 2.0 * clustering.total_cost(rho[nz], exact_rounds, norms[nz])


def test_refine_at_full_budget_gives_every_seen_light_its_own_cluster():
    rho = _columns(500)
    norms = clustering.column_norms(rho)
    glabels = np.where(norms > 0, np.arange(len(rho)) % 7, -1)
    lab, _, _, after = lightslice.refine(rho, glabels, int(np.sum(norms > 0)), np.random.default_rng(0))
    seen = norms > 0
    assert after == 0.0 and np.all(lab[~seen] == -1)
    np.testing.assert_array_equal(np.sort(lab[seen]), np.arange(seen.sum()))


def test_lightslice_at_full_slice_budget_equals_brute_force():
    """Every light seen from every slice (a plane under lights) and slice columns ≥ lights: each
    slice shades every light on its own — brute force, through the refinement (global clusters
    fewer than the lights)."""
    rng = np.random.default_rng(5)
    n = 120
    pos = np.stack([rng.uniform(-2, 2, n), rng.uniform(-2, 2, n), rng.uniform(0.5, 2, n)], 1)
    s = Prepared(plane_scene(24, point_lights=PointLights(position=pos, power=rng.uniform(1, 10, (n, 3)))))
    res = s.ls(12, 2, 10, len(s.lights), seed=3)
    np.testing.assert_allclose(res.radiance, s.reference, rtol=1e-5, atol=1e-9)


def test_rows_seen_and_local_columns_are_the_slice_columns_of_rho():
    rng = np.random.default_rng(1)
    r, n = 7, 1003  # not a multiple of 8
    rho = np.abs(rng.standard_normal((n, 3 * r))).astype(np.float32)
    rho[rng.random((n, 3 * r)) < 0.6] = 0
    bits = lightslice.rows_seen(rho, r)
    assert bits.shape == (r, (n + 7) // 8)
    rows = np.array([4, 0, 6])
    by_row = rho.reshape(n, r, 3)
    local_all = np.take(by_row, rows, axis=1).reshape(n, -1)
    mine = lightslice.seen_by(bits, rows, n)
    np.testing.assert_array_equal(mine, np.flatnonzero(np.any(local_all != 0, axis=1)))
    np.testing.assert_array_equal(lightslice.local_columns(rho, mine, rows), local_all[mine])


def test_refine_memory_is_bounded_by_its_chunks_not_a_copy_of_the_columns(monkeypatch):
    """refine holds O(n) labels and norms, O(S·D) for its draws and PROJECT_CHUNK lights per
    block: well under one float32 copy of its (n, D) columns (the exact rounds made two float64
    copies of them)."""
    monkeypatch.setattr(lightslice, "PROJECT_CHUNK", 4096)
    monkeypatch.setattr(clustering, "CHUNK", 1024)
    rho = _columns(100_000, rows=30, hidden=0.0)
    norms = clustering.column_norms(rho)
    glabels = (np.arange(len(rho)) * 7919) % 20  # S = 32 × 20 draws: O(S·D) ≪ O(n·D)
    tracemalloc.start()
    try:
        tracemalloc.reset_peak()
        base = tracemalloc.get_traced_memory()[0]
        lab, *_ = lightslice.refine(rho, glabels, 100, np.random.default_rng(0))
        peak = tracemalloc.get_traced_memory()[1] - base
    finally:
        tracemalloc.stop()
    assert lab.max() + 1 > 20 and norms.shape == lab.shape
    assert peak < 0.5 * rho.nbytes, (peak, rho.nbytes)


def _slice_case(seed=0, n=400, K=12):
    """Global clusters of n lights (some dropped, one of zero norm), a slice that sees some of
    them, refined clusters inside the global ones."""
    rng = np.random.default_rng(seed)
    glabels = rng.integers(0, K - 1, n)
    glabels[rng.random(n) < 0.05] = -1
    glabels[7] = K - 1  # a spare column: a light no row sees, a cluster of its own
    gnorms = np.where(glabels >= 0, rng.lognormal(0, 1, n), 0.0)
    gnorms[7] = 0.0
    mine = np.flatnonzero((glabels >= 0) & (glabels < K - 4) & (rng.random(n) < 0.5))
    sub = np.unique(glabels[mine] * 3 + rng.integers(0, 3, len(mine)), return_inverse=True)[1].ravel()
    ell = rng.lognormal(0, 1, len(mine))
    return glabels, gnorms, mine, sub, ell


@pytest.mark.parametrize("seed", [0, 1])
def test_slice_representatives_draw_with_keep_unseens_probabilities(seed):
    glabels, gnorms, mine, sub, ell = _slice_case(seed)
    n = len(glabels)
    full = np.full(n, -1, np.int64)
    full[mine] = sub
    lnorm = np.zeros(n)
    lnorm[mine] = ell
    lab, p = lightslice.keep_unseen(full, lnorm, glabels, gnorms)
    gc = lightslice.GlobalClusters(glabels, gnorms)
    rng = np.random.default_rng(3)
    counts = np.zeros(n)
    draws = 2500
    for _ in range(draws):
        chosen, weight, cluster_of = lightslice.slice_representatives(mine, sub, ell, glabels, gnorms, gc, rng)
        assert len(chosen) == lab.max() + 1
        np.testing.assert_array_equal(lab[chosen], np.arange(len(chosen)))  # one per cluster, in label order
        expect = np.where(p[chosen] > 0, 1.0 / np.where(p[chosen] > 0, p[chosen], 1.0), 1.0)
        np.testing.assert_allclose(weight, expect, rtol=1e-9)
        counts[chosen] += 1
    np.testing.assert_array_equal(lightslice.slice_labels(mine, sub, glabels, cluster_of), lab)
    # every light with p > 0 is drawn about draws · p times (its cluster has one draw per call)
    q = np.where(p > 0, p, np.where(lab >= 0, 1.0, 0.0))
    lit = q > 0
    z = (counts[lit] - draws * q[lit]) / np.sqrt(draws * q[lit] * (1 - q[lit]) + 1e-12)
    assert np.all(np.abs(z) < 5), np.abs(z).max()
    assert np.all(counts[~lit] == 0)
