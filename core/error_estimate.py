"""A render's estimate of its own error (docs/architecture.md §13).

The error a render reports is its relative L2 error against the converged answer of its own light
set, the brute-force image I_ref of the same gather points and lights:

    e = ‖I − I_ref‖ / ‖I_ref‖   (linear RGB over the window's pixels, the film included).

It is estimated from **held-out pixels**: about ``HELD_OUT`` pixels whose gather points are shaded
exactly by brute force (one shadow ray per light each, h · n rays per pass), compared with what the
solver computed for them. The pixels are drawn once per render, after the first solved pass, and
kept for every later pass, so that the difference ΔI_p = Σ_passes w (exact − solver) at a pixel is
the final image's difference there: independent passes average their noise and a bias does not
average, both exactly as in the image.

Local lights make the error heavy-tailed (hot spots a few pixels wide), which few uniform pixels
miss. The pixels are therefore drawn with probability q_p, a defensive mixture of uniform over the
lit pixels and ∝ the squared luminance of the solver's own first-pass radiance (hot spots are
bright where a solver over-weights a near light), by systematic sampling along a Morton curve of
the window (stratified in the image). With count_p the times pixel p was drawn in h draws, the
Horvitz–Thompson estimates

    ‖I − I_ref‖² ≈ Σ_p count_p / (h q_p) · ‖ΔI_p‖²,
    ‖I_ref‖²     ≈ ‖I‖² + Σ_p count_p / (h q_p) · (2 ⟨I_p, ΔI_p⟩ + ‖ΔI_p‖²)

are unbiased over the draws (the second corrects the solver's own image toward the reference),
and e is their ratio's square root. Brute force is exact: its estimate is 0 and casts no ray.

The held-out rays are counted apart (``RenderStats.estimate_rays``), not in ``rays_cast``, so a
solver's cost stays what its formula says; the draws come from the ``estimate`` stream.
"""
from __future__ import annotations

import copy
from dataclasses import dataclass

import numpy as np

from . import matrix

HELD_OUT = 256         # held-out pixel draws per render (h)
MIN_HELD_OUT = 64      # and at least this many, with few lit pixels all of them
UNIFORM_SHARE = 0.5    # the uniform part of the defensive mixture q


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
    draw; exact: (k, 3) float64 brute-force radiance [W/(m²·sr)]; rays: shadow rays that cost;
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

    @property
    def weight(self) -> np.ndarray:
        """(k,) float64 Horvitz–Thompson weights count / (draws · q)."""
        return self.count / (self.draws * self.q)



def draw(gp, radiance: np.ndarray, width: int, rng: np.random.Generator, draws: int = HELD_OUT):
    """Draw held-out gather points: (index (k,) int64 sorted, count (k,) int64, q (k,) float64, draws)
    (``picks``, counted)."""
    pick, q, n = picks(gp, radiance, width, rng, draws)
    index, count = np.unique(pick, return_counts=True)
    return index.astype(np.int64), count.astype(np.int64), q[index], n


def picks(gp, radiance: np.ndarray, width: int, rng: np.random.Generator, draws: int = HELD_OUT):
    """The held-out draws: (pick (draws,) int64 gather point of each draw in draw order, q (m,)
    float64 the probability of each gather point per draw, draws).

    gp: the pass's gather points (one per pixel at most); radiance: (m, 3) the solver's radiance of
    them (the importance; zeros give uniform draws); q_i = UNIFORM_SHARE/m + (1 − UNIFORM_SHARE) ·
    L_i²/ΣL² with L the luminance; ``draws`` systematic draws along the Morton curve of the window.
    With at most ``draws`` gather points, every one is taken once (q = 1/m, count 1, draws = m:
    the estimate is then exact)."""
    m = len(gp)
    if m == 0:
        return np.zeros(0, np.int64), np.zeros(0), 0
    if m <= max(draws, MIN_HELD_OUT):
        return np.arange(m, dtype=np.int64), np.full(m, 1.0 / m), m
    lum2 = _luminance(np.asarray(radiance, np.float64)) ** 2
    lum2 = np.where(np.isfinite(lum2), lum2, 0.0)
    total = lum2.sum()
    q = np.full(m, 1.0 / m)
    if total > 0:
        q = UNIFORM_SHARE * q + (1.0 - UNIFORM_SHARE) * lum2 / total
    order = morton_order(gp.pixel, width)
    cdf = np.cumsum(q[order])
    cdf /= cdf[-1]
    u = (rng.random() + np.arange(draws)) / draws
    return order[np.minimum(np.searchsorted(cdf, u, side="right"), m - 1)], q, draws


def exact_radiance(gp, lights, tracer, delta: float, stats=None) -> tuple[np.ndarray, int]:
    """Brute-force radiance (k, 3) float64 of gather points ``gp`` and the shadow rays it cast,
    counted into ``stats.estimate_rays`` (not ``rays_cast``): a copy of ``tracer`` that shares its
    Embree scene, threads, ray clock and cancellation but counts into its own stats."""
    from .stats import RenderStats
    counter = RenderStats()
    t = copy.copy(tracer)
    t.stats = counter
    exact = matrix.shade_sum(gp, lights, t, delta, counter)
    if stats is not None:
        stats.estimate_rays += counter.rays_cast
    return exact, counter.rays_cast


