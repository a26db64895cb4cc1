"""Environment maps: Blender's equirectangular convention, background lookups, and importance
sampling into directional lights that integrate the map's irradiance without bias."""
import numpy as np
import pytest

from core import environment
from core.lights import DIRECTIONAL, build_light_set
from core.render import render
from core.scene import Camera, PointLights, Scene
from core.settings import RenderSettings
from core.textures import Textures

from scenes import ALBEDO, plane_scene


def rot_z(deg):
    a = np.radians(deg)
    return np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])


def sky_image(h=32, w=64, spot=None, seed=0):
    """A smooth HDR sky (brighter toward the zenith, coloured) with optional bright spots
    spot = (row, col, size, value)."""
    rng = np.random.default_rng(seed)
    v = (np.arange(h) + 0.5) / h
    u = (np.arange(w) + 0.5) / w
    img = np.empty((h, w, 3), np.float32)
    img[..., 0] = 0.2 + 0.8 * v[:, None] + 0.1 * np.sin(2 * np.pi * u)[None]
    img[..., 1] = 0.3 + 0.5 * v[:, None] ** 2
    img[..., 2] = 0.5 + 0.3 * np.cos(2 * np.pi * u)[None] * v[:, None]
    img *= 1 + 0.05 * rng.random((h, w, 1)).astype(np.float32)
    if spot is not None:
        r, c, size, value = spot
        img[r:r + size, c:c + size] = value
    return img


def env_scene(img, rotation=None, strength=(1.0, 1.0, 1.0), srgb=False, closest=False, **kw) -> Scene:
    s = plane_scene(**kw)
    s.textures = Textures([img], [srgb], [closest])
    s.world_texture = 0
    s.world_strength = np.float32(strength)
    if rotation is not None:
        s.world_rotation = np.float32(rotation)
    return s


def irradiance_reference(scene, normal, n=16):
    """∫ L(ω) max(0, n·ω) dω by the midpoint rule, n² points per texel (the bilinear lookup is
    piecewise smooth, so this is accurate to ~1e-5)."""
    h, w = scene.textures.images[scene.world_texture].shape[:2]
    u = (np.arange(w * n) + 0.5) / (w * n)
    v = (np.arange(h * n) + 0.5) / (h * n)
    uu, vv = np.meshgrid(u, v)
    b = environment.equirect_direction(np.stack([uu.ravel(), vv.ravel()], 1))
    L = environment.texture_radiance(scene, b)
    nb = np.asarray(scene.world_rotation, np.float64) @ np.asarray(normal, np.float64)  # normal in map space
    sin_t = np.sqrt(np.maximum(0, 1 - b[:, 2] ** 2))
    return (L * (np.maximum(0, b @ nb) * sin_t)[:, None]).sum(0) * 2 * np.pi ** 2 / (len(u) * len(v))


def irradiance_estimate(dirs, e, normal):
    return (e * np.maximum(0, dirs @ np.asarray(normal, np.float64))[:, None]).sum(0)


# -- convention -----------------------------------------------------------------------------------

