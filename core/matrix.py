"""The pixels × lights matrix: A_ij = f_i · G_ij · V_ij · L_j (docs/architecture.md §4).

``geometry_term`` evaluates G_ij (cosines, falloff, spot cone, clamp) for a block of gather points
× lights without visibility; ``evaluate`` walks a (gather points × lights) product in bounded
blocks, casts one occlusion ray per element whose G is non-zero (the others are skipped and
counted) and hands each block's G·V to a consumer. Each block — G, ray set-up (``shadow_rays``),
queries and the caller's ``shade`` — is one unit of work on the ray threads and the calling
thread (numpy and Embree release the GIL), its result consumed in a fixed order.

Lambert receivers: f_i = ρ_i / π; the RGB element is (G·V)_ij · (ρ_i/π) ⊗ L_j where L_j is the
light's ``intensity`` (I, Φ or E by kind).

The samples of an analytic emitter e (``LightSet.emitter`` ≥ 0, ``core.analytic``) have their G
scaled by c_e(x) = U_e(x)/D_e(x) per receiver (``exact_factor``): U_e the emitter's exact
unshadowed irradiance, D_e = Σ_{j∈e} G_j ℓ_j its samples' own (G without the spot cone, ℓ_j the
luminance of their intensity). Unoccluded, the samples then sum to U_e exactly, and occluded they
give U_e times their light-weighted visibility, Heitz, Hill and McGuire's ratio estimator (2018,
eq. 5). For representatives (MRCS's columns, ``LightSet.ratio``) D_e is their own weighted sum
in the block instead, so no other sample is shaded. The glossy lobes' weights get their own
factor U_s/D_s instead (``lobes``, ``glossy_factor``: the GGX lobe's unshadowed integral by
linearly transformed cosines over the samples' sum of it). Every solver sees the scaled
elements, so none of them changes.

``brute_force`` is the brute-force solver of the registry (``core.solvers``): ``shade_sum`` over
every light.
"""
from __future__ import annotations

import dataclasses
import math
import threading
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from . import ltc
from .analytic import luminance
from .brdf import (
    albedo,
    directional_albedo,
    fresnel_mean,
    fresnel_s,
    lobe_rows,
    lobe_term_names,
    lobe_terms,
    specular_eta,
)
from .gather import GatherPoints
from .lights import DIRECTIONAL, NO_SPOT, ORIENTED, LightSet
from .stats import phase, sub_progress

if TYPE_CHECKING:
    from .solve_context import SolveContext

BLOCK_ELEMENTS = 1 << 19  # matrix elements per block: bounds every (gather points × lights) temporary
PASS_ELEMENTS = 1 << 15  # elements per numpy pass of geometry_term and shadow_rays: a pass's operands stay in L2
LIGHT_CHUNK = None  # lights per task of ``reduced_matrix`` (None: as many as fill one block with all rows)
FAR = np.float32(1e30)
PREVIEW_SECONDS = 1.0  # at most one intermediate image per second
PIPELINE_DEPTH = 2  # batches in flight ahead: evaluate's blocks beyond one per ray thread, lightcuts' batches


class Throttle:
    """Calls ``callback(*args)`` at most once every ``seconds`` (None callback: never)."""

    def __init__(self, callback, seconds: float = PREVIEW_SECONDS):
        self.callback = callback
        self.seconds = seconds
        self.last = time.perf_counter()

    def __call__(self, *args):
        if self.callback is not None and time.perf_counter() - self.last >= self.seconds:
            self.callback(*args)
            self.last = time.perf_counter()