def held_out(gp, radiance, width, lights, tracer, delta, rng, stats=None, draws: int = HELD_OUT) -> HeldOut:
    """Draw held-out gather points (``picks``) and shade them exactly (``exact_radiance``)."""
    pick, q, n_draws = picks(gp, radiance, width, rng, draws)
    index, count = np.unique(pick, return_counts=True)
    exact, rays = exact_radiance(gp.subset(index), lights, tracer, delta, stats)
    return HeldOut(index.astype(np.int64), gp.pixel[index], count.astype(np.int64), q[index], n_draws, exact, rays)


def reference_norm2(image_rgb: np.ndarray, pixel: np.ndarray, diff: np.ndarray, weight: np.ndarray) -> float:
    """‖I_ref‖² estimated from the image (P, 3) and the held-out differences (``relative_error``'s
    denominator), floored at a quarter of ‖I‖²."""
    img = np.asarray(image_rgb, np.float64).reshape(-1, 3)
    diff = np.nan_to_num(np.asarray(diff, np.float64))
    own = float(np.sum(img * img))
    return max(own + float(np.sum(weight * np.sum(2 * img[pixel] * diff + diff * diff, 1))), 0.25 * own)


def relative_error(image_rgb: np.ndarray, pixel: np.ndarray, diff: np.ndarray, weight: np.ndarray) -> float:
    """The estimated relative L2 error of an image.

    image_rgb: (P, 3) the image's linear RGB over the window's pixels (film included); pixel: (k,)
    the held-out pixels; diff: (k, 3) float64 ΔI = reference − image there; weight: (k,) their
    Horvitz–Thompson weights. Returns ‖ΔI‖/‖I_ref‖ estimated (module docstring), ≥ 0 and finite."""
    img = np.asarray(image_rgb, np.float64).reshape(-1, 3)
    diff = np.nan_to_num(np.asarray(diff, np.float64))
    err2 = float(np.sum(weight * np.sum(diff * diff, 1)))
    own = float(np.sum(img * img))
    ref2 = own + float(np.sum(weight * np.sum(2 * img[pixel] * diff + diff * diff, 1)))
    ref2 = max(ref2, 0.25 * own)  # a reference darker than half the image is not what it estimated
    if err2 <= 0:
        return 0.0
    if not ref2 > 0:
        return float("inf") if err2 > 0 else 0.0
    return float(np.sqrt(err2 / ref2))


class ErrorEstimate:
    """The estimate over a render's passes (module docstring).

    After each pass, ``add_pass`` with its gather points and the solver's radiance: the first pass
    with a solver draws the pixels, every pass shades its gather points at them exactly (or takes a
    solver's own ``HeldOut`` of the same pixels, as AUTO's) and accumulates ΔI. ``value(image)``
    then gives the estimate for the finished image."""

    def __init__(self, width: int, rng: np.random.Generator, draws: int = HELD_OUT):
        self.width, self.rng, self.draws = width, rng, draws
        self.pixel = None     # (k,) held-out window pixels
        self.weight = None    # (k,) Horvitz–Thompson weights
        self.diff = None      # (k, 3) Σ_passes w (exact − solver)
        self.exact = True     # only exact passes so far
        self.given = None     # a single pass's solver's own estimate (HeldOut.estimate)
        self.passes = 0       # passes with a solver

    def add_pass(self, gp, radiance, lights, tracer, delta, stats=None, exact: bool = False,
                 own: HeldOut | None = None) -> None:
        """Account one pass: gp its gather points, radiance (m, 3) what the solver gave them; exact:
        the solver was brute force (nothing to add); own: the solver's held-out of this pass."""
        if exact or not len(gp):
            return
        self.exact = False
        self.passes += 1
        self.given = own.estimate if own is not None and self.passes == 1 else None
        if self.pixel is None:
            if own is not None:
                sel = own
            else:
                sel = held_out(gp, radiance, self.width, lights, tracer, delta, self.rng, stats, self.draws)
            self.pixel, self.weight = sel.pixel, sel.weight
            self.diff = np.zeros((len(sel.pixel), 3))
            self._accumulate(sel.index, np.arange(len(sel.index)), sel.exact, gp, radiance)
            return
        order = np.argsort(gp.pixel, kind="stable")
        at = np.searchsorted(gp.pixel, self.pixel, sorter=order)
        at = np.minimum(at, len(order) - 1)
        found = gp.pixel[order[at]] == self.pixel
        index, slot = order[at[found]], np.flatnonzero(found)
        if own is not None and np.array_equal(own.index, np.sort(index)):  # own.index is sorted
            exact_r = own.exact[np.searchsorted(own.index, index)]
        else:
            exact_r, _ = exact_radiance(gp.subset(index), lights, tracer, delta, stats)
        self._accumulate(index, slot, exact_r, gp, radiance)

    def _accumulate(self, index, slot, exact_r, gp, radiance):
        self.diff[slot] += (np.asarray(exact_r, np.float64) - np.asarray(radiance, np.float64)[index]) * gp.weight

    def value(self, image_rgb: np.ndarray, scale: float = 1.0) -> float | None:
        """The estimated relative error of the finished image (P, 3) or (h, w, ≥3), whose passes
        were brightened by ``scale`` (a render stopped before its last pass); 0 when every pass was
        exact; None when no pass was solved at all (no lights or no lit surface)."""
        if self.pixel is None:
            return 0.0 if self.exact else None
        if self.given is not None and scale == 1.0:
            return float(self.given)
        img = np.asarray(image_rgb)[..., :3].reshape(-1, 3)
        return relative_error(img, self.pixel, self.diff * scale, self.weight)
