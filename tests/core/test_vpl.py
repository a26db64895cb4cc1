"""Indirect light by virtual point lights (core.vpl): emitted power per emitter kind, the energy of
each bounce, the furnace, clamping, skips, determinism and extreme values."""
import math

import numpy as np
import pytest

from core import shapes, vpl
from core.lights import ORIENTED
from core.render import render
from core.scene import AreaLights, Camera, Materials, PointLights, Scene, SunLights
from core.settings import RenderSettings
from core.stats import RenderStats
from core.streams import vpl_rng
from core.visibility import RayTracer

RHO = 0.6
DELTA = 1e-5


def closed_box(albedo=RHO, emission=0.0, **lights) -> Scene:
    """The inside of a 2 m cube: faces wound to face inward, one material; nothing escapes."""
    v, t = shapes.box((-1, -1, -1), (1, 1, 1))
    return Scene(vertices=v, triangles=t[:, ::-1].copy(),
                 materials=Materials([[albedo] * 3], [[emission] * 3], ["walls"]),
                 camera=Camera.look_at([0, 0, 0], [0, -1, -0.3], fov_y=1.5), resolution=(24, 24), **lights)


def trace(scene, n=10000, bounces=1, clamp=0.01, seed=0, threads=0):
    tracer = RayTracer(scene.vertices, scene.triangles, threads)
    stats = RenderStats()
    try:
        out = vpl.trace(scene, tracer, np.arange(len(scene.triangles)), n, bounces, clamp,
                        DELTA * scene.diagonal(), vpl_rng(seed), stats)
    finally:
        tracer.close()
    return out, stats


def first_bounce_flux(out):
    return out.flux[out.bounce == 1].sum(0)


# -- energy: what reaches surfaces, per emitter kind ---------------------------------------------

def test_point_light_in_a_closed_box_deposits_its_power_times_albedo():
    P = np.array([100.0, 50.0, 10.0])
    out, stats = trace(closed_box(point_lights=PointLights(position=[[0.2, 0.1, 0.3]], power=[P])), bounces=2)
    # every path hits a wall: Σ Φ over the first hits is P, each VPL's I·π is Φ·ρ (exact: no noise)
    b1 = out.bounce == 1
    np.testing.assert_allclose(first_bounce_flux(out), P, rtol=1e-9)
    np.testing.assert_allclose(out.lights.intensity[b1].sum(0) * np.pi, P * RHO, rtol=1e-6)
    # the second bounce carries P·ρ in expectation (Russian roulette keeps about ρ of the paths)
    n2 = int(np.sum(out.bounce == 2))
    sigma = math.sqrt((1 - RHO) / (10000 * RHO))  # binomial survival, relative
    np.testing.assert_allclose(out.flux[out.bounce == 2].sum(0), P * RHO, rtol=4 * sigma)
    assert abs(n2 / 10000 - RHO) < 4 * sigma * RHO
    assert np.all(out.lights.kind == ORIENTED) and not np.any(out.lights.two_sided)
    assert stats.path_rays == 10000 + n2 and stats.camera_rays == 0 and stats.vpl_paths == 10000


def test_vpls_sit_on_the_walls_facing_the_light():
    pos = np.array([0.2, 0.1, 0.3])
    out, _ = trace(closed_box(point_lights=PointLights(position=[pos], power=[[10, 10, 10]])), n=2000)
    p = out.lights.position.astype(np.float64)
    assert np.allclose(np.abs(p).max(1), 1.0, atol=1e-4)  # on the cube's faces, a δ inside
    assert np.all(np.abs(p).max(1) < 1.0)
    # the normal faces into the box, toward where the light came from
    assert np.all(np.sum(out.lights.normal * (pos - p), 1) > 0)
    np.testing.assert_allclose(np.linalg.norm(out.lights.normal, axis=1), 1.0, rtol=1e-5)
    np.testing.assert_allclose(out.lights.d2_min, (0.01 * 2 * math.sqrt(3)) ** 2, rtol=1e-5)


