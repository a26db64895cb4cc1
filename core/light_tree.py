"""A binary tree over the light set, and per-slice cuts through it (issue 12: local lights).

**The tree** (``build``): every node is a contiguous range of the leaf order ``order`` and holds the
bounds a cut needs — the box of its lights' positions (for directional lights, of their unit
directions), the luminance of their summed intensity P [W/sr, W/sr at normal incidence or W/m² by
kind], and the smallest d²_min of its lights. Positional lights (OMNI, ORIENTED) and directional
lights form separate subtrees (``roots``). Each node is split at the median of its lights along the
widest axis of its box, so the tree is balanced: depth ⌈log₂ n⌉, 2n − 1 nodes at most. The build
is vectorised over each level (one ``argsort`` of the n lights per level), O(n log² n) in all.

**Slices** (``make_slices``): gather points grouped by a kd-tree over position (in units of the scene
diagonal) and normal, at most ``size`` points (per point: the smallest of a slice's points holds)
and ``SLICE_EXTENT`` of the diagonal wide each, split
one level at a time. A slice is bounded by the box of its points, the cone of its shading normals
and the largest diffuse reflectance ρ/π of its receivers (``SliceBounds``).

**The bound** (``node_bound``) of node C at slice s, an upper bound on every element of C at every
receiver of s without visibility (Walter et al. 2005, §4.1), in luminance:

    B(s, C) = f_s · P_C · cos_s(C) / max(d_min², d²_min(C)),

with d_min the distance between the two boxes, cos_s(C) a bound of max(0, n·ω) over the normals
of s and the directions from s's box to C's box (the Minkowski difference X = box_C − box_s:
n·ω ≤ max_{x∈X} a·x / d_min along the cone's axis a, widened by the cone's half angle), and, for
directional nodes, max over the box of directions of a·ω instead of the distance term. Spot cones,
soft falloff and an emitter's own cosine are ≤ 1 and left out. f_s is the slice's largest diffuse
ρ/π.

**Glossy receivers** (``glossy_bound``, after Walter et al. 2005 §4.2): each GGX lobe (the base
lobe and a coat) adds K_s · D_max(θ_min) to f_s · cos_s(C) wherever cos_s(C) > 0, a bound of the
lobe's D · Vis · cos θ_i · F over the node's box:

- cos θ_i · Vis ≤ 1 / (2 Λ_o) with Λ_o = √(α² + (1 − α²) cos²θ_o) (the height-correlated Smith
  term without its light side), and F ≤ the positive parts of the descriptor's colours (each
  term's largest over the slice, ``GlossyBounds.k``) times their Fresnel factors at their maxima
  (c = 0: 1, and 6⁶/7⁷ for c(1 − c)⁶): K_s. With ``FRESNEL_AT_C_MIN`` they are taken at c_min
  instead: c = h·ω_o = cos(∠(ω_i, ω_o)/2) ≥ c_min = cos(γ/2) (γ below), and (1 − c)⁵, s(c; η) and
  F_d(c; η_c) fall with c (s and F_d at c_min only where the slice's receivers share one η, else
  1; c(1 − c)⁶ at most c_min(1 − c_min)⁶ for c_min > 1/7) — a tighter bound, off by default;
- θ_min, a lower bound on the angle between the normal and the half vector h of any pair of light
  direction ω_i (the cone of directions from the slice's box to the node's: half angle
  asin(r/d), r the two boxes' radii summed, d between their centres) and view direction ω_o (the
  cone of the slice's view directions): h is within Δ = (θ_i + θ_o) / (2 cos(γ/2)) of the axes'
  half vector h₀ (γ the largest angle between ω_i and ω_o; none where γ reaches π), so
  θ_min = max(0, ∠(h₀, normal axis) − θ_n − Δ);
- D_max: the GGX D at θ_min maximised over the slice's α range (D(θ; α) peaks at α = tan θ).

Refining a node narrows its cone, so the cut refines toward the highlight. Analytic emitters'
samples carry the ratio estimator's factors, which no bound of a point light covers: there the
bound orders the refinement but is not strict (the estimator stays unbiased either way).

**Cuts** (``select_cut``): per slice, a set of nodes partitioning the lights, refined greedily
(the node with the largest bound first, Lightcuts' order) in vectorised rounds: each round splits,
per slice, every node whose bound is at least ``BAND`` × the slice's largest, until every bound is
at or below the slice's threshold t_s or the cut has ``max_size`` nodes. Bounds only shrink down
the tree, so a light whose bound exceeds t_s at a slice ends as a leaf of that slice's cut (within
the budget). ``pure_cut`` splits the nodes of a cut that mix an analytic emitter's samples with
other lights (``node_emitters``), for Lightcuts' ratio over the representatives.

**Representatives** (``draw_representatives``): one light per cut node, drawn by descending the
tree from the node, each step choosing a child with probability ∝ its luminance P, or ∝ its
``node_importance`` at the slice (P over the squared distance between the boxes' centres, clamped
by their sizes), with one uniform number per node rescaled per level, and weighted by 1/p (P_C/P_j
for luminance alone) up to rounding: unbiased for the node's sum, and exact for a leaf.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import brdf
from .lights import DIRECTIONAL, LightSet

BAND = 0.25  # a round splits every node whose bound is ≥ BAND × the slice's largest (greedy within 4×)
NORMAL_WEIGHT = 0.3  # slice features: a normal flip weighs as much as 0.6 scene diagonals (as LightSlice)
SLICE_EXTENT = 0.05  # a slice's box is at most this fraction of the scene diagonal wide along each axis
FRESNEL_AT_C_MIN = False  # glossy_bound's Fresnel factors at the entry's smallest h·ω_o (True; tighter, but measured
# worse on Principled's default material, docs/benchmarks.md) or at c = 0, their maxima (False)
BOUND_CHUNK = 1 << 20  # (slice, node) entries per vectorised bound evaluation (memory bound)


@dataclass
class LightTree:
    """A balanced binary tree over n lights, N nodes.

    order: (n,) int64, the light at each leaf position; start, stop: (N,) int64, each node's range
    of leaf positions; left, right: (N,) int64 children (−1 for a leaf); depth: (N,) int64;
    roots: (k,) int64, one subtree per light kind present (positional, directional);
    lo, hi: (N, 3) float32, the box of the node's positions [m] (directional: of its unit directions);
    directional: (N,) bool; power: (N,) float64 > 0, the luminance of the summed intensity;
    d2_min: (N,) float32, the smallest d²_min of its lights [m²]; centre: (N, 3) float32, the
    centre of the box; radius2: (N,) float32, a quarter of the box's diagonal squared [m²]."""
    order: np.ndarray
    start: np.ndarray
    stop: np.ndarray
    left: np.ndarray
    right: np.ndarray
    depth: np.ndarray
    roots: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    directional: np.ndarray
    power: np.ndarray
    d2_min: np.ndarray
    centre: np.ndarray
    radius2: np.ndarray

    def __len__(self):
        return len(self.start)

    @property
    def leaf(self) -> np.ndarray:
        """(N,) bool, the nodes that are single lights."""
        return self.left < 0

    def light_of(self, node) -> np.ndarray:
        """The light index of leaf nodes ``node`` (k,) int64."""
        return self.order[self.start[node]]


