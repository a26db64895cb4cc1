"""The unshadowed GGX light of analytic emitters by linearly transformed cosines (core/ltc.py).

The reference is dense quadrature of core/brdf.py's lobe f cos θ_i = D Vis cos θ_i over the
emitter, written here independently of core.ltc: Q² stratified directions drawn from the GGX
visible normals (Heitz 2018), each weighted by f cos θ_i / pdf (computed with brdf.ggx_d and
brdf.smith_vis), and kept where the ray hits the emitter. Over the whole hemisphere it reproduces
the lobe's albedo; its error at the emitter's edge is O(1/Q) of the part of the lobe the edge cuts.

Then the ratio estimator with a glossy receiver: unoccluded, brute force over the K samples of
an area light equals the LTC's light exactly (a white metal has F = 1); near a light it is close
to the quadrature where the samples alone are far off; MRCS stays unbiased against brute force.
"""
import numpy as np
import pytest

from core import brdf, ltc
from core.analytic import ELLIPSE, POLYGON, SKY, SPHERE, Emitters
from core.lights import LightSet

ROUGHNESS = [0.05, 0.1, 0.25, 0.5, 1.0]
Q = 512
# The fit's error, measured against the quadrature over the cases below (roughness 0.05–1): the
# LTC integral is within RTOL[case] of the reference plus ATOL of the lobe's albedo (where the
# emitter holds a sliver of the lobe). Measured worst: 1.8 % from above, 0.1 % in the near field,
# 36 % at grazing view (84°, roughness 0.5), 13 % for a light tilted across the horizon and 7.3 %
# for a sphere subtending 84° at 50° view (roughness 0.5; its 32-gon is 0.2 % of it): an LTC
# is a cosine lobe stretched by a 3 × 3 matrix and cannot follow the GGX lobe the horizon cuts.
# The renders correct that with their samples where they resolve the lobe (``matrix.glossy_factor``,
# test_glossy_light_matches_quadrature below).
RTOL = {"above": 0.03, "highlight": 0.03, "near field": 0.003, "grazing view": 0.4,
        "tilted across the horizon": 0.15, "sphere": 0.08}
ATOL = 0.005


# -- reference -------------------------------------------------------------------------------------

def _lambda(a, cos):
    cos = np.clip(cos, 1e-12, 1)
    return 0.5 * (np.sqrt(1 + a * a * (1 / (cos * cos) - 1)) - 1)


def lobe_quadrature(view, alpha, q=Q, with_cosine=False):
    """(directions (q², 3), weights (q²,)) in the receiver's frame (z = normal): ∫ f cos θ_i over a
    set ≈ Σ of the weights of its directions (the weights sum to the albedo); with_cosine: and
    c = h·ω_o (q²,) of each."""
    wo = np.asarray(view, np.float64)
    u = (np.arange(q) + 0.5) / q
    u1, u2 = (x.reshape(-1) for x in np.meshgrid(u, u, indexing="ij"))
    vh = np.array([alpha * wo[0], alpha * wo[1], wo[2]])
    vh /= np.linalg.norm(vh)
    lensq = vh[0] ** 2 + vh[1] ** 2
    t1 = np.array([-vh[1], vh[0], 0]) / np.sqrt(lensq) if lensq > 0 else np.array([1.0, 0, 0])
    t2 = np.cross(vh, t1)
    r, phi = np.sqrt(u1), 2 * np.pi * u2
    p1, p2 = r * np.cos(phi), r * np.sin(phi)
    s = 0.5 * (1 + vh[2])
    p2 = (1 - s) * np.sqrt(np.maximum(1 - p1 * p1, 0)) + s * p2
    p3 = np.sqrt(np.maximum(1 - p1 * p1 - p2 * p2, 0))
    nh = p1[:, None] * t1 + p2[:, None] * t2 + p3[:, None] * vh
    h = np.stack([alpha * nh[:, 0], alpha * nh[:, 1], np.maximum(nh[:, 2], 0)], 1)
    h /= np.linalg.norm(h, axis=1, keepdims=True)
    c = h @ wo
    wi = 2 * c[:, None] * h - wo
    pdf = brdf.ggx_d(h[:, 2], alpha, h[:, 0] ** 2 + h[:, 1] ** 2) / (4 * wo[2] * (1 + _lambda(alpha, wo[2])))
    f = brdf.ggx_d(h[:, 2], alpha, h[:, 0] ** 2 + h[:, 1] ** 2) * brdf.smith_vis(
        np.maximum(wi[:, 2], 0), wo[2], alpha) * wi[:, 2]
    w = np.where((wi[:, 2] > 0) & (pdf > 0), f / np.maximum(pdf, 1e-300), 0) / len(wi)
    if with_cosine:
        return wi, w, c
    return wi, w