@pytest.mark.parametrize("blend", [0.0, 0.5])
def test_spot_cone_power(blend):
    size = math.radians(60)
    P = 300.0
    s = closed_box(point_lights=PointLights(position=[[0, 0, 0.5]], power=[[P] * 3], direction=[[0.3, 0, -1]],
                                            spot_size=[size], spot_blend=[blend]))
    out, _ = trace(s)
    # I·∫s dω = P/(4π)·2π(1 − cos θ_o − w/2), w = (1 − cos θ_o)·blend: power is not renormalised
    c = math.cos(size / 2)
    expected = P * 0.5 * (1 - c - 0.5 * (1 - c) * blend)
    np.testing.assert_allclose(first_bounce_flux(out), expected, rtol=0.01)
    # all of it inside the cone
    axis = np.array([0.3, 0, -1]) / np.linalg.norm([0.3, 0, -1])
    d = out.lights.position - np.array([0, 0, 0.5])
    cos = d @ axis / np.linalg.norm(d, axis=1)
    assert cos.min() >= c - 1e-4


def test_sphere_area_and_mesh_lights_in_a_closed_box():
    # every kind at once: F = P (sphere), P (one-sided area), 2π·L·A (an emissive triangle, both faces)
    v, t = shapes.box((-1, -1, -1), (1, 1, 1))
    tv = np.array([[-0.3, -0.3, 0.0], [0.3, -0.3, 0.0], [0.0, 0.3, 0.2]], np.float32)
    verts = np.concatenate([v, tv])
    tris = np.concatenate([t[:, ::-1], [[8, 9, 10]]])
    L = np.array([5.0, 4.0, 3.0])
    m = np.eye(4)
    m[:3, 3] = [0.5, 0.5, 0.9]
    s = Scene(vertices=verts, triangles=tris, material_index=[0] * 12 + [1],
              materials=Materials([[RHO] * 3, [0.5] * 3], [[0] * 3, L], ["walls", "lamp"]),
              point_lights=PointLights(position=[[-0.5, 0.4, 0.3]], power=[[80, 80, 80]], radius=[0.1]),
              area_lights=AreaLights(matrix=[m], shape=[2], size=[[0.4, 0.4]], power=[[60, 40, 20]]))
    area = 0.5 * np.linalg.norm(np.cross(tv[1] - tv[0], tv[2] - tv[0]))
    total = np.array([80.0, 80, 80]) + np.array([60.0, 40, 20]) + 2 * np.pi * L * area
    out, _ = trace(s, n=20000)
    # systematic allotment: each emitter's path count is within 1 of N·p_e, so the sum is near exact
    np.testing.assert_allclose(first_bounce_flux(out), total, rtol=2e-3)
    em = vpl.emitters(s, 1.0)
    assert list(em.kind) == [vpl.POINT, vpl.AREA, vpl.TRIANGLE]


def test_area_light_emits_along_minus_z_only():
    v, t = shapes.plane(400.0)
    m = np.eye(4)
    m[:3, 3] = [0, 0, 1]
    P = np.array([50.0, 50, 50])
    down = Scene(vertices=v, triangles=t, area_lights=AreaLights(matrix=[m], shape=[0], size=[[0.5, 0.5]], power=[P]))
    out, _ = trace(down, n=4000)
    # cosine emission toward a plane 1 m below, 200 m in every direction: all but ~1/(1 + 200²)
    np.testing.assert_allclose(first_bounce_flux(out), P, rtol=1e-3)
    m[:3, 2] *= -1  # flipped: it now faces up, away from the plane
    up = Scene(vertices=v, triangles=t, area_lights=AreaLights(matrix=[m], shape=[0], size=[[0.5, 0.5]], power=[P]))
    assert len(trace(up, n=4000)[0].lights) == 0


def test_sun_deposits_irradiance_times_projected_area():
    side, E, theta = 2.0, 3.0, math.radians(35)
    v, t = shapes.plane(side)
    d = [math.sin(theta), 0.0, -math.cos(theta)]
    for angle in (0.0, math.radians(10)):
        s = Scene(vertices=v, triangles=t, sun_lights=SunLights(direction=[d], strength=[[E] * 3], angle=[angle]))
        out, _ = trace(s, n=20000)
        # Φ = E · A · cos θ (a 10° sun disc averages cos over its cone: 0.2 % less)
        np.testing.assert_allclose(first_bounce_flux(out), E * side ** 2 * math.cos(theta), rtol=0.01)


