"""Matrix row-column sampling (Hašan, Pellacini, Bala 2007; docs/architecture.md §5).

1. Rows: the image is split into ≈ r tiles and one random gather point per tile is picked.
2. Those rows are computed with visibility: reduced columns ρ_j ∈ R^{3r} (RGB stacked); columns
   with ‖ρ_j‖ = 0 are dropped.
3. The reduced columns are clustered into c clusters (``clustering.cluster_columns``).
4. Per cluster a representative k is drawn with probability ‖ρ_k‖/W and its full column, scaled by
   W/‖ρ_k‖, is added to the image — an unbiased estimate of the cluster's sum given the clustering.

Step 4 is a brute-force pass over the c scaled representatives, so columns are the same batched
occlusion queries as everything else.

Analytic emitters (``core.analytic``; docs/architecture.md §4): with RATIO_FROM_REPRESENTATIVES the
representatives estimate each emitter's shadowed *and* unshadowed sums, N̂_e = Σ_{r∈e} w_r G V ℓ_r
and D̂_e = Σ_{r∈e} w_r G ℓ_r over the clusters whose representative is a sample of e, and the
pixel gets β_e U_e N̂_e/D̂_e (``column_lights``; ``matrix._scale_exact``): exact where a pixel sees
all or none of e's representatives, never above β_e U_e, and no sample shaded but the
representatives. A cluster may mix e's samples with other lights; β_e, the rows' luminance of the
lights in clusters represented by e over that of e's own samples (1 for pure clusters), moves
their share of the light to the emitter that represents them. Without it, each pixel's D_e sums
all of e's samples (``matrix.exact_factor``), n_e more G evaluations per pixel and emitter.
"""
from __future__ import annotations

from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from . import clustering, matrix
from .analytic import luminance
from .gather import GatherPoints, Window
from .lights import LightSet
from .stats import phase, sub_progress

if TYPE_CHECKING:
    from .solve_context import SolveContext

RATIO_FROM_REPRESENTATIVES = True  # analytic emitters' D_e from the representatives (False: from all samples)


@dataclass
class MRCSResult:
    """radiance: (m, 3) float64 per gather point; representatives: the scaled LightSet used;
    labels: (n,) int64 cluster of every light, −1 for lights dropped (zero reduced column);
    cost: Σ cluster costs on the sampled rows (an estimate of the squared error there);
    seen: lights with a non-zero reduced column (0: the rows saw no light, and ``warnings`` says so);
    warnings: user-facing messages about this solve; clustering: what :func:`columns` needs to shade
    other gather points of the same light set from this solve's clustering (None: not kept)."""
    radiance: np.ndarray
    rows: np.ndarray
    representatives: LightSet
    labels: np.ndarray
    cost: float
    seen: int = 0
    warnings: list = field(default_factory=list)
    clustering: Clustering | None = None


@dataclass
class Clustering:
    """A solve's clustering of its light set, kept for :func:`columns`: labels (n,) int64 (−1 = not
    clustered), norms (n,) float64 the reduced columns' norms (what representatives are drawn by),
    light_sums (n,) float64 ``light_luminance`` or None (no analytic emitters, or the ratio over
    representatives is off), lights: how many lights it clusters (the light set's length),
    chosen, weight: the representatives the solve itself drew (``representatives``); rows: the
    sampled rows it was made from (for the stats line)."""
    labels: np.ndarray
    norms: np.ndarray
    light_sums: np.ndarray | None
    lights: int
    chosen: np.ndarray
    weight: np.ndarray
    rows: int = 0