def hits_parallelogram(x, d, centre, eu, ev, disk):
    """Rays x + t d (d (k, 3)) through the parallelogram (or the ellipse) centre + s eu + t ev,
    |s|, |t| ≤ 1 (s² + t² ≤ 1), seen from its front (−(eu × ev) side toward x)."""
    nrm = np.cross(eu, ev)
    if (centre - x) @ nrm <= 0:  # behind the light
        return np.zeros(len(d), bool)
    denom = d @ nrm
    with np.errstate(divide="ignore", invalid="ignore"):
        t = ((centre - x) @ nrm) / denom
    p = x + t[:, None] * d - centre
    s_, t_ = p @ eu / (eu @ eu), p @ ev / (ev @ ev)
    inside = (s_ * s_ + t_ * t_ <= 1) if disk else (np.abs(s_) <= 1) & (np.abs(t_) <= 1)
    return (t > 0) & inside


def reference(x, normal, view, alpha, hit, q=Q, fresnel=None):
    """∫ f F(c) cos θ_i over the directions hit(world directions (k, 3)) → bool (k,) from x
    (fresnel: F of c = h·ω_o, None: 1)."""
    n = np.asarray(normal, np.float64)
    frame = ltc.frames(n[None], np.asarray(view, np.float64)[None])[0]  # rows t1, t2, n
    local_view = frame @ view
    wi, w, c = lobe_quadrature(local_view, alpha, q, with_cosine=True)
    if fresnel is not None:
        w = w * fresnel(c)
    return float(np.sum(w[hit(wi @ frame)]))


# -- configurations --------------------------------------------------------------------------------

def tilt(deg):
    t = np.radians(deg)
    return np.array([[1, 0, 0], [0, np.cos(t), -np.sin(t)], [0, np.sin(t), np.cos(t)]])


def view_at(theta_deg, phi_deg=0.0):
    t, p = np.radians(theta_deg), np.radians(phi_deg)
    return np.array([np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.cos(t)])


# (name, light centre, rotation, receiver x, view): a 1 × 1 light facing down (−z) unless tilted
CASES = {
    "above": (np.array([0.0, 0.0, 1.0]), np.eye(3), np.array([0.3, -0.2, 0.0]), view_at(30, 200)),
    "highlight": (np.array([0.0, 0.0, 0.5]), np.eye(3), np.array([0.0, -0.4, 0.0]), view_at(38.7, 270)),
    "near field": (np.array([0.0, 0.0, 1e-3]), np.eye(3), np.array([0.1, 0.2, 0.0]), view_at(45, 120)),
    "grazing view": (np.array([0.0, 0.0, 0.3]), np.eye(3), np.array([0.0, -1.2, 0.0]), view_at(84, 270)),
    "tilted across the horizon": (np.array([0.0, 0.6, 0.2]), tilt(-70), np.array([0.0, 0.0, 0.0]),
                                  view_at(60, 270)),
}


def rectangle(centre, rot, sx=1.0, sy=1.0):
    eu, ev = rot[:, 0] * sx / 2, rot[:, 1] * sy / 2
    corners = np.array([centre - eu - ev, centre + eu - ev, centre + eu + ev, centre - eu + ev])
    # wound clockwise seen from +rot z: the triangles' normal, their emitting side, is −rot z
    tri = np.array([[corners[0], corners[2], corners[1]], [corners[0], corners[3], corners[2]]])
    return eu, ev, tri


def polygon_emitter(tri):
    return Emitters.make(POLYGON, [1.0], LightSet.empty(), [0, 0], triangles=tri, tri_start=[0, len(tri)])


def ltc_value(em, x, normal, view, alpha):
    lobes = ltc.Lobes.fit(np.asarray(normal, float)[None], np.asarray(view, float)[None], np.array([alpha]))
    return ltc.glossy_irradiance(em, [0], x[None], lobes)[0, 0]


def assert_within_fit(got, ref, alpha, view, case):
    e = brdf.albedo(np.sqrt(alpha), view[2])
    assert abs(got - ref) <= RTOL[case] * ref + ATOL * e, (got, ref, (got - ref) / max(ref, 1e-30))


