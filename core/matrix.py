"""The pixels × lights matrix: A_ij = f_i · G_ij · V_ij · L_j (DESIGN.md §4).

``geometry_term`` evaluates G_ij (cosines, falloff, spot cone, clamp) for a block of gather points
× lights without visibility; ``evaluate`` walks a (gather points × lights) product in bounded
blocks, casts one occlusion ray per element whose G is non-zero (the others are skipped and
counted) and hands each block's G·V to a consumer. Ray queries of one block run while numpy
prepares the next, so shading overlaps Embree.

Lambert receivers: f_i = ρ_i / π; the RGB element is (G·V)_ij · (ρ_i/π) ⊗ L_j where L_j is the
light's ``intensity`` (I, Φ or E by kind).
"""
from __future__ import annotations

import numpy as np

from .gather import GatherPoints
from .lights import DIRECTIONAL, NO_SPOT, ORIENTED, LightSet

BLOCK_ELEMENTS = 1 << 19
FAR = np.float32(1e30)


def geometry_term(position, normal, lights: LightSet):
    """G for b gather points × l lights, without visibility.

    position, normal: (b, 3) float32 receiver points and unit normals.
    Returns (G (b, l) float32 ≥ 0, directions (b, l, 3) float32 unit toward the light,
    distance (b, l) float32 [m], FAR for directional lights)."""
    lp = lights.position
    is_dir = lights.kind == DIRECTIONAL
    w = lp[None, :, :] - position[:, None, :]
    if np.any(is_dir):
        w[:, is_dir] = lp[is_dir][None]
    d2 = np.einsum("bli,bli->bl", w, w)
    d = np.sqrt(d2)
    with np.errstate(divide="ignore", invalid="ignore"):
        wn = w / d[..., None]
    wn = np.nan_to_num(wn, nan=0.0, posinf=0.0, neginf=0.0)
    g = np.einsum("bli,bi->bl", wn, normal)
    np.maximum(g, 0, out=g)
    oriented = lights.kind == ORIENTED
    if np.any(oriented):
        cos_l = -np.einsum("bli,li->bl", wn, lights.normal)
        two = lights.two_sided
        if np.any(two):
            cos_l[:, two] = np.abs(cos_l[:, two])
        cos_l[:, ~oriented] = 1.0
        g *= np.maximum(cos_l, 0)
    spot = lights.spot_cos > NO_SPOT
    if np.any(spot):
        c = -np.einsum("bli,li->bl", wn[:, spot], lights.spot_axis[spot])
        sc, sm = lights.spot_cos[spot], lights.spot_smooth[spot]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.clip((c - sc) / np.where(sm > 0, sm, 1.0), 0.0, 1.0)
        att = np.where(sm > 0, t * t * (3 - 2 * t), (c > sc).astype(np.float32))
        g[:, spot] *= att
    if not np.all(is_dir):
        falloff = 1.0 / np.maximum(d2, np.maximum(lights.d2_min, 1e-30)[None, :])
        falloff[:, is_dir] = 1.0
        g *= falloff
    d[:, is_dir] = FAR
    g[~np.isfinite(g)] = 0.0
    return g.astype(np.float32, copy=False), wn, d


def block_plan(m: int, n: int, block_elements: int = BLOCK_ELEMENTS):
    """Split an m × n product into (gather slice, light slice) blocks of about block_elements."""
    lb = max(1, min(n, block_elements))
    gb = max(1, block_elements // lb)
    return [(slice(a, min(a + gb, m)), slice(b, min(b + lb, n)))
            for a in range(0, m, gb) for b in range(0, n, lb)]


def evaluate(gp: GatherPoints, lights: LightSet, tracer, delta: float, consume, stats=None,
             progress=None, block_elements: int = BLOCK_ELEMENTS):
    """Compute G·V for every (gather point, light) pair and pass it on block by block.

    consume(gather_slice, light_slice, gv) receives gv (b, l) float32 in a fixed order.
    delta: ray offset [m] tied to the scene size; segments stop delta short of each end.
    progress(fraction) is called after each block."""
    plan = block_plan(len(gp), len(lights), block_elements)
    pending = None

    def finish(item):
        gs, ls, g, idx, handle = item
        blocked = handle.result()
        flat = g.reshape(-1)
        flat[idx[blocked]] = 0.0
        consume(gs, ls, g)

    for k, (gs, ls) in enumerate(plan):
        sub = lights.subset(ls)
        g, wn, d = geometry_term(gp.position[gs], gp.normal[gs], sub)
        idx = np.flatnonzero(g.reshape(-1) > 0)
        if stats is not None:
            stats.rays_skipped += g.size - len(idx)
        b, l = g.shape
        rows = idx // l
        origins = gp.position[gs][rows] + gp.offset_normal[gs][rows] * np.float32(delta)
        tfar = np.maximum(d.reshape(-1)[idx] - np.float32(2 * delta), np.float32(0))
        handle = tracer.submit_occluded(origins, wn.reshape(-1, 3)[idx], tfar)
        if pending is not None:
            finish(pending)
        pending = (gs, ls, g, idx, handle)
        if progress is not None:
            progress((k + 0.5) / len(plan))
    if pending is not None:
        finish(pending)
    if progress is not None:
        progress(1.0)


def shade_sum(gp: GatherPoints, lights: LightSet, tracer, delta: float, stats=None, progress=None):
    """Σ_j A_ij for every gather point: (m, 3) float64 outgoing radiance [W/(m²·sr)]."""
    total = np.zeros((len(gp), 3))
    intensity = lights.intensity

    def consume(gs, ls, gv):
        total[gs] += gv.astype(np.float64) @ intensity[ls]

    if len(gp) and len(lights):
        evaluate(gp, lights, tracer, delta, consume, stats, progress)
    return total * (gp.albedo.astype(np.float64) / np.pi)


def rows(gp: GatherPoints, lights: LightSet, tracer, delta: float, stats=None, progress=None):
    """The full matrix rows of gather points gp: (r, n, 3) float32, A_ij in RGB."""
    out = np.zeros((len(gp), len(lights), 3), np.float32)
    f = gp.albedo.astype(np.float64) / np.pi

    def consume(gs, ls, gv):
        out[gs, ls] = (gv[:, :, None] * f[gs][:, None, :] * lights.intensity[ls][None]).astype(np.float32)

    if len(gp) and len(lights):
        evaluate(gp, lights, tracer, delta, consume, stats, progress)
    return out