def pick_rows(gp: GatherPoints, window: Window, n_rows: int, rng: np.random.Generator) -> np.ndarray:
    """Indices (≤ n_rows,) of gather points, one random point in each of ≈ n_rows image tiles
    (tiles without a gather point are skipped)."""
    if len(gp) == 0:
        return np.zeros(0, np.int64)
    w, h = max(window.width, 1), max(window.height, 1)
    nx = max(1, int(round(np.sqrt(n_rows * w / h))))
    ny = max(1, int(round(n_rows / nx)))
    py, px = np.divmod(gp.pixel, w)
    tile = (py * ny // h) * nx + (px * nx // w)
    # a random key per gather point; the smallest key of each tile wins
    key = rng.random(len(gp))
    order = np.lexsort((key, tile))
    first = np.ones(len(order), bool)
    first[1:] = tile[order][1:] != tile[order][:-1]
    return np.sort(order[first])


def representatives(lights: LightSet, labels: np.ndarray, norms: np.ndarray, rng: np.random.Generator):
    """One light per cluster drawn ∝ ‖ρ_k‖, with weight W_C/‖ρ_k‖.
    labels (n,) int64 over 0..k−1 (−1 = not clustered). Returns (indices (k,), weights (k,))."""
    idx = np.flatnonzero(labels >= 0)
    if not len(idx):
        return np.zeros(0, np.int64), np.zeros(0)
    lab = labels[idx]
    # by cluster, then index (idx ascends): a stable sort of the labels alone, the same permutation
    # as a lexsort of both; numpy's stable sort of ≤ 16-bit integers is a radix sort (O(n))
    key = lab.astype(np.uint16) if lab.max() < 1 << 16 else lab
    order = np.argsort(key, kind="stable")
    idx, lab = idx[order], lab[order]
    starts = np.flatnonzero(np.r_[True, lab[1:] != lab[:-1]])
    ends = np.r_[starts[1:], len(idx)]
    nrm = norms[idx]
    # W per cluster by its own sum, and the inverse CDF over norms normalised per cluster (a prefix
    # sum that grows by 1 per cluster). One prefix sum of the raw norms cancelled: a cluster of
    # 1e-6 W lights after 1e6 W ones got W = csum[end] − csum[start] = 0 (dropped) or a weight off
    # by percents (tests/core/test_stress.py).
    W = np.add.reduceat(nrm, starts)
    W_of = np.repeat(W, ends - starts)
    cdf = np.cumsum(np.divide(nrm, W_of, out=np.zeros_like(nrm), where=W_of > 0))
    u = rng.random(len(starts))
    target = np.r_[0.0, cdf][starts] + u * (W > 0)
    pick = np.searchsorted(cdf, target, side="right")
    pick = np.clip(pick, starts, ends - 1)
    # zero-norm lights kept as their own clusters carry weight 1
    chosen = idx[pick]
    weight = np.where(nrm[pick] > 0, W / np.where(nrm[pick] > 0, nrm[pick], 1.0), 1.0)
    return chosen, weight


def light_luminance(rho: np.ndarray, chunk: int = 1 << 14) -> np.ndarray:
    """(n,) float64: each light's summed luminance over the sampled rows of reduced columns rho
    (n, 3r) float32, in chunks of lights (no float64 copy of rho)."""
    out = np.zeros(len(rho))
    r = rho.shape[1] // 3
    for a in range(0, len(rho), chunk):
        out[a:a + chunk] = luminance(rho[a:a + chunk].reshape(-1, r, 3).sum(axis=1, dtype=np.float64))
    return out


def column_lights(lights: LightSet, labels, chosen, weight, light_sums=None) -> LightSet:
    """The representatives ``chosen`` (k,) scaled by ``weight`` (k,) as the column pass's lights.

    With RATIO_FROM_REPRESENTATIVES and analytic emitters among them, ``LightSet.ratio`` is set:
    β_e = Σ (light_sums of the lights in clusters whose representative belongs to e) / Σ
    (light_sums of e's own samples), labels (n,) the clusters (−1 = none; the representatives of
    the clusters in ascending label order, as ``representatives`` returns them), light_sums (n,)
    ``light_luminance`` of the reduced columns. β_e = 1 where e's samples were not seen."""
    reps = lights.scaled(chosen, weight)
    if not RATIO_FROM_REPRESENTATIVES or light_sums is None or lights.emitters is None or \
            not np.any(reps.emitter >= 0):
        return reps
    carrier = np.full(len(lights), -1, np.int64)
    clustered = np.flatnonzero(labels >= 0)
    carrier[clustered] = lights.emitter[chosen][np.searchsorted(np.unique(labels[clustered]), labels[clustered])]
    reps.ratio = emitter_shares(lights, carrier, light_sums)
    return reps


def emitter_shares(lights: LightSet, carrier, light_sums) -> np.ndarray:
    """β (E,) float64 of ``LightSet.ratio`` for representatives of clusters of ``lights`` (n lights,
    E analytic emitters): carrier (n,) int64 the emitter of the representative of each light's
    cluster (−1: a light of no emitter represents it, or it is in no cluster), light_sums (n,)
    float64 each light's luminance on the sampled rows (``light_luminance``). β_e = Σ light_sums of
    the lights carried by e / Σ light_sums of e's own samples: 1 where e's samples are clustered
    only with each other, and where the rows saw none of them. Any solver that shades one scaled
    representative per cluster (MRCS, LightSlice, the tensor's frames) sets it to take the ratio
    over its representatives (``matrix._scale_exact``)."""
    n_e = len(lights.emitters)
    own = np.bincount(np.maximum(lights.emitter, 0), np.where(lights.emitter >= 0, light_sums, 0.0), n_e)
    carrier = np.asarray(carrier, np.int64)
    carried = np.bincount(np.maximum(carrier, 0), np.where(carrier >= 0, light_sums, 0.0), n_e)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(own > 0, carried / own, 1.0)


def reduced_columns(R: np.ndarray) -> np.ndarray:
    """Rows R (r, n, 3) → reduced columns ρ (n, 3r), RGB stacked per row."""
    return R.transpose(1, 0, 2).reshape(R.shape[1], -1)


def global_clustering(rho, norms, n_columns: int, lights: LightSet, rng, check=None, in_place: bool = False,
                      with_cost: bool = True):
    """Labels (n,) int64 (−1 = dropped) and the summed cost of clustering reduced columns rho.

    Columns with ‖ρ‖ = 0 are dropped; when the columns cover every seen light, each is its own
    cluster and the spare columns go to unseen lights, brightest first (so c ≥ n is exact).
    in_place: the non-zero columns may be moved to the front of rho (``clustering.compact``)
    instead of copied out — rho is garbage afterwards, but no second O(n·r) array exists.
    with_cost=False: the cost is None, and its pass over rho (``clustering.total_cost``) is not
    made (LightSlice and AUTO do not use it); the labels are the same."""
    labels = np.full(len(rho), -1, np.int64)
    nonzero = np.flatnonzero(norms > 0)
    if n_columns >= len(nonzero):
        labels[nonzero] = np.arange(len(nonzero))
        spare = n_columns - len(nonzero)
        unseen = np.flatnonzero(norms <= 0)
        if spare > 0 and len(unseen):
            brightest = unseen[np.argsort(-lights.power_luminance()[unseen], kind="stable")[:spare]]
            labels[brightest] = len(nonzero) + np.arange(len(brightest))
        return labels, 0.0 if with_cost else None
    if len(nonzero) < len(rho):
        rho = clustering.compact(rho, nonzero) if in_place else rho[nonzero]
    nz_norms = norms[nonzero]
    lab = clustering.cluster_columns(rho, n_columns, rng, nz_norms, check)
    labels[nonzero] = lab
    return labels, clustering.total_cost(rho, lab, nz_norms) if with_cost else None


def solve(ctx: SolveContext) -> MRCSResult:
    """MRCS radiance for every gather point, with ``ctx.settings.rows`` sampled rows and
    ``ctx.settings.columns`` clusters. Streams: rows (the rows), clustering, representatives.
    ctx.progress(fraction, message); ctx.preview(partial (m, 3)) about once a second while the
    columns are summed.

    Memory: the reduced matrix ρ (n, 3r) float32, 12·r bytes per light, is the only O(n·r) array
    (built in light chunks, clustered without copies, freed before the columns); the columns
    are evaluated in blocks of matrix.BLOCK_ELEMENTS (gather points × representatives) summed
    into the (m, 3) radiance."""
    gp, lights, tracer, delta, stats, progress = ctx.gp, ctx.lights, ctx.tracer, ctx.delta, ctx.stats, ctx.progress
    rows = pick_rows(gp, ctx.window, ctx.settings.rows, ctx.streams.rows)
    if stats is not None:
        stats.rows = len(rows)
    with phase(stats, "rows"), row_rays(stats):
        rho = matrix.reduced_matrix(gp.subset(rows), lights, tracer, delta, stats,
                                    sub_progress(progress, 0.0, 0.2, "Rows"))
    if progress is not None:
        progress(0.2, "Clustering")
    with phase(stats, "cluster"):
        norms = clustering.column_norms(rho)
        light_sums = light_luminance(rho) if RATIO_FROM_REPRESENTATIVES and lights.emitters is not None else None
        labels, cost = global_clustering(rho, norms, ctx.settings.columns, lights, ctx.streams.clustering,
                                         tracer.check_cancel, in_place=True)
        del rho
        nonzero = np.flatnonzero(norms > 0)
        chosen, weight = representatives(lights, labels, norms, ctx.streams.representatives)
        reps = column_lights(lights, labels, chosen, weight, light_sums)
    if stats is not None:
        stats.clusters = len(chosen)
        if len(nonzero) < len(lights):
            stats.skip(f"{len(lights) - len(nonzero)} lights contribute nothing to the sampled rows")
    with phase(stats, "columns"):
        radiance = matrix.shade_sum(gp, reps, tracer, delta, stats, sub_progress(progress, 0.2, 1.0, "Columns"),
                                    ctx.preview)
    warnings = []
    if not len(nonzero) and len(lights):  # an all-zero reduced matrix: nothing to cluster by
        warnings.append(f"MRCS: the {len(rows)} sampled rows see none of the {len(lights)} lights, so only "
                        f"the {len(reps)} brightest were rendered and the image may miss light: raise Rows "
                        "(or Columns), or use Brute Force")
    return MRCSResult(radiance, rows, reps, labels, cost, len(nonzero), warnings,
                      Clustering(labels, norms, light_sums, len(lights), chosen, weight, len(rows)))


@contextmanager
def row_rays(stats):
    """Count the shadow rays cast inside the block in ``stats.row_rays`` (a solve's rows)."""
    before = 0 if stats is None else stats.rays_cast
    try:
        yield
    finally:
        if stats is not None:
            stats.row_rays += stats.rays_cast - before


def columns(ctx: SolveContext, kept: Clustering, fresh: bool = True) -> MRCSResult:
    """MRCS's columns alone for ``ctx.gp`` from a clustering ``kept`` of the same light set
    (``ctx.lights``, as long as ``kept.lights``): no rows, no clustering. fresh: one representative per
    cluster drawn anew from ``ctx.streams.representatives`` (``representatives``), so estimates of
    different gather-point sets are independent given the clustering and each unbiased given it;
    False: the representatives the clustering's own solve drew. c × m rays (c clusters, m gather
    points). Used by the adaptive passes (``core.adaptive``), which shade pass 0's light set."""
    gp, lights, stats = ctx.gp, ctx.lights, ctx.stats
    if len(lights) != kept.lights:
        raise ValueError(f"a clustering of {kept.lights} lights cannot shade a light set of {len(lights)}")
    with phase(stats, "cluster"):
        if fresh:
            chosen, weight = representatives(lights, kept.labels, kept.norms, ctx.streams.representatives)
        else:
            chosen, weight = kept.chosen, kept.weight
        reps = column_lights(lights, kept.labels, chosen, weight, kept.light_sums)
    if stats is not None:
        stats.rows, stats.clusters = kept.rows, len(chosen)
        stats.reused_clusterings += 1
    with phase(stats, "columns"):
        radiance = matrix.shade_sum(gp, reps, ctx.tracer, ctx.delta, stats,
                                    sub_progress(ctx.progress, 0.0, 1.0, "Columns"), ctx.preview)
    return MRCSResult(radiance, np.zeros(0, np.int64), reps, kept.labels, 0.0,
                      int(np.count_nonzero(kept.norms > 0)), [], kept)