def test_quadrature_reproduces_the_albedo():
    for r in ROUGHNESS:
        for mu in (1.0, 0.5, 0.1):
            v = np.array([np.sqrt(1 - mu * mu), 0, mu])
            _, w = lobe_quadrature(v, max(r * r, brdf.ALPHA_MIN), 256)
            assert abs(w.sum() - brdf.albedo(r, mu)) < 2e-3


@pytest.mark.parametrize("r", ROUGHNESS)
@pytest.mark.parametrize("case", list(CASES))
def test_rectangle_matches_quadrature(case, r):
    centre, rot, x, view = CASES[case]
    eu, ev, tri = rectangle(centre, rot)
    alpha = max(r * r, brdf.ALPHA_MIN)
    normal = np.array([0, 0, 1.0])
    ref = reference(x, normal, view, alpha, lambda d: hits_parallelogram(x, d, centre, eu, ev, False))
    got = ltc_value(polygon_emitter(tri), x, normal, view, alpha)
    assert ref > 0 or r < 0.1  # from above, a smooth lobe misses the light altogether
    assert_within_fit(got, ref, alpha, view, case)


@pytest.mark.parametrize("r", ROUGHNESS)
@pytest.mark.parametrize("case", ["above", "near field", "grazing view", "tilted across the horizon"])
def test_disk_matches_quadrature(case, r):
    centre, rot, x, view = CASES[case]
    eu, ev = rot[:, 0] * 0.6, rot[:, 1] * 0.6
    em = Emitters.make(ELLIPSE, [1.0], LightSet.empty(), [0, 0], centre=[centre], axis_u=[eu], axis_v=[ev],
                       normal=[-rot[:, 2]], radius=[0.6])
    alpha = max(r * r, brdf.ALPHA_MIN)
    normal = np.array([0, 0, 1.0])
    ref = reference(x, normal, view, alpha, lambda d: hits_parallelogram(x, d, centre, eu, ev, True))
    assert_within_fit(ltc_value(em, x, normal, view, alpha), ref, alpha, view, case)


@pytest.mark.parametrize("r", ROUGHNESS)
@pytest.mark.parametrize("d", [2.0, 0.201], ids=["far", "near"])
def test_sphere_matches_quadrature(d, r):
    centre, radius = np.array([0.0, 0.3, d]), 0.2
    x, view, normal = np.zeros(3), view_at(50, 270), np.array([0, 0, 1.0])
    em = Emitters.make(SPHERE, [1.0], LightSet.empty(), [0, 0], centre=[centre], radius=[radius])
    axis = centre / np.linalg.norm(centre)
    cos_half = np.sqrt(1 - (radius / np.linalg.norm(centre)) ** 2)
    alpha = max(r * r, brdf.ALPHA_MIN)
    ref = reference(x, normal, view, alpha, lambda w: w @ axis >= cos_half)
    assert_within_fit(ltc_value(em, x, normal, view, alpha), ref, alpha, view, "sphere")


def test_whole_hemisphere_is_the_albedo():
    """A uniform sky, and a huge light 1e-3 of its size above the receiver, hold the whole lobe: E."""
    sky = Emitters.make(SKY, [1.0], LightSet.empty(), [0, 0])
    big = polygon_emitter(rectangle(np.array([0, 0, 1.0]), np.eye(3), 1e3, 1e3)[2])
    for r in ROUGHNESS:
        for mu in (1.0, 0.3, 0.05):
            v = np.array([np.sqrt(1 - mu * mu), 0, mu])
            e = brdf.albedo(r, mu)
            a = max(r * r, brdf.ALPHA_MIN)
            assert ltc_value(sky, np.zeros(3), [0, 0, 1], v, a) == pytest.approx(e, rel=1e-12)
            assert ltc_value(big, np.zeros(3), [0, 0, 1], v, a) == pytest.approx(e, rel=5e-3)  # 0.1° of sky left


def test_behind_a_one_sided_light_is_dark():
    _, _, tri = rectangle(np.array([0, 0, -0.5]), np.eye(3))  # facing down, the receiver above it
    assert ltc_value(polygon_emitter(tri), np.zeros(3), [0, 0, 1], view_at(20), 0.25) == 0.0


