"""MRCS against brute force: exactness with enough columns, unbiasedness, convergence, the cost."""
import numpy as np
import pytest

from core import clustering, mrcs
from core.render import render
from core.settings import RenderSettings

from scenes import Prepared, mixed_scene, occluded_scene


@pytest.fixture(scope="module")
def occluded():
    return Prepared(occluded_scene(300, 32))


def rel_err(a, b):
    return float(np.linalg.norm(a - b) / np.linalg.norm(b))


def test_equals_brute_force_when_columns_cover_lights(occluded):
    n = len(occluded.lights)
    res = occluded.mrcs(20, n, seed=1)
    np.testing.assert_allclose(res.radiance, occluded.reference, rtol=1e-5, atol=1e-9)
    assert len(res.representatives) == n


def test_equals_brute_force_with_every_emitter_kind():
    s = Prepared(mixed_scene(24))
    res = s.mrcs(16, len(s.lights) + 5, seed=2)
    np.testing.assert_allclose(res.radiance, s.reference, rtol=1e-5, atol=1e-9)


def test_unbiased_over_seeds(occluded):
    seeds = 60
    totals = np.array([occluded.mrcs(24, 30, seed=s).radiance.sum(0) for s in range(seeds)])
    ref = occluded.reference.sum(0)
    mean, se = totals.mean(0), totals.std(0, ddof=1) / np.sqrt(seeds)
    assert np.all(se > 0)
    # |mean − reference| within 4 standard errors, per channel
    assert np.all(np.abs(mean - ref) < 4 * se), (mean, ref, se)
    # and per pixel the mean image is much closer to the reference than any one estimate
    one = occluded.mrcs(24, 30, seed=0).radiance
    mean_img = np.mean([occluded.mrcs(24, 30, seed=s).radiance for s in range(seeds)], 0)
    assert rel_err(mean_img, occluded.reference) < 0.5 * rel_err(one, occluded.reference)


def mean_error(setup, rows, cols, seeds=6):
    return np.mean([rel_err(setup.mrcs(rows, cols, s).radiance, setup.reference) for s in range(seeds)])


def test_error_falls_as_columns_grow(occluded):
    errs = [mean_error(occluded, 30, c) for c in (10, 40, 160)]
    assert errs[0] > errs[1] > errs[2], errs


def test_error_falls_as_rows_grow(occluded):
    errs = [mean_error(occluded, r, 40, seeds=8) for r in (2, 40)]
    assert errs[0] > errs[1], errs


def test_cluster_cost_closed_form_equals_pairwise_definition():
    rng = np.random.default_rng(5)
    rho = np.abs(rng.standard_normal((40, 12))) * rng.uniform(0.01, 10, (40, 1))
    assert clustering.cluster_cost(rho) == pytest.approx(clustering.pairwise_cost(rho), rel=1e-9)
    # float32 storage of large, nearly parallel columns: float64 sums keep the cost non-negative
    base = rng.random(30)
    near = (np.outer(rng.uniform(1e3, 1e4, 25), base) + rng.random((25, 30)) * 1e-3).astype(np.float32)
    c = clustering.cluster_cost(near)
    assert c >= 0
    assert c == pytest.approx(clustering.pairwise_cost(near.astype(np.float64)), rel=1e-3, abs=1e-3)


def test_sampling_phase_draws_a_fixed_count_and_keeps_centres():
    rng = np.random.default_rng(0)
    rho = np.abs(rng.standard_normal((200, 9)))
    norms = clustering.column_norms(rho)
    labels = clustering.sampling_phase(rho, norms, 30, np.random.default_rng(1))
    k = labels.max() + 1
    assert 1 <= k <= 30
    assert np.array_equal(np.unique(labels), np.arange(k))


