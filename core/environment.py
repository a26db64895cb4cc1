"""The world's environment map: Blender's equirectangular convention, lookups and importance
sampling into directional lights (docs/architecture.md §3, World Background).

A scene has an environment when ``Scene.world_texture`` indexes one of ``Scene.textures``; its
radiance in world direction d is

    L(d) = world_strength · texture(u, v),   b = world_rotation · d,
    u = ½ − atan2(b_y, b_x) / 2π,   v = 1 − acos(b_z) / π

(Cycles' ``direction_to_equirectangular``: +X is the image centre, +Y a quarter to the left, +Z
the top row; v is measured from the bottom row, Blender's row 0). Without one the world is the
uniform ``Scene.world_color``.

Lighting: the map becomes K directional lights. Directions are drawn from a piecewise-constant
density over texels, p_uv ∝ luminance (filtered so that every texel the bilinear lookup can reach
has a share) × sin θ, stratified over the marginal (rows) and conditional (columns) CDFs, and
carry irradiance

    E_k = L(ω_k) / (K · p(ω_k)),   p(ω) = p_uv(u, v) / (2π² sin θ)

(dω = 2π² sin θ du dv), so Σ_k E_k · max(0, n·ω_k) is an unbiased estimate of ∫ L cos θ dω.
"""
from __future__ import annotations

import numpy as np

from . import sampling
from .textures import srgb_to_linear

DEFAULT_LIGHTS = 1024  # RenderSettings.environment_lights
LUMINANCE = np.array([0.2126, 0.7152, 0.0722])
_FILTER = (0.125, 0.75, 0.125)  # a texel's mean of the bilinear interpolant, per axis


def equirect_uv(b: np.ndarray) -> np.ndarray:
    """Texture directions b (n, 3) (any length > 0) → (n, 2) float64 (u, v); the zero vector → (0, 0)."""
    b = np.asarray(b, np.float64).reshape(-1, 3)
    length = np.linalg.norm(b, axis=1)
    zero = ~(length > 0)
    z = np.clip(b[:, 2] / np.where(zero, 1.0, length), -1.0, 1.0)
    u = 0.5 - np.arctan2(b[:, 1], b[:, 0]) / (2 * np.pi)
    v = 1.0 - np.arccos(z) / np.pi
    return np.where(zero[:, None], 0.0, np.stack([u, v], 1))


def equirect_direction(uv: np.ndarray) -> np.ndarray:
    """(n, 2) (u, v) → unit texture directions (n, 3) float64 (inverse of :func:`equirect_uv`)."""
    uv = np.asarray(uv, np.float64).reshape(-1, 2)
    phi = np.pi - 2 * np.pi * uv[:, 0]
    theta = np.pi - np.pi * uv[:, 1]
    s = np.sin(theta)
    return np.stack([s * np.cos(phi), s * np.sin(phi), np.cos(theta)], 1)


def has_environment(scene) -> bool:
    """True when the world is an environment map (a valid ``world_texture``)."""
    tex = getattr(scene, "textures", None)
    i = int(getattr(scene, "world_texture", -1))
    return tex is not None and 0 <= i < len(tex)


def _rotation(scene) -> np.ndarray:
    r = getattr(scene, "world_rotation", None)
    return np.eye(3) if r is None else np.asarray(r, np.float64).reshape(3, 3)


def _strength(scene) -> np.ndarray:
    s = getattr(scene, "world_strength", None)
    return np.ones(3) if s is None else np.asarray(s, np.float64).reshape(3)


def texture_radiance(scene, b: np.ndarray) -> np.ndarray:
    """Radiance (n, 3) float64 of the environment in texture directions b (n, 3)."""
    return scene.textures.lookup(scene.world_texture, equirect_uv(b)) * _strength(scene)


def background(scene, directions: np.ndarray) -> np.ndarray:
    """World radiance (n, 3) float64 seen along world directions (n, 3): the environment map, or
    the uniform ``world_color``."""
    d = np.asarray(directions, np.float64).reshape(-1, 3)
    if not has_environment(scene):
        return np.broadcast_to(scene.world_color.astype(np.float64), (len(d), 3)).copy()
    return texture_radiance(scene, d @ _rotation(scene).T)


def channel_weights(scene, channel: int | None = None) -> np.ndarray:
    """(3,) float64 weights of a texel's RGB in its luminance: LUMINANCE × the world strength, or
    only channel ``channel``'s (0 R, 1 G, 2 B) share of it."""
    weights = LUMINANCE * np.maximum(_strength(scene), 0.0)
    if channel is not None:
        weights = np.where(np.arange(3) == int(channel), weights, 0.0)
    return weights


def texel_weights(scene, channel: int | None = None) -> np.ndarray:
    """(h, w) float64 unnormalised sampling density over texels: filtered luminance (of channel
    ``channel`` alone, when given) × the row's mean sin θ. Zero only where the bilinear lookup is
    zero everywhere in the texel."""
    t = int(scene.world_texture)
    img = scene.textures.images[t]
    if scene.textures.srgb[t]:
        img = srgb_to_linear(img)
    weights = channel_weights(scene, channel).astype(np.float32)
    lum = np.maximum(img, np.float32(0)) @ weights  # float32: a 4K map is 8 M texels
    lum[~np.isfinite(lum)] = 0
    lum = lum.astype(np.float64)
    if not scene.textures.closest[t]:
        a, b, c = _FILTER
        lum = a * np.roll(lum, 1, 0) + b * lum + c * np.roll(lum, -1, 0)
        lum = a * np.roll(lum, 1, 1) + b * lum + c * np.roll(lum, -1, 1)
    h = lum.shape[0]
    theta_lo = np.pi * (1 - (np.arange(h) + 1) / h)  # row i spans v ∈ [i/h, (i+1)/h]
    theta_hi = np.pi * (1 - np.arange(h) / h)
    mean_sin = (np.cos(theta_lo) - np.cos(theta_hi)) / (theta_hi - theta_lo)
    return lum * mean_sin[:, None]


