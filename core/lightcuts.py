"""Stochastic lightcuts per slice of gather points (issue 12: local lights; docs/architecture.md §5).

Lightcuts (Walter et al. 2005) with Yuksel's stochastic representatives (2019), per slice of a few
similar gather points instead of per pixel, built on the tree of ``core.light_tree``:

1. **Tree and slices.** A balanced tree over the lights, and slices of at most ``SLICE_POINTS``
   gather points (``GLOSSY_SLICE_POINTS`` where a slice holds a sharp glossy receiver) at most
   ``light_tree.SLICE_EXTENT`` of the scene wide (a kd-tree over position and normal), each with
   a bound on its receivers.
2. **Pilot.** Per slice a cut of ``PILOT_SIZE`` nodes, refined by bound alone (the largest first),
   and one representative per node (below) shade the slice's points: Î_i, an unbiased but noisy
   estimate of every gather point's radiance, used only to set the threshold of step 3.
3. **Cuts.** Per slice s the cut is refined, largest bound first, until every node's bound is at
   most t_s = ``cut_error`` · Î_s (Î_s the mean luminance of the pilot over the slice) or the cut
   has ``cut_size`` nodes. A node's bound is an upper bound on each of its lights' unshadowed
   terms at every receiver of the slice, so a light that could give any receiver more than t_s
   ends as a leaf of the cut: shaded with its own shadow ray, exactly, never stood in for by
   another light. Where the pilot saw no light (Î_s = 0), the cut takes the whole budget.
4. **Representatives.** Per slice and cut node, one light j drawn by a descent of the tree, each
   step ∝ the children's importance at the slice (luminance / clamped squared distance,
   ``light_tree.node_importance``), weighted 1/p_j, shades the slice's points (``shade_slices``:
   the elements of ``matrix``, the rays of many slices per Embree call). Given the cut, that is an
   unbiased estimate of the node's sum at every gather point, and the cut depends only on the
   pilot's draws, which are independent of these: **the estimator is unbiased**. Its error is
   noise within clusters whose every light is below the slice's threshold; the lights above it
   are exact, so a light's own hot spot is never an estimate.
5. **Analytic emitters** (``RATIO_FROM_REPRESENTATIVES``). Where the cuts made pure
   (``light_tree.pure_cut``: no node mixes an emitter's samples with other lights) have at most
   ``PURE_GROWTH`` times the nodes, a chunk's slices take the ratio over their representatives:
   per point and emitter U_e N̂_e/D̂_e over e's nodes (``slice_tasks``), no other sample of e
   shaded; elsewhere each task's D_e sums all of e's samples (``matrix.exact_factor``), its glossy
   sums from the same walk.

Cost per gather point: at most ``PILOT_SIZE`` + ``cut_size`` shadow rays (no more than n), plus
about twice as many bound evaluations per slice (``LightcutsResult.bound_evaluations``); the tree
costs O(n log² n) once. The cut size follows the lights that matter at the slice, not n.

Streams: ``rows`` for the pilot's representatives, ``representatives`` for the final ones (no other
draws: the tree and the slices are deterministic).
"""
from __future__ import annotations

import weakref
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from . import brdf, light_tree, matrix
from .lights import DIRECTIONAL, LUMINANCE
from .stats import phase

if TYPE_CHECKING:
    from .solve_context import SolveContext

SLICE_POINTS = 64  # gather points per slice (at most): one cut per slice
GLOSSY_SLICE_POINTS = 16  # at most, in slices that hold a sharp glossy receiver (its lobe's bound narrows with
SHARP_ALPHA = 0.15  # the slice): a GGX lobe (base or coat) of α below this (roughness 0.39; Principled's is 0.5)
PILOT_SIZE = 32  # nodes of the pilot cut per slice: shadow rays per gather point spent on the threshold
IMPORTANCE = True  # representatives drawn ∝ light_tree.node_importance (False: ∝ luminance alone)
CHUNK_ENTRIES = 1 << 19  # (slice, node) entries of the cuts handled at once (memory bound)
CUT_CHUNKS = 8  # at least this many chunks of slices (of CUT_CHUNK_SLICES or more): the next one's cut
CUT_CHUNK_SLICES = 64  # and draws overlap this one's shading
RATIO_FROM_REPRESENTATIVES = True  # analytic emitters' D_e from the cut's representatives (False: all samples)
PURE_GROWTH = 3.0  # where pure cuts (each emitter's samples in nodes of their own) have at most this many times
# the nodes, a chunk of slices takes the ratio over its representatives (else exact D_e)
BATCH_ELEMENTS = 1 << 17  # (gather point, representative) elements per Embree call: ≥ 2¹⁶ rays mostly


