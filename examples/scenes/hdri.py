"""The HDRI scene: a few objects on a ground lit only by a real captured sky, Blender's own
``courtyard.exr`` (``datafiles/studiolights/world/`` of the installed bpy module) — issue 11's
HDRI-lit case: an environment map's exact, coloured unshadowed light and its sampled shadows.
Pure core, no Blender (the map is read with OpenEXR from bpy's files; bpy is not imported).

    python examples/scenes/hdri.py out/hdri.npz [--width 320 --height 240] [--map courtyard.exr]

Geometry (flat-shaded Lambert, a few hundred triangles): a 40 m × 40 m grey ground, a white box,
a tall red slab (a wall whose shadow is the map's occlusion), a low green block and a blue
cube-sphere; the camera looks down at them at 30°. Direct light only.

``SETTINGS`` holds what the benchmarks use: the default 1024 environment directions.
"""
from __future__ import annotations

import argparse
import importlib.util
import os
import sys

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", ".."))
from core import shapes  # noqa: E402
from core.exr import read_exr  # noqa: E402
from core.scene import Camera, Materials, Scene  # noqa: E402
from core.textures import Textures  # noqa: E402

SETTINGS = dict(environment_lights=1024)
MAP = "courtyard.exr"
GROUND, WHITE, RED, GREEN, BLUE = range(5)
MATERIALS = [("ground", (0.40, 0.40, 0.40)), ("white", (0.80, 0.80, 0.80)), ("red", (0.70, 0.12, 0.10)),
             ("green", (0.15, 0.55, 0.15)), ("blue", (0.12, 0.20, 0.70))]


def studio_world_path(name: str = MAP) -> str:
    """The path of one of bpy's own studio-light worlds (e.g. "courtyard.exr", "sunset.exr"): found
    from the installed bpy module's location without importing it."""
    spec = importlib.util.find_spec("bpy")
    if spec is None or not spec.submodule_search_locations:
        raise FileNotFoundError("the bpy module is not installed: its studio-light worlds hold the HDRI")
    base = list(spec.submodule_search_locations)[0]
    for version in sorted(os.listdir(base), reverse=True):
        path = os.path.join(base, version, "datafiles", "studiolights", "world", name)
        if os.path.isfile(path):
            return path
    raise FileNotFoundError(f"no studiolights/world/{name} in {base}")


def load_map(name: str = MAP) -> np.ndarray:
    """(h, w, 3) float32 linear RGB of a studio-light world, row 0 at the bottom (Blender's order);
    negative and non-finite texels set to 0, as the add-on's export does (courtyard.exr has a few)."""
    ch = read_exr(studio_world_path(name))
    img = np.stack([ch["R"], ch["G"], ch["B"]], -1).astype(np.float32)
    return np.ascontiguousarray(np.where(np.isfinite(img), np.maximum(img, 0), 0), np.float32)


def sphere(centre, radius, n=8):
    """A cube-sphere of ``radius`` [m] around centre (3,): (vertices, triangles), outward faces."""
    s = np.linspace(-1, 1, n + 1)
    a, b = np.meshgrid(s, s, indexing="xy")
    e = np.eye(3)
    faces = [(e[0], e[1], e[2]), (-e[0], e[2], e[1]), (e[1], e[2], e[0]), (-e[1], e[0], e[2]),
             (e[2], e[0], e[1]), (-e[2], e[1], e[0])]  # (normal, e1, e2) with e1 × e2 = normal
    d = np.concatenate([(nrm + a[..., None] * e1 + b[..., None] * e2).reshape(-1, 3) for nrm, e1, e2 in faces])
    v = np.asarray(centre, np.float64) + radius * d / np.linalg.norm(d, axis=1, keepdims=True)
    i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="xy")
    q = (j * (n + 1) + i).reshape(-1)
    tri = np.concatenate([np.stack([q, q + 1, q + n + 2], 1), np.stack([q, q + n + 2, q + n + 1], 1)])
    tri = np.concatenate([tri + f * (n + 1) ** 2 for f in range(6)])
    return v.astype(np.float32), tri.astype(np.int32)


def geometry():
    """(vertices, triangles, material_index) of the ground and the four objects."""
    return shapes.merge([
        (*shapes.plane(40.0), GROUND),
        (*shapes.box((-1.6, -0.5, 0.0), (-0.4, 0.7, 1.2)), WHITE),
        (*shapes.box((0.2, 0.9, 0.0), (2.6, 1.1, 2.2)), RED),
        (*shapes.box((0.6, -1.2, 0.0), (1.8, -0.4, 0.4)), GREEN),
        (*sphere((-0.2, -1.6, 0.55), 0.55), BLUE),
    ])


def camera(width, height):
    """4.5 m from the objects, looking down at them at about 30°."""
    return Camera.look_at((-1.5, -6.5, 3.2), (0.4, 0.0, 0.6), fov_y=np.radians(45.0), aspect=width / height)


def build(width: int = 320, height: int = 240, map_name: str = MAP) -> Scene:
    """The scene at width × height pixels under the studio-light world ``map_name``."""
    v, t, m = geometry()
    return Scene(vertices=v, triangles=t, material_index=m,
                 materials=Materials([c for _, c in MATERIALS], np.zeros((len(MATERIALS), 3)),
                                     [n for n, _ in MATERIALS]),
                 textures=Textures([load_map(map_name)]), world_texture=0, world_color=np.zeros(3),
                 camera=camera(width, height), resolution=(width, height))


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("output")
    ap.add_argument("--width", type=int, default=320)
    ap.add_argument("--height", type=int, default=240)
    ap.add_argument("--map", default=MAP)
    a = ap.parse_args()
    s = build(a.width, a.height, a.map)
    s.save(a.output)
    print(f"wrote {a.output}: {len(s.triangles)} triangles")
