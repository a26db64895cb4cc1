"""A render's estimate of its own error (docs/architecture.md §13).

The error a render reports is its relative L2 error against the converged answer of its own light
set, the brute-force image I_ref of the same gather points and lights:

    e = ‖I − I_ref‖ / ‖I_ref‖   (linear RGB over the window's pixels, the film included).

It is estimated from **held-out pixels**: about ``HELD_OUT`` pixels whose gather points' exact
radiance is estimated from a subsample of the lights (below), compared with what the solver
computed for them. The pixels are drawn once per render, after the first solved pass, and kept for
every later pass, so that the difference ΔI_p = Σ_passes w (exact − solver) at a pixel is the final
image's difference there: independent passes average their noise and a bias does not average, both
exactly as in the image.

**Light subsampling.** Brute force of h pixels costs h · n rays, more than a whole Lightcuts solve
on small images and 256 M rays at 1M lights. Instead each held-out point i first evaluates every
light's unshadowed element (``unshadowed_luminance``: geometry and BRDF, no ray; the elements are
those every solver shades) and draws about s_i of them (``allot``: a budget of ``RAY_SHARE`` of the
solver's rays, at least ``MIN_RAYS``, half even and half ∝ √(HT weight) · luminance) with
probability ∝ their unshadowed luminance u_ij, systematically along a Morton order of the lights
(``light_order``), each weighted 1/(draws · p_ij). Only visibility is then left to sample: a point
that sees all its lights is exact whatever s_i. The draws come in two independent halves A and B
(``subsampled_radiance``); the point's exact radiance is X = (X_A + X_B)/2 and ν = (X_A − X_B)/2
has E[ν²] = Var X per channel, so that

    E‖X − S‖² = ‖L − S‖² + Var X   ⇒   ‖ΔI‖² ≈ Σ_p w_p (‖ΔI_p‖² − ‖ν_p‖²)

subtracts the subsample's own noise instead of counting it as the solver's error (``error2``; ν
sums over the passes as ΔI does, their variances adding). Where the noise is more than
``NOISE_SHARE`` of the raw Σ w ‖ΔI‖² (a solver more accurate than the subsample, ``noisy``), the
points draw twice their rays afresh and combine them with the first (``resample``), while they stay within
``MAX_RAY_SHARE`` of the solver's; the difference is never taken below ``NOISE_FLOOR`` of the raw
one. A point whose lights with a non-zero element are at most s_i is shaded exactly.

Local lights make the error heavy-tailed (hot spots a few pixels wide), which few uniform pixels
miss. The pixels are therefore drawn with probability q_p, a defensive mixture of uniform over the
lit pixels (what the others leave), ∝ the squared luminance of the solver's own first-pass radiance
(``RADIANCE_SHARE``: hot spots are bright where a solver over-weights a near light) and ∝ the
square of the point's strongest unshadowed term from a positional light within about a grid cell
of it (``NEAR_SHARE``, ``near_light``: hot spots are dark where a solver misses a near light, which
its image cannot show), by systematic sampling along a Morton curve of the window (stratified in
the image). Without a positional light near a lit surface (a sky) the near-light share goes to
the radiance's part, which gives the draws of before that part. With count_p the times pixel p was drawn in h draws, the
Horvitz–Thompson estimates

    ‖I − I_ref‖² ≈ Σ_p count_p / (h q_p) · ‖ΔI_p‖²,
    ‖I_ref‖²     ≈ ‖I‖² + Σ_p count_p / (h q_p) · (2 ⟨I_p, ΔI_p⟩ + ‖ΔI_p‖²)

are unbiased over the draws (the second corrects the solver's own image toward the reference),
and e is their ratio's square root. Brute force is exact: its estimate is 0 and casts no ray.

The held-out rays are counted apart (``RenderStats.estimate_rays``), not in ``rays_cast``, so a
solver's cost stays what its formula says; the draws (pixels and lights) come from the ``estimate``
stream, on the calling thread in a fixed order, and the ray budget from counted rays: the estimate
does not depend on the thread count.
"""
from __future__ import annotations

import copy
import dataclasses
from dataclasses import dataclass

import numpy as np

from . import matrix
from .lights import DIRECTIONAL, LUMINANCE, ORIENTED