def build(lights: LightSet, check=None) -> LightTree:
    """The tree over ``lights`` (module docstring). Every light needs a positive luminance
    (``LightSet.power_luminance``); the light set drops the others. Deterministic (stable sorts).
    check() is called once per level (cancellation)."""
    n = len(lights)
    power = lights.power_luminance()
    is_dir = lights.kind == DIRECTIONAL
    order = np.r_[np.flatnonzero(~is_dir), np.flatnonzero(is_dir)].astype(np.int64)
    feat = lights.position[order]  # (n, 3) float32 in leaf order
    n_pos = int(np.count_nonzero(~is_dir))
    # nodes, created level by level (a child always after its parent)
    starts = [s for s, e in ((0, n_pos), (n_pos, n)) if e > s]
    stops = [e for s, e in ((0, n_pos), (n_pos, n)) if e > s]
    start, stop = np.array(starts, np.int64), np.array(stops, np.int64)
    roots = np.arange(len(start), dtype=np.int64)
    all_start, all_stop, all_left, all_right, all_depth = [start], [stop], [], [], [np.zeros(len(start), np.int64)]
    next_id = len(start)
    depth = 0
    while True:
        if check is not None:
            check()
        s, e = all_start[-1], all_stop[-1]
        size = e - s
        split = size >= 2
        left = np.full(len(s), -1, np.int64)
        right = np.full(len(s), -1, np.int64)
        if np.any(split):
            ss, ee = s[split], e[split]
            # each splitting node's positions sorted along its widest axis, all nodes in one argsort
            # (the positions are kept in leaf order, so each level reads them nearly sequentially)
            seg = np.repeat(np.arange(len(ss)), ee - ss)
            pos = _ranges(ss, ee - ss)
            f = feat[pos]
            first = np.cumsum(ee - ss) - (ee - ss)
            ext = np.maximum.reduceat(f, first, axis=0) - np.minimum.reduceat(f, first, axis=0)
            axis = np.argmax(ext, axis=1)
            perm = _segment_sort(np.take_along_axis(f, axis[seg][:, None], 1)[:, 0].astype(np.float64), seg, first)
            order[pos] = order[pos[perm]]
            feat[pos] = f[perm]
            mid = ss + (ee - ss) // 2
            k = len(ss)
            ids = next_id + np.arange(2 * k, dtype=np.int64)
            left[split], right[split] = ids[0::2], ids[1::2]
            child_start = np.stack([ss, mid], 1).reshape(-1)
            child_stop = np.stack([mid, ee], 1).reshape(-1)
            next_id += 2 * k
        all_left.append(left)
        all_right.append(right)
        if not np.any(split):
            break
        depth += 1
        all_start.append(child_start)
        all_stop.append(child_stop)
        all_depth.append(np.full(len(child_start), depth, np.int64))
    start, stop = np.concatenate(all_start), np.concatenate(all_stop)
    left, right = np.concatenate(all_left), np.concatenate(all_right)
    node_depth = np.concatenate(all_depth)
    N = len(start)
    lo = np.empty((N, 3), np.float32)
    hi = np.empty((N, 3), np.float32)
    pw = np.empty(N)
    d2 = np.empty(N, np.float32)
    leaf = left < 0
    li = order[start[leaf]]
    lo[leaf] = lights.position[li]
    hi[leaf] = lights.position[li]
    pw[leaf] = power[li]
    d2[leaf] = lights.d2_min[li]
    # internal nodes bottom-up, one depth at a time (children are one level deeper)
    for d in range(int(node_depth.max()) if N else -1, -1, -1):
        nodes = np.flatnonzero((node_depth == d) & ~leaf)
        if not len(nodes):
            continue
        a, b = left[nodes], right[nodes]
        lo[nodes] = np.minimum(lo[a], lo[b])
        hi[nodes] = np.maximum(hi[a], hi[b])
        pw[nodes] = pw[a] + pw[b]
        d2[nodes] = np.minimum(d2[a], d2[b])
    directional = np.zeros(N, bool)
    if n > n_pos:
        directional = start >= n_pos
    centre = (lo + hi) * np.float32(0.5)
    radius2 = np.float32(0.25) * np.square(hi - lo).sum(1)
    return LightTree(order, start, stop, left, right, node_depth, roots, lo, hi, directional, pw, d2, centre,
                     radius2)


