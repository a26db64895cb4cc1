"""Exact unshadowed light with a stochastic shadow ratio (issue 11, core/analytic.py).

Brute force over unoccluded emitters against closed forms at every pixel of a plane, 1e-3 apart:
square, rectangle, disk, ellipse and mesh lights at 1 and at 1e-3 of the light's size above the
plane and tilted across its horizon, sphere lights (hard and soft falloff), a sun with an angle
and a uniform sky. The references are written independently of core.analytic:

- rectangles parallel to the plane: the corner form factor (Howell's catalogue, C-11) summed
  over the four corner rectangles;
- disks parallel to the plane: F = ½ (1 − (h² + ρ² − r²)/√((h² + ρ² + r²)² − 4ρ²r²));
- other planar shapes parallel to the plane: the exact reduction to one angle,
  P = ½ ∫ [h²/(h² + ρ₁²) − h²/(h² + ρ₂²)] dφ, ρ₁ and ρ₂ where the ray at angle φ from the foot
  point enters and leaves the shape (a midpoint rule on 2¹⁸ angles);
- tilted shapes, spheres and sun discs: Gauss–Legendre quadrature of cos θ_l max(0, cos θ_i)/d²
  over the shape (or of max(0, n·ω) over the cap), fine enough that its own error is < 1e-5.

Then the ratio: under a plate that shadows a square light, the umbra is exactly 0, the fully lit
region exactly the closed form, and the penumbra converges with the light budget to its closed
form (the visible part of the light is a rectangle minus a rectangle); a uniform sky beside a
wall is exact on the wall's top and converges on the floor. The solvers stay unbiased against
brute force with analytic emitters in the light set.
"""
import numpy as np
import pytest

from core import shapes
from core.render import render
from core.scene import (
    AREA_DISK,
    AREA_ELLIPSE,
    AREA_RECTANGLE,
    AREA_SQUARE,
    AreaLights,
    Camera,
    Materials,
    PointLights,
    Scene,
    SunLights,
)
from core.settings import RenderSettings

from scenes import ALBEDO, Prepared, pixel_centres, plane_scene

RTOL = 1e-3


def brute(scene, budget=64, **kw):
    out = render(scene, RenderSettings(solver="BRUTE_FORCE", light_budget=budget, **kw))
    assert not out.warnings, out.warnings
    return out.combined[..., :3].astype(np.float64)


def assert_close(img, expected, rtol=RTOL):
    """Every pixel within rtol of the reference (and 1e-6 of the image's maximum where it is ~0)."""
    err = np.abs(img - expected)
    bad = err > rtol * np.abs(expected) + 1e-6 * np.abs(expected).max()
    assert not np.any(bad), (f"{bad.sum()} of {bad.size} pixels off; worst relative error "
                             f"{np.max(err / np.maximum(np.abs(expected), 1e-30)):.2e}")


# -- references ----------------------------------------------------------------------------------

def _corner(a, b, h):
    """Form factor from a point at height h under a corner of an a × b rectangle parallel to it."""
    A, B = a / h, b / h
    return (A / np.sqrt(1 + A * A) * np.arctan(B / np.sqrt(1 + A * A))
            + B / np.sqrt(1 + B * B) * np.arctan(A / np.sqrt(1 + B * B))) / (2 * np.pi)


def rectangle_parallel(x, y, h, x0, x1, y0, y1):
    """Form factor F = P/π of the rectangle [x0, x1] × [y0, y1] at height h over the points (x, y)."""
    f = 0.0
    for sx, X in ((1, x1), (-1, x0)):
        for sy, Y in ((1, y1), (-1, y0)):
            u, v = X - x, Y - y
            f = f + sx * sy * np.sign(u) * np.sign(v) * _corner(np.abs(u), np.abs(v), h)
    return f


def disk_parallel(rho, h, r):
    return 0.5 * (1 - (h * h + rho * rho - r * r) / np.sqrt((h * h + rho * rho + r * r) ** 2 - 4 * rho * rho * r * r))


def polar_parallel(x, y, h, chord, n=1 << 15):
    """P of a planar convex shape at height h, parallel, over the points (x, y) (any shape):
    chord(px (k, 1), py (k, 1), cos (n,), sin (n,)) → (ρ₁, ρ₂) (k, n) (nan where the ray misses)."""
    phi = (np.arange(n) + 0.5) / n * 2 * np.pi
    c, s = np.cos(phi), np.sin(phi)
    px, py = np.ravel(x), np.ravel(y)
    out = np.zeros(len(px))
    for a in range(0, len(px), 32):
        r1, r2 = chord(px[a:a + 32, None], py[a:a + 32, None], c, s)
        f = np.where(np.isfinite(r2), h * h / (h * h + r1 * r1) - h * h / (h * h + r2 * r2), 0.0)
        out[a:a + 32] = 0.5 * f.sum(1) * 2 * np.pi / n
    return out.reshape(np.shape(x))


