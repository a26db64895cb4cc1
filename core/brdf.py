"""Receiver BRDFs: Lambert diffuse plus an optional GGX (Trowbridge–Reitz) glossy lobe.

A receiver with base colour ρ, metallic m, roughness r (α = r²) and dielectric F0 (Principled's
((ior − 1)/(ior + 1))² · 2 · specular-level) reflects

    f(ω_i, ω_o) = ρ_d / π + D(h) · Vis(ω_i, ω_o) · F(ω_o·h),
    F = F0 + (1 − F0)(1 − ω_o·h)⁵ (Schlick),  F0 = lerp(F0_dielectric, ρ, m),
    ρ_d = (1 − m) · ρ · (1 − E(μ_o)),

with D the GGX distribution, Vis = G₂/(4 cos θ_i cos θ_o) the height-correlated Smith term, and
E(μ_o) = F0·A(μ_o, α) + B(μ_o, α) the lobe's directional albedo (split-sum tables integrated once
at import). Energy lost to single scattering comes back as the Kulla–Conty multiple-scattering
lobe f_ms = F_ms (1 − E₁(μ_i))(1 − E₁(μ_o)) / (π (1 − E_avg)), E₁ the albedo with F0 = 1 — Cycles'
Principled BSDF scatters multiply too (random-walk GGX), so rough metals keep their brightness.
The diffuse base only gets the energy the glossy coat lets through, as in Principled v2.

Rows of the matrix need f per (gather point, light) element; ``lobe_terms`` returns it as a sum of
(b, l) scalar weights times per-receiver RGB colours so the solvers can keep their matrix products.
"""
from __future__ import annotations

import numpy as np

ALPHA_MIN = 1e-3
_TABLE_N = 32


def ggx_d(n_dot_h, alpha):
    """GGX normal distribution D(h) [1/sr]."""
    a2 = alpha * alpha
    t = n_dot_h * n_dot_h * (a2 - 1) + 1
    return a2 / (np.pi * t * t)


def smith_vis(n_dot_l, n_dot_v, alpha):
    """Height-correlated Smith visibility G₂ / (4 n·l n·v)."""
    a2 = alpha * alpha
    gv = n_dot_l * np.sqrt(a2 + (1 - a2) * n_dot_v * n_dot_v)
    gl = n_dot_v * np.sqrt(a2 + (1 - a2) * n_dot_l * n_dot_l)
    return 0.5 / np.maximum(gv + gl, 1e-12)


def _albedo_tables(n=_TABLE_N, samples=64):
    """Split-sum tables A, B (n_mu, n_alpha) of E(μ, α) = F0·A + B for Schlick-Fresnel GGX."""
    mu = (np.arange(n) + 0.5) / n
    al = np.maximum(((np.arange(n) + 0.5) / n), ALPHA_MIN)
    u = (np.arange(samples) + 0.5) / samples
    u1, u2 = (a.reshape(-1) for a in np.meshgrid(u, u))
    A = np.zeros((n, n))
    B = np.zeros((n, n))
    for j, a in enumerate(al):
        # sample h ∝ D(h) cos θ_h, weight = Vis · 4 (v·h) (n·l) / (n·h)
        cos_h = np.sqrt((1 - u1) / (1 + (a * a - 1) * u1))
        sin_h = np.sqrt(1 - cos_h ** 2)
        phi = 2 * np.pi * u2
        h = np.stack([sin_h * np.cos(phi), sin_h * np.sin(phi), cos_h], 1)
        for i, m in enumerate(mu):
            v = np.array([np.sqrt(1 - m * m), 0.0, m])
            vh = h @ v
            l_vec = 2 * vh[:, None] * h - v
            nl = l_vec[:, 2]
            ok = (nl > 0) & (vh > 0)
            w = np.where(ok, smith_vis(np.maximum(nl, 0), m, a) * 4 * vh * nl / np.maximum(cos_h, 1e-12), 0.0)
            s = (1 - vh) ** 5
            A[i, j] = np.mean(w * (1 - s))
            B[i, j] = np.mean(w * s)
    return A, B


