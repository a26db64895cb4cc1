"""Receiver BRDFs: Cycles' Principled BSDF (Blender 4+, as Blender 5.3's Cycles builds it, multiscatter
GGX) for direct light.

A receiver with base colour ρ, metallic m, roughness r (α = r²), dielectric F0 f0 (Principled's
((ior − 1)/(ior + 1))² · 2 · Specular IOR Level), specular tint t and an optional coat (weight w_c,
roughness r_c, IOR η_c, tint t_c) reflects what Cycles' closures do, top to bottom, each layer
leaving a weight W (RGB, 1 at the top) to those below:

    f = w_c S_c D_c Vis_c F_d(c; η_c)                 coat:      W ← W (1 − w_c (1 − t_c^d (1 − F̄_c)))
      + m W S_m D Vis F82(c; ρ, t)                   metal:     W ← W (1 − m)
      + W S_d D Vis (f0t + (1 − f0t) s(c))           specular:  W ← W (1 − T_d max_rgb F̄_d)
      + ρ W / π                                      diffuse

with c = h·ω_o, all of S, T, F̄ functions of the view cosine μ_o:

- D the GGX distribution, Vis = G₂/(4 cos θ_i cos θ_o) the height-correlated Smith term.
- Specular: Cycles' "generalized Schlick" on the real Fresnel curve. η = ior_from_F0(f0) (so that
  F(1) = f0), F_d(c; η) the unpolarised dielectric Fresnel, s(c) = (F_d(c; η) − f0)/(1 − f0), the
  tinted F0 f0t = f0 · t. (Not Schlick's (1 − c)⁵: for η = 1.5, F_d is 27 % above it at 60°.)
- Metal: F82-tint, F82 = ρ + (1 − ρ)(1 − c)⁵ − b c (1 − c)⁶, b from the tint (0 for white).
- Multiple scattering (Cycles' ``microfacet_ggx_preserve_energy``): each GGX closure is scaled by
  S = 1 + F_ms (1 − E)/E, E(r, μ_o) the lobe's albedo without Fresnel, E_avg(r) its cosine-weighted
  mean, F_ms = F_ss E_avg / (1 − F_ss (1 − E_avg)), F_ss the hemispherical mean of the Fresnel term
  (Kulla–Conty's fit for the dielectric, (20 F0 + 1)/21 − b/126 for F82). The lobe keeps its
  single-scattering shape (no separable extra lobe); a white metal reflects everything.
- Layering (Cycles' ``closure_layering_weight``, per channel): a GGX layer reflects T F̄ of what
  reaches it, with the darkening T = E + F_ms (1 − E) and F̄ = F0 + (1 − F0) s̄, s̄(r, μ_o, η) the
  mean of s over the visible normals whose reflection is above the horizon. The coat's layer is its
  F̄_c alone, and it tints what it lets through by t_c^d, d = η_c/√(η_c² − 1 + μ_o²) the path length
  of the refracted view ray in the coat.

E, E_avg and s̄ are tabulated at import on the nodes of Cycles' tables (r, √μ_o, z = √((η − 1)/
(η + 1)), 32 each) by quadrature over the visible normals (Heitz 2018), and read with Cycles'
clamped multilinear interpolation, so that even the interpolation errors are Cycles'. Run on the
nodes of Cycles' earlier tables (linear in μ, 16-node s̄), the same quadrature matches those to
< 10⁻³; the renders in tests/addon/test_cycles_principled.py match Cycles 5.3 to < 10⁻³.

Not modelled: sheen (its albedo is a table fitted to a volumetric model; with Sheen Weight 0,
Blender's default, it does not exist), transmission, subsurface, thin film, anisotropy, the
Oren–Nayar diffuse (Diffuse Roughness > 0); α is at least ``ALPHA_MIN``.

Rows of the matrix need f per (gather point, light) element; ``lobe_terms`` returns it as a sum of
(b, l) scalar weights times per-receiver RGB colours so the solvers can keep their matrix products.
``receiver_parameters`` folds everything that depends on the receiver and its view direction alone
(closure weights, S, layering) into a per-receiver lobe descriptor of ``LOBE_WIDTH`` columns (what
the gather points carry as "f0"; all zero = no glossy lobe):

    [0:3] colour of D·Vis            [3:6] of D·Vis·(1 − c)⁵     [6:9] of D·Vis·s(c; η)
    [9:12] of D·Vis·c(1 − c)⁶        [12] η of the specular (0: none)
    [13] coat weight w_c S_c         [14] coat α                  [15] coat η_c

A (k, 3) colour instead (the former layout) is read as the Schlick F0 of a metal.
"""
from __future__ import annotations

