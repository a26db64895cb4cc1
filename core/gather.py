"""Camera rays → gather points (the matrix rows) and the film they are averaged into.

Each pixel of the render window gets N×N gather points (``pixel_samples`` = N): stratified,
jittered sub-pixel positions mapped through the inverse CDF of Cycles' Blackman–Harris pixel filter
(filter importance sampling, separable in x and y, so every sample has weight 1/N²). N = 1 is the
pixel centre. Camera rays that miss take the world's radiance in their direction (the uniform colour
or the environment map, ``core.environment``); hits on camera-visible emitters add their emission;
only hits on reflecting surfaces become gather points, with the base colour of their material's
texture where it has one (``core.textures``); emission seen by the camera reads its emission
texture the same way.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .brdf import receiver_parameters
from .environment import background
from .scene import Scene
from .textures import base_color, emission_color

PIXEL_CHUNK = 1 << 18  # camera rays traced and shaded at a time (bounds the float64 temporaries)


@dataclass
class Window:
    """The rendered rectangle of the full frame, in pixels, row 0 at the bottom."""
    x0: int
    y0: int
    width: int
    height: int

    @property
    def pixels(self) -> int:
        return self.width * self.height

    def as_tuple(self):
        return (self.x0, self.y0, self.width, self.height)


def render_window(scene: Scene) -> Window:
    """The border rectangle (as Blender rounds it) or the whole frame."""
    w, h = scene.resolution
    if scene.border is None:
        return Window(0, 0, w, h)
    bx0, by0, bx1, by1 = (float(np.clip(b, 0.0, 1.0)) for b in scene.border)
    x0, x1 = int(round(bx0 * w)), int(round(bx1 * w))
    y0, y1 = int(round(by0 * h)), int(round(by1 * h))
    return Window(x0, y0, max(0, x1 - x0), max(0, y1 - y0))


def blackman_harris_inverse_cdf(width: float, table_size: int = 1024):
    """Return f(u) mapping u in [0, 1) to a pixel offset in [−width, width] distributed as Cycles'
    Blackman–Harris filter of the given width (Cycles doubles the window for this filter)."""
    half = max(float(width), 1e-3)
    x = np.linspace(-half, half, table_size)
    v = 2 * np.pi * (x / (2 * half) + 0.5)
    pdf = 0.35875 - 0.48829 * np.cos(v) + 0.14128 * np.cos(2 * v) - 0.01168 * np.cos(3 * v)
    cdf = np.concatenate([[0.0], np.cumsum(0.5 * (pdf[1:] + pdf[:-1]) * np.diff(x))])
    cdf /= cdf[-1]

    def inverse(u):
        return np.interp(u, cdf, x)

    return inverse


@dataclass
class GatherPoints:
    """m reflecting camera-ray hits.

    position: (m, 3) float32, world [m]
    normal: (m, 3) float32, unit shading normal on the camera's side
    offset_normal: (m, 3) float32, unit geometric normal on the camera's side (ray offsets)
    albedo: (m, 3) float32, diffuse reflectance ρ_d (the Lambert lobe is ρ_d/π)
    pixel: (m,) int64, index into the window's pixels (row-major, row 0 at the bottom)
    weight: float, film weight of one gather point (1/N²)
    view: (m, 3) float32, unit direction toward the camera (None: no glossy receivers)
    f0: (m, 3) float32, glossy lobe's normal-incidence Fresnel (0 = no lobe; see core.brdf)
    alpha: (m,) float32, GGX roughness α = roughness²
    """
    position: np.ndarray
    normal: np.ndarray
    offset_normal: np.ndarray
    albedo: np.ndarray
    pixel: np.ndarray
    weight: float
    view: np.ndarray | None = None
    f0: np.ndarray | None = None
    alpha: np.ndarray | None = None

    def __post_init__(self):
        m = len(self.position)
        if self.view is None:
            self.view = np.zeros((m, 3), np.float32)
            self.view[:, 2] = 1.0
        if self.f0 is None:
            self.f0 = np.zeros((m, 3), np.float32)
        if self.alpha is None:
            self.alpha = np.ones(m, np.float32)

    def __len__(self):
        return len(self.position)

    @property
    def glossy(self) -> bool:
        return bool(np.any(self.f0 > 0))

    def subset(self, index) -> "GatherPoints":
        return GatherPoints(self.position[index], self.normal[index], self.offset_normal[index],
                            self.albedo[index], self.pixel[index], self.weight, self.view[index],
                            self.f0[index], self.alpha[index])


@dataclass
class Film:
    """What camera rays alone decide, per window pixel (p = width · height).

    radiance: (p, 3) float64, background and directly seen emission, already filter-weighted
    alpha: (p,) float32, coverage (1 - fraction of background samples when film is transparent)
    depth: (p,) float32, camera Z distance of the nearest hit, 1e10 for background
    normal: (p, 3) float32, average shading normal (0 for background)
    """
    window: Window
    radiance: np.ndarray
    alpha: np.ndarray
    depth: np.ndarray
    normal: np.ndarray


def camera_rays(scene: Scene, px: np.ndarray, py: np.ndarray):
    """World-space rays through full-frame pixel coordinates px, py (float, 0..width, y up).

    Returns (origins (n, 3) float32, directions (n, 3) float32 unit, depth_scale (n,) float32):
    camera-space Z depth = t · depth_scale + depth_offset (ortho), see ``gather``."""
    cam = scene.camera
    w, h = scene.resolution
    xmin, xmax, ymin, ymax = (float(c) for c in cam.viewplane)
    x = xmin + (px / w) * (xmax - xmin)
    y = ymin + (py / h) * (ymax - ymin)
    m = cam.matrix.astype(np.float64)
    rot = m[:3, :3] / np.maximum(np.linalg.norm(m[:3, :3], axis=0), 1e-30)
    eye = m[:3, 3]
    n = len(x)
    if cam.ortho:
        local_o = np.stack([x, y, np.zeros(n)], 1)
        local_d = np.tile([0.0, 0.0, -1.0], (n, 1))
        origins = local_o @ rot.T + eye
        depth_scale = np.ones(n)
    else:
        local_d = np.stack([x, y, -np.ones(n)], 1)
        norm = np.linalg.norm(local_d, axis=1, keepdims=True)
        local_d /= norm
        origins = np.tile(eye, (n, 1))
        depth_scale = -local_d[:, 2]
    dirs = local_d @ rot.T
    return origins, dirs, depth_scale


def gather(scene: Scene, tracer, pixel_samples: int, rng: np.random.Generator, camera_triangles=None):
    """Trace camera rays for the render window.

    tracer: a RayTracer over the camera-visible triangles; camera_triangles: (t_cam,) int indices
    mapping its primitive ids to ``scene.triangles`` (None = identity).
    Rays are traced and shaded PIXEL_CHUNK pixels at a time (the random numbers are drawn for
    the whole window first, so the result does not depend on the chunk size); what stays is the
    film, 56 bytes per pixel, and the gather points, 84 bytes each.
    Returns (GatherPoints, Film)."""
    win = render_window(scene)
    n_side = max(1, int(pixel_samples))
    spp = n_side * n_side
    P = win.pixels
    inv = blackman_harris_inverse_cdf(scene.filter_width)
    radiance = np.zeros((P, 3))
    alpha = np.zeros(P, np.float32)
    depth = np.full(P, 1e10, np.float32)
    normal_sum = np.zeros((P, 3), np.float32)
    emits = scene.materials.emits(len(scene.textures))
    verts = scene.vertices
    tris = scene.triangles
    cam = scene.camera
    mats = scene.materials
    chunk = max(1, int(PIXEL_CHUNK))
    parts = []
    for s in range(spp):
        sx, sy = divmod(s, n_side)
        if n_side > 1:
            jx, jy = rng.random(P), rng.random(P)
        for a in range(0, P, chunk):
            b = min(a + chunk, P)
            iy, ix = np.divmod(np.arange(a, b, dtype=np.int64), win.width)
            if n_side == 1:
                ox = oy = np.zeros(b - a)
            else:
                ox = inv((sx + jx[a:b]) / n_side)
                oy = inv((sy + jy[a:b]) / n_side)
            o, d, dscale = camera_rays(scene, win.x0 + ix + 0.5 + ox, win.y0 + iy + 0.5 + oy)
            o = o + d * float(cam.clip_start)
            prim, t, u, v = tracer.intersect(o.astype(np.float32), d.astype(np.float32))
            hit = (prim >= 0) & (t + cam.clip_start <= cam.clip_end)
            miss = ~hit
            radiance[a:b][miss] += background(scene, d[miss]) / spp
            alpha[a:b] += np.where(miss, 0.0 if scene.film_transparent else 1.0, 1.0).astype(np.float32) / spp
            hl = np.flatnonzero(hit)
            if not len(hl):
                continue
            hp = a + hl
            tri = prim[hl].astype(np.int64)
            if camera_triangles is not None:
                tri = camera_triangles[tri]
            b1 = u[hl].astype(np.float64)[:, None]
            b2 = v[hl].astype(np.float64)[:, None]
            b0 = 1.0 - b1 - b2
            corners = tris[tri]
            p0, p1, p2 = (verts[corners[:, c]].astype(np.float64) for c in range(3))
            pos = b0 * p0 + b1 * p1 + b2 * p2
            ng = np.cross(p1 - p0, p2 - p0)
            ng /= np.maximum(np.linalg.norm(ng, axis=1, keepdims=True), 1e-30)
            if scene.corner_normals is not None:
                cn = scene.corner_normals[tri].astype(np.float64)
                ns = b0 * cn[:, 0] + b1 * cn[:, 1] + b2 * cn[:, 2]
                ln = np.linalg.norm(ns, axis=1, keepdims=True)
                ns = np.where(ln > 1e-12, ns / np.maximum(ln, 1e-30), ng)
            else:
                ns = ng.copy()  # flat: the geometric normal (its own array: both are flipped below)
            side = np.where(np.sum(ng * d[hl], 1) > 0, -1.0, 1.0)[:, None]
            ng *= side
            ns *= side
            mat = scene.material_index[tri]
            glow = np.flatnonzero(emits[mat])
            if len(glow):  # emission seen by the camera, with its texture where it has one
                radiance[hp[glow]] += emission_color(scene, tri[glow], u[hl[glow]], v[hl[glow]]) / spp
            z = (t[hl] + cam.clip_start) * dscale[hl]
            depth[hp] = np.minimum(depth[hp], z.astype(np.float32))
            normal_sum[hp] += ns.astype(np.float32)
            view = -d[hl]
            base = base_color(scene, tri, u[hl], v[hl])
            diffuse, f0, rough_alpha = receiver_parameters(base, mats.metallic[mat], mats.roughness[mat],
                                                           mats.specular_f0[mat], np.sum(ns * view, 1))
            refl = np.flatnonzero(np.any(diffuse > 0, 1) | np.any(f0 > 0, 1))
            parts.append((pos[refl].astype(np.float32), ns[refl].astype(np.float32), ng[refl].astype(np.float32),
                          diffuse[refl].astype(np.float32), hp[refl], view[refl].astype(np.float32),
                          f0[refl].astype(np.float32), rough_alpha[refl].astype(np.float32)))
    if parts:
        pos, ns, ng, alb, pix, view, f0, rough_alpha = (np.concatenate(c) for c in zip(*parts))
    else:
        pos = ns = ng = alb = view = f0 = np.zeros((0, 3))
        pix = np.zeros(0, np.int64)
        rough_alpha = np.zeros(0)
    f32 = (lambda x: np.asarray(x, np.float32))  # noqa: E731  (the parts are float32 already)
    gp = GatherPoints(f32(pos), f32(ns), f32(ng), f32(alb), np.asarray(pix, np.int64), 1.0 / spp,
                      f32(view), f32(f0), f32(rough_alpha))
    nl = np.linalg.norm(normal_sum, axis=1, keepdims=True)
    film = Film(win, radiance, alpha, depth, np.where(nl > 0, normal_sum / np.maximum(nl, 1e-30), 0).astype(np.float32))
    return gp, film