def node_emitters(tree: LightTree, emitter) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) (N,) int64: the smallest and largest analytic emitter of each node's lights, for
    emitter (n,) int64 of every light (``LightSet.emitter``, −1 for lights of none). lo = hi: the
    node is pure, all of its lights samples of one emitter (or of none, −1); else it mixes
    emitters lo..hi (or some of them with other lights, lo = −1)."""
    e = np.asarray(emitter, np.int64)[tree.order]
    N = len(tree)
    lo, hi = np.empty(N, np.int64), np.empty(N, np.int64)
    leaf = tree.leaf
    lo[leaf] = hi[leaf] = e[tree.start[leaf]]
    for d in range(int(tree.depth.max()) if N else -1, -1, -1):  # children are one level deeper
        nodes = np.flatnonzero((tree.depth == d) & ~leaf)
        a, b = tree.left[nodes], tree.right[nodes]
        lo[nodes] = np.minimum(lo[a], lo[b])
        hi[nodes] = np.maximum(hi[a], hi[b])
    return lo, hi


def _segment_sort(key, seg, first) -> np.ndarray:
    """The stable permutation sorting key (k,) float64 within each segment: seg (k,) int64 the
    segments in ascending order, first (S,) their offsets. One argsort of seg + the key scaled to
    [0, 0.5] per segment (ties, and keys closer than 2⁻³⁰ of their segment's range, keep their
    order), instead of a lexsort of both."""
    lo = np.minimum.reduceat(key, first)
    span = np.maximum.reduceat(key, first) - lo
    scaled = (key - lo[seg]) / np.where(span > 0, span, 1.0)[seg]
    return np.argsort(seg + 0.5 * scaled, kind="stable")


def _ranges(start, size):
    """The concatenated ranges start[k] : start[k] + size[k] (int64)."""
    start = np.asarray(start, np.int64)
    size = np.asarray(size, np.int64)
    first = np.cumsum(size) - size
    return np.repeat(start - first, size) + np.arange(int(size.sum()), dtype=np.int64)


@dataclass
class SliceBounds:
    """S slices of gather points: lo, hi (S, 3) float32 box of their positions [m]; axis (S, 3)
    float32 unit mean normal; cos_n, sin_n (S,) float32 of the normal cone's half angle (cos_n ≤ −1:
    the whole sphere); f (S,) float64, the receivers' largest diffuse reflectance ρ/π [1/sr];
    glossy: the GGX lobes' bound terms (``GlossyBounds``), or None (no glossy receiver)."""
    lo: np.ndarray
    hi: np.ndarray
    axis: np.ndarray
    cos_n: np.ndarray
    sin_n: np.ndarray
    f: np.ndarray
    glossy: "GlossyBounds | None" = None

    def __len__(self):
        return len(self.f)

    @property
    def centre(self) -> np.ndarray:
        """(S, 3) float32, the centre of each slice's box."""
        return (self.lo + self.hi) * np.float32(0.5)

    @property
    def radius2(self) -> np.ndarray:
        """(S,) float32, a quarter of each slice's box diagonal squared."""
        return np.float32(0.25) * np.square(self.hi - self.lo).sum(1)

    def subset(self, index) -> "SliceBounds":
        return SliceBounds(self.lo[index], self.hi[index], self.axis[index], self.cos_n[index],
                           self.sin_n[index], self.f[index], None if self.glossy is None else self.glossy.subset(index))