def test_clipping_keeps_the_area_above_the_horizon():
    rng = np.random.default_rng(1)
    v = rng.normal(size=(500, 3, 3))
    out = ltc.clip_upper(v)
    assert np.all(out[..., 2] >= -1e-12)

    def area(t):
        return 0.5 * np.linalg.norm(np.cross(t[..., 1, :] - t[..., 0, :], t[..., 2, :] - t[..., 0, :]), axis=-1)

    # the clipped area equals a fine Monte Carlo estimate of the part above z = 0
    u = rng.random((4000, 2))
    u = np.where(u.sum(1, keepdims=True) > 1, 1 - u, u)
    a, b, c = v[:, None, 0], v[:, None, 1], v[:, None, 2]
    pts = a + u[None, :, :1] * (b - a) + u[None, :, 1:] * (c - a)
    frac = np.mean(pts[..., 2] >= 0, axis=1)
    np.testing.assert_allclose(area(out).sum(1), frac * area(v), atol=0.03 * area(v).max())


# -- the ratio estimator with glossy receivers ----------------------------------------------------

def glossy_plane(area_lights, roughness, metallic=1.0, base=1.0, f0=0.0, res=16, size=2.0, **extra):
    """A plane of one Principled material seen obliquely (views 35–65° from its normal)."""
    from core import shapes
    from core.scene import Camera, Materials, Scene
    v, t = shapes.plane(size)
    mats = Materials([[base] * 3], [[0, 0, 0]], ["glossy"], roughness=[roughness], metallic=[metallic],
                     specular_f0=[f0], **extra)
    return Scene(vertices=v, triangles=t, materials=mats, area_lights=area_lights,
                 camera=Camera.look_at([0, -2.2, 2.2], [0, 0, 0], fov_y=0.7), resolution=(res, res))


def square_light(h, size=1.0, power=40.0, rotation=np.eye(3), at=(0.0, 0.0)):
    from core.scene import AREA_SQUARE, AreaLights
    m = np.eye(4)
    m[:3, :3] = rotation
    m[:3, 3] = [at[0], at[1], h]
    return AreaLights(matrix=[m], shape=[AREA_SQUARE], size=[[size, size]], power=[[power] * 3])


def light_radiance(power, size):
    return power / (np.pi * size * size)


@pytest.mark.parametrize("r", [0.1, 0.5])
def test_unoccluded_glossy_equals_its_exact_light(r):
    """A white metal (F = 1, its multiscatter scale S in the descriptor's first colour): brute
    force over 16 samples gives S · U_s at every gather point, U_s = max(0, U_ltc + w (D_s − S_ltc))
    with the LTC's light U_ltc and the samples' sums D_s of D·Vis and S_ltc of the LTC, summed here
    over the light set directly."""
    from core import matrix

    from scenes import Prepared
    s = Prepared(glossy_plane(square_light(0.3), r), budget=16)
    gp, lights = s.gp, s.lights
    lobes = ltc.Lobes.fit(gp.normal, gp.view, gp.alpha)
    U = ltc.glossy_irradiance(lights.emitters, [0], gp.position, lobes)[:, 0]
    g, seg = matrix.geometry_term(gp.position, gp.normal, lights.plain(), exact=False)
    lum = lights.intensity @ np.array([0.2126, 0.7152, 0.0722])
    D = (g * ltc.lobe_values(seg.w, seg.d2, gp.normal, gp.view, gp.alpha)).astype(np.float64) @ lum
    S = (g * lobes.density(seg.w, seg.d2)).astype(np.float64) @ lum
    with np.errstate(divide="ignore", invalid="ignore"):
        w = np.nan_to_num(np.clip(1 - np.abs(S / U - 1) / ltc.CONTROL_WIDTH, 0, 1))
    expected = gp.f0[:, 0] * np.maximum(U + w * (D - S), 0)
    assert expected.max() > 0 and 0 < np.mean(w) < 1  # some points trust the samples, some the fit
    np.testing.assert_allclose(s.reference[:, 0], expected, rtol=2e-4, atol=1e-6 * expected.max())


# (roughness, light centre, rotation, light size, camera eye, tolerance on the lit gather points'
# relative L2); "dielectric" cases: a black Principled dielectric (F0 0.04) instead of white metal
LIT = {
    "r=0.1 5 cm under": (0.1, (0, 0, 0.05), np.eye(3), 1.0, (0, -2.2, 2.2), 0.005),
    "r=0.3 5 cm under": (0.3, (0, 0, 0.05), np.eye(3), 1.0, (0, -2.2, 2.2), 0.02),
    "r=0.3 1 cm under": (0.3, (0, 0, 0.01), np.eye(3), 1.0, (0, -2.2, 2.2), 0.01),
    "r=0.3 grazing view": (0.3, (0, 1.0, 0.3), tilt(-60), 0.5, (0, -2.5, 0.25), 0.07),
    "r=0.5 grazing view": (0.5, (0, 1.0, 0.3), tilt(-60), 0.5, (0, -2.5, 0.25), 0.035),
    "dielectric r=0.3 5 cm under": (0.3, (0, 0, 0.05), np.eye(3), 1.0, (0, -2.2, 2.2), 0.06),
    "dielectric r=0.5 grazing view": (0.5, (0, 1.0, 0.3), tilt(-60), 0.5, (0, -2.5, 0.25), 0.035),
}


