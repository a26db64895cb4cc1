"""An environment map's exact irradiance E(n) over the sphere of receiver normals (issue 11).

The ENVIRONMENT emitter of ``core.analytic``: the unshadowed irradiance of an equirectangular
world map at a receiver with normal n, E(n) = ∫ L(ω) max(0, n·ω) dω [W/m², luminance], built once
per render: the exact cosine convolution of the map's cells (``map_cells``) at the nodes of a table
over the sphere of normals, bilinear between them (``lookup_table``), plus the map's brightest
cells (a sun, whose terminator no table resolves) as exact terms. ``environment_irradiance``
returns it only where it reproduces the convolution to ``ENV_TOLERANCE`` of its maximum at test
normals between the nodes; otherwise None and the map stays sample-only. The light set builds one
table per colour channel (``channel``: that channel's share of the luminance alone), so that the
map's light is exact in colour too (``core.lights.environment_channels``).
"""
from __future__ import annotations

import hashlib
import threading
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from .analytic import LUMINANCE, luminance

ENV_TOLERANCE = 1e-3  # an environment's irradiance table must be this close to the convolution
ENV_ROWS = 128  # rows of the cells an environment map is integrated over (``map_cells``)
ENV_TABLES = (32, 64, 128)  # rows of the irradiance table over θ ∈ [0, π] tried, coarse first
CONVOLVE_PART = 2048  # directions per float32 partial sum of the cosine convolution (a tile's columns)
CONVOLVE_BLOCK = 32  # normals per tile of the cosine convolution (32 × 2048 float32: 256 KB)
ENV_PEAKS = 256  # a map's brightest cells kept as exact terms beside the table, at most
TABLES_KEPT = 8  # irradiance tables kept across renders (keyed by their map's cells: a map's 3 channels, twice)


def _table_normals(r):
    """Nodes of an irradiance table of r + 1 rows: unit normals (r + 1, 2r + 1, 3)."""
    theta = np.arange(r + 1) * np.pi / r
    phi = -np.pi + np.arange(2 * r + 1) * np.pi / r
    st = np.sin(theta)[:, None]
    return np.stack([st * np.cos(phi), st * np.sin(phi), np.broadcast_to(np.cos(theta)[:, None], (r + 1, 2 * r + 1))],
                    -1)


def lookup_table(table, n):
    """Bilinear E(n) (b,) from an irradiance table (r + 1, 2r + 1) at unit normals n (b, 3)."""
    r = table.shape[0] - 1
    y = np.arccos(np.clip(n[:, 2], -1.0, 1.0)) / np.pi * r
    x = (np.arctan2(n[:, 1], n[:, 0]) + np.pi) / np.pi * r
    i0 = np.clip(np.floor(y).astype(np.int64), 0, r - 1)
    j0 = np.clip(np.floor(x).astype(np.int64), 0, 2 * r - 1)
    fy, fx = np.clip(y - i0, 0, 1), np.clip(x - j0, 0, 1)
    return ((1 - fy) * ((1 - fx) * table[i0, j0] + fx * table[i0, j0 + 1])
            + fy * ((1 - fx) * table[i0 + 1, j0] + fx * table[i0 + 1, j0 + 1]))


def _convolve(normals, directions, weights, block=CONVOLVE_BLOCK, part=CONVOLVE_PART):
    """Σ_t w_t max(0, n·d_t) (g,) float64 for normals (g, 3) over directions (t, 3) with weights (t,).

    Tiled: ``block`` normals × ``part`` directions at a time, so that the cosine tile (256 KB of
    float32) stays in the L2 cache through its five passes (measured 2.5× faster than whole rows of
    directions, which left the cache at every pass). The cosines and each tile's sum over its
    ``part`` directions are float32 (a float32 cosine is within 6e-8 of the float64 one, a part's
    sum within ~1e-6 relative, far below ``ENV_TOLERANCE``), the parts' sums float64. No BLAS call:
    numpy's own loops, on the calling thread (a threaded BLAS spins its threads on a busy machine:
    8× the CPU time measured under load)."""
    out = np.zeros(len(normals))
    d32 = np.asarray(directions, np.float32)
    w32 = np.asarray(weights, np.float32)
    n32 = np.asarray(normals, np.float32)
    cos = np.empty((block, part), np.float32)
    term = np.empty((block, part), np.float32)
    for b in range(0, len(d32), part):
        dx, dy, dz = (np.ascontiguousarray(d32[b:b + part, i]) for i in range(3))
        wp, p = w32[b:b + part], min(part, len(d32) - b)
        for a in range(0, len(n32), block):
            nb = n32[a:a + block]
            c, t = cos[:len(nb), :p], term[:len(nb), :p]
            np.multiply(nb[:, 0:1], dx, out=c)
            np.multiply(nb[:, 1:2], dy, out=t)
            c += t
            np.multiply(nb[:, 2:3], dz, out=t)
            c += t
            np.maximum(c, np.float32(0), out=c)
            out[a:a + len(nb)] += np.einsum("ij,j->i", c, wp)
    return out


