"""Image textures: texel storage and lookups as Cycles' image nodes do them.

A texture is an (h, w, 3) float32 image with row 0 at the bottom (Blender's order) plus how it is
read: interpolation (bilinear or nearest), extension (repeat, extend, clip, mirror) and colour
space. Texel (i, j) has its centre at uv = ((j + ½)/w, (i + ½)/h), as in Cycles' CPU kernel
(``kernel/device/cpu/image.h``):

- Linear: x = u·w − ½, y = v·h − ½; the four texels around (x, y), weights by the fractions;
- Closest: texel (⌊v·h⌋, ⌊u·w⌋);
- out-of-range texel indices wrap (REPEAT), clamp (EXTEND), reflect (MIRROR) or read 0 (CLIP).

8-bit images in the sRGB colour space keep their encoded values; like Cycles
(``NODE_IMAGE_COMPRESS_AS_SRGB``) the interpolated value is decoded to linear after the lookup.
Float and Non-Color images hold linear values and are returned as they are.

Materials use textures for the base colour: ``Materials.albedo_texture`` (k,) index (−1 = none)
and ``Materials.albedo_texture_scale`` (k, 3): base colour = clip(albedo + scale · texel, 0, 1),
which covers an image linked straight to the colour (albedo 0, scale 1) and a Mix node with a
constant factor and colour. Emission works the same way (``Materials.emission_texture`` and
``emission_texture_scale``: emitted radiance = max(emission + scale · texel, 0),
:func:`emission_color`). Texture coordinates are ``Scene.uv`` (t, 3, 2) per triangle corner.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

REPEAT, EXTEND, CLIP, MIRROR = 0, 1, 2, 3
EXTENSIONS = {"REPEAT": REPEAT, "EXTEND": EXTEND, "CLIP": CLIP, "MIRROR": MIRROR}


def srgb_to_linear(c):
    """The sRGB transfer function inverted (IEC 61966-2-1, Cycles' color_srgb_to_linear); float32
    input stays float32 (whole images), anything else is float64."""
    c = np.asarray(c)
    c = c if c.dtype == np.float32 else c.astype(np.float64)
    low = np.maximum(c, 0) / c.dtype.type(12.92)
    high = ((np.maximum(c, c.dtype.type(0.04045)) + c.dtype.type(0.055)) / c.dtype.type(1.055)) ** c.dtype.type(2.4)
    return np.where(c < 0.04045, low, high)


def linear_to_srgb(c):
    """Linear → sRGB encoded (the inverse of :func:`srgb_to_linear`)."""
    c = np.asarray(c, np.float64)
    return np.where(c < 0.0031308, np.maximum(c, 0.0) * 12.92, 1.055 * np.maximum(c, 0.0031308) ** (1 / 2.4) - 0.055)


def _wrap(i, n: int, extension: int):
    """Texel indices i (int64 array) for a side of n texels → (valid index, inside mask or None)."""
    if extension == EXTEND:
        return np.clip(i, 0, n - 1), None
    if extension == MIRROR:
        m = np.abs(i + (i < 0)) % (2 * n)
        return np.where(m >= n, 2 * n - m - 1, m), None
    if extension == CLIP:
        inside = (i >= 0) & (i < n)
        return np.clip(i, 0, n - 1), inside
    return np.mod(i, n), None


def sample_image(image: np.ndarray, uv: np.ndarray, closest: bool = False, extension: int = REPEAT,
                 srgb: bool = False) -> np.ndarray:
    """Look up ``image`` (h, w, c) at texture coordinates uv (m, 2) → (m, c) float64.

    Non-finite coordinates read texel (0, 0)'s neighbourhood at uv = 0."""
    img = np.asarray(image)
    h, w = img.shape[:2]
    uv = np.asarray(uv, np.float64).reshape(-1, 2)
    uv = np.where(np.isfinite(uv), uv, 0.0)
    flat = img.reshape(h * w, -1)
    if closest:
        ix, inx = _wrap(np.floor(uv[:, 0] * w).astype(np.int64), w, extension)
        iy, iny = _wrap(np.floor(uv[:, 1] * h).astype(np.int64), h, extension)
        out = flat[iy * w + ix].astype(np.float64)
        if inx is not None:
            out *= (inx & iny)[:, None]
    else:
        x = uv[:, 0] * w - 0.5
        y = uv[:, 1] * h - 0.5
        fx, fy = np.floor(x), np.floor(y)
        tx, ty = (x - fx)[:, None], (y - fy)[:, None]
        x0, y0 = fx.astype(np.int64), fy.astype(np.int64)
        ix0, in_x0 = _wrap(x0, w, extension)
        ix1, in_x1 = _wrap(x0 + 1, w, extension)
        iy0, in_y0 = _wrap(y0, h, extension)
        iy1, in_y1 = _wrap(y0 + 1, h, extension)

        def tap(iy, ix, in_y, in_x):
            t = flat[iy * w + ix].astype(np.float64)
            if in_x is not None:
                t *= (in_x & in_y)[:, None]
            return t

        out = ((1 - ty) * ((1 - tx) * tap(iy0, ix0, in_y0, in_x0) + tx * tap(iy0, ix1, in_y0, in_x1))
               + ty * ((1 - tx) * tap(iy1, ix0, in_y1, in_x0) + tx * tap(iy1, ix1, in_y1, in_x1)))
    return srgb_to_linear(out) if srgb else out


@dataclass
class Textures:
    """n textures.

    images: list of n (h, w, 3) float32 arrays, row 0 at the bottom (entries may share an array)
    srgb: (n,) bool, 8-bit sRGB values, decoded to linear after interpolation (as Cycles)
    closest: (n,) bool, nearest texel instead of bilinear
    extension: (n,) int8, REPEAT / EXTEND / CLIP / MIRROR
    """
    images: list = field(default_factory=list)
    srgb: np.ndarray | None = None
    closest: np.ndarray | None = None
    extension: np.ndarray | None = None

    def __post_init__(self):
        imgs = []
        for im in self.images:
            a = np.asarray(im, np.float32)
            if a.ndim == 2:
                a = a[..., None]
            if a.ndim != 3 or a.shape[0] < 1 or a.shape[1] < 1:
                raise ValueError(f"Textures: an image must be (h, w, 3), got {a.shape}")
            if a.shape[2] == 1:
                a = np.repeat(a, 3, axis=2)
            imgs.append(np.ascontiguousarray(a[..., :3]))
        self.images = imgs
        n = len(imgs)
        self.srgb = np.zeros(n, bool) if self.srgb is None else np.asarray(self.srgb, bool).reshape(-1)
        self.closest = np.zeros(n, bool) if self.closest is None else np.asarray(self.closest, bool).reshape(-1)
        self.extension = (np.zeros(n, np.int8) if self.extension is None
                          else np.asarray(self.extension, np.int8).reshape(-1))
        if not n == len(self.srgb) == len(self.closest) == len(self.extension):
            raise ValueError("Textures: every field must have one entry per texture")

    def __len__(self):
        return len(self.images)

    def add(self, image, srgb=False, closest=False, extension=REPEAT) -> int:
        """Append a texture; returns its index."""
        t = Textures([image], [srgb], [closest], [extension])
        self.images.append(t.images[0])
        self.srgb = np.append(self.srgb, t.srgb)
        self.closest = np.append(self.closest, t.closest)
        self.extension = np.append(self.extension, t.extension)
        return len(self.images) - 1

    def lookup(self, index: int, uv: np.ndarray) -> np.ndarray:
        """Linear RGB (m, 3) float64 of texture ``index`` at uv (m, 2)."""
        i = int(index)
        return sample_image(self.images[i], uv, bool(self.closest[i]), int(self.extension[i]), bool(self.srgb[i]))


def interpolate_uv(scene, tri, b1, b2) -> np.ndarray:
    """Texture coordinates (k, 2) float64 at barycentrics (b1, b2) (k,) of triangles ``tri`` (k,)."""
    c = scene.uv[tri].astype(np.float64)
    b1 = np.asarray(b1, np.float64).reshape(-1, 1)
    b2 = np.asarray(b2, np.float64).reshape(-1, 1)
    return (1 - b1 - b2) * c[:, 0] + b1 * c[:, 1] + b2 * c[:, 2]


def _add_texture(scene, value, tri, mat, b1, b2, tex_of, scale_of) -> np.ndarray:
    """value (k, 3) float64 plus scale · texel where material ``mat`` (k,) has a texture in
    ``tex_of`` (a texture index out of range, or a scene without UVs, adds nothing)."""
    textures = getattr(scene, "textures", None)
    if tex_of is None or scene.uv is None or textures is None or not len(textures) or not len(tri):
        return value
    tex = tex_of[mat]
    sel = np.flatnonzero((tex >= 0) & (tex < len(textures)))
    if not len(sel):
        return value
    uv = interpolate_uv(scene, tri[sel], np.asarray(b1).reshape(-1)[sel], np.asarray(b2).reshape(-1)[sel])
    scale = scale_of[mat[sel]].astype(np.float64)
    for t in np.unique(tex[sel]):
        rows = np.flatnonzero(tex[sel] == t)
        value[sel[rows]] += scale[rows] * textures.lookup(int(t), uv[rows])
    return value


def base_color(scene, tri, b1, b2) -> np.ndarray:
    """Base colour ρ (k, 3) float64 in [0, 1] of the surface at barycentrics (b1, b2) of triangles
    ``tri`` of ``scene``: the material's constant albedo, plus its texture where it has one (a
    texture index out of range, or a scene without UVs, leaves the constant)."""
    mats = scene.materials
    tri = np.asarray(tri, np.int64)
    mat = scene.material_index[tri]
    base = mats.albedo[mat].astype(np.float64)
    tex_of = getattr(mats, "albedo_texture", None)
    if tex_of is None or scene.uv is None or not len(getattr(scene, "textures", ())) or not len(tri):
        return base
    base = _add_texture(scene, base, tri, mat, b1, b2, tex_of, mats.albedo_texture_scale)
    return np.clip(base, 0.0, 1.0)


def emission_color(scene, tri, b1, b2) -> np.ndarray:
    """Emitted radiance (k, 3) float64 ≥ 0 [W/(m²·sr)] at barycentrics (b1, b2) of triangles
    ``tri``: the material's constant emission plus scale · texel of its emission texture
    (``Materials.emission_texture``) where it has one."""
    mats = scene.materials
    tri = np.asarray(tri, np.int64)
    mat = scene.material_index[tri]
    value = mats.emission[mat].astype(np.float64)
    value = _add_texture(scene, value, tri, mat, b1, b2, getattr(mats, "emission_texture", None),
                         getattr(mats, "emission_texture_scale", None))
    return np.maximum(value, 0.0)


def textured_emission(scene) -> np.ndarray:
    """(k,) bool: materials whose emission reads a texture the scene can look up (valid index, UVs)."""
    mats = scene.materials
    tex = getattr(mats, "emission_texture", None)
    textures = getattr(scene, "textures", None)
    if tex is None or scene.uv is None or textures is None:
        return np.zeros(len(mats), bool)
    return (tex >= 0) & (tex < len(textures))


def mean_emission(scene) -> np.ndarray:
    """(k, 3) float64 per material: the constant emission plus scale × the mean texel of its
    emission texture (the texture's average over its UV square), ≥ 0 — what a light sampler can
    use to choose triangles before it looks up the texture at each sample."""
    mats = scene.materials
    value = mats.emission.astype(np.float64).copy()
    textured = textured_emission(scene)
    for m in np.flatnonzero(textured):
        t = int(mats.emission_texture[m])
        img = scene.textures.images[t]
        texels = srgb_to_linear(img) if scene.textures.srgb[t] else img
        value[m] += mats.emission_texture_scale[m].astype(np.float64) * texels.reshape(-1, 3).mean(0)
    return np.maximum(value, 0.0)
