"""Clustering reduced columns (Hašan, Pellacini, Bala 2007, §4 of the MRCS paper; docs/architecture.md §5).

Each light j has a reduced column ρ_j ∈ R^{3r} (its contribution to the r sampled rows, RGB stacked).
The cost of a cluster C is

    cost(C) = Σ_{i,j ∈ C} ‖ρ_i‖‖ρ_j‖ ‖ρ̂_i − ρ̂_j‖²  =  2 (W² − ‖Σ_{i∈C} ρ_i‖²),   W = Σ_{i∈C} ‖ρ_i‖,

twice the variance of the cluster's one-sample estimate on the sampled rows. All sums are float64
and costs are clamped at 0 (they are differences of nearly equal squares).

``cluster_columns`` runs the paper's two phases: a sampling phase (⌊2c/3⌋ centres drawn ∝ α) and a
splitting phase (the costliest cluster is split along a random line at the split point minimising
the children's cost, found in O(1) per point from prefix sums).

Memory: ρ is read CHUNK columns at a time (converted to float64 chunk by chunk), so clustering
adds O(CHUNK·D + n) to the float32 ρ it is given, never a float64 or fancy-indexed copy of it —
at a million lights and 300 rows ρ alone is 3.6 GB. CHUNK also fixes the order of every sum
(a numerics constant, not a tuning knob), so labels and costs do not depend on how ρ was built.
"""
from __future__ import annotations

import heapq

import numpy as np

CHUNK = 4096


def _rows64(rho: np.ndarray, index, a: int, b: int) -> np.ndarray:
    """Rows a:b of rho (or of rho[index]) as a float64 copy (b − a, D)."""
    return (rho[a:b] if index is None else rho[index[a:b]]).astype(np.float64)


def compact(rho: np.ndarray, keep: np.ndarray) -> np.ndarray:
    """Move the rows keep (sorted ascending) of rho to its front, in place, CHUNK rows at a time;
    returns the view rho[:len(keep)]. No copy of the kept rows is made (each chunk is read before
    it is written over: keep[i] ≥ i)."""
    for a in range(0, len(keep), CHUNK):
        src = keep[a:a + CHUNK]
        if src[0] != a or src[-1] != a + len(src) - 1:
            rho[a:a + len(src)] = rho[src]
    return rho[:len(keep)]


def column_norms(rho: np.ndarray) -> np.ndarray:
    """‖ρ_j‖ for reduced columns rho (n, D) → (n,) float64."""
    out = np.empty(len(rho))
    for a in range(0, len(rho), CHUNK):
        blk = rho[a:a + CHUNK]
        out[a:a + CHUNK] = np.sqrt(np.einsum("ij,ij->i", blk, blk, dtype=np.float64))
    return out


def cluster_cost(rho: np.ndarray, norms: np.ndarray | None = None) -> float:
    """cost(C) = 2 (W² − ‖Σρ‖²) ≥ 0 for the columns rho (n, D) of one cluster."""
    if norms is None:
        norms = column_norms(rho)
    w = float(np.sum(norms))
    s = np.zeros(rho.shape[1])
    for a in range(0, len(rho), CHUNK):
        s += rho[a:a + CHUNK].sum(0, dtype=np.float64)
    return max(0.0, 2.0 * (w * w - float(s @ s)))


def pairwise_cost(rho: np.ndarray) -> float:
    """The definition, Σ over ordered pairs ‖ρ_i‖‖ρ_j‖‖ρ̂_i − ρ̂_j‖² (O(n²); for tests)."""
    rho = rho.astype(np.float64)
    n = np.linalg.norm(rho, axis=1)
    keep = n > 0
    x = rho[keep] / n[keep, None]
    w = n[keep]
    diff = x[:, None, :] - x[None, :, :]
    return float(np.sum(w[:, None] * w[None, :] * np.sum(diff * diff, -1)))