def _row_solid_angles(rows, cols):
    edges = np.pi * (1 - np.arange(rows + 1) / rows)  # θ at the rows' edges, v = 0 … 1
    return (np.cos(edges[1:]) - np.cos(edges[:-1])) * (2 * np.pi / cols)


def map_cells(scene, channel: int | None = None):
    """The environment map as weighted directions, so that E(n) = Σ_c w_c max(0, n·d_c): (d (c, 3)
    world unit vectors, w (c,) [W/m², luminance]; with ``channel`` (0 R, 1 G, 2 B) that channel's
    share of the luminance alone, LUMINANCE[channel] × its irradiance). A map of at most ``ENV_ROWS`` rows: its lookup
    (rotation, strength, interpolation, sRGB) at the centres of ≥ ENV_ROWS × 2 ENV_ROWS cells,
    each weighted by its exact solid angle. A larger map: its texels' means (the bilinear lookup's
    mean over a texel is the (⅛, ¾, ⅛)-filtered texel) summed into ENV_ROWS-row blocks as the
    vector Σ w_t d_t, whose length and direction are the block's w and d: exact wherever the
    horizon does not cut the block, since Σ w_t n·d_t = n · Σ w_t d_t."""
    from . import environment
    from .textures import srgb_to_linear
    t = int(scene.world_texture)
    img = scene.textures.images[t]
    h, w = img.shape[:2]
    rot = getattr(scene, "world_rotation", None)
    rot = np.eye(3) if rot is None else np.asarray(rot, np.float64).reshape(3, 3)
    if h <= ENV_ROWS:
        sub = -(-ENV_ROWS // h)
        rows, cols = h * sub, w * sub
        uu, vv = np.meshgrid((np.arange(cols) + 0.5) / cols, (np.arange(rows) + 0.5) / rows)
        b = environment.equirect_direction(np.stack([uu.ravel(), vv.ravel()], 1))
        rgb = environment.texture_radiance(scene, b)
        if channel is not None:
            rgb = np.where(np.arange(3)[None] == int(channel), rgb, 0.0)
        weight = luminance(rgb) * np.repeat(_row_solid_angles(rows, cols), cols)
        return b @ rot, weight  # world = Rᵀ b
    strength = getattr(scene, "world_strength", None)
    strength = np.ones(3) if strength is None else np.asarray(strength, np.float64).reshape(3)
    weights = LUMINANCE * strength
    if channel is not None:
        weights = np.where(np.arange(3) == int(channel), weights, 0.0)
    lum = np.asarray(srgb_to_linear(img) if scene.textures.srgb[t] else img, np.float32) @ weights.astype(np.float32)
    lum = np.where(np.isfinite(lum), np.maximum(lum, 0), 0).astype(np.float64)
    if not scene.textures.closest[t]:
        lum = 0.125 * np.roll(lum, 1, 0) + 0.75 * lum + 0.125 * np.roll(lum, -1, 0)
        lum = 0.125 * np.roll(lum, 1, 1) + 0.75 * lum + 0.125 * np.roll(lum, -1, 1)
    f = -(-h // ENV_ROWS)
    solid = _row_solid_angles(h, w)
    u = (np.arange(w) + 0.5) / w
    bw = -(-w // f)
    vec = np.zeros((-(-h // f), bw, 3))
    for k, r0 in enumerate(range(0, h, f)):  # one block row at a time: f map rows
        rr = np.arange(r0, min(r0 + f, h))
        uu, vv = np.meshgrid(u, (rr + 0.5) / h)
        b = environment.equirect_direction(np.stack([uu.ravel(), vv.ravel()], 1)).reshape(len(rr), w, 3)
        wt = lum[rr] * solid[rr, None]
        cell = np.zeros((bw * f, 3))
        cell[:w] = np.einsum("rw,rwi->wi", wt, b)
        vec[k] = cell.reshape(bw, f, 3).sum(1)
    vec = vec.reshape(-1, 3)
    weight = np.linalg.norm(vec, axis=1)
    return (vec / np.maximum(weight, 1e-300)[:, None]) @ rot, weight


@dataclass
class EnvironmentIrradiance:
    """E(n) = table(n) + Σ_p w_p max(0, n·d_p): a bilinear table over the sphere of normals
    (``lookup_table``) and the map's brightest directions (a sun), whose terminator a table cannot
    follow, as exact terms. table (r + 1, 2r + 1); peak_dir (p, 3) world unit; peak_weight (p,)."""
    table: np.ndarray
    peak_dir: np.ndarray
    peak_weight: np.ndarray

    def __call__(self, n):
        """E (b,) [W/m², luminance] at unit normals n (b, 3)."""
        out = lookup_table(self.table, n)
        if len(self.peak_weight):
            out += np.maximum(n @ self.peak_dir.T, 0.0) @ self.peak_weight
        return out


_TABLES: OrderedDict = OrderedDict()  # digest of (d, w) → EnvironmentIrradiance | None
_TABLES_LOCK = threading.Lock()


def environment_irradiance(scene, channel: int | None = None) -> EnvironmentIrradiance | None:
    """The irradiance of ``scene``'s environment map (its luminance, or with ``channel`` (0 R, 1 G,
    2 B) LUMINANCE[channel] × that channel's), or None when it cannot be reproduced to
    ``ENV_TOLERANCE`` of its maximum (checked at 1024 normals of a Fibonacci sphere, which fall
    between the table's nodes).

    E(n) = Σ_c w_c max(0, n·d_c) over the map's cells (``map_cells``). Bilinear interpolation on a
    table of r rows (node spacing Δ = π/r) is second order where E is smooth, but a cell c puts a
    kink of size w_c on its terminator n·d_c = 0, which the table misses by up to w_c Δ/4: the
    cells whose kink alone would cost a quarter of the tolerance (at most ``ENV_PEAKS`` of them)
    are kept as exact terms, the rest go into the table, for r in ``ENV_TABLES``, coarse first.

    The last ``TABLES_KEPT`` results are kept across renders, keyed by a digest of the cells and of
    the constants above (so a re-render, or an animation's next frame, under an unchanged world
    reuses its tables: 2–3.5 s of CPU on a 1k map's three channels); the result is the same either
    way."""
    from . import environment
    if not environment.has_environment(scene):
        return None
    d, w = map_cells(scene, channel)
    keep = w > 0
    if not np.any(keep):
        return None
    d, w = d[keep], w[keep]
    key = hashlib.blake2b(np.ascontiguousarray(d).tobytes() + np.ascontiguousarray(w).tobytes()
                          + repr((ENV_TOLERANCE, ENV_TABLES, ENV_PEAKS)).encode(), digest_size=16).digest()
    with _TABLES_LOCK:
        if key in _TABLES:
            _TABLES.move_to_end(key)
            return _TABLES[key]
    env = _fit(d, w)
    with _TABLES_LOCK:
        _TABLES[key] = env
        while len(_TABLES) > TABLES_KEPT:
            _TABLES.popitem(last=False)
    return env


def _fit(d, w) -> EnvironmentIrradiance | None:
    """``environment_irradiance``'s table for the cells d (c, 3), w (c,) > 0, or None. A table of
    2r rows holds the one of r rows at its even nodes: where both keep the same peaks, only the
    other three quarters of the finer table's nodes are convolved."""
    k = np.arange(1024) + 0.5
    z = 1 - 2 * k / len(k)
    ang = np.pi * (3 - np.sqrt(5)) * k
    test = np.stack([np.sqrt(1 - z * z) * np.cos(ang), np.sqrt(1 - z * z) * np.sin(ang), z], 1)
    exact = _convolve(test, d, w)
    limit = ENV_TOLERANCE * np.max(exact)
    coarse = None  # (r, peak mask, table) of the last table tried
    for r in ENV_TABLES:
        peak = w * (np.pi / r) / 4 > limit / 4
        if peak.sum() > ENV_PEAKS:
            continue
        normals = _table_normals(r)
        if coarse is not None and 2 * coarse[0] == r and np.array_equal(coarse[1], peak):
            new = np.ones(normals.shape[:2], bool)
            new[::2, ::2] = False
            table = np.empty(normals.shape[:2])
            table[::2, ::2] = coarse[2]
            table[new] = _convolve(normals[new], d[~peak], w[~peak])
        else:
            table = _convolve(normals.reshape(-1, 3), d[~peak], w[~peak]).reshape(r + 1, 2 * r + 1)
        env = EnvironmentIrradiance(table, d[peak], w[peak])
        if np.max(np.abs(env(test) - exact)) <= limit:
            return env
        coarse = (r, peak, table)
    return None
