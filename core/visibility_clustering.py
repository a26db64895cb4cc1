"""Visibility clustering (Davidovič, Křivánek, Hašan, Slusallek, Bala 2010; docs/architecture.md §5).

The matrix factors as A = V ⊙ S: binary visibility times unoccluded shading. Shading is cheap and
exact; visibility costs a ray. So cluster only visibility: every light j of a cluster C borrows the
visibility of the cluster's representative k,

    Â_ij = S_ij · V_ik,    I_i ≈ Σ_C V_{i,k(C)} Σ_{j∈C} S_ij,

which costs one shadow ray per gather point and cluster. The sum over C's members is needed only
where V_{i,k(C)} = 1, so the visibility is traced first and only the lights of the clusters a
tile of nearby gather points sees are shaded (about the visible share of the lights, a quarter on
the hall), with the image of shading every light.

The clusters come from sampled rows (as in MRCS) by top-down splitting of the expected L2 error
of the reduced matrix caused by the shared visibility, with the representative drawn ∝ w_k (its
unoccluded shading on the rows):

    cost(C) = E_k Σ_{j∈C} Σ_i S_ij² (V_ij − V_ik)²
            = Σ_j A_j + (1/W) (Σ_k w_k v_k) · (Σ_j b_j − 2 Σ_j a_j),

with, per light, b_j = (S_ij²)_i (RGB summed), a_j = b_j ⊙ v_j, A_j = Σ_i a_ij, v_j = (V_ij)_i and
W = Σ_C w_k — sums over the cluster only, so prefix sums give every split point in O(r).
"""
from __future__ import annotations

import heapq
import mmap
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from . import clustering, matrix
from .gather import GatherPoints
from .lights import DIRECTIONAL, LightSet
from .mrcs import pick_rows
from .stats import phase, sub_progress

if TYPE_CHECKING:
    from .solve_context import SolveContext


TERM_CHUNK = 4096  # lights per chunk while building RowTerms (bounds the float64 temporaries)
SPLIT_CHUNK = 2048  # split points per chunk of the split costs' dot products (cache-sized pieces)
SPLIT_PIECE_BYTES = 1 << 29  # a cluster's row terms are gathered at most this much at a time (whole SPLIT_CHUNKs)
ROW_PIECE_BYTES = 1 << 26  # the rows' light pieces hold at least this much (whole TERM_CHUNKs): 64 MB, few maps


