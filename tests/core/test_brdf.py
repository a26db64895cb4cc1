"""core.brdf: its tables against brute-force quadrature, its lobe terms against the Principled
formula written out per element, and energy: a white furnace reflects (almost exactly) what it
receives, and no material reflects more (issue 10)."""
import numpy as np
import pytest

from core import brdf

RNG = np.random.default_rng(7)


def _ggx_single_albedo(mu, alpha, n=1200):
    """E(μ) = ∫ D G₂ / (4 μ) dω_l of the textbook GGX lobe by a (cos θ_l, φ) grid."""
    v = np.array([np.sqrt(1 - mu * mu), 0.0, mu])
    ct = (np.arange(n) + 0.5) / n
    ph = (np.arange(n) + 0.5) / n * 2 * np.pi
    c, p = (a.reshape(-1) for a in np.meshgrid(ct, ph))
    s = np.sqrt(1 - c * c)
    h = np.stack([s * np.cos(p), s * np.sin(p), c], 1) + v
    h /= np.linalg.norm(h, axis=1, keepdims=True)
    a2 = alpha * alpha
    d = a2 / (np.pi * ((a2 - 1) * h[:, 2] ** 2 + 1) ** 2)
    lam = lambda x: 0.5 * (np.sqrt(1 + a2 * (1 / x ** 2 - 1)) - 1)
    return np.sum(d / (1 + lam(c) + lam(mu)) / (4 * mu)) / n * (2 * np.pi / n)


@pytest.mark.parametrize("i,j", [(16, 16), (24, 8), (10, 28), (31, 31), (20, 3)])
def test_albedo_table_matches_quadrature(i, j):
    # table nodes: roughness i/31, μ = (j/31)² (Cycles' ggx_E layout); roughness ≥ 0.3 so that the
    # grid resolves the lobe
    r, mu = i / 31, (j / 31) ** 2
    assert abs(brdf.albedo(np.array([r]), np.array([mu]))[0] - _ggx_single_albedo(mu, r * r)) < 2e-3


def test_mean_albedo_is_the_cosine_weighted_mean():
    x, w = np.polynomial.legendre.leggauss(64)
    mu = 0.5 * (x + 1)
    for r in (0.2, 0.5, 0.9):
        e = brdf.albedo(np.full(len(mu), r), mu)
        assert abs(brdf.mean_albedo(np.array([r]))[0] - np.sum(w * mu * e)) < 3e-3


@pytest.mark.parametrize("i,j,k", [(16, 10, 20), (8, 20, 12), (24, 4, 27)])
def test_fresnel_mean_table_matches_quadrature(i, j, k):
    # s̄ = mean of s(ω_o·h) = (F(ω_o·h) − F0)/(1 − F0) over the visible normals whose reflection is
    # above the horizon; here by a grid over h on the hemisphere, weighted by G₁(ω_o) (ω_o·h)⁺ D / μ
    r, mu, z = i / 31, (j / 31) ** 2, k / 31
    eta = brdf.ior_from_f0(z ** 4)
    a2 = (r * r) ** 2
    v = np.array([np.sqrt(1 - mu * mu), 0.0, mu])
    n = 1500
    ct = (np.arange(n) + 0.5) / n
    ph = (np.arange(n) + 0.5) / n * 2 * np.pi
    c, p = (a.reshape(-1) for a in np.meshgrid(ct, ph))
    s = np.sqrt(1 - c * c)
    h = np.stack([s * np.cos(p), s * np.sin(p), c], 1)
    vh = h @ v
    lz = 2 * vh * c - mu
    d = a2 / (np.pi * ((a2 - 1) * c ** 2 + 1) ** 2)
    g1 = 1 / (1 + 0.5 * (np.sqrt(1 + a2 * (1 / mu ** 2 - 1)) - 1))
    w = np.where((vh > 0) & (lz > 0), g1 * vh * d / mu, 0) / n * (2 * np.pi / n)
    f0 = brdf.f0_from_ior(eta)
    sv = np.clip((brdf.fresnel_dielectric(np.clip(vh, 0, 1), eta) - f0) / (1 - f0), 0, 1)
    expected = np.sum(w * sv)
    got = brdf.fresnel_mean(np.array([r]), np.array([mu]), np.array([eta]))[0]
    assert abs(got - expected) < 2e-3, (got, expected)