def sampling_phase(rho: np.ndarray, norms: np.ndarray, n_draws: int, rng: np.random.Generator,
                   draw=None) -> np.ndarray:
    """Labels (n,) int64 from the sampling phase.

    α_i = ‖ρ_i‖ Σ_j‖ρ_j‖ − ρ_i · Σ_j ρ_j; n_draws centres are drawn ∝ α with replacement, each
    distinct centre k weighted w_k = Σ over its draws of 1/p_k, and every column i joins
    argmin_k w_k (‖ρ_k‖‖ρ_i‖ − ρ_k·ρ_i) (ties → the lowest centre index). draw(p (n,), n_draws) →
    (centres (k,) sorted distinct int64, their draw counts (k,)) replaces the draws from ``rng``
    (``core.tensor_clustering``'s per-light draws, the same for a light in every chunk)."""
    n = len(rho)
    total = np.zeros(rho.shape[1])
    for a in range(0, n, CHUNK):
        total += rho[a:a + CHUNK].sum(0, dtype=np.float64)
    W = float(norms.sum())
    alpha = np.empty(n)
    for a in range(0, n, CHUNK):
        alpha[a:a + CHUNK] = norms[a:a + CHUNK] * W - _rows64(rho, None, a, a + CHUNK) @ total
    np.maximum(alpha, 0, out=alpha)
    if not alpha.sum() > 0 or n_draws < 1:
        return np.zeros(n, np.int64)
    p = alpha / alpha.sum()
    if draw is None:
        draws = rng.choice(n, size=n_draws, replace=True, p=p)
        centres, counts = np.unique(draws, return_counts=True)
    else:
        centres, counts = draw(p, n_draws)
        if not len(centres):
            return np.zeros(n, np.int64)
    weight = counts / (p[centres] * n_draws)
    # Coincident duplicate lights have identical columns. Drawn as several centres they held a
    # cluster each (the last line below) and spent the budget on one light; they are one centre,
    # with the weights of its copies summed (tests/core/test_stress.py).
    _, first, same = np.unique(rho[centres], axis=0, return_index=True, return_inverse=True)
    if len(first) < len(centres):
        keep = np.sort(first)
        weight = np.bincount(np.searchsorted(keep, first)[same.reshape(-1)], weights=weight,
                             minlength=len(keep))
        centres = centres[keep]
    crho = rho[centres].astype(np.float64)
    cnorm = norms[centres]
    labels = np.empty(n, np.int64)
    for a in range(0, n, CHUNK):
        dist = weight[None, :] * (norms[a:a + CHUNK, None] * cnorm[None, :] - _rows64(rho, None, a, a + CHUNK) @ crho.T)
        labels[a:a + CHUNK] = np.argmin(dist, axis=1)
    # a centre always belongs to its own cluster (distance 0, unless tied with an identical centre)
    labels[centres] = np.arange(len(centres))
    return labels