_A, _B = _albedo_tables()
_E1 = _A + _B  # albedo with F0 = 1 (no Fresnel loss)
_EAVG = 2 * np.mean(_E1 * ((np.arange(_TABLE_N) + 0.5) / _TABLE_N)[:, None], axis=0)  # (n_alpha,)


def _lookup(table, mu, alpha):
    """Bilinear lookup of a (n_mu, n_alpha) table at arrays mu, alpha of one shape."""
    i = np.clip(np.asarray(mu) * _TABLE_N - 0.5, 0, _TABLE_N - 1)
    j = np.clip(np.asarray(alpha) * _TABLE_N - 0.5, 0, _TABLE_N - 1)
    i0, j0 = np.floor(i).astype(np.intp), np.floor(j).astype(np.intp)
    i1, j1 = np.minimum(i0 + 1, _TABLE_N - 1), np.minimum(j0 + 1, _TABLE_N - 1)
    fi, fj = i - i0, j - j0
    return ((1 - fi) * (1 - fj) * table[i0, j0] + fi * (1 - fj) * table[i1, j0]
            + (1 - fi) * fj * table[i0, j1] + fi * fj * table[i1, j1])


def loss_rows(alpha):
    """(k, n_mu) float32 rows of 1 − E₁(μ) at each α (k,), interpolated in α: a block then needs
    only a 1D lookup in μ per element (``lookup_rows``)."""
    j = np.clip(np.asarray(alpha) * _TABLE_N - 0.5, 0, _TABLE_N - 1)
    j0 = np.floor(j).astype(np.intp)
    j1 = np.minimum(j0 + 1, _TABLE_N - 1)
    f = (j - j0)[:, None]
    return ((1 - f) * (1 - _E1[:, j0].T) + f * (1 - _E1[:, j1].T)).astype(np.float32)


def lookup_rows(rows, mu):
    """Linear interpolation of per-receiver tables rows (b, n_mu) at cosines mu (b, l)."""
    i = np.clip(mu * np.float32(_TABLE_N) - np.float32(0.5), 0, _TABLE_N - 1.001)
    i0 = i.astype(np.int32)
    f = i - i0
    i0 += (np.arange(len(rows), dtype=np.int32) * _TABLE_N)[:, None]
    flat = rows.reshape(-1)
    lo = flat.take(i0)
    return lo + (flat.take(i0 + 1) - lo) * f


def average_albedo(alpha):
    """E_avg(α) = 2 ∫ E₁(μ) μ dμ."""
    j = np.clip(np.asarray(alpha) * _TABLE_N - 0.5, 0, _TABLE_N - 1)
    return np.interp(j, np.arange(_TABLE_N), _EAVG)


def multiple_scattering(f0, alpha):
    """(F_ms (k, 3), E_avg (k,)): the Kulla–Conty lobe's Fresnel factor and average albedo,
    F_avg = (20 F0 + 1)/21 (Schlick's hemispherical average)."""
    e_avg = average_albedo(alpha)
    f_avg = (20 * f0 + 1) / 21
    f_ms = f_avg * f_avg * e_avg[:, None] / (1 - f_avg * (1 - e_avg[:, None]))
    return f_ms, e_avg


def directional_albedo(mu, alpha, f0):
    """E(μ_o) (k, 3) of the single-scattering lobe for cosines mu (k,), alpha (k,), f0 (k, 3)."""
    return np.clip(f0 * _lookup(_A, mu, alpha)[:, None] + _lookup(_B, mu, alpha)[:, None], 0.0, 1.0)