def test_equirect_convention_is_cycles():
    # +X is the image centre, +Y a quarter to the left (u = 0.25), +Z the top row, −Z the bottom
    b = np.array([[1, 0, 0], [0, 1, 0], [0, -1, 0], [-1, 1e-12, 0], [0, 0, 1], [0, 0, -1]], np.float64)
    uv = environment.equirect_uv(b)
    np.testing.assert_allclose(uv[:3], [[0.5, 0.5], [0.25, 0.5], [0.75, 0.5]], atol=1e-12)
    np.testing.assert_allclose(uv[3, 0] % 1.0, 0.0, atol=1e-9)
    np.testing.assert_allclose(uv[4:, 1], [1.0, 0.0], atol=1e-12)
    rng = np.random.default_rng(1)
    d = rng.normal(size=(100, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    np.testing.assert_allclose(environment.equirect_direction(environment.equirect_uv(d)), d, atol=1e-12)
    np.testing.assert_allclose(environment.equirect_uv(np.zeros((1, 3))), [[0, 0]])


def test_background_reads_the_texel_in_each_direction_with_the_rotation():
    h, w = 8, 16
    img = np.random.default_rng(2).random((h, w, 3)).astype(np.float32)
    s = env_scene(img, strength=(2, 2, 2), closest=True)
    ii, jj = np.meshgrid(np.arange(h), np.arange(w), indexing="ij")
    uv = np.stack([(jj.ravel() + 0.5) / w, (ii.ravel() + 0.5) / h], 1)
    b = environment.equirect_direction(uv)
    np.testing.assert_allclose(environment.background(s, b), 2 * img.reshape(-1, 3), rtol=1e-6)
    # a map rotated 90° about Z (b = R d) shows texel (i, j) along d = Rᵀ b
    s.world_rotation = np.float32(rot_z(90))
    np.testing.assert_allclose(environment.background(s, b @ rot_z(90)), 2 * img.reshape(-1, 3), rtol=1e-5)


def test_uniform_world_background_and_camera_misses():
    s = Scene(world_color=[0.1, 0.2, 0.3], camera=Camera.look_at([0, 0, 0], [1, 0, 0]), resolution=(4, 4))
    np.testing.assert_allclose(environment.background(s, np.eye(3)), [[0.1, 0.2, 0.3]] * 3, rtol=1e-6)
    # with a map, each background pixel of a render is the map along the pixel centre's ray
    img = sky_image(16, 32)
    s.textures, s.world_texture = Textures([img]), 0
    s.resolution = (12, 9)
    out = render(s, RenderSettings(solver="BRUTE_FORCE"))
    from core.gather import camera_rays
    iy, ix = np.divmod(np.arange(12 * 9), 12)
    _, d, _ = camera_rays(s, ix + 0.5, iy + 0.5)
    np.testing.assert_allclose(out.combined[..., :3].reshape(-1, 3), environment.background(s, d), rtol=1e-5)


# -- importance sampling --------------------------------------------------------------------------

@pytest.mark.parametrize("rotation", [None, rot_z(37) @ np.array([[1, 0, 0], [0, 0.8, -0.6], [0, 0.6, 0.8]])])
def test_importance_sampling_converges_to_the_hemisphere_integral(rotation):
    s = env_scene(sky_image(spot=(24, 10, 2, 200.0)), rotation=rotation)
    normal = [0.0, 0.0, 1.0]
    ref = irradiance_reference(s, normal)
    errors = []
    for k in (256, 4096, 65536):
        d, e = environment.sample(s, k, np.random.default_rng(3))
        errors.append(np.abs(irradiance_estimate(d, e, normal) / ref - 1).max())
    assert errors[-1] < 2e-3, errors
    assert errors[-1] < errors[0], errors
    # unbiased: the mean over seeds at K = 256 is within its standard error of the integral
    est = np.array([irradiance_estimate(*environment.sample(s, 256, np.random.default_rng(seed)), normal)
                    for seed in range(40)])
    se = est.std(0, ddof=1) / np.sqrt(len(est))
    assert np.all(np.abs(est.mean(0) - ref) <= 4 * se + 1e-4 * ref), (est.mean(0), ref, se)


def test_sampled_power_matches_the_map_over_the_whole_sphere():
    # Σ E_k over all K lights estimates ∫ L dω = 4π · mean radiance, for any normal distribution
    s = env_scene(sky_image(spot=(5, 40, 3, 50.0)), strength=(1.5, 1.0, 0.5))
    d, e = environment.sample(s, 16384, np.random.default_rng(0))
    np.testing.assert_allclose(e.sum(0), 4 * np.pi * environment.mean_radiance(s, 8), rtol=5e-3)
    np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1, rtol=1e-9)


def test_importance_beats_uniform_sampling_at_equal_k():
    # a dim sky with one small bright spot (a sun-like texel block): uniform directions mostly
    # miss the spot, importance sampling puts most of the K lights on it
    s = env_scene(sky_image(64, 128, spot=(44, 70, 2, 5000.0)) * np.float32(0.2))
    normal = [0.0, 0.0, 1.0]
    ref = irradiance_reference(s, normal, n=8)
    rel = {}
    for importance in (True, False):
        est = np.array([irradiance_estimate(*environment.sample(s, 256, np.random.default_rng(seed), importance),
                                            normal) for seed in range(30)])
        rel[importance] = np.sqrt(np.mean((est / ref - 1) ** 2))
    assert rel[True] < 0.05, rel
    assert rel[True] * 10 < rel[False], rel


def test_render_of_a_plane_under_an_environment():
    # brute force through the whole pipeline, default K: L = ρ/π · E everywhere on the plane
    s = env_scene(sky_image(spot=(26, 30, 2, 100.0)), res=8)
    out = render(s, RenderSettings(solver="BRUTE_FORCE"))
    assert not out.warnings, out.warnings
    E = irradiance_reference(s, [0, 0, 1])
    np.testing.assert_allclose(out.combined[..., :3], np.broadcast_to(ALBEDO / np.pi * E, (8, 8, 3)), rtol=0.01)
    ls = build_light_set(s, 64, np.random.default_rng(0), environment_lights=300)
    assert len(ls) == 300 and np.all(ls.kind == DIRECTIONAL)


def test_a_uniform_map_gives_the_uniform_sky_result():
    # a constant map of radiance L is the uniform world of radiance L (furnace: ρ L); K = 1024
    # stratified directions leave ~1 % of noise, as the uniform sky's test in test_closed_forms
    s = env_scene(np.full((8, 16, 3), 0.7, np.float32), res=4)
    out = render(s, RenderSettings(solver="BRUTE_FORCE"))
    np.testing.assert_allclose(out.combined[..., :3], ALBEDO * 0.7 * np.ones((4, 4, 3)), rtol=1.5e-2)
    np.testing.assert_allclose(environment.mean_radiance(s), 0.7, rtol=1e-6)


@pytest.mark.parametrize("case", ["black", "one_pixel", "one_by_one", "huge", "srgb_one_pixel"])
def test_degenerate_maps_give_no_nan(case):
    img = np.zeros((16, 32, 3), np.float32)
    srgb = False
    if case == "one_pixel":
        img[12, 7] = 1e6
    elif case == "one_by_one":
        img = np.float32([[[0.3, 0.2, 0.1]]])
    elif case == "huge":
        img[:] = 1e-6
        img[0, 0] = 1e30
    elif case == "srgb_one_pixel":
        img[15, 31] = 1.0  # at the top row: the bilinear lookup wraps into the bottom row (REPEAT)
        srgb = True
    s = env_scene(img, srgb=srgb, res=8, point_lights=PointLights(position=[[0, 0, 1]], power=[[10] * 3]))
    d, e = environment.sample(s, 512, np.random.default_rng(0))
    assert np.all(np.isfinite(d)) and np.all(np.isfinite(e)) and np.all(e >= 0)
    if case == "black":
        assert len(d) == 0
    else:
        assert len(d) > 0
    out = render(s, RenderSettings(solver="BRUTE_FORCE"))
    assert np.all(np.isfinite(out.combined))
    if case in ("one_pixel", "one_by_one", "srgb_one_pixel"):
        ref = irradiance_reference(s, [0, 0, 1], n=8)
        np.testing.assert_allclose(irradiance_estimate(d, e, [0, 0, 1]), ref, rtol=0.05, atol=1e-9)


def test_seeds_are_deterministic():
    s = env_scene(sky_image())
    a = environment.sample(s, 100, np.random.default_rng(9))
    b = environment.sample(s, 100, np.random.default_rng(9))
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])


