"""Adaptive pixel samples: which pixels get the passes after the first (issue 11).

With ``pixel_samples`` = N > 1 and ``adaptive_samples`` on, pass 0 traces one gather point at
every pixel as a uniform render does, and passes 1 … N − 1 only at the pixels :func:`mask` flags;
each pixel's value is the mean of the samples it received (``core.render``), so a pixel outside
the mask keeps its pass-0 value. What one gather point per pixel gets wrong, against a pixel that
integrates its filter's footprint (Cycles' converged pixel), is where something crosses that
footprint: a silhouette, a change of material, a crease, a step in depth (all seen by camera rays
alone) and the edges of hard shadows and textures (seen only after shading). So the mask is the
union of two detectors:

* :func:`probe`: min(N, PROBE_RAYS) camera rays per pixel through the render's own pixel pattern
  (the positions, and with depth of field the aperture points, of its first samples, so with
  N ≤ PROBE_RAYS exactly the rays the passes will trace), closest hits only, no shading: a pixel
  is an edge where its rays do not all hit, hit different materials, hit faces whose normals
  differ by more than PROBE_ANGLE, or hit points that leave the first hit's plane by more than
  PROBE_SLOPE of their distance (a step in depth), or where their hits do not all see the same of
  the PROBE_SUNS brightest suns (one shadow ray each: a hard shadow's edge, sub-pixel or not);
* :func:`contrast`: the luminance of pass 0's image against its 8 neighbours, a pixel flagged
  where |L_p − L_q| > threshold · (max(L_p, L_q) + FLOOR · mean L) for some neighbour q (FLOOR
  keeps the noise of dark regions out); only with a pixel filter at least CONTRAST_FOOTPRINT wide.
  A step between two pixel centres lies in a footprint of half-width r with a chance of about
  r / 0.5 px, so with a narrow filter (the benchmarks' 0.01 px) nearly every pixel it flags would
  be sampled for nothing (3711 of the quick trees' 4800 pixels at threshold 0.05, for no less
  error than uniform sampling's); there the probe alone decides.

The mask is then dilated by DILATE pixels. Both detectors are deterministic (no random draws):
the probe's positions are the pattern's, the contrast is of an image that does not depend on
the thread count.
"""
from __future__ import annotations

import numpy as np

from .gather import PIXEL_CHUNK, PixelPattern, Window, camera_rays, lens_unit

PROBE_RAYS = 16       # camera rays per pixel of the geometric probe (at most N)
PROBE_ANGLE = 25.0    # degrees between two probe hits' face normals that make an edge
PROBE_SLOPE = 0.1     # |n0 · (x − x0)| / |x − x0| above which a probe hit leaves the first hit's plane
PROBE_SUNS = 4        # the brightest suns whose visibility the probe's hits test (one shadow ray each)
FLOOR = 0.1           # the contrast's floor, a share of the image's mean luminance
DILATE = 0            # pixels the mask grows by (8-neighbourhood)
CONTRAST_FOOTPRINT = 0.5  # the pixel filter width [px] from which the contrast detector is used
REUSE_FIRST_PASS_LIGHTS = True  # the adaptive passes shade with pass 0's light set, VPLs and compensation
REUSE_FIRST_PASS_CLUSTERING = True  # with it and MRCS (AUTO's too), they shade from pass 0's clustering
FRESH_REPRESENTATIVES = True  # each such pass draws its own representatives (False: pass 0's)
LUMA = np.array([0.2126, 0.7152, 0.0722])


def _suns(scene) -> np.ndarray:
    """(k, 3) float32: the directions toward the PROBE_SUNS brightest suns (k ≤ PROBE_SUNS)."""
    suns = scene.sun_lights
    if not len(suns):
        return np.zeros((0, 3), np.float32)
    bright = np.asarray(suns.strength, np.float64) @ LUMA
    keep = np.argsort(-bright, kind="stable")[:PROBE_SUNS]
    keep = keep[bright[keep] > 0]
    d = -np.asarray(suns.direction, np.float64)[keep]
    return (d / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-30)).astype(np.float32)