def ellipse_chord(ea, eb):
    def chord(px, py, c, s):
        a = c * c / ea ** 2 + s * s / eb ** 2
        b = 2 * (px * c / ea ** 2 + py * s / eb ** 2)
        q = px * px / ea ** 2 + py * py / eb ** 2 - 1
        disc = b * b - 4 * a * q
        root = np.sqrt(np.maximum(disc, 0))
        t1, t2 = (-b - root) / (2 * a), (-b + root) / (2 * a)
        hit = (disc > 0) & (t2 > 0)
        return np.maximum(t1, 0), np.where(hit, t2, np.nan)
    return chord


def polygon_chord(corners):
    """corners (k, 2) of a convex polygon, counter-clockwise."""
    e = np.roll(corners, -1, 0) - corners
    m = np.stack([e[:, 1], -e[:, 0]], 1)  # outward normals
    d = np.sum(m * corners, 1)

    def chord(px, py, c, s):
        mu = (m[:, :1] * c + m[:, 1:] * s)[:, None, :]  # (edges, 1, n)
        off = (d[:, None] - (m[:, :1] * px.T + m[:, 1:] * py.T))[:, :, None]  # (edges, k, 1)
        with np.errstate(divide="ignore", invalid="ignore"):
            t = off / mu
        lo = np.max(np.where(mu < 0, t, -np.inf), 0)
        hi = np.min(np.where(mu > 0, t, np.inf), 0)
        inside = np.all((mu != 0) | (off >= 0), 0)
        hit = inside & (hi > np.maximum(lo, 0))
        return np.maximum(lo, 0), np.where(hit, hi, np.nan)
    return chord


def gauss(n, a, b):
    x, w = np.polynomial.legendre.leggauss(n)
    return a + (b - a) * (x + 1) / 2, w * (b - a) / 2


def patch_integral(points, normal, origin, eu, ev, disk, n=300):
    """P [sr] of the planar shape origin + u eu + v ev ((u, v) in [−1, 1]² or the unit disc) seen from
    points (k, 3) with normal ``normal`` (3,): Σ w cos θ_l max(0, cos θ_i)/d² (|cos θ_l|: the caller
    keeps the points in front of a one-sided shape)."""
    if disk:
        r, wr = gauss(n, 0, 1)
        t, wt = gauss(2 * n, 0, 2 * np.pi)
        R, T = np.meshgrid(r, t)
        u, v = (R * np.cos(T)).ravel(), (R * np.sin(T)).ravel()
        w = (np.outer(wt, wr) * R).ravel()
    else:
        s, ws = gauss(n, -1, 1)
        U, V = np.meshgrid(s, s)
        u, v = U.ravel(), V.ravel()
        w = np.outer(ws, ws).ravel()
    cross = np.cross(eu, ev)
    jac = np.linalg.norm(cross)
    nl = cross / jac
    y = origin + u[:, None] * eu + v[:, None] * ev
    yn, yl = y @ normal, y @ nl
    out = []
    for p in points:
        d2 = np.sum((y - p) ** 2, 1)
        cos_i = np.maximum(yn - p @ normal, 0)
        cos_l = np.abs(yl - p @ nl)
        out.append(np.sum(w * cos_i * cos_l / (d2 * d2)) * jac)
    return np.array(out)


def cap_integral(normals, axes, half, n=300):
    """∫ max(0, n·ω) dω [sr] over caps of half angles ``half`` (k,) around unit ``axes`` (k, 3), for
    unit normals (k, 3)."""
    tau, wtau = gauss(n, 0, 1)
    ph, wph = gauss(n, 0, 2 * np.pi)
    T, Ph = (a.ravel() for a in np.meshgrid(tau, ph))
    W = np.outer(wph, wtau).ravel()
    out = np.zeros(len(axes))
    for a in range(0, len(axes), 16):
        ax = axes[a:a + 16]
        t = np.cross(ax, np.where(np.abs(ax[:, :1]) < 0.9, [[1.0, 0, 0]], [[0, 1.0, 0]]))
        t /= np.linalg.norm(t, axis=1, keepdims=True)
        b = np.cross(ax, t)
        th = np.asarray(half)[a:a + 16, None] * T  # (k, nodes)
        st = np.sin(th)
        cos_n = (st * np.cos(Ph) * np.sum(t * normals[a:a + 16], 1, keepdims=True)
                 + st * np.sin(Ph) * np.sum(b * normals[a:a + 16], 1, keepdims=True)
                 + np.cos(th) * np.sum(ax * normals[a:a + 16], 1, keepdims=True))
        out[a:a + 16] = np.sum(W * st * np.maximum(cos_n, 0), 1) * np.asarray(half)[a:a + 16]
    return out