@pytest.mark.parametrize("case", list(LIT))
def test_glossy_light_matches_quadrature(case):
    """A white metal (or black dielectric) plane lit by a square light, brute force over its 64
    samples against the quadrature of the lobe with its Fresnel factors at every gather point it
    lights (relative L2 within the case's tolerance). Measured:
    near the light (5 cm and 1 cm under a 1 m light) 0.05 %, 1.2 % and 0.2 %, where the glossy lobe
    under the Lambert ratio was 97 %, 160 % and 83 % off; at grazing view, where the LTC alone is
    up to 36 % off, the samples (which resolve the lobe there) correct it: 5.7 % and 2.5 %, against
    7.0 % and 2.5 % before. A dielectric's Fresnel factor is the whole lobe's mean where the samples
    miss the lobe, which is not the mean over the part of it a light holds: 5 cm under the light
    5.4 % (152 % with one ratio for both lobes), at grazing view 2.5 % (2.5 %)."""
    from core import matrix

    from scenes import Prepared
    r, centre, rot, size, eye, tol = LIT[case]
    power = 40.0
    light = square_light(centre[2], size, power, rot, centre[:2])
    dielectric = case.startswith("dielectric")
    scene = glossy_plane(light, r, res=12, **(dict(metallic=0.0, base=0.0, f0=0.04) if dielectric else {}))
    scene.camera = type(scene.camera).look_at(eye, [0, 0, 0], fov_y=0.7)
    s = Prepared(scene, budget=64)
    gp = s.gp
    centre = np.asarray(centre, np.float64)
    eu, ev, _ = rectangle(centre, rot, size, size)
    L = light_radiance(power, size)
    # the descriptor's colours: D·Vis (f0[:, 0]) and D·Vis·s(c; η) (f0[:, 6], η = f0[:, 12])
    refs = np.array([L * reference(
        gp.position[i].astype(np.float64), [0, 0, 1.0], gp.view[i].astype(np.float64), float(gp.alpha[i]),
        lambda d, x=gp.position[i].astype(np.float64): hits_parallelogram(x, d, centre, eu, ev, False), 256,
        lambda c, i=i: gp.f0[i, 0] + gp.f0[i, 6] * brdf.fresnel_s(c, max(float(gp.f0[i, 12]), 1.0)))
        for i in range(len(gp))])
    lit = np.flatnonzero(refs > 1e-3 * refs.max())
    assert len(lit) >= 10
    got = s.reference[lit, 0]
    err = np.abs(got / refs[lit] - 1)
    old = ltc.ENABLED
    ltc.ENABLED = False  # the glossy lobe under the Lambert ratio (parts 1–2 of issue 11)
    try:
        before = matrix.shade_sum(gp, s.lights, s.tracer, s.delta)[lit, 0]
    finally:
        ltc.ENABLED = old
    bright = refs[lit] > 0.1 * refs.max()

    def l2(x):
        return np.linalg.norm(x - refs[lit]) / np.linalg.norm(refs[lit])

    print(f"{case}: rel L2 {l2(got):.2%}, worst {err.max():.2%}, worst where > 10 % of the max "
          f"{err[bright].max():.2%}; one ratio for both lobes: rel L2 {l2(before):.1%}, worst "
          f"{np.max(np.abs(before / refs[lit] - 1)):.1%}")
    assert l2(got) <= min(tol, l2(before) + 0.005)


@pytest.fixture(scope="module")
def glossy_occluded():
    """scenes.glossy_scene: every analytic kind, shadows, both GGX lobes."""
    from scenes import Prepared, glossy_scene

    return Prepared(glossy_scene(), budget=16)


def test_glossy_ratio_is_in_the_matrix_every_solver_sees(glossy_occluded):
    s = glossy_occluded
    assert np.any(s.gp.f0[:, 13] > 0) and np.any(s.gp.f0[:, 0] > 0)  # coated and bare receivers
    n = len(s.lights)
    np.testing.assert_allclose(s.mrcs(12, n, seed=1).radiance, s.reference, rtol=1e-5, atol=1e-9)
    np.testing.assert_allclose(s.vc(12, n, seed=1).radiance, s.reference, rtol=1e-5, atol=1e-9)
    np.testing.assert_allclose(s.ls(6, 2, n, n, seed=1).radiance, s.reference, rtol=1e-5, atol=1e-9)