def test_no_environment_means_no_samples_and_the_uniform_world():
    s = plane_scene()
    s.world_color = np.float32([0.1, 0.1, 0.1])
    d, e = environment.sample(s, 10, np.random.default_rng(0))
    assert len(d) == 0
    assert not environment.has_environment(s)
    s.textures, s.world_texture = Textures([np.ones((2, 2, 3))]), 3  # out of range: uniform world
    assert not environment.has_environment(s)
    np.testing.assert_allclose(environment.mean_radiance(s), 0.1, rtol=1e-6)


def two_hemispheres(tilt_deg=60.0, top=(1.0, 0.3, 0.05), bottom=(0.05, 0.3, 1.0), res=4):
    """A plane under a map of two uniform hemispheres of different colours (nearest lookup, so the
    boundary is sharp), the map tilted by ``tilt_deg`` about x: the plane's normal is that far from
    the top hemisphere's pole, and E = π (L_top (1 + cos θ) + L_bottom (1 − cos θ)) / 2 per channel."""
    h, w = 32, 64
    img = np.empty((h, w, 3), np.float32)
    img[h // 2:], img[:h // 2] = top, bottom
    t = np.radians(tilt_deg)
    rot = np.array([[1, 0, 0], [0, np.cos(t), -np.sin(t)], [0, np.sin(t), np.cos(t)]])
    s = env_scene(img, rotation=rot, closest=True, res=res)
    E = np.pi * (np.asarray(top) * (1 + np.cos(t)) + np.asarray(bottom) * (1 - np.cos(t))) / 2
    return s, ALBEDO / np.pi * E


def test_an_environments_colour_is_exact_unshadowed():
    # one analytic emitter per colour channel (lights.environment_channels): each channel's light is
    # its irradiance table's, so the colour is exact, not only the brightness (measured: within
    # 7e-5 in every channel; a luminance ratio over 1024 shared samples left the colour to their
    # estimate, and the samples alone are 0.5–3 % off per channel)
    s, ref = two_hemispheres()
    ls = build_light_set(s, 64, np.random.default_rng(0))
    assert len(ls.emitters) == 3 and len(ls) == environment.DEFAULT_LIGHTS
    for c in range(3):  # each emitter's samples carry one channel only
        on = ls.emitter == c
        assert np.all(ls.intensity[on][:, np.arange(3) != c] == 0) and np.all(ls.intensity[on][:, c] > 0)
    for seed in (0, 1):
        out = render(s, RenderSettings(solver="BRUTE_FORCE", seed=seed)).combined[..., :3]
        np.testing.assert_allclose(out, np.broadcast_to(ref, out.shape), rtol=1e-3)