# -- unoccluded emitters over a plane --------------------------------------------------------------

RES, SIZE = 20, 3.0
SHAPES = {"square": (AREA_SQUARE, 1.0, 1.0), "rectangle": (AREA_RECTANGLE, 1.2, 0.5),
          "disk": (AREA_DISK, 1.0, 1.0), "ellipse": (AREA_ELLIPSE, 1.4, 0.6)}


def area_light(shape, sx, sy, power, matrix):
    return AreaLights(matrix=[matrix], shape=[shape], size=[[sx, sy]], power=[[power] * 3])


@pytest.mark.parametrize("h", [1.0, 1e-3], ids=["h=size", "h=1e-3 size"])
@pytest.mark.parametrize("name", list(SHAPES))
def test_area_light_parallel_to_a_plane_is_exact(name, h):
    shape, sx, sy = SHAPES[name]
    power = 30.0
    m = np.eye(4)
    m[:3, 3] = [0.1, -0.05, h]
    img = brute(plane_scene(res=RES, size=SIZE, area_lights=area_light(shape, sx, sy, power, m)))[..., 0]
    x, y = pixel_centres(RES, SIZE)
    x, y = x - 0.1, y + 0.05
    round_ = shape in (AREA_DISK, AREA_ELLIPSE)
    area = sx * sy * (np.pi / 4 if round_ else 1)
    L = power / (np.pi * area)
    if shape == AREA_DISK:
        P = np.pi * disk_parallel(np.hypot(x, y), h, sx / 2)
    elif shape == AREA_ELLIPSE:
        P = polar_parallel(x, y, h, ellipse_chord(sx / 2, sy / 2))
    else:
        P = np.pi * rectangle_parallel(x, y, h, -sx / 2, sx / 2, -sy / 2, sy / 2)
    assert_close(img, ALBEDO / np.pi * L * P)


@pytest.mark.parametrize("name", list(SHAPES))
def test_area_light_across_the_horizon_is_exact(name):
    """Tilted 80° about x, the light's lower part below the plane: receivers see it at grazing
    angles and their horizon clips it."""
    shape, sx, sy = SHAPES[name]
    tilt = np.radians(80)
    m = np.eye(4)
    m[:3, :3] = [[1, 0, 0], [0, np.cos(tilt), -np.sin(tilt)], [0, np.sin(tilt), np.cos(tilt)]]
    m[:3, 3] = [0.0, 0.0, 0.15]
    img = brute(plane_scene(res=RES, size=SIZE, area_lights=area_light(shape, sx, sy, 30.0, m)))[..., 0]
    x, y = pixel_centres(RES, SIZE)
    pts = np.stack([x.ravel(), y.ravel(), np.zeros(x.size)], 1)
    round_ = shape in (AREA_DISK, AREA_ELLIPSE)
    eu, ev = m[:3, 0] * sx / 2, m[:3, 1] * sy / 2
    emit = -m[:3, 2]
    lit = (pts - m[:3, 3]) @ emit > 0.05  # in front of the light, away from where it meets the plane
    P = np.zeros(len(pts))
    P[lit] = patch_integral(pts[lit], np.array([0, 0, 1.0]), m[:3, 3], eu, ev, round_)
    L = 30.0 / (np.pi * sx * sy * (np.pi / 4 if round_ else 1))
    got = img.ravel()
    assert np.all(got[~lit & ((pts - m[:3, 3]) @ emit < 0)] == 0)  # behind a one-sided light
    assert_close(got[lit], ALBEDO / np.pi * L * P[lit])
    assert P[lit].min() < 0.01 * P[lit].max()  # the grazing points are really grazing


def mesh_light_scene(corners, h, radiance=20.0):
    """A two-sided emissive fan of triangles (corners (k, 2) counter-clockwise, at height h) over
    a floor; the lamp is hidden from the camera."""
    k = len(corners)
    centre = corners.mean(0)
    lv = np.concatenate([[np.r_[centre, h]], np.c_[corners, np.full(k, h)]]).astype(np.float32)
    lt = np.array([[0, 1 + i, 1 + (i + 1) % k] for i in range(k)], np.int32)
    fv, ft = shapes.plane(SIZE)
    v, t, mi = shapes.merge([(fv, ft, 0), (lv, lt, 1)])
    return Scene(vertices=v, triangles=t, material_index=mi,
                 materials=Materials([[ALBEDO] * 3, [0, 0, 0]], [[0, 0, 0], [radiance] * 3], ["floor", "lamp"]),
                 camera=Camera.look_at([0, 0, 10], [0, 0, 0], up=[0, 1, 0], ortho_scale=SIZE), resolution=(RES, RES),
                 camera_visible=[True] * len(ft) + [False] * len(lt))


