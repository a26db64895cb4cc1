"""Emission colour textures: a quad whose emission is an image, half black and half white.

The textured quad must light the floor exactly as the same quad whose white half emits a constant
radiance and whose black half does not (same geometry, brute force), the camera must see the
texture, and light paths must leave only the white half with the texture's power."""
import numpy as np

from core import shapes, vpl
from core.lights import build_light_set
from core.render import render
from core.scene import Camera, Materials, Scene
from core.settings import RenderSettings
from core.textures import Textures, emission_color

L = 6.0  # radiance of the white texels
RES = 40
SIZE = 4.0


def _scene(textured: bool) -> Scene:
    """Floor (z = 0, 4 m) and a 1 m emissive quad at z = 0.4 split at x = 0 into two quads; seen
    from straight above by an orthographic camera framing the floor."""
    left = shapes.quad((-0.5, -0.5, 0.4), (0.5, 0, 0), (0, 1, 0))
    right = shapes.quad((0.0, -0.5, 0.4), (0.5, 0, 0), (0, 1, 0))
    if textured:
        meshes = [(*shapes.plane(SIZE), 0), (*left, 1), (*right, 1)]
        mats = Materials([[0.5] * 3, [0, 0, 0]], [[0, 0, 0], [0, 0, 0]], ["floor", "lamp"],
                         emission_texture=[-1, 0], emission_texture_scale=[[1, 1, 1], [L, L, L]])
    else:
        meshes = [(*shapes.plane(SIZE), 0), (*left, 1), (*right, 2)]
        mats = Materials([[0.5] * 3, [0, 0, 0], [0, 0, 0]], [[0, 0, 0], [0, 0, 0], [L, L, L]],
                         ["floor", "dark", "lamp"])
    v, t, m = shapes.merge(meshes)
    # UVs: u runs 0 → 1 across the lamp (x = −0.5 … 0.5), v 0 → 1 along y; the floor reads none
    uv = np.zeros((len(t), 3, 2), np.float32)
    lamp = m > 0
    corners = v[t[lamp]]
    uv[lamp] = np.stack([corners[..., 0] + 0.5, corners[..., 1] + 0.5], -1)
    tex = Textures([np.float32([[[0, 0, 0], [1, 1, 1]]])], closest=[True])  # 1 × 2: black | white
    return Scene(vertices=v, triangles=t, material_index=m, materials=mats, uv=uv if textured else None,
                 textures=tex if textured else Textures(),
                 camera=Camera.look_at([0, 0, 10], [0, 0, 0], up=[0, 1, 0], ortho_scale=SIZE),
                 resolution=(RES, RES))


def _x_of_columns():
    return (np.arange(RES) + 0.5) / RES * SIZE - SIZE / 2


def test_emission_color_reads_the_texture_at_each_point():
    s = _scene(True)
    lamp = np.flatnonzero(s.material_index == 1)
    # barycentric centre of each lamp triangle: the left quad's are black, the right quad's white
    got = emission_color(s, lamp, np.full(len(lamp), 1 / 3), np.full(len(lamp), 1 / 3))
    x = s.vertices[s.triangles[lamp]].mean(1)[:, 0]
    np.testing.assert_allclose(got, np.repeat(np.where(x[:, None] > 0, L, 0.0), 3, 1))
    assert s.materials.emits(len(s.textures)).tolist() == [False, True]


def test_mesh_light_samples_carry_the_texel_at_their_point():
    s = _scene(True)
    lights = build_light_set(s, 512, np.random.default_rng(0))
    # black samples have zero power and are dropped; every other sample sits on the white half
    assert 200 < len(lights) < 320
    assert np.all(lights.position[:, 0] > -1e-6)
    ref = build_light_set(_scene(False), 512, np.random.default_rng(0))
    np.testing.assert_allclose(lights.intensity.sum(0), ref.intensity.sum(0), rtol=1e-6)


def test_a_half_black_emitter_lights_only_its_white_half_footprint_and_the_camera_sees_it():
    settings = RenderSettings(solver="BRUTE_FORCE", light_budget=2048)
    img = render(_scene(True), settings).combined[..., :3].astype(np.float64)
    ref = render(_scene(False), settings).combined[..., :3].astype(np.float64)
    err = np.linalg.norm(img - ref) / np.linalg.norm(ref)
    assert err < 0.01, err
    x = _x_of_columns()
    # the camera sees the lamp from above: white texels at radiance L, black ones at 0
    rows = slice(RES // 2 - 3, RES // 2 + 3)
    white = (x > 0.05) & (x < 0.45)
    black = (x < -0.05) & (x > -0.45)
    np.testing.assert_allclose(img[rows][:, white], L, rtol=1e-6)
    np.testing.assert_allclose(img[rows][:, black], 0.0, atol=1e-9)
    # the floor beside the lamp: lit under the white side, a small fraction of that on the other
    floor_rows = slice(RES // 2 - 2, RES // 2 + 2)
    near_white = img[floor_rows][:, (x > 0.55) & (x < 0.8)].mean()
    near_black = img[floor_rows][:, (x < -0.55) & (x > -0.8)].mean()
    assert near_white > 4 * near_black > 0, (near_white, near_black)


def test_light_paths_leave_only_the_white_half_with_the_texture_power():
    for textured in (True, False):
        s = _scene(textured)
        centre, radius = vpl.geometry_sphere(s)
        em = vpl.emitters(s, radius)
        # the textured lamp's power: its mean texel (L/2) over the whole quad = L over the white half
        np.testing.assert_allclose(em.power.sum(0), 2 * np.pi * L * 0.5, rtol=1e-5)
        origin, direction, flux = vpl.emit(s, em, 4000, centre, radius, 1e-5, np.random.default_rng(1))
        np.testing.assert_allclose(flux.sum(0), 2 * np.pi * L * 0.5, rtol=0.02)
        carries = np.any(flux > 0, 1)
        assert np.all(origin[carries, 0] > -1e-4)


def test_emission_texture_survives_save_and_load(tmp_path):
    s = _scene(True)
    s.save(tmp_path / "lamp.npz")
    t = Scene.load(tmp_path / "lamp.npz")
    np.testing.assert_array_equal(t.materials.emission_texture, s.materials.emission_texture)
    np.testing.assert_array_equal(t.materials.emission_texture_scale, s.materials.emission_texture_scale)
    lamp = np.flatnonzero(s.material_index == 1)
    b = np.full(len(lamp), 1 / 3)
    np.testing.assert_array_equal(emission_color(t, lamp, b, b), emission_color(s, lamp, b, b))