def best_split(rho: np.ndarray, norms: np.ndarray, rng: np.random.Generator, members: np.ndarray | None = None,
               ends=None):
    """Split one cluster in two: the columns rho[members] (all of rho when members is None),
    n ≥ 2 of them, with norms (len(rho),) ‖ρ‖ of every column of rho.

    Projects the normalised columns on the line through two norm-sampled columns (a random
    direction if those coincide), sorts, and picks the split point minimising cost(left) +
    cost(right) from prefix sums of W and Σρ. Falls back to a median split when all projections
    are equal. Works CHUNK columns at a time (memory O(CHUNK·D + n), no copy of the cluster).
    ends(member norms (n,), members or None) → (a, b), positions among the members, replaces the
    norm-sampled columns' draw from ``rng`` (``core.tensor_clustering``'s per-light race).
    Returns (left mask (n,) bool over the members, cost_left, cost_right)."""
    nrm = norms if members is None else norms[members]
    n = len(nrm)
    D = rho.shape[1]
    if n == 2:  # the only split
        r2 = _rows64(rho, members, 0, 2)
        c = [max(0.0, 2.0 * (nrm[i] ** 2 - float(r2[i] @ r2[i]))) for i in (0, 1)]
        return np.array([True, False]), c[0], c[1]
    inv = 1.0 / np.maximum(nrm, 1e-300)
    cdf = np.cumsum(nrm)
    S = None
    proj = None
    for attempt in range(4):
        if attempt == 0:  # the line through two columns drawn ∝ norm
            if ends is None:
                a, b = np.minimum(np.searchsorted(cdf, rng.random(2) * cdf[-1], side="right"), n - 1)
            else:
                a, b = ends(nrm, members)
            ends = _rows64(rho, members, a, a + 1)[0] * inv[a], _rows64(rho, members, b, b + 1)[0] * inv[b]
            line = ends[0] - ends[1]
        else:
            line = rng.standard_normal(D)
        if not float(line @ line) > 1e-24:
            continue
        proj = np.empty(n)
        first = S is None
        if first:
            S = np.zeros(D)
        for c0 in range(0, n, CHUNK):
            blk = _rows64(rho, members, c0, c0 + CHUNK)
            if first:
                S += blk.sum(0)
            proj[c0:c0 + CHUNK] = (blk @ line) * inv[c0:c0 + CHUNK]
        lo, hi = proj.min(), proj.max()
        if hi - lo > 1e-12 * max(1.0, abs(lo), abs(hi)):
            break
        proj = None
    if S is None:
        S = np.zeros(D)
        for c0 in range(0, n, CHUNK):
            S += _rows64(rho, members, c0, c0 + CHUNK).sum(0)
    if proj is None:
        order = np.arange(n)
        cut = n // 2 - 1
    else:
        order = np.argsort(proj, kind="stable")
    sorted_members = order if members is None else members[order]
    wl = np.cumsum(nrm[order])[:-1]
    W = cdf[-1]
    # ‖Σ left‖² and ‖Σ right‖² at every split point, from a running prefix sum over the sorted
    # columns (a carry between chunks keeps it one sequential float64 sum)
    sq_l = np.empty(n - 1)
    sq_r = np.empty(n - 1)
    carry = np.zeros(D)
    for c0 in range(0, n - 1, CHUNK):
        c1 = min(c0 + CHUNK, n - 1)
        sl = _rows64(rho, sorted_members, c0, c1)
        sl[0] += carry
        np.cumsum(sl, axis=0, out=sl)
        carry = sl[-1].copy()
        sq_l[c0:c1] = np.einsum("ij,ij->i", sl, sl)
        np.subtract(S[None, :], sl, out=sl)
        sq_r[c0:c1] = np.einsum("ij,ij->i", sl, sl)
    cost_l = np.maximum(0.0, 2.0 * (wl * wl - sq_l))
    cost_r = np.maximum(0.0, 2.0 * ((W - wl) ** 2 - sq_r))
    if proj is not None:
        cut = int(np.argmin(cost_l + cost_r))
    left = np.zeros(n, bool)
    left[order[:cut + 1]] = True
    return left, float(cost_l[cut]), float(cost_r[cut])


