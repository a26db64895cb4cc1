"""LightSlice (Ou & Pellacini 2011; docs/architecture.md §5): MRCS with a clustering refined per image slice.

1. Slices: the gather points are split by a kd-tree over position (in units of the scene
   diagonal) and normal into ``slices`` groups of similar points.
2. One random gather point per slice is a sampled row; all rows give reduced columns ρ_j and a
   global clustering into ``columns`` clusters, exactly as MRCS.
3. Per slice, the reduced columns restricted to the rows of that slice and its ``neighbors``
   nearest slices (by centroid) refine the global clustering: clusters are split where that
   lowers the local cost most, in vectorised rounds, until ``slice_columns`` clusters. Only the
   lights those rows see take part (found from one bit per light and row, ``rows_seen``), and
   the splits are searched on a sample of them drawn ∝ their local norm, then applied to all
   (``refine``): a slice costs a few passes over its own lights, no sort of them and no pass
   over ρ. The lights its rows do not see join a cluster of their global cluster
   (``keep_unseen``), so the estimate stays unbiased where they do light its pixels.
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


SLICE_CHUNK = 1 << 20  # points per block of leaves split together (make_slices)


def make_slices(features: np.ndarray, n_slices: int) -> np.ndarray:
    """kd-tree leaves over features (m, d): the most populous leaf (the lowest-numbered of equal
    ones) is split at the median of its widest dimension until there are n_slices leaves, its
    first half (by a stable sort along that dimension) keeping its number and its second half
    numbered next. Returns labels (m,) int64 in 0..k−1.

    A split leaves two smaller leaves, so the leaves are split in falling order of size, and all
    leaves of one size in ascending number: one vectorised step per size (at most two sizes per
    depth), splitting all of them at once as rows of a (leaves, size) array of their points."""
    m = len(features)
    if m == 0 or n_slices < 1:
        return np.zeros(m, np.int64)
    order = np.arange(m)  # each leaf is a run order[start:start + size]
    start, size = np.zeros(1, np.int64), np.full(1, m, np.int64)
    cols = np.ascontiguousarray(features.T)
    while len(size) < n_slices:
        v = int(size.max())
        if v < 2:
            break
        which = np.flatnonzero(size == v)[:n_slices - len(size)]  # ascending number, as many as fit
        pos = start[which, None] + np.arange(v)  # (c, v) positions in order
        for a in range(0, len(which), max(1, SLICE_CHUNK // v)):
            p = pos[a:a + max(1, SLICE_CHUNK // v)]
            pts = order[p]
            ptp = np.stack([np.ptp(col[pts], axis=1) for col in cols], 1)
            dim = np.argmax(ptp, axis=1)
            key = cols[dim[:, None], pts]
            order[p] = np.take_along_axis(pts, np.argsort(key, axis=1, kind="stable"), axis=1)
        half = v // 2
        start = np.r_[start, start[which] + half]
        size = np.r_[size, np.full(len(which), v - half, np.int64)]
        size[which] = half
    labels = np.empty(m, np.int64)
    by = np.argsort(start, kind="stable")
    labels[order] = np.repeat(by, size[by])
    return labels


def slice_rows(labels: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """One random gather point per slice (slice order), as ``mrcs.pick_rows`` draws per tile."""
    key = rng.random(len(labels))
    # the point of least key per slice (the lowest index among equal keys), as the first of each
    # slice in a lexsort by (slice, key) — in O(m), without the sort
    low = np.full(int(labels.max()) + 1 if len(labels) else 0, np.inf)
    np.minimum.at(low, labels, key)
    at = np.flatnonzero(key == low[labels])
    _, first = np.unique(labels[at], return_index=True)
    return at[first]


def neighbours(features: np.ndarray, labels: np.ndarray, k: int) -> np.ndarray:
    """(s, min(k, s−1) + 1) int64: each slice followed by its k nearest slices by centroid."""
    s = int(labels.max()) + 1
    cnt = np.bincount(labels, minlength=s)[:, None]
    cent = np.stack([np.bincount(labels, weights=features[:, d], minlength=s)
                     for d in range(features.shape[1])], 1) / cnt
    d2 = np.sum((cent[:, None, :] - cent[None, :, :]) ** 2, -1)
    np.fill_diagonal(d2, -1.0)
    return np.argsort(d2, axis=1, kind="stable")[:, :min(k, s - 1) + 1]


def rows_seen(rho: np.ndarray, n_rows: int) -> np.ndarray:
    """(r, ⌈n/8⌉) uint8: bit j of row i (``np.packbits`` order) set where light j's reduced column
    ρ_j (n, 3r) float32 is non-zero on row i. 1 bit per light and row (n·r/8 bytes: 37.5 MB at
    1M lights × 300 rows), built clustering.CHUNK·8 lights at a time; a slice's seen lights are
    the OR of its rows' bits, found without reading ρ."""
    n = len(rho)
    out = np.zeros((n_rows, (n + 7) // 8), np.uint8)
    step = clustering.CHUNK * 8
    for a in range(0, n, step):
        blk = rho[a:a + step].reshape(-1, n_rows, 3)
        lit = (blk[..., 0] != 0) | (blk[..., 1] != 0) | (blk[..., 2] != 0)  # 3× faster than np.any(axis=2)
        out[:, a // 8:(a + len(blk) + 7) // 8] = np.packbits(np.ascontiguousarray(lit.T), axis=1)
    return out


def local_columns(rho: np.ndarray, lights: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """(len(lights), 3·len(rows)) float32: the reduced columns rho (n, 3r) of ``lights`` on
    ``rows`` alone (RGB stacked per row, as ``mrcs.reduced_columns``), gathered by flat index
    (4× faster than fancy indexing two axes), PROJECT_CHUNK lights at a time."""
    cols = (3 * np.asarray(rows)[:, None] + np.arange(3)).reshape(-1)
    out = np.empty((len(lights), len(cols)), rho.dtype)
    flat = rho.reshape(-1)
    for a in range(0, len(lights), PROJECT_CHUNK):
        np.take(flat, lights[a:a + PROJECT_CHUNK, None] * rho.shape[1] + cols[None, :], out=out[a:a + PROJECT_CHUNK])
    return out


def seen_by(bits: np.ndarray, rows: np.ndarray, n: int) -> np.ndarray:
    """(k,) int64 ascending: the lights (of n) that any of ``rows`` sees, from ``rows_seen``'s bits."""
    return np.flatnonzero(np.unpackbits(np.bitwise_or.reduce(bits[rows], axis=0), count=n))


SPLIT_DRAWS = 32  # lights drawn per starting cluster (on average, ∝ local norm) to search its splits on
PROJECT_CHUNK = 1 << 16  # lights per block when the splits are applied to every light


def _sample_costs(xw: np.ndarray, wt: np.ndarray, dl: np.ndarray, k: int):
    """Per cluster 0..k−1 of the sample: (draws (k,), W (k,) = Σw, Σwx (k, D), cost (k,) =
    2 (W² − ‖Σwx‖²) ≥ 0, the draws in cluster order (S,)) — the clustering cost of the draws as
    columns w·x; xw (S, D) = w·x (x unit vectors), wt (S,) the draws' norm masses w, dl (S,) their
    clusters."""
    cnt = np.bincount(dl, minlength=k)
    W = np.bincount(dl, weights=wt, minlength=k)
    sx = np.zeros((k, xw.shape[1]))
    by = np.argsort(dl, kind="stable")
    filled = cnt > 0
    if np.any(filled):
        sx[filled] = np.add.reduceat(xw[by], np.r_[0, np.cumsum(cnt)[:-1]][filled], axis=0)
    return cnt, W, sx, np.maximum(0.0, 2.0 * (W * W - np.einsum("kd,kd->k", sx, sx))), by


def refine(rho_local: np.ndarray, global_labels: np.ndarray, n_clusters: int, rng,
           draws_per_cluster: int = SPLIT_DRAWS, max_rounds: int = 64):
    """Split the global clusters further on one slice's reduced columns, searching the splits on a
    sample of the lights.

    rho_local: (n, D) float32, the lights' contributions to the slice's rows (its own and its
    neighbours', RGB stacked); global_labels: (n,) int64 (−1 = dropped globally). Returns
    (labels (n,) int64, −1 where the slice's rows see nothing; local norms ‖ρ_j‖ (n,) float64;
    cost before; cost after — both the cost of the sample below: the slice's local cost when the
    sample is all its lights, an estimate of it otherwise; the refinement never raises it).

    A cluster's cost is a sum over its pairs of lights of non-negative terms (``clustering``), so
    any split of a cluster lowers it or keeps it: the splits need not be the exact best ones to
    help. They are searched on a sample of the seen lights: all of them, each with its norm
    mass w = ‖ρ_j‖, where there are at most S = draws_per_cluster × (starting clusters); else S
    draws ∝ ‖ρ_j‖ (systematic sampling: one uniform offset), each of norm mass w = Σ‖ρ‖ / S; a
    draw is the column w·ρ_j/‖ρ_j‖. In rounds, as ``clustering.split_in_rounds``: per cluster, the
    line through two of its draws drawn ∝ w (a random direction if they coincide), the draws
    sorted along it, the cut minimising the two halves' sample cost (prefix sums) at the midpoint
    between two distinct projections; the cuts with the largest cost reductions are applied, at
    most as many as the budget n_clusters has left, to every light of the cluster (ρ_j · line /
    ‖ρ_j‖ against the cut, PROJECT_CHUNK lights at a time). Per round the work on all lights is
    one projection of the split clusters' members; the sorts are over the ≤ S draws. Memory: O(n)
    labels and norms, O(S·D) for the draws and O(PROJECT_CHUNK·D) per block, never a copy of
    rho_local. With n_clusters ≥ the seen lights each is its own cluster (the slice's exact sum)."""
    n = len(rho_local)
    norms = clustering.column_norms(rho_local)
    labels = np.full(n, -1, np.int64)
    seen = np.flatnonzero((norms > 0) & (global_labels >= 0))
    if not len(seen):
        return labels, norms, 0.0, 0.0
    g = global_labels[seen]
    present = np.bincount(g) > 0
    lab = (np.cumsum(present) - 1)[g]  # the seen global clusters renumbered 0..k−1 in their order
    k = int(present.sum())
    ell = norms[seen]
    n_draws = max(2, draws_per_cluster * k)
    exact = len(seen) <= n_draws
    if exact:  # every seen light, with its own norm: the exact split search
        d = np.arange(len(seen))
        wt = ell
    else:
        cdf = np.cumsum(ell)
        step = float(cdf[-1]) / n_draws
        d = np.minimum(np.searchsorted(cdf, (rng.random() + np.arange(n_draws)) * step, side="right"),
                       len(seen) - 1)
        wt = np.full(n_draws, step)
    n_draws = len(d)
    x = np.take(rho_local, seen[d], axis=0).astype(np.float64) / ell[d, None]  # (S, D) unit vectors
    xw = x * wt[:, None]
    before = float(_sample_costs(xw, wt, lab[d], k)[3].sum())
    if n_clusters >= len(seen):  # a cluster per seen light: the slice's exact sum, cost 0
        labels[seen] = np.arange(len(seen))
        return labels, norms, before, 0.0
    D = x.shape[1]
    pos = np.arange(n_draws)
    for _ in range(max_rounds):
        if k >= n_clusters:
            break
        dl = lab[d]
        cnt, W, sx, parent, by = _sample_costs(xw, wt, dl, k)
        first = np.r_[0, np.cumsum(cnt)[:-1]]
        # the line through two of each cluster's draws, drawn ∝ w (∝ norm)
        cw = np.cumsum(wt[by])
        base = np.r_[0.0, cw][first]
        last = np.maximum(first + cnt - 1, 0)
        ends = [by[np.clip(np.searchsorted(cw, base + rng.random(k) * W, side="right"), first, last)]
                for _ in (0, 1)]
        line = x[ends[0]] - x[ends[1]]
        flat = np.einsum("kd,kd->k", line, line) <= 1e-24
        if np.any(flat):
            line[flat] = rng.standard_normal((int(flat.sum()), D))
        proj = np.einsum("sd,sd->s", x, line[dl])
        o = np.lexsort((proj, dl))
        sl, ps = dl[o], proj[o]
        left = np.cumsum(xw[o], 0)
        wl = np.cumsum(wt[o])
        seg = first[sl]
        inner = seg > 0
        left[inner] -= left[seg[inner] - 1]  # Σwx and Σw of each segment's first draws
        wl[inner] -= wl[seg[inner] - 1]
        right = sx[sl] - left
        wr = W[sl] - wl
        cost = 2.0 * (np.maximum(0.0, wl * wl - np.einsum("sd,sd->s", left, left))
                      + np.maximum(0.0, wr * wr - np.einsum("sd,sd->s", right, right)))
        nxt = np.minimum(pos + 1, n_draws - 1)
        # a cut between two distinct projections of one cluster (draws after it in the segment)
        cost[(pos - seg + 1 >= cnt[sl]) | ~(ps[nxt] > ps)] = np.inf
        best = np.lexsort((cost, sl))
        head = np.r_[True, sl[best][1:] != sl[best][:-1]]
        pick = np.full(k, -1, np.int64)
        pick[sl[best][head]] = best[head]
        has = pick >= 0
        gain = np.full(k, -np.inf)
        gain[has] = parent[has] - cost[pick[has]]
        ok = np.flatnonzero(has & (cnt >= 2) & np.isfinite(gain) & (gain > 1e-12 * max(parent.max(), 1e-300)))
        if not len(ok):
            break
        take = ok[np.argsort(-gain[ok], kind="stable")[:n_clusters - k]]
        new_id = np.full(k, -1, np.int64)
        new_id[take] = k + np.arange(len(take))
        cut = np.zeros(k)
        cut[take] = 0.5 * (ps[pick[take]] + ps[pick[take] + 1])
        if exact:  # the draws are the lights: their projections decide
            move = (new_id[dl] >= 0) & (proj > cut[dl])
            lab[move] = new_id[dl[move]]
            k += len(take)
            continue
        line32 = line.astype(rho_local.dtype)  # a side of a cut: float32 projections decide it
        members = np.flatnonzero(new_id[lab] >= 0)
        for a in range(0, len(members), PROJECT_CHUNK):
            mem = members[a:a + PROJECT_CHUNK]
            ml = lab[mem]
            p = np.einsum("cd,cd->c", np.take(rho_local, seen[mem], axis=0), line32[ml]) / ell[mem]
            move = p > cut[ml]
            lab[mem[move]] = new_id[ml[move]]
        k += len(take)
    labels[seen] = lab
    return labels, norms, before, float(_sample_costs(xw, wt, lab[d], k)[3].sum())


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


class GlobalClusters:
    """The global clusters' members and global norms in one order, built once per solve, for
    ``slice_representatives``: order (n_g,) the clustered lights sorted by (global label, index);
    start (K + 1,) each cluster's first position in order; cdf (n_g,) float64 the running sum of
    g_j / G_c along order, plus c (so cluster c's values lie in (c, c + 1]; a cluster's sum never
    cancels against the clusters before it); G (K,) Σ g per cluster; position (n,) each light's
    position in order (−1 = not clustered); size (K,). A cluster of zero global norm (a spare
    column given to a light no row sees) weighs its members alike."""

    def __init__(self, global_labels: np.ndarray, global_norms: np.ndarray):
        n = len(global_labels)
        clustered = np.flatnonzero(global_labels >= 0)
        K = int(global_labels.max()) + 1 if len(clustered) else 0
        lab = global_labels[clustered]
        self.order = clustered[np.argsort(lab, kind="stable")]
        self.size = np.bincount(lab, minlength=K)
        self.start = np.r_[0, np.cumsum(self.size)]
        self.G = np.bincount(lab, weights=global_norms[clustered], minlength=K)
        c = global_labels[self.order]
        g = global_norms[self.order]
        share = np.where(self.G[c] > 0, g / np.where(self.G[c] > 0, self.G[c], 1.0), 1.0 / self.size[c])
        self.cdf = np.cumsum(share)
        # a prefix sum restarted per cluster (by subtracting the sum before it) plus c
        before = np.r_[0.0, self.cdf][self.start[:-1]]
        self.cdf += (np.arange(K) - before)[c]
        self.share = share
        self.position = np.full(n, -1, np.int64)
        self.position[self.order] = np.arange(len(self.order))
        self.K = K


def slice_representatives(mine: np.ndarray, sub: np.ndarray, local_norms: np.ndarray, global_labels: np.ndarray,
                          global_norms: np.ndarray, gc: GlobalClusters, rng, beta: float = GLOBAL_MIX):
    """One slice's representatives with the probabilities of ``keep_unseen`` — without a pass over
    all n lights: O(len(mine) + clusters) work plus a few binary searches.

    mine (m,) ascending: the lights the slice's rows see; sub (m,) their refined clusters 0..k−1
    (−1 = none: they count as unseen), each inside one global cluster; local_norms (m,) their ℓ;
    global_labels, global_norms (n,); gc: ``GlobalClusters`` of them. The clusters are
    keep_unseen's: the refined ones, the lights of global cluster c the rows do not see joining c's
    lowest refined cluster, and every global cluster none of whose lights the rows see as one more
    cluster (k, k + 1, … in global label order). Cluster k's representative is drawn with
    p_j = (1 − β) ℓ_j / L_k + β g_j / G_k (L, G: Σℓ and Σg over its members; p = g / G for the
    unseen clusters) as a mixture — with probability 1 − β ∝ ℓ over its seen lights, else ∝ g
    over all its members, the unseen ones found by binary search in gc's order skipping the seen
    ones — and weighs 1/p_j. Returns (chosen (k + orphans,) int64, weight (k + orphans,) float64,
    cluster_of (k + orphans,) its global cluster)."""
    ok = sub >= 0
    mine, sub, ell = mine[ok], sub[ok], local_norms[ok]
    K = gc.K
    k = int(sub.max()) + 1 if len(sub) else 0
    g_seen = global_norms[mine]
    c_seen = global_labels[mine]
    c_of = np.zeros(k, np.int64)
    c_of[sub] = c_seen
    seen_count = np.bincount(c_seen, minlength=K)
    orphans = np.flatnonzero((seen_count == 0) & (gc.size > 0))
    first = np.full(K, k, np.int64)
    np.minimum.at(first, c_of, np.arange(k))
    is_first = first[c_of] == np.arange(k)
    unseen_G = np.where(seen_count < gc.size, np.maximum(gc.G - np.bincount(c_seen, g_seen, K), 0.0), 0.0)
    L = np.bincount(sub, ell, k)
    Gs = np.bincount(sub, g_seen, k)
    Gk = Gs + np.where(is_first, unseen_G[c_of], 0.0)
    # the seen lights by cluster, with their ℓ and g cdfs normalised per cluster (+ k)
    by = np.argsort(sub, kind="stable")
    sb = sub[by]
    cnt = np.bincount(sb, minlength=k)
    start = np.r_[0, np.cumsum(cnt)]

    def cdf_of(w, tot):
        x = np.cumsum(np.divide(w, tot[sb], out=np.zeros(len(w)), where=tot[sb] > 0))
        return x + (np.arange(k) - np.r_[0.0, x][start[:-1]])[sb]
    cdf_l = cdf_of(ell[by], L)
    cdf_g = cdf_of(g_seen[by], Gs)
    u = rng.random(k + len(orphans))
    uk = u[:k]
    local = uk < 1 - beta
    v = np.where(local, uk / (1 - beta), (uk - (1 - beta)) / beta)  # uniform in [0, 1) again
    pick = np.empty(k, np.int64)
    lo, hi = start[:-1], np.maximum(start[1:] - 1, start[:-1])
    a = np.flatnonzero(local)
    pick[a] = by[np.clip(np.searchsorted(cdf_l, a + v[a], side="right"), lo[a], hi[a])]
    chosen = np.empty(k + len(orphans), np.int64)
    chosen[a] = mine[pick[a]]
    glob = np.flatnonzero(~local)
    t = v[glob] * Gk[glob]
    in_seen = t < Gs[glob]
    b = glob[in_seen]
    frac = np.divide(t[in_seen], Gs[b], out=np.zeros(len(b)), where=Gs[b] > 0)
    pick[b] = by[np.clip(np.searchsorted(cdf_g, b + frac, side="right"), lo[b], hi[b])]
    chosen[b] = mine[pick[b]]
    # the unseen lights of global cluster c, in gc's order: the first position i of c with
    # (cdf[i] − c) − (seen share up to i) > τ, by fixed-point iteration over the seen lights' shares
    e = glob[~in_seen]
    ce = c_of[e]
    tau = np.divide(t[~in_seen] - Gs[e], gc.G[ce], out=np.zeros(len(e)), where=gc.G[ce] > 0)
    pos = np.sort(gc.position[mine])  # the seen lights' positions (by cluster, then index)
    shares = np.cumsum(gc.share[pos])
    seg_lo, seg_hi = gc.start[ce], gc.start[ce + 1] - 1
    before = np.searchsorted(pos, seg_lo, side="left")
    base = np.r_[0.0, shares][before]
    seen_share = np.zeros(len(e))
    active = np.arange(len(e))
    at = np.empty(len(e), np.int64)
    while len(active):
        i = np.clip(np.searchsorted(gc.cdf, ce[active] + tau[active] + seen_share[active], side="right"),
                    seg_lo[active], seg_hi[active])
        new = np.r_[0.0, shares][np.searchsorted(pos, i, side="right")] - base[active]
        at[active] = i
        moved = new > seen_share[active]
        seen_share[active] = new
        active = active[moved & (i < seg_hi[active])]
    chosen[e] = gc.order[at]
    # the global clusters none of whose lights the rows see: ∝ g over all their lights
    uo = u[k:]
    chosen[k:] = gc.order[np.clip(np.searchsorted(gc.cdf, orphans + uo, side="right"), gc.start[orphans],
                                  gc.start[orphans + 1] - 1)]
    # p of each chosen light in its cluster (it may be seen although drawn among the unseen ones
    # only by rounding at a cluster's end: its p is the seen one's, as in keep_unseen)
    weight = np.empty(k + len(orphans))
    j = chosen[:k]
    where = np.searchsorted(mine, j)
    where = np.minimum(where, max(len(mine) - 1, 0))
    is_seen = (len(mine) > 0) & (mine[where] == j) if len(mine) else np.zeros(k, bool)
    ell_j = np.where(is_seen, ell[where] if len(mine) else 0.0, 0.0)
    gk = np.where(Gk > 0, Gk, 1.0)
    p = (1 - beta) * ell_j / np.where(L > 0, L, 1.0) + beta * global_norms[j] / gk
    weight[:k] = np.divide(1.0, p, out=np.zeros(k), where=p > 0)  # p = 0 only by rounding at a cluster's end
    go = gc.G[orphans]
    po = np.where(go > 0, global_norms[chosen[k:]] / np.where(go > 0, go, 1.0), 1.0 / gc.size[orphans])
    weight[k:] = np.divide(1.0, po, out=np.zeros(len(po)), where=po > 0)
    return chosen, weight, np.r_[c_of, orphans]


def slice_labels(mine: np.ndarray, sub: np.ndarray, global_labels: np.ndarray, cluster_of: np.ndarray) -> np.ndarray:
    """(n,) int64 keep_unseen's labels of the clusters ``slice_representatives`` drew from (for
    ``mrcs.column_lights``' ratio, which needs every light's cluster): the seen lights' refined
    ones, the others their global cluster's lowest refined one or its own (k + rank)."""
    to = np.full(int(global_labels.max()) + 1 if len(global_labels) else 0, -1, np.int64)
    to[cluster_of[::-1]] = np.arange(len(cluster_of))[::-1]  # the lowest cluster of each global one
    labels = np.where(global_labels >= 0, to[np.maximum(global_labels, 0)], -1)
    ok = sub >= 0
    labels[mine[ok]] = sub[ok]
    return labels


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
        glabels, _ = global_clustering(rho, norms, n_columns, candidates, streams.clustering, tracer.check_cancel,
                                       with_cost=False)
        tasks = []
        before = after = 0.0
        # each slice's gather points in index order (a radix sort where the slices fit 16 bits)
        members = np.split(np.argsort(labels.astype(np.uint16) if len(rows) <= 1 << 16 else labels, kind="stable"),
                           np.cumsum(np.bincount(labels, minlength=len(rows)))[:-1])
        bits = rows_seen(rho, len(rows)) if slice_columns > n_columns and len(rows) > 1 else None
        spread = GlobalClusters(glabels, norms) if bits is not None else None
        for s in range(len(rows)):
            if s % 16 == 0:
                tracer.check_cancel()
            if bits is not None:
                # the lights this slice's rows see, and their columns of ρ on those rows alone: the
                # slice costs O(those lights), not a pass over all n
                mine = seen_by(bits, near[s], len(candidates))
                local = local_columns(rho, mine, near[s])
                sub, lnorm_sub, b, a = refine(local, glabels[mine], slice_columns, streams.clustering)
                chosen, weight, cluster_of = slice_representatives(mine, sub, lnorm_sub, glabels, norms, spread,
                                                                   streams.representatives)
                lab = None if light_sums is None else slice_labels(mine, sub, glabels, cluster_of)
                before += b
                after += a
                tasks.append((members[s], mrcs.column_lights(candidates, lab, chosen, weight, light_sums)))
                if progress is not None and s % 32 == 0:
                    progress(0.15 + 0.1 * s / len(rows), "Refining slices")
                continue
            if slice_columns > n_columns:  # one slice: its rows are all rows
                lab, lnorm, b, a = refine(rho, glabels, slice_columns, streams.clustering)
            else:
                local = np.take(by_row, near[s], axis=1).reshape(len(candidates), -1)  # = reduced_columns of those rows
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
        del rho, by_row, bits, spread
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