@dataclass
class RowTerms:
    """Per-light sums over the sampled rows (r rows, n lights).

    The split costs take prefix sums of two per-light rows side by side, q_j = [w_j v_j | b_j − 2 a_j]
    (2r float64), with b_j = (S_ij²)_i (RGB summed), a_j = b_j ⊙ v_j, v_j = (V_ij)_i; ``rows`` gathers
    them for some lights (as two (k, r) arrays). Stored: v (n, r) bool, B (n, r) float64 = b − 2a
    (= ±b), A: (n,) Σ_i a_ij, w: (n,) representative weight Σ_i S_ij. w_j v_j is formed from w and
    v where it is gathered (the same float64 values as storing it): 9·r bytes per light, not 16·r."""
    v: np.ndarray
    B: np.ndarray
    A: np.ndarray
    w: np.ndarray

    @property
    def r(self) -> int:
        return self.B.shape[1]

    def rows(self, index) -> tuple[np.ndarray, np.ndarray]:
        """q for the lights ``index`` (int array): (w v, b − 2a), two new (len(index), r) float64 arrays."""
        return self.v[index] * self.w[index, None], self.B[index]

    def piece(self) -> int:
        """Lights per gathered piece of row terms: SPLIT_PIECE_BYTES of them, whole SPLIT_CHUNKs."""
        return max(1, SPLIT_PIECE_BYTES // (16 * max(1, self.r) * SPLIT_CHUNK)) * SPLIT_CHUNK

    @staticmethod
    def from_rows(S, V: np.ndarray) -> "RowTerms":
        """S: (r, n, 3) float32 unoccluded RGB shading on the rows, or a list of its light pieces, each
        a whole number of TERM_CHUNKs but the last (``rows_split(pieces=True)``: emptied here, each
        piece freed once its terms are built); V: (r, n) bool visibility. Built in chunks of
        TERM_CHUNK lights."""
        r, n = V.shape
        v = np.ascontiguousarray(V.T)
        B = np.empty((n, r))
        A, w = np.empty(n), np.empty(n)
        pieces = S if isinstance(S, list) else None
        piece, p0 = None, 0  # the current piece of S (list path) and its first light
        a = 0
        while a < n:
            if pieces is not None and (piece is None or a >= p0 + piece.shape[1]):
                piece, p0 = None, a  # the used piece freed first
                piece = pieces.pop(0)
            sl = slice(a, min(a + TERM_CHUNK, n if piece is None else p0 + piece.shape[1]))
            s64 = (S[:, sl] if piece is None else piece[:, sl.start - p0:sl.stop - p0]).astype(np.float64)
            b = np.einsum("rnc,rnc->nr", s64, s64)
            vf = V[:, sl].T.astype(np.float64)  # F-ordered, as ab and so A's sums were before (bit-identical)
            w[sl] = s64.sum(axis=(0, 2))
            ab = b * vf
            A[sl] = ab.sum(1)
            np.subtract(b, 2 * ab, out=B[sl])
            a = sl.stop
        del piece
        return RowTerms(v, B, A, w)


def _q_sum(t: RowTerms, members) -> tuple[np.ndarray, np.ndarray]:
    """Σ_{j∈members} q_j as (Σ w v, Σ (b − 2a)), each (r,) float64, one sequential sum in members'
    order (as q[members].sum(0)), ``RowTerms.piece`` lights at a time."""
    s = None
    for a in range(0, len(members), t.piece()):
        Q = t.rows(members[a:a + t.piece()])
        if s is not None:
            for x, c in zip(Q, s):
                x[0] += c
        s = tuple(x.sum(0) for x in Q)
    return s if s is not None else (np.zeros(t.r), np.zeros(t.r))


def cluster_cost(t: RowTerms, members) -> float:
    """cost(C) for the lights ``members`` (index array), clamped at 0."""
    W = float(t.w[members].sum())
    if not W > 0:
        return 0.0
    p, b = _q_sum(t, members)
    c = t.A[members].sum() + p @ b / W
    return max(0.0, float(c))


def direct_cost(S: np.ndarray, V: np.ndarray, members) -> float:
    """The definition, E_k Σ_j Σ_i S_ij² (V_ij − V_ik)² with p_k = w_k / W (O(|C|² r); tests)."""
    s2 = np.einsum("rnc,rnc->rn", S[:, members].astype(np.float64), S[:, members].astype(np.float64))
    v = V[:, members].astype(np.float64)
    w = S[:, members].astype(np.float64).sum(axis=(0, 2))
    if not w.sum() > 0:
        return 0.0
    diff2 = (v[:, :, None] - v[:, None, :]) ** 2  # (r, j, k)
    per_rep = np.einsum("rj,rjk->k", s2, diff2)
    return float(per_rep @ (w / w.sum()))


def _prefix_pieces(t: RowTerms, order, stop: int):
    """(a, P, B) for the pieces of ``RowTerms.piece`` lights of order[:stop]: P and B the running
    sums of w v and b − 2a in that order over its rows a:a + len(P), one sequential sum carried
    from piece to piece."""
    carry = None
    for a in range(0, stop, t.piece()):
        Q = t.rows(order[a:min(a + t.piece(), stop)])
        for k, x in enumerate(Q):
            if carry is not None:
                x[0] += carry[k]
            clustering.prefix_sums(x)
        carry = (Q[0][-1], Q[1][-1])
        yield (a, *Q)


def _split_costs(t: RowTerms, order):
    """Costs of the left and right parts for every split point of lights in ``order``: two
    (len(order) − 1,) float64 arrays, clamped at 0. Prefix sums of q[order], gathered
    ``RowTerms.piece`` lights at a time (a larger cluster takes them twice: once for the totals,
    once for the dot products, the same sums); the dot products in chunks of SPLIT_CHUNK split
    points."""
    w = t.w[order]
    W = np.cumsum(w)[:-1]
    SA = np.cumsum(t.A[order])
    WT, AT = w.sum(), SA[-1]
    SA = SA[:-1]
    n = len(order)
    if n <= t.piece():  # one piece: its last row is the total
        pieces = list(_prefix_pieces(t, order, n))
        last = pieces[-1]
    else:
        for last in _prefix_pieces(t, order, n):
            pass  # only the last piece's last row, the totals, is kept
        pieces = _prefix_pieces(t, order, n - 1)
    PT, BT = last[1][-1].copy(), last[2][-1].copy()
    del last
    dot_left, dot_right = np.empty(len(W)), np.empty(len(W))
    for a0, Pp, Bp in pieces:
        for a in range(a0, min(a0 + len(Pp), len(W)), SPLIT_CHUNK):
            sl = slice(a, min(a + SPLIT_CHUNK, len(W)))
            P, B = Pp[sl.start - a0:sl.stop - a0], Bp[sl.start - a0:sl.stop - a0]
            dot_left[sl] = np.einsum("ij,ij->i", P, B)
            dot_right[sl] = np.einsum("ij,ij->i", PT - P, BT - B)
        del Pp, Bp
    with np.errstate(divide="ignore", invalid="ignore"):
        left = SA + np.where(W > 0, dot_left / W, 0.0)
        WR = WT - W
        right = (AT - SA) + np.where(WR > 0, dot_right / np.where(WR > 0, WR, 1), 0.0)
    left = np.where(W > 0, left, 0.0)
    right = np.where(WR > 1e-300, right, 0.0)
    return np.maximum(left, 0.0), np.maximum(right, 0.0)


def split_features(lights: LightSet, scale: float) -> np.ndarray:
    """(n, 3) float64 positions to order lights along; directional lights sit far out along their
    direction (10 × the scene size) so that they group by direction."""
    f = lights.position.astype(np.float64).copy()
    d = lights.kind == DIRECTIONAL
    f[d] *= 10 * scale
    return f


def best_split(t: RowTerms, members, features, rng):
    """Split ``members`` in two at the best point along the widest axis of ``features`` or along
    one random direction (each candidate ordering costs O(|C|·r)); returns (left, right,
    cost_left, cost_right)."""
    best = None
    f = features[members]
    dirs = [np.eye(3)[int(np.argmax(np.ptp(f, axis=0)))], rng.standard_normal(3)]
    for line in dirs:
        proj = f @ line
        if not np.ptp(proj) > 0:
            continue
        order = np.argsort(proj, kind="stable")
        cl, cr = _split_costs(t, members[order])
        s = int(np.argmin(cl + cr))
        if best is None or cl[s] + cr[s] < best[0]:
            best = (cl[s] + cr[s], order, s, cl[s], cr[s])
    if best is None:  # all lights at one place: split in the middle
        order = np.arange(len(members))
        s = len(members) // 2 - 1
        cl, cr = _split_costs(t, members[order])
        best = (cl[s] + cr[s], order, s, cl[s], cr[s])
    _, order, s, cl, cr = best
    return members[order[:s + 1]], members[order[s + 1:]], float(cl), float(cr)


def cluster_visibility(t: RowTerms, n_clusters: int, features, rng, check=None) -> np.ndarray:
    """Top-down splitting of the costliest cluster until n_clusters or zero cost. Returns labels
    (n,) int64 in 0..k−1."""
    n = len(t.w)
    if n_clusters >= n:
        return np.arange(n, dtype=np.int64)
    members = [np.arange(n)]
    heap = [(-cluster_cost(t, members[0]), 0)]
    while len(members) < n_clusters and heap:
        if check is not None and len(members) % 16 == 0:
            check()  # cancellation
        neg, k = heapq.heappop(heap)
        if -neg <= 0 or len(members[k]) < 2:
            break
        left, right, cl, cr = best_split(t, members[k], features, rng)
        members[k] = left
        members.append(right)
        heapq.heappush(heap, (-cl, k))
        heapq.heappush(heap, (-cr, len(members) - 1))
    labels = np.empty(n, np.int64)
    for k, m in enumerate(members):
        labels[m] = k
    return labels


def total_cost(t: RowTerms, labels) -> float:
    order = np.argsort(labels, kind="stable")
    bounds = np.flatnonzero(np.diff(labels[order])) + 1
    return float(sum(cluster_cost(t, g) for g in np.split(order, bounds)))


def pick_representatives(t: RowTerms, labels, lights: LightSet, rng) -> np.ndarray:
    """One light per cluster, drawn ∝ w (the brightest by power where the rows saw none of it)."""
    k = int(labels.max()) + 1 if len(labels) else 0
    reps = np.empty(k, np.int64)
    power = lights.power_luminance()
    for c, m in enumerate(_members(labels, k)):
        w = t.w[m]
        if w.sum() > 0:
            reps[c] = m[min(int(np.searchsorted(np.cumsum(w), rng.random() * w.sum(), side="right")), len(m) - 1)]
        else:
            reps[c] = m[int(np.argmax(power[m]))]
    return reps


def _members(labels, k):
    order = np.argsort(labels, kind="stable")
    return np.split(order, np.flatnonzero(np.diff(labels[order])) + 1) if k else []


@dataclass
class VCResult:
    """radiance: (m, 3) float64; labels: (n,) cluster per light; representatives: (k,) light index;
    cost: summed cluster cost on the rows; shading_evaluations: m × n unoccluded terms computed;
    warnings: user-facing messages about this solve (none so far)."""
    radiance: np.ndarray
    rows: np.ndarray
    labels: np.ndarray
    representatives: np.ndarray
    cost: float
    shading_evaluations: int
    warnings: list = field(default_factory=list)


RAYS_PER_UNIT = 1 << 16  # shadow rays per unit of the shading pass: one Embree call of ≥ 64k rays
TILE_POINTS = 16  # gather points per shading tile (nearby points: they see mostly the same clusters)
TILE_ELEMENTS = 1 << 16  # (point, light) pairs per tile at least, where there are few lights
DENSE_SHARE = 0.5  # a unit whose points see clusters of more than this share of the lights: whole-block tiles


def morton_order(position) -> np.ndarray:
    """(m,) int64 permutation of the points position (m, 3) along a Morton (Z-order) curve of 10
    bits per axis over their bounding box: consecutive points are near each other."""
    if not len(position):
        return np.zeros(0, np.int64)
    p = np.asarray(position, np.float64)
    lo, span = p.min(0), float(np.ptp(p, axis=0).max())
    q = np.zeros(p.shape, np.int64) if not span > 0 else np.clip((p - lo) / span * 1023, 0, 1023).astype(np.int64)
    code = np.zeros(len(p), np.int64)
    for bit in range(10):
        for a in range(3):
            code |= ((q[:, a] >> bit) & 1) << (3 * bit + a)
    return np.argsort(code, kind="stable")


class ClusterBounds:
    """Per cluster of lights sorted by cluster (cluster c holds lights start[c]:start[c] + size[c]),
    the bounding boxes of its positional lights' positions and of its directional lights'
    directions (float64 (k, 3) centre and half-extent; 0 where it has none) and whether it emits.

    ``maybe_lit`` is a conservative test of Σ_{j∈C} S_ij > 0: G_ij > 0 needs n_i·(p_j − x_i) > 0
    (n_i·d_j > 0 for a directional light), so a cluster whose box lies below every receiver's
    tangent plane (within ``margin`` [m], above float32's rounding of that dot product) cannot
    shade it. The spot cones, orientations and BRDF only remove more."""

    def __init__(self, lights: LightSet, start, size):
        is_dir = lights.kind == DIRECTIONAL
        p = lights.position.astype(np.float64)
        self.has_pos = np.add.reduceat((~is_dir).astype(np.int64), start) > 0
        self.has_dir = np.add.reduceat(is_dir.astype(np.int64), start) > 0
        self.boxes = []
        for mask, has in ((~is_dir, self.has_pos), (is_dir, self.has_dir)):
            lo = np.minimum.reduceat(np.where(mask[:, None], p, np.inf), start, axis=0)
            hi = np.maximum.reduceat(np.where(mask[:, None], p, -np.inf), start, axis=0)
            lo[~has], hi[~has] = 0.0, 0.0
            self.boxes.append(((lo + hi) / 2, (hi - lo) / 2))  # centre and half-extent
        self.emits = np.add.reduceat(np.abs(lights.intensity).sum(1), start) > 0
        scale = float(np.abs(p[~is_dir]).max()) if np.any(~is_dir) else 0.0
        self.coordinate_scale = scale

    @staticmethod
    def _support(normal, box):
        """max over the box of n·p = n·centre + |n|·half-extent, for every receiver normal:
        (b, k) float64."""
        centre, half = box
        n = normal.astype(np.float64)
        return n @ centre.T + np.abs(n) @ half.T

    def maybe_lit(self, position, normal, margin: float) -> np.ndarray:
        """(b, k) bool: False where cluster k cannot shade receiver b (position, normal (b, 3))."""
        margin = margin + 1e-6 * (self.coordinate_scale + float(np.abs(position).max(initial=0)))
        height = np.einsum("ba,ba->b", position.astype(np.float64), normal.astype(np.float64))
        lit = (self._support(normal, self.boxes[0]) - height[:, None] > -margin) & self.has_pos[None]
        lit |= (self._support(normal, self.boxes[1]) > -1e-6) & self.has_dir[None]
        return lit & self.emits[None]


def _cluster_members(start, size, clusters) -> np.ndarray:
    """The concatenated light indices of ``clusters`` (int64, each cluster's in order)."""
    s = size[clusters]
    first = np.cumsum(s) - s
    return np.repeat(start[clusters] - first, s) + np.arange(int(s.sum()))


def _add_cluster_sums(gp: GatherPoints, gi, g, seg, light, first, clusters, cs):
    """Add Σ_{j∈C} S_ij of a block (g (b, l) unoccluded G of the clusters' members, in runs per
    cluster starting at first, seg its Segments, light (l, 3) their intensities) into cs[:, clusters]."""
    term = np.empty(g.shape)
    for weight, colour in matrix.lobes(gp, gi, g, seg):
        for c in range(3):
            np.multiply(weight, light[None, :, c], out=term)  # float64 products, summed per cluster
            cs[:, clusters, c] += colour[:, None, c] * np.add.reduceat(term, first, axis=1)


class _EmitterSamples:
    """Where a tile's clusters hold samples of analytic emitters, one block of every sample of those
    emitters (each whole, in the light set's order) and the clusters' other members: then
    ``geometry_term`` takes D_e (and the glossy sums) from that block's own G (``matrix._scale_exact``)
    instead of a second pass over all of e's samples, and the clusters' members are its columns
    ``keep``; the same values, so the same image."""

    SPARE = 2  # such a block may hold up to this many times block_elements (b × lights): memory

    def __init__(self, lights: LightSet):
        self.emitter = lights.emitter
        by = np.argsort(lights.emitter, kind="stable")  # each emitter's samples in the set's order
        n_e = len(lights.emitters)
        self.count = np.bincount(lights.emitter[lights.emitter >= 0], minlength=n_e)
        self.first = np.searchsorted(lights.emitter[by], np.arange(n_e))
        self.by = by

    def block(self, members, b: int, block_elements: int):
        """(block lights (l,) int64, keep (len(members),) int64 the members' columns in it) for the
        clusters' members (light indices, in cluster order) at b receivers, or None (no analytic
        member, or a block beyond SPARE × block_elements)."""
        e = self.emitter[members]
        analytic = e >= 0
        if not np.any(analytic):
            return None
        present = np.unique(e[analytic])
        plain = members[~analytic]
        count = self.count[present]
        if b * (int(count.sum()) + len(plain)) > self.SPARE * block_elements:
            return None
        first = np.cumsum(count) - count
        own = self.by[np.repeat(self.first[present] - first, count) + np.arange(int(count.sum()))]
        block_lights = np.r_[own, plain]
        sort = np.argsort(block_lights)
        return block_lights, sort[np.searchsorted(block_lights, members, sorter=sort)]


def shade_with_clustered_visibility(gp: GatherPoints, lights: LightSet, labels, reps, tracer, delta,
                                    stats=None, progress=None, block_elements=matrix.BLOCK_ELEMENTS,
                                    preview=None):
    """I_i = Σ_C V_{i,k(C)} Σ_{j∈C} S_ij for every gather point: (m, 3) float64 (S includes the BRDF).

    Visibility first: per gather point, one shadow ray toward each cluster's representative that
    may shade it (``ClusterBounds.maybe_lit``); then only the lights of visible clusters are
    shaded, unoccluded, in tiles of TILE_POINTS nearby gather points (Morton order): a tile
    shades the members of every cluster visible from any of its points (about the visible share
    of the lights, not all of them), in pieces of whole clusters of about block_elements pairs.
    Where a unit's points see clusters of more than DENSE_SHARE of the lights (a sky), its tiles
    are blocks of about block_elements pairs instead: fewer, larger calls for the same terms.
    Each cluster's sum is its members' terms in order (``reduceat``), as when every light was
    shaded, so the image is the same. The gather points go in units of about RAYS_PER_UNIT / k
    points (``RayTracer.map_ordered``: on the ray threads and this one), each unit's rays in one
    Embree call; every gather point is summed in one unit alone, so the result does not depend
    on the thread count. Returns (radiance, shading terms computed)."""
    m, n = len(gp), len(lights)
    order = np.argsort(labels, kind="stable")
    sorted_lights = lights.subset(order)
    start = np.r_[0, np.flatnonzero(np.diff(labels[order])) + 1] if n else np.zeros(0, np.int64)
    size = np.diff(np.r_[start, n])
    k = len(start)
    rep_lights = lights.subset(reps[labels[order][start]])
    bound = ClusterBounds(sorted_lights, start, size) if k else None
    intensity = sorted_lights.intensity
    out = np.zeros((m, 3))
    show = matrix.Throttle(preview)
    tile = max(TILE_POINTS, TILE_ELEMENTS // max(n, 1))
    ub = tile * max(1, -(-RAYS_PER_UNIT // max(k * tile, 1)))  # gather points per unit, whole tiles
    points = morton_order(gp.position)
    units = [points[a:a + ub] for a in range(0, m, ub)] if k else []

    samples = _EmitterSamples(lights) if lights.emitters is not None and np.any(lights.emitter >= 0) else None

    def tile_sums(gi, clusters, cs):
        """Add the unoccluded shading of ``clusters`` at gather points gi into cs (len(gi), k, 3)."""
        pos, nrm = gp.position[gi], gp.normal[gi]
        s = size[clusters]
        whole = None if samples is None else samples.block(order[_cluster_members(start, size, clusters)],
                                                           len(gi), block_elements)
        if whole is not None:  # one block holding the clusters' emitters whole: D_e from its own G
            block_lights, keep = whole
            part = lights.subset(block_lights)
            g, seg = matrix.geometry_term(pos, nrm, part, glossy=matrix.block_glossy(gp, gi, part))
            g, seg = matrix.select_columns(g, seg, keep)
            _add_cluster_sums(gp, gi, g, seg, np.take(intensity, _cluster_members(start, size, clusters), axis=0),
                              np.cumsum(s) - s, clusters, cs)
            return len(gi) * int(s.sum())
        piece = (np.cumsum(s) - s) // max(1, block_elements // len(gi))  # whole clusters per piece
        for p in np.unique(piece):
            cl = clusters[piece == p]
            members = _cluster_members(start, size, cl)
            first = np.cumsum(size[cl]) - size[cl]
            part = sorted_lights.subset(members)
            g, seg = matrix.geometry_term(pos, nrm, part, glossy=matrix.block_glossy(gp, gi, part))
            _add_cluster_sums(gp, gi, g, seg, np.take(intensity, members, axis=0), first, cl, cs)
        return len(gi) * int(s.sum())

    def unit(gi):
        pos, nrm, off = gp.position[gi], gp.normal[gi], gp.offset_normal[gi]
        _, seg = matrix.geometry_term(pos, nrm, rep_lights, exact=False)
        idx = np.flatnonzero(bound.maybe_lit(pos, nrm, delta).reshape(-1))
        blocked = matrix.occluded_here(tracer, pos, off, seg, idx, delta)
        vis = np.zeros(len(gi) * k, bool)
        vis[idx[~blocked]] = True
        vis = vis.reshape(len(gi), k)
        cs = np.zeros((len(gi), k, 3))
        shaded = 0
        # where the points see most of the lights' clusters (a sky), small tiles save nothing: blocks
        step = tile if vis.sum(0) @ size <= DENSE_SHARE * len(gi) * n else max(tile, block_elements // max(n, 1))
        for a in range(0, len(gi), step):
            seen = np.flatnonzero(np.any(vis[a:a + step], axis=0))
            if len(seen):
                shaded += tile_sums(gi[a:a + step], seen, cs[a:a + step])
        out[gi] += np.einsum("bkc,bk->bc", cs, vis)  # each point in this unit only
        return len(idx), len(gi) * k - len(idx), shaded

    shaded = 0
    for step, (cast, skipped, terms) in enumerate(tracer.map_ordered(unit, units)):
        if tracer.stats is not None:
            tracer.stats.rays_cast += cast
        if stats is not None:
            stats.rays_skipped += skipped
        shaded += terms
        show(out)
        if progress is not None:
            progress((step + 1) / len(units))
    if progress is not None:
        progress(1.0)
    return out, shaded


def _mapped_zeros(shape, dtype) -> np.ndarray:
    """np.zeros(shape, dtype) in its own anonymous memory map (from 1 MB; smaller: np.zeros), unmapped
    when the array is freed. A freed np.zeros of this size may stay in the process: glibc serves it
    from the heap once a freed block has raised its mmap threshold (up to 32 MB), and then keeps it
    (measured: the rows' 3.6 GB at 1M lights stayed resident beside the 2.4 GB of terms)."""
    nbytes = int(np.prod(shape)) * np.dtype(dtype).itemsize
    if nbytes < 1 << 20:
        return np.zeros(shape, dtype)
    return np.frombuffer(mmap.mmap(-1, nbytes), dtype).reshape(shape)


def rows_split(gp: GatherPoints, lights: LightSet, tracer, delta, stats=None, progress=None, pieces: bool = False):
    """Sampled rows as (S (r, n, 3) float32 unoccluded shading, V (r, n) bool visibility). V is
    traced for every element, also where S = 0: a representative lends its visibility to the
    lights of its cluster wherever they shade, whether or not it shades there itself.
    pieces: S as a list of its light slices S[:, a:a + k·TERM_CHUNK] (the same values) of at least
    ROW_PIECE_BYTES each (``_mapped_zeros``), so that ``RowTerms.from_rows`` can free each once it
    is used and the memory goes back to the system (at 1M lights and 300 rows S is 3.6 GB)."""
    r, n = len(gp), len(lights)
    width = TERM_CHUNK * max(1, -(-ROW_PIECE_BYTES // max(1, 12 * r * TERM_CHUNK)))  # lights per piece
    starts = list(range(0, n, width))
    parts = [_mapped_zeros((r, min(width, n - a), 3), np.float32) for a in starts]
    V = np.zeros((r, n), bool)

    def shade(t, gi, ls, gv, seg, g, visible):  # in the block's thread: blocks write disjoint parts
        block = np.zeros((len(gi), g.shape[1], 3))
        for weight, colour in matrix.lobes(gp, gi, g, seg):
            block += weight[:, :, None] * colour[:, None, :]
        values = (block * lights.intensity[ls][None]).astype(np.float32)
        for p in range(ls.start // width, (ls.stop - 1) // width + 1):
            lo, hi = max(ls.start, starts[p]), min(ls.stop, starts[p] + width)
            parts[p][gi, lo - starts[p]:hi - starts[p]] = values[:, lo - ls.start:hi - ls.start]
        V[gi, ls] = visible

    matrix.evaluate(gp, [(None, lights)], tracer, delta, lambda *args: None, stats, progress, raw=True,
                    shade=shade)
    if pieces:
        return parts, V
    return (np.concatenate(parts, axis=1) if parts else np.zeros((r, 0, 3), np.float32)), V


def solve(ctx: SolveContext) -> VCResult:
    """Visibility-clustered radiance for every gather point, with ``ctx.settings.rows`` sampled rows
    and ``ctx.settings.visibility_clusters`` clusters (ctx.scale, the scene diagonal [m], places
    directional lights for the splits). Streams: rows, clustering, representatives. progress and
    preview as in MRCS."""
    gp, lights, tracer, delta, stats, progress = ctx.gp, ctx.lights, ctx.tracer, ctx.delta, ctx.stats, ctx.progress
    rows = pick_rows(gp, ctx.window, ctx.settings.rows, ctx.streams.rows)
    if stats is not None:
        stats.rows = len(rows)
    with phase(stats, "rows"):
        S, V = rows_split(gp.subset(rows), lights, tracer, delta, stats,
                          sub_progress(progress, 0.0, 0.1, "Rows"), pieces=True)
    with phase(stats, "cluster"):
        terms = RowTerms.from_rows(S, V)
        del S, V
        labels = cluster_visibility(terms, ctx.settings.visibility_clusters, split_features(lights, ctx.scale),
                                    ctx.streams.clustering, tracer.check_cancel)
        reps = pick_representatives(terms, labels, lights, ctx.streams.representatives)
        cost = total_cost(terms, labels)
        del terms  # 9·r bytes per light, not needed by the shading
    with phase(stats, "shade"):
        radiance, shaded = shade_with_clustered_visibility(gp, lights, labels, reps, tracer, delta, stats,
                                                           sub_progress(progress, 0.1, 1.0, "Shading"),
                                                           preview=ctx.preview)
    if stats is not None:
        stats.clusters = len(reps)
        stats.shading_evaluations += shaded
    return VCResult(radiance, rows, labels, reps, cost, shaded)
