"""The example scenes have no twin faces: no two triangles that lie in one plane, face the same way
and overlap. Boxes that overlap have them (the temple's cella walls did, at its four corners), and
Cycles renders such faces black: it starts a shadow ray on the surface and skips only the triangle
it left, so the ray meets the twin at t = 0, where RowCol's offset ray lights them (issue 11: a
line of 12–19 black pixels in converged Cycles on the quick temple, 1.13 → 0.52 % of the sky's
light without them).
"""
import os
import sys

import numpy as np
import pytest

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "..", "examples", "scenes"))

import hdri  # noqa: E402

from core import shapes  # noqa: E402

import temple  # noqa: E402


def twin_faces(vertices, triangles, tol=1e-6):
    """(i, j) pairs of triangles that share a plane and a facing (normals equal to ``tol``,
    offsets to ``tol`` of the scene's extent) and whose interiors overlap: a point 10 % inside
    one of i's corners or its centroid lies strictly inside j."""
    v = vertices.astype(np.float64)
    p = v[triangles]
    n = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    extent = float(np.ptp(v, axis=0).max())
    key = np.c_[np.round(n / tol), np.round(np.einsum("ij,ij->i", n, p[:, 0]) / (tol * extent))].astype(np.int64)
    _, group = np.unique(key, axis=0, return_inverse=True)
    w = np.array([[0.8, 0.1, 0.1], [0.1, 0.8, 0.1], [0.1, 0.1, 0.8], [1 / 3, 1 / 3, 1 / 3]])
    pairs = []
    for g in np.flatnonzero(np.bincount(group.ravel()) > 1):
        members = np.flatnonzero(group.ravel() == g)
        q = np.einsum("sk,tkd->tsd", w, p[members])  # (k, 4, 3) sample points of each member
        o, e1, e2 = p[members, 0], p[members, 1] - p[members, 0], p[members, 2] - p[members, 0]
        d = q[:, None] - o[None, :, None]  # (k_i, k_j, 4, 3): sample points of i relative to j
        a11, a12, a22 = (np.einsum("jd,jd->j", x, y) for x, y in ((e1, e1), (e1, e2), (e2, e2)))
        b1, b2 = np.einsum("ijsd,jd->ijs", d, e1), np.einsum("ijsd,jd->ijs", d, e2)
        det = (a11 * a22 - a12 * a12)[None, :, None]
        u = (a22[None, :, None] * b1 - a12[None, :, None] * b2) / det
        t = (a11[None, :, None] * b2 - a12[None, :, None] * b1) / det
        inside = np.any((u > 1e-9) & (t > 1e-9) & (u + t < 1 - 1e-9), axis=2)
        np.fill_diagonal(inside, False)
        pairs += [(int(members[i]), int(members[j])) for i, j in np.argwhere(inside)]
    return pairs


def test_the_check_finds_overlapping_boxes():
    v, t, _ = shapes.merge([(*shapes.box((0, 0, 0), (2, 1, 1)), 0), (*shapes.box((1, 0, 0), (3, 1, 1)), 0)])
    assert twin_faces(v, t)  # their front, back, top and bottom faces overlap over x in (1, 2)
    v, t, _ = shapes.merge([(*shapes.box((0, 0, 0), (1, 1, 1)), 0), (*shapes.box((1, 0, 0), (2, 1, 1)), 0)])
    assert not twin_faces(v, t)  # side by side: coplanar neighbours, touching faces face apart


@pytest.mark.parametrize("name", ["temple", "hdri"])
def test_example_scene_has_no_twin_faces(name):
    # (the trees have none either: 338,764 triangles take half a minute to check)
    s = {"temple": temple.build, "hdri": hdri.build}[name](32, 24)
    assert twin_faces(s.vertices, s.triangles) == []