HELD_OUT = 256         # held-out pixel draws per render (h)
MIN_HELD_OUT = 64      # and at least this many, with few lit pixels all of them
RADIANCE_SHARE = 0.25  # the part of the defensive mixture q ∝ the solver's luminance²,
NEAR_SHARE = 0.25      # its part ∝ the nearest lights' unshadowed luminance² (``near_light``); the rest uniform
NEAR_CELL_LIGHTS = 2   # ``near_light``'s grid: about this many positional lights a cell on a surface,
NEAR_PAIRS = 32        # and at most this many (point, light) pairs a gather point on average
NEAR_CHUNK = 1 << 15   # gather points' cell lookups evaluated at a time
RAY_SHARE = 0.1        # the held-out pixels' shadow rays per pass: this share of the solver's,
MIN_RAYS = 1 << 16     # but at least this many (one Embree batch: a cost no render notices)
NOISE_SHARE = 0.5      # the subsample's noise² may be at most this share of the raw ‖ΔI‖² ...
MAX_RAY_SHARE = 0.5    # ... else its rays grow ×3 while they stay below this share of the solver's
NOISE_FLOOR = 0.25     # ‖ΔI‖² − noise² is never taken below this share of ‖ΔI‖²
BATCH_RAYS = 1 << 16   # shadow rays per Embree call of the held-out pixels (one batch of them)
GROUP_ELEMENTS = 1 << 22  # held-out points × lights whose unshadowed luminance is held at once (16 MB)


def _luminance(rgb: np.ndarray) -> np.ndarray:
    return rgb @ np.array([0.2126, 0.7152, 0.0722])


def morton_order(pixel: np.ndarray, width: int) -> np.ndarray:
    """Indices (k,) that sort window pixel indices ``pixel`` (k,) int64 along a Morton (Z-order)
    curve of the window (``width`` pixels per row), so that consecutive draws are image neighbours."""
    y, x = np.divmod(np.asarray(pixel, np.int64), max(int(width), 1))
    code = np.zeros(len(pixel), np.int64)
    for b in range(16):
        code |= ((x >> b) & 1) << (2 * b) | ((y >> b) & 1) << (2 * b + 1)
    return np.lexsort((pixel, code))


@dataclass
class HeldOut:
    """Held-out gather points of one solve and their exact radiance.

    index: (k,) int64 distinct gather point indices; pixel: (k,) their window pixels; count: (k,)
    int64 times each was drawn of ``draws``; q: (k,) float64 the probability of drawing it in one
    draw; exact: (k, 3) float64 their exact radiance [W/(m²·sr)], from a subsample of the lights
    (``subsampled_radiance``); noise: (k, 3) float64 half the difference of its two halves (its
    variance's estimate, squared; None or 0 where exact); rays: shadow rays that cost; full_rays:
    those brute force of the points would cast (their non-zero unshadowed elements); per_point:
    (k,) int64 the rays each point was allotted (``allot``); lit: (k,) int64 its lights with a
    non-zero element (a point with per_point ≥ lit is exact);
    estimate: the solver's own estimate of its pass image's relative error when it has a better one
    than these pixels alone give (AUTO's, which also counts its refinements' disagreement over the
    whole image), which the render then reports for a single pass."""
    index: np.ndarray
    pixel: np.ndarray
    count: np.ndarray
    q: np.ndarray
    draws: int
    exact: np.ndarray
    rays: int = 0
    estimate: float | None = None
    noise: np.ndarray | None = None
    full_rays: int = 0
    per_point: np.ndarray | None = None
    lit: np.ndarray | None = None

    @property
    def weight(self) -> np.ndarray:
        """(k,) float64 Horvitz–Thompson weights count / (draws · q)."""
        return self.count / (self.draws * self.q)



def draw(gp, radiance: np.ndarray, width: int, rng: np.random.Generator, draws: int = HELD_OUT, lights=None):
    """Draw held-out gather points: (index (k,) int64 sorted, count (k,) int64, q (k,) float64, draws)
    (``picks``, counted)."""
    pick, q, n = picks(gp, radiance, width, rng, draws, lights)
    index, count = np.unique(pick, return_counts=True)
    return index.astype(np.int64), count.astype(np.int64), q[index], n


_NEIGHBOURS = np.stack(np.meshgrid([-1, 0, 1], [-1, 0, 1], [-1, 0, 1], indexing="ij"), -1).reshape(-1, 3)


def _near_cells(x, lp, lo, hi, h):
    """The lights' grid of cell size ``h`` over their box [lo, hi] and the cells around each point
    x (m, 3): (order (n,) the lights sorted by cell, start (c,), count (c,) of each occupied cell
    in that order, [(points (k,), their occupied cell (k,))] for each of the 27 neighbour offsets),
    or None when the grid's cells would not fit in int64 keys."""
    dims = np.floor((hi - lo) / h).astype(np.int64) + 1
    if float(np.prod(dims.astype(np.float64))) > 2.0 ** 62:
        return None
    cell = np.floor((lp - lo) / h).astype(np.int64)
    key = (cell[:, 0] * dims[1] + cell[:, 1]) * dims[2] + cell[:, 2]
    order = np.argsort(key, kind="stable")
    ukey, start, count = np.unique(key[order], return_index=True, return_counts=True)
    gc = np.floor((x - lo) / h)
    gc = np.clip(np.nan_to_num(gc, nan=-2.0), -2, dims + 1).astype(np.int64)
    found = []
    for off in _NEIGHBOURS:
        c = gc + off
        inside = np.all((c >= 0) & (c < dims), axis=1)
        k = (c[:, 0] * dims[1] + c[:, 1]) * dims[2] + c[:, 2]
        at = np.minimum(np.searchsorted(ukey, k), len(ukey) - 1)
        hit = inside & (ukey[at] == k)
        found.append((np.flatnonzero(hit), at[hit]))
    return order, start, count, found


