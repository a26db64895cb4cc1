#!/usr/bin/env python3
"""Fit the linearly transformed cosines (Heitz, Dupuy, Hill and Neubelt 2016) of RowCol's GGX lobe.

The lobe is core/brdf.py's single-scattering isotropic GGX without Fresnel, f(ω_i) cos θ_i =
D(h) · Vis(ω_i, ω_o) · cos θ_i (``brdf.ggx_d``, the height-correlated ``brdf.smith_vis``), seen
from ω_o = (sin θ_o, 0, cos θ_o). Normalised by its albedo E (its integral over the hemisphere),
it is approximated by the distribution

    D_o(ω) = D_cos(M⁻¹ω / |M⁻¹ω|) · |det M⁻¹| / |M⁻¹ω|³,   D_cos(ω) = max(0, z)/π,

with M = [X Y Z] · [[m11, 0, m13], [0, m22, 0], [0, 0, 1]]: Z the lobe's mean direction, X = Y × Z,
Y = (0, 1, 0) (Heitz et al.'s parametrisation). Each table cell minimises, by Nelder–Mead warm
started from its neighbour, Heitz et al.'s error ∫ |f/E − D_o|³ / (p_f + p_o) estimated on two
stratified sample sets, one drawn from the lobe's visible normals (Heitz 2018) and one from D_o.

Table: roughness r = i/(N − 1) (α = max(r², brdf.ALPHA_MIN)), and x = j/(N − 1) with cos θ_o =
1 − x² (θ_o at most 1.57 rad), as Heitz et al.'s. Each cell stores M⁻¹ (the same sparsity,
[[a, 0, b], [0, c, 0], [d, 0, e]]) divided by c, as (a, b, d, e): shape (N, N, 4) float64, written
to core/ltc_ggx.npy (read by core/ltc.py, which interpolates the entries bilinearly).

Usage: python tools/fit_ltc.py [--size 64] [--samples 32] [--out core/ltc_ggx.npy]
numpy only, deterministic (no random numbers). About 2-4 minutes on one core at the defaults.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from core.brdf import ALPHA_MIN, ggx_d, smith_vis  # noqa: E402

THETA_MAX = 1.57


def grid(q):
    """Stratified (q², 2) points in [0, 1)² (cell centres)."""
    u = (np.arange(q) + 0.5) / q
    a, b = np.meshgrid(u, u, indexing="ij")
    return a.reshape(-1), b.reshape(-1)


def lobe(wi, wo, alpha):
    """f cos θ_i = D Vis cos θ_i (k,) at unit directions wi (k, 3) for the view wo (3,)."""
    h = wi + wo
    h /= np.maximum(np.linalg.norm(h, axis=1, keepdims=True), 1e-30)
    cos_i = wi[:, 2]
    sin2 = h[:, 0] ** 2 + h[:, 1] ** 2
    val = ggx_d(h[:, 2], alpha, sin2) * smith_vis(np.maximum(cos_i, 0), wo[2], alpha) * cos_i
    return np.where((cos_i > 0) & (h[:, 2] > 0), val, 0.0)


def _lambda(alpha, cos):
    cos = np.clip(cos, 1e-12, 1)
    return 0.5 * (np.sqrt(1 + alpha * alpha * (1 / (cos * cos) - 1)) - 1)


def sample_vndf(wo, alpha, u1, u2):
    """Reflected directions (k, 3) of GGX visible normals (Heitz 2018) and their pdf (k,)."""
    vh = np.array([alpha * wo[0], alpha * wo[1], wo[2]])
    vh /= np.linalg.norm(vh)
    t1 = np.array([0.0, 1.0, 0.0]) if vh[0] >= 0 else np.array([0.0, -1.0, 0.0])
    t2 = np.cross(vh, t1)
    r, phi = np.sqrt(u1), 2 * np.pi * u2
    p1, p2 = r * np.cos(phi), r * np.sin(phi)
    s = 0.5 * (1 + vh[2])
    p2 = (1 - s) * np.sqrt(np.maximum(1 - p1 * p1, 0)) + s * p2
    p3 = np.sqrt(np.maximum(1 - p1 * p1 - p2 * p2, 0))
    nh = p1[:, None] * t1 + p2[:, None] * t2 + p3[:, None] * vh
    h = np.stack([alpha * nh[:, 0], alpha * nh[:, 1], np.maximum(nh[:, 2], 0)], 1)
    h /= np.maximum(np.linalg.norm(h, axis=1, keepdims=True), 1e-30)
    c = h @ wo
    wi = 2 * c[:, None] * h - wo
    g1 = 1 / (1 + _lambda(alpha, wo[2]))
    sin2 = h[:, 0] ** 2 + h[:, 1] ** 2
    pdf = g1 * ggx_d(h[:, 2], alpha, sin2) / (4 * wo[2])
    return wi, pdf


def matrix(params, frame, isotropic):
    m11, m22, m13 = (params[0], params[0], 0.0) if isotropic else params
    m = np.array([[max(m11, 1e-7), 0, m13], [0, max(m22, 1e-7), 0], [0, 0, 1.0]])
    return frame @ m


def ltc_eval(wi, minv, det_inv):
    lo = wi @ minv.T
    ln = np.linalg.norm(lo, axis=1)
    return np.maximum(lo[:, 2] / ln, 0) / np.pi * det_inv / ln ** 3


def ltc_sample(m, u1, u2):
    r, phi = np.sqrt(u1), 2 * np.pi * u2
    w = np.stack([r * np.cos(phi), r * np.sin(phi), np.sqrt(np.maximum(1 - u1, 0))], 1)
    w = w @ m.T
    return w / np.linalg.norm(w, axis=1, keepdims=True)


class Cell:
    """One (α, θ_o) configuration: the lobe's samples, albedo and mean direction."""

    def __init__(self, alpha, theta, q):
        self.alpha = alpha
        self.wo = np.array([np.sin(theta), 0.0, np.cos(theta)])
        self.u = grid(q)
        wi, pdf = sample_vndf(self.wo, alpha, *grid(4 * q))
        w = np.where(pdf > 0, lobe(wi, self.wo, alpha) / np.maximum(pdf, 1e-300), 0)
        self.albedo = float(np.mean(w))
        mean = np.mean(wi * w[:, None], axis=0)
        z = np.array([mean[0], 0.0, mean[2]])
        z /= np.linalg.norm(z)
        self.frame = np.stack([np.array([z[2], 0, -z[0]]), np.array([0, 1.0, 0]), z], 1)
        self.wi_f, self.pdf_f = sample_vndf(self.wo, alpha, *self.u)
        self.f_f = lobe(self.wi_f, self.wo, alpha) / self.albedo

    def error(self, m):
        minv = np.linalg.inv(m)
        det_inv = abs(np.linalg.det(minv))
        wi_o = ltc_sample(m, *self.u)
        p_o = ltc_eval(wi_o, minv, det_inv)
        f_o = lobe(wi_o, self.wo, self.alpha) / self.albedo
        p_of = ltc_eval(self.wi_f, minv, det_inv)
        p_fo = np.zeros_like(p_o)  # the visible-normal pdf of LTC samples: D_v / (4 o·h)
        h = wi_o + self.wo
        h /= np.maximum(np.linalg.norm(h, axis=1, keepdims=True), 1e-30)
        ok = (h[:, 2] > 0) & (wi_o[:, 2] > 0)
        g1 = 1 / (1 + _lambda(self.alpha, self.wo[2]))
        p_fo[ok] = g1 * ggx_d(h[ok, 2], self.alpha, h[ok, 0] ** 2 + h[ok, 1] ** 2) / (4 * self.wo[2])
        e1 = np.abs(f_o - p_o) ** 3 / np.maximum(p_o + p_fo, 1e-300)
        e2 = np.abs(self.f_f - p_of) ** 3 / np.maximum(self.pdf_f + p_of, 1e-300)
        e2 = np.where(self.pdf_f > 0, e2, 0)
        return float(np.mean(e1) + np.mean(e2))