def test_fresnel_dielectric_textbook_values():
    # normal incidence ((η − 1)/(η + 1))², grazing 1, Brewster's angle: only s-polarised light
    assert brdf.fresnel_dielectric(np.array(1.0), 1.5) == pytest.approx(0.04)
    assert brdf.fresnel_dielectric(np.array(0.0), 1.5) == pytest.approx(1.0)
    cb = np.cos(np.arctan(1.5))
    sin_t = np.sin(np.arctan(1.5)) / 1.5
    rs = ((cb - 1.5 * np.sqrt(1 - sin_t ** 2)) / (cb + 1.5 * np.sqrt(1 - sin_t ** 2))) ** 2
    assert brdf.fresnel_dielectric(np.array(cb), 1.5) == pytest.approx(rs / 2, rel=1e-6)


def test_f82_tint():
    # F82-tint (Kutz et al.): Schlick's curve times the tint at cos θ = 1/7, Schlick's at 0 and 1
    f0, tint = np.array([[0.9, 0.6, 0.3]]), np.array([[0.5, 0.8, 1.0]])
    b = brdf.f82_b(f0, tint)

    def f82(c):
        return f0 + (1 - f0) * (1 - c) ** 5 - b * c * (1 - c) ** 6
    np.testing.assert_allclose(f82(1 / 7), (f0 + (1 - f0) * (6 / 7) ** 5) * tint, rtol=1e-12)
    np.testing.assert_allclose(f82(1.0), f0)
    np.testing.assert_allclose(f82(0.0), 1.0)


def test_lambert_receiver_has_no_lobe():
    base = RNG.uniform(0, 1, (5, 3))
    diffuse, lobe, _ = brdf.receiver_parameters(base, np.zeros(5), np.full(5, 0.5), np.zeros(5), RNG.uniform(0, 1, 5))
    np.testing.assert_array_equal(diffuse, base)
    assert lobe.shape == (5, brdf.LOBE_WIDTH) and not np.any(lobe)


def _directions(b, nl):
    """Unit view (b, 3) and light (b, nl, 3) directions above a plane of normal +z."""
    def unit(x):
        return x / np.linalg.norm(x, axis=-1, keepdims=True)
    view = unit(RNG.normal(size=(b, 3)) * [1, 1, 0] + [0, 0, 1] * RNG.uniform(0.05, 1.5, (b, 1)))
    light = unit(RNG.normal(size=(b, nl, 3)) * [1, 1, 0] + [0, 0, 1] * RNG.uniform(0.05, 1.5, (b, nl, 1)))
    return view, light


def _terms_sum(terms, b, nl):
    return sum(w.astype(np.float64)[:, :, None] * c[:, None, :] for w, c in terms).reshape(b, nl, 3)