import numpy as np

ALPHA_MIN = 1e-3
LOBE_WIDTH = 16
_C1, _C5, _CS, _C82 = slice(0, 3), slice(3, 6), slice(6, 9), slice(9, 12)
_ETA, _COAT_W, _COAT_ALPHA, _COAT_ETA = 12, 13, 14, 15
WEIGHT_CUTOFF = 1e-5  # Cycles' CLOSURE_WEIGHT_CUTOFF: lighter closures are not set up
_N = 32  # nodes per axis of Cycles' tables (ggx_E, ggx_Eavg, ggx_gen_schlick_ior_s)


# -- microfacet terms --------------------------------------------------------------------------------

def ggx_d(n_dot_h, alpha, sin2=None):
    """GGX normal distribution D(h) [1/sr]; sin2 = sin²θ_h if known (computed without the
    cancellation in 1 − cos²θ_h, which float32 cannot resolve for a smooth surface's peak)."""
    a2 = alpha * alpha
    if sin2 is None:
        sin2 = 1 - n_dot_h * n_dot_h
    t = sin2 + a2 * n_dot_h * n_dot_h
    return a2 / (np.pi * t * t)


def smith_vis(n_dot_l, n_dot_v, alpha):
    """Height-correlated Smith visibility G₂ / (4 n·l n·v)."""
    a2 = alpha * alpha
    gv = n_dot_l * np.sqrt(a2 + (1 - a2) * n_dot_v * n_dot_v)
    gl = n_dot_v * np.sqrt(a2 + (1 - a2) * n_dot_l * n_dot_l)
    return 0.5 / np.maximum(gv + gl, 1e-12)


def fresnel_dielectric(cos, eta):
    """Unpolarised Fresnel reflectance of a dielectric of relative IOR eta ≥ 1 at cosines cos."""
    cos = np.abs(cos)
    g2 = eta * eta - 1 + cos * cos
    g = np.sqrt(np.maximum(g2, 0))
    plus, minus = g + cos, g - cos  # each once (the same values as written out twice)
    a = minus / np.maximum(plus, 1e-30)
    b = (cos * plus - 1) / (cos * minus + 1)
    return np.where(g2 > 0, 0.5 * a * a * (1 + b * b), 1.0)


def f0_from_ior(eta):
    return ((eta - 1) / (eta + 1)) ** 2


def ior_from_f0(f0):
    """The IOR whose normal-incidence reflectance is f0 (clamped to 0.99, as Cycles does)."""
    s = np.sqrt(np.clip(f0, 0.0, 0.99))
    return (1 + s) / (1 - s)


def dielectric_fss(eta):
    """F_ss = ∫ 2 cos F_d(cos; η) dcos for η ≥ 1: Kulla & Conty's fit, which Cycles uses."""
    return (eta - 1) / (4.08567 + 1.00071 * eta)


def _lambda(a2, cos):
    cos = np.clip(cos, 1e-12, 1.0)
    return 0.5 * (np.sqrt(1 + a2 * np.maximum(1 / (cos * cos) - 1, 0)) - 1)


# -- tables ------------------------------------------------------------------------------------------