@pytest.mark.parametrize("h", [1.0, 1e-3], ids=["h=size", "h=1e-3 size"])
def test_mesh_light_is_exact(h):
    # a regular hexagon of radius 0.6 (six triangles), emitting from both faces
    ang = np.arange(6) * np.pi / 3 + 0.2
    corners = 0.6 * np.stack([np.cos(ang), np.sin(ang)], 1)
    img = brute(mesh_light_scene(corners, h))[..., 0]
    x, y = pixel_centres(RES, SIZE)
    P = polar_parallel(x, y, h, polygon_chord(corners))
    assert_close(img, ALBEDO / np.pi * 20.0 * P)


def test_mesh_light_across_the_horizon_is_exact():
    """A vertical two-sided emissive square standing on the floor: both of its faces light the
    floor at grazing angles."""
    lv = np.array([[-0.5, 0.2, 0.05], [0.5, 0.2, 0.05], [0.5, 0.2, 1.05], [-0.5, 0.2, 1.05]], np.float32)
    lt = np.array([[0, 1, 2], [0, 2, 3]], np.int32)
    fv, ft = shapes.plane(SIZE)
    v, t, mi = shapes.merge([(fv, ft, 0), (lv, lt, 1)])
    s = Scene(vertices=v, triangles=t, material_index=mi,
              materials=Materials([[ALBEDO] * 3, [0, 0, 0]], [[0, 0, 0], [20.0] * 3], ["floor", "lamp"]),
              camera=Camera.look_at([0, 0, 10], [0, 0, 0], up=[0, 1, 0], ortho_scale=SIZE), resolution=(RES, RES),
              camera_visible=[True] * len(ft) + [False] * len(lt))
    img = brute(s)[..., 0].ravel()
    x, y = pixel_centres(RES, SIZE)
    pts = np.stack([x.ravel(), y.ravel(), np.zeros(x.size)], 1)
    far = np.abs(pts[:, 1] - 0.2) > 0.05
    P = patch_integral(pts[far], np.array([0, 0, 1.0]), np.array([0, 0.2, 0.55]), np.array([0.5, 0, 0]),
                       np.array([0, 0, 0.5]), False)
    assert_close(img[far], ALBEDO / np.pi * 20.0 * P)


@pytest.mark.parametrize("soft", [False, True], ids=["sphere", "soft falloff"])
@pytest.mark.parametrize("d", [1.0, 0.101], ids=["far", "near"])
def test_sphere_light_is_exact(soft, d):
    """A sphere light of radius 0.1, its centre d above the plane (0.001 above it when near)."""
    r, power = 0.1, 50.0
    s = plane_scene(res=RES, size=SIZE, point_lights=PointLights(position=[[0.0, 0.0, d]], power=[[power] * 3],
                                                                  radius=[r], soft_falloff=[soft]))
    img = brute(s)[..., 0].ravel()
    x, y = pixel_centres(RES, SIZE)
    pts = np.stack([x.ravel(), y.ravel(), np.zeros(x.size)], 1)
    c = np.array([0, 0, d]) - pts
    dist = np.linalg.norm(c, axis=1)
    half = np.arctan(r / dist) if soft else np.arcsin(r / dist)
    normals = np.tile([0, 0, 1.0], (len(pts), 1))
    P = cap_integral(normals, c / dist[:, None], half)
    L = power / (4 * np.pi ** 2 * r * r)
    assert_close(img, ALBEDO / np.pi * L * P)


def test_sun_with_an_angle_across_the_horizon_is_exact():
    """A 20° sun 5° above the horizon: the plane's horizon cuts the disc."""
    elev, angle, strength = np.radians(5), np.radians(20), 3.0
    toward = np.array([np.cos(elev), 0, np.sin(elev)])
    s = plane_scene(res=4, size=0.1, sun_lights=SunLights(direction=[-toward], strength=[[strength] * 3],
                                                          angle=[angle]))
    img = brute(s)[..., 0]
    half = angle / 2
    P = cap_integral(np.array([[0, 0, 1.0]]), toward[None], np.array([half]))[0]
    # radiance E/Ω: the strength is the disc's radiance times its solid angle
    L = strength / (2 * np.pi * (1 - np.cos(half)))
    assert_close(img, np.full(img.shape, ALBEDO / np.pi * L * P))


