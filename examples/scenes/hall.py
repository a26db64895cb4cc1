"""The hall: many small point lights between stone blocks (the seed's 'Grand Central' case, where
lights have very local contributions and the matrix is far from low rank). Pure core, no Blender.

    python examples/scenes/hall.py out/hall.npz [--lights 20000] [--width 320 --height 240]
"""
from __future__ import annotations

import argparse
import os
import sys

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", ".."))
from core import shapes  # noqa: E402
from core.scene import Camera, Materials, PointLights, Scene  # noqa: E402


def build(n_lights: int = 20000, width: int = 320, height: int = 240, seed: int = 1, glossy: bool = False) -> Scene:
    """A 24 m × 16 m × 10 m hall (floor, walls, ceiling) with a grid of stone blocks on the floor
    and the lights low in the gaps between them: each light is hidden from most of the floor by the
    blocks but lights the walls and the vault above (the camera looks across and up).
    glossy: polished floor and blocks (GGX, roughness 0.15 and 0.3, F0 0.04 over the base colour)
    and a brushed-metal back wall, so every light leaves a highlight."""
    rng = np.random.default_rng(seed)
    meshes = [(*shapes.box((-12, -8, -0.2), (12, 8, 0)), 0),          # floor
              (*shapes.box((-12, 8, 0), (12, 8.4, 8)), 1),            # back wall
              (*shapes.box((-12.4, -8, 0), (-12, 8.4, 8)), 1),        # left wall
              (*shapes.box((12, -8, 0), (12.4, 8.4, 8)), 1),          # right wall
              (*shapes.box((-12.4, -8.4, 0), (12.4, -8, 8)), 1),      # front wall
              (*shapes.box((-12.4, -8.4, 8), (12.4, 8.4, 8.4)), 1)]   # ceiling
    # stone blocks on a grid with gaps between them
    for ix in range(-5, 6):
        for iy in range(-3, 4):
            cx, cy = ix * 2.0, iy * 2.0
            hgt = 1.0 + 2.0 * rng.random()
            meshes.append((*shapes.box((cx - 0.7, cy - 0.7, 0), (cx + 0.7, cy + 0.7, hgt)), 2))
    v, t, m = shapes.merge(meshes)
    # lights in the 0.6 m gaps between blocks, low to the floor
    gx = (rng.integers(-5, 5, n_lights) + 0.5) * 2.0 + rng.uniform(-0.1, 0.1, n_lights)
    gy = rng.uniform(-7.5, 7.5, n_lights)
    swap = rng.random(n_lights) < 0.5
    gy2 = (rng.integers(-3, 3, n_lights) + 0.5) * 2.0 + rng.uniform(-0.1, 0.1, n_lights)
    gx2 = rng.uniform(-11.5, 11.5, n_lights)
    x = np.where(swap, gx, gx2)
    y = np.where(swap, gy, gy2)
    z = rng.uniform(0.5, 1.5, n_lights)
    colour = np.stack([np.ones(n_lights), rng.uniform(0.5, 1, n_lights), rng.uniform(0.2, 0.8, n_lights)], 1)
    power = colour * rng.uniform(0.5, 2.0, n_lights)[:, None] * (30000.0 / n_lights)
    cam = Camera.look_at((0, -7.5, 4.5), (0, 4, 3), fov_y=np.radians(70), aspect=width / height)
    return Scene(vertices=v, triangles=t, material_index=m,
                 materials=Materials([[0.6, 0.6, 0.6], [0.5, 0.45, 0.4], [0.7, 0.65, 0.55]], np.zeros((3, 3)),
                                     ["floor", "wall", "stone"],
                                     roughness=[0.15, 0.35, 0.3] if glossy else None,
                                     metallic=[0.0, 0.6, 0.0] if glossy else None,
                                     specular_f0=[0.04, 0.04, 0.04] if glossy else None),
                 point_lights=PointLights(position=np.stack([x, y, z], 1), power=power),
                 camera=cam, resolution=(width, height))


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("output")
    ap.add_argument("--lights", type=int, default=20000)
    ap.add_argument("--width", type=int, default=320)
    ap.add_argument("--height", type=int, default=240)
    ap.add_argument("--glossy", action="store_true")
    a = ap.parse_args()
    build(a.lights, a.width, a.height, glossy=a.glossy).save(a.output)
    print(f"wrote {a.output}")