def near_light(gp, lights) -> np.ndarray:
    """(m,) float64 for each gather point the largest unshadowed term lum(I_j) cos θ_i cos θ_j /
    max(d², d2_min, r²) of the positional lights in the 27 cells around it of a grid over the
    lights (cell size: about NEAR_CELL_LIGHTS lights a cell were they spread on a surface, halved
    until the pairs are at most NEAR_PAIRS a point); 0 where none is near. A proxy of where a near
    light puts a hot spot (no BRDF, spot cone or visibility), for ``picks``: O(m · pairs), no
    (points × lights) array."""
    m = len(gp)
    out = np.zeros(m)
    idx = np.flatnonzero(lights.kind != DIRECTIONAL) if len(lights) else np.zeros(0, np.int64)
    if m == 0 or len(idx) == 0:
        return out
    y = np.asarray(lights.intensity[idx], np.float64) @ LUMINANCE
    idx = idx[np.isfinite(y) & (y > 0)]
    if len(idx) == 0:
        return out
    lp = np.asarray(lights.position[idx], np.float64)
    y = np.asarray(lights.intensity[idx], np.float64) @ LUMINANCE
    lo, hi = lp.min(0), lp.max(0)
    extent = float(np.max(hi - lo))
    if not extent > 0:
        return out
    x = np.asarray(gp.position, np.float64)
    h = extent * np.sqrt(NEAR_CELL_LIGHTS / len(idx))
    for _ in range(8):
        grid = _near_cells(x, lp, lo, hi, h)
        if grid is None:
            return out
        order, start, count, found = grid
        pairs = sum(int(count[at].sum()) for _, at in found)
        if pairs <= NEAR_PAIRS * m:
            break
        h /= max(np.sqrt(pairs / (NEAR_PAIRS * m)), 1.5)
    else:
        return out
    normal = np.asarray(gp.normal, np.float64)
    oriented = lights.kind[idx] == ORIENTED
    ln = np.asarray(lights.normal[idx], np.float64)
    two_sided = np.asarray(lights.two_sided[idx], bool)
    floor = np.maximum(np.maximum(lights.d2_min[idx], lights.soft_r2[idx]).astype(np.float64), 1e-30)
    for points, at in found:
        for a in range(0, len(points), NEAR_CHUNK):
            cells = at[a:a + NEAR_CHUNK]
            cnt = count[cells]
            rows = np.repeat(points[a:a + NEAR_CHUNK], cnt)
            ends = np.cumsum(cnt)  # the pairs of these points, each cell's lights in a run
            j = order[np.repeat(start[cells] - ends + cnt, cnt) + np.arange(len(rows))]
            w = lp[j] - x[rows]
            d2 = np.einsum("ij,ij->i", w, w)
            d = np.sqrt(np.maximum(d2, 1e-300))
            cos_i = np.maximum(np.einsum("ij,ij->i", normal[rows], w), 0) / d
            cos_j = -np.einsum("ij,ij->i", ln[j], w) / d
            cos_j = np.where(oriented[j], np.where(two_sided[j], np.abs(cos_j), np.maximum(cos_j, 0)), 1.0)
            u = y[j] * cos_i * cos_j / np.maximum(d2, floor[j])
            np.maximum.at(out, rows, np.where(np.isfinite(u), u, 0.0))
    return out


