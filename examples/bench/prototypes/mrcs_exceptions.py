"""Prototype 2 of issue 12: MRCS with per-slice exceptions (core's API only; not a registered solver).

Matrix row-column sampling (``core.mrcs``) for what a global clustering does well, with the lights
that dominate a slice of gather points taken out of it and shaded there exactly:

1. **Slices and threshold** as ``core.lightcuts`` builds them: the light tree, slices of at most
   ``lightcuts.SLICE_POINTS`` gather points, and per slice the pilot (``lightcuts.PILOT_SIZE``
   rays per gather point, stream ``rows``), t_s = ``cut_error`` · Î_s.
2. **Exceptions.** Per slice s a cut of at most ``cut_size`` nodes at threshold t_s
   (``light_tree.select_cut``); its *leaves* whose bound exceeds t_s are the exceptions E_s: every
   light that could give some receiver of s more than t_s unshadowed (within the budget). The cut's
   other nodes are not shaded: those lights are left to the clusters.
3. **Rows and clusters** (MRCS; streams ``rows``, ``clustering``): the sampled rows' reduced
   columns ρ, with the elements of each row's own exceptions scaled by ``RESIDUAL_FLOOR`` (they are
   shaded exactly there, so the clustering follows the residual matrix; the floor keeps every seen
   light in some cluster), ``columns`` clusters and one representative k per cluster drawn ∝ ‖ρ_k‖
   with weight W_C/‖ρ_k‖ (stream ``representatives``). The lights that no row sees (MRCS drops
   them) get clusters of their own, their share of the power of the ``columns``: runs of the light
   tree's leaf order (nearby lights), each with a representative drawn ∝ luminous power.
4. **Shading** per slice: the representatives not in E_s, with their weights, plus the lights of
   E_s with weight 1, each element with its own shadow ray (``lightcuts.shade_slices``). A
   representative in E_s is skipped at s, so given the clustering each cluster's estimate at a
   receiver of s is unbiased for its lights outside E_s and the exceptions add the rest exactly:
   **unbiased** given the rows, and a bright near light is never stood in for by another light.

Cost per gather point: ``PILOT_SIZE`` + ``columns`` + |E_s| shadow rays, plus the rows' r · n.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core import clustering, light_tree, lightcuts, matrix, mrcs
from core.lights import LUMINANCE
from core.stats import phase, sub_progress

UNSEEN = True  # the lights no row sees in clusters of their own, along the light tree's leaf order (False: dropped)
DRAW_FULL = True  # representatives drawn ∝ the full reduced column's norm (False: the residual's)
RESIDUAL_FLOOR = 1e-3  # an exception's element in the rows, scaled (not 0: the light stays clustered)


def unseen_clusters(columns: int, power, unseen) -> int:
    """How many of ``columns`` clusters go to the lights no sampled row sees (unseen (n,) bool):
    their share of the luminous power ``power`` (n,), at least 1 when there are any, and at most
    columns − 1."""
    if not np.any(unseen) or columns < 2:
        return 0
    share = float(power[unseen].sum() / max(power.sum(), 1e-300))
    return int(min(columns - 1, max(1, round(columns * share)), np.count_nonzero(unseen)))


@dataclass
class ExceptionsResult:
    """radiance: (m, 3) float64 [W/(m²·sr)]; exceptions: (S,) int64 |E_s| per slice; columns: the
    representatives drawn; rows: the sampled rows' gather points (r,) int64; warnings: none."""
    radiance: np.ndarray
    exceptions: np.ndarray
    columns: int
    rows: np.ndarray
    warnings: list