def test_uniform_world_deposits_pi_L_on_each_face():
    # a uniform sky of radiance L gives irradiance πL on both faces of a plane: Φ = 2·πL·A;
    # this checks F = 4π²R²L, the flux of the world through the bounding sphere
    side, L = 2.0, 0.7
    v, t = shapes.plane(side)
    s = Scene(vertices=v, triangles=t, world_color=[L, L, L])
    out, _ = trace(s, n=40000)
    np.testing.assert_allclose(first_bounce_flux(out), 2 * np.pi * L * side ** 2, rtol=0.02)
    # and a closed box under a sky: the world's flux enters the bounding sphere, hits the outside
    box = closed_box(world_color=[L, L, L])
    out, _ = trace(box, n=40000)
    np.testing.assert_allclose(first_bounce_flux(out), np.pi * L * 6 * 4.0, rtol=0.02)


def test_emitters_and_allotment():
    pl = PointLights(position=[[0, 0, 0], [1, 0, 0], [0, 1, 0]], power=[[1, 1, 1], [0, 0, 0], [3, 3, 3]])
    s = closed_box(point_lights=pl)
    em = vpl.emitters(s, 1.0)
    assert list(em.index) == [0, 2]  # the dark light is not an emitter
    picks = vpl.allot(em.power, 1000, np.random.default_rng(1))
    assert np.all(np.diff(picks) >= 0)
    assert abs(np.sum(picks == 0) - 250) <= 1 and abs(np.sum(picks == 1) - 750) <= 1


# -- the furnace ----------------------------------------------------------------------------------

FURNACE_RHO, FURNACE_LE = 0.5, 1.0


def furnace(bounces, clamp=0.005, seed=0, n=20000, compensation=0):
    """The closed furnace box rendered by brute force; the clamp's compensation off by default (the
    clamp's own bias is measured here; test_vpl_compensation.py puts it back)."""
    s = closed_box(albedo=FURNACE_RHO, emission=FURNACE_LE)
    return render(s, RenderSettings(solver="BRUTE_FORCE", light_budget=4096, indirect_bounces=bounces,
                                    vpl_count=n, clamp=clamp, seed=seed, clamp_compensation=compensation))


def partial_sum(bounces):
    """A closed box of emission L_e and albedo ρ seen from inside: L_e (seen) + ρL_e (direct light)
    + one ρ more per indirect bounce: L_e Σ_{k=0}^{N+1} ρ^k for N indirect bounces."""
    return FURNACE_LE * sum(FURNACE_RHO ** k for k in range(bounces + 2))


def test_furnace_converges_to_the_geometric_series():
    """Tolerance 1 %: the direct part (4096 emitter samples clamped at their spacing near the edges)
    is 0.25 % dark; 10000 of the 20000 paths enter the box (the faces emit on both sides) and their
    noise in the mean is ~0.3 % per bounce; the clamp at 0.5 % of the diagonal costs < 0.2 %."""
    means = {}
    for n in (0, 1, 2, 4):
        out = furnace(n)
        means[n] = float(out.combined[..., :3].mean())
        print(f"furnace N={n}: {means[n]:.4f} vs {partial_sum(n):.4f} ({means[n] / partial_sum(n) - 1:+.4f})")
        assert means[n] == pytest.approx(partial_sum(n), rel=0.01)
    # each bounce adds about ρ times the previous one (the direct parts are identical: own stream)
    for a, b in ((0, 1), (1, 2)):
        step = means[b] - means[a]
        assert step == pytest.approx(FURNACE_LE * FURNACE_RHO ** (b + 1), rel=0.05)
    assert means[4] > means[2] > means[1] > means[0]


def test_furnace_clamping_bias_shrinks_with_the_clamp():
    """The first bounce, ρ²L_e = 0.25, with d_clamp from 16 % down to 1 % of the diagonal: the same
    VPLs, only their clamp changes, so the image grows monotonically; the lost energy is about
    linear in d_clamp (the clamped region near the edges and corners grows with it)."""
    direct = float(furnace(0).combined[..., :3].mean())
    errs = []
    for c in (0.16, 0.08, 0.04, 0.01):
        ind = float(furnace(1, clamp=c).combined[..., :3].mean()) - direct
        errs.append(ind / (FURNACE_LE * FURNACE_RHO ** 2) - 1)
    print("furnace first-bounce error at clamp 0.16, 0.08, 0.04, 0.01:", np.round(errs, 4))
    assert errs[0] < errs[1] < errs[2] < errs[3]
    assert -0.16 < errs[0] < -0.06  # ~10 % lost at d_clamp = 0.55 m in a 2 m box
    assert errs[1] == pytest.approx(errs[0] / 2, abs=0.02)  # about linear
    assert abs(errs[3]) < 0.02  # noise (~1 %) dominates at the small clamp


