"""Small scenes of the three kinds the error estimate and AUTO are held to (issue 13): local point
lights, a sky, an area light with one bounce of indirect light. Each is (scene, settings that
differ from the defaults: its light set)."""
from __future__ import annotations

import os
import sys

import numpy as np

from core import shapes
from core.scene import AreaLights, Camera, Materials, Scene

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "..", "examples", "scenes"))
import hall  # noqa: E402


def local_lights():
    """The hall with 1500 point lights low between its blocks, 48×36: hot spots, far from low rank."""
    return hall.build(1500, 48, 36), {}


def sky():
    """A plane with boxes under a uniform sky of 256 directions (shadows of every width)."""
    v, t, m = shapes.merge([(*shapes.plane(6), 0), (*shapes.box((-0.5, -0.5, 0), (0.5, 0.5, 1)), 0),
                            (*shapes.box((1, -1.5, 0), (1.3, 1.5, 2.2)), 0)])
    s = Scene(vertices=v, triangles=t, material_index=m, materials=Materials([[0.7, 0.6, 0.5]], [[0, 0, 0]], ["m"]),
              camera=Camera.look_at([0, -6, 6], [0, 0, 0], fov_y=0.8), resolution=(40, 40),
              world_color=np.float32([0.8, 0.9, 1.1]))
    return s, dict(light_budget=256)


def area_bounce():
    """A box room lit by a ceiling area light, one diffuse bounce (600 light paths → VPLs)."""
    v, t, m = shapes.merge([(*shapes.box((-2, -2, -0.1), (2, 2, 0)), 0),
                            (*shapes.box((-2, 2, 0), (2, 2.1, 3)), 1),
                            (*shapes.box((-2.1, -2, 0), (-2, 2, 3)), 2),
                            (*shapes.box((-0.6, -0.6, 0), (0.4, 0.4, 1.2)), 0)])
    light = np.eye(4)
    light[:3, 3] = [0.5, 0.5, 2.9]
    s = Scene(vertices=v, triangles=t, material_index=m,
              materials=Materials([[0.7, 0.7, 0.7], [0.7, 0.2, 0.2], [0.2, 0.7, 0.2]], np.zeros((3, 3)),
                                  ["white", "red", "green"]),
              area_lights=AreaLights(matrix=[light], shape=[0], size=[[0.8, 0.8]], power=[[300, 300, 300]]),
              camera=Camera.look_at([0, -5.5, 2.2], [0, 0, 1.0], fov_y=0.9), resolution=(40, 32))
    return s, dict(light_budget=64, indirect_bounces=1, vpl_count=600)


KINDS = {"local lights": local_lights, "sky": sky, "area light + bounce": area_bounce}


def rel_l2(img, ref) -> float:
    """‖I − I_ref‖ / ‖I_ref‖ on linear RGB."""
    return float(np.linalg.norm(img[..., :3] - ref[..., :3]) / np.linalg.norm(ref[..., :3]))


def refining(name):
    """The kind ``name`` with enough lights that AUTO refines rather than brute-forcing it:
    (scene, light-set settings)."""
    scene, light_set = KINDS[name]()
    if name == "sky":
        light_set = dict(light_set, light_budget=2048)
    if name == "area light + bounce":
        scene.resolution = (64, 48)
        light_set = dict(light_set, vpl_count=3000)
    return scene, light_set