def test_lobe_terms_are_the_principled_formula():
    # receivers with every part of the model (coat, tinted specular, F82 metal, mixed metallic),
    # evaluated per element with the formula of the module docstring (closure weights written
    # out again here from the documented layering rules) against lobe_terms' sum of products
    b, nl = 6, 40
    base = RNG.uniform(0.05, 1, (b, 3))
    m = np.array([0.0, 1.0, 0.5, 0.0, 0.3, 1.0])
    rough = np.array([0.5, 0.3, 0.7, 0.2, 0.9, 0.45])
    f0d = np.array([0.04, 0.04, 0.02, 0.11, 0.3, 0.0])
    tint = np.where(np.arange(b)[:, None] % 2, RNG.uniform(0.2, 1, (b, 3)), 1.0)
    cw = np.array([0.0, 0.0, 0.7, 1.0, 0.0, 0.4])
    cr, ci = np.array([0.1, 0.1, 0.25, 0.05, 0.1, 0.6]), np.array([1.5, 1.5, 1.4, 1.8, 1.5, 2.0])
    ct = np.array([[1, 1, 1], [1, 1, 1], [0.9, 0.5, 0.2], [1, 1, 1], [1, 1, 1], [0.6, 0.8, 1.0]])
    view, light = _directions(b, nl)
    mu = view[:, 2]
    diffuse, lobe, alpha = brdf.receiver_parameters(base, m, rough, f0d, mu, specular_tint=tint, coat_weight=cw,
                                                    coat_roughness=cr, coat_ior=ci, coat_tint=ct)
    cos_l = light[..., 2]
    g = (cos_l * RNG.uniform(0.5, 2, (b, nl))).astype(np.float32)  # any positive geometry term
    d2 = RNG.uniform(0.5, 4, (b, nl)).astype(np.float32)
    w = [light[..., i] * np.sqrt(d2) for i in range(3)]
    normal = np.tile(np.float32([0, 0, 1]), (b, 1))
    got = _terms_sum(brdf.lobe_terms(g, w, d2, normal, view.astype(np.float32), diffuse, lobe,
                                     alpha.astype(np.float32)), b, nl)

    h = view[:, None, :] + light
    h /= np.linalg.norm(h, axis=-1, keepdims=True)
    c = np.sum(h * view[:, None, :], -1)

    def ggx(a):
        return brdf.ggx_d(h[..., 2], a) * brdf.smith_vis(cos_l, mu[:, None], a)

    def scale_dark(r, fss):
        e, e_avg = brdf.albedo(np.array([r]), np.array([mu_i]))[0], brdf.mean_albedo(np.array([r]))[0]
        f_ms = fss * e_avg / (1 - fss * (1 - e_avg))
        return 1 + f_ms * (1 - e) / e, e + f_ms * (1 - e)

    expected = np.zeros((b, nl, 3))
    for i in range(b):
        mu_i = mu[i]
        weight = np.ones(3)
        f = np.zeros((nl, 3))
        if cw[i] > 0:
            sc, _ = scale_dark(cr[i], brdf.dielectric_fss(ci[i]))
            f += (cw[i] * sc * ggx(cr[i] ** 2)[i] * brdf.fresnel_dielectric(c[i], ci[i]))[:, None]
            fc0 = brdf.f0_from_ior(ci[i])
            albedo = fc0 + (1 - fc0) * brdf.fresnel_mean(np.array([cr[i]]), np.array([mu_i]), np.array([ci[i]]))[0]
            tint_v = ct[i] ** (ci[i] / np.sqrt(ci[i] ** 2 - (1 - mu_i ** 2)))
            weight *= np.clip(1 - cw[i] * (1 - tint_v * (1 - albedo)), 0, 1)
        if m[i] > 0:
            rho = np.minimum(base[i], 1)
            bb = brdf.f82_b(rho, np.minimum(tint[i], 1))
            sc, _ = scale_dark(rough[i], rho + (1 - rho) / 21 - bb / 126)
            s = (1 - c[i])[:, None]
            f82 = rho + (1 - rho) * s ** 5 - bb * c[i][:, None] * s ** 6
            f += m[i] * weight * sc * ggx(rough[i] ** 2)[i][:, None] * f82
            weight = weight * (1 - m[i])
        if f0d[i] > 0 and weight.max() > 0:
            eta = brdf.ior_from_f0(f0d[i])
            f0 = brdf.f0_from_ior(eta)
            f0t = np.clip(f0d[i] * tint[i], 0, 1)
            s_avg = (brdf.dielectric_fss(eta) - f0) / (1 - f0)
            sc, dark = scale_dark(rough[i], f0t + (1 - f0t) * s_avg)
            s = np.clip((brdf.fresnel_dielectric(c[i], eta) - f0) / (1 - f0), 0, 1)[:, None]
            f += weight * sc * ggx(rough[i] ** 2)[i][:, None] * (f0t + (1 - f0t) * s)
            s_bar = brdf.fresnel_mean(np.array([rough[i]]), np.array([mu_i]), np.array([eta]))[0]
            weight = weight * np.clip(1 - dark * np.max(f0t + (1 - f0t) * s_bar), 0, 1)
        np.testing.assert_allclose(diffuse[i], base[i] * weight, rtol=1e-9)
        expected[i] = g[i][:, None] * (f + base[i] * weight / np.pi)
    np.testing.assert_allclose(got, expected, rtol=2e-4, atol=1e-7)


