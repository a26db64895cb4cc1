"""The temple: a peristyle of octagonal columns on a stepped platform around a walled cella, under
an entablature and a gabled roof, lit by a sun, a gradient sky (an environment map) and one
diffuse bounce (VPLs) — the seed's "mostly indirect and sky illumination" case (issue #3's
benchmark). Pure core, no Blender; ``examples/scenes/build_blends.py temple`` writes the same
scene as a .blend (for Cycles and the benchmark, ``examples/bench/error_vs_time.py``).

    python examples/scenes/temple.py out/temple.npz [--width 320 --height 240]

``SETTINGS`` holds the light counts of the full setting: 40 000 sky lights, the sun and 180 000
light paths (about 60 000 of them hit the temple or the ground and leave a VPL) ≈ 100 k lights.
"""
from __future__ import annotations

import argparse
import os
import sys

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", ".."))
from core import shapes  # noqa: E402
from core.scene import Camera, Materials, Scene, SunLights  # noqa: E402
from core.textures import Textures  # noqa: E402

SETTINGS = dict(environment_lights=40000, indirect_bounces=1, vpl_count=180000)
SUN_STRENGTH = 4.0  # W/m² at normal incidence
SUN_ELEVATION, SUN_AZIMUTH = np.radians(38.0), np.radians(-125.0)  # the sun stands left in front
MATERIALS = [("ground", (0.45, 0.40, 0.32)), ("marble", (0.75, 0.72, 0.66)), ("stone", (0.60, 0.55, 0.48)),
             ("roof", (0.50, 0.28, 0.20))]


def octagonal_prism(cx, cy, z0, z1, radius):
    """A vertical octagonal prism (outward, counter-clockwise faces) of circumradius ``radius``."""
    a = np.pi / 8 + np.arange(8) * np.pi / 4
    ring = np.stack([cx + radius * np.cos(a), cy + radius * np.sin(a)], 1)
    v = np.concatenate([np.c_[ring, np.full(8, z0)], np.c_[ring, np.full(8, z1)],
                        [[cx, cy, z0], [cx, cy, z1]]]).astype(np.float32)
    t = []
    for i in range(8):
        j = (i + 1) % 8
        t += [[i, j, 8 + j], [i, 8 + j, 8 + i]]  # side
        t += [[16, j, i], [17, 8 + i, 8 + j]]  # bottom (facing −z), top (facing +z)
    return v, np.array(t, np.int32)


def gable(x0, x1, y0, y1, z0, z1):
    """A triangular prism along y: the ridge at x = (x0 + x1)/2, height z1 − z0 (the roof)."""
    xm = 0.5 * (x0 + x1)
    v = np.array([[x0, y0, z0], [x1, y0, z0], [xm, y0, z1], [x0, y1, z0], [x1, y1, z0], [xm, y1, z1]], np.float32)
    t = np.array([[0, 2, 1], [3, 4, 5],                 # pediments (−y, +y)
                  [0, 4, 1], [0, 3, 4],                 # bottom (facing −z)
                  [1, 2, 5], [1, 5, 4],                 # +x slope
                  [2, 0, 3], [2, 3, 5]], np.int32)      # −x slope
    return v, t


def sky_image(h=64, w=128):
    """Equirectangular gradient sky, row 0 at the bottom (Blender's order): black below the
    horizon, from a pale horizon to a blue zenith above it, a little brighter toward the sun."""
    v = (np.arange(h) + 0.5) / h
    u = (np.arange(w) + 0.5) / w
    elev = (v - 0.5) * np.pi                      # v = 1 − θ/π: elevation = π/2 − θ
    phi = np.pi - 2 * np.pi * u                   # core.environment.equirect_direction
    s = np.clip(np.sin(elev), 0, 1)[:, None, None]
    horizon = np.float32([0.85, 0.90, 1.00])
    zenith = np.float32([0.20, 0.38, 0.85])
    img = (1 - s ** 0.5) * horizon + s ** 0.5 * zenith
    sun_dir = sun_toward()
    d = np.stack([np.cos(elev)[:, None] * np.cos(phi)[None], np.cos(elev)[:, None] * np.sin(phi)[None],
                  np.broadcast_to(np.sin(elev)[:, None], (h, w))], -1)
    glow = 1.0 + 1.5 * np.clip(d @ sun_dir, 0, 1)[..., None] ** 8
    img = img * glow
    img[v < 0.5] = 0.0
    return np.ascontiguousarray(img, np.float32)