# -- skips, determinism, numerics -----------------------------------------------------------------

def test_zero_bounces_traces_no_path():
    s = closed_box(point_lights=PointLights(position=[[0, 0, 0.5]], power=[[100] * 3]))
    out = render(s, RenderSettings(solver="BRUTE_FORCE"))
    assert out.stats.vpls == 0 and out.stats.path_rays == 0 and out.stats.vpl_paths == 0
    assert any("no light paths" in k for k in out.stats.skips)
    assert out.stats.camera_rays == 24 * 24
    assert "VPL" not in out.stats.summary()
    assert len(trace(s, bounces=0)[0].lights) == 0
    on = render(s, RenderSettings(solver="BRUTE_FORCE", indirect_bounces=1, vpl_count=500))
    assert on.stats.vpls == 500 and on.stats.path_rays == 500 and on.stats.camera_rays == 24 * 24
    assert on.stats.lights == 1 + 500 and "(500 VPLs)" in on.stats.summary()
    assert "light paths" in on.stats.report()
    assert not any("no light paths" in k for k in on.stats.skips)
    assert on.combined[..., :3].mean() > out.combined[..., :3].mean()


def test_no_emitters_no_paths():
    out = render(closed_box(), RenderSettings(indirect_bounces=2))
    assert out.stats.path_rays == 0 and any("no emitters" in k for k in out.stats.skips)


@pytest.mark.parametrize("solver", ["BRUTE_FORCE", "MRCS"])
def test_deterministic_across_thread_counts(solver):
    s = closed_box(point_lights=PointLights(position=[[0.3, 0, 0.5], [-0.5, 0.2, -0.2]],
                                            power=[[100, 80, 60], [20, 30, 40]], radius=[0.0, 0.2]))
    kw = dict(solver=solver, indirect_bounces=3, vpl_count=3000, rows=64, columns=200, seed=5)
    a = render(s, RenderSettings(threads=1, **kw))
    b = render(s, RenderSettings(threads=2, **kw))
    assert np.array_equal(a.combined, b.combined)
    assert a.stats.vpls == b.stats.vpls > 3000
    va, _ = trace(s, n=3000, bounces=3, threads=1)
    vb, _ = trace(s, n=3000, bounces=3, threads=2)
    assert np.array_equal(va.lights.position, vb.lights.position)
    assert np.array_equal(va.lights.intensity, vb.lights.intensity)
    # another seed, other paths
    vc, _ = trace(s, n=3000, bounces=3, seed=6)
    assert not np.array_equal(va.lights.position[:100], vc.lights.position[:100])


def test_solvers_shade_the_vpls_together_with_the_direct_lights():
    s = closed_box(point_lights=PointLights(position=[[0.3, 0, 0.5]], power=[[100, 80, 60]]))
    kw = dict(indirect_bounces=2, vpl_count=2000)
    ref = render(s, RenderSettings(solver="BRUTE_FORCE", **kw)).combined[..., :3]
    direct = render(s, RenderSettings(solver="BRUTE_FORCE")).combined[..., :3]
    assert ref.mean() > 1.3 * direct.mean()  # ρ = 0.6: indirect light is a large share
    for solver in ("MRCS", "VISIBILITY_CLUSTERING", "LIGHTSLICE"):
        out = render(s, RenderSettings(solver=solver, rows=100, columns=400, visibility_clusters=200,
                                       slices=16, global_clusters=100, slice_columns=300, **kw))
        assert out.stats.solver == solver and out.stats.vpls > 2000
        err = np.linalg.norm(out.combined[..., :3] - ref) / np.linalg.norm(ref)
        assert err < 0.1, (solver, err)


def test_extreme_powers_give_no_nan():
    m = np.eye(4)
    m[:3, 3] = [0, 0, 0.9]
    s = closed_box(point_lights=PointLights(position=[[0.5, 0, 0], [-0.5, 0, 0]], power=[[1e6] * 3, [1e-6] * 3]),
                   area_lights=AreaLights(matrix=[m], shape=[0], size=[[0.3, 0.3]], power=[[1e-6, 1e6, 1e-6]]))
    out = render(s, RenderSettings(solver="BRUTE_FORCE", indirect_bounces=3, vpl_count=2000))
    assert np.all(np.isfinite(out.combined)) and out.stats.vpl_dropped == 0 and out.stats.nonfinite_values == 0
    v, _ = trace(s, n=2000, bounces=3)
    assert np.all(np.isfinite(v.lights.intensity)) and np.all(v.lights.intensity >= 0)
    assert np.all(np.isfinite(v.lights.position))