def test_lobe_terms_bit_for_bit_with_and_without_plain_receivers():
    """A block whose receivers are all glossy (its arrays used as they are) gives each receiver
    the weights it gets in a block with Lambert receivers too (gathered and scattered rows), bit
    for bit, and every term's weight is 0 (never NaN or ±∞) where an element's G is not finite."""
    b, nl = 5, 30
    view, light = _directions(b, nl)
    diffuse, lobe, alpha = brdf.receiver_parameters(RNG.uniform(0.05, 1, (b, 3)), [0, 1, 0.5, 0, 0.3],
                                                    [0.5, 0.3, 0.7, 0.2, 0.9], [0.04, 0.04, 0.02, 0.11, 0.0],
                                                    view[:, 2], specular_tint=RNG.uniform(0.2, 1, (b, 3)),
                                                    coat_weight=[0, 0, 0.7, 1, 0])
    g = (light[..., 2] * RNG.uniform(0.5, 2, (b, nl))).astype(np.float32)
    g[1, 3], g[2, 7], g[4, 0] = np.inf, np.nan, np.inf
    d2 = RNG.uniform(0.5, 4, (b, nl)).astype(np.float32)
    w = [(light[..., i] * np.sqrt(d2)).astype(np.float32) for i in range(3)]
    normal = np.tile(np.float32([0, 0, 1]), (b, 1))
    alpha = alpha.astype(np.float32)
    with np.errstate(invalid="ignore"):  # ∞ · 0 in the non-finite elements, zeroed after
        glossy = brdf.lobe_terms(g, w, d2, normal, view.astype(np.float32), diffuse, lobe, alpha)
    assert len(glossy) == 6  # Lambert, D·Vis, (1 − c)⁵, c(1 − c)⁶, s(c; η), coat

    def with_plain(x):  # each receiver twice, the copy made a Lambert one (no lobe) below
        return np.repeat(x, 2, axis=0)
    plain_lobe = np.repeat(lobe, 2, axis=0)
    plain_lobe[1::2] = 0
    with np.errstate(invalid="ignore"):
        mixed = brdf.lobe_terms(with_plain(g), [with_plain(c) for c in w], with_plain(d2), with_plain(normal),
                                with_plain(view.astype(np.float32)), with_plain(diffuse), plain_lobe,
                                with_plain(alpha))
    assert len(mixed) == len(glossy)
    for (wa, ca), (wb, cb) in zip(glossy[1:], mixed[1:]):
        np.testing.assert_array_equal(wa, wb[0::2])
        assert not np.any(wb[1::2]) and not np.any(cb[1::2])
        np.testing.assert_array_equal(ca, cb[0::2])
        assert np.all(np.isfinite(wa)) and wa[1, 3] == 0 and wa[2, 7] == 0 and wa[4, 0] == 0


def test_schlick_colour_layout_is_a_metal():
    # a (k, 3) F0 colour (the former layout) is read as a metal of that colour
    b, nl = 4, 16
    f0 = RNG.uniform(0.1, 1, (b, 3))
    view, light = _directions(b, nl)
    rough = np.full(b, 0.4)
    _, lobe, alpha = brdf.receiver_parameters(f0, np.ones(b), rough, np.zeros(b), view[:, 2])
    d2 = np.ones((b, nl), np.float32)
    g = light[..., 2].astype(np.float32)
    w = [light[..., i].astype(np.float32) for i in range(3)]
    args = (g, w, d2, np.tile(np.float32([0, 0, 1]), (b, 1)), view.astype(np.float32), np.zeros((b, 3)))
    a = alpha.astype(np.float32)
    np.testing.assert_allclose(_terms_sum(brdf.lobe_terms(*args, f0, a), b, nl),
                               _terms_sum(brdf.lobe_terms(*args, lobe, a), b, nl), rtol=1e-6)


def _albedo(base, metallic, rough, f0d, mu, n=256, **kw):
    """Directional albedo (3,) of one receiver seen at cosine mu: ρ_d plus its lobes integrated
    over light directions by a quadrature over half vectors distributed as D(h) cos θ_h."""
    diffuse, lobe, alpha = brdf.receiver_parameters(np.array([base], float), [metallic], [rough], [f0d],
                                                    np.array([mu]), **kw)
    a = float(alpha[0])
    u = (np.arange(n) + 0.5) / n
    ph = (np.arange(n) + 0.5) / n * 2 * np.pi
    uu, pp = (x.reshape(-1) for x in np.meshgrid(u, ph))
    ch = np.sqrt((1 - uu) / (1 + (a * a - 1) * uu))
    sh = np.sqrt(1 - ch * ch)
    h = np.stack([sh * np.cos(pp), sh * np.sin(pp), ch], 1)
    v = np.array([np.sqrt(1 - mu * mu), 0.0, mu])
    vh = h @ v
    light = 2 * vh[:, None] * h - v
    ok = (light[:, 2] > 0) & (vh > 0)
    g = np.where(ok, light[:, 2] * 4 * vh / (brdf.ggx_d(ch, a) * ch) / len(uu), 0)[None].astype(np.float32)
    w = [light[:, i][None].astype(np.float32) for i in range(3)]
    terms = brdf.lobe_terms(g, w, np.ones_like(w[0]), np.float32([[0, 0, 1]]), v[None].astype(np.float32),
                            diffuse, lobe, alpha.astype(np.float32))
    return diffuse[0] + sum(t.astype(np.float64).sum() * col[0] for t, col in terms[1:])


