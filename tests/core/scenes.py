"""Small scenes built in Python for the core tests (no Blender)."""
from __future__ import annotations

import numpy as np

from core import shapes
from core.scene import AreaLights, Camera, Materials, PointLights, Scene, SunLights

ALBEDO = 0.5


def plane_scene(res=32, size=4.0, albedo=ALBEDO, **lights) -> Scene:
    """A square plane at z = 0 seen from straight above by an orthographic camera that frames it."""
    v, t = shapes.plane(size)
    return Scene(vertices=v, triangles=t, materials=Materials([[albedo] * 3], [[0, 0, 0]], ["plane"]),
                 camera=Camera.look_at([0, 0, 10], [0, 0, 0], up=[0, 1, 0], ortho_scale=size),
                 resolution=(res, res), **lights)


def pixel_centres(res=32, size=4.0):
    """World x, y (res, res) of the pixel centres of ``plane_scene`` (row 0 at the bottom)."""
    c = (np.arange(res) + 0.5) / res * size - size / 2
    x, y = np.meshgrid(c, c)
    return x, y


def occluded_scene(n_lights=400, res=48, seed=3) -> Scene:
    """A plane with a box on it under n point lights that all see most of the plane."""
    rng = np.random.default_rng(seed)
    v, t, m = shapes.merge([(*shapes.plane(6), 0), (*shapes.box((-0.5, -0.5, 0), (0.5, 0.5, 1)), 0)])
    pos = np.stack([rng.uniform(-3, 3, n_lights), rng.uniform(-3, 3, n_lights), rng.uniform(1.5, 3, n_lights)], 1)
    return Scene(vertices=v, triangles=t, material_index=m,
                 materials=Materials([[0.7, 0.6, 0.5]], [[0, 0, 0]], ["m"]),
                 point_lights=PointLights(position=pos, power=rng.uniform(1, 20, (n_lights, 3))),
                 camera=Camera.look_at([0, -6, 6], [0, 0, 0], fov_y=0.8), resolution=(res, res))


def mixed_scene(res=32) -> Scene:
    """Every emitter kind at once, over a plane with a box (for solver agreement tests)."""
    s = occluded_scene(50, res)
    s.sun_lights = SunLights(direction=[[0.3, 0.2, -1]], strength=[[2, 2, 2]], angle=[0.1])
    m = np.eye(4)
    m[:3, 3] = [1.5, 1.5, 2.0]
    s.area_lights = AreaLights(matrix=[m], shape=[0], size=[[0.5, 0.5]], power=[[100, 80, 60]])
    s.world_color = np.float32([0.05, 0.06, 0.08])
    return s