def test_uniform_sky_is_exact_with_few_directions():
    s = plane_scene(res=6)
    s.world_color = np.float32([0.3, 0.6, 1.2])
    img = brute(s, budget=16)
    np.testing.assert_allclose(img, np.broadcast_to(ALBEDO * s.world_color, img.shape), rtol=1e-5)


# -- shadows: the ratio --------------------------------------------------------------------------

def plate_scene(res=32):
    """A 0.4 m square light at height 1 over a floor, a 0.6 m square plate at height 0.5 under it:
    umbra |x|, |y| < 0.4, fully lit beyond |x| or |y| > 0.8."""
    fv, ft = shapes.plane(SIZE)
    pv, pt = shapes.plane(0.6, z=0.5)
    v, t, mi = shapes.merge([(fv, ft, 0), (pv, pt, 0)])
    m = np.eye(4)
    m[:3, 3] = [0, 0, 1.0]
    return Scene(vertices=v, triangles=t, material_index=mi,
                 materials=Materials([[ALBEDO] * 3], [[0, 0, 0]], ["grey"]),
                 area_lights=AreaLights(matrix=[m], shape=[AREA_SQUARE], size=[[0.4, 0.4]], power=[[20.0] * 3]),
                 camera=Camera.look_at([0, 0, 10], [0, 0, 0], up=[0, 1, 0], ortho_scale=SIZE),
                 resolution=(res, res), camera_visible=[True] * len(ft) + [False] * len(pt))


def plate_reference(res=32):
    """The floor's radiance under the plate: the light minus the plate's shadow on it, both
    rectangles parallel to the floor (the plate seen from (x, y, 0) covers [2u − x] on the light)."""
    x, y = pixel_centres(res, SIZE)
    L = 20.0 / (np.pi * 0.16)
    full = rectangle_parallel(x, y, 1.0, -0.2, 0.2, -0.2, 0.2)
    x0, x1 = np.maximum(-0.2, -0.6 - x), np.minimum(0.2, 0.6 - x)
    y0, y1 = np.maximum(-0.2, -0.6 - y), np.minimum(0.2, 0.6 - y)
    hidden = np.where((x1 > x0) & (y1 > y0), rectangle_parallel(x, y, 1.0, x0, x1, y0, y1), 0.0)
    return ALBEDO / np.pi * L * np.pi * (full - hidden), x, y


def test_ratio_is_exact_in_umbra_and_full_light_and_converges_in_the_penumbra():
    ref, x, y = plate_reference()
    umbra = (np.abs(x) < 0.38) & (np.abs(y) < 0.38)
    lit = (np.abs(x) > 0.82) | (np.abs(y) > 0.82)
    errors = {}
    for k in (16, 64, 256, 1024):
        img = brute(plate_scene(), budget=k)[..., 0]
        assert np.all(img[umbra] == 0)
        assert_close(img[lit], ref[lit])
        errors[k] = float(np.linalg.norm(img - ref) / np.linalg.norm(ref))
    # the penumbra's error falls with the budget, as the samples' (measured: 5.3 %, 4.2 %, 0.79 %,
    # 0.33 % for K = 16 … 1024; the sample-only light set has the same penumbra error, and up to
    # 2.2 % in the fully lit region besides)
    assert errors[16] > errors[64] > errors[256] > errors[1024], errors
    assert errors[1024] < 5e-3 and errors[16] < 0.08, errors
    # the sample-only light set (before issue 11) converges to the same image
    from core import lights
    old = lights.ANALYTIC
    try:
        lights.ANALYTIC = False
        plain = brute(plate_scene(), budget=4096)[..., 0]
    finally:
        lights.ANALYTIC = old
    assert float(np.linalg.norm(plain - ref) / np.linalg.norm(ref)) < 5e-3


def wall_scene(world=(0.4, 0.5, 0.6), res=24):
    """A floor under a uniform sky, and a 1 m high, 0.2 m thick wall along y standing on it."""
    fv, ft = shapes.plane(40.0)
    wv, wt = shapes.box((-0.1, -20, 0), (0.1, 20, 1.0))
    v, t, mi = shapes.merge([(fv, ft, 0), (wv, wt, 0)])
    return Scene(vertices=v, triangles=t, material_index=mi, materials=Materials([[ALBEDO] * 3], [[0, 0, 0]], ["g"]),
                 camera=Camera.look_at([0, 0, 10], [0, 0, 0], up=[0, 1, 0], ortho_scale=SIZE),
                 resolution=(res, res), world_color=np.float32(world))