def receiver_parameters(base, metallic, roughness, f0_dielectric, mu_o):
    """Per receiver (k): diffuse reflectance ρ_d (k, 3), glossy F0 (k, 3), α (k,). A receiver
    without a lobe (metallic 0 and F0 0) gets F0 = 0 and ρ_d = ρ."""
    base = np.asarray(base, np.float64)
    m = np.clip(np.asarray(metallic, np.float64), 0, 1)[:, None]
    f0 = (1 - m) * np.asarray(f0_dielectric, np.float64)[:, None] + m * base
    alpha = np.maximum(np.clip(np.asarray(roughness, np.float64), 0, 1) ** 2, ALPHA_MIN)
    glossy = np.any(f0 > 0, axis=1)
    e = np.zeros_like(f0)
    if np.any(glossy):
        mu = np.clip(mu_o[glossy], 0, 1)
        f_ms, _ = multiple_scattering(f0[glossy], alpha[glossy])
        e[glossy] = directional_albedo(mu, alpha[glossy], f0[glossy]) + f_ms * (1 - _lookup(_E1, mu, alpha[glossy]))[:, None]
    diffuse = (1 - m) * base * np.clip(1 - e, 0, 1)
    return diffuse, np.where(glossy[:, None], f0, 0.0), alpha


def lobe_terms(g, w, d2, normal, view, diffuse, f0, alpha):
    """Split a block's elements into scalar weights × receiver colours.

    g: (b, l) geometry term (with cos θ_i, no BRDF); w: three (b, l) toward-light vector
    components, d2 (b, l) their squared lengths; normal, view: (b, 3) unit; diffuse, f0: (b, 3);
    alpha (b,).
    Returns [(weight (b, l) float32, colour (b, 3) float64), ...] with
    f·g = Σ weight ⊗ colour: the Lambert term (g, ρ_d/π) and, for glossy receivers,
    (g·D·Vis·(1 − s), F0), (g·D·Vis·s, 1) with s = (1 − ω_o·h)⁵, and the multiple-scattering term
    (g·(1 − E₁(μ_i)), F_ms (1 − E₁(μ_o)) / (π (1 − E_avg)))."""
    terms = [(g, diffuse / np.pi)]
    rows = np.flatnonzero(np.any(f0 > 0, axis=1))
    if not len(rows):
        return terms
    inv_d = 1 / np.sqrt(np.maximum(d2[rows], np.float32(1e-30)))
    lx, ly, lz = (c[rows] * inv_d for c in w)
    v = view[rows].astype(np.float32)
    n = normal[rows].astype(np.float32)
    hx, hy, hz = lx + v[:, 0:1], ly + v[:, 1:2], lz + v[:, 2:3]
    hn = np.sqrt(hx * hx + hy * hy + hz * hz)
    hn = np.where(hn > 0, 1 / np.maximum(hn, 1e-30), 0)
    hx, hy, hz = hx * hn, hy * hn, hz * hn
    n_dot_h = np.clip(hx * n[:, 0:1] + hy * n[:, 1:2] + hz * n[:, 2:3], 0, 1)
    n_dot_l = np.clip(lx * n[:, 0:1] + ly * n[:, 1:2] + lz * n[:, 2:3], 0, 1)
    n_dot_v = np.clip(np.sum(v * n, 1), 1e-4, 1)[:, None]
    v_dot_h = np.clip(hx * v[:, 0:1] + hy * v[:, 1:2] + hz * v[:, 2:3], 0, 1)
    a = alpha[rows].astype(np.float32)[:, None]
    k = ggx_d(n_dot_h, a) * smith_vis(n_dot_l, n_dot_v, a)
    s = (1 - v_dot_h) ** 5
    spec = np.zeros_like(g)
    fres = np.zeros_like(g)
    gk = g[rows] * k
    spec[rows] = gk * (1 - s)
    fres[rows] = gk * s
    spec[~np.isfinite(spec)] = 0
    fres[~np.isfinite(fres)] = 0
    white = np.zeros_like(f0)
    white[rows] = 1.0
    terms.append((spec, f0))
    terms.append((fres, white))
    al = alpha[rows].astype(np.float64)
    f_ms, e_avg = multiple_scattering(f0[rows], al)
    ms_w = np.zeros_like(g)
    ms_w[rows] = g[rows] * lookup_rows(loss_rows(al), n_dot_l)
    ms_c = np.zeros_like(f0)
    ms_c[rows] = f_ms * ((1 - _lookup(_E1, n_dot_v[:, 0], al)) / (np.pi * np.maximum(1 - e_avg, 1e-6)))[:, None]
    terms.append((ms_w, ms_c))
    return terms