def picks(gp, radiance: np.ndarray, width: int, rng: np.random.Generator, draws: int = HELD_OUT, lights=None):
    """The held-out draws: (pick (draws,) int64 gather point of each draw in draw order, q (m,)
    float64 the probability of each gather point per draw, draws).

    gp: the pass's gather points (one per pixel at most); radiance: (m, 3) the solver's radiance of
    them; lights: the pass's lights (None: no near-light part). q_i = (1 − RADIANCE_SHARE − NEAR_SHARE)/m +
    RADIANCE_SHARE · L_i²/ΣL² + NEAR_SHARE · N_i²/ΣN² with L the radiance's luminance and N
    ``near_light``; without a near light anywhere its share goes to the radiance's part (½ uniform,
    ½ L²: the draws of before it), without radiance both go to the uniform part; ``draws``
    systematic draws along the Morton curve of the window. With at most ``draws`` gather points,
    every one is taken once (q = 1/m, count 1, draws = m: the estimate is then exact)."""
    m = len(gp)
    if m == 0:
        return np.zeros(0, np.int64), np.zeros(0), 0
    if m <= max(draws, MIN_HELD_OUT):
        return np.arange(m, dtype=np.int64), np.full(m, 1.0 / m), m

    def part(p):
        p = np.where(np.isfinite(p), p, 0.0)
        total = p.sum()
        return (p, total) if total > 0 and np.isfinite(total) else (None, 0.0)

    lum2, lum_total = part(_luminance(np.asarray(radiance, np.float64)) ** 2)
    near2, near_total = part(near_light(gp, lights) ** 2) if lights is not None else (None, 0.0)
    near_share = NEAR_SHARE if near2 is not None else 0.0
    radiance_share = RADIANCE_SHARE + NEAR_SHARE - near_share if lum2 is not None else 0.0
    q = (1.0 - radiance_share - near_share) * np.full(m, 1.0 / m)  # the uniform part: what is left
    if lum2 is not None:
        q = q + radiance_share * lum2 / lum_total
    if near2 is not None:
        q = q + near_share * near2 / near_total
    order = morton_order(gp.pixel, width)
    cdf = np.cumsum(q[order])
    cdf /= cdf[-1]
    u = (rng.random() + np.arange(draws)) / draws
    return order[np.minimum(np.searchsorted(cdf, u, side="right"), m - 1)], q, draws


def light_order(lights) -> np.ndarray:
    """A permutation (n,) int64 of ``lights`` that puts neighbours next to each other: positional
    lights along a 3D Morton curve of their bounding box, then directional ones along a Morton
    curve of their direction. Systematic draws along it are stratified in space, so that the
    visibility of neighbouring lights (alike) is sampled evenly."""
    n = len(lights)
    if n == 0:
        return np.zeros(0, np.int64)
    p = np.asarray(lights.position, np.float64)
    is_dir = lights.kind == DIRECTIONAL
    code = np.zeros(n, np.int64)
    for group in (~is_dir, is_dir):
        if not np.any(group):
            continue
        g = p[group]
        lo, hi = g.min(0), g.max(0)
        q = np.clip(((g - lo) / np.maximum(hi - lo, 1e-30) * 1023).astype(np.int64), 0, 1023)
        c = np.zeros(len(g), np.int64)
        for b in range(10):
            for axis in range(3):
                c |= ((q[:, axis] >> b) & 1) << (3 * b + axis)
        code[group] = c
    return np.lexsort((np.arange(n), code, is_dir))


def unshadowed_luminance(gp, lights, tracer, out: np.ndarray) -> None:
    """The luminance of every matrix element of gather points ``gp`` (b) and ``lights`` (n)
    without visibility, Σ_lobes weight_ij · Y(colour_i ⊗ L_j) [W/(m²·sr)], written into ``out``
    (b, n) float32: ``matrix.geometry_term`` and ``matrix.lobes`` as every solver shades them (the
    same element values), no ray. Blocks of about matrix.BLOCK_ELEMENTS on ``tracer``'s threads."""
    b, n = len(gp), len(lights)
    y = LUMINANCE

    def block(item):
        gs, ls = item
        sub = lights.subset(ls)
        g, seg = matrix.geometry_term(gp.position[gs], gp.normal[gs], sub)
        gi = np.arange(gs.start, gs.stop)
        lum = np.zeros(g.shape, np.float64)
        for weight, colour in matrix.lobes(gp, gi, g, seg):
            lum += weight * ((colour * y) @ sub.intensity.T)
        out[gs, ls] = lum
        return None

    for _ in tracer.map_ordered(block, matrix.block_plan(b, n)):
        pass


def _systematic_row(u: np.ndarray, draws: int, xi: tuple) -> tuple[np.ndarray, np.ndarray]:
    """Two independent systematic halves of ``draws`` draws each over one point's unshadowed
    luminances u (n,) float32 ≥ 0 (some > 0), with probability u_j / Σu, offsets xi (2,) in [0, 1).
    Returns (lights (l,) int64 drawn in either half, ascending; weight (2, l) float64: each half's
    count / (draws · p_j)). One float64 cumulative sum of the row and a search of its 2 · draws
    offsets: O(n + draws log n) per point, no (points × lights) temporary."""
    cdf = np.cumsum(u, dtype=np.float64)
    total = cdf[-1]
    steps = np.arange(draws, dtype=np.float64)
    picks = [np.minimum(np.searchsorted(cdf, (x + steps) / draws * total, side="right"), len(u) - 1) for x in xi]
    col, inverse = np.unique(np.concatenate(picks), return_inverse=True)
    weight = np.stack([np.bincount(inverse[:draws], minlength=len(col)),
                       np.bincount(inverse[draws:], minlength=len(col))]).astype(np.float64)
    weight *= total / (draws * u[col].astype(np.float64))
    return col.astype(np.int64), weight