def test_sky_beside_a_wall_is_exact_on_top_and_converges_on_the_floor():
    x, y = pixel_centres(24, SIZE)
    top = np.abs(x) < 0.08  # the wall's top face: the whole sky
    floor = np.abs(x) > 0.12
    # the floor sees the sky minus the wall's near face, a rectangle at distance c, height H = 1,
    # from y − 20 to y + 20: P = c ∫∫ z/(c² + η² + z²)² dη dz, in closed form per half
    # P(ℓ) = atan(ℓ/c) − c/√(c² + H²) · atan(ℓ/√(c² + H²)) of a wall of length ℓ beside the point
    c = np.abs(x[floor]) - 0.1
    ch = np.sqrt(c * c + 1.0)

    def half(length):
        return 0.5 * (np.arctan(length / c) - c / ch * np.arctan(length / ch))
    P = half(20 - y[floor]) + half(20 + y[floor])
    expected = ALBEDO * 0.4 * (np.pi - P) / np.pi
    errs = []
    for k in (64, 1024):
        img = brute(wall_scene(), budget=k)[..., 0]
        np.testing.assert_allclose(img[top], ALBEDO * 0.4, rtol=1e-5)
        errs.append(float(np.linalg.norm(img[floor] - expected) / np.linalg.norm(expected)))
    assert errs[1] < errs[0] and errs[1] < 0.01, errs


# -- the solvers -----------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def lit_by_emitters():
    """The plate scene with a sky, a sphere light and a second, disk light: every analytic kind."""
    s = plate_scene(24)
    s.world_color = np.float32([0.05, 0.06, 0.08])
    s.point_lights = PointLights(position=[[0.8, 0.5, 0.6]], power=[[30.0] * 3], radius=[0.1])
    m = np.eye(4)
    m[:3, 3] = [-0.7, 0.4, 0.8]
    s.area_lights = AreaLights(matrix=[s.area_lights.matrix[0], m], shape=[AREA_SQUARE, AREA_DISK],
                               size=[[0.4, 0.4], [0.3, 0.3]], power=[[20.0] * 3, [15.0] * 3])
    return Prepared(s, budget=16)


def test_light_set_tags_every_exact_emitter(lit_by_emitters):
    ls = lit_by_emitters.lights
    assert ls.emitters is not None and len(ls.emitters) == 4  # two area lights, the sphere, the sky
    assert np.all(ls.emitter >= 0) and len(ls) == 4 * 16


def test_mrcs_and_visibility_clustering_equal_brute_force_with_a_column_per_light(lit_by_emitters):
    s = lit_by_emitters
    n = len(s.lights)
    np.testing.assert_allclose(s.mrcs(12, n, seed=1).radiance, s.reference, rtol=1e-5, atol=1e-9)
    np.testing.assert_allclose(s.vc(12, n, seed=1).radiance, s.reference, rtol=1e-5, atol=1e-9)
    np.testing.assert_allclose(s.ls(6, 2, n, n, seed=1).radiance, s.reference, rtol=1e-5, atol=1e-9)


@pytest.mark.parametrize("solver", ["mrcs", "ls"])
def test_solvers_stay_unbiased_with_exact_emitters(lit_by_emitters, solver):
    s = lit_by_emitters
    seeds = 40
    run = (lambda k: s.mrcs(16, 12, seed=k)) if solver == "mrcs" else (lambda k: s.ls(8, 2, 6, 12, seed=k))
    totals = np.array([run(k).radiance.sum(0) for k in range(seeds)])
    ref = s.reference.sum(0)
    mean, se = totals.mean(0), totals.std(0, ddof=1) / np.sqrt(seeds)
    assert np.all(se > 0)
    assert np.all(np.abs(mean - ref) < 4 * se + 1e-9 * ref), (mean / ref, se / ref)


def test_mrcs_ratio_over_its_representatives_is_exact_for_an_unoccluded_emitter():
    """MRCS's (and LightSlice's) columns estimate an emitter's shadowed and unshadowed sums with the
    same representatives (``mrcs.RATIO_FROM_REPRESENTATIVES``): unoccluded, N̂_e = D̂_e and every
    pixel gets U_e exactly, the closed form, with 3 of the disk's 64 samples; the path that divides
    by all of the samples' D_e carries the clusters' error instead."""
    m = np.eye(4)
    m[:3, 3] = [0.3, 0.0, 0.7]
    s = Prepared(plane_scene(res=16, area_lights=area_light(AREA_DISK, 0.8, 0.8, 20.0, m)), budget=64)
    exact = [s.mrcs(8, 3, seed=k).radiance for k in range(3)] + [s.ls(4, 2, 3, 3, seed=0).radiance]
    for img in exact:
        np.testing.assert_allclose(img, s.reference, rtol=1e-5, atol=1e-10)
    from core import mrcs
    try:
        mrcs.RATIO_FROM_REPRESENTATIVES = False
        old = s.mrcs(8, 3, seed=0).radiance
    finally:
        mrcs.RATIO_FROM_REPRESENTATIVES = True
    assert np.linalg.norm(old - s.reference) > 1e-3 * np.linalg.norm(s.reference)