def sample(scene, k: int, rng: np.random.Generator, importance: bool = True, channel: int | None = None):
    """K directional lights for the environment: (directions (n, 3) float64 unit, world space,
    toward the light; irradiance E (n, 3) float64 [W/m²]) with n ≤ k (lights with E = 0 left out).

    importance=False samples directions uniformly over the sphere (E = L · 4π/K), for comparison.
    channel (0 R, 1 G, 2 B): directions drawn by that channel's radiance alone, and E that channel's
    (the others 0): one colour's share of the map, whose lights estimate that channel exactly as
    the map's estimate the whole."""
    k = max(1, int(k))
    if not has_environment(scene):
        return np.zeros((0, 3)), np.zeros((0, 3))
    rot = _rotation(scene)
    u01 = sampling.stratified_square(k, rng)
    if not importance:
        d = sampling.uniform_sphere(u01)
        e = background(scene, d) * (4 * np.pi / k)
        keep = np.any(e > 0, axis=1) & np.all(np.isfinite(e), axis=1)
        return d[keep], e[keep]
    q = texel_weights(scene, channel)
    h, w = q.shape
    cdf = np.cumsum(q.reshape(-1))
    total = float(cdf[-1])
    if not total > 0 or not np.isfinite(total):
        return np.zeros((0, 3)), np.zeros((0, 3))
    # Row boundaries come from the one global CDF, so searchsorted(side="right") always lands on a
    # row and a texel of non-zero probability: cdf[i] > t >= cdf[i - 1].
    row_end = cdf[w - 1::w]
    t0 = np.minimum(u01[:, 0] * total, np.nextafter(total, 0.0))
    r = np.minimum(np.searchsorted(row_end, t0, side="right"), h - 1)
    row_begin = np.where(r > 0, row_end[np.maximum(r - 1, 0)], 0.0)
    fy = (t0 - row_begin) / (row_end[r] - row_begin)
    t1 = row_begin + u01[:, 1] * (row_end[r] - row_begin)
    t1 = np.clip(t1, row_begin, np.nextafter(row_end[r], 0.0))
    idx = np.clip(np.searchsorted(cdf, t1, side="right"), r * w, r * w + w - 1)
    before = np.where(idx > 0, cdf[np.maximum(idx - 1, 0)], 0.0)
    p_texel = cdf[idx] - before
    fx = (t1 - before) / p_texel
    c = idx - r * w
    uv = np.stack([(c + np.clip(fx, 0.0, 1.0)) / w, (r + np.clip(fy, 0.0, 1.0)) / h], 1)
    p_uv = p_texel / total * (w * h)
    b = equirect_direction(uv)
    sin_theta = np.sqrt(np.maximum(0.0, 1.0 - b[:, 2] ** 2))
    L = texture_radiance(scene, b)
    if channel is not None:
        L = np.where(np.arange(3)[None] == int(channel), L, 0.0)
    e = L * (2 * np.pi ** 2 * sin_theta / (k * p_uv))[:, None]
    d = b @ rot  # world = Rᵀ b
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    keep = np.any(e > 0, axis=1) & np.all(np.isfinite(e), axis=1)
    return d[keep], e[keep]


def mean_radiance(scene, supersample: int | None = None) -> np.ndarray:
    """(3,) float64 radiance of a uniform world with the environment's power, ∫ L dω / 4π;
    world_color without an environment.

    supersample None: texels as constant over their exact solid angle (one pass over the map);
    n: the lookup at n² points per texel, each weighted by its cell's exact solid angle."""
    if not has_environment(scene):
        return scene.world_color.astype(np.float64)
    t = int(scene.world_texture)
    img = scene.textures.images[t]
    h, w = img.shape[:2]
    n = 1 if supersample is None else max(1, int(supersample))
    edges = np.pi * (1 - np.arange(h * n + 1) / (h * n))  # θ at the (sub-)row edges, v = 0 … 1
    solid = (np.cos(edges[1:]) - np.cos(edges[:-1])) * (2 * np.pi / (w * n))  # per cell [sr]
    if supersample is None:
        texels = srgb_to_linear(img) if scene.textures.srgb[t] else img
        return np.einsum("hwc,h->c", texels, solid) * _strength(scene) / (4 * np.pi)
    u = (np.arange(w * n) + 0.5) / (w * n)
    v = (np.arange(h * n) + 0.5) / (h * n)
    total = np.zeros(3)
    for row in np.array_split(np.arange(len(v)), max(1, len(v) * len(u) // 1_000_000)):
        uu, vv = np.meshgrid(u, v[row])
        b = equirect_direction(np.stack([uu.ravel(), vv.ravel()], 1))
        total += (texture_radiance(scene, b) * np.repeat(solid[row], len(u))[:, None]).sum(0)
    return total / (4 * np.pi)