@dataclass
class GlossyBounds:
    """The glossy lobes of S slices (module docstring, ``glossy_bound``): view (S, 3) float64 unit axis
    of the view directions' cone, cos_v (S,) float64 the cosine of its half angle; k (S, 5) float64
    ≥ 0, the largest over the slice's receivers of each term's max_rgb colour / (2Λ_o) (``TERMS``:
    the base lobe's 1, (1 − c)⁵, s(c; η) and c(1 − c)⁶ terms, the coat's F_d(c; η_c)); per lobe
    (base, coat) alpha_lo, alpha_hi (S, 2) the range of its α and eta_lo, eta_hi (S, 2) of its η
    (over the receivers that have the lobe)."""
    view: np.ndarray
    cos_v: np.ndarray
    k: np.ndarray
    alpha_lo: np.ndarray
    alpha_hi: np.ndarray
    eta_lo: np.ndarray
    eta_hi: np.ndarray

    def subset(self, index) -> "GlossyBounds":
        return GlossyBounds(self.view[index], self.cos_v[index], self.k[index], self.alpha_lo[index],
                            self.alpha_hi[index], self.eta_lo[index], self.eta_hi[index])


TERMS = ("d", "schlick", "real", "f82", "coat")  # the columns of GlossyBounds.k
_F82_MAX = 6.0 ** 6 / 7.0 ** 7  # the largest c (1 − c)⁶ over c ∈ [0, 1], at c = 1/7


def _lobe_amplitudes(gp, rows):
    """Per receiver rows (k,): (k (k, 5) float64 ≥ 0, α (k, 2), η (k, 2)): each term's max_rgb colour
    of ``brdf.lobe_terms`` (negative colours as 0) over 2Λ_o (``TERMS``; 0: no such term), and the
    base lobe's and the coat's α and η (η 1 where the base lobe has no dielectric specular)."""
    normal = gp.normal[rows].astype(np.float64)
    view = gp.view[rows].astype(np.float64)
    mu = np.clip(np.einsum("ij,ij->i", normal, view), 1e-4, 1)  # as lobe_terms clips n·v
    alpha = np.asarray(gp.alpha[rows], np.float64)
    lobe = np.asarray(gp.f0[rows], np.float64)
    if lobe.shape[1] == 3:
        lobe = brdf._schlick_lobe(lobe, alpha, mu)
    pos = np.maximum(lobe, 0)
    base = np.any(lobe[:, :brdf._ETA] != 0, axis=1)
    coat_a = np.maximum(lobe[:, brdf._COAT_ALPHA], brdf.ALPHA_MIN)

    def lam(a):
        return 2 * np.sqrt(a * a + (1 - a * a) * mu * mu)
    cols = [pos[:, part].max(1) * base / lam(alpha) for part in (brdf._C1, brdf._C5, brdf._CS, brdf._C82)]
    k = np.stack(cols + [pos[:, brdf._COAT_W] / lam(coat_a)], 1)
    eta = np.stack([np.maximum(lobe[:, brdf._ETA], 1), np.maximum(lobe[:, brdf._COAT_ETA], 1)], 1)
    return k, np.stack([alpha, coat_a], 1), eta


