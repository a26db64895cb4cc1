"""The unshadowed GGX light of analytic emitters by linearly transformed cosines (issue 11).

Heitz, Dupuy, Hill and Neubelt 2016, "Real-time polygonal-light shading with linearly transformed
cosines": the single-scattering GGX lobe of core/brdf.py without Fresnel, f cos θ_i = D Vis cos θ_i
(α, view cosine μ_o), is approximated in the receiver's frame (t₁ toward the view, t₂, n) by

    f(ω) cos θ_i ≈ E(r, μ_o) · D_o(ω) / N_o,   D_o(ω) = D_cos(M⁻¹ω/|M⁻¹ω|) |det M⁻¹| / |M⁻¹ω|³,

E = ``brdf.albedo`` (the lobe's directional albedo, Cycles' table, r = √α), D_cos = max(0, z)/π,
M⁻¹ read bilinearly from the table core/ltc_ggx.npy fitted by tools/fit_ltc.py, and
N_o = ∫_{z>0} D_o = (1 + M₃₃/|M₃|)/2 (M₃ the third row of M: the original horizon is the plane
M₃·ω' = 0 of the cosine's space, and the clamped cosine over the lune between it and z' = 0 is
that fraction) the distribution's mass above the horizon: so the whole hemisphere is exactly E.
Because a linear map takes great circles to great circles, D_o over a spherical polygon P is the
clamped cosine over the polygon M⁻¹P:

    ∫_P D_o dω = P_cos(M⁻¹ (P ∩ {z ≥ 0})) / π,

P_cos the projected solid angle above z' = 0 (Lambert's polygon formula, the edge terms of
``core.analytic``), P first clipped to the receiver's own horizon (where the lobe is 0). The
unshadowed glossy light of emitter e is then U_s = L_e E ∫_P D_o dω / N_o, by kind:

- POLYGON: its triangles, exact up to the fit.
- ELLIPSE: the fan of ``RIM`` triangles from its centre to its rim, whose radius is scaled by
  √((2π/N)/sin(2π/N)) so that the polygon keeps the ellipse's area (its rim then lies within
  ±0.24 % of the ellipse's; tests/core/test_ltc.py measures the integral against quadrature).
- SPHERE and SUN: the same fan on the circular cone of directions the emitter subtends from the
  receiver (``core.analytic``'s cones: half angle asin(r/d), atan(r/d) with soft falloff, the
  sun's half angle), its tangent scaled likewise; a receiver inside a sphere sees the whole lobe.
- SKY: the whole hemisphere, U_s = L_e E exactly.
- ENVIRONMENT: none (NaN): its glossy light stays the samples' estimate.

The fit is within 0.1 % of quadrature in the near field and 2 % from above, but up to 36 % off at
grazing view, where the horizon cuts the GGX lobe (tests/core/test_ltc.py): ``matrix.glossy_factor``
therefore lets the emitter's samples correct it where they resolve the lobe (``Lobes.density``, the
fitted lobe at a sample's direction, is their control variate).

All of it is float64, (receivers × triangles) in blocks of ``analytic.BLOCK`` pairs.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .analytic import (
    BLOCK,
    ELLIPSE,
    ENVIRONMENT,
    PLANE_TOLERANCE,
    POLYGON,
    SKY,
    SPHERE,
    SUN,
    triangle_projected_solid_angle,
)
from .brdf import albedo, ggx_d, smith_vis
from .sampling import orthonormal_basis

TABLE_PATH = Path(__file__).with_name("ltc_ggx.npy")
TABLE = np.load(TABLE_PATH)  # (N, N, 4): M⁻¹ as (a, b, d, e), [[a, 0, b], [0, 1, 0], [d, 0, e]]
ENABLED = True  # the glossy lobes' own ratio in ``matrix.lobes`` (False: they share the Lambert one, as before)
CONTROL_WIDTH = 0.25  # ``matrix.glossy_factor``: samples whose sum of the LTC is within this of its integral correct it
RIM = 32  # triangles of the fan that stands for a disk, an ellipse or a cone
RIM_SCALE = np.sqrt((2 * np.pi / RIM) / np.sin(2 * np.pi / RIM))  # keeps the area of the circle


def inverse_matrices(alpha, mu) -> np.ndarray:
    """M⁻¹ (k, 3, 3) float64 at GGX α (k,) and view cosines mu (k,): the table's bilinear read at
    r = √α and x = √(1 − μ) (clamped to its nodes)."""
    n_r, n_x = TABLE.shape[:2]
    r = np.clip(np.sqrt(np.asarray(alpha, np.float64)), 0, 1) * (n_r - 1)
    x = np.clip(np.sqrt(1 - np.clip(np.asarray(mu, np.float64), 0, 1)), 0, 1) * (n_x - 1)
    i0 = np.minimum(r.astype(np.intp), n_r - 2)
    j0 = np.minimum(x.astype(np.intp), n_x - 2)
    fr, fx = (r - i0)[:, None], (x - j0)[:, None]
    t = ((1 - fr) * (1 - fx) * TABLE[i0, j0] + fr * (1 - fx) * TABLE[i0 + 1, j0]
         + (1 - fr) * fx * TABLE[i0, j0 + 1] + fr * fx * TABLE[i0 + 1, j0 + 1])
    m = np.zeros((len(t), 3, 3))
    m[:, 0, 0], m[:, 0, 2], m[:, 1, 1], m[:, 2, 0], m[:, 2, 2] = t[:, 0], t[:, 1], 1.0, t[:, 2], t[:, 3]
    return m


def upper_mass(minv) -> np.ndarray:
    """N_o (k,): the mass of the distributions of M⁻¹ (k, 3, 3) above the receiver's horizon."""
    m3 = np.linalg.inv(minv)[:, 2]
    return 0.5 * (1 + m3[:, 2] / np.linalg.norm(m3, axis=1))