def sun_toward():
    """Unit vector toward the sun."""
    return np.array([np.cos(SUN_ELEVATION) * np.cos(SUN_AZIMUTH), np.cos(SUN_ELEVATION) * np.sin(SUN_AZIMUTH),
                     np.sin(SUN_ELEVATION)])


def camera(width, height):
    return Camera.look_at((-17.0, -30.0, 6.5), (0.5, 0.0, 5.0), fov_y=np.radians(42.0), aspect=width / height)


def geometry():
    """(vertices, triangles, material_index) of ground, platform, columns, cella, entablature, roof."""
    G, M, S, R = 0, 1, 2, 3
    meshes = [(*shapes.box((-24, -36, -0.2), (24, 24, 0.0)), G)]
    # a stepped platform (stylobate)
    for k, (hx, hy) in enumerate([(8.6, 14.6), (8.2, 14.2), (7.8, 13.8)]):
        meshes.append((*shapes.box((-hx, -hy, 0.4 * k), (hx, hy, 0.4 * (k + 1))), M))
    top = 1.2
    # the peristyle: 6 × 13 columns on the perimeter, each with a square capital
    xs = np.linspace(-6.6, 6.6, 6)
    ys = np.linspace(-12.6, 12.6, 13)
    pos = [(x, y) for x in xs for y in ys if x in (xs[0], xs[-1]) or y in (ys[0], ys[-1])]
    for x, y in pos:
        meshes.append((*octagonal_prism(x, y, top, top + 6.6, 0.55), M))
        meshes.append((*shapes.box((x - 0.75, y - 0.75, top + 6.6), (x + 0.75, y + 0.75, top + 6.9)), M))
    # the cella: walls with a door toward the front (−y). The side walls stand between the front
    # and the back wall, so that no two boxes overlap: overlapping boxes have coplanar faces that
    # face the same way at the corners, and Cycles, which starts a shadow ray on the surface and
    # skips only the triangle it left, renders those faces black (its ray meets the twin face at
    # t = 0), where RowCol's offset ray lights them
    c0, c1, h = (-4.2, -8.0), (4.2, 10.0), top + 6.9
    wall = 0.5
    meshes += [(*shapes.box((c0[0], c1[1] - wall, top), (c1[0], c1[1], h)), S),            # back
               (*shapes.box((c0[0], c0[1] + wall, top), (c0[0] + wall, c1[1] - wall, h)), S),  # left
               (*shapes.box((c1[0] - wall, c0[1] + wall, top), (c1[0], c1[1] - wall, h)), S),  # right
               (*shapes.box((c0[0], c0[1], top), (-1.3, c0[1] + wall, h)), S),             # front left
               (*shapes.box((1.3, c0[1], top), (c1[0], c0[1] + wall, h)), S),              # front right
               (*shapes.box((-1.3, c0[1], top + 4.5), (1.3, c0[1] + wall, h)), S)]         # lintel
    # entablature, cornice and the gabled roof
    meshes += [(*shapes.box((-7.4, -13.4, top + 6.9), (7.4, 13.4, top + 8.1)), M),
               (*shapes.box((-7.9, -13.9, top + 8.1), (7.9, 13.9, top + 8.5)), M),
               (*gable(-7.9, 7.9, -13.9, 13.9, top + 8.5, top + 11.0), R)]
    return shapes.merge(meshes)


def build(width: int = 320, height: int = 240) -> Scene:
    v, t, m = geometry()
    tex = Textures([sky_image()])
    return Scene(vertices=v, triangles=t, material_index=m,
                 materials=Materials([c for _, c in MATERIALS], np.zeros((len(MATERIALS), 3)),
                                     [n for n, _ in MATERIALS]),
                 sun_lights=SunLights(direction=[-sun_toward()], strength=[[SUN_STRENGTH] * 3], angle=[0.0]),
                 textures=tex, world_texture=0, world_color=np.zeros(3),
                 camera=camera(width, height), resolution=(width, height))


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("output")
    ap.add_argument("--width", type=int, default=320)
    ap.add_argument("--height", type=int, default=240)
    a = ap.parse_args()
    build(a.width, a.height).save(a.output)
    print(f"wrote {a.output}")