@pytest.mark.parametrize("rough", [0.1, 0.3, 0.6, 1.0])
@pytest.mark.parametrize("mu", [0.1, 0.4, 0.8, 1.0])
def test_white_furnace(rough, mu):
    # a white metal, and a dielectric whose F0 is 1, reflect everything: Cycles' multiscatter
    # scale 1/E(μ_o) gives back what single scattering loses (up to the interpolation of E between
    # its nodes, ≤ 0.7 % from μ = 0.1 up)
    np.testing.assert_allclose(_albedo([1.0] * 3, 1.0, rough, 0.04, mu), 1.0, atol=7e-3)
    np.testing.assert_allclose(_albedo([1.0] * 3, 0.0, rough, 1.0, mu), 1.0, atol=7e-3)


@pytest.mark.parametrize("rough", [0.05, 0.2, 0.5, 0.8, 1.0])
@pytest.mark.parametrize("f0", [0.02, 0.04, 0.11, 0.4])
def test_no_energy_is_created(rough, f0):
    # a white base under a dielectric specular layer (Cycles' layering: the base keeps
    # 1 − T(μ_o) F̄(μ_o)): the sum reflects at most what arrives. The budget is 0.5 % from μ = 0.1 up
    # and 1.5 % at the horizon, where E and s̄ change fastest between their table nodes (as in Cycles)
    for mu, budget in [(0.02, 0.015), (0.05, 0.015), (0.1, 0.005), (0.3, 0.005), (0.7, 0.005), (1.0, 0.005)]:
        assert np.all(_albedo([1.0] * 3, 0.0, rough, f0, mu) <= 1 + budget), (mu, budget)
    # with a coat on top, and with a metallic half
    for mu in (0.1, 0.5, 1.0):
        coat = dict(coat_weight=[1.0], coat_roughness=[rough], coat_ior=[1.5])
        assert np.all(_albedo([1.0] * 3, 0.0, rough, f0, mu, **coat) <= 1.005)
        assert np.all(_albedo([1.0] * 3, 0.5, rough, f0, mu) <= 1.005)


def test_default_material_albedo():
    # Blender's default material (base 0.8, roughness 0.5, F0 0.04) reflects a little more than
    # its base from any view: the diffuse loses what the 4 % specular layer reflects, and a little
    # more toward the horizon, where that layer's reflectance grows
    albedo = [_albedo([0.8] * 3, 0.0, 0.5, 0.04, mu)[0] for mu in (1.0, 0.5, 0.1)]
    assert 0.8 < albedo[0] < albedo[1] < albedo[2] < 0.86, albedo


def test_loss_rows_are_one_minus_the_albedo():
    alpha = np.array([0.04, 0.25, 0.8])
    mu = RNG.uniform(0, 1, (3, 20)).astype(np.float32)
    expected = 1 - brdf.albedo(np.repeat(np.sqrt(alpha), 20), mu.reshape(-1)).reshape(3, 20)
    np.testing.assert_allclose(brdf.lookup_rows(brdf.loss_rows(alpha), mu), expected, atol=1e-6)


def test_coat():
    base, mu = np.array([[0.2, 0.6, 0.9]]), np.array([0.7])
    args = (base, [0.0], [0.4], [0.04], mu)
    plain = brdf.receiver_parameters(*args)
    zero = brdf.receiver_parameters(*args, coat_weight=[0.0], coat_roughness=[0.1], coat_ior=[1.5])
    for a, b in zip(plain, zero):
        np.testing.assert_array_equal(a, b)
    coated = brdf.receiver_parameters(*args, coat_weight=[1.0], coat_roughness=[0.1], coat_ior=[1.5])
    tinted = brdf.receiver_parameters(*args, coat_weight=[1.0], coat_roughness=[0.1], coat_ior=[1.5],
                                      coat_tint=[[1.0, 0.5, 0.25]])
    assert np.all(coated[0] < plain[0]) and coated[1][0, 13] > 0
    ratio = tinted[0] / coated[0]  # tint^(1/cos θ_t) with θ_t the refracted view ray
    cos_t = np.sqrt(1 - (1 - 0.7 ** 2) / 1.5 ** 2)
    np.testing.assert_allclose(ratio[0], np.array([1.0, 0.5, 0.25]) ** (1 / cos_t), rtol=1e-9)