def nelder_mead(fn, x0, step, iterations=400, tol=1e-7):
    """Minimise fn from x0 (d,) with an initial simplex of edge ``step``."""
    d = len(x0)
    pts = [np.asarray(x0, np.float64)] + [np.asarray(x0, np.float64) + step * np.eye(d)[k] for k in range(d)]
    vals = [fn(p) for p in pts]
    for _ in range(iterations):
        order = np.argsort(vals)
        pts, vals = [pts[k] for k in order], [vals[k] for k in order]
        if abs(vals[-1] - vals[0]) <= tol * (abs(vals[0]) + 1e-30):
            break
        centre = np.mean(pts[:-1], axis=0)
        xr = centre + (centre - pts[-1])
        fr = fn(xr)
        if fr < vals[0]:
            xe = centre + 2 * (centre - pts[-1])
            fe = fn(xe)
            pts[-1], vals[-1] = (xe, fe) if fe < fr else (xr, fr)
        elif fr < vals[-2]:
            pts[-1], vals[-1] = xr, fr
        else:
            xc = centre + 0.5 * (pts[-1] - centre) if fr >= vals[-1] else centre + 0.5 * (xr - centre)
            fc = fn(xc)
            if fc < min(fr, vals[-1]):
                pts[-1], vals[-1] = xc, fc
            else:
                for k in range(1, d + 1):
                    pts[k] = pts[0] + 0.5 * (pts[k] - pts[0])
                    vals[k] = fn(pts[k])
    k = int(np.argmin(vals))
    return pts[k], vals[k]


def fit(n=64, q=32, log=print):
    table = np.zeros((n, n, 4))
    start = None
    t0 = time.perf_counter()
    for i in range(n - 1, -1, -1):  # rough to smooth, each warm started from its neighbour
        alpha = max((i / (n - 1)) ** 2, ALPHA_MIN)
        x = None
        for j in range(n):
            xj = j / (n - 1)
            theta = min(THETA_MAX, np.arccos(1 - xj * xj))
            cell = Cell(alpha, theta, q)
            iso = j == 0
            if iso:
                x0 = np.array([alpha]) if start is None else np.array([start])
            else:
                x0 = np.array([x[0], x[0], 0.0]) if len(x) == 1 else x
            best, err = nelder_mead(lambda p: cell.error(matrix(p, cell.frame, iso)), x0,
                                    0.05 * max(alpha, 0.01))
            if iso:
                start = best[0]
            x = best
            m = matrix(best, cell.frame, iso)
            minv = np.linalg.inv(m)
            minv /= minv[1, 1]
            table[i, j] = minv[0, 0], minv[0, 2], minv[2, 0], minv[2, 2]
        log(f"r = {i / (n - 1):.3f}: α = {alpha:.4f}, error at grazing {err:.3e} ({time.perf_counter() - t0:.0f} s)")
    return table


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--size", type=int, default=64)
    ap.add_argument("--samples", type=int, default=32, help="stratified samples per axis of each set")
    ap.add_argument("--out", type=Path, default=ROOT / "core" / "ltc_ggx.npy")
    args = ap.parse_args(argv)
    table = fit(args.size, args.samples)
    np.save(args.out, table)
    print(f"wrote {args.out} {table.shape}")


if __name__ == "__main__":
    main()