def _shade_pairs(gp, lights, tracer, delta, parts):
    """One batch of a held-out estimate's (gather point, its sampled lights) parts
    [(i, lights idx (l,), weight (2, l))], in a ``tracer.map_ordered`` thread: each part's
    elements (``matrix.geometry_term``, ``matrix.shadow_rays``, ``matrix.lobes``), every ray of the
    batch in one Embree call, and per part the two halves' weighted sums Σ_j w_hj A_ij V_ij.
    Returns (rays, [(i, (2, 3) float64)])."""
    blocks = []
    for i, idx, w in parts:
        gi = np.array([i])
        sub = lights.subset(idx)
        g, seg = matrix.geometry_term(gp.position[gi], gp.normal[gi], sub)
        blocks.append((gi, sub, w, g, seg, np.flatnonzero(g.reshape(-1) > 0)))
    k = sum(len(e[-1]) for e in blocks)
    origin, direction, tfar = np.empty((k, 3), np.float32), np.empty((k, 3), np.float32), np.empty(k, np.float32)
    at = 0
    for gi, sub, w, g, seg, nz in blocks:
        o, d, t = matrix.shadow_rays(gp.position[gi], gp.offset_normal[gi], seg, nz, delta)
        origin[at:at + len(nz)], direction[at:at + len(nz)], tfar[at:at + len(nz)] = o, d, t
        at += len(nz)
    blocked = tracer.occluded_here(origin, direction, tfar)
    out, at = [], 0
    for gi, sub, w, g, seg, nz in blocks:
        g.reshape(-1)[nz[blocked[at:at + len(nz)]]] = 0.0
        at += len(nz)
        sums = np.zeros((2, 3))
        for weight, colour in matrix.lobes(gp, gi, g, seg):
            row = weight[0].astype(np.float64)
            for h in range(2):
                sums[h] += colour[0] * ((row * w[h]) @ sub.intensity)
        out.append((int(gi[0]), sums))
    return k, out