@dataclass
class LightcutsResult:
    """radiance: (m, 3) float64 [W/(m²·sr)]; slices: (m,) int64 slice of each gather point;
    cut_size: (S,) int64 nodes of each slice's final cut; pilot: (m, 3) float64, the pilot's
    radiance (the thresholds' estimate); threshold: (S,) float64 t_s [W/(m²·sr)] in luminance;
    bound_evaluations: node bounds computed (pilot and final cuts); warnings: none so far."""
    radiance: np.ndarray
    slices: np.ndarray
    cut_size: np.ndarray
    pilot: np.ndarray
    threshold: np.ndarray
    bound_evaluations: int
    warnings: list = field(default_factory=list)


def _plan_batches(tasks) -> list:
    """The tasks' (gather (b,), LightSet) parts grouped into batches of at least BATCH_ELEMENTS
    elements (the last may be smaller), in task order; a task of more than matrix.BLOCK_ELEMENTS
    elements is split by lights, unless it holds representatives (``LightSet.ratio``).
    Returns [(task index of the batch's last part, [(gi, lights)])]."""
    batches, parts, size = [], [], 0
    for k, (gi, lights) in enumerate(tasks):
        if not len(gi) or not len(lights):
            continue
        # a task of representatives (LightSet.ratio) estimates each emitter's D_e from all of them
        step = max(1, matrix.BLOCK_ELEMENTS // len(gi)) if lights.ratio is None else len(lights)
        for a in range(0, len(lights), step):
            parts.append((gi, lights if step >= len(lights) else lights.subset(slice(a, a + step))))
            size += len(gi) * min(step, len(lights) - a)
            if size >= BATCH_ELEMENTS:
                batches.append((k, parts))
                parts, size = [], 0
    if parts:
        batches.append((len(tasks) - 1, parts))
    return batches


def _shade_batch(gp, tracer, delta: float, parts):
    """One batch of parts [(gi (b,), LightSet)], in whichever thread ``tracer.map_ordered`` runs it:
    each part's G (``matrix.geometry_term``) and shadow rays (``matrix.shadow_rays``, for the
    elements with G > 0), all of the batch's rays in one Embree call, then each part's BRDF sums
    lobe by lobe as ``matrix.shade_sum_tasks`` computes them. Returns (rays cast, elements skipped,
    [(gi, [(b, 3) float64 per lobe])])."""
    blocks = []
    for gi, lights in parts:
        g, seg = matrix.geometry_term(gp.position[gi], gp.normal[gi], lights,
                                      glossy=matrix.block_glossy(gp, gi, lights))
        blocks.append((gi, lights, g, seg, np.flatnonzero(g.reshape(-1) > 0)))
    k = sum(len(idx) for *_, idx in blocks)
    origin, direction, tfar = np.empty((k, 3), np.float32), np.empty((k, 3), np.float32), np.empty(k, np.float32)
    at = 0
    for gi, lights, g, seg, idx in blocks:  # shadow_rays' arrays are this thread's scratch: copied out at once
        o, d, t = matrix.shadow_rays(gp.position[gi], gp.offset_normal[gi], seg, idx, delta)
        origin[at:at + len(idx)], direction[at:at + len(idx)], tfar[at:at + len(idx)] = o, d, t
        at += len(idx)
    blocked = tracer.occluded_here(origin, direction, tfar)
    out, at, skipped = [], 0, 0
    for gi, lights, g, seg, idx in blocks:
        g.reshape(-1)[idx[blocked[at:at + len(idx)]]] = 0.0
        at += len(idx)
        skipped += g.size - len(idx)
        out.append((gi, [colour * (weight.astype(np.float64) @ lights.intensity)
                         for weight, colour in matrix.lobes(gp, gi, g, seg)]))
    return k, skipped, out


def shade_slices(gp, tasks, tracer, delta: float, stats=None, progress=None) -> np.ndarray:
    """Σ_j A_ij per gather point over each task's lights: (m, 3) float64 radiance [W/(m²·sr)], the
    same sums as ``matrix.shade_sum_tasks`` (each element through ``matrix.geometry_term``, its
    shadow ray as ``matrix.shadow_rays`` builds it, ``matrix.lobes``; bit-identical), for many
    small tasks (a slice × its cut). tasks: [(gather (b,) int64 without repeats, LightSet)]; the
    elements of consecutive tasks go to Embree together, in batches of at least BATCH_ELEMENTS
    (``_plan_batches``).

    Each batch — geometry, rays, one Embree call, BRDF sums (``_shade_batch``) — is one unit of
    ``tracer.map_ordered``: the batches run on the ray threads and on this one, and their sums are
    added into the radiance here in batch order, so the image does not depend on the thread count.
    progress(fraction) after each batch."""
    total = np.zeros((len(gp), 3))
    batches = _plan_batches(tasks)
    n_tasks = max(len(tasks), 1)
    results = tracer.map_ordered(lambda parts: _shade_batch(gp, tracer, delta, parts), [p for _, p in batches])
    for (k, _), (cast, skipped, sums) in zip(batches, results):
        if tracer.stats is not None:
            tracer.stats.rays_cast += cast
        if stats is not None:
            stats.rays_skipped += skipped
        for gi, terms in sums:
            for term in terms:
                total[gi] += term
        if progress is not None:
            progress((k + 1) / n_tasks)
    if progress is not None:
        progress(1.0)
    return total


def column_locality(rho: np.ndarray, chunk: int = 4096) -> float:
    """How far the lights reach, measured on MRCS's reduced matrix: L ∈ (0, 1], the lights' mean
    effective reach weighted by their energy on the sampled rows.

    rho: (n, 3r) float32 reduced columns, ρ[j, 3i:3i+3] = A_ij in RGB (``matrix.reduced_matrix``),
    read ``chunk`` lights at a time, sums in float64. With a_ij = Σ_rgb A_ij, a light's energy is
    e_j = Σ_i a_ij and its reach the participation ratio of its column, (Σ_i a_ij)² / (r Σ_i a_ij²):
    1 for a light that gives every row the same, k/r for one that gives k rows the same and the
    others nothing, small for one that matters to a few rows however many it faintly reaches.
    L = Σ_j e_j · reach_j / Σ_j e_j. Near 1 for a sky or a sun (a low-rank matrix, MRCS's case),
    small where most of the light comes from lights each of which matters to a few pixels
    (between blocks, in niches, under balconies: this solver's case; docs/benchmarks.md gives the
    measured rule). 1.0 when the rows see no light (no evidence of locality)."""
    n, width = rho.shape
    r = width // 3
    if n == 0 or r == 0:
        return 1.0
    weighted, total = 0.0, 0.0
    for a in range(0, n, chunk):
        col = rho[a:a + chunk].reshape(-1, r, 3).sum(axis=2, dtype=np.float64)  # (l, r) a_ij
        energy = col.sum(axis=1)
        square = np.einsum("ij,ij->i", col, col)
        seen = square > 0
        e = energy[seen]
        weighted += float(np.sum(e * (e * e / (r * square[seen]))))  # e_j · reach_j
        total += float(energy.sum())
    return min(weighted / total, 1.0) if total > 0 else 1.0


def directional_share(rho: np.ndarray, lights, chunk: int = 4096) -> float:
    """The share ∈ [0, 1] of the sampled rows' energy (Σ of every element of ``rho`` (n, 3r), the
    reduced matrix over ``lights``, n lights) that comes from directional lights (sky directions,
    sun samples); 0.0 when the rows see no light. With ``column_locality``, the measured rule of
    docs/benchmarks.md: near 1 (a sky and a sun, direct light) MRCS's low-rank clustering does best."""
    directional = lights.kind == DIRECTIONAL
    part, total = 0.0, 0.0
    for a in range(0, len(rho), chunk):
        energy = rho[a:a + chunk].sum(axis=1, dtype=np.float64)
        part += float(energy[directional[a:a + chunk]].sum())
        total += float(energy.sum())
    return part / total if total > 0 else 0.0


_TREE: list = [None, None, None]  # (weak reference to a LightSet, its fingerprint, its tree)


def _fingerprint(lights) -> tuple:
    return (len(lights), float(np.sum(lights.intensity)), float(np.sum(lights.position, dtype=np.float64)),
            float(np.sum(lights.d2_min, dtype=np.float64)), int(np.sum(lights.kind, dtype=np.int64)))


def light_tree_of(lights, check=None) -> light_tree.LightTree:
    """``light_tree.build(lights)``, reused while the same LightSet object comes back with the same
    sums of its arrays (every pass of a render solves over the same light set; the build is
    deterministic, so reuse changes nothing but time)."""
    ref, key, tree = _TREE
    if ref is not None and ref() is lights and key == _fingerprint(lights):
        return tree
    tree = light_tree.build(lights, check)
    _TREE[:] = [weakref.ref(lights), _fingerprint(lights), tree]
    return tree


def slice_points(gp):
    """The slices' size limit: SLICE_POINTS, or where some receiver has a sharp GGX lobe (base or
    coat of α < SHARP_ALPHA), per gather point (m,) int64 with GLOSSY_SLICE_POINTS for those: a
    lobe's bound (``light_tree.glossy_bound``) is over the cones of light and view directions of the
    slice's box, so a smaller slice bounds a narrow highlight more tightly."""
    if not gp.glossy:
        return SLICE_POINTS
    has_base, coat_alpha = brdf.lobe_rows(gp.f0)
    sharp = (has_base & (gp.alpha < SHARP_ALPHA)) | ((coat_alpha > 0) & (coat_alpha < SHARP_ALPHA))
    if not np.any(sharp):
        return SLICE_POINTS
    return np.where(sharp, GLOSSY_SLICE_POINTS, SLICE_POINTS).astype(np.int64)


def _members(labels: np.ndarray, S: int):
    """(order (m,) gather points sorted by slice, first (S + 1,) offsets into it)."""
    order = np.argsort(labels, kind="stable")
    return order, np.r_[0, np.cumsum(np.bincount(labels, minlength=S))]


def slice_tasks(lights, cut, light, weight, points, ratio: bool = False) -> list:
    """The shading tasks of a chunk's cuts, one per slice: [(gather points (b,) int64, LightSet)], for
    the cut of S slices (``light_tree.Cut``, entries sorted by slice), the representatives light
    (k,) int64 of its entries with weights (k,) float64 (``light_tree.draw_representatives``) and
    points, the S slices' gather points.

    ratio: the cut is pure (``light_tree.pure_cut``: each analytic emitter's samples in nodes of
    their own), and the tasks take the ratio over the representatives: a node's representative
    r, weighted 1/p, estimates the node's sum, so over e's nodes N̂_e = Σ_r w_r G V ℓ_r and
    D̂_e = Σ_r w_r G ℓ_r estimate e's shadowed and unshadowed sums at the slice, and its points
    get U_e N̂_e/D̂_e (``LightSet.ratio`` = 1, ``matrix._scale_exact``): exact where a point sees
    all or none of e's representatives, and no other sample of e is shaded. Else each task's
    D_e sums all of e's samples (``matrix.exact_factor``)."""
    bounds = np.r_[0, np.cumsum(cut.size)]
    reps = lights.scaled(light, weight)
    if ratio and lights.emitters is not None and np.any(reps.emitter >= 0):
        reps.ratio = np.ones(len(lights.emitters))
    return [(points[k], reps.subset(slice(bounds[k], bounds[k + 1]))) for k in range(len(points))]


def _cut_pass(ctx: SolveContext, tree, sb, order, first, threshold, max_size: int, rng, progress, start, end,
              message: str, preview=None, mixed=None):
    """Cut every slice at ``threshold`` (S,) with at most max_size nodes, draw one representative
    per node from ``rng`` and shade each slice's gather points with its representatives
    (``slice_tasks``). mixed: None, or (N,) bool the tree's nodes that mix an analytic emitter's
    samples with other lights: a chunk's cuts are made pure (``light_tree.pure_cut``) and its
    slices take the ratio over their representatives, where that at most multiplies the chunk's
    nodes by PURE_GROWTH; else its D_e are exact (emitters interleaved in the tree, as a sky's
    parts, would make the cut nearly every light).
    Returns (radiance (m, 3) float64, cut sizes (S,), bound evaluations).

    The slices go in chunks (at most CHUNK_ENTRIES entries, and CUT_CHUNKS chunks where there are
    enough slices): the next chunk's cut and draws run on the tracer's pool while this chunk is
    shaded. A slice's cut does not depend on the others of its chunk, the draws are taken from
    ``rng`` chunk after chunk (one chunk's job starts when the previous one has returned), and
    every gather point is in one slice, so the image does not depend on the chunks or threads."""
    S = len(sb)
    total = np.zeros((len(ctx.gp), 3))
    sizes = np.zeros(S, np.int64)
    evaluations = 0
    step = max(1, min(CHUNK_ENTRIES // max(max_size, 1), max(CUT_CHUNK_SLICES, -(-S // CUT_CHUNKS))))
    starts = list(range(0, S, step))

    def cut_and_draw(a):
        b = min(a + step, S)
        part = sb.subset(slice(a, b))
        cut = light_tree.select_cut(tree, part, threshold[a:b], max_size, ctx.tracer.check_cancel)
        pure = None if mixed is None else light_tree.pure_cut(tree, cut, mixed)
        ratio = pure is not None and pure.size.sum() <= PURE_GROWTH * cut.size.sum()
        cut = pure if ratio else cut
        light, weight = (light_tree.draw_representatives(tree, cut.node, rng, part, cut.slice_)
                         if IMPORTANCE else light_tree.draw_representatives(tree, cut.node, rng))
        return cut, light, weight, ratio

    pending = ctx.tracer.pool.submit(cut_and_draw, starts[0]) if starts else None
    for i, a in enumerate(starts):
        b = min(a + step, S)
        cut, light, weight, ratio = pending.result()
        pending = ctx.tracer.pool.submit(cut_and_draw, starts[i + 1]) if i + 1 < len(starts) else None
        evaluations += cut.evaluations
        sizes[a:b] = cut.size
        tasks = slice_tasks(ctx.lights, cut, light, weight,
                            [order[first[a + k]:first[a + k + 1]] for k in range(b - a)], ratio)
        sub = None
        if progress is not None:
            lo, hi = start + (end - start) * a / S, start + (end - start) * b / S
            sub = lambda f, lo=lo, hi=hi: progress(lo + (hi - lo) * f, message)
        total += shade_slices(ctx.gp, tasks, ctx.tracer, ctx.delta, ctx.stats, sub)
        if preview is not None:
            preview(total)
    return total, sizes, evaluations


def solve(ctx: SolveContext) -> LightcutsResult:
    """Stochastic-lightcut radiance for every gather point, with ``ctx.settings.cut_size`` nodes per
    cut at most and the relative bound ``ctx.settings.cut_error`` (module docstring). With
    cut_size ≥ the number of lights every cut is every light: brute force, exact.
    Streams: rows (the pilot's representatives), representatives. progress(fraction, message);
    preview(partial (m, 3)) about once a second during the final pass."""
    gp, lights, stats, progress = ctx.gp, ctx.lights, ctx.stats, ctx.progress
    cfg = ctx.settings
    m, n = len(gp), len(lights)
    max_size = int(cfg.cut_size)
    if max_size >= n or m == 0 or n == 0:  # every light in every cut: brute force, exact
        with phase(stats, "columns"):
            radiance = matrix.shade_sum(gp, lights, ctx.tracer, ctx.delta, stats,
                                        None if progress is None else (lambda f: progress(f, "Lights")),
                                        ctx.preview)
        if stats is not None:
            stats.rows, stats.clusters = 0, n
        return LightcutsResult(radiance, np.zeros(m, np.int64), np.full(1 if m else 0, n, np.int64),
                               np.zeros((m, 3)), np.zeros(1 if m else 0), 0)
    if progress is not None:
        progress(0.0, "Light tree")
    with phase(stats, "tree"):
        tree = light_tree_of(lights, ctx.tracer.check_cancel)
        labels = light_tree.make_slices(gp.position, gp.normal, ctx.scale, slice_points(gp))
        S = int(labels.max()) + 1
        sb = light_tree.slice_bounds(gp, labels)
        order, first = _members(labels, S)
        mixed = None
        if RATIO_FROM_REPRESENTATIVES and lights.emitters is not None and np.any(lights.emitter >= 0):
            lo, hi = light_tree.node_emitters(tree, lights.emitter)
            mixed = lo != hi
    if stats is not None:
        stats.rows = S
    pilot_size = min(PILOT_SIZE, max_size)
    with phase(stats, "pilot"):
        pilot, _, e_pilot = _cut_pass(ctx, tree, sb, order, first, np.zeros(S), pilot_size, ctx.streams.rows,
                                      progress, 0.02, 0.15, "Pilot",
                                      mixed=mixed)
    lum = np.maximum(pilot @ LUMINANCE, 0.0)
    threshold = float(cfg.cut_error) * np.add.reduceat(lum[order], first[:-1]) / np.maximum(np.diff(first), 1)
    show = matrix.Throttle(ctx.preview)
    with phase(stats, "columns"):
        radiance, sizes, e_cut = _cut_pass(ctx, tree, sb, order, first, threshold, max_size,
                                           ctx.streams.representatives, progress, 0.15, 1.0, "Lightcuts", show,
                                           mixed)
    if stats is not None:
        stats.clusters = int(round(float(np.mean(sizes))))
        stats.bound_evaluations += e_pilot + e_cut
    if progress is not None:
        progress(1.0, "Lightcuts")
    return LightcutsResult(radiance, labels, sizes, pilot, threshold, e_pilot + e_cut)