def test_mrcs_ratio_over_its_representatives_converges_to_brute_force(lit_by_emitters):
    """Four emitters under a plate (umbra, penumbrae) and mixed clusters: the ratio over the
    representatives converges to brute force as the columns grow (mean error over seeds), and
    with a column per light it is brute force."""
    s = lit_by_emitters
    n = len(s.lights)

    def error(cols, seeds=4):
        return np.mean([np.linalg.norm(s.mrcs(12, cols, seed=k).radiance - s.reference) for k in range(seeds)]) \
            / np.linalg.norm(s.reference)

    errors = [error(c) for c in (6, 16, 40)]
    assert errors[0] > errors[1] > errors[2], errors
    assert errors[2] < 0.05, errors
    np.testing.assert_allclose(s.mrcs(12, n, seed=3).radiance, s.reference, rtol=1e-5, atol=1e-9)


def test_mrcs_ratio_moves_mixed_clusters_light_to_their_representatives_emitter():
    """``mrcs.column_lights``'s β_e: the rows' luminance of the lights in clusters represented by
    e's samples over that of e's own samples; 1 for pure clusters and for an emitter nobody saw."""
    from core import mrcs
    from core.analytic import POLYGON, Emitters
    from core.lights import ORIENTED, LightSet
    samples = LightSet.make(ORIENTED, np.zeros((5, 3)), np.ones((5, 3)))
    table = Emitters.make(POLYGON, [1.0, 1.0, 1.0], samples, [0, 2, 4, 5])
    lights = LightSet.concatenate([samples, LightSet.make(ORIENTED, np.zeros((1, 3)), np.ones((1, 3)))])
    lights.emitter[:5] = [0, 0, 1, 1, 2]
    lights.emitters = table
    sums = np.array([1.0, 2.0, 3.0, 4.0, 0.0, 5.0])
    labels = np.array([0, 0, 1, 2, -1, 1])  # cluster 1: a sample of emitter 1 and the plain light
    reps = mrcs.column_lights(lights, labels, np.array([0, 2, 3]), np.ones(3), sums)
    np.testing.assert_allclose(reps.ratio, [1.0, (3 + 5 + 4) / 7, 1.0])


def test_visibility_clustering_is_exact_without_occluders_with_exact_emitters():
    m = np.eye(4)
    m[:3, 3] = [0.3, 0.0, 0.7]
    s = Prepared(plane_scene(res=16, area_lights=area_light(AREA_DISK, 0.8, 0.8, 20.0, m)), budget=32)
    s.scene.world_color = np.float32([0.1, 0.1, 0.1])
    res = s.vc(10, 3, seed=0)
    assert res.cost == 0
    np.testing.assert_allclose(res.radiance, s.reference, rtol=1e-5, atol=1e-10)


def test_a_subset_keeps_the_emitters_exact():
    """MRCS's representatives are a scaled subset of the light set: their factor U/D comes from
    all of the emitter's samples, whichever of them a block holds."""
    from core import matrix
    s = Prepared(plate_scene(8), budget=16)
    g_all, _ = matrix.geometry_term(s.gp.position, s.gp.normal, s.lights)
    for pick in (np.arange(0, 16, 3), np.array([5]), np.arange(16)[::-1]):
        g, _ = matrix.geometry_term(s.gp.position, s.gp.normal, s.lights.scaled(pick, np.full(len(pick), 2.0)))
        np.testing.assert_allclose(g, g_all[:, pick], rtol=1e-6, atol=0)


# -- environment maps -------------------------------------------------------------------------------

def sky_scene(image, rotation=None, res=32):
    """A grey unit box alone under an environment map (convex: nothing shadows its faces)."""
    from core.textures import Textures
    v, t = shapes.box((-0.5, -0.5, -0.5), (0.5, 0.5, 0.5))
    return Scene(vertices=v, triangles=t, materials=Materials([[ALBEDO] * 3], [[0, 0, 0]], ["g"]),
                 camera=Camera.look_at([3, -2.5, 2.2], [0, 0, 0], fov_y=0.6), resolution=(res, res),
                 textures=Textures([image]), world_texture=0, world_color=np.zeros(3, np.float32),
                 world_rotation=np.eye(3) if rotation is None else rotation)


