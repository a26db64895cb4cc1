"""LightSlice (Ou & Pellacini 2011; docs/architecture.md §5): MRCS with a clustering refined per image slice.

1. Slices: the gather points are split by a kd-tree over position (in units of the scene
   diagonal) and normal into ``slices`` groups of similar points.
2. One random gather point per slice is a sampled row; all rows give reduced columns ρ_j and a
   global clustering into ``columns`` clusters, exactly as MRCS.
3. Per slice, the reduced columns restricted to the rows of that slice and its ``neighbors``
   nearest slices (by centroid) refine the global clustering: clusters are split where that
   lowers the local cost most, in vectorised rounds (``clustering.split_in_rounds``), until
   ``slice_columns`` clusters. Lights those rows do not see are dropped for that slice, so
   its columns go to the lights that matter there.
4. Per slice and cluster a representative is drawn ∝ its local ‖ρ_k‖ with weight W/‖ρ_k‖ and
   shades the slice's gather points only.

With one slice it is MRCS with one row (same seed, same clusters, same image).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from . import clustering, matrix, mrcs
from .gather import GatherPoints
from .mrcs import global_clustering, representatives
from .stats import phase, sub_progress

if TYPE_CHECKING:
    from .solve_context import SolveContext

NORMAL_WEIGHT = 0.3  # a normal flip weighs as much as 0.6 scene diagonals of distance


def slice_features(gp: GatherPoints, scale: float) -> np.ndarray:
    """(m, 6) float64: position / scale and normal × NORMAL_WEIGHT."""
    return np.concatenate([gp.position.astype(np.float64) / scale,
                           gp.normal.astype(np.float64) * NORMAL_WEIGHT], 1)


def make_slices(features: np.ndarray, n_slices: int) -> np.ndarray:
    """kd-tree leaves over features (m, d): the most populous leaf is split at the median of its
    widest dimension until there are n_slices leaves. Returns labels (m,) int64 in 0..k−1."""
    m = len(features)
    leaves = [np.arange(m)] if m else []
    while len(leaves) < n_slices:
        big = max(range(len(leaves)), key=lambda i: (len(leaves[i]), -i))
        pts = leaves[big]
        if len(pts) < 2:
            break
        f = features[pts]
        dim = int(np.argmax(np.ptp(f, axis=0)))
        order = np.argsort(f[:, dim], kind="stable")
        half = len(pts) // 2
        leaves[big] = pts[order[:half]]
        leaves.append(pts[order[half:]])
    labels = np.empty(m, np.int64)
    for k, p in enumerate(leaves):
        labels[p] = k
    return labels


def slice_rows(labels: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """One random gather point per slice (slice order), as ``mrcs.pick_rows`` draws per tile."""
    key = rng.random(len(labels))
    order = np.lexsort((key, labels))
    first = np.ones(len(order), bool)
    first[1:] = labels[order][1:] != labels[order][:-1]
    return order[first]


def neighbours(features: np.ndarray, labels: np.ndarray, k: int) -> np.ndarray:
    """(s, min(k, s−1) + 1) int64: each slice followed by its k nearest slices by centroid."""
    s = int(labels.max()) + 1
    cnt = np.bincount(labels, minlength=s)[:, None]
    cent = np.stack([np.bincount(labels, weights=features[:, d], minlength=s)
                     for d in range(features.shape[1])], 1) / cnt
    d2 = np.sum((cent[:, None, :] - cent[None, :, :]) ** 2, -1)
    np.fill_diagonal(d2, -1.0)
    return np.argsort(d2, axis=1, kind="stable")[:, :min(k, s - 1) + 1]


def refine(rho_local: np.ndarray, global_labels: np.ndarray, n_clusters: int, rng):
    """Split the global clusters further on one slice's reduced columns.

    rho_local: (n, D) the lights' contributions to the slice's rows; global_labels: (n,) (−1 =
    dropped globally). Returns (labels (n,) int64, −1 where the slice's rows see nothing; local norms
    (n,); cost before; cost after)."""
    norms = clustering.column_norms(rho_local)
    seen = np.flatnonzero((norms > 0) & (global_labels >= 0))
    labels = np.full(len(rho_local), -1, np.int64)
    if not len(seen):
        return labels, norms, 0.0, 0.0
    _, start = np.unique(global_labels[seen], return_inverse=True)
    start = start.astype(np.int64)
    rho_seen = np.take(rho_local, seen, axis=0)
    before = clustering.total_cost(rho_seen, start, norms[seen])
    lab = clustering.split_in_rounds(rho_seen, norms[seen], start, n_clusters, rng)
    labels[seen] = lab
    after = clustering.total_cost(rho_seen, lab, norms[seen])
    return labels, norms, before, after


GLOBAL_MIX = 0.1  # share of the global norms in a slice's representative probabilities


def keep_unseen(labels, local_norms, global_labels, global_norms, beta: float = GLOBAL_MIX):
    """Per-slice clusters that keep every light the global clustering kept, and the probabilities
    to draw their representatives with.

    Lights the slice's rows do not see (local norm 0) would otherwise be dropped for the slice —
    a bias wherever they do light its pixels (5 % darker on the hall). They join the first local
    cluster that holds members of their global cluster; a global cluster none of whose lights the
    rows see stays one cluster of its own (one more column; a single catch-all cluster for all of
    them was tried and doubled the variance). Each cluster's
    representative is drawn with p_k = (1 − β) ℓ_k / Σℓ + β g_k / Σg (ℓ local, g global norms;
    p = g / Σg where the rows see nothing): every globally seen light can be drawn, so the weight
    1/p_k keeps the estimate unbiased. Returns (labels (n,) int64, −1 = dropped; p (n,))."""
    labels = labels.copy()
    unseen = (global_labels >= 0) & (labels < 0)
    k = int(labels.max()) + 1 if np.any(labels >= 0) else 0
    if np.any(unseen):
        first = np.full(int(global_labels.max()) + 1, np.iinfo(np.int64).max, np.int64)
        local = labels >= 0
        np.minimum.at(first, global_labels[local], labels[local])
        target = first[global_labels[unseen]]
        orphan = target == np.iinfo(np.int64).max
        # a global cluster none of whose lights the slice's rows see stays one cluster of its own
        _, own = np.unique(global_labels[unseen][orphan], return_inverse=True)
        target[orphan] = k + own.reshape(-1)
        labels[unseen] = target
    valid = labels >= 0
    n_clusters = int(labels[valid].max()) + 1 if np.any(valid) else 0
    lab = np.where(valid, labels, 0)
    L = np.bincount(lab[valid], weights=local_norms[valid], minlength=n_clusters)
    G = np.bincount(lab[valid], weights=global_norms[valid], minlength=n_clusters)
    with np.errstate(divide="ignore", invalid="ignore"):
        local_p = np.where(L[lab] > 0, local_norms / L[lab], 0.0)
        global_p = np.where(G[lab] > 0, global_norms / G[lab], 0.0)
    p = np.where(L[lab] > 0, (1 - beta) * local_p + beta * global_p, global_p)
    return labels, np.where(valid, p, 0.0)


@dataclass
class LightSliceResult:
    """radiance (m, 3) float64; slices (m,) slice of each gather point; rows (s,) gather point per
    slice; global_labels (n,); cost_before / cost_after: summed per-slice cost on the local rows
    before and after refinement; columns: Σ over slices of representatives; warnings: user-facing
    messages about this solve (none so far)."""
    radiance: np.ndarray
    slices: np.ndarray
    rows: np.ndarray
    global_labels: np.ndarray
    cost_before: float
    cost_after: float
    columns: int
    warnings: list = field(default_factory=list)


def solve(ctx: SolveContext) -> LightSliceResult:
    """LightSlice radiance for every gather point, with the settings ``slices``,
    ``slice_neighbors``, ``global_clusters`` and ``slice_columns`` of ``ctx.settings`` (ctx.scale,
    the scene diagonal [m], normalises the slices' positions). Streams: rows (one per slice),
    clustering (global and per slice), representatives. progress and preview as in MRCS."""
    gp, lights, tracer, delta, stats, progress = ctx.gp, ctx.lights, ctx.tracer, ctx.delta, ctx.stats, ctx.progress
    cfg, streams = ctx.settings, ctx.streams
    n_slices, n_neighbours, n_columns, slice_columns = (cfg.slices, cfg.slice_neighbors, cfg.global_clusters,
                                                        cfg.slice_columns)
    with phase(stats, "slices"):
        feats = slice_features(gp, ctx.scale)
        labels = make_slices(feats, n_slices)
        rows = slice_rows(labels, streams.rows)
        near = neighbours(feats, labels, n_neighbours)
    if stats is not None:
        stats.rows = len(rows)
    with phase(stats, "rows"):  # ρ (n, 3r) straight from the blocks, as MRCS: no (r, n, 3) rows beside it
        rho = matrix.reduced_matrix(gp.subset(rows), lights, tracer, delta, stats,
                                    sub_progress(progress, 0.0, 0.15, "Rows"))
    with phase(stats, "cluster"):
        norms = clustering.column_norms(rho)
        # Lights no row sees (‖ρ‖ = 0) are dropped by the global clustering and then by every slice:
        # their rows of ρ move out of the way in place (no copy of the others), and the slices work
        # on the seen lights alone (``seen`` below), the same clusters and draws in the same order.
        seen = np.flatnonzero(norms > 0)
        if n_columns < len(seen) < len(lights):
            rho, norms = clustering.compact(rho, seen), norms[seen]
            candidates = lights.subset(seen)
        else:
            seen, candidates = None, lights
        by_row = rho.reshape(len(candidates), len(rows), 3)
        light_sums = mrcs.light_luminance(rho) if mrcs.RATIO_FROM_REPRESENTATIVES and lights.emitters is not None \
            else None  # β_e of the slices' representatives (mrcs.column_lights), from every row
        glabels, _ = global_clustering(rho, norms, n_columns, candidates, streams.clustering, tracer.check_cancel)
        tasks = []
        before = after = 0.0
        members = np.split(np.argsort(labels, kind="stable"),
                           np.cumsum(np.bincount(labels, minlength=len(rows)))[:-1])
        for s in range(len(rows)):
            if s % 16 == 0:
                tracer.check_cancel()
            local = np.take(by_row, near[s], axis=1).reshape(len(candidates), -1)  # = reduced_columns of those rows
            if slice_columns > n_columns:
                lab, lnorm, b, a = refine(local, glabels, slice_columns, streams.clustering)
            else:
                lnorm = clustering.column_norms(local) if len(rows) > 1 else norms
                lab = np.where(lnorm > 0, glabels, -1) if len(rows) > 1 else glabels
                b = a = 0.0
            before += b
            after += a
            if len(rows) > 1:
                lab, lnorm = keep_unseen(lab, lnorm, glabels, norms)
            chosen, weight = representatives(candidates, lab, lnorm, streams.representatives)
            tasks.append((members[s], mrcs.column_lights(candidates, lab, chosen, weight, light_sums)))
            if progress is not None and s % 32 == 0:
                progress(0.15 + 0.1 * s / len(rows), "Refining slices")
        del rho, by_row
        if seen is not None:  # every light's global label (−1 for those no row sees)
            full = np.full(len(lights), -1, np.int64)
            full[seen] = glabels
            glabels = full
    columns = sum(len(t[1]) for t in tasks)
    if stats is not None:
        stats.clusters = columns // max(len(rows), 1)  # mean per slice
    with phase(stats, "columns"):
        radiance = matrix.shade_sum_tasks(gp, tasks, tracer, delta, stats,
                                          sub_progress(progress, 0.25, 1.0, "Columns"), ctx.preview)
    return LightSliceResult(radiance, labels, rows, glabels, before, after, columns)