def geometry_term(position, normal, lights: LightSet, exact: bool = True, spot: bool = True, glossy=None):
    """G for b gather points × l lights, without visibility.

    position, normal: (b, 3) float32 receiver points and unit normals; exact: scale the samples of
    analytic emitters by U_e/D_e (``exact_factor``); spot: apply spot cones; glossy: None, or
    (view (b, 3), [GlossyLobe]) the receivers' glossy lobes (``glossy_lobes``), whose sums over
    all of an emitter's samples (``glossy_factor``) are then taken in the same pass as D_e, from
    the same G, and kept for ``lobes``.
    Returns (G (b, l) float32 ≥ 0, Segments to build the shadow rays of selected elements; with
    ``exact``, its ``exact`` holds what ``lobes`` needs to give the glossy lobes their own ratio).

    Evaluated PASS_ELEMENTS elements (whole receivers) at a time, each step one numpy operation
    into this thread's scratch buffers (``_buffer``), so a chunk's temporaries stay in cache; every
    element gets the same float32 operations in the same order as one pass over the block would
    give it, so G and the vectors do not depend on the chunk size."""
    position = np.asarray(position, np.float32)
    normal = np.asarray(normal, np.float32)
    b, n_lights = len(position), len(lights)
    is_dir = lights.kind == DIRECTIONAL
    positional = (~is_dir).astype(np.float32)[None] if np.any(is_dir) else None
    lp = [np.ascontiguousarray(lights.position[:, a])[None] for a in range(3)]
    oriented = lights.kind == ORIENTED
    any_oriented = bool(np.any(oriented))
    if any_oriented:
        m = lights.normal * oriented[:, None]
        minus_m = [np.ascontiguousarray(-m[:, 0])[None], np.ascontiguousarray(m[:, 1])[None],
                   np.ascontiguousarray(m[:, 2])[None]]
        two_sided = np.flatnonzero(lights.two_sided)
        not_oriented = (~oriented).astype(np.float32)[None]
    spot = np.flatnonzero(lights.spot_cos > NO_SPOT) if spot else ()
    if len(spot):
        ax = lights.spot_axis[spot]
        sc, sm = lights.spot_cos[spot], lights.spot_smooth[spot]
        sm_div = np.where(sm > 0, sm, np.float32(1))
        att = np.empty((b, len(spot)), np.float32)
    soft = np.flatnonzero(lights.soft_r2 > 0)
    d2_floor = np.maximum(lights.d2_min, np.float32(1e-30))[None, :]
    plain_floor = bool(np.all(d2_floor == np.float32(1e-30)))  # max(d², d2_min, 1e-30) = max(d², 1e-30)
    # toward-light vectors, one (b, l) array per axis: light − receiver (directional: the direction)
    # one allocation for the five (b, l) outputs: large enough for numpy to ask for huge pages
    wx, wy, wz, d2, g = np.empty((5, b, n_lights), np.float32)
    step = max(1, PASS_ELEMENTS // max(n_lights, 1))
    if positional is not None and not np.any(positional) and not len(spot) and not len(soft) \
            and not np.any(np.signbit(lights.position) & (lights.position == 0)) and np.all(np.isfinite(position)):
        # directional lights only: lp − p·0 = lp (p finite, no −0 in lp), so the vectors, d² and 1/d are
        # the lights' own, computed once per light and copied into every receiver's row
        _directional_term(lp, normal, d2_floor, wx, wy, wz, d2, g, step)
        return _finish_geometry_term(position, normal, lights, g, Segments(wx, wy, wz, d2, is_dir), exact, glossy,
                                     spot, None)
    for r0 in range(0, b, step):
        r1 = min(r0 + step, b)
        rows = r1 - r0
        w = (wx[r0:r1], wy[r0:r1], wz[r0:r1])
        d2_c, g_c = d2[r0:r1], g[r0:r1]
        floor, inv_d, tmp = (_buffer(name, (rows, n_lights)) for name in ("gt_floor", "gt_inv_d", "gt_tmp"))
        for a in range(3):
            p = position[r0:r1, a:a + 1]
            if positional is not None:
                p = np.multiply(p, positional, out=tmp)
            np.subtract(lp[a], p, out=w[a])
        np.multiply(w[0], w[0], out=d2_c)
        for a in (1, 2):
            d2_c += np.multiply(w[a], w[a], out=tmp)
        np.maximum(d2_c, np.float32(1e-30), out=floor)
        np.sqrt(floor, out=inv_d)
        np.divide(np.float32(1), inv_d, out=inv_d)
        np.multiply(w[0], normal[r0:r1, 0:1], out=g_c)
        for a in (1, 2):
            g_c += np.multiply(w[a], normal[r0:r1, a:a + 1], out=tmp)
        np.maximum(g_c, 0, out=g_c)
        g_c *= inv_d
        if any_oriented:
            cos_l = np.multiply(w[0], minus_m[0], out=_buffer("gt_cos", (rows, n_lights)))
            for a in (1, 2):
                cos_l -= np.multiply(w[a], minus_m[a], out=tmp)
            cos_l *= inv_d
            if len(two_sided):
                cos_l[:, two_sided] = np.abs(cos_l[:, two_sided])
            cos_l += not_oriented
            np.maximum(cos_l, 0, out=cos_l)
            g_c *= cos_l
        if len(spot):
            c = -(w[0][:, spot] * ax[None, :, 0] + w[1][:, spot] * ax[None, :, 1] + w[2][:, spot] * ax[None, :, 2])
            c *= inv_d[:, spot]
            t = np.clip((c - sc) / sm_div, 0.0, 1.0)
            att[r0:r1] = np.where(sm > 0, t * t * (3 - 2 * t), (c > sc).astype(np.float32))
        if len(soft):
            c = lights.centre[soft][None, :, :] - position[r0:r1, None, :]
            dc2 = np.einsum("bli,bli->bl", c, c)
            g_c[:, soft] *= dc2 / (dc2 + lights.soft_r2[soft][None, :])
        # inverse-square falloff, clamped for split emitters; a directional light's vector is unit (d² = 1)
        g_c /= floor if plain_floor else np.maximum(d2_c, d2_floor, out=floor)
        if g_c.size and not g_c.max() < np.inf:  # G ≥ 0 or NaN here: max() finds any NaN or ∞
            g_c[~np.isfinite(g_c)] = 0.0
    return _finish_geometry_term(position, normal, lights, g, Segments(wx, wy, wz, d2, is_dir), exact, glossy, spot,
                                 att if len(spot) else None)


def _directional_term(lp, normal, d2_floor, wx, wy, wz, d2, g, step):
    """``geometry_term``'s G (b, l) and vectors for directional lights only, written into wx, wy,
    wz, d2, g (b, l) float32: lp the lights' unit vectors (three (1, l)), d2_floor (1, l) the d²
    clamp; the same operations on the same values as the general path, the per-light ones once."""
    d2_row = lp[0] * lp[0]
    d2_row += lp[1] * lp[1]
    d2_row += lp[2] * lp[2]
    floor_row = np.maximum(d2_row, np.float32(1e-30))
    inv_row = np.divide(np.float32(1), np.sqrt(floor_row))
    np.maximum(d2_row, d2_floor, out=floor_row)
    for out, row in zip((wx, wy, wz, d2), (*lp, d2_row)):
        np.copyto(out, row)
    b = len(g)
    for r0 in range(0, b, step):
        r1 = min(r0 + step, b)
        g_c, tmp = g[r0:r1], _buffer("gt_tmp", (r1 - r0, g.shape[1]))
        np.multiply(lp[0], normal[r0:r1, 0:1], out=g_c)
        for a in (1, 2):
            g_c += np.multiply(lp[a], normal[r0:r1, a:a + 1], out=tmp)
        np.maximum(g_c, 0, out=g_c)
        g_c *= inv_row
        g_c /= floor_row
        if g_c.size and not g_c.max() < np.inf:
            g_c[~np.isfinite(g_c)] = 0.0


def _finish_geometry_term(position, normal, lights, g, seg, exact, glossy, spot, att):
    """``geometry_term``'s last steps: the exact factor, then the spot cones' attenuation att
    (b, len(spot)) (None: no cones). Returns (g, seg)."""
    if exact and lights.emitters is not None:
        seg.exact = _scale_exact(position, normal, lights, g, seg, glossy)
    if att is not None:  # after the exact factor, whose D_e leaves the cone out
        g[:, spot] *= att
    return g, seg


def _ranges(start, size):
    """The concatenated index ranges start[k] : start[k] + size[k] (int64)."""
    first = np.cumsum(size) - size
    return np.repeat(np.asarray(start, np.int64) - first, size) + np.arange(int(np.sum(size)))


@dataclass
class ExactColumns:
    """What ``geometry_term`` kept of a block's analytic columns for ``lobes`` (b receivers, a
    analytic columns of k emitters).

    position, normal: (b, 3) float32 the receivers; emitters: the ``analytic.Emitters`` table;
    present: (k,) int64 the emitters of the block's columns; analytic: (a,) int64 those columns;
    column: (a,) int64 each one's emitter as an index into present; c: (b, k) float64 the Lambert
    factor c_d applied to them. With representatives (``LightSet.ratio``): g_ell (b, a) float32
    their unoccluded G · ℓ (before the factor and the spot cone, ℓ the luminance of the block's own
    intensities) and scale (k,) float64 the emitters' ``ratio``, from which the glossy lobes' sums
    are taken as the Lambert D_e is; None on the path that sums all of an emitter's samples.
    glossy: {lobe key: ((D_s, S, M5, Ms) (b_lobe, k), the lobe's ltc.Lobes)}, the glossy sums over
    all of the emitters' samples taken with D_e (``geometry_term``'s glossy), or None."""
    position: np.ndarray
    normal: np.ndarray
    emitters: object
    present: np.ndarray
    analytic: np.ndarray
    column: np.ndarray
    c: np.ndarray
    g_ell: np.ndarray | None = None
    scale: np.ndarray | None = None
    glossy: dict | None = None


@dataclass
class GlossyLobe:
    """A GGX lobe of a block's receivers that ``lobes`` gives its own ratio: key "base" or "coat";
    rows (b,) bool the receivers that have it; alpha (b,) its α; schlick: the (1 − c)⁵ term's sum
    is needed; eta (b,) the specular η for the s(c; η) term's, or None."""
    key: str
    rows: np.ndarray
    alpha: np.ndarray
    schlick: bool = False
    eta: np.ndarray | None = None


def glossy_lobes(f0, alpha) -> list:
    """The ``GlossyLobe``s of receivers with lobe descriptors f0 (b, LOBE_WIDTH) and GGX α (b,) (none
    without ``ltc.ENABLED``): the base lobe where it exists, and the coat."""
    if not ltc.ENABLED:
        return []
    f0 = np.asarray(f0, np.float64)
    names = lobe_term_names(f0)
    has_base, coat_alpha = lobe_rows(f0)
    out = []
    if np.any(has_base):
        eta = specular_eta(f0) if "real" in names else None
        out.append(GlossyLobe("base", has_base, alpha, "schlick" in names, eta))
    if "coat" in names:
        out.append(GlossyLobe("coat", coat_alpha > 0, coat_alpha))
    return out


class _LobeSums:
    """The glossy sums of one lobe being filled in (``_exact_c``): its receivers r (b_r,) int64,
    their view (b_r, 3), α (b_r,) float64, LTC fit and η, and out = [D_s, S, M5, Ms] (b_r, k)."""

    def __init__(self, lobe: GlossyLobe, normal, view, k):
        self.key = lobe.key
        self.r = np.flatnonzero(lobe.rows)
        self.normal, self.view = normal[self.r], view[self.r]
        self.alpha = np.asarray(lobe.alpha, np.float64)[self.r]
        self.fit = ltc.Lobes.fit(self.normal, self.view, self.alpha)
        self.schlick = lobe.schlick
        self.eta = None if lobe.eta is None else lobe.eta[self.r]
        shape = (len(self.r), k)
        self.out = [np.zeros(shape), np.zeros(shape), np.zeros(shape) if self.schlick else None,
                    None if self.eta is None else np.zeros(shape)]

    def add(self, g, w, d2, weight, first, cols, every: bool):
        """Sum the lobe over columns of a (b, l) G (w, d2 its vectors) with ℓ weight (l,) float64,
        in runs starting at first, into the emitters cols of out."""
        if every:
            g_ell, w_r, d2_r = g * weight.astype(np.float32)[None, :], w, d2
        else:
            g_ell = g[self.r] * weight.astype(np.float32)[None, :]
            w_r, d2_r = [x[self.r] for x in w], d2[self.r]
        parts = _glossy_sums(g_ell, w_r, d2_r, self.normal, self.view, self.alpha, self.fit, first, self.schlick,
                             self.eta)
        for out, part in zip(self.out, parts):
            if out is not None:
                out[:, cols] = part


def _by_emitter(column, k):
    """(order (a,) the columns sorted by emitter, stable, or None when already sorted; first (k,)
    the offsets of each emitter's run in that order) for column (a,) over all of 0..k−1."""
    order = None if np.all(np.diff(column) >= 0) else np.argsort(column, kind="stable")
    sorted_column = column if order is None else column[order]
    return order, np.searchsorted(sorted_column, np.arange(k))


def _scale_exact(position, normal, lights: LightSet, g, seg=None, glossy=None):
    """Scale g's columns of analytic emitters' samples by c_e = U_e/D_e in place (``exact_factor``).
    Where the block holds all of an emitter's samples in the table's order (brute force, the rows),
    D_e is summed from g itself: the same values in the same order as from the table. For
    representatives (``lights.ratio`` set: every one of them in this block, see ``evaluate``),
    D̂_e = Σ_{r∈e} G_r ℓ_r over the block's own columns of e (ℓ_r the luminance of their scaled
    intensity) and U_e is scaled by ratio[e]: the ratio estimator over the representatives, with no
    sample shaded but theirs. Otherwise, with glossy (``geometry_term``), the lobes' sums over all
    samples are taken with D_e, from g's columns where D_e is. Returns None without analytic
    columns, else an ``ExactColumns``."""
    analytic = np.flatnonzero(lights.emitter >= 0)
    if not len(analytic):
        return None
    em = lights.emitters
    present, first, column, count = np.unique(lights.emitter[analytic], return_index=True, return_inverse=True,
                                              return_counts=True)
    column = column.reshape(-1)
    g_ell = scale = sums = None
    if lights.ratio is not None:
        g_ell = g[:, analytic] * luminance(lights.intensity[analytic]).astype(np.float32)[None, :]
        order, runs = _by_emitter(column, len(present))
        D = np.add.reduceat(g_ell if order is None else g_ell[:, order], runs, axis=1, dtype=np.float64)
        scale = np.asarray(lights.ratio, np.float64)[present]
        U = em.irradiance(present, position, normal) * scale[None, :]
        with np.errstate(divide="ignore", invalid="ignore"):
            c = np.where(D > 0, U / D, 0.0)
        c[~np.isfinite(c)] = 0.0
    else:
        c, sums = _exact_c(position, normal, lights, g, seg, glossy, em, analytic, present, first, count)
    if analytic[-1] - analytic[0] == len(analytic) - 1:  # one run of columns: slices, no gathers
        view = g[:, analytic[0]:analytic[-1] + 1]
        scaled = view * (np.repeat(c, count, axis=1) if np.all(np.diff(column) >= 0) else c[:, column])
        scaled[~(scaled < np.float32(3e38))] = 0.0  # float32 overflow or NaN: no light
        view[...] = scaled
    else:
        scaled = g[:, analytic] * c[:, column]
        scaled[~(scaled < np.float32(3e38))] = 0.0
        g[:, analytic] = scaled
    return ExactColumns(position, normal, em, present, analytic, column, c, g_ell, scale, sums)


def _exact_c(position, normal, lights: LightSet, g, seg, glossy, em, analytic, present, first, count):
    """(c_e (b, k), glossy sums or None) of ``_scale_exact``'s emitters ``present`` from all of their
    samples: D_e from g where the block holds an emitter whole and in order, from ``exact_factor``
    elsewhere; the glossy lobes' sums (glossy: (view, [GlossyLobe])) the same way, in the same pass."""
    size = em.start[present + 1] - em.start[present]
    whole = (count == size) & (size > 0)
    whole[whole] = analytic[first[whole] + size[whole] - 1] - analytic[first[whole]] == size[whole] - 1
    D = None
    if np.any(whole):
        cols = _ranges(analytic[first[whole]], size[whole])
        rows = _ranges(em.start[present[whole]], size[whole])
        same = np.all(lights.position[cols] == em.samples.position[rows], axis=1)
        whole[whole] = np.logical_and.reduceat(same, np.cumsum(size[whole]) - size[whole])
    lobes_ = [] if glossy is None or seg is None else [_LobeSums(lobe, normal, glossy[0], len(present))
                                                       for lobe in glossy[1] if np.any(lobe.rows)]
    if np.any(whole):
        cols = _ranges(analytic[first[whole]], size[whole])
        rows = _ranges(em.start[present[whole]], size[whole])
        runs = np.cumsum(size[whole]) - size[whole]
        block = g[:, cols[0]:cols[-1] + 1] if cols[-1] - cols[0] == len(cols) - 1 else g[:, cols]
        D = np.full((len(position), len(present)), np.nan)
        D[:, whole] = np.add.reduceat(block * em.weight[rows][None, :], runs, axis=1)
        for lobe in lobes_:
            lobe.add(block, [w[:, cols] for w in seg.w], seg.d2[:, cols], em.weight[rows], runs, np.flatnonzero(whole),
                     len(lobe.r) == len(position))
    c = _exact_sums(position, normal, em, present, D, lobes_)
    return c, ({lobe.key: (tuple(lobe.out), lobe.fit) for lobe in lobes_} if lobes_ else None)


def sample_groups(position, normal, emitters, index, todo):
    """The one walk over analytic emitters' samples that ``exact_factor`` (D_e) and the glossy sums
    (``glossy_factor``) share: the samples of emitters ``index`` (k,) where ``todo`` (k,) bool, in
    groups of about one block (BLOCK_ELEMENTS over the b receivers) of samples, each emitter whole
    and its samples in their order, the groups in the order of index.

    Yields (cols (g,) int64 the group's emitters as indices into index, first (g,) int64 the offset
    of each one's run of columns, rows (s,) int64 their samples in ``emitters.samples``, G (b, s)
    float32 of receivers position, normal (b, 3) float32 without spot cones nor the exact factor,
    its Segments). A sum per run (``reduceat`` over first) is the same whatever else the group holds."""
    start, size = emitters.start[index], emitters.start[index + 1] - emitters.start[index]
    group = (np.cumsum(size) - size) // max(1, BLOCK_ELEMENTS // max(len(position), 1))
    for g0 in np.unique(group[todo]):
        cols = np.flatnonzero((group == g0) & todo)
        first = np.cumsum(size[cols]) - size[cols]
        rows = _ranges(start[cols], size[cols])
        g, seg = geometry_term(position, normal, emitters.samples.subset(rows), exact=False, spot=False)
        yield cols, first, rows, g, seg


def exact_factor(position, normal, emitters, index, D=None) -> np.ndarray:
    """c_e = U_e / D_e (b, k) float64 for analytic emitters ``index`` (k,) at b receivers
    (position, normal (b, 3) float32): U_e = ``emitters.irradiance`` (exact, unshadowed) and
    D_e = Σ_{j∈e} G_ij ℓ_j over all of e's samples (``emitters.samples``, G without spot cones nor
    this factor, ℓ_j = ``emitters.weight``). Where D_e = 0 (no sample above the horizon), c = 0.

    Each emitter's D is summed over its samples in one piece and in their order (``reduceat`` per
    receiver), so c does not depend on the block a receiver or a sample is evaluated in. D (b, k):
    the sums where already known, NaN elsewhere (None: none known)."""
    return _exact_sums(position, normal, emitters, index, D)


def _exact_sums(position, normal, emitters, index, D=None, lobes_=()) -> np.ndarray:
    """``exact_factor``, and for each of lobes_ (``_LobeSums``) its glossy sums over the samples of
    the emitters whose D is summed here (those with a glossy form), from the same G."""
    index = np.asarray(index, np.int64)
    U = emitters.irradiance(index, position, normal)
    D = np.full(U.shape, np.nan) if D is None else D
    size = emitters.start[index + 1] - emitters.start[index]
    todo = np.isnan(D[0]) if len(D) else np.zeros(len(index), bool)
    D[:, todo & (size == 0)] = 0.0
    todo &= size > 0
    for cols, first, rows, g, seg in sample_groups(position, normal, emitters, index, todo):
        D[:, cols] = np.add.reduceat(g.astype(np.float64) * emitters.weight[rows][None, :], first, axis=1)
        if len(lobes_) and np.any(emitters.kind[index[cols]] != ltc.ENVIRONMENT):
            for lobe in lobes_:
                lobe.add(g, seg.w, seg.d2, emitters.weight[rows], first, cols, len(lobe.r) == len(position))
    with np.errstate(divide="ignore", invalid="ignore"):
        c = np.where(D > 0, U / D, 0.0)
    c[~np.isfinite(c)] = 0.0
    return c


class Segments:
    """Shadow-ray geometry of a block, built only for the elements that need a ray."""

    exact = None  # ``geometry_term``'s ExactColumns of the block's analytic emitters, or None

    def __init__(self, wx, wy, wz, d2, is_dir):
        self.w = (wx, wy, wz)
        self.d2 = d2
        self.is_dir = is_dir

    def rays(self, idx, offset):
        """For flat element indices idx and the receivers' origin offsets (k, 3) float32 [m]:
        (directions (k, 3) float32 unit from the offset origin to the light, segment lengths (k,)
        float32, FAR for directional lights). Aiming from the offset origin matters: a ray shifted
        parallel to itself would meet an emitter's own surface short of the sample at grazing angles."""
        n_lights = self.d2.shape[1]
        positional = (~self.is_dir[idx % n_lights]).astype(np.float32)
        w = np.empty((len(idx), 3), np.float32)
        for a, c in enumerate(self.w):
            w[:, a] = c.reshape(-1)[idx]
            w[:, a] -= offset[:, a] * positional
        d = w[:, 0] * w[:, 0]
        d += w[:, 1] * w[:, 1]
        d += w[:, 2] * w[:, 2]
        np.sqrt(d, out=d)
        w /= np.maximum(d, np.float32(1e-30))[:, None]
        d[positional == 0] = FAR
        return w, d


def select_columns(g, seg: Segments, keep):
    """A block's G (b, l) and Segments restricted to its columns keep (l',) int64 (any order, no
    repeats): (G[:, keep], their Segments), the ``ExactColumns`` (the factors already applied to G,
    the glossy sums per emitter) following them, so ``lobes`` gives those columns what it would
    have given them in the whole block."""
    out = Segments(*(w[:, keep] for w in seg.w), seg.d2[:, keep], seg.is_dir[keep])
    exact = seg.exact
    if exact is not None:
        at = np.full(g.shape[1], -1, np.int64)
        at[keep] = np.arange(len(keep))
        new = at[exact.analytic]
        kept = new >= 0
        order = np.argsort(new[kept], kind="stable")  # ExactColumns.analytic ascending
        sub = dataclasses.replace(exact, analytic=new[kept][order], column=exact.column[kept][order])
        out.exact = None if not len(sub.analytic) else sub
    return g[:, keep], out


_scratch = threading.local()


def _buffer(name: str, shape, dtype=np.float32) -> np.ndarray:
    """A scratch array of this thread, reused from block to block (grown when too small): no fresh
    pages per block. Valid until the same thread asks for ``name`` again."""
    size = math.prod(shape)  # not np.prod: ~10 µs a call, several calls per pass
    buf = getattr(_scratch, name, None)
    if buf is None or buf.size < size or buf.dtype != dtype:
        buf = np.empty(max(size, 1), dtype)
        setattr(_scratch, name, buf)
    return buf[:size].reshape(shape)


def shadow_rays(position, offset_normal, seg: Segments, idx, delta: float):
    """The shadow rays of block elements idx (flat indices into the (b, l) block, ascending; None:
    every element), as ``Segments.rays`` builds them from origins offset by δ along
    offset_normal (b, 3) float32 and shortened by 2δ [m], bit for bit the same values.

    Built in this thread's scratch buffers, whole receivers of about PASS_ELEMENTS elements at a
    time (idx ascending, so each receiver's elements are one run): each chunk's direction is w − δn
    over its (receivers × lights) rectangle, in cache, then gathered at idx; the per-receiver
    origins are gathered by receiver. Returns (origins (k, 3), directions (k, 3), tfar (k,))
    float32, the (k, 3) arrays strided views of (3, k) rows (Embree reads any strides), valid
    until this thread builds its next rays."""
    b, n_lights = seg.d2.shape
    dense = idx is None or len(idx) == b * n_lights
    k = b * n_lights if dense else len(idx)
    offs = offset_normal * np.float32(delta)
    start = position + offs
    start_t, offs_t = np.ascontiguousarray(start.T), np.ascontiguousarray(offs.T)
    positional = (~seg.is_dir).astype(np.float32)[None] if np.any(seg.is_dir) else None
    all_far = positional is not None and not np.any(positional)
    if all_far:  # directional lights only: δn · 0 per receiver, the same ±0 as per element
        offs_t, positional = offs_t * np.float32(0), None
    ends = np.arange(b + 1) * n_lights if dense else np.searchsorted(idx, np.arange(b + 1) * n_lights)
    origin, direction = _buffer("origin", (3, k)), _buffer("direction", (3, k))
    d, tmp = _buffer("length", (k,)), _buffer("tmp", (k,))
    step = max(1, PASS_ELEMENTS // max(n_lights, 1))
    for r0 in range(0, b, step):
        r1 = min(r0 + step, b)
        e0, e1 = int(ends[r0]), int(ends[r1])
        if e0 == e1:
            continue
        rows = r1 - r0
        if not dense:
            local = np.subtract(idx[e0:e1], r0 * n_lights, out=_buffer("sr_local", (e1 - e0,), np.int64))
            per_receiver = np.diff(ends[r0:r1 + 1])
        rect = _buffer("sr_rect", (rows, n_lights)) if positional is not None else None
        for a in range(3):
            o_a, d_a = origin[a, e0:e1], direction[a, e0:e1]
            shift = offs_t[a, r0:r1, None]
            if positional is not None:
                shift = np.multiply(shift, positional, out=_buffer("sr_shift", (rows, n_lights)))
            if dense:
                np.copyto(o_a.reshape(rows, n_lights), start_t[a, r0:r1, None])
                np.subtract(seg.w[a][r0:r1], shift, out=d_a.reshape(rows, n_lights))
            elif positional is None:  # w at idx − the receiver's δn, repeated over its run of elements
                o_a[...] = np.repeat(start_t[a, r0:r1], per_receiver)
                np.take(seg.w[a][r0:r1].reshape(-1), local, out=d_a, mode="clip")
                d_a -= np.repeat(offs_t[a, r0:r1], per_receiver)
            else:  # w − δn·positional over the chunk's rectangle, then taken at idx
                o_a[...] = np.repeat(start_t[a, r0:r1], per_receiver)
                np.subtract(seg.w[a][r0:r1], shift, out=rect)
                np.take(rect.reshape(-1), local, out=d_a, mode="clip")
        if positional is not None:
            far = seg.is_dir[None].repeat(rows, 0).reshape(-1)
            far = far if dense else far[local]
        dx, dy, dz = direction[0, e0:e1], direction[1, e0:e1], direction[2, e0:e1]
        d_c, t_c = d[e0:e1], tmp[e0:e1]
        np.multiply(dx, dx, out=d_c)
        d_c += np.multiply(dy, dy, out=t_c)
        d_c += np.multiply(dz, dz, out=t_c)
        np.sqrt(d_c, out=d_c)
        np.maximum(d_c, np.float32(1e-30), out=t_c)
        for x in (dx, dy, dz):
            x /= t_c
        if all_far:
            d_c[...] = FAR
        elif positional is not None:
            d_c[far] = FAR
        np.subtract(d_c, np.float32(2 * delta), out=d_c)
        np.maximum(d_c, np.float32(0), out=d_c)
    return origin.T, direction.T, d


def block_plan(m: int, n: int, block_elements: int = BLOCK_ELEMENTS):
    """Split an m × n product into (gather slice, light slice) blocks of about block_elements."""
    lb = max(1, min(n, block_elements))
    gb = max(1, block_elements // lb)
    return [(slice(a, min(a + gb, m)), slice(b, min(b + lb, n)))
            for a in range(0, m, gb) for b in range(0, n, lb)]


def submit_shadow_rays(tracer, position, offset_normal, seg: Segments, idx, delta: float):
    """Start the occlusion queries of the block elements idx (flat indices into a (b, l) block).
    position, offset_normal: (b, 3) float32 of the block's receivers. Returns a PendingRays."""
    rows = idx // seg.d2.shape[1]
    offset = offset_normal[rows] * np.float32(delta)
    dirs, d = seg.rays(idx, offset)
    tfar = np.maximum(d - np.float32(2 * delta), np.float32(0))
    return tracer.submit_occluded(position[rows] + offset, dirs, tfar)


def occluded_here(tracer, position, offset_normal, seg: Segments, idx, delta: float) -> np.ndarray:
    """Occlusion of the block elements idx (flat, ascending; None: all) traced in this thread:
    (k,) bool, True = blocked. The rays are ``shadow_rays``'s, the same as ``submit_shadow_rays``'s."""
    origin, direction, tfar = shadow_rays(position, offset_normal, seg, idx, delta)
    return tracer.occluded_here(origin, direction, tfar)


def evaluate(gp: GatherPoints, tasks, tracer, delta: float, consume, stats=None, progress=None,
             block_elements: int | None = None, raw: bool = False, shade=None):
    """Compute G·V for every (gather point, light) pair of each task and pass it on block by block.

    tasks: list of (gather (k,) int64 indices into gp, or None for all; LightSet).
    Each block — its G (``geometry_term``), shadow rays, occlusion queries and ``shade`` — is one
    unit of ``tracer.map_ordered``: the blocks run on the ray threads and on this one, and
    consume gets them in the fixed order of the plan, in this thread, whatever the thread count.
    shade None: consume(task, gather_block (b,) int64, light_slice, gv, seg) receives gv (b, l)
    float32 and the block's Segments (for the BRDF's light directions, see ``lobes``).
    shade given: shade(task, gather_block, light_slice, gv, seg) runs in the block's thread (it may
    write what only that block writes) and consume(task, gather_block, light_slice, value) gets
    what it returned.
    delta: ray offset [m] tied to the scene size. progress(fraction) after each block.
    raw: cast a ray for every element, even where G = 0, and call shade/consume with
    (task, gather_block, light_slice, gv, seg, g, visible), the unoccluded G (b, l) and the
    visibility (b, l) bool as well (visibility clustering needs V where S is 0).
    block_elements: elements per block (None: BLOCK_ELEMENTS); memory stays O(block_elements ×
    (threads + PIPELINE_DEPTH)) whatever the sizes of gp and the tasks. A task of representatives
    (``LightSet.ratio``) keeps all of its lights in every block (at least one gather point × all of
    them), since each emitter's D_e is summed over all of its representatives."""
    block_elements = block_elements or BLOCK_ELEMENTS
    plan = []
    for t, (gather, lights) in enumerate(tasks):
        gather = np.arange(len(gp)) if gather is None else np.asarray(gather, np.int64)
        # representatives estimate each emitter's D_e from all of them: every block holds them all
        size = block_elements if lights.ratio is None else max(block_elements, len(lights))
        if len(gather) and len(lights):
            plan += [(t, gather[gs], ls) for gs, ls in block_plan(len(gather), len(lights), size)]

    def block(item):
        t, gi, ls = item
        pos, off = gp.position[gi], gp.offset_normal[gi]
        lights = tasks[t][1].subset(ls)
        g, seg = geometry_term(pos, gp.normal[gi], lights, glossy=block_glossy(gp, gi, lights))
        idx = None  # None: every element has its ray
        if not raw:
            positive = g.reshape(-1) > 0
            if np.count_nonzero(positive) < g.size:
                idx = np.flatnonzero(positive)
        blocked = occluded_here(tracer, pos, off, seg, idx, delta)
        if raw:
            visible = ~blocked.reshape(g.shape)
            args = (t, gi, ls, g * visible, seg, g, visible)
        else:
            if idx is None:  # g·1 = g, g·0 = 0 (g ≥ 0, finite)
                np.multiply(g, ~blocked.reshape(g.shape), out=g)
            else:
                g.reshape(-1)[idx[blocked]] = 0.0
            args = (t, gi, ls, g, seg)
        cast = len(blocked)
        return cast, g.size - cast, args if shade is None else (t, gi, ls, shade(*args))

    for k, (cast, skipped, args) in enumerate(tracer.map_ordered(block, plan, tracer.threads + PIPELINE_DEPTH)):
        if tracer.stats is not None:
            tracer.stats.rays_cast += cast
        if stats is not None:
            stats.rays_skipped += skipped
        consume(*args)
        if progress is not None:
            progress((k + 1) / len(plan))
    if progress is not None:
        progress(1.0)


def block_glossy(gp: GatherPoints, gi, lights: LightSet):
    """``geometry_term``'s glossy argument for gather points gi against ``lights``: (view (b, 3),
    [GlossyLobe]) where the block will take D_e over all of an emitter's samples (analytic
    emitters, no ``LightSet.ratio``) and its receivers have GGX lobes, so that the lobes' sums
    come from the same G as D_e (one walk, ``sample_groups``); else None."""
    if lights.emitters is None or lights.ratio is not None or not ltc.ENABLED or not np.any(lights.emitter >= 0):
        return None
    lobes_ = glossy_lobes(gp.f0[gi], gp.alpha[gi])
    return (gp.view[gi], lobes_) if lobes_ else None


def lobes(gp: GatherPoints, gi, gv, seg: Segments):
    """The BRDF of gather points gi applied to a block's G·V: [(weight (b, l), colour (b, 3)), ...]
    with A_ij = Σ weight_ij · colour_i ⊗ L_j (see ``brdf.lobe_terms``).

    gv's analytic columns carry the Lambert ratio c_d = U_d/D_d (``geometry_term``); the glossy
    lobes of those columns get their own, c_s = U_s/D_s (``glossy_factor``): their weights are
    multiplied by c_s/c_d, the base GGX lobe and a coat each with its own α, and the base lobe's
    (1 − c)⁵ and s(c; η) terms by their Fresnel factors' correction (``glossy_factor``). Emitters
    without a glossy form (an environment map) keep c_d for them."""
    normal, view = gp.normal[gi], gp.view[gi]
    diffuse, f0, alpha = gp.albedo[gi].astype(np.float64), gp.f0[gi].astype(np.float64), gp.alpha[gi]
    terms = lobe_terms(gv, seg.w, seg.d2, normal, view, diffuse, f0, alpha)
    if seg.exact is None or not ltc.ENABLED or len(terms) == 1:
        return terms
    names = lobe_term_names(f0)
    if len(names) != len(terms):  # brdf.lobe_term_names must follow brdf.lobe_terms
        raise AssertionError(f"lobe terms {len(terms)} ≠ names {names}")
    for lobe in glossy_lobes(f0, alpha):
        plain, schlick, fresnel = _glossy_ratios(seg.exact, seg, view, lobe, gv.shape)
        if lobe.key == "coat":
            terms[names.index("coat")][0][...] *= plain
            continue
        scale = {"d": plain, "f82": plain, "schlick": schlick, "real": fresnel}
        for (weight, _), name in zip(terms, names):
            if name in scale:
                weight *= scale[name]
    return terms


def _glossy_ratios(exact: ExactColumns, seg: Segments, view, lobe: GlossyLobe, shape):
    """(c_s/c_d, c_s/c_d · φ₅, c_s/c_d · φ_s), each (b, l) float32 (or None where not asked for),
    for the receivers ``lobe.rows`` (b,) bool of a block: 1 in the other rows and in columns of no
    analytic emitter; c_d where the emitter has no glossy form. φ₅, φ_s: ``glossy_factor``'s
    Fresnel corrections of the (1 − c)⁵ term (lobe.schlick) and of the s(c; η) term (lobe.eta).
    The glossy sums: with representatives (exact.g_ell), the block's own columns' (``_scale_exact``);
    those ``geometry_term`` took with D_e (exact.glossy); else over all samples here."""
    position, normal, present, analytic, column, c_d = (exact.position, exact.normal, exact.present,
                                                        exact.analytic, exact.column, exact.c)
    rows, schlick, eta = lobe.rows, lobe.schlick, lobe.eta
    r = np.flatnonzero(rows)
    a_r = np.asarray(lobe.alpha, np.float64)[r]
    eta_r = None if eta is None else eta[r]
    sums = fit = None
    if exact.glossy is not None and lobe.key in exact.glossy:
        taken, fit = exact.glossy[lobe.key]

        def sums(fit):
            return taken
    elif exact.g_ell is not None:
        order, runs = _by_emitter(column, len(present))
        cols = analytic if order is None else analytic[order]
        every = len(r) == shape[0]

        def take(x):  # (b, l) → the glossy rows' analytic columns, each emitter's in one run
            return x[:, cols] if every else x[np.ix_(r, cols)]

        def sums(fit):  # the representatives' own D_s, S and Fresnel sums
            g_ell = exact.g_ell if every else exact.g_ell[r]
            g_ell = g_ell if order is None else g_ell[:, order]
            return _glossy_sums(g_ell, [take(w) for w in seg.w], take(seg.d2), normal[r], view[r], a_r, fit, runs,
                                schlick, eta_r)
    c_s, phi5, phis = glossy_factor(position[r], normal[r], view[r], a_r, exact.emitters, present, schlick, eta_r,
                                    sums=sums, scale=exact.scale, fit=fit)
    with np.errstate(divide="ignore", invalid="ignore"):
        q = np.where(c_d[r] > 0, c_s / c_d[r], 0.0)
    q = np.where(np.isnan(c_s), 1.0, np.clip(np.nan_to_num(q), 0.0, 1e30))
    out = []
    for phi in (None, phi5, phis):
        if phi is None and out:
            out.append(None)
            continue
        value = (q if phi is None else q * phi)[:, column]
        if len(r) == shape[0] and len(analytic) == shape[1]:  # every receiver glossy, every column analytic
            out.append(value.astype(np.float32))
            continue
        ratio = np.ones(shape, np.float32)
        if len(r) == shape[0]:
            ratio[:, analytic] = value
        else:
            ratio[np.ix_(r, analytic)] = value
        out.append(ratio)
    return out


def _glossy_sums(g_ell, w, d2, normal, view, alpha, fit, first, schlick=False, eta=None):
    """(D_s, S, M5, Ms) (b, k) float64 (M5 without schlick, Ms without eta: None) over runs of
    columns starting at first (k,): g_ell (b, l) float32 the columns' G · ℓ, w their toward-light
    vectors (three (b, l)) and d2 (b, l) their squared lengths, of b receivers (normal, view (b, 3),
    α (b,), ``fit`` their LTC, eta (b,) their specular η). D_s sums the lobe D Vis, S the fit's
    density, M5 and Ms D Vis times (1 − c)⁵ and s(c; η) (see ``glossy_factor``): float32 products,
    float64 sums."""
    S = np.add.reduceat(g_ell * fit.density(w, d2), first, axis=1, dtype=np.float64)
    dv, c = ltc.lobe_values(w, d2, normal, view, alpha, with_cosine=True)
    g = g_ell * dv
    D = np.add.reduceat(g, first, axis=1, dtype=np.float64)
    Ms = M5 = None
    if eta is not None:
        Ms = np.add.reduceat(g * fresnel_s(c, np.maximum(eta, 1).astype(np.float32)[:, None]), first, axis=1,
                             dtype=np.float64)
    if schlick:
        c = 1 - c
        c2 = c * c
        g *= c2 * c2 * c
        M5 = np.add.reduceat(g, first, axis=1, dtype=np.float64)
    return D, S, M5, Ms


def _sample_glossy_sums(position, normal, view, alpha, emitters, index, fit, todo, schlick, eta):
    """``_glossy_sums`` of emitters ``index`` (k,) over all of their samples (``emitters.samples``, G
    without spot cones nor the exact factor, ℓ_j = ``emitters.weight``), for the emitters ``todo``
    (k,) bool (the others' sums are 0), in groups of about one block of samples, each emitter whole
    and its samples in their order."""
    shape = (len(position), len(index))
    D, S = np.zeros(shape), np.zeros(shape)
    M5 = np.zeros(shape) if schlick else None
    Ms = np.zeros(shape) if eta is not None else None
    for cols, first, rows, g, seg in sample_groups(position, normal, emitters, index, todo):
        g *= emitters.weight[rows].astype(np.float32)[None, :]  # float32 products, float64 sums
        for out, part in zip((D, S, M5, Ms), _glossy_sums(g, seg.w, seg.d2, normal, view, alpha, fit, first,
                                                          schlick, eta)):
            if out is not None:
                out[:, cols] = part
    return D, S, M5, Ms


def glossy_factor(position, normal, view, alpha, emitters, index, schlick=False, eta=None, sums=None, scale=None,
                  fit=None):
    """(c_s, φ₅, φ_s) for the GGX lobe (α (b,)) and analytic emitters ``index`` (k,) at b receivers
    (position, normal, view (b, 3)): c_s = U_s / D_s (b, k) float64, 0 where D_s = 0, NaN for
    emitters without a glossy form (their glossy terms keep c_d); φ₅ (with schlick) and φ_s (with
    eta, the receivers' specular η (b,)) (b, k) the Fresnel terms' corrections, else None.

    D_s = Σ_{j∈e} D_ij Vis_ij G_ij ℓ_j, the samples' own sum of the lobe without Fresnel (G and ℓ_j
    as in ``exact_factor``). U_s is the unshadowed ∫_e D Vis cos θ_i L_e dω by the LTC (``core.ltc``)
    with the samples as a control variate for the fit's error:

        U_s = max(0, U_ltc + w (D_s − S)),   S = Σ_{j∈e} (E/N_o) D_o,ij / cos θ_ij · G_ij ℓ_j,

    S the samples' own sum of the LTC, and w = clip(1 − |S/U_ltc − 1|/ltc.CONTROL_WIDTH, 0, 1) how
    well they resolve it: where they integrate the fitted lobe right, they integrate the real one as
    well and their residual D_s − S corrects the fit (which is off by up to a third at grazing
    views); where they miss it (a sharp lobe, the near field), the LTC stands alone. w = 0 for a
    uniform sky, whose U_ltc = L_e E is exact.

    Unoccluded, the samples' glossy terms then sum to U_s times their D·Vis·G-weighted mean m of
    each Fresnel factor F (1, (1 − c)⁵, s(c; η), c(1 − c)⁶), and occluded to that times their
    glossy-weighted visibility: the ratio estimator of the glossy lobe, as c_d is the Lambert
    term's. Where the samples miss the lobe, m is a mean over its tail; so the (1 − c)⁵ and s(c; η)
    terms are scaled by φ = w + (1 − w) F̄/m, F̄ the factor's mean over the whole lobe (B/E of
    ``brdf.directional_albedo`` and ``brdf.fresnel_mean``, Cycles' tables). Each emitter's sums run
    over its samples in one piece and in their order, so none of it depends on the block.

    sums: None (the sums over all of each emitter's samples), or sums(fit) → (D_s, S, M5, Ms) as
    ``_glossy_sums`` gives them (MRCS's representatives: their own sums, ``_glossy_ratios``);
    scale: None, or (k,) the share of each emitter's unshadowed light (``LightSet.ratio``); fit:
    the receivers' ``ltc.Lobes`` if already fitted. Emitters without a glossy form get sums 0."""
    index = np.asarray(index, np.int64)
    fit = ltc.Lobes.fit(normal, view, alpha) if fit is None else fit
    U = ltc.glossy_irradiance(emitters, index, position, fit)
    if scale is not None:
        U = U * scale[None, :]
    if sums is None:
        size = emitters.start[index + 1] - emitters.start[index]
        todo = (size > 0) & ~np.isnan(U[0]) if len(U) else np.zeros(len(index), bool)
        D, S, M5, Ms = _sample_glossy_sums(position, normal, view, alpha, emitters, index, fit, todo, schlick, eta)
    else:
        D, S, M5, Ms = (None if x is None else x.copy() for x in sums(fit))
        if len(U):
            for x in (D, S, M5, Ms):
                if x is not None:
                    x[:, np.isnan(U[0])] = 0.0
    with np.errstate(divide="ignore", invalid="ignore"):
        w = np.clip(1 - np.abs(S / U - 1) / ltc.CONTROL_WIDTH, 0, 1)
        w[~np.isfinite(w)] = 0
        w[:, emitters.kind[index] == ltc.SKY] = 0
        u = np.maximum(U + w * (D - S), 0)
        c = np.where(D > 0, u / D, 0.0)
    c[~np.isfinite(c)] = 0.0
    c[:, np.isnan(U[0]) if len(U) else []] = np.nan
    if M5 is None and Ms is None:
        return c, None, None
    r = np.sqrt(np.asarray(alpha, np.float64))
    mu = np.clip(np.sum(np.asarray(view, np.float64) * normal, 1), 1e-4, 1)

    def correction(m, whole):
        with np.errstate(divide="ignore", invalid="ignore"):
            phi = w + (1 - w) * whole[:, None] * D / m
        return np.where((m > 0) & np.isfinite(phi), phi, 1.0)

    e = np.maximum(albedo(r, mu), 1e-12)
    phi5 = None if M5 is None else correction(M5, directional_albedo(mu, alpha, np.zeros((len(mu), 3)))[:, 0] / e)
    phis = None if Ms is None else correction(Ms, fresnel_mean(r, mu, np.maximum(eta, 1)))
    return c, phi5, phis


def shade_sum_tasks(gp: GatherPoints, tasks, tracer, delta: float, stats=None, progress=None, preview=None):
    """Σ_j A_ij over each task's lights, accumulated per gather point: (m, 3) float64 radiance
    [W/(m²·sr)]. tasks as in ``evaluate`` (a gather point may appear in several tasks).
    preview(partial (m, 3)) is called about once a second with the sums so far."""
    total = np.zeros((len(gp), 3))
    show = Throttle(preview)

    def shade(t, gi, ls, gv, seg):  # in the block's thread: each lobe's (b, 3) sum over the lights
        intensity = tasks[t][1].intensity[ls]
        return [colour * (weight.astype(np.float64) @ intensity) for weight, colour in lobes(gp, gi, gv, seg)]

    def consume(t, gi, ls, sums):  # in plan order: the same float64 sums whatever the thread count
        for s in sums:
            total[gi] += s  # gi has no repeats
        show(total)

    evaluate(gp, tasks, tracer, delta, consume, stats, progress, shade=shade)
    return total


def shade_sum(gp: GatherPoints, lights: LightSet, tracer, delta: float, stats=None, progress=None, preview=None):
    """Σ_j A_ij for every gather point: (m, 3) float64 outgoing radiance [W/(m²·sr)]."""
    return shade_sum_tasks(gp, [(None, lights)], tracer, delta, stats, progress, preview)


@dataclass
class BruteForceResult:
    """radiance: (m, 3) float64 [W/(m²·sr)], every element summed; warnings: none (it is exact)."""
    radiance: np.ndarray
    warnings: list = field(default_factory=list)


def brute_force(ctx: SolveContext) -> BruteForceResult:
    """The brute-force solver: every gather point against every light (``shade_sum``), the exact
    reference; no settings and no random numbers. ctx.preview as in MRCS."""
    with phase(ctx.stats, "brute"):
        radiance = shade_sum(ctx.gp, ctx.lights, ctx.tracer, ctx.delta, ctx.stats,
                             sub_progress(ctx.progress, 0.0, 1.0, "Brute force"), ctx.preview)
    return BruteForceResult(radiance)


def _row_block(gp: GatherPoints, gi, gv, seg: Segments, intensity) -> np.ndarray:
    """A block's matrix elements A_ij in RGB: (b, l, 3) float32 (intensity (l, 3) of its lights)."""
    block = np.zeros((len(gi), gv.shape[1], 3))
    for weight, colour in lobes(gp, gi, gv, seg):
        block += weight[:, :, None] * colour[:, None, :]
    block *= intensity[None]
    return block.astype(np.float32)


def rows(gp: GatherPoints, lights: LightSet, tracer, delta: float, stats=None, progress=None):
    """The full matrix rows of gather points gp: (r, n, 3) float32, A_ij in RGB."""
    out = np.zeros((len(gp), len(lights), 3), np.float32)

    def shade(t, gi, ls, gv, seg):  # blocks write disjoint parts of out
        out[gi, ls] = _row_block(gp, gi, gv, seg, lights.intensity[ls])

    evaluate(gp, [(None, lights)], tracer, delta, _nothing, stats, progress, shade=shade)
    return out


def reduced_matrix(gp: GatherPoints, lights: LightSet, tracer, delta: float, stats=None, progress=None,
                   light_chunk: int | None = None) -> np.ndarray:
    """The sampled rows gp (r gather points) as reduced columns: ρ (n, 3r) float32 with
    ρ[j, 3i:3i+3] = A_ij in RGB (the transpose of ``rows``, RGB stacked per row).

    Built chunk by chunk of lights (light_chunk, None: LIGHT_CHUNK or enough lights to fill one
    block with all r rows), each chunk's blocks written straight into ρ: no (r, n, 3) copy and
    no transpose. ρ itself is the one O(n·r) array, 12·r bytes per light; every element is
    computed alone, so ρ is bit-identical for any chunk size. Chunks end between analytic
    emitters (``chunk_starts``), so that each row's D_e is summed from its own block once, not
    from all of e's samples again in every chunk that holds some of them."""
    r, n = len(gp), len(lights)
    rho = np.zeros((n, 3 * r), np.float32)
    if not r or not n:
        return rho
    chunk = max(1, int(light_chunk or LIGHT_CHUNK or max(1, BLOCK_ELEMENTS // r)))
    starts = chunk_starts(lights, chunk)
    tasks = [(None, lights.subset(slice(a, b))) for a, b in zip(starts, starts[1:] + [n])]
    by_light = rho.reshape(n, r, 3)

    def shade(t, gi, ls, gv, seg):  # blocks write disjoint parts of ρ
        a = starts[t]
        block = _row_block(gp, gi, gv, seg, tasks[t][1].intensity[ls])
        by_light[a + ls.start:a + ls.stop, gi] = block.transpose(1, 0, 2)

    evaluate(gp, tasks, tracer, delta, _nothing, stats, progress, shade=shade)
    return rho


def chunk_starts(lights: LightSet, chunk: int, longest: int = BLOCK_ELEMENTS) -> list:
    """First lights of runs of about ``chunk`` lights that split no analytic emitter: each run ends
    at the last emitter boundary within ``chunk`` lights, or, where one emitter's samples run
    longer, at the first boundary after them (up to ``longest`` lights; beyond that, after
    ``chunk`` lights, splitting it). Without emitters: every ``chunk`` lights."""
    n = len(lights)
    if lights.emitters is None or not np.any(lights.emitter >= 0):
        return list(range(0, n, chunk))
    e = lights.emitter
    cuts = np.r_[np.flatnonzero((e[1:] != e[:-1]) | (e[:-1] < 0)) + 1, n]  # boundaries a chunk may end at
    starts, a = [], 0
    while a < n:
        starts.append(a)
        i = np.searchsorted(cuts, a + chunk, side="right") - 1  # the last boundary within chunk lights
        if i >= 0 and cuts[i] > a:
            a = int(cuts[i])
            continue
        after = int(cuts[i + 1])  # the first boundary beyond them
        a = after if after - a <= max(chunk, longest) else a + chunk
    return starts


def _nothing(*args):
    """A consumer for blocks whose ``shade`` wrote their result already."""