def exceptions_of(tree, sb, threshold, max_size: int, check=None):
    """Per slice of ``sb`` its exceptions: (slice (k,) int64 sorted, light (k,) int64) — the leaves
    of the slice's cut at ``threshold`` (S,) whose bound exceeds it, slices taken in chunks of at most
    lightcuts.CHUNK_ENTRIES entries; also the bound evaluations."""
    S = len(sb)
    step = max(1, lightcuts.CHUNK_ENTRIES // max(max_size, 1))
    ss, ll, evaluations = [], [], 0
    for a in range(0, S, step):
        b = min(a + step, S)
        cut = light_tree.select_cut(tree, sb.subset(slice(a, b)), threshold[a:b], max_size, check)
        evaluations += cut.evaluations
        keep = tree.leaf[cut.node] & (cut.bound > threshold[a:b][cut.slice_])
        ss.append(cut.slice_[keep] + a)
        ll.append(tree.light_of(cut.node[keep]))
    s = np.concatenate(ss) if ss else np.zeros(0, np.int64)
    light = np.concatenate(ll) if ll else np.zeros(0, np.int64)
    return s, light, evaluations


def solve(ctx) -> ExceptionsResult:
    """MRCS with per-slice exceptions (module docstring): ``ctx.settings.rows``, ``columns``
    (clusters), ``cut_size`` (nodes of the exceptions' cut at most) and ``cut_error`` (the relative
    threshold). Streams: rows (the pilot, then MRCS's rows), clustering, representatives."""
    gp, lights, tracer, stats, progress = ctx.gp, ctx.lights, ctx.tracer, ctx.stats, ctx.progress
    cfg = ctx.settings
    n = len(lights)
    with phase(stats, "tree"):
        tree = lightcuts.light_tree_of(lights, tracer.check_cancel)
        labels = light_tree.make_slices(gp.position, gp.normal, ctx.scale, lightcuts.SLICE_POINTS)
        S = int(labels.max()) + 1
        sb = light_tree.slice_bounds(gp, labels)
        order, first = lightcuts._members(labels, S)
    with phase(stats, "pilot"):
        pilot, _, e_pilot = lightcuts._cut_pass(ctx, tree, sb, order, first, np.zeros(S),
                                                min(lightcuts.PILOT_SIZE, int(cfg.cut_size)), ctx.streams.rows,
                                                progress, 0.0, 0.1, "Pilot")
    lum = np.maximum(pilot @ LUMINANCE, 0.0)
    threshold = float(cfg.cut_error) * np.add.reduceat(lum[order], first[:-1]) / np.maximum(np.diff(first), 1)
    with phase(stats, "exceptions"):
        ex_s, ex_l, e_cut = exceptions_of(tree, sb, threshold, int(cfg.cut_size), tracer.check_cancel)
        ex_first = np.r_[0, np.cumsum(np.bincount(ex_s, minlength=S))]
        ex_key = ex_s * n + ex_l  # sorted by slice, then light (select_cut's order)
        ex_key.sort()
    rows = mrcs.pick_rows(gp, ctx.window, cfg.rows, ctx.streams.rows)
    with phase(stats, "rows"):
        rho = matrix.reduced_matrix(gp.subset(rows), lights, tracer, ctx.delta, stats,
                                    sub_progress(progress, 0.1, 0.3, "Rows"))
        # each row's own exceptions are shaded exactly there: cluster the residual
        rs = labels[rows]
        count = ex_first[rs + 1] - ex_first[rs]
        at = light_tree._ranges(ex_first[rs], count)
        row_of = np.repeat(np.arange(len(rows)), count)
        full_norms = clustering.column_norms(rho)
        by_light = rho.reshape(n, len(rows), 3)
        by_light[ex_l[at], row_of] *= np.float32(RESIDUAL_FLOOR)
    with phase(stats, "cluster"):
        norms = clustering.column_norms(rho)
        unseen = full_norms <= 0
        power = lights.power_luminance()
        c_unseen = unseen_clusters(int(cfg.columns), power, unseen) if UNSEEN else 0
        clabels, _ = mrcs.global_clustering(rho, norms, int(cfg.columns) - c_unseen, lights, ctx.streams.clustering,
                                            tracer.check_cancel, in_place=True)
        del rho, by_light
        chosen, weight = mrcs.representatives(lights, clabels, full_norms if DRAW_FULL else norms,
                                              ctx.streams.representatives)
        if c_unseen:
            ulabels = np.full(n, -1, np.int64)
            in_leaf_order = tree.order[unseen[tree.order]]  # spatially coherent: the tree's leaf order
            ulabels[in_leaf_order] = np.arange(len(in_leaf_order)) * c_unseen // len(in_leaf_order)
            u_chosen, u_weight = mrcs.representatives(lights, ulabels, power, ctx.streams.representatives)
            chosen, weight = np.r_[chosen, u_chosen], np.r_[weight, u_weight]
    with phase(stats, "columns"):
        # per slice: the representatives outside E_s (weighted), then E_s (weight 1)
        c = len(chosen)
        key = np.repeat(np.arange(S, dtype=np.int64) * n, c) + np.tile(chosen, S)
        hit = np.zeros(len(key), bool)
        if len(ex_key):
            pos = np.minimum(np.searchsorted(ex_key, key), len(ex_key) - 1)
            hit = ex_key[pos] == key
        keep = ~hit
        rep_count = np.bincount(np.repeat(np.arange(S), c)[keep], minlength=S)
        ex_count = np.diff(ex_first)
        # entries sorted by slice: [kept reps of s, exceptions of s] for s = 0..S−1
        slice_of = np.r_[np.repeat(np.arange(S), c)[keep], ex_s]
        idx = np.r_[np.tile(chosen, S)[keep], ex_l]
        w = np.r_[np.tile(weight, S)[keep], np.ones(len(ex_l))]
        o = np.argsort(slice_of, kind="stable")
        idx, w = idx[o], w[o]
        bounds = np.r_[0, np.cumsum(rep_count + ex_count)]
        tasks = []
        for a in range(0, S, 256):  # bounded LightSet copies: 256 slices at a time
            b = min(a + 256, S)
            part = lights.scaled(idx[bounds[a]:bounds[b]], w[bounds[a]:bounds[b]])
            off = bounds[a]
            tasks += [(order[first[s]:first[s + 1]], part.subset(slice(bounds[s] - off, bounds[s + 1] - off)))
                      for s in range(a, b)]
        radiance = lightcuts.shade_slices(gp, tasks, tracer, ctx.delta, stats,
                                          sub_progress(progress, 0.3, 1.0, "Columns"))
    if stats is not None:
        stats.rows = len(rows)
        stats.clusters = c + int(round(float(np.mean(ex_count))))
        stats.bound_evaluations += e_pilot + e_cut
    return ExceptionsResult(radiance, ex_count, c, rows, [])
