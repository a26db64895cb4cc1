"""Stratified sample patterns on the unit square, disc, sphere, spherical cap and triangle.

Every function takes an explicit ``np.random.Generator`` and returns float64 arrays; callers cast.
"""
from __future__ import annotations

import numpy as np


def grid_shape(k: int) -> tuple[int, int]:
    """(nx, ny) with nx·ny >= k, as square as possible."""
    nx = max(1, int(np.ceil(np.sqrt(k))))
    ny = max(1, int(np.ceil(k / nx)))
    return nx, ny


def stratified_square(k: int, rng: np.random.Generator) -> np.ndarray:
    """(k, 2) jittered points in [0, 1)²: one per cell of an nx × ny grid (the first k cells in a
    shuffled order when k is not a product, so the pattern stays spread)."""
    nx, ny = grid_shape(k)
    iy, ix = np.divmod(np.arange(nx * ny), nx)
    cells = np.stack([ix, iy], 1).astype(np.float64)
    if nx * ny > k:
        cells = cells[rng.permutation(nx * ny)[:k]]
    return (cells + rng.random((k, 2))) / np.array([nx, ny], np.float64)


def radical_inverse(i: np.ndarray) -> np.ndarray:
    """Base-2 radical inverse (van der Corput) of non-negative integers i, in [0, 1)."""
    bits = np.asarray(i).astype(np.uint32)
    bits = ((bits << 16) | (bits >> 16)) & 0xFFFFFFFF
    bits = ((bits & 0x00FF00FF) << 8) | ((bits & 0xFF00FF00) >> 8)
    bits = ((bits & 0x0F0F0F0F) << 4) | ((bits & 0xF0F0F0F0) >> 4)
    bits = ((bits & 0x33333333) << 2) | ((bits & 0xCCCCCCCC) >> 2)
    bits = ((bits & 0x55555555) << 1) | ((bits & 0xAAAAAAAA) >> 1)
    return bits.astype(np.float64) / 2.0 ** 32


def concentric_disk(u: np.ndarray) -> np.ndarray:
    """Map (k, 2) points of [0,1)² to the unit disc, preserving stratification (Shirley–Chiu)."""
    a = 2.0 * u[:, 0] - 1.0
    b = 2.0 * u[:, 1] - 1.0
    out = np.zeros_like(u)
    big_a = np.abs(a) > np.abs(b)
    nz = (a != 0) | (b != 0)
    r = np.where(big_a, a, b)
    with np.errstate(divide="ignore", invalid="ignore"):
        phi = np.where(big_a, (np.pi / 4) * (b / a), (np.pi / 2) - (np.pi / 4) * (a / b))
    phi = np.where(nz, phi, 0.0)
    out[:, 0] = r * np.cos(phi)
    out[:, 1] = r * np.sin(phi)
    return out


def uniform_sphere(u: np.ndarray) -> np.ndarray:
    """Map (k, 2) points of [0,1)² to unit vectors, uniform in solid angle (equal-area)."""
    z = 1.0 - 2.0 * u[:, 0]
    r = np.sqrt(np.maximum(0.0, 1.0 - z * z))
    phi = 2.0 * np.pi * u[:, 1]
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], 1)


def uniform_cap(u: np.ndarray, cos_max: float) -> np.ndarray:
    """Map (k, 2) points of [0,1)² to unit vectors uniform over the cap z >= cos_max (equal-area)."""
    d = concentric_disk(u)
    r2 = np.sum(d * d, 1)
    z = 1.0 - r2 * (1.0 - cos_max)
    s = np.sqrt(np.maximum(0.0, 1.0 - z * z))
    with np.errstate(divide="ignore", invalid="ignore"):
        scale = np.where(r2 > 0, s / np.sqrt(r2), 0.0)
    return np.stack([d[:, 0] * scale, d[:, 1] * scale, z], 1)


def orthonormal_basis(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors (k, 3) perpendicular to unit vectors n (k, 3) and to each other
    (Duff et al. 2017, branchless)."""
    n = np.asarray(n, np.float64)
    sign = np.where(n[:, 2] >= 0, 1.0, -1.0)
    a = -1.0 / (sign + n[:, 2])
    b = n[:, 0] * n[:, 1] * a
    t = np.stack([1.0 + sign * n[:, 0] ** 2 * a, sign * b, -sign * n[:, 0]], 1)
    s = np.stack([b, sign + n[:, 1] ** 2 * a, -n[:, 1]], 1)
    return t, s


def triangle_points(u: np.ndarray, p0, p1, p2) -> np.ndarray:
    """Uniform points on triangles: u (k, 2) in [0,1)², p0..p2 (k, 3) corners → (k, 3)."""
    s = np.sqrt(u[:, 0:1])
    b0 = 1.0 - s
    b1 = u[:, 1:2] * s
    return b0 * p0 + b1 * p1 + (1.0 - b0 - b1) * p2