def test_glossy_sums_taken_with_d_are_the_separate_passes_bit_for_bit(glossy_occluded):
    """``geometry_term(glossy=...)`` (what ``evaluate`` passes) takes the glossy lobes' sums from the
    same G as D_e — from the block's own columns where it holds an emitter whole (brute force, the
    rows), from one pass over the samples where it holds some of them (a subset, as LightSlice's
    and the tensor's columns) — and the block's terms equal those of a second pass over the samples
    (``glossy_factor`` alone) exactly; and the reduced matrix is the same whatever its light chunks
    (which end between emitters)."""
    from core import matrix
    s = glossy_occluded
    gi = np.arange(len(s.gp))
    rng = np.random.default_rng(5)
    pick = np.sort(rng.choice(len(s.lights), len(s.lights) // 3, replace=False))
    for lights in (s.lights, s.lights.scaled(pick, np.full(len(pick), 2.5)), s.lights.subset(slice(5, 40))):
        glossy = (s.gp.view, matrix.glossy_lobes(s.gp.f0, s.gp.alpha))
        assert len(glossy[1]) == 2  # the base lobe and the coat
        shared = matrix.geometry_term(s.gp.position, s.gp.normal, lights, glossy=glossy)
        separate = matrix.geometry_term(s.gp.position, s.gp.normal, lights)
        assert shared[1].exact.glossy is not None and separate[1].exact.glossy is None
        np.testing.assert_array_equal(shared[0], separate[0])
        for (w1, c1), (w2, c2) in zip(matrix.lobes(s.gp, gi, *shared), matrix.lobes(s.gp, gi, *separate)):
            np.testing.assert_array_equal(w1, w2)
            np.testing.assert_array_equal(c1, c2)
    rows = s.gp.subset(np.arange(0, len(s.gp), 5))
    rho = matrix.reduced_matrix(rows, s.lights, s.tracer, s.delta)
    for chunk in (7, 16, 50):
        np.testing.assert_array_equal(matrix.reduced_matrix(rows, s.lights, s.tracer, s.delta, light_chunk=chunk), rho)


def test_mrcs_stays_unbiased_with_glossy_ratios(glossy_occluded):
    s = glossy_occluded
    seeds = 40
    totals = np.array([s.mrcs(16, 12, seed=k).radiance.sum(0) for k in range(seeds)])
    ref = s.reference.sum(0)
    mean, se = totals.mean(0), totals.std(0, ddof=1) / np.sqrt(seeds)
    assert np.all(se > 0)
    assert np.all(np.abs(mean - ref) < 4 * se + 1e-9 * ref), (mean / ref, se / ref)


def test_term_names_follow_the_terms():
    """matrix.lobes scales brdf.lobe_terms's terms by name: brdf.lobe_term_names must list them."""
    rng = np.random.default_rng(3)
    k, n = 6, 5
    w = tuple(rng.normal(size=(k, n)).astype(np.float32) for _ in range(3))
    d2 = sum(c * c for c in w)
    g = rng.random((k, n)).astype(np.float32)
    normal = np.tile([0, 0, 1.0], (k, 1)).astype(np.float32)
    view = np.tile([0.3, 0, 0.95], (k, 1)).astype(np.float32)
    base = rng.random((k, 3))
    for metallic, f0, coat, tint in ((0, 0, 0, 1), (0, 0.04, 0, 1), (1, 0, 0, 1), (1, 0, 0, (1, 0.5, 0.2)),
                                     (0.5, 0.04, 1, 1), (0, 0.04, 0.5, 1), (0, 0, 1, 1)):
        diffuse, lobe, alpha = brdf.receiver_parameters(base, metallic, 0.4, f0, np.full(k, 0.95),
                                                        specular_tint=tint, coat_weight=coat)
        terms = brdf.lobe_terms(g, w, d2, normal, view, diffuse, lobe, alpha)
        assert len(brdf.lobe_term_names(lobe)) == len(terms)
    for schlick in (np.zeros((k, 3)), np.full((k, 3), 0.5), np.ones((k, 3))):
        terms = brdf.lobe_terms(g, w, d2, normal, view, base, schlick, np.full(k, 0.2))
        assert len(brdf.lobe_term_names(schlick)) == len(terms)