def frames(normal, view) -> np.ndarray:
    """Receiver frames (k, 3, 3) float64, rows t₁ (the view's tangent direction), t₂, n."""
    n = np.asarray(normal, np.float64)
    n = n / np.linalg.norm(n, axis=1, keepdims=True)
    v = np.asarray(view, np.float64)
    t1 = v - np.sum(v * n, 1, keepdims=True) * n
    length = np.linalg.norm(t1, axis=1, keepdims=True)
    fallback, _ = orthonormal_basis(n)
    t1 = np.where(length > 1e-9, t1 / np.maximum(length, 1e-300), fallback)
    return np.stack([t1, np.cross(n, t1), n], 1)


def clip_upper(v):
    """Triangles v (..., 3, 3) clipped to z ≥ 0 as pairs of triangles (..., 2, 3, 3) with the same
    winding (a corner cut gives a quadrilateral, split in two; unused triangles are degenerate)."""
    z = v[..., 2]
    above = z >= 0
    count = above.sum(-1)
    # rotate the corners so that the odd one out comes first: the one above when one is, the one
    # below when two are
    odd = np.where(count == 1, np.argmax(above, -1), np.argmax(~above, -1))
    idx = (odd[..., None] + np.arange(3)) % 3
    r = np.take_along_axis(v, idx[..., None], axis=-2)
    za = np.take_along_axis(z, idx, axis=-1)
    a, b, c = r[..., 0, :], r[..., 1, :], r[..., 2, :]
    d1, d2 = za[..., 0] - za[..., 1], za[..., 0] - za[..., 2]
    tab = np.clip(za[..., 0] / np.where(d1 != 0, d1, 1.0), 0, 1)[..., None]  # where the edges cross z = 0
    tac = np.clip(za[..., 0] / np.where(d2 != 0, d2, 1.0), 0, 1)[..., None]
    ab, ac = a + tab * (b - a), a + tac * (c - a)
    out = np.zeros(v.shape[:-2] + (2, 3, 3))
    one, two, three = count == 1, count == 2, count == 3
    out[one, 0] = np.stack([a, ab, ac], -2)[one]
    out[two, 0] = np.stack([ab, b, c], -2)[two]
    out[two, 1] = np.stack([ab, c, ac], -2)[two]
    out[three, 0] = v[three]
    return out


def lobe_fraction(corners, minv, frame) -> np.ndarray:
    """∫ D_o dω over the part above the receiver's horizon of triangles (b, t, 3, 3) (corners
    relative to the receivers [m], or directions) for receivers' M⁻¹ and frames (b, 3, 3): (b, t)
    float64 ≥ 0, each triangle whatever its winding (as ``analytic``'s polygon formula sums them)."""
    local = np.einsum("bij,btkj->btki", frame, corners)
    clipped = clip_upper(local)  # (b, t, 2, 3, 3)
    cosine = np.einsum("bij,btqkj->btqki", minv, clipped)
    psa = np.abs(triangle_projected_solid_angle(cosine, np.array([0.0, 0.0, 1.0])))
    return psa.sum(-1) / np.pi


def _rim(k):
    phi = 2 * np.pi * np.arange(k) / k
    return np.cos(phi), np.sin(phi)


def _fan(centre, u, v):
    """The RIM fan triangles (..., RIM, 3, 3) of centre + u cos φ + v sin φ (..., 3) each, the rim
    scaled by RIM_SCALE."""
    c, s = _rim(RIM)
    rim = centre[..., None, :] + RIM_SCALE * (c[:, None] * u[..., None, :] + s[:, None] * v[..., None, :])
    nxt = np.roll(rim, -1, axis=-2)
    return np.stack([np.broadcast_to(centre[..., None, :], rim.shape), rim, nxt], -2)


