"""Camera rays → gather points (the matrix rows) and the film they are averaged into.

Each pixel of the render window gets N gather points (``pixel_samples`` = N, the Cycles meaning
of samples): points of an Owen-scrambled (0, 2)-sequence per pixel, so any 2^k of them are
stratified, mapped through the inverse CDF of Cycles' Blackman–Harris pixel filter (filter
importance sampling, separable in x and y, so every sample has weight 1/N); see
:class:`PixelPattern`. N = 1 is the pixel centre. A render may trace them in passes (``samples``
of :func:`gather`), each pass's film and gather points its own. Camera rays that miss take the
world's radiance in their direction (the uniform colour or the environment map,
``core.environment``); hits on camera-visible emitters add their emission; only hits on
reflecting surfaces become gather points, with the base colour of their material's texture where
it has one (``core.textures``); emission seen by the camera reads its emission texture the same
way.

The film follows Cycles: the render border by Blender's rounding (:func:`border_window`); with
Film ▸ Transparent the world is not seen (colour and alpha 0) though it still lights the scene; a
holdout seen by the camera is a black hole of alpha 1 − its weight that still occludes and casts
shadows; samples on a shadow catcher are kept apart (``Film.catcher`` …) for
``core.render.compose``; a thin-lens camera (``Camera.has_dof``) starts each ray at a point of its
aperture (:func:`aperture_points`, stratified per pixel by :func:`lens_unit`) aimed at the plane of
focus.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .brdf import receiver_parameters
from .environment import background
from .sampling import concentric_disk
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


def border_window(border, width: int, height: int) -> Window:
    """The pixels a render border (xmin, ymin, xmax, ymax) in [0, 1] of a width × height frame
    covers, as Blender computes its render rect (and Cycles its buffer): each edge is the float32
    product border · size truncated to an integer, so 0.7 · 120 gives 84 (float32 0.7 · 120 rounds
    to 84.0), where float64 arithmetic would give 83.99999… → 83. None = the whole frame."""
    w, h = int(width), int(height)
    if border is None:
        return Window(0, 0, w, h)
    bx0, by0, bx1, by1 = (np.float32(np.clip(b, 0.0, 1.0)) for b in border)
    x0, x1 = int(bx0 * np.float32(w)), int(bx1 * np.float32(w))
    y0, y1 = int(by0 * np.float32(h)), int(by1 * np.float32(h))
    return Window(x0, y0, max(0, x1 - x0), max(0, y1 - y0))


def render_window(scene: Scene) -> Window:
    """The border rectangle (as Blender rounds it: :func:`border_window`) or the whole frame."""
    return border_window(scene.border, *scene.resolution)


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


def _reverse_bits(x: np.ndarray) -> np.ndarray:
    """The 32 bits of every element of x ((k,) uint32) in reverse order."""
    x = ((x >> 1) & np.uint32(0x55555555)) | ((x & np.uint32(0x55555555)) << 1)
    x = ((x >> 2) & np.uint32(0x33333333)) | ((x & np.uint32(0x33333333)) << 2)
    x = ((x >> 4) & np.uint32(0x0F0F0F0F)) | ((x & np.uint32(0x0F0F0F0F)) << 4)
    x = ((x >> 8) & np.uint32(0x00FF00FF)) | ((x & np.uint32(0x00FF00FF)) << 8)
    return (x >> 16) | (x << 16)


def _owen_scramble(x: int, seeds: np.ndarray) -> np.ndarray:
    """Nested uniform (Owen) scrambles of the 32-bit fraction x, one per seed ((k,) uint32 → (k,) uint32):
    Burley's Laine–Karras hash on the reversed bits, so every bit is flipped by the bits above it only
    ("Practical Hash-based Owen Scrambling", JCGT 2020; Cycles' Sobol–Burley sampler does the same)."""
    v = _reverse_bits(np.full(len(seeds), x, np.uint32)) + seeds
    for c in (0x6C50B47C, 0xB82F1E52, 0xC7AFE638, 0x8D22F6E6):
        v ^= v * np.uint32(c)
    return _reverse_bits(v)


def sobol_2d(index: int) -> tuple[int, int]:
    """Point ``index`` (0 ≤ index < 2³²) of the first two dimensions of Sobol's sequence, a
    (0, 2)-sequence in base 2, as 32-bit fractions: (van der Corput, Pascal-matrix dimension)."""
    x = y = 0
    v = 1 << 31
    for bit in range(32):
        if index >> bit & 1:
            x ^= 1 << (31 - bit)
            y ^= v
        v ^= v >> 1
    return x, y


class PixelPattern:
    """Where the N gather points of each window pixel lie (``pixel_samples`` = N), shared by every
    pass of one render.

    N = 1 is the pixel centre. Otherwise sample s of pixel p is point s of Sobol's (0, 2)-sequence,
    Owen-scrambled with seeds of its own per pixel (two uint32 per pixel, drawn from the pixel
    stream once), then mapped through the inverse CDF of Cycles' Blackman–Harris filter in x and in
    y (filter importance sampling: every sample has film weight 1/N). So each sample alone is
    distributed as the filter, any 2^k samples of a pixel (s < 2^k) are stratified in every
    2^i × 2^(k−i) grid of the unit square, and a pass tracing some of the samples needs nothing
    else from the others.

    samples: N; pixels: p = window pixels; seeds: (2, p) uint32 (None for N = 1);
    filter_width: Cycles' filter width [px]."""

    def __init__(self, samples: int, pixels: int, filter_width: float, rng: np.random.Generator | None):
        self.samples = max(1, int(samples))
        self.pixels = int(pixels)
        self.filter_width = float(filter_width)
        self.seeds = None
        if self.samples > 1:
            self.seeds = rng.integers(0, 1 << 32, (2, self.pixels), dtype=np.uint32)
        self._inverse = blackman_harris_inverse_cdf(self.filter_width)

    def unit(self, s: int, a, b: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Sample s's points (ux, uy) in [0, 1)², each (k,) float64, of window pixels a..b-1 (k = b − a),
        or with b None of the window pixels ``a`` ((k,) int array) (0.5, 0.5 for N = 1)."""
        sel = _pixels(a, b)
        if self.seeds is None:
            half = np.full(_count(a, b), 0.5)
            return half, half.copy()
        x, y = sobol_2d(int(s))
        ux = (_owen_scramble(x, self.seeds[0, sel]).astype(np.float64) + 0.5) / 2.0 ** 32
        uy = (_owen_scramble(y, self.seeds[1, sel]).astype(np.float64) + 0.5) / 2.0 ** 32
        return ux, uy

    def offsets(self, s: int, a, b: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Sample s's offsets (ox, oy) from the pixel centres [px], each (k,) float64, of window
        pixels a..b-1, or with b None of the window pixels ``a`` (zeros for N = 1)."""
        if self.seeds is None:
            return np.zeros(_count(a, b)), np.zeros(_count(a, b))
        ux, uy = self.unit(s, a, b)
        return self._inverse(ux), self._inverse(uy)


def _pixels(a, b):
    """The window pixels a..b-1 (a slice), or with b None the index array ``a``."""
    return slice(a, b) if b is not None else np.asarray(a, np.int64)


def _count(a, b) -> int:
    return b - a if b is not None else len(a)


@dataclass
class GatherPoints:
    """m reflecting camera-ray hits.

    position: (m, 3) float32, world [m]
    normal: (m, 3) float32, unit shading normal on the camera's side
    offset_normal: (m, 3) float32, unit geometric normal on the camera's side (ray offsets)
    albedo: (m, 3) float32, diffuse reflectance ρ_d (the Lambert lobe is ρ_d/π)
    pixel: (m,) int64, index into the window's pixels (row-major, row 0 at the bottom)
    weight: float, film weight of one gather point (1/N, N = pixel_samples)
    view: (m, 3) float32, unit direction toward the camera (None: no glossy receivers)
    f0: (m, brdf.LOBE_WIDTH) per-receiver lobe descriptor, see core.brdf; 0 = no lobe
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
    alpha: (p,) float32, the share of the pixel's samples that is opaque, Cycles' combined alpha:
        background samples count 0 with a transparent film (1 otherwise), holdouts 1 − their weight
    depth: (p,) float32, camera Z distance of the nearest hit, 1e10 for background
    normal: (p, 3) float32, average shading normal (0 for background)

    With shadow catchers in the scene (``Scene.shadow_catcher``; all None otherwise), what
    ``core.render.compose`` needs for Cycles' shadow-catcher film, the samples on a catcher being
    left out of ``radiance`` (the matte) but not of ``alpha`` (Cycles' combined pass):
    catcher: (m_c,) int64, the gather points that lie on a catcher (indices into the GatherPoints)
    catcher_emission: (p, 3) float64, the catchers' own seen emission, filter-weighted
    catcher_coverage: (p,) float32, the share of the pixel's samples that hit a catcher
    background: (p, 3) float64, with an opaque film: the world seen by the samples that missed or
        hit a catcher, filter-weighted (Cycles' background pass); None with a transparent film
    """
    window: Window
    radiance: np.ndarray
    alpha: np.ndarray
    depth: np.ndarray
    normal: np.ndarray
    catcher: np.ndarray | None = None
    catcher_emission: np.ndarray | None = None
    catcher_coverage: np.ndarray | None = None
    background: np.ndarray | None = None


LENS_KEY = np.uint32(0x4C454E53)  # "LENS": mixed into the pixel pattern's seeds for the aperture's own scrambles


def _mix32(x: np.ndarray) -> np.ndarray:
    """A bijective mix of the 32 bits of each element of x ((k,) uint32 → (k,) uint32; Wellons'
    lowbias32), so seeds derived from the pixel pattern's are as unrelated to them as fresh ones."""
    x = x ^ (x >> np.uint32(16))
    x = x * np.uint32(0x7FEB352D)
    x = x ^ (x >> np.uint32(15))
    x = x * np.uint32(0x846CA68B)
    return x ^ (x >> np.uint32(16))


def _sobol_2d_many(index: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`sobol_2d` of every element of index ((k,) uint32 → two (k,) uint32 fractions)."""
    index = np.asarray(index, np.uint32)
    y = np.zeros(len(index), np.uint32)
    v = 1 << 31
    for bit in range(32):
        y ^= np.where((index >> np.uint32(bit)) & np.uint32(1), np.uint32(v), np.uint32(0))
        v ^= v >> 1
    return _reverse_bits(index), y


def lens_unit(pattern: PixelPattern, s: int, a, b: int | None = None) -> np.ndarray | None:
    """Sample s's aperture numbers (b − a, 2) float64 in [0, 1)² for window pixels a..b-1, drawn as
    Cycles' Sobol–Burley sampler draws a second pair of dimensions: the sample index is shuffled
    per pixel by a nested (Owen) scramble of its bits, which maps every aligned block of 2^k
    indices onto one, and that index's point of the Sobol (0, 2)-sequence is Owen-scrambled with
    two more seeds; the three seeds per pixel are the pattern's, mixed with LENS_KEY. So any 2^k
    aperture points of a pixel are stratified as its positions are, and paired with them at
    random (two scrambles of the same points without the shuffle are strongly correlated: |ρ| ≈
    0.75). None for N = 1 (no per-pixel seeds: the caller draws the aperture points)."""
    if pattern.seeds is None:
        return None
    sel = _pixels(a, b)  # window pixels a..b-1, or with b None the index array a
    s0 = _mix32(pattern.seeds[0, sel] ^ LENS_KEY)
    s1 = _mix32(pattern.seeds[1, sel] ^ LENS_KEY)
    index = _owen_scramble(int(s), _mix32(s0 ^ s1 ^ LENS_KEY))
    x, y = _sobol_2d_many(index)
    ux = (_owen_scramble(x, s0).astype(np.float64) + 0.5) / 2.0 ** 32
    uy = (_owen_scramble(y, s1).astype(np.float64) + 0.5) / 2.0 ** 32
    return np.stack([ux, uy], 1)


def aperture_points(cam, u: np.ndarray) -> np.ndarray:
    """Points (k, 2) float64 [m] on the camera's thin-lens aperture for (k, 2) uniform numbers in
    [0, 1)², as Cycles samples its aperture: a disc (concentric mapping), or with 3 or more blades
    a regular polygon (a wedge chosen by u_x, a point uniform in that wedge's triangle) turned by
    the blades' rotation; x divided by the anamorphic ratio, all times the aperture radius."""
    blades = int(cam.aperture_blades)
    if blades < 3:
        p = concentric_disk(u)
    else:
        wedge = np.floor(u[:, 0] * blades)
        s = np.sqrt(u[:, 0] * blades - wedge)  # the wedge's triangle (centre, two corners at radius 1)
        t = u[:, 1] * s
        r = 1.0 - s
        half = np.pi / blades
        x, y = (r + t) * np.cos(half), (r - t) * np.sin(half)
        turn = float(cam.aperture_rotation) + wedge * 2.0 * half
        p = np.stack([np.cos(turn) * x - np.sin(turn) * y, np.sin(turn) * x + np.cos(turn) * y], 1)
    p[:, 0] /= float(cam.aperture_ratio)
    return p * float(cam.aperture_size)


def camera_rays(scene: Scene, px: np.ndarray, py: np.ndarray, lens: np.ndarray | None = None):
    """World-space rays through full-frame pixel coordinates px, py (float, 0..width, y up).

    lens: (n, 2) uniform numbers in [0, 1)² for a thin-lens camera (``Camera.has_dof``): each ray
    leaves its point of the aperture (:func:`aperture_points`) toward the point where the pinhole
    ray meets the plane of focus (camera Z = focal distance), as Cycles' camera does; None (or a
    pinhole camera) = the pinhole rays.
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
    if lens is not None and cam.has_dof:
        aperture = aperture_points(cam, np.asarray(lens, np.float64).reshape(-1, 2))
        focus = float(cam.focal_distance)
        if cam.ortho:  # the aperture moves the origin; the ray still meets (x, y) at the focal depth
            origins = (local_o + np.c_[aperture, np.zeros(n)]) @ rot.T + eye
            local_d = np.c_[-aperture, np.full(n, -focus)]
        else:
            origins = np.c_[aperture, np.zeros(n)] @ rot.T + eye
            local_d = np.stack([x * focus - aperture[:, 0], y * focus - aperture[:, 1], np.full(n, -focus)], 1)
        local_d /= np.linalg.norm(local_d, axis=1, keepdims=True)
        depth_scale = -local_d[:, 2]
    dirs = local_d @ rot.T
    return origins, dirs, depth_scale


def gather(scene: Scene, tracer, pixel_samples: int, rng: np.random.Generator, camera_triangles=None,
           samples=None, pattern: PixelPattern | None = None, pixels=None):
    """Trace camera rays for the render window: the gather points of some of its pixel samples.

    tracer: a RayTracer over the camera-visible triangles; camera_triangles: (t_cam,) int indices
    mapping its primitive ids to ``scene.triangles`` (None = identity). pixel_samples: N, the
    gather points per pixel of the whole render, so every sample's film weight is 1/N; samples:
    the sample indices (in 0..N-1) this call traces, e.g. one pass's (None: all N); pattern: the
    render's PixelPattern (None: drawn from ``rng``, the pixel stream); pixels: the window pixels
    to trace them at (sorted, unique (k,) int; None: every pixel), e.g. an adaptive pass's
    (``core.adaptive``). The Film holds these samples' share of the image (background and seen
    emission summed with weight 1/N each, so the films of disjoint sample sets add up; 0 at the
    pixels not traced).
    Rays are traced and shaded PIXEL_CHUNK pixels at a time (the pattern's random numbers are
    drawn for the whole window first, so the result does not depend on the chunk size); what
    stays is the film, 56 bytes per pixel, and the gather points, 84 bytes each.
    Returns (GatherPoints, Film)."""
    win = render_window(scene)
    spp = max(1, int(pixel_samples))
    P = win.pixels
    if pattern is None:
        pattern = PixelPattern(spp, P, scene.filter_width, rng)
    indices = range(spp) if samples is None else samples
    if pixels is not None:
        pixels = np.asarray(pixels, np.int64)
    n_trace = P if pixels is None else len(pixels)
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
    share = np.float32(1) / np.float32(spp)  # one sample's share of a pixel's alpha
    catchers = bool(np.any(scene.shadow_catcher))  # Cycles' shadow-catcher film (Film, core.render.compose)
    on_catcher = []
    glow_c = np.zeros((P, 3)) if catchers else None
    cover = np.zeros(P, np.float32) if catchers else None
    behind = np.zeros((P, 3)) if catchers and not scene.film_transparent else None
    for s in indices:
        # the aperture point of each pixel's sample s (depth of field): stratified per pixel by the
        # pattern (lens_unit), or with one sample per pixel drawn for the whole window
        lens = rng.random((P, 2)) if cam.has_dof and pattern.seeds is None else None
        for a in range(0, n_trace, chunk):
            b = min(a + chunk, n_trace)
            at = np.arange(a, b, dtype=np.int64) if pixels is None else pixels[a:b]  # window pixels
            iy, ix = np.divmod(at, win.width)
            ox, oy = pattern.offsets(s, a, b) if pixels is None else pattern.offsets(s, at)
            aperture = None if not cam.has_dof else lens[at] if lens is not None else \
                lens_unit(pattern, s, a, b) if pixels is None else lens_unit(pattern, s, at)
            o, d, dscale = camera_rays(scene, win.x0 + ix + 0.5 + ox, win.y0 + iy + 0.5 + oy, aperture)
            o = o + d * float(cam.clip_start)
            prim, t, u, v = tracer.intersect(o.astype(np.float32), d.astype(np.float32))
            hit = (prim >= 0) & (t + cam.clip_start <= cam.clip_end)
            miss = ~hit
            if not scene.film_transparent:  # a transparent film shows no world: colour and alpha 0, as Cycles
                sky = background(scene, d[miss]) / spp
                radiance[at[miss]] += sky
                alpha[at[miss]] += share
                if behind is not None:
                    behind[at[miss]] += sky
            hl = np.flatnonzero(hit)
            if not len(hl):
                continue
            hp = at[hl]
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
            # holdout (Cycles' weight: 1 on a holdout object, the Holdout shader's share otherwise):
            # that much of the sample is a transparent, black hole; a full one shows and shades nothing
            hold = np.where(scene.holdout[tri], np.float32(1), mats.holdout[mat])
            alpha[hp] += (np.float32(1) - hold) * share
            seen = hold < 1
            caught = scene.shadow_catcher[tri] & ~scene.holdout[tri]  # a holdout catches no shadow
            if catchers and np.any(caught):
                cover[hp[caught]] += share
                if behind is not None:  # the world behind the catcher, for an opaque film
                    behind[hp[caught]] += background(scene, d[hl[caught]]) / spp
            glow = np.flatnonzero(emits[mat] & seen)
            if len(glow):  # emission seen by the camera, with its texture where it has one
                lit = emission_color(scene, tri[glow], u[hl[glow]], v[hl[glow]]) / spp
                if catchers:  # a catcher's own emission is the catcher's share, not the matte's
                    mine = caught[glow]
                    glow_c[hp[glow[mine]]] += lit[mine]
                    lit[mine] = 0.0
                radiance[hp[glow]] += lit
            z = (t[hl] + cam.clip_start) * dscale[hl]
            depth[hp] = np.minimum(depth[hp], z.astype(np.float32))
            normal_sum[hp] += ns.astype(np.float32)
            view = -d[hl]
            base = base_color(scene, tri, u[hl], v[hl])
            diffuse, f0, rough_alpha = receiver_parameters(
                base, mats.metallic[mat], mats.roughness[mat], mats.specular_f0[mat], np.sum(ns * view, 1),
                specular_tint=mats.specular_tint[mat], coat_weight=mats.coat_weight[mat],
                coat_roughness=mats.coat_roughness[mat], coat_ior=mats.coat_ior[mat], coat_tint=mats.coat_tint[mat])
            refl = np.flatnonzero((np.any(diffuse > 0, 1) | np.any(f0 > 0, 1)) & seen)
            if catchers:
                on_catcher.append(caught[refl])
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
    if catchers:
        film.catcher = np.flatnonzero(np.concatenate(on_catcher)) if on_catcher else np.zeros(0, np.int64)
        film.catcher_emission, film.catcher_coverage, film.background = glow_c, cover, behind
    return gp, film