def map_irradiance(scene, normal, rows=512):
    """∫ L(ω) max(0, n·ω) dω (3,) of the scene's map by the midpoint rule on rows × 2 rows cells of
    its lookup (each weighted by its exact solid angle)."""
    from core import environment
    cols = 2 * rows
    edges = np.pi * (1 - np.arange(rows + 1) / rows)
    solid = (np.cos(edges[1:]) - np.cos(edges[:-1])) * (2 * np.pi / cols)
    out = np.zeros(3)
    for r0 in range(0, rows, 64):
        uu, vv = np.meshgrid((np.arange(cols) + 0.5) / cols, (np.arange(r0, r0 + 64) + 0.5) / rows)
        b = environment.equirect_direction(np.stack([uu.ravel(), vv.ravel()], 1))
        d = b @ scene.world_rotation
        w = np.maximum(d @ normal, 0) * np.repeat(solid[r0:r0 + 64], cols)
        out += (environment.texture_radiance(scene, b) * w[:, None]).sum(0)
    return out


def box_faces_match_the_map(scene, lights=1024):
    """Each face of the box its map's irradiance, every colour channel to RTOL (an environment map is
    an exact emitter per channel)."""
    out = render(scene, RenderSettings(solver="BRUTE_FORCE", environment_lights=lights))
    img = out.combined[..., :3].astype(np.float64).reshape(-1, 3)
    faces = np.round(out.normal.reshape(-1, 3)).astype(int)
    lum = np.array([0.2126, 0.7152, 0.0722])
    seen = 0
    for face in np.unique(faces[np.abs(faces).sum(1) == 1], axis=0):
        on = np.all(faces == face, 1)
        ref = ALBEDO / np.pi * map_irradiance(scene, face.astype(np.float64))
        np.testing.assert_allclose(img[on] @ lum, ref @ lum, rtol=RTOL)
        np.testing.assert_allclose(img[on], np.broadcast_to(ref, img[on].shape), rtol=RTOL)
        seen += 1
    assert seen == 3


def test_environment_map_is_exact_on_a_convex_box():
    """The temple's gradient sky, rotated: each face of the box gets the map's irradiance, its
    luminance and each colour channel to 1e-3 (measured 9e-5 per channel; 1.5 % with the 1024
    samples alone)."""
    import os
    import sys
    sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "..", "examples", "scenes"))
    import temple
    c, s = np.cos(0.7), np.sin(0.7)
    box_faces_match_the_map(sky_scene(temple.sky_image(), np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])))


def sunny_map(h=64, sun=5000.0):
    """A dim sky that brightens toward the zenith and a one-texel sun 25° above the horizon."""
    v = (np.arange(h) + 0.5) / h
    img = np.repeat((0.1 + 0.3 * v)[:, None, None], 2 * h, 1) * np.float32([0.8, 0.9, 1.0])
    img = np.ascontiguousarray(img, np.float32)
    img[int(h * (0.5 + 25 / 180)), int(h * 0.6)] = sun
    return img


def test_environment_map_with_a_sun_is_exact():
    """The sun's cells are exact terms beside the irradiance table (a table alone would miss its
    terminator by up to its irradiance × Δ/4)."""
    from core import environment_irradiance
    scene = sky_scene(sunny_map())
    env = environment_irradiance.environment_irradiance(scene)
    assert env is not None and 0 < len(env.peak_weight) <= environment_irradiance.ENV_PEAKS
    box_faces_match_the_map(scene)


def test_a_large_environment_map_is_exact():
    """A 512-row map is integrated over 128-row blocks of its texels (each block's Σ w d is exact
    wherever the horizon does not cut it)."""
    box_faces_match_the_map(sky_scene(sunny_map(512, 20000.0)))


def test_an_environment_the_table_cannot_follow_stays_sample_only(monkeypatch):
    """Without exact terms for the sun, no table reproduces its terminator: the map keeps the
    sample-only light (no silent error)."""
    from core import environment_irradiance
    from core.lights import build_light_set
    monkeypatch.setattr(environment_irradiance, "ENV_PEAKS", 0)
    scene = sky_scene(sunny_map())
    assert environment_irradiance.environment_irradiance(scene) is None
    ls = build_light_set(scene, 64, np.random.default_rng(0), 256)
    assert ls.emitters is None and np.all(ls.emitter == -1)