@dataclass
class Lobes:
    """The LTC of b receivers' GGX lobes: frame (b, 3, 3) rows t₁, t₂, n (``frames``); minv (b, 3, 3)
    M⁻¹ in that frame; scale (b,) E/N_o, so that E D_o/N_o stands for D Vis cos θ_i above the horizon."""
    frame: np.ndarray
    minv: np.ndarray
    scale: np.ndarray

    @staticmethod
    def fit(normal, view, alpha) -> "Lobes":
        """The lobes of receivers with unit normals and view directions (b, 3) and GGX α (b,)."""
        frame = frames(normal, view)
        mu = np.clip(np.sum(frame[:, 2] * np.asarray(view, np.float64), 1), 1e-4, 1)
        alpha = np.asarray(alpha, np.float64)
        minv = inverse_matrices(alpha, mu)
        return Lobes(frame, minv, albedo(np.sqrt(alpha), mu) / upper_mass(minv))

    def density(self, w, d2) -> np.ndarray:
        """(E/N_o) D_o(ω)/cos θ_i (b, l) float32 [1/sr] toward lights at vectors w (three (b, l)
        components, squared lengths d2 (b, l)): the fit's stand-in for D Vis (0 below the horizon)."""
        inv_d = 1 / np.sqrt(np.maximum(d2, np.float32(1e-30)))
        m = (self.minv @ self.frame).astype(np.float32)  # world → the cosine's space
        n = self.frame[:, 2].astype(np.float32)
        x, y, z = (sum(m[:, i, j:j + 1] * w[j] for j in range(3)) * inv_d for i in range(3))
        cos_i = sum(n[:, j:j + 1] * w[j] for j in range(3)) * inv_d
        length = np.sqrt(x * x + y * y + z * z)
        det = np.abs(np.linalg.det(self.minv)).astype(np.float32)[:, None]
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            out = (self.scale.astype(np.float32)[:, None] * det / np.float32(np.pi)) * np.maximum(z, 0) / (
                length ** 4 * cos_i)
        out[~((cos_i > 0) & np.isfinite(out))] = 0
        return out


def glossy_irradiance(emitters, index, position, lobes: Lobes) -> np.ndarray:
    """U (b, k) float64 [W/m², luminance]: L_e ∫_e (E/N_o) D_o dω, the LTC's unshadowed GGX light
    (D Vis cos θ_i, no Fresnel) of emitters ``index`` (k,) at receivers position (b, 3) [m] with
    ``lobes`` (b receivers); NaN for emitters without a glossy form (ENVIRONMENT)."""
    index = np.asarray(index, np.int64)
    p = np.asarray(position, np.float64)
    out = np.zeros((len(p), len(index)))
    kinds = emitters.kind[index]
    if len(p):
        for kind, fn in ((POLYGON, _polygons), (ELLIPSE, _ellipses), (SPHERE, _spheres), (SUN, _suns)):
            cols = np.flatnonzero(kinds == kind)
            if len(cols):
                out[:, cols] = fn(emitters, index[cols], p, lobes.minv, lobes.frame)
    out[:, kinds == SKY] = upper_mass(lobes.minv)[:, None]
    out *= lobes.scale[:, None] * emitters.radiance[index][None, :]
    out[~np.isfinite(out)] = 0.0
    out[:, kinds == ENVIRONMENT] = np.nan
    return out


