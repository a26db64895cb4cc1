"""Tensor clustering's clustering: slots × frames of a chunk's reduced tensor into rectangles
(Hašan, Velázquez-Armendáriz, Pellacini and Bala 2008; ``core.tensor`` renders the chunks).

The reduced tensor R (n slots × Σ_t 3 r_t, float32) puts a chunk's frames side by side: frame t's
reduced columns are R[:, offsets[t]:offsets[t + 1]]. A cluster is a rectangle, a set of slots L × a
range of frames [a, b], estimated at each of its frames by one representative slot k drawn ∝ ‖ρ_k‖
over [a, b] with weight W/‖ρ_k‖; its cost is MRCS's on the stacked columns,

    cost(L × [a, b]) = 2 (W² − Σ_{t=a..b} ‖Σ_{j∈L} ρ_jt‖²)   (float64, clamped at 0),

the variance summed over the sampled rows of the frames. :func:`tensor_clustering` runs MRCS's
sampling phase on whole-chunk columns, then splits the costliest cluster in lights or in time,
whichever lowers the cost more (a time split's gain needs only the norms' prefix sums over frames,
:func:`best_time_split`); :func:`tensor_representatives` draws one slot per cluster.
"""
from __future__ import annotations

import heapq
from dataclasses import dataclass

import numpy as np

from . import clustering

# A time split must lower the cost by more than this fraction of the cluster's W²: the cost
# differences of a static chunk are float64 rounding (~1e-16 · W²), a real change is far above.
TIME_TOLERANCE = 1e-10


@dataclass
class TensorClusters:
    """A clustering of slots × frames into rectangles.

    members: per cluster, (k_c,) int64 slots (rows of the reduced tensor), each with a non-zero
    norm over the cluster's frames (except spare clusters of unseen slots); first, last: (k,) int64
    the cluster's range of frames (indices into the chunk); cost: (k,) float64 ≥ 0 on the sampled
    rows; light_splits, time_splits: the splits the splitting phase made; seen: slots with a
    non-zero reduced row over the chunk."""
    members: list
    first: np.ndarray
    last: np.ndarray
    cost: np.ndarray
    light_splits: int = 0
    time_splits: int = 0
    seen: int = 0

    def columns_per_frame(self, frames: int) -> np.ndarray:
        """(frames,) int64: the clusters that hold each frame (its representative columns)."""
        diff = np.zeros(frames + 1, np.int64)
        np.add.at(diff, self.first, 1)
        np.add.at(diff, self.last + 1, -1)
        return np.cumsum(diff)[:-1]