def make_slices(position, normal, scale: float, size, extent: float = SLICE_EXTENT) -> np.ndarray:
    """Labels (m,) int64 in 0..S−1 grouping gather points (position, normal (m, 3) float32) into
    slices of at most ``size`` points (an int, or (m,) int64 per point: a slice holds at most the
    smallest size of its points), each at most ``extent`` · scale wide along every axis: a
    kd-tree over (position / scale, normal × NORMAL_WEIGHT), each slice that breaks either rule
    split at its median along its widest feature, all slices of a level at once (a slice's bound
    holds for its whole box, so a slice across a depth edge would bound lights near either side
    at both). Slices are numbered in kd order (nearby slices, nearby labels)."""
    m = len(position)
    if m == 0:
        return np.zeros(0, np.int64)
    feat = np.concatenate([position.astype(np.float64) / max(scale, 1e-30),
                           normal.astype(np.float64) * NORMAL_WEIGHT], 1)
    order = np.arange(m, dtype=np.int64)
    bounds = np.array([0, m], np.int64)  # slices are order[bounds[k]:bounds[k+1]]
    per_point = np.ndim(size) > 0
    size = np.maximum(np.asarray(size, np.int64), 1) if per_point else max(1, int(size))
    while True:
        s, e = bounds[:-1], bounds[1:]
        f = feat[order]
        ext = np.maximum.reduceat(f, s, axis=0) - np.minimum.reduceat(f, s, axis=0)
        limit = np.minimum.reduceat(size[order], s) if per_point else size
        big = ((e - s) > limit) | (((e - s) > 1) & (ext[:, :3].max(1) > extent))
        if not np.any(big):
            break
        ss, ee, ext = s[big], e[big], ext[big]
        seg = np.repeat(np.arange(len(ss)), ee - ss)
        pos = _ranges(ss, ee - ss)
        f = feat[order[pos]]
        axis = np.argmax(ext, axis=1)
        # ties (points on a grid) broken by gather point, which is pixel order: coherent slices
        perm = np.lexsort((order[pos], f[np.arange(len(pos)), axis[seg]], seg))
        order[pos] = order[pos[perm]]
        bounds = np.unique(np.r_[bounds, ss + (ee - ss) // 2])
    labels = np.empty(m, np.int64)
    labels[order] = np.repeat(np.arange(len(bounds) - 1), np.diff(bounds))
    return labels


def slice_bounds(gp, labels: np.ndarray) -> SliceBounds:
    """The bounds of the slices ``labels`` (m,) over gather points ``gp`` (SliceBounds)."""
    S = int(labels.max()) + 1 if len(labels) else 0
    order = np.argsort(labels, kind="stable")
    first = np.r_[0, np.cumsum(np.bincount(labels, minlength=S))[:-1]]
    pos = gp.position[order]
    lo = np.minimum.reduceat(pos, first, axis=0).astype(np.float32)
    hi = np.maximum.reduceat(pos, first, axis=0).astype(np.float32)
    nrm = gp.normal[order].astype(np.float64)
    mean = np.add.reduceat(nrm, first, axis=0)
    length = np.linalg.norm(mean, axis=1)
    axis = np.where(length[:, None] > 1e-6, mean / np.maximum(length, 1e-30)[:, None], [0.0, 0.0, 1.0])
    cos_n = np.minimum.reduceat(np.einsum("ij,ij->i", nrm, axis[labels[order]]), first)
    cos_n = np.where(length > 1e-6, np.clip(cos_n - 1e-6, -1.0, 1.0), -1.0)  # widened by rounding
    sin_n = np.sqrt(np.maximum(0.0, 1 - cos_n * cos_n))
    refl = gp.albedo[order].astype(np.float64).max(1) / np.pi
    f = np.maximum.reduceat(refl, first)
    glossy = None
    if gp.glossy:
        k, alpha, eta = _lobe_amplitudes(gp, order)
        vw = gp.view[order].astype(np.float64)
        vmean = np.add.reduceat(vw, first, axis=0)
        vlen = np.linalg.norm(vmean, axis=1)
        vaxis = np.where(vlen[:, None] > 1e-6, vmean / np.maximum(vlen, 1e-30)[:, None], [0.0, 0.0, 1.0])
        cos_v = np.minimum.reduceat(np.einsum("ij,ij->i", vw, np.repeat(vaxis, np.diff(np.r_[first, len(order)]),
                                                                          axis=0)), first)
        cos_v = np.where(vlen > 1e-6, np.clip(cos_v - 1e-6, -1.0, 1.0), -1.0)
        has = np.stack([k[:, :4].max(1) > 0, k[:, 4] > 0], 1)  # the base lobe, the coat
        glossy = GlossyBounds(vaxis, cos_v, np.maximum.reduceat(k, first, axis=0),
                              np.minimum.reduceat(np.where(has, alpha, np.inf), first, axis=0),
                              np.maximum.reduceat(np.where(has, alpha, 0.0), first, axis=0),
                              np.minimum.reduceat(np.where(has, eta, np.inf), first, axis=0),
                              np.maximum.reduceat(np.where(has, eta, 0.0), first, axis=0))
    return SliceBounds(lo, hi, axis.astype(np.float32), cos_n.astype(np.float32), sin_n.astype(np.float32), f,
                       glossy)


def node_bound(tree: LightTree, sb: SliceBounds, fs, fn) -> np.ndarray:
    """B(s, C) (k,) float64 for entries (slice fs (k,), node fn (k,)): the module docstring's upper
    bound, in luminance of radiance [W/(m²·sr)]; +inf where the boxes touch (a light may sit on a
    receiver of the slice) and the node's d²_min is 0."""
    out = np.empty(len(fs))
    for a in range(0, len(fs), BOUND_CHUNK):
        out[a:a + BOUND_CHUNK] = _bound(tree, sb, fs[a:a + BOUND_CHUNK], fn[a:a + BOUND_CHUNK])
    return out


def _bound(tree: LightTree, sb: SliceBounds, fs, fn) -> np.ndarray:
    cos_b, d2 = _cosine(tree, sb, fs, fn, distance=True)
    dirl = tree.directional[fn]
    with np.errstate(divide="ignore", over="ignore"):
        geo = np.where(dirl, cos_b.astype(np.float64),
                       cos_b.astype(np.float64) / np.maximum(d2, tree.d2_min[fn]).astype(np.float64))
    with np.errstate(invalid="ignore"):
        out = sb.f[fs] * tree.power[fn] * geo
    if sb.glossy is not None:  # the GGX lobes' bound, wherever the node is above some receiver's horizon
        with np.errstate(divide="ignore", over="ignore", invalid="ignore"):
            inv = np.where(dirl, 1.0, 1.0 / np.maximum(d2, tree.d2_min[fn]).astype(np.float64))
            out += tree.power[fn] * np.where(cos_b > 0, glossy_bound(tree, sb, fs, fn), 0.0) * inv
    out[np.isnan(out)] = np.inf  # 0 · ∞: refine rather than guess
    return out


def glossy_bound(tree: LightTree, sb: SliceBounds, fs, fn) -> np.ndarray:
    """Σ over the GGX lobes of K_s · D_max(θ_min) (k,) float64 [1/sr] for entries (slice fs, node fn)
    (module docstring): a bound of every glossy lobe's D · Vis · cos θ_i · F at every receiver of
    the slice toward every light of the node; 0 for slices without a glossy lobe."""
    gb = sb.glossy
    k = gb.k[fs]
    out = np.zeros(len(fs))
    on = np.flatnonzero(np.any(k > 0, axis=1))
    k = k[on]
    if not len(on):
        return out
    s, nd = fs[on], fn[on]
    dirl = tree.directional[nd]
    # the cone of light directions: from the slice's box to the node's (directional: the node's box)
    c = tree.centre[nd].astype(np.float64) - sb.centre[s].astype(np.float64) * (~dirl)[:, None]
    r = np.sqrt(tree.radius2[nd].astype(np.float64)) + np.sqrt(sb.radius2[s].astype(np.float64)) * ~dirl
    d = np.linalg.norm(c, axis=1)
    a_i = c / np.maximum(d, 1e-30)[:, None]
    th_i = np.where(d > r, np.arcsin(np.clip(r / np.maximum(d, 1e-30), 0, 1)), np.pi)
    th_o = np.arccos(np.clip(gb.cos_v[s], -1, 1))
    a_o = gb.view[s]
    gamma = np.arccos(np.clip(np.einsum("ij,ij->i", a_i, a_o), -1, 1)) + th_i + th_o
    h0 = a_i + a_o
    h0 /= np.maximum(np.linalg.norm(h0, axis=1), 1e-30)[:, None]
    with np.errstate(divide="ignore", invalid="ignore"):
        spread = np.where(gamma < np.pi * (1 - 1e-6), (th_i + th_o) / (2 * np.cos(gamma / 2)), np.inf)
    th_n = np.where(sb.cos_n[s] <= -1, np.pi, np.arccos(np.clip(sb.cos_n[s].astype(np.float64), -1, 1)))
    angle = np.arccos(np.clip(np.einsum("ij,ij->i", h0, sb.axis[s].astype(np.float64)), -1, 1))
    theta = np.clip(angle - th_n - spread, 0, np.pi / 2)
    cos2, sin2 = np.cos(theta) ** 2, np.sin(theta) ** 2
    tan2 = sin2 / np.maximum(cos2, 1e-300)
    # the Fresnel factors at c = h·ω_o = cos(∠(ω_i, ω_o)/2) ≥ c_min: (1 − c)⁵, s(c; η) and F_d(c; η_c)
    # fall with c; s and F_d are not monotone in η, so they are taken at c_min only where the
    # slice's receivers share one η (else their bound 1)
    c_min = np.where(gamma < np.pi, np.cos(np.minimum(gamma, np.pi) / 2), 0.0) if FRESNEL_AT_C_MIN else np.zeros(len(s))
    one_eta = gb.eta_hi[s] - gb.eta_lo[s] <= 1e-6 * gb.eta_hi[s]
    with np.errstate(invalid="ignore"):
        real = np.where(one_eta[:, 0], brdf.fresnel_s(c_min, np.minimum(gb.eta_lo[s, 0], 1e6)), 1.0)
        coat = np.where(one_eta[:, 1], brdf.fresnel_dielectric(c_min, np.maximum(gb.eta_lo[s, 1], 1)), 1.0)
    f82 = np.where(c_min <= 1 / 7, _F82_MAX, c_min * (1 - c_min) ** 6)
    amps = (k[:, 0] + k[:, 1] * (1 - c_min) ** 5 + k[:, 2] * np.minimum(real, 1) + k[:, 3] * f82,
            k[:, 4] * np.minimum(coat, 1))
    total = np.zeros(len(on))
    for lobe, amp in enumerate(amps):  # (a lobe no receiver has: α range (inf, 0), amplitude 0, left out)
        with np.errstate(invalid="ignore", over="ignore"):
            x = np.clip(tan2, gb.alpha_lo[s, lobe] ** 2, gb.alpha_hi[s, lobe] ** 2)  # α² of the largest D at θ
            dmax = x / (np.pi * (cos2 * x + sin2) ** 2)
        total += np.where(amp > 0, amp * dmax, 0.0)
    out[on] = total
    return out


def _cosine(tree: LightTree, sb: SliceBounds, fs, fn, distance: bool = False):
    """The bound's cosine (k,) float32 (and with distance, d_min² (k,) float32 between the boxes)."""
    nlo, nhi = tree.lo[fn], tree.hi[fn]
    ax = sb.axis[fs]
    dirl = tree.directional[fn]
    pos = ~dirl
    # positional nodes: X = box_C − box_s (every vector from a receiver of s to a light of C)
    xlo = nlo - sb.hi[fs] * pos[:, None]
    xhi = nhi - sb.lo[fs] * pos[:, None]
    gap = np.maximum(np.maximum(xlo, -xhi), np.float32(0))
    d2 = np.einsum("ij,ij->i", gap, gap)
    top = np.maximum(ax * xlo, ax * xhi).sum(1)  # max over X of a·x (directional: of a·ω)
    # a·x/|x| ≤ top/d_min where top ≥ 0, and ≤ top/d_max where top < 0 (d_max: the farthest corner)
    far = np.sqrt(np.maximum(xlo * xlo, xhi * xhi).sum(1))
    dist = np.where(top >= 0, np.sqrt(d2), far)
    with np.errstate(divide="ignore", invalid="ignore"):
        cos_a = np.where(pos, np.where(dist > 0, top / dist, np.float32(1)), top)
    cos_a = np.clip(cos_a, np.float32(-1), np.float32(1))
    # widen by the normal cone: cos(max(0, φ0 − θ_n)) with cos φ0 = cos_a
    cn, sn = sb.cos_n[fs], sb.sin_n[fs]
    sin_a = np.sqrt(np.maximum(np.float32(0), 1 - cos_a * cos_a))
    cos_b = np.where(cos_a >= cn, np.float32(1), cos_a * cn + sin_a * sn)
    cos_b = np.where(cn <= -1, np.float32(1), np.clip(cos_b, 0, 1))
    return (cos_b, d2) if distance else cos_b


@dataclass
class Cut:
    """A cut per slice: entries sorted by slice, then node. slice_, node: (k,) int64; bound: (k,)
    float64 B(s, C); size: (S,) int64 nodes per slice; evaluations: bounds computed."""
    slice_: np.ndarray
    node: np.ndarray
    bound: np.ndarray
    size: np.ndarray
    evaluations: int


def select_cut(tree: LightTree, sb: SliceBounds, threshold, max_size: int, check=None) -> Cut:
    """The cut of every slice of ``sb`` (module docstring): starting from the roots, the nodes
    whose bound exceeds threshold (S,) are split, the largest first (per round, every node within
    BAND of its slice's largest), until no bound exceeds the threshold or a slice has max_size
    nodes. check() is called once per round (cancellation)."""
    S = len(sb)
    threshold = np.asarray(threshold, np.float64)
    max_size = max(int(max_size), len(tree.roots))
    fs = np.repeat(np.arange(S, dtype=np.int64), len(tree.roots))
    fn = np.tile(tree.roots, S)
    fb = node_bound(tree, sb, fs, fn)
    evaluations = len(fs)
    size = np.full(S, len(tree.roots), np.int64)
    done_s, done_n, done_b = [], [], []
    while len(fs):
        if check is not None:
            check()
        open_ = (fb > threshold[fs]) & (tree.left[fn] >= 0) & (size[fs] < max_size)
        if not np.all(open_):
            done_s.append(fs[~open_])
            done_n.append(fn[~open_])
            done_b.append(fb[~open_])
            fs, fn, fb = fs[open_], fn[open_], fb[open_]
            if not len(fs):
                break
        top = np.zeros(S)
        np.maximum.at(top, fs, fb)
        pick = fb >= np.maximum(threshold, BAND * top)[fs]
        allowed = max_size - size
        count = np.bincount(fs[pick], minlength=S)
        over = count > allowed
        if np.any(over):  # the slice's remaining budget goes to its largest bounds
            sel = np.flatnonzero(pick & over[fs])
            o = np.lexsort((fn[sel], -fb[sel], fs[sel]))
            sel = sel[o]
            grp = fs[sel]
            first = np.searchsorted(grp, grp, side="left")
            rank = np.arange(len(sel)) - first
            pick[sel[rank >= allowed[grp]]] = False
            count = np.bincount(fs[pick], minlength=S)
        size += count
        ps, pn = fs[pick], fn[pick]
        cs = np.repeat(ps, 2)
        cn = np.stack([tree.left[pn], tree.right[pn]], 1).reshape(-1)
        cb = node_bound(tree, sb, cs, cn)
        evaluations += len(cs)
        keep = ~pick
        fs, fn, fb = np.r_[fs[keep], cs], np.r_[fn[keep], cn], np.r_[fb[keep], cb]
    if done_s:
        s, nd, b = np.concatenate(done_s), np.concatenate(done_n), np.concatenate(done_b)
    else:
        s, nd, b = (np.zeros(0, np.int64),) * 2 + (np.zeros(0),)
    o = np.lexsort((nd, s))
    return Cut(s[o], nd[o], b[o], np.bincount(s, minlength=S).astype(np.int64), evaluations)


def pure_cut(tree: LightTree, cut: Cut, mixed) -> Cut:
    """The cut with every node that ``mixed`` (N,) bool marks (``node_emitters``: lo ≠ hi) replaced
    by its largest descendants that are not: each emitter's samples then lie in nodes of their
    own (its ratio over their representatives, ``lightcuts.slice_tasks``). Bounds are not
    evaluated for the new entries (their bound is the parent's); leaves are never mixed."""
    s, nd, b = cut.slice_, cut.node, cut.bound
    done_s, done_n, done_b = [], [], []
    while len(nd):
        m = mixed[nd]
        done_s.append(s[~m])
        done_n.append(nd[~m])
        done_b.append(b[~m])
        s, b = np.repeat(s[m], 2), np.repeat(b[m], 2)
        nd = np.stack([tree.left[nd[m]], tree.right[nd[m]]], 1).reshape(-1)
    s, nd, b = np.concatenate(done_s), np.concatenate(done_n), np.concatenate(done_b)
    o = np.lexsort((nd, s))
    return Cut(s[o], nd[o], b[o], np.bincount(s, minlength=len(cut.size)).astype(np.int64), cut.evaluations)


def node_importance(tree: LightTree, fn, centre, radius2) -> np.ndarray:
    """A node's expected share at a slice (k,) float64 > 0 for nodes fn (k,) and the slices' box
    centres (k, 3) float32 and quarter squared diagonals radius2 (k,): P_C / max(d_c², r_C² + r_s²,
    d²_min(C)), d_c between the boxes' centres (Conty and Kulla 2018's distance term, clamped by
    the boxes' sizes; no cosine, so never 0); P_C for directional nodes."""
    dirl = tree.directional[fn]
    c = tree.centre[fn] - centre * (~dirl)[:, None]
    d2 = np.einsum("ij,ij->i", c, c)
    d2 = np.maximum(np.maximum(d2, tree.radius2[fn] + radius2), np.maximum(tree.d2_min[fn], np.float32(1e-30)))
    return tree.power[fn] / np.where(dirl, np.float32(1), d2)


def draw_representatives(tree: LightTree, node, rng: np.random.Generator, sb: SliceBounds | None = None, fs=None):
    """One light per node of ``node`` (k,) int64, drawn by descending from it (one uniform number
    per node, drawn in order): ∝ luminance, or with slice bounds sb and the entries' slices fs (k,),
    ∝ ``node_importance`` at each step. Returns (light (k,) int64, weight (k,) float64 = 1/p, 1 for
    leaves)."""
    node = np.array(node, np.int64)
    u = rng.random(len(node))
    w = np.ones(len(node))
    active = np.flatnonzero(tree.left[node] >= 0)
    if sb is not None:
        centre, radius2 = sb.centre[fs], sb.radius2[fs]
    while len(active):
        cur = node[active]
        a, b = tree.left[cur], tree.right[cur]
        if sb is None:
            pa, pb = tree.power[a], tree.power[b]
        else:
            c, r2 = centre[active], radius2[active]
            pa, pb = node_importance(tree, a, c, r2), node_importance(tree, b, c, r2)
        p_left = pa / (pa + pb)
        ua = u[active]
        go_left = ua < p_left
        prob = np.where(go_left, p_left, 1 - p_left)
        u[active] = np.clip(np.where(go_left, ua, ua - p_left) / prob, 0.0, np.nextafter(1.0, 0.0))
        w[active] /= prob
        node[active] = np.where(go_left, a, b)
        active = active[tree.left[node[active]] >= 0]
    return tree.light_of(node), w