def prefix_sums(x: np.ndarray):
    """In place, x (k, c) float64 → its running sums down axis 0, the same values as
    ``np.cumsum(x, 0)`` (each row added to the sum of the rows above it, in order) but in
    cache-sized chunks of rows, each chunk's first row carrying the sum so far: several times
    faster than one cumsum down a wide array, whose column-wise walk misses the cache on every row."""
    step = max(16, (1 << 17) // max(1, x.shape[1]))  # about 1 MB of float64 per chunk
    for a in range(0, len(x), step):
        if a:
            x[a] += x[a - 1]
        np.cumsum(x[a:a + step], 0, out=x[a:a + step])


def cluster_costs(rho: np.ndarray, norms: np.ndarray, labels: np.ndarray, k: int | None = None) -> np.ndarray:
    """cost(C) of every cluster 0..k−1 given by labels (n,), at once: (k,) float64 ≥ 0."""
    k = int(labels.max()) + 1 if k is None else k
    W = np.bincount(labels, weights=norms, minlength=k)
    S = np.zeros((k, rho.shape[1]))
    # Σρ per cluster over its members in index order, CHUNK at a time (np.add.at over all of
    # rho, the same sums, is ~7× slower and needed a float64 copy of it)
    order = np.argsort(labels, kind="stable")
    sizes = np.bincount(labels, minlength=k)
    bounds = np.r_[0, np.cumsum(sizes)]
    for c in np.flatnonzero(sizes > CHUNK):
        for a in range(bounds[c], bounds[c + 1], CHUNK):
            S[c] += np.take(rho, order[a:min(a + CHUNK, bounds[c + 1])], axis=0).sum(0, dtype=np.float64)
    # clusters of at most CHUNK members: whole clusters together, about CHUNK columns per piece,
    # each cluster's sum one sequential float64 sum in index order (the same sums as above)
    small = np.flatnonzero((sizes > 0) & (sizes <= CHUNK))
    piece = bounds[small] // CHUNK
    for cs in np.split(small, np.flatnonzero(np.diff(piece)) + 1) if len(small) else ():
        a = bounds[cs[0]]
        blk = np.take(rho, order[a:bounds[cs[-1] + 1]], axis=0).astype(np.float64)
        S[cs] = np.add.reduceat(blk, bounds[cs] - a, axis=0)
    return np.maximum(0.0, 2.0 * (W * W - np.einsum("ij,ij->i", S, S)))


def splitting_phase(rho: np.ndarray, norms: np.ndarray, labels: np.ndarray, n_clusters: int,
                    rng: np.random.Generator, check=None) -> np.ndarray:
    """Split the costliest cluster until there are n_clusters (or every cost is 0).
    labels: (n,) int64 initial clusters 0..k−1. check() is called every 64 splits (cancellation).
    Returns new labels (n,) int64."""
    labels = labels.copy()
    k0 = int(labels.max()) + 1 if len(labels) else 0
    members = (np.split(np.argsort(labels, kind="stable"), np.cumsum(np.bincount(labels, minlength=k0))[:-1])
               if k0 else [])
    members = [m for m in members if len(m)]
    compact = np.empty(len(labels), np.int64)
    for k, m in enumerate(members):
        compact[m] = k
    costs = cluster_costs(rho, norms, compact, len(members)) if len(members) else np.zeros(0)
    heap = [(-float(c), k) for k, c in enumerate(costs)]
    heapq.heapify(heap)
    while len(members) < n_clusters and heap:
        if check is not None and len(members) % 64 == 0:
            check()  # e.g. raise RenderCancelled when the user pressed Esc
        neg_cost, k = heapq.heappop(heap)
        m = members[k]
        if -neg_cost <= 0 or len(m) < 2:
            break
        left, cl, cr = best_split(rho, norms, rng, m)
        members[k] = m[left]
        members.append(m[~left])
        heapq.heappush(heap, (-cl, k))
        heapq.heappush(heap, (-cr, len(members) - 1))
    out = np.empty(len(labels), np.int64)
    for k, m in enumerate(members):
        out[m] = k
    return out


def split_in_rounds(rho: np.ndarray, norms: np.ndarray, labels: np.ndarray, n_clusters: int,
                    rng: np.random.Generator, max_rounds: int = 64) -> np.ndarray:
    """Splitting phase in vectorised rounds, for many small clusters (no solver calls it since
    LightSlice's refinement samples its splits, ``lightslice.refine``; it is the exact search the
    tests and ``examples/bench/slice_refine.py`` compare that with): each round finds the best
    split of *every* cluster at once (a random line through two norm-sampled columns per cluster,
    segmented prefix sums over the sorted projections) and applies the splits with the largest
    cost reduction, at most as many as the budget n_clusters has left. Costs never rise.
    labels (n,) int64 0..k−1 → new labels."""
    labels = labels.astype(np.int64, copy=True)
    n = len(labels)
    if n == 0:
        return labels
    k = int(labels.max()) + 1
    r64 = rho.astype(np.float64)
    x = r64 / np.maximum(norms, 1e-300)[:, None]
    for _ in range(max_rounds):
        if k >= n_clusters:
            break
        sizes = np.bincount(labels, minlength=k)
        tot = np.bincount(labels, weights=norms, minlength=k)
        start = np.r_[0, np.cumsum(sizes)[:-1]]
        by_label = np.argsort(labels, kind="stable")
        cn = np.cumsum(norms[by_label])
        base = np.r_[0.0, cn][start]
        ends = start + sizes - 1

        def draw():
            i = np.searchsorted(cn, base + rng.random(k) * tot, side="right")
            return by_label[np.clip(i, start, ends)]

        line = np.take(x, draw(), axis=0) - np.take(x, draw(), axis=0)
        flat = np.einsum("kd,kd->k", line, line) <= 1e-24
        if np.any(flat):
            line[flat] = rng.standard_normal((int(flat.sum()), x.shape[1]))
        proj = np.einsum("nd,nd->n", x, np.take(line, labels, axis=0))
        order = np.lexsort((proj, labels))
        lab = labels[order]
        cw = np.cumsum(norms[order])
        sl = np.take(r64, order, axis=0)
        prefix_sums(sl)
        wl = cw - np.r_[0.0, cw][start][lab]
        before = np.zeros((k, sl.shape[1]))  # each segment's prefix sum just before it
        inner = start > 0
        before[inner] = sl[start[inner] - 1]
        sl -= np.take(before, lab, axis=0)  # Σρ of each segment's first columns
        S = np.zeros((k, r64.shape[1]))  # Σρ per cluster, in index order (as np.add.at sums, 10× faster)
        filled = sizes > 0
        S[filled] = np.add.reduceat(np.take(r64, by_label, axis=0), start[filled], axis=0)
        sr = np.take(S, lab, axis=0)
        sr -= sl
        W = tot[lab]
        cost_l = np.maximum(0.0, 2.0 * (wl * wl - np.einsum("ij,ij->i", sl, sl)))
        cost_r = np.maximum(0.0, 2.0 * ((W - wl) ** 2 - np.einsum("ij,ij->i", sr, sr)))
        total = cost_l + cost_r
        total[ends[lab] == np.arange(n)] = np.inf  # no split after a segment's last column
        best = np.lexsort((total, lab))
        first = np.r_[True, lab[best][1:] != lab[best][:-1]]
        pick = best[first]  # best split position of each cluster, in label order
        parent = np.maximum(0.0, 2.0 * (tot * tot - np.einsum("ij,ij->i", S, S)))
        gain = parent - total[pick]
        ok = np.flatnonzero((sizes >= 2) & np.isfinite(total[pick]) & (gain > 1e-12 * max(parent.max(), 1e-300)))
        if not len(ok):
            break
        take = ok[np.argsort(-gain[ok], kind="stable")[:n_clusters - k]]
        new_id = np.full(k, -1, np.int64)
        new_id[take] = k + np.arange(len(take))
        split_at = np.full(k, n, np.int64)
        split_at[take] = pick[take]
        pos = np.arange(n)
        move = (new_id[lab] >= 0) & (pos > split_at[lab])
        labels[order[move]] = new_id[lab[move]]
        k += len(take)
    return labels


def cluster_columns(rho: np.ndarray, n_clusters: int, rng: np.random.Generator,
                    norms: np.ndarray | None = None, check=None) -> np.ndarray:
    """Labels (n,) int64 in 0..k−1, k ≤ n_clusters: sampling phase with ⌊2c/3⌋ draws, then
    splitting to c. Columns must have non-zero norm. check: see ``splitting_phase``."""
    n = len(rho)
    if norms is None:
        norms = column_norms(rho)
    if n_clusters >= n:
        return np.arange(n, dtype=np.int64)
    labels = sampling_phase(rho, norms, (2 * n_clusters) // 3, rng)
    labels = splitting_phase(rho, norms, labels, n_clusters, rng, check)
    return labels


def total_cost(rho: np.ndarray, labels: np.ndarray, norms: np.ndarray | None = None) -> float:
    """Σ_C cost(C) over the clusters given by labels."""
    if norms is None:
        norms = column_norms(rho)
    if not len(labels):
        return 0.0
    return float(cluster_costs(rho, norms, labels).sum())