def frame_norms2(R: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """Q (n, T) float64: ‖ρ_jt‖² of every slot at every frame, for the reduced tensor R (n, D) whose
    frame t holds the columns offsets[t]:offsets[t + 1] (clustering.CHUNK rows at a time)."""
    T = len(offsets) - 1
    Q = np.zeros((len(R), T))
    for a in range(0, len(R), clustering.CHUNK):
        blk = R[a:a + clustering.CHUNK]
        for t in range(T):
            part = blk[:, offsets[t]:offsets[t + 1]]
            Q[a:a + len(blk), t] = np.einsum("ij,ij->i", part, part, dtype=np.float64)
    return Q


def _frame_sums2(R, offsets, members, a: int, b: int) -> np.ndarray:
    """(b − a + 1,) float64: ‖Σ_{j∈members} ρ_jt‖² for the frames t = a..b."""
    cols = slice(int(offsets[a]), int(offsets[b + 1]))
    S = np.zeros(cols.stop - cols.start)
    for c0 in range(0, len(members), clustering.CHUNK):
        S += R[members[c0:c0 + clustering.CHUNK], cols].sum(0, dtype=np.float64)
    o = offsets[a:b + 2] - offsets[a]
    return np.array([float(S[o[t]:o[t + 1]] @ S[o[t]:o[t + 1]]) for t in range(b - a + 1)])


def best_time_split(Q, members, a: int, b: int, allowed: np.ndarray | None = None):
    """The best split of the cluster members × [a, b] (b > a) into [a, u] and [u + 1, b], from Q
    (``frame_norms2``) alone: the frames' sums ‖Σ_j ρ_jt‖² are the same on both sides of the cut, so

        cost(parent) − cost(left) − cost(right) = 2 (W² − W_left² − W_right²) ≥ 0,

    W the members' summed norms over a frame range. allowed: (b − a,) bool, the boundaries that
    may be cut (None: all). Returns (u, the gain, W² of the cluster)."""
    q = Q[members, a:b + 1]
    left = np.cumsum(q, axis=1)
    right = np.cumsum(q[:, ::-1], axis=1)[:, ::-1]
    W = float(np.sqrt(left[:, -1]).sum())
    Wl = np.sqrt(left[:, :-1]).sum(0)
    Wr = np.sqrt(right[:, 1:]).sum(0)
    gain = 2.0 * (W * W - Wl * Wl - Wr * Wr)
    if allowed is not None:
        gain = np.where(allowed, gain, -np.inf)
    u = int(np.argmax(gain))
    return a + u, float(gain[u]), W * W


def time_split_costs(R, offsets, Q, members, a: int, u: int, b: int) -> tuple[float, float]:
    """cost(members × [a, u]) and cost(members × [u + 1, b]) ≥ 0 (one read of the members' columns)."""
    s2 = _frame_sums2(R, offsets, members, a, b)
    q = Q[members, a:b + 1]
    k = u - a + 1
    Wl, Wr = float(np.sqrt(q[:, :k].sum(1)).sum()), float(np.sqrt(q[:, k:].sum(1)).sum())
    return max(0.0, 2.0 * (Wl * Wl - float(s2[:k].sum()))), max(0.0, 2.0 * (Wr * Wr - float(s2[k:].sum())))


@dataclass
class SlotDraws:
    """The clustering's random numbers tied to the slots' light identities instead of drawn in
    sequence from a generator: ``centre`` and ``ends`` (n,) float64 in (0, 1), one of each per slot
    (``slot_uniforms`` with two salts). A generator's draws are taken by position (an inverse CDF
    over the slots' order), so when a chunk's norms differ a little from the last chunk's, every
    centre and split line after the first change moves to other lights; a light's own number
    decides whether it is a centre (:func:`rounded_counts`) or a split line's end
    (:func:`race_ends`) in every chunk, so the next chunk's clusters, and their representatives
    (``tensor_representatives``), stay where the data stay."""
    centre: np.ndarray
    ends: np.ndarray

    @classmethod
    def of(cls, salt: int, identities: np.ndarray) -> "SlotDraws":
        """The draws of the slots ``identities`` (n,) int64 from a 64-bit ``salt``."""
        return cls(slot_uniforms(salt, identities), slot_uniforms(int(salt) ^ 0x5DEECE66D, identities))


def rounded_counts(p: np.ndarray, n_draws: int, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Sampling-phase centres (k,) int64 and their draw counts (k,): slot i is drawn ⌊λ_i⌋ times,
    and once more when u_i < λ_i − ⌊λ_i⌋ (λ_i = n_draws · p_i, so E[count_i] = λ_i as with n_draws
    draws with replacement, and Σ counts ≈ n_draws). p: (n,) the draw probabilities; u: (n,) the
    slots' own uniforms (``SlotDraws.centre``), so a slot's count only changes when its own λ does."""
    lam = float(n_draws) * p
    base = np.floor(lam)
    counts = (base + (u < lam - base)).astype(np.int64)
    centres = np.flatnonzero(counts > 0)
    return centres, counts[centres]


def race_ends(norms: np.ndarray, u: np.ndarray) -> tuple[int, int]:
    """The two ends of a split line among a cluster's n ≥ 2 members: the two smallest scores
    −log u_i / ‖ρ_i‖ (an exponential race, drawing ∝ norm without replacement; norms (n,) and
    their slots' uniforms u (n,), ``SlotDraws.ends``), in score order."""
    with np.errstate(divide="ignore"):
        score = np.where(norms > 0, -np.log(u) / np.where(norms > 0, norms, 1.0), np.inf)
    two = np.argpartition(score, 1)[:2]
    two = two[np.lexsort((two, score[two]))]
    return int(two[0]), int(two[1])


def tensor_clustering(R: np.ndarray, offsets: np.ndarray, Q: np.ndarray, n_columns: int,
                      brightness: np.ndarray, rng: np.random.Generator, check=None,
                      in_place: bool = False, split_in_time: bool = True,
                      draws: SlotDraws | None = None) -> TensorClusters:
    """Cluster the slots × frames of the reduced tensor R (n, D) float32 (frame t in the columns
    offsets[t]:offsets[t + 1], Q = ``frame_norms2``) into rectangles, at most ``n_columns`` of them
    holding any one frame (module docstring, step 3). brightness: (n,) float64, the order in which
    unseen slots get spare columns (their largest light luminance over the frames). check() is
    called every 64 splits (cancellation). split_in_time: False keeps every cluster over all the
    frames (light splits only: for frames whose rows lie at different pixels, where a change of
    the norms over the frames is no change in time). in_place: the seen rows may be moved to the front of R
    (``clustering.compact``) instead of copied out; R is garbage afterwards. draws: the slots' own
    numbers for the sampling phase's centres and the split lines' ends (:class:`SlotDraws`;
    None: drawn from ``rng``, which also draws the split directions of lines whose ends coincide)."""
    n, T = Q.shape
    norms = np.sqrt(Q.sum(1))
    seen = np.flatnonzero(norms > 0)
    last = T - 1
    if n_columns >= len(seen):  # a cluster per seen slot, spare columns to the brightest unseen ones
        unseen = np.flatnonzero(norms <= 0)
        spare = unseen[np.argsort(-brightness[unseen], kind="stable")[:n_columns - len(seen)]]
        members = [np.array([j], np.int64) for j in np.concatenate([seen, spare]).astype(np.int64)]
        k = len(members)
        return TensorClusters(members, np.zeros(k, np.int64), np.full(k, last, np.int64), np.zeros(k),
                              seen=len(seen))
    rho = (clustering.compact(R, seen) if in_place else R[seen]) if len(seen) < n else R
    q = Q[seen]
    nrm = norms[seen]
    centre_draw = split_ends = None
    if draws is not None:
        uc, ue = draws.centre[seen], draws.ends[seen]
        centre_draw = lambda p, k: rounded_counts(p, k, uc)  # noqa: E731
        split_ends = lambda norms_m, m: race_ends(norms_m, ue if m is None else ue[m])  # noqa: E731
    labels = clustering.sampling_phase(rho, nrm, (2 * n_columns) // 3, rng, draw=centre_draw)
    k0 = int(labels.max()) + 1
    groups = np.split(np.argsort(labels, kind="stable"), np.cumsum(np.bincount(labels, minlength=k0))[:-1])
    groups = [g for g in groups if len(g)]
    compact_labels = np.empty(len(labels), np.int64)
    for c, g in enumerate(groups):
        compact_labels[g] = c
    costs = clustering.cluster_costs(rho, nrm, compact_labels, len(groups))
    clusters = [[g, 0, last, float(c)] for g, c in zip(groups, costs)]
    heap = [(-c[3], i) for i, c in enumerate(clusters)]
    heapq.heapify(heap)
    count = np.full(T, len(clusters), np.int64)  # columns each frame spends
    scratch = np.zeros(len(seen))
    final: list[int] = []
    light_splits = time_splits = steps = 0

    def push(m, a, b, cost):
        clusters.append([m, a, b, cost])
        heapq.heappush(heap, (-cost, len(clusters) - 1))

    while heap:
        if check is not None and steps % 64 == 0:
            check()  # e.g. raise RenderCancelled when the user pressed Esc
        steps += 1
        neg, i = heapq.heappop(heap)
        m, a, b, cost = clusters[i]
        if cost <= 0:  # the costliest costs nothing: so does every other
            final += [i] + [j for _, j in heap]
            break
        free = count[a:b + 1] < n_columns
        can_light = len(m) >= 2 and bool(free.all())
        unlock = len(m) >= 2 and bool(free.any()) and not free.all()
        split_t = None
        if split_in_time and b > a and (can_light or unlock):
            allowed = None if can_light else free[:-1] != free[1:]
            u, gain_t, W2 = best_time_split(q, m, a, b, allowed)
            if unlock or gain_t > TIME_TOLERANCE * W2:
                split_t = (u, gain_t)
        if can_light:
            cols = slice(int(offsets[a]), int(offsets[b + 1]))
            scratch[m] = np.sqrt(q[m, a:b + 1].sum(1))
            left, cl, cr = clustering.best_split(rho[:, cols], scratch, rng, m, ends=split_ends)
            if split_t is None or cost - (cl + cr) > split_t[1]:  # a tie goes to time: no extra column
                clusters[i][0], clusters[i][3] = m[left], cl
                heapq.heappush(heap, (-cl, i))
                push(m[~left], a, b, cr)
                count[a:b + 1] += 1
                light_splits += 1
                continue
        if split_t is None:
            final.append(i)
            continue
        u = split_t[0]
        cl_t, cr_t = time_split_costs(rho, offsets, q, m, a, u, b)
        time_splits += 1
        clusters[i] = None  # replaced by its two halves, without the slots a half does not see
        for lo, hi, c in ((a, u, cl_t), (u + 1, b, cr_t)):
            keep = m[q[m, lo:hi + 1].sum(1) > 0]
            if len(keep):
                push(keep, lo, hi, c)
            else:  # nothing the rows see there: its frames spend no column on it
                count[lo:hi + 1] -= 1
    final = sorted(set(final))
    members = [seen[clusters[i][0]] for i in final]
    return TensorClusters(members, np.array([clusters[i][1] for i in final], np.int64),
                          np.array([clusters[i][2] for i in final], np.int64),
                          np.array([clusters[i][3] for i in final], np.float64),
                          light_splits, time_splits, len(seen))


def slot_uniforms(salt: int, identities: np.ndarray) -> np.ndarray:
    """(n,) float64 in (0, 1): one uniform per light identity (int64, e.g. ``core.tensor``'s slot
    identities), a counter-based draw (splitmix64 of the identity mixed with ``salt``, a 64-bit word
    from the representatives stream): the same identity gets the same number in every chunk and
    whatever else the chunk holds, independent numbers for distinct identities."""
    with np.errstate(over="ignore"):
        x = np.asarray(identities, np.int64).astype(np.uint64) ^ np.uint64(int(salt) & 0xFFFFFFFFFFFFFFFF)
        for _ in range(2):
            x = x + np.uint64(0x9E3779B97F4A7C15)
            z = x
            z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
            z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
            x = z ^ (z >> np.uint64(31))
    return ((x >> np.uint64(11)).astype(np.float64) + 0.5) * 2.0 ** -53


def tensor_representatives(tc: TensorClusters, Q: np.ndarray, u: np.ndarray):
    """One slot per cluster, drawn ∝ its norm over the cluster's frames, with weight W/‖ρ_k‖ (a
    cluster of an unseen slot has weight 1). Q: (n, T) ``frame_norms2``; u: (n,) float64 in (0, 1),
    one uniform per slot (``slot_uniforms``).

    The draw is an exponential race: cluster C picks the member k that minimises E_k/‖ρ_k‖ with
    E_k = −log u_k, which picks k with probability ‖ρ_k‖/W exactly; the clusters holding a frame are
    disjoint, so their draws are independent (unbiased, as ``mrcs.representatives``). A slot keeps
    its number in every cluster and chunk it falls in, so where the chunk after a boundary clusters
    a light with much the same neighbours, the same light wins again: the representatives carry
    over the chunk boundary and the image's error pattern does not jump there (less flicker).
    Returns (slots (k,) int64, weights (k,) float64), in the clusters' order."""
    if not tc.members:
        return np.zeros(0, np.int64), np.zeros(0)
    sizes = np.array([len(m) for m in tc.members])
    slot = np.concatenate(tc.members)
    label = np.repeat(np.arange(len(tc.members)), sizes)
    frames = np.arange(Q.shape[1])
    inside = (frames[None, :] >= tc.first[label, None]) & (frames[None, :] <= tc.last[label, None])
    norm = np.sqrt(np.where(inside, Q[slot], 0.0).sum(1))
    W = np.bincount(label, weights=norm, minlength=len(sizes))
    with np.errstate(divide="ignore"):
        score = np.where(norm > 0, -np.log(u[slot]) / np.where(norm > 0, norm, 1.0), np.inf)
    order = np.lexsort((slot, score, label))  # per cluster the smallest score first (ties: the lower slot)
    first = order[np.r_[0, np.cumsum(sizes)[:-1]]]
    k = norm[first]
    weight = np.where(k > 0, W / np.where(k > 0, k, 1.0), 1.0)
    return slot[first], weight