def _visible_normals(mu, alpha, n=32, k=3):
    """Quadrature over the GGX visible normals (Heitz 2018) seen from cosines mu (m,): returns
    (c = ω_o·h, n·ω_i of the reflected direction, weight), each (m, q), weights summing to 1. The
    disk's radius² is stretched toward the rim (where GGX's long tail lies), the azimuth covers
    the half disk with t_x ≥ 0 (the other half is its mirror image)."""
    t = (np.arange(2 * n) + 0.5) / (2 * n)
    u = 1 - (1 - t) ** k
    phi = (np.arange(n // 2) + 0.5) / (n // 2) * np.pi - np.pi / 2
    uu, pp = (a.reshape(-1) for a in np.meshgrid(u, phi))
    wq = np.broadcast_to(k * (1 - t) ** (k - 1), (n // 2, 2 * n)).reshape(-1)
    wq = wq / wq.sum()
    tx, ty = np.sqrt(uu) * np.cos(pp), np.sqrt(uu) * np.sin(pp)
    mu = np.asarray(mu, np.float64)[:, None]
    sin_o = np.sqrt(1 - mu * mu)
    # the view stretched to the unit-roughness configuration, in the x–z plane
    wx, wz = alpha * sin_o, mu
    wn = np.sqrt(wx * wx + wz * wz)
    wx, wz = wx / wn, wz / wn
    # basis: T1 = y, T2 = w × T1 = (−w_z, 0, w_x) (Heitz: T1 = (−w_y, w_x, 0)/|…|, up to its sign)
    s = 0.5 * (1 + wz)
    ty = (1 - s) * np.sqrt(np.maximum(1 - tx * tx, 0)) + s * ty
    tz = np.sqrt(np.maximum(1 - tx * tx - ty * ty, 0))
    hx = -ty * wz + tz * wx
    hy = np.broadcast_to(tx, hx.shape)
    hz = ty * wx + tz * wz
    hx, hy, hz = alpha * hx, alpha * hy, np.maximum(hz, 0)
    hn = np.sqrt(hx * hx + hy * hy + hz * hz)
    hx, hz = hx / hn, hz / hn
    c = hx * sin_o + hz * mu
    return c, 2 * c * hz - mu, wq


def _node(i, n, lo=1e-4, hi=1.0):
    return min(max(i / (n - 1), lo), hi)


def _tables():
    """E (r, y), E_avg (r,), the Schlick split A, B (r, y) of E (E with Schlick's F of F0 is
    F0·A + B) and s̄ (r, y, z), on Cycles' nodes: r, y, z = i/(n − 1) clamped to [10⁻⁴, 1] (z to
    0.99), μ = y², η = ior_from_F0(z⁴)."""
    mu_n = np.array([_node(j, _N) for j in range(_N)]) ** 2
    gl_x, gl_w = np.polynomial.legendre.leggauss(24)
    mu_avg = 0.5 * (gl_x + 1)
    mu = np.concatenate([mu_n, mu_avg])
    eta_s = ior_from_f0(np.array([_node(k, _N, hi=0.99) for k in range(_N)]) ** 4)
    f0_s = f0_from_ior(eta_s)
    # s(c) on a fine grid of c, read back with linear interpolation (a two-bin histogram of c)
    bins = 2048
    cb = np.arange(bins + 1) / bins
    s_curve = np.clip((fresnel_dielectric(cb[:, None], eta_s) - f0_s) / (1 - f0_s), 0, 1)  # (bins + 1, z)
    A = np.zeros((_N, _N))
    B = np.zeros((_N, _N))
    e_avg = np.zeros(_N)
    hist = np.zeros((_N, _N, bins + 1))
    for i in range(_N):
        a = _node(i, _N) ** 2
        c, nl, wq = _visible_normals(mu, a)
        lv = _lambda(a * a, mu[:, None])
        valid = nl > 0
        w = np.where(valid, (1 + lv) / (1 + lv + _lambda(a * a, nl)), 0.0) * wq
        c = np.clip(c, 0, 1)
        s5 = (1 - c) ** 5
        A[i] = np.sum(w * (1 - s5), 1)[:_N]
        B[i] = np.sum(w * s5, 1)[:_N]
        e_avg[i] = np.sum(gl_w * mu_avg * np.sum(w, 1)[_N:])  # ∫ 2 μ E dμ over [0, 1]
        x = c[:_N] * bins
        k0 = np.minimum(x.astype(np.intp), bins - 1)
        f = x - k0
        wv = np.where(valid[:_N], wq, 0.0)
        rows = np.arange(_N)[:, None] * (bins + 1)
        flat = np.bincount((rows + k0).ravel(), (wv * (1 - f)).ravel(), _N * (bins + 1))
        flat += np.bincount((rows + k0 + 1).ravel(), (wv * f).ravel(), _N * (bins + 1))
        hist[i] = flat.reshape(_N, bins + 1)
    return A + B, e_avg, A, B, hist @ s_curve


_E, _EAVG, _A, _B, _S = _tables()


def _axis(x, n):
    """Cycles' lookup_table_read along one axis: (lower node, upper node, fraction)."""
    x = np.clip(np.asarray(x, np.float64), 0.0, 1.0) * (n - 1)
    i0 = np.minimum(x.astype(np.intp), n - 1)
    return i0, np.minimum(i0 + 1, n - 1), x - i0


def _read(table, *coords):
    """Multilinear read of a table of nodes at coordinates in [0, 1] (arrays of one shape), as
    Cycles' lookup_table_read_2D/3D."""
    axes = [_axis(x, n) for x, n in zip(coords, table.shape)]
    out = 0.0
    for corner in np.ndindex(*(2,) * len(axes)):
        index = tuple(ax[c] for ax, c in zip(axes, corner))
        weight = np.prod([ax[2] if c else 1 - ax[2] for ax, c in zip(axes, corner)], axis=0)
        out = out + weight * table[index]
    return out


def albedo(roughness, mu):
    """E(μ): directional albedo of the GGX lobe without Fresnel (Cycles' ggx_E)."""
    return _read(_E, roughness, np.sqrt(np.maximum(mu, 0)))


def mean_albedo(roughness):
    """E_avg = ∫ 2 μ E(μ) dμ (Cycles' ggx_Eavg)."""
    i0, i1, f = _axis(roughness, _N)
    return (1 - f) * _EAVG[i0] + f * _EAVG[i1]


def fresnel_mean(roughness, mu, eta):
    """s̄: the mean of s(c) = (F_d(c; η) − F0)/(1 − F0) over the visible normals seen from μ (Cycles'
    ggx_gen_schlick_ior_s), so that F̄ = F0 + (1 − F0) s̄ estimates the lobe's Fresnel."""
    z = np.sqrt(np.abs((eta - 1) / (eta + 1)))
    return _read(_S, roughness, np.sqrt(np.maximum(mu, 0)), z)


def energy_terms(roughness, mu, fss):
    """(S, T) per receiver: the multiscatter scale S = 1 + F_ms (1 − E)/E of a GGX closure's
    single-scattering BSDF and its darkening T = E + F_ms (1 − E), for the Fresnel mean fss
    (k, 3) (Cycles' microfacet_ggx_preserve_energy)."""
    e = np.maximum(albedo(roughness, mu), 1e-6)[:, None]
    e_avg = mean_albedo(roughness)[:, None]
    f_ms = fss * e_avg / (1 - fss * (1 - e_avg))
    return 1 + f_ms * (1 - e) / e, e + f_ms * (1 - e)


# -- the receiver model ------------------------------------------------------------------------------

def _column(x, k, default):
    if x is None:
        return np.full(k, float(default))
    return np.broadcast_to(np.asarray(x, np.float64), (k,)).copy()


def _colour(x, k, default):
    """(k, 3) from None (the default), a scalar, an RGB (3,), a grey per receiver (k,) or (k, 3)."""
    if x is None:
        return np.full((k, 3), float(default))
    x = np.asarray(x, np.float64)
    if x.ndim == 1 and x.shape != (3,):
        x = x[:, None]
    return np.broadcast_to(x, (k, 3)).copy()


def f82_b(f0, tint):
    """F82-tint's b for F0 (k, 3) and tint (k, 3): F82(acos 1/7) = Schlick(acos 1/7) · tint."""
    f = 6.0 / 7.0
    f5 = f ** 5
    return (f0 + (1 - f0) * f5) * (7.0 / (f5 * f)) * (1 - tint)


def receiver_parameters(base, metallic, roughness, f0_dielectric, mu_o, specular_tint=None,
                        coat_weight=None, coat_roughness=None, coat_ior=None, coat_tint=None):
    """Per receiver (k): diffuse reflectance ρ_d (k, 3), lobe descriptor (k, LOBE_WIDTH) (see the
    module docstring; all zero without a glossy lobe), GGX α (k,).

    base (k, 3); metallic, roughness, f0_dielectric (k,); mu_o (k,) cosine of the view direction;
    optional Principled inputs (None: Blender's defaults, i.e. white tints and no coat):
    specular_tint (k, 3), coat_weight, coat_roughness, coat_ior (k,), coat_tint (k, 3)."""
    base = np.maximum(np.asarray(base, np.float64), 0.0)
    k = len(base)
    m = np.clip(_column(metallic, k, 0), 0, 1)
    rough = np.clip(_column(roughness, k, 0.5), 0, 1)
    f0d = np.clip(_column(f0_dielectric, k, 0), 0, 1)
    mu = np.clip(np.asarray(mu_o, np.float64), 0, 1)
    tint = np.maximum(_colour(specular_tint, k, 1), 0)
    alpha = np.maximum(rough ** 2, ALPHA_MIN)
    lobe = np.zeros((k, LOBE_WIDTH))
    weight = np.ones((k, 3))  # closure weight left for the layers below

    cw = np.maximum(_column(coat_weight, k, 0), 0)
    coat = np.flatnonzero(cw > WEIGHT_CUTOFF)
    if len(coat):
        rc = np.clip(_column(coat_roughness, k, 0.03), 0, 1)[coat]
        eta_c = np.maximum(_column(coat_ior, k, 1.5), 1)[coat]
        fss = dielectric_fss(eta_c)[:, None]
        scale, _ = energy_terms(rc, mu[coat], fss)
        albedo_c = f0_from_ior(eta_c) + (1 - f0_from_ior(eta_c)) * fresnel_mean(rc, mu[coat], eta_c)
        w = cw[coat]
        lobe[coat, _COAT_W] = w * scale[:, 0]
        lobe[coat, _COAT_ALPHA] = np.maximum(rc ** 2, ALPHA_MIN)
        lobe[coat, _COAT_ETA] = eta_c
        # what the coat lets through, tinted along the refracted view ray (bsdf_coat_setup)
        ct = np.maximum(_colour(coat_tint, k, 1)[coat], 0)
        depth = eta_c / np.sqrt(eta_c ** 2 - (1 - mu[coat] ** 2))
        through = ct ** depth[:, None] * (1 - albedo_c)[:, None]
        weight[coat] *= np.clip(1 - w[:, None] * (1 - through), 0, 1)

    metal = np.flatnonzero(m * weight.max(axis=1) > WEIGHT_CUTOFF)
    if len(metal):
        f0 = np.minimum(base[metal], 1)
        b = f82_b(f0, np.minimum(tint[metal], 1))
        scale, _ = energy_terms(rough[metal], mu[metal], f0 + (1 - f0) / 21 - b / 126)
        w = m[metal, None] * weight[metal] * scale
        lobe[metal, _C1] += w * f0
        lobe[metal, _C5] += w * (1 - f0)
        lobe[metal, _C82] -= w * b
        weight[metal] *= (1 - m[metal])[:, None]

    diel = np.flatnonzero((f0d > 0) & (weight.max(axis=1) > WEIGHT_CUTOFF))
    if len(diel):
        eta = ior_from_f0(f0d[diel])
        f0r = f0_from_ior(eta)
        f0t = np.clip(f0d[diel, None] * tint[diel], 0, 1)
        s_avg = np.clip((dielectric_fss(eta) - f0r) / (1 - f0r), 0, 1)[:, None]
        scale, dark = energy_terms(rough[diel], mu[diel], f0t + (1 - f0t) * s_avg)
        f_est = f0t + (1 - f0t) * fresnel_mean(rough[diel], mu[diel], eta)[:, None]
        w = weight[diel] * scale
        lobe[diel, _C1] += w * f0t
        lobe[diel, _CS] += w * (1 - f0t)
        lobe[diel, _ETA] = eta
        weight[diel] *= np.clip(1 - dark * np.max(f_est, axis=1)[:, None], 0, 1)

    diffuse = base * weight
    return diffuse, lobe, alpha


def _schlick_lobe(f0, alpha, mu):
    """The descriptor of a bare Schlick F0 colour (the former layout): a metal of that colour."""
    lobe = np.zeros((len(f0), LOBE_WIDTH))
    rows = np.flatnonzero(np.any(f0 > 0, axis=1))
    if len(rows):
        r = np.sqrt(np.asarray(alpha, np.float64)[rows])
        scale, _ = energy_terms(r, mu[rows], f0[rows] + (1 - f0[rows]) / 21)
        lobe[rows, _C1] = scale * f0[rows]
        lobe[rows, _C5] = scale * (1 - f0[rows])
    return lobe


def lobe_terms(g, w, d2, normal, view, diffuse, f0, alpha):
    """Split a block's elements into scalar weights × receiver colours.

    g: (b, l) geometry term (with cos θ_i, no BRDF); w: three (b, l) toward-light vector
    components, d2 (b, l) their squared lengths; normal, view: (b, 3) unit; diffuse (b, 3); f0:
    (b, LOBE_WIDTH) lobe descriptors from ``receiver_parameters`` (or (b, 3) Schlick F0 colours);
    alpha (b,).
    Returns [(weight (b, l) float32, colour (b, 3) float64), ...] with f·g = Σ weight ⊗ colour:
    the Lambert term (g, ρ_d/π) and, for glossy receivers, g·D·Vis times 1, (1 − c)⁵, s(c; η) and
    c(1 − c)⁶ with the descriptor's colours, and g·D_c·Vis_c·F_d(c; η_c) for a coat (c = h·ω_o;
    each term only when some receiver of the block has it)."""
    terms = [(g, diffuse / np.pi)]
    f0 = np.asarray(f0, np.float64)
    rows = np.flatnonzero(np.any(f0 > 0, axis=1))
    if not len(rows):
        return terms
    v = view[rows].astype(np.float32)
    n = normal[rows].astype(np.float32)
    n_dot_v = np.clip(np.sum(v * n, 1), 1e-4, 1)[:, None]
    lobe = f0[rows]
    if lobe.shape[1] == 3:
        lobe = _schlick_lobe(lobe, np.asarray(alpha)[rows], n_dot_v[:, 0].astype(np.float64))
    every = len(rows) == len(g)  # all receivers glossy: the block's own arrays, no gathers or scatters

    def part(x):
        return x if every else x[rows]
    inv_d = 1 / np.sqrt(np.maximum(part(d2), np.float32(1e-30)))
    lx, ly, lz = (part(c) * inv_d for c in w)
    hx, hy, hz = lx + v[:, 0:1], ly + v[:, 1:2], lz + v[:, 2:3]
    hn = np.sqrt(hx * hx + hy * hy + hz * hz)
    hn = np.where(hn > 0, 1 / np.maximum(hn, 1e-30), 0)
    hx, hy, hz = hx * hn, hy * hn, hz * hn
    n_dot_h = np.clip(hx * n[:, 0:1] + hy * n[:, 1:2] + hz * n[:, 2:3], 0, 1)
    sin2_h = ((hy * n[:, 2:3] - hz * n[:, 1:2]) ** 2 + (hz * n[:, 0:1] - hx * n[:, 2:3]) ** 2
              + (hx * n[:, 1:2] - hy * n[:, 0:1]) ** 2)  # |h × n|²
    n_dot_l = np.clip(lx * n[:, 0:1] + ly * n[:, 1:2] + lz * n[:, 2:3], 0, 1)
    v_dot_h = np.clip(hx * v[:, 0:1] + hy * v[:, 1:2] + hz * v[:, 2:3], 0, 1)
    gr = part(g)

    def term(weight, colour):
        """weight: a new array of this function's own (the D·Vis one is reused by the later terms
        after its non-finite elements are zeroed in place: 0 · x is then 0 or non-finite, zeroed
        again, as x times the non-finite element was), so no copy is made where every is set."""
        if every:
            full = weight
        else:
            full = np.zeros_like(g)
            full[rows] = weight
        if not np.isfinite(np.add.reduce(full, axis=None)):  # a NaN or ±∞ element (or a sum past float32)
            full[~np.isfinite(full)] = 0
        out = np.zeros_like(diffuse, dtype=np.float64)
        out[rows] = colour
        terms.append((full, out))

    base = np.any(lobe[:, :_ETA] != 0)
    if base:
        a = alpha[rows].astype(np.float32)[:, None]
        gk = gr * ggx_d(n_dot_h, a, sin2_h) * smith_vis(n_dot_l, n_dot_v, a)
        term(gk, lobe[:, _C1])
        one_minus = 1 - v_dot_h
        if np.any(lobe[:, _C5] != 0) or np.any(lobe[:, _C82] != 0):
            s5 = one_minus ** 5
            if np.any(lobe[:, _C5] != 0):
                term(gk * s5, lobe[:, _C5])
            if np.any(lobe[:, _C82] != 0):
                term(gk * (s5 * one_minus * v_dot_h), lobe[:, _C82])
        if np.any(lobe[:, _CS] != 0):
            eta = np.maximum(lobe[:, _ETA], 1).astype(np.float32)[:, None]
            f0r = f0_from_ior(eta)
            s = np.clip((fresnel_dielectric(v_dot_h, eta) - f0r) / np.maximum(1 - f0r, 1e-6), 0, 1)
            term(gk * s, lobe[:, _CS])
    if np.any(lobe[:, _COAT_W] > 0):
        a = np.maximum(lobe[:, _COAT_ALPHA], ALPHA_MIN).astype(np.float32)[:, None]
        eta = np.maximum(lobe[:, _COAT_ETA], 1).astype(np.float32)[:, None]
        fc = fresnel_dielectric(v_dot_h, eta)
        term(gr * ggx_d(n_dot_h, a, sin2_h) * smith_vis(n_dot_l, n_dot_v, a) * fc,
             np.repeat(lobe[:, _COAT_W:_COAT_W + 1], 3, axis=1))
    return terms


def lobe_term_names(f0):
    """The names of the terms ``lobe_terms`` returns for descriptors f0 (b, LOBE_WIDTH) (or (b, 3)
    Schlick colours), in its order: "lambert", then of the base lobe "d" (D·Vis), "schlick"
    ((1 − c)⁵), "f82" (c(1 − c)⁶), "real" (s(c; η)), then "coat"."""
    f0 = np.asarray(f0, np.float64)
    names = ["lambert"]
    rows = np.any(f0 > 0, axis=1)
    if not np.any(rows):
        return names
    if f0.shape[1] == 3:  # _schlick_lobe: C1, and C5 where F0 < 1
        return names + ["d"] + (["schlick"] if np.any(f0[rows] < 1) else [])
    lobe = f0[rows]
    if np.any(lobe[:, :_ETA] != 0):
        names.append("d")
        if np.any(lobe[:, _C5] != 0):
            names.append("schlick")
        if np.any(lobe[:, _C82] != 0):
            names.append("f82")
        if np.any(lobe[:, _CS] != 0):
            names.append("real")
    if np.any(lobe[:, _COAT_W] > 0):
        names.append("coat")
    return names


def specular_eta(f0):
    """η (b,) of the dielectric specular of descriptors f0 (b, LOBE_WIDTH) (0: none)."""
    return np.asarray(f0, np.float64)[:, _ETA]


def lobe_rows(f0):
    """(has_base (b,) bool: a base GGX lobe, coat α (b,): 0 without a coat) of a block's lobe
    descriptors f0 (b, LOBE_WIDTH) (or (b, 3) Schlick colours, which have no coat)."""
    f0 = np.asarray(f0, np.float64)
    if f0.shape[1] == 3:
        return np.any(f0 > 0, axis=1), np.zeros(len(f0))
    return np.any(f0[:, :_ETA] != 0, axis=1), np.where(f0[:, _COAT_W] > 0, f0[:, _COAT_ALPHA], 0.0)


def fresnel_s(c, eta):
    """s(c; η) = (F_d(c; η) − F0)/(1 − F0) clipped to [0, 1] (``lobe_terms``'s specular factor)."""
    eta = np.maximum(eta, 1)
    f0r = f0_from_ior(eta)
    return np.clip((fresnel_dielectric(c, eta) - f0r) / np.maximum(1 - f0r, 1e-6), 0, 1)


# -- single-lobe helpers (Schlick F0) ----------------------------------------------------------------

def directional_albedo(mu, alpha, f0):
    """E(μ_o) (k, 3) of the single-scattering GGX lobe with Schlick's Fresnel of F0 f0 (k, 3), for
    cosines mu (k,) and alpha (k,): F0·A + B."""
    r = np.sqrt(np.asarray(alpha, np.float64))
    y = np.sqrt(np.maximum(mu, 0))
    return np.clip(f0 * _read(_A, r, y)[:, None] + _read(_B, r, y)[:, None], 0.0, 1.0)


def average_albedo(alpha):
    """E_avg(α) = 2 ∫ E(μ) μ dμ of the lobe without Fresnel."""
    return mean_albedo(np.sqrt(np.asarray(alpha, np.float64)))


def multiple_scattering(f0, alpha):
    """(F_ms (k, 3), E_avg (k,)) of Cycles' multiscatter scaling for Schlick's F0 f0 (k, 3):
    F_ss = F0 + (1 − F0)/21 (Schlick's hemispherical mean), F_ms = F_ss E_avg / (1 − F_ss (1 − E_avg))."""
    e_avg = average_albedo(alpha)
    f_ss = f0 + (1 - f0) / 21
    return f_ss * e_avg[:, None] / (1 - f_ss * (1 - e_avg[:, None])), e_avg


def loss_rows(alpha):
    """(k, 32) float32 rows of 1 − E(μ) (the lobe's single-scattering loss without Fresnel) at each
    α (k,), on the nodes of √μ: a block then needs only a 1D lookup per element (``lookup_rows``)."""
    r = np.sqrt(np.asarray(alpha, np.float64))
    y = np.arange(_N) / (_N - 1)
    return (1 - _read(_E, np.repeat(r, _N), np.tile(y, len(r)))).reshape(len(r), _N).astype(np.float32)


def lookup_rows(rows, mu):
    """Linear interpolation of per-receiver rows (b, 32) from ``loss_rows`` at cosines mu (b, l)."""
    y = np.sqrt(np.clip(mu, 0, 1)) * np.float32(_N - 1)
    i0 = np.minimum(y.astype(np.int32), _N - 2)
    f = y - i0
    i0 += (np.arange(len(rows), dtype=np.int32) * _N)[:, None]
    flat = rows.reshape(-1)
    lo = flat.take(i0)
    return lo + (flat.take(i0 + 1) - lo) * f
