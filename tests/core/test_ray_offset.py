"""The ray offset δ (core.render.ray_offset, docs/architecture.md §7): an occluder nearer a receiver
than δ is missed, so δ must be small; a surface must never shadow itself, so δ must exceed the
float32 rounding of the gather points anywhere in the scene's box.

Closed forms: a Lambert plane of albedo ρ under a hard sun of irradiance E at angle θ from its
normal has radiance ρ E cos θ / π, and 0 where an opaque sheet blocks the sun.
"""
import numpy as np
import pytest

from core import shapes
from core.render import ray_offset, render
from core.scene import Camera, Materials, Scene, SunLights
from core.settings import RenderSettings

ALBEDO, E = 0.5, 3.0


def tilt(angle):
    """(3, 3) rotation by ``angle`` [rad] about the axis (1, 2, 0)/√5."""
    k = np.float64([1.0, 2.0, 0.0]) / np.sqrt(5.0)
    cross = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(angle) * cross + (1 - np.cos(angle)) * cross @ cross


def ground_scene(ground=200.0, res=32, frame=2.0, toward=(0.0, 0.0, 1.0), shift=(0.0, 0.0, 0.0), scale=1.0,
                 sheet_height=None, rotation=np.eye(3)):
    """A ``ground`` m square Lambert ground at z = 0 (its diagonal makes the scene's D), seen from
    above by an orthographic camera framing ``frame`` m of it, under a hard sun from ``toward``;
    with ``sheet_height``, a 1 m square sheet at that height over the frame's centre that casts
    shadows but is hidden from the camera. Every length × ``scale``, then the whole scene (sun
    and camera too) turned by ``rotation`` and moved by ``shift``."""
    meshes = [(*shapes.plane(ground), 0)]
    if sheet_height is not None:
        meshes.append((*shapes.plane(1.0, z=sheet_height), 0))
    v, t, m = shapes.merge(meshes)
    shift = np.float64(shift)
    v = (v.astype(np.float64) * scale @ rotation.T + shift).astype(np.float32)
    toward = rotation @ (np.float64(toward) / np.linalg.norm(toward))
    camera = Camera.look_at(shift + rotation @ [0, 0, 10 * scale], shift, up=rotation @ [0, 1, 0],
                            ortho_scale=frame * scale)
    camera.clip_start, camera.clip_end = 1e-3 * scale, 1e3 * scale
    return Scene(vertices=v, triangles=t, material_index=m, camera_visible=np.arange(len(t)) < 2,
                 materials=Materials([[ALBEDO] * 3], [[0, 0, 0]], ["ground"]),
                 sun_lights=SunLights(direction=[-toward], strength=[[E] * 3], angle=[0.0]),
                 camera=camera,
                 resolution=(res, res))


def test_a_sheet_a_millimetre_over_a_200_m_ground_shadows_it():
    # D = 283 m: the former δ = 1e-5 · D = 2.8 mm put the shadow rays' origins above the sheet, so
    # the ground under it came out sunlit (the trees' light through crossing and touching leaves)
    s = ground_scene(sheet_height=1e-3)
    assert ray_offset(s) < 1e-3 / 2
    img = render(s, RenderSettings(solver="BRUTE_FORCE")).combined[..., :3]
    c = (np.arange(32) + 0.5) / 32 * 2.0 - 1.0
    x, y = np.meshgrid(c, c)
    under = (np.abs(x) < 0.5) & (np.abs(y) < 0.5)
    assert np.all(img[under] == 0)
    np.testing.assert_allclose(img[~under], ALBEDO * E / np.pi, rtol=1e-5)


@pytest.mark.parametrize("scale", [1e-3, 1.0, 1e4])
@pytest.mark.parametrize("shift", [(0.0, 0.0, 0.0), (3e3, -2e3, 5e2)])
@pytest.mark.parametrize("elevation", [1.0, 5.0, 60.0])
def test_no_surface_shadows_itself_at_any_scale_position_or_sun_height(scale, shift, elevation):
    # grazing suns, a tilted ground (whose points float32 cannot hold exactly on its plane) and a
    # scene far from the origin (where float32 steps are coarse) are where a too-small offset lets
    # a receiver's own triangle block its shadow rays (measured: an offset of one float32 step fails
    # 3 of these 18 cases, a quarter of a step all 18; two steps pass, and δ is 32)
    a = np.radians(elevation)
    toward = (np.cos(a) * 0.6, np.cos(a) * 0.8, np.sin(a))
    s = ground_scene(ground=200.0, res=24, frame=150.0, toward=toward, shift=np.float64(shift) * scale, scale=scale,
                     rotation=tilt(0.7))
    img = render(s, RenderSettings(solver="BRUTE_FORCE")).combined[..., :3]
    np.testing.assert_allclose(img, ALBEDO * E * np.sin(a) / np.pi, rtol=1e-4)