def _triangles(tri, normal, size, two, first, p, minv, frame):
    """Σ over each emitter's triangles (T, 3, 3) of ``lobe_fraction`` (b, k), first (k,) the
    offsets of the emitters' runs; a receiver behind a one-sided triangle or on its plane gets 0."""
    out = np.zeros((len(p), len(first)))
    step = max(1, BLOCK // len(tri))
    for a in range(0, len(p), step):
        pb = p[a:a + step]
        v = tri[None] - pb[:, None, None, :]
        s = -np.einsum("btj,tj->bt", v[:, :, 0], normal)
        front = np.where(two[None], np.abs(s), s) > PLANE_TOLERANCE * size[None]
        frac = np.where(front, lobe_fraction(v, minv[a:a + step], frame[a:a + step]), 0.0)
        out[a:a + step] = np.add.reduceat(frac, first, axis=1)
    return out


def _polygons(em, index, p, minv, frame):
    rows = np.concatenate([np.arange(em.tri_start[e], em.tri_start[e + 1]) for e in index])
    counts = em.tri_start[index + 1] - em.tri_start[index]
    first = np.concatenate([[0], np.cumsum(counts)[:-1]])
    return _triangles(em.tri[rows], em.tri_normal[rows], em.tri_size[rows], em.tri_two_sided[rows], first,
                      p, minv, frame)


def _ellipses(em, index, p, minv, frame):
    tri = _fan(em.centre[index], em.axis_u[index], em.axis_v[index]).reshape(-1, 3, 3)
    normal = np.repeat(em.normal[index], RIM, axis=0)
    size = np.repeat(2 * em.radius[index], RIM)
    return _triangles(tri, normal, size, np.zeros(len(tri), bool), np.arange(len(index)) * RIM, p, minv, frame)


def _cones(axis, tan, minv, frame):
    """``lobe_fraction`` of circular cones: axes (b, k, 3) unit, tangents (b, k) of the half
    openings: (b, k)."""
    b, k = axis.shape[:2]
    e1, e2 = orthonormal_basis(axis.reshape(-1, 3))
    t = tan.reshape(-1, 1)
    tri = _fan(axis.reshape(-1, 3), e1 * t, e2 * t).reshape(b, k * RIM, 3, 3)
    out = np.zeros((b, k))
    step = max(1, BLOCK // max(k * RIM, 1))
    for a in range(0, b, step):
        frac = lobe_fraction(tri[a:a + step], minv[a:a + step], frame[a:a + step])
        out[a:a + step] = frac.reshape(len(frac), k, RIM).sum(-1)
    return out


def _spheres(em, index, p, minv, frame):
    c = em.centre[index][None] - p[:, None, :]
    d = np.linalg.norm(c, axis=2)
    r = em.radius[index][None]
    soft = em.soft[index][None]
    inside = ~soft & (d <= r)
    with np.errstate(divide="ignore", invalid="ignore"):
        tan = np.where(soft, r / d, r / np.sqrt(np.maximum(d * d - r * r, 0.0)))
    tan = np.where(np.isfinite(tan) & ~inside, np.minimum(tan, 1e6), 1e6)
    axis = c / np.maximum(d, 1e-300)[..., None]
    return np.where(inside, upper_mass(minv)[:, None], _cones(axis, tan, minv, frame))


def _suns(em, index, p, minv, frame):
    axis = np.broadcast_to(em.axis_u[index][None], (len(p), len(index), 3))
    tan = np.broadcast_to(np.tan(np.minimum(em.radius[index], np.pi / 2 - 1e-6))[None], axis.shape[:2])
    return _cones(axis, tan, minv, frame)


def lobe_values(w, d2, normal, view, alpha, with_cosine=False):
    """D(h) Vis (b, l) float32 [1/sr] of the GGX lobe of receivers (normal, view (b, 3) unit, α
    (b,)) toward lights at vectors w (three (b, l) components, squared lengths d2 (b, l)), as
    ``brdf.lobe_terms`` evaluates it (0 below the horizon); with_cosine: and c = h·ω_o (b, l)."""
    n = np.asarray(normal, np.float32)
    v = np.asarray(view, np.float32)
    inv_d = 1 / np.sqrt(np.maximum(d2, np.float32(1e-30)))
    lx, ly, lz = (c * inv_d for c in w)
    hx, hy, hz = lx + v[:, 0:1], ly + v[:, 1:2], lz + v[:, 2:3]
    hn = np.sqrt(hx * hx + hy * hy + hz * hz)
    hn = np.where(hn > 0, 1 / np.maximum(hn, np.float32(1e-30)), np.float32(0))
    hx, hy, hz = hx * hn, hy * hn, hz * hn
    n_dot_h = np.clip(hx * n[:, 0:1] + hy * n[:, 1:2] + hz * n[:, 2:3], 0, 1)
    sin2_h = ((hy * n[:, 2:3] - hz * n[:, 1:2]) ** 2 + (hz * n[:, 0:1] - hx * n[:, 2:3]) ** 2
              + (hx * n[:, 1:2] - hy * n[:, 0:1]) ** 2)
    n_dot_l = np.clip(lx * n[:, 0:1] + ly * n[:, 1:2] + lz * n[:, 2:3], 0, 1)
    n_dot_v = np.clip(np.sum(v * n, 1), 1e-4, 1)[:, None]
    a = np.asarray(alpha, np.float32)[:, None]
    out = ggx_d(n_dot_h, a, sin2_h) * smith_vis(n_dot_l, n_dot_v, a)
    out[~np.isfinite(out)] = 0
    if not with_cosine:
        return out.astype(np.float32)
    return out.astype(np.float32), np.clip(hx * v[:, 0:1] + hy * v[:, 1:2] + hz * v[:, 2:3], 0, 1)