def test_non_finite_albedo_is_guarded_and_counted():
    # a broken material (NaN reflectance) on one face: its VPLs are left out and counted
    v, t = shapes.box((-1, -1, -1), (1, 1, 1))
    s = Scene(vertices=v, triangles=t[:, ::-1].copy(), material_index=[0] * 10 + [1] * 2,
              materials=Materials([[RHO] * 3, [np.nan, 0.5, 0.5]], [[0] * 3] * 2, ["walls", "broken"]),
              point_lights=PointLights(position=[[0, 0, 0]], power=[[100] * 3]),
              camera=Camera.look_at([0, 0, 0], [0, -1, -0.3], fov_y=1.5), resolution=(16, 16))
    vp, stats = trace(s, n=6000, bounces=2)
    assert vp.dropped > 0 and stats.vpl_dropped == vp.dropped
    assert np.all(np.isfinite(vp.lights.intensity)) and np.all(np.isfinite(vp.flux))
    out = render(s, RenderSettings(solver="BRUTE_FORCE", indirect_bounces=2, vpl_count=6000))
    assert out.stats.vpl_dropped > 0 and any("non-finite" in w for w in out.warnings)
    assert np.all(np.isfinite(out.combined))


@pytest.mark.parametrize("field,value", [("indirect_bounces", -1), ("indirect_bounces", 65), ("vpl_count", 0),
                                         ("clamp", -0.1), ("clamp", 1.5), ("clamp", float("nan")), ("clamp", "big")])
def test_bad_indirect_settings_are_refused(field, value):
    problems = RenderSettings(**{field: value}).validate()
    assert problems and field in problems[0]


def test_default_settings():
    s = RenderSettings()
    assert (s.indirect_bounces, s.vpl_count, s.clamp) == (0, 10000, 0.01) and not s.validate()
    assert s.clamp_compensation >= 0


# -- textures and environment maps (core.textures, core.environment) -----------------------------

def _textured_box(texel):
    textures = pytest.importorskip("core.textures")
    s = closed_box(point_lights=PointLights(position=[[0.2, 0.1, 0.3]], power=[[100, 100, 100]]))
    img = np.zeros((2, 2, 3), np.float32)
    img[:, 0], img[:, 1] = texel  # left half, right half
    s.materials = Materials([[0, 0, 0]], [[0, 0, 0]], ["tex"], albedo_texture=[0], albedo_texture_scale=[[1, 1, 1]])
    s.textures = textures.Textures([img], closest=[True])
    s.uv = np.tile(np.float32([[0.1, 0.5], [0.2, 0.5], [0.15, 0.6]]), (len(s.triangles), 1, 1))  # left half
    return s


def test_vpls_take_the_albedo_texture():
    s = _textured_box(([0.3, 0.2, 0.1], [0.9, 0.9, 0.9]))
    out, _ = trace(s)
    np.testing.assert_allclose(out.lights.intensity.sum(0) * np.pi, 100 * np.array([0.3, 0.2, 0.1]), rtol=1e-5)


def test_environment_map_paths_carry_its_power():
    environment = pytest.importorskip("core.environment")
    from core.textures import Textures
    h, w = 32, 64
    img = np.full((h, w, 3), 0.2, np.float32)
    img[20:24, 10:14] = [40.0, 30.0, 20.0]  # a sun-like spot above the horizon
    side = 2.0
    v, t = shapes.plane(side)
    s = Scene(vertices=v, triangles=t)
    s.textures, s.world_texture = Textures([img]), 0
    # both faces of the plane: Φ = A · ∫ L |cos θ| dω, by quadrature over a fine stratified sphere
    u = (np.stack(np.meshgrid(np.arange(1000), np.arange(1000)), -1).reshape(-1, 2) + 0.5) / 1000
    d = vpl.sampling.uniform_sphere(u)
    expected = side ** 2 * 4 * np.pi * np.mean(environment.background(s, d) * np.abs(d[:, 2:3]), 0)
    out, _ = trace(s, n=40000)
    np.testing.assert_allclose(first_bounce_flux(out), expected, rtol=0.03)
