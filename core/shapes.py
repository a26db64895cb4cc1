"""Small mesh builders for scenes made in Python (tests, benchmarks, farm workers without Blender).

Each returns (vertices (v, 3) float32, triangles (t, 3) int32) with outward, counter-clockwise
faces; ``merge`` concatenates meshes and tags every triangle with its material index.
"""
from __future__ import annotations

import numpy as np

_BOX_FACES = np.array([
    [0, 2, 1], [0, 3, 2],  # -z
    [4, 5, 6], [4, 6, 7],  # +z
    [0, 1, 5], [0, 5, 4],  # -y
    [2, 3, 7], [2, 7, 6],  # +y
    [1, 2, 6], [1, 6, 5],  # +x
    [3, 0, 4], [3, 4, 7],  # -x
], np.int32)


def box(lo, hi):
    """Axis-aligned box from corner lo (3,) to hi (3,) [m]."""
    (x0, y0, z0), (x1, y1, z1) = lo, hi
    v = np.array([[x0, y0, z0], [x1, y0, z0], [x1, y1, z0], [x0, y1, z0],
                  [x0, y0, z1], [x1, y0, z1], [x1, y1, z1], [x0, y1, z1]], np.float32)
    return v, _BOX_FACES.copy()


def quad(corner, edge_u, edge_v):
    """Parallelogram corner + s·edge_u + t·edge_v, facing edge_u × edge_v."""
    c, u, w = (np.asarray(a, np.float64) for a in (corner, edge_u, edge_v))
    v = np.array([c, c + u, c + u + w, c + w], np.float32)
    return v, np.array([[0, 1, 2], [0, 2, 3]], np.int32)


def plane(size, z=0.0, center=(0.0, 0.0)):
    """Square of side ``size`` at height z facing +z."""
    h = size / 2
    return quad((center[0] - h, center[1] - h, z), (size, 0, 0), (0, size, 0))


def merge(meshes):
    """meshes: iterable of (vertices, triangles, material). Returns (vertices, triangles,
    material_index (t,) int32)."""
    vs, ts, ms = [], [], []
    base = 0
    for v, t, m in meshes:
        vs.append(np.asarray(v, np.float32))
        ts.append(np.asarray(t, np.int32) + base)
        ms.append(np.full(len(t), m, np.int32))
        base += len(v)
    return np.concatenate(vs), np.concatenate(ts), np.concatenate(ms)
