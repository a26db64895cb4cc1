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


def glossy_scene(res=20) -> Scene:
    """A glossy dielectric plane (roughness 0.3) with a coated box on it, under a square light, a
    disk light, a sphere light and a sky: every analytic kind, shadows, both GGX lobes."""
    from core.scene import AREA_DISK, AREA_SQUARE
    v, t, m = shapes.merge([(*shapes.plane(4), 0), (*shapes.box((-0.3, -0.3, 0), (0.3, 0.3, 0.4)), 1)])
    mats = Materials([[0.5, 0.5, 0.5], [0.2, 0.3, 0.6]], [[0, 0, 0]] * 2, ["floor", "box"], roughness=[0.3, 0.5],
                     specular_f0=[0.04, 0.04], coat_weight=[0.0, 1.0], coat_roughness=[0.03, 0.1])
    m1, m2 = np.eye(4), np.eye(4)
    m1[:3, 3] = [0.4, 0.3, 0.9]
    m2[:3, 3] = [-0.7, -0.2, 0.7]
    s = Scene(vertices=v, triangles=t, material_index=m, materials=mats,
              area_lights=AreaLights(matrix=[m1, m2], shape=[AREA_SQUARE, AREA_DISK], size=[[0.6, 0.6], [0.4, 0.4]],
                                     power=[[30.0] * 3, [15.0] * 3]),
              point_lights=PointLights(position=[[0.9, -0.8, 0.5]], power=[[20.0] * 3], radius=[0.1]),
              camera=Camera.look_at([0, -3, 2.5], [0, 0, 0], fov_y=0.8), resolution=(res, res))
    s.world_color = np.float32([0.05, 0.06, 0.08])
    return s


class Prepared:
    """A scene's light set, gather points, tracer and brute-force radiance, built as render() does
    with seed 0 (the lights and pixels streams), for calling the solvers directly."""

    def __init__(self, scene: Scene, budget: int = 16):
        from core import matrix
        from core.gather import gather
        from core.lights import build_light_set
        from core.render import clean_geometry, ray_offset
        from core.streams import Streams
        from core.visibility import RayTracer
        streams = Streams.from_seed(0)
        keep = clean_geometry(scene, [])
        self.scene = scene
        self.lights = build_light_set(scene, budget, streams.lights)
        self.tracer = RayTracer(scene.vertices, scene.triangles[keep])
        self.gp, self.film = gather(scene, self.tracer, 1, streams.pixels)
        self.delta = ray_offset(scene)
        self.scale = scene.diagonal()
        self.reference = matrix.shade_sum(self.gp, self.lights, self.tracer, self.delta)

    def context(self, seed: int = 0, stats=None, **settings):
        """A SolveContext over this scene's gather points and lights with fresh streams of ``seed``
        and RenderSettings(**settings)."""
        from core.settings import RenderSettings
        from core.solve_context import SolveContext
        from core.streams import Streams
        return SolveContext(gp=self.gp, window=self.film.window, lights=self.lights, tracer=self.tracer,
                            delta=self.delta, scale=self.scale, settings=RenderSettings(**settings),
                            streams=Streams.from_seed(seed), stats=stats)

    def mrcs(self, rows, cols, seed):
        from core import mrcs
        return mrcs.solve(self.context(seed, rows=rows, columns=cols))

    def vc(self, rows, clusters, seed):
        from core import visibility_clustering as vc
        return vc.solve(self.context(seed, rows=rows, visibility_clusters=clusters))

    def ls(self, slices, neighbours, global_c, slice_c, seed):
        from core import lightslice
        return lightslice.solve(self.context(seed, slices=slices, slice_neighbors=neighbours,
                                             global_clusters=global_c, slice_columns=slice_c))