def subsampled_radiance(gp, lights, tracer, delta: float, rng: np.random.Generator, per_point):
    """Each gather point's exact radiance Σ_j A_ij V_ij estimated from a subsample of the lights, in
    two independent halves (module docstring, 'Light subsampling').

    gp: k gather points; lights: n lights; per_point: the shadow rays each point may cast, an int
    or (k,) ints (≥ 2). A point whose lights with a non-zero unshadowed element number at most its
    per_point is shaded exactly (both halves the same). Otherwise each half draws per_point/2
    lights systematically with probability p_ij ∝ the element's unshadowed luminance u_ij, along
    ``light_order`` (offsets from ``rng``, two per point, drawn here in point order), and weights
    each draw by 1/(draws · p_ij); a light drawn in both halves casts one ray. Returns (exact
    (k, 3) float64, the mean of the halves; noise (k, 3) float64, half their difference, E[noise²]
    the variance of exact per channel; rays cast; full (k,) int64, the rays brute force of each
    point would cast: its non-zero u_ij)."""
    k, n = len(gp), len(lights)
    exact, noise = np.zeros((k, 3)), np.zeros((k, 3))
    if k == 0 or n == 0:
        return exact, noise, 0, np.zeros(k, np.int64)
    order = light_order(lights)
    ordered = lights.subset(order)
    half = np.maximum(1, np.broadcast_to(np.asarray(per_point, np.int64), (k,)) // 2)
    xi = rng.random((k, 2))
    group = max(1, GROUP_ELEMENTS // n)
    parts, full = [], np.zeros(k, np.int64)
    lum = np.empty((min(group, k), n), np.float32)
    for a in range(0, k, group):
        sub = gp.subset(np.arange(a, min(a + group, k)))
        u = lum[:len(sub)]
        unshadowed_luminance(sub, ordered, tracer, u)
        np.nan_to_num(u, copy=False, nan=0.0, posinf=0.0, neginf=0.0)
        np.maximum(u, 0, out=u)
        positive = np.count_nonzero(u, axis=1)
        full[a:a + len(sub)] = positive
        h = half[a:a + len(sub)]
        few = positive <= 2 * h
        for r in np.flatnonzero(few & (positive > 0)):  # ≤ HELD_OUT points: their exact rows
            idx = np.flatnonzero(u[r])
            parts.append((a + r, idx, np.ones((2, len(idx)))))
        for r in np.flatnonzero(~few):  # ≤ HELD_OUT points: their sampled lights, in point order
            col, weight = _systematic_row(u[r], int(h[r]), (xi[a + r, 0], xi[a + r, 1]))
            parts.append((a + r, col, weight))
    parts.sort(key=lambda part: part[0])
    batches, batch, size = [], [], 0
    for part in parts:
        batch.append(part)
        size += len(part[1])
        if size >= BATCH_RAYS:
            batches.append(batch)
            batch, size = [], 0
    if batch:
        batches.append(batch)
    rays = 0
    for cast, sums in tracer.map_ordered(lambda b: _shade_pairs(gp, ordered, tracer, delta, b), batches):
        rays += cast
        for i, s in sums:
            exact[i] = 0.5 * (s[0] + s[1])
            noise[i] = 0.5 * (s[0] - s[1])
    return exact, noise, rays, full


def ray_budget(solver_rays: int | None, share: float = RAY_SHARE) -> int | None:
    """The held-out pixels' shadow rays for a solve of ``solver_rays``: ``share`` of them, at
    least MIN_RAYS (None: no budget, exact rows)."""
    return None if solver_rays is None else int(max(MIN_RAYS, share * max(int(solver_rays), 0)))


def allot(budget: int | None, weight: np.ndarray, radiance: np.ndarray, lights: int) -> np.ndarray:
    """The rays (k,) int64 each held-out point may cast of ``budget`` (None: ``lights`` each, exact
    rows): half shared evenly, half ∝ √weight · luminance of the solver's radiance (k, 3), which
    is about where the subsample's variance, weighted as the estimate weights it (HT ``weight``
    (k,)), is largest; each at least 2 (one per half)."""
    k = len(weight)
    if budget is None or k == 0:
        return np.full(k, max(int(lights), 2), np.int64)
    need = np.sqrt(np.maximum(weight, 0)) * np.abs(_luminance(np.nan_to_num(np.asarray(radiance, np.float64))))
    share = np.full(k, 1.0 / k)
    if need.sum() > 0:
        share = 0.5 * share + 0.5 * need / need.sum()
    return np.maximum(2, np.floor(budget * share)).astype(np.int64)


def exact_radiance(gp, lights, tracer, delta: float, rng: np.random.Generator, per_point,
                   stats=None) -> tuple[np.ndarray, np.ndarray, int, int]:
    """``subsampled_radiance`` of gather points ``gp`` (exact where a point's lights are at most
    its ``per_point``) with its rays counted into ``stats.estimate_rays`` (not ``rays_cast``): a
    copy of ``tracer`` that shares its Embree scene, threads, ray clock and cancellation but counts
    into nothing. Returns (exact (k, 3), noise (k, 3), rays cast, (k,) rays of each exact row)."""
    t = copy.copy(tracer)
    t.stats = None
    exact, noise, rays, full = subsampled_radiance(gp, lights, t, delta, rng, per_point)
    if stats is not None:
        stats.estimate_rays += rays
    return exact, noise, rays, full


def held_out(gp, radiance, width, lights, tracer, delta, rng, stats=None, draws: int = HELD_OUT,
             solver_rays: int | None = None) -> HeldOut:
    """Draw held-out gather points (``picks``) and estimate their exact radiance
    (``exact_radiance``) with ``ray_budget(solver_rays)`` rays shared by ``allot`` (None: exact)."""
    pick, q, n_draws = picks(gp, radiance, width, rng, draws, lights)
    index, count = np.unique(pick, return_counts=True)
    weight = count / (n_draws * q[index])
    per_point = allot(ray_budget(solver_rays), weight, np.asarray(radiance)[index], len(lights))
    exact, noise, rays, full = exact_radiance(gp.subset(index), lights, tracer, delta, rng, per_point, stats)
    return HeldOut(index.astype(np.int64), gp.pixel[index], count.astype(np.int64), q[index], n_draws, exact, rays,
                   noise=noise, full_rays=int(full.sum()), per_point=per_point, lit=full)


def noisy(diff: np.ndarray, weight: np.ndarray, noise: np.ndarray | None) -> bool:
    """Whether the subsample's noise² (``subsampled_radiance``) is more than NOISE_SHARE of the raw
    Σ w ‖ΔI‖² on the held-out pixels: the solver's error is then too small against it to be told
    apart reliably."""
    raw = float(np.sum(weight * np.sum(np.nan_to_num(np.asarray(diff, np.float64)) ** 2, 1)))
    return _noise2(weight, noise) > NOISE_SHARE * raw


def resample(held: HeldOut, gp, lights, tracer, delta, rng, stats=None, cap: int | None = None) -> HeldOut | None:
    """The same held-out points with twice their rays: a fresh subsample of 2 · per_point each,
    combined with the one they have as X = (s X_old + 2s X_new)/(3s) (independent; its noise
    ν = (ν_old + 2 ν_new)/3 keeps E[ν²] = Var X), or None when the new rays would take the points
    past ``cap`` rays in all or they are exact already."""
    if (held.per_point is None or held.lit is None or np.all(held.per_point >= held.lit)
            or (cap is not None and 3 * held.rays > cap)):
        return None
    extra = 2 * held.per_point
    exact, noise, rays, full = exact_radiance(gp.subset(held.index), lights, tracer, delta, rng, extra, stats)
    a = np.where(extra >= held.lit, 0.0, held.per_point / (held.per_point + extra))[:, None]  # exact rows alone
    return dataclasses.replace(held, exact=a * held.exact + (1 - a) * exact, noise=a * held.noise + (1 - a) * noise,
                               rays=held.rays + rays, per_point=held.per_point + extra)


def _noise2(weight, noise) -> float:
    return 0.0 if noise is None else float(np.sum(weight * np.sum(np.asarray(noise, np.float64) ** 2, 1)))


def reference_norm2(image_rgb: np.ndarray, pixel: np.ndarray, diff: np.ndarray, weight: np.ndarray,
                    noise: np.ndarray | None = None) -> float:
    """‖I_ref‖² estimated from the image (P, 3) and the held-out differences (``relative_error``'s
    denominator), floored at a quarter of ‖I‖²."""
    img = np.asarray(image_rgb, np.float64).reshape(-1, 3)
    diff = np.nan_to_num(np.asarray(diff, np.float64))
    own = float(np.sum(img * img))
    ref2 = own + float(np.sum(weight * np.sum(2 * img[pixel] * diff + diff * diff, 1))) - _noise2(weight, noise)
    return max(ref2, 0.25 * own)


def error2(diff: np.ndarray, weight: np.ndarray, noise: np.ndarray | None = None) -> float:
    """‖I − I_ref‖² estimated from the held-out differences diff (k, 3) (reference − image, the
    reference subsampled) and their weights (k,): Σ w (‖ΔI‖² − ‖noise‖²), the subsample's own
    variance (noise (k, 3), ``subsampled_radiance``) taken out, but never below NOISE_FLOOR of the
    raw Σ w ‖ΔI‖² (where the noise swamps the error, ``noisy``, a small overestimate beats 0)."""
    diff = np.nan_to_num(np.asarray(diff, np.float64))
    raw = float(np.sum(weight * np.sum(diff * diff, 1)))
    return max(raw - _noise2(weight, noise), NOISE_FLOOR * raw, 0.0)


def relative_error(image_rgb: np.ndarray, pixel: np.ndarray, diff: np.ndarray, weight: np.ndarray,
                   noise: np.ndarray | None = None) -> float:
    """The estimated relative L2 error of an image.

    image_rgb: (P, 3) the image's linear RGB over the window's pixels (film included); pixel: (k,)
    the held-out pixels; diff: (k, 3) float64 ΔI = reference − image there; weight: (k,) their
    Horvitz–Thompson weights; noise: (k, 3) the subsampled reference's half-difference
    (``subsampled_radiance``; None: exact). Returns ‖ΔI‖/‖I_ref‖ estimated (module docstring),
    ≥ 0 and finite."""
    err2 = error2(diff, weight, noise)
    ref2 = reference_norm2(image_rgb, pixel, diff, weight, noise)
    if err2 <= 0:
        return 0.0
    if not ref2 > 0:
        return float("inf")
    return float(np.sqrt(err2 / ref2))


class ErrorEstimate:
    """The estimate over a render's passes (module docstring).

    After each pass, ``add_pass`` with its gather points and the solver's radiance: the first pass
    with a solver draws the pixels, every pass estimates its gather points' exact radiance at them
    (``exact_radiance``, with ``ray_budget`` of the rays the pass's solver cast, counted from
    ``stats.rays_cast``, and more while ``noisy``) or takes a solver's own ``HeldOut`` of the same pixels (AUTO's), and
    accumulates ΔI and the subsample's noise. ``value(image)`` then gives the estimate for the
    finished image."""

    def __init__(self, width: int, rng: np.random.Generator, draws: int = HELD_OUT):
        self.width, self.rng, self.draws = width, rng, draws
        self.pixel = None     # (k,) held-out window pixels
        self.weight = None    # (k,) Horvitz–Thompson weights
        self.diff = None      # (k, 3) Σ_passes w (exact − solver)
        self.noise = None     # (k, 3) Σ_passes w · noise (independent passes: its square sums their variances)
        self.exact = True     # only exact passes so far
        self.given = None     # a single pass's solver's own estimate (HeldOut.estimate)
        self.passes = 0       # passes with a solver
        self.rays_seen = 0    # stats.rays_cast at the last pass: the next pass's solver rays are the rest

    def _solver_rays(self, stats) -> int | None:
        if stats is None:
            return None
        rays, self.rays_seen = stats.rays_cast - self.rays_seen, stats.rays_cast
        return rays

    def add_pass(self, gp, radiance, lights, tracer, delta, stats=None, exact: bool = False,
                 own: HeldOut | None = None) -> None:
        """Account one pass: gp its gather points, radiance (m, 3) what the solver gave them; exact:
        the solver was brute force (nothing to add); own: the solver's held-out of this pass."""
        solver_rays = self._solver_rays(stats)
        if exact or not len(gp):
            return
        self.exact = False
        self.passes += 1
        self.given = own.estimate if own is not None and self.passes == 1 else None
        if self.pixel is None:
            if own is not None:
                sel = own
            else:
                sel = held_out(gp, radiance, self.width, lights, tracer, delta, self.rng, stats, self.draws,
                               solver_rays)
                sel = self._until_quiet(sel, gp, radiance, lights, tracer, delta, stats, solver_rays)
            self.pixel, self.weight = sel.pixel, sel.weight
            self.diff, self.noise = np.zeros((len(sel.pixel), 3)), np.zeros((len(sel.pixel), 3))
            self._accumulate(sel.index, np.arange(len(sel.index)), sel.exact, sel.noise, gp, radiance)
            return
        order = np.argsort(gp.pixel, kind="stable")
        at = np.searchsorted(gp.pixel, self.pixel, sorter=order)
        at = np.minimum(at, len(order) - 1)
        found = gp.pixel[order[at]] == self.pixel
        index, slot = order[at[found]], np.flatnonzero(found)
        if own is not None and np.array_equal(own.index, np.sort(index)):  # own.index is sorted
            where = np.searchsorted(own.index, index)
            exact_r, noise_r = own.exact[where], None if own.noise is None else own.noise[where]
        else:
            weight = self.weight[slot]
            per_point = allot(ray_budget(solver_rays), weight, np.asarray(radiance)[index], len(lights))
            exact_r, noise_r, rays, full = exact_radiance(gp.subset(index), lights, tracer, delta, self.rng, per_point,
                                                          stats)
            # this pass's rows as a HeldOut of the same HT weights (count 1, one draw, q = 1/weight)
            rows = HeldOut(index, self.pixel[slot], np.ones(len(index), np.int64), 1.0 / weight, 1, exact_r, rays,
                           noise=noise_r, full_rays=int(full.sum()), per_point=per_point, lit=full)
            rows = self._until_quiet(rows, gp, radiance, lights, tracer, delta, stats, solver_rays)
            exact_r, noise_r = rows.exact, rows.noise
        self._accumulate(index, slot, exact_r, noise_r, gp, radiance)

    def _until_quiet(self, sel: HeldOut, gp, radiance, lights, tracer, delta, stats, solver_rays) -> HeldOut:
        """``sel`` resampled with 3× the rays (``resample``) while its noise swamps the pass's
        difference (``noisy``) and its rays stay within MAX_RAY_SHARE of the solver's."""
        cap = ray_budget(solver_rays, MAX_RAY_SHARE)
        while noisy(sel.exact - np.asarray(radiance)[sel.index], sel.weight, sel.noise):
            more = resample(sel, gp, lights, tracer, delta, self.rng, stats, cap)
            if more is None:
                break
            sel = more
        return sel

    def _accumulate(self, index, slot, exact_r, noise_r, gp, radiance):
        self.diff[slot] += (np.asarray(exact_r, np.float64) - np.asarray(radiance, np.float64)[index]) * gp.weight
        if noise_r is not None:
            self.noise[slot] += np.asarray(noise_r, np.float64) * gp.weight

    def value(self, image_rgb: np.ndarray, scale=1.0) -> float | None:
        """The estimated relative error of the finished image (P, 3) or (h, w, ≥3), whose passes
        were brightened by ``scale`` (a render stopped before its last pass), a number or (P,) per
        window pixel (adaptive pixel samples: N / the samples each pixel received); 0 when every
        pass was exact; None when no pass was solved at all (no lights or no lit surface)."""
        if self.pixel is None:
            return 0.0 if self.exact else None
        if np.ndim(scale):
            if self.given is not None and np.all(np.asarray(scale) == 1.0):
                return float(self.given)
            scale = np.asarray(scale, np.float64)[self.pixel][:, None]
        elif self.given is not None and scale == 1.0:
            return float(self.given)
        img = np.asarray(image_rgb)[..., :3].reshape(-1, 3)
        return relative_error(img, self.pixel, self.diff * scale, self.weight, self.noise * scale)