def probe(scene, tracer, camera_triangles, pattern: PixelPattern, window: Window, rays: int, shadow=None,
          delta: float = 0.0, reach: float = 1.0) -> np.ndarray:
    """(p,) bool: the window pixels whose ``rays`` probe rays (samples 0 … rays − 1 of ``pattern``)
    see a geometric edge (module docstring). tracer: the camera-visible triangles' RayTracer,
    camera_triangles its primitive ids' scene triangle indices; shadow: the shadow casters' RayTracer
    (None: no sun-shadow probe), delta: the ray offset [m], reach: the shadow rays' length [m] (the
    scene's diagonal)."""
    P = window.pixels
    rays = max(1, int(rays))
    edge = np.zeros(P, bool)
    if rays < 2:
        return edge
    cam = scene.camera
    verts, tris = scene.vertices, scene.triangles
    cos_max = np.cos(np.radians(PROBE_ANGLE))
    suns = _suns(scene) if shadow is not None else np.zeros((0, 3), np.float32)
    chunk = max(1, PIXEL_CHUNK // rays)
    for a in range(0, P, chunk):
        b = min(a + chunk, P)
        iy, ix = np.divmod(np.arange(a, b, dtype=np.int64), window.width)
        first = None
        for s in range(rays):
            ox, oy = pattern.offsets(s, a, b)
            lens = lens_unit(pattern, s, a, b) if cam.has_dof else None  # the sample's own aperture point
            o, d, _ = camera_rays(scene, window.x0 + ix + 0.5 + ox, window.y0 + iy + 0.5 + oy, lens)
            o = o + d * float(cam.clip_start)
            prim, t, _, _ = tracer.intersect(o.astype(np.float32), d.astype(np.float32))
            hit = (prim >= 0) & (t + cam.clip_start <= cam.clip_end)
            tri = np.where(hit, prim, 0).astype(np.int64)
            if camera_triangles is not None and len(camera_triangles):
                tri = np.asarray(camera_triangles)[tri]
            corners = tris[tri]
            p0, p1, p2 = (verts[corners[:, c]].astype(np.float64) for c in range(3))
            n = np.cross(p1 - p0, p2 - p0)
            n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-30)
            x = o.astype(np.float64) + d * np.where(hit, t, 0.0)[:, None]
            mat = np.where(hit, scene.material_index[tri], -1)
            lit = _sunlit(shadow, x, n, d, hit, suns, delta, reach)
            if first is None:
                first = hit, mat, n, x, lit
                continue
            hit0, mat0, n0, x0, lit0 = first
            both = hit & hit0
            if len(suns):
                edge[a:b] |= both & np.any(lit != lit0, 1)
            step = x - x0
            dist = np.linalg.norm(step, axis=1)
            off_plane = np.abs(np.sum(n0 * step, 1)) > PROBE_SLOPE * dist
            crease = np.abs(np.sum(n0 * n, 1)) < cos_max
            edge[a:b] |= (hit != hit0) | (both & ((mat != mat0) | off_plane | crease))
    return edge


def _sunlit(shadow, x, n, d, hit, suns, delta, reach) -> np.ndarray:
    """(m, k) bool: whether each probe hit (points x (m, 3), face normals n, camera ray directions
    d) sees each of the k suns (toward directions ``suns``): on its camera-facing side and not
    blocked (one shadow ray each, from δ off the surface, ``reach`` long)."""
    m = len(x)
    lit = np.zeros((m, len(suns)), bool)
    if not len(suns):
        return lit
    facing = np.where(np.sum(n * d, 1) > 0, -1.0, 1.0)[:, None] * n  # the face normal on the camera's side
    origin = (x + facing * float(delta)).astype(np.float32)
    for j, toward in enumerate(suns):
        up = hit & (facing @ toward.astype(np.float64) > 0)
        i = np.flatnonzero(up)
        if len(i):
            blocked = shadow.occluded(origin[i], np.broadcast_to(toward, (len(i), 3)),
                                      np.full(len(i), reach, np.float32))
            lit[i[~blocked], j] = True
    return lit


def contrast(image: np.ndarray, threshold: float) -> np.ndarray:
    """(p,) bool, row-major like the window's pixels: the pixels of ``image`` ((h, w, ≥ 3) linear
    RGB) whose luminance differs from one of their 8 neighbours' by more than ``threshold`` ·
    (the larger of the two + FLOOR · the image's mean luminance)."""
    rgb = np.asarray(image, np.float64)[..., :3]
    lum = np.nan_to_num(rgb @ LUMA, nan=0.0, posinf=0.0, neginf=0.0)
    h, w = lum.shape
    floor = FLOOR * max(float(lum.mean()), 1e-30)
    pad = np.pad(lum, 1, mode="edge")
    flag = np.zeros((h, w), bool)
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            if dy or dx:
                q = pad[1 + dy:1 + dy + h, 1 + dx:1 + dx + w]
                flag |= np.abs(lum - q) > threshold * (np.maximum(lum, q) + floor)
    return flag.reshape(-1)


def dilate(mask: np.ndarray, width: int, height: int, pixels: int) -> np.ndarray:
    """(p,) bool ``mask`` grown by ``pixels`` in its 8-neighbourhood."""
    m = np.asarray(mask, bool).reshape(height, width)
    for _ in range(max(0, int(pixels))):
        pad = np.pad(m, 1)
        grown = m.copy()
        for dy in (-1, 0, 1):
            for dx in (-1, 0, 1):
                grown |= pad[1 + dy:1 + dy + height, 1 + dx:1 + dx + width]
        m = grown
    return m.reshape(-1)


def mask(scene, tracer, camera_triangles, pattern: PixelPattern, window: Window, image: np.ndarray,
         threshold: float, shadow=None, delta: float = 0.0, reach: float = 1.0) -> np.ndarray:
    """(p,) bool: the window pixels that get the passes after the first: :func:`probe`'s edges
    (min(N, PROBE_RAYS) rays; with ``shadow``, delta and reach its sun-shadow rays) or
    :func:`contrast`'s of pass 0's ``image`` (h, w, ≥ 3; with a filter ≥ CONTRAST_FOOTPRINT), dilated
    by DILATE."""
    edge = probe(scene, tracer, camera_triangles, pattern, window, min(pattern.samples, PROBE_RAYS), shadow,
                 delta, reach)
    if scene.filter_width >= CONTRAST_FOOTPRINT:
        edge |= contrast(image, threshold)
    return dilate(edge, window.width, window.height, DILATE)