def test_clustering_reaches_requested_count_and_lowers_cost():
    rng = np.random.default_rng(2)
    rho = np.abs(rng.standard_normal((500, 20))) ** 3
    norms = clustering.column_norms(rho)
    costs = []
    for c in (5, 50, 200):
        lab = clustering.cluster_columns(rho, c, np.random.default_rng(3), norms)
        assert lab.max() + 1 == c
        costs.append(clustering.total_cost(rho, lab, norms))
    assert costs[0] > costs[1] > costs[2] >= 0


def test_identical_columns_split_without_nan():
    rho = np.tile(np.float32([1, 2, 3]), (50, 1))
    lab = clustering.cluster_columns(rho, 10, np.random.default_rng(0))
    # identical columns cost nothing together: no split is needed, and nothing breaks
    assert clustering.total_cost(rho, lab) == 0.0
    left, cl, cr = clustering.best_split(rho, clustering.column_norms(rho), np.random.default_rng(0))
    assert 0 < left.sum() < len(rho) and cl == 0 and cr == 0


def test_representative_weights_are_unbiased():
    norms = np.array([1.0, 3.0, 0.0, 2.0])
    labels = np.array([0, 0, 1, 0])
    picks = []
    for s in range(4000):
        idx, w = mrcs.representatives(None, labels, norms, np.random.default_rng(s))
        picks.append(dict(zip(idx.tolist(), w.tolist())))
    # cluster 0's representative k is drawn with p ∝ ‖ρ_k‖ and weighted W/‖ρ_k‖, so w·‖ρ_k‖ = W
    assert all(len(p) == 2 and 2 in p for p in picks)
    c0 = [next(k for k in p if k != 2) for p in picks]
    assert all(p[k] * norms[k] == pytest.approx(6.0) for p, k in zip(picks, c0))
    freq = np.bincount(c0, minlength=4) / len(c0)
    np.testing.assert_allclose(freq[[0, 1, 3]], [1 / 6, 3 / 6, 2 / 6], atol=0.03)
    assert all(p[2] == 1.0 for p in picks)  # a zero-norm singleton keeps weight 1


def _representatives_by_lexsort(labels, norms, rng):
    """mrcs.representatives' definition: the clustered lights sorted by (cluster, index), one
    inverse-CDF draw ∝ norm per cluster, weight W/‖ρ_k‖ (1 for a zero-norm pick)."""
    idx = np.flatnonzero(labels >= 0)
    idx = idx[np.lexsort((idx, labels[idx]))]
    lab, nrm = labels[idx], norms[idx]
    starts = np.flatnonzero(np.r_[True, lab[1:] != lab[:-1]])
    ends = np.r_[starts[1:], len(idx)]
    W = np.add.reduceat(nrm, starts)
    W_of = np.repeat(W, ends - starts)
    cdf = np.cumsum(np.divide(nrm, W_of, out=np.zeros_like(nrm), where=W_of > 0))
    pick = np.clip(np.searchsorted(cdf, np.r_[0.0, cdf][starts] + rng.random(len(starts)) * (W > 0), side="right"),
                   starts, ends - 1)
    return idx[pick], np.where(nrm[pick] > 0, W / np.where(nrm[pick] > 0, nrm[pick], 1.0), 1.0)


def test_representatives_draw_as_by_cluster_then_index():
    """The same draws as the definition, with labels a 16-bit radix sort takes and with more
    clusters than 16 bits hold."""
    rng = np.random.default_rng(4)
    for k in (5, 900, 70000):
        labels = rng.integers(-1, k, 3 * k)
        norms = rng.random(3 * k) * (rng.random(3 * k) < 0.9)
        got = mrcs.representatives(None, labels, norms, np.random.default_rng(1))
        want = _representatives_by_lexsort(labels, norms, np.random.default_rng(1))
        np.testing.assert_array_equal(got[0], want[0])
        np.testing.assert_array_equal(got[1], want[1])


def test_render_switches_to_brute_force_when_lights_are_few():
    s = occluded_scene(50, 16)
    out = render(s, RenderSettings(solver="MRCS", rows=30, columns=30))
    assert out.stats.solver == "BRUTE_FORCE"
    assert any("brute force" in k for k in out.stats.skips)
