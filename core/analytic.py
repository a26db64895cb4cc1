"""The exact unshadowed light of area, mesh, sphere, sun-disc and uniform-world emitters (issue 11).

**The ratio estimator** (Heitz, Hill and McGuire 2018, "Combining analytic direct illumination and
stochastic shadows", eqs. 3–5). The shadowed direct light of an emitter e at a receiver x factors
exactly into its unshadowed light and a light-weighted visibility ratio,

    ∫_e f G V L  =  U_e(x) · (∫_e f G V L) / (∫_e f G L),

and the ratio is estimated by the emitter's K point samples j (the light set's columns, with their
shadow rays): Σ_j S_j V_j / Σ_j S_j. The estimate is exact wherever x sees all or none of e, and
only the shadows are noisy. RowCol keeps the matrix A_ij = f_i G_ij V_ij L_j (docs/architecture.md
§4): each sample's geometry term is scaled, per receiver and emitter, by

    c_e(x) = U_e(x) / D_e(x),   U_e = L_e ∫_{Ω_e} max(0, n·ω) dω,   D_e = Σ_{j∈e} G_j ℓ_j,

where U_e is computed here (the unshadowed irradiance, no clamp) and D_e is the samples' own
unshadowed sum of the same quantity (G without the spot cone, ℓ_j the luminance of the sample's
intensity; ``core.matrix``). Then Σ_j c_e G_j V_j L_j = U_e · Σ_j G_j V_j L_j / Σ_j G_j L_j: the
Lambert term is Heitz's estimator exactly (its BRDF is constant over e). The GGX lobes get their
own ratio U_s/D_s of the lobe's unshadowed integral (linearly transformed cosines, ``core.ltc``) to
the samples' sum of it (``matrix.glossy_factor``). Because the factors only rescale matrix elements, every solver keeps
its structure and its guarantees against brute force (visibility clustering shades the scaled
elements). MRCS's and LightSlice's columns take D_e from their representatives instead
(``LightSet.ratio``, ``core.mrcs``): the ratio estimator over them, consistent rather than
unbiased, and exact wherever a pixel sees all or none of them.

**Unshadowed irradiance** U_e = L_e · P_e(x), P_e the projected solid angle of e above the
receiver's horizon [sr], by emitter kind:

- POLYGON (square and rectangle area lights as two triangles, one-sided; each untextured emissive
  material as its triangles, two-sided): Lambert's polygon formula (Lambert 1760; Arvo 1995,
  "Applications of irradiance tensors", eq. 7): for a polygon with vertices v_k seen from x,

      P = ½ |Σ_k Θ_k n·Γ_k|,   Θ_k = ∠(v_k, v_{k+1}),   Γ_k = (v_k × v_{k+1}) / |v_k × v_{k+1}|,

  after clipping the polygon to the receiver's upper half space n·v ≥ 0 (Sutherland–Hodgman; the
  clipped boundary's piece on the horizon contributes its own edge term).
- ELLIPSE (disk and ellipse area lights, one-sided), SPHERE (sphere lights: a cap of half angle
  asin(r/d); with soft falloff the disc of radius r facing the receiver, half angle atan(r/d), as
  Cycles), SUN (a sun with an angle: a cap of half angle angle/2): each is an elliptic cone from x.
  In its principal frame (e1, e2, e3), the cone is (x/α)² + (y/β)² ≤ z² and its boundary is the
  curve X(t) = (α cos t, β sin t, 1). The same boundary-integral form of P (Stokes' theorem; for a
  straight edge it is the Θ Γ term above) gives

      P = ½ ∮ n·(X × X') / |X|² dt = ½ ∫ (n_z αβ − n_x β cos t − n_y α sin t) / (A cos²t + B sin²t) dt,

  A = 1 + α², B = 1 + β², in closed form: the full cone gives P = π αβ n_z / √(AB) (an ellipse
  above the horizon), and a cone the horizon cuts gives the arc t ∈ [ψ − δ, ψ + δ] above it
  (n·X(t) = 0 at its ends) by the antiderivatives below, plus the chord on the horizon as an edge
  term. A disk's cone comes from the quadric through its rim: x is inside when
  (r_a·x)² + (r_b·x)² ≤ (N·x)², r_a = h a* − (c·a*) N, r_b likewise (a*, b* the dual axes, c the
  centre relative to x, h = c·N), whose eigenvectors are the cone's axes and whose eigenvalues
  λ₁, λ₂ > 0 > λ₃ give α² = −λ₃/λ₁, β² = −λ₃/λ₂.
- SKY (a uniform world): P = π for every receiver.
- ENVIRONMENT (an equirectangular world map): U = E(n), the map's irradiance, built once per
  render (``core.environment_irradiance``): the exact cosine convolution of the map's cells at the
  nodes of a table over the sphere of normals, bilinear between them, plus the brightest cells
  (a sun) as exact terms, and used only where it reproduces the convolution to ``ENV_TOLERANCE``
  of its maximum at test normals between the nodes (otherwise the map stays sample-only). The
  factor is a luminance ratio, so a map is three ENVIRONMENT emitters, one per colour channel
  (``core.lights.environment_channels``), each with its own samples and table: its colour is
  exact as well as its brightness.

A receiver within 1e-5 of an emitter's size of its plane (on the emitter itself) gets P = 0, as
its samples do (their cosines vanish there); a receiver behind a one-sided emitter gets 0.
All of it is float64 over (receivers × emitters) blocks.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .sampling import orthonormal_basis

POLYGON, ELLIPSE, SPHERE, SUN, SKY, ENVIRONMENT = 0, 1, 2, 3, 4, 5
KIND_NAMES = ("polygon", "ellipse", "sphere", "sun", "sky", "environment")
LUMINANCE = np.array([0.2126, 0.7152, 0.0722])
PLANE_TOLERANCE = 1e-5  # a receiver this close to an emitter's plane (× its size) lies on it
FAR_FIELD = 1e4  # beyond this many sizes a disk is a point (relative error (size/d)² ≈ 1e-8)
BLOCK = 1 << 16  # (receiver, triangle) pairs per float64 block of the polygon formula
MAX_TRIANGLES = 256  # emissive triangles per material beyond which a mesh light stays sample-only
ALPHA_MAX = 1e12  # tan of a cone's half opening when the receiver is inside an emitter


def luminance(rgb) -> np.ndarray:
    """Luminance (...,) of linear Rec.709 RGB (..., 3), non-finite → 0."""
    out = np.asarray(rgb, np.float64) @ LUMINANCE
    return np.where(np.isfinite(out), out, 0.0)


@dataclass
class Emitters:
    """E analytic emitters and the point samples that estimate their visibility.

    kind: (E,) int8, POLYGON / ELLIPSE / SPHERE / SUN / SKY
    radiance: (E,) float64, luminance of the emitted radiance L_e [W/(m²·sr)]
    centre: (E, 3) float64, ELLIPSE and SPHERE: centre [m]
    axis_u, axis_v: (E, 3) float64, ELLIPSE: semi-axis vectors [m]; SUN: axis_u the unit vector
        toward the sun
    normal: (E, 3) float64, ELLIPSE: unit emitting normal (one-sided)
    radius: (E,) float64, SPHERE: radius [m]; SUN: half angle [rad]; ELLIPSE: the longer semi-axis [m]
    soft: (E,) bool, SPHERE: Blender's soft falloff (a disc facing the receiver)
    tri: (T, 3, 3) float64, POLYGON: triangle corners [m], emitter by emitter
    tri_normal: (T, 3) float64, their unit normals (the emitting side of a one-sided polygon)
    tri_size: (T,) float64, their longest edges [m]
    tri_two_sided: (T,) bool
    tri_start: (E + 1,) int64, emitter e owns triangles tri_start[e]:tri_start[e + 1]
    samples: the LightSet of every emitter's samples, emitter by emitter (the geometry and the
        original intensities that D_e sums; ``core.lights``)
    start: (E + 1,) int64, emitter e owns samples start[e]:start[e + 1]
    weight: (n,) float64, ℓ_j, the luminance of each sample's intensity (D_e's weights)
    map_index: (E,) int64, ENVIRONMENT: its irradiance table in ``maps`` (−1: none)
    maps: tuple of ``EnvironmentIrradiance``, E(n) [W/m², luminance] of an environment map
    """
    kind: np.ndarray
    radiance: np.ndarray
    centre: np.ndarray
    axis_u: np.ndarray
    axis_v: np.ndarray
    normal: np.ndarray
    radius: np.ndarray
    soft: np.ndarray
    tri: np.ndarray
    tri_normal: np.ndarray
    tri_size: np.ndarray
    tri_two_sided: np.ndarray
    tri_start: np.ndarray
    samples: object
    start: np.ndarray
    weight: np.ndarray = field(default=None)
    map_index: np.ndarray = field(default=None)
    maps: tuple = ()

    def __post_init__(self):
        if self.weight is None:  # ℓ_j: the luminance of each sample's intensity, the D_e weights
            self.weight = luminance(self.samples.intensity)
        if self.map_index is None:
            self.map_index = np.full(len(self.kind), -1, np.int64)

    def __len__(self):
        return len(self.kind)

    @staticmethod
    def make(kind, radiance, samples, start, centre=None, axis_u=None, axis_v=None, normal=None, radius=None,
             soft=None, triangles=None, tri_start=None, two_sided=False, table=None) -> "Emitters":
        """E emitters of one kind: radiance (E,) luminance; samples, the LightSet of their samples,
        emitter by emitter, start (E + 1,) its offsets; centre, axis_u, axis_v, normal (E, 3),
        radius (E,), soft (E,) as in the class docstring; POLYGON: triangles (T, 3, 3) [m],
        tri_start (E + 1,), two_sided (bool or (T,)); ENVIRONMENT (E = 1): its irradiance table."""
        radiance = np.asarray(radiance, np.float64).reshape(-1)
        e = len(radiance)

        def vec(a):
            return np.zeros((e, 3)) if a is None else np.asarray(a, np.float64).reshape(e, 3)

        def col(a, dtype):
            return np.zeros(e, dtype) if a is None else np.broadcast_to(np.asarray(a, dtype), (e,)).copy()

        tri = np.zeros((0, 3, 3)) if triangles is None else np.asarray(triangles, np.float64).reshape(-1, 3, 3)
        cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        tri_normal = cross / np.maximum(np.linalg.norm(cross, axis=1, keepdims=True), 1e-300)
        edges = np.stack([tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 1], tri[:, 0] - tri[:, 2]], 1)
        return Emitters(np.full(e, kind, np.int8), radiance, vec(centre), vec(axis_u), vec(axis_v), vec(normal),
                        col(radius, np.float64), col(soft, bool), tri, tri_normal,
                        np.linalg.norm(edges, axis=2).max(axis=1) if len(tri) else np.zeros(0),
                        np.broadcast_to(np.asarray(two_sided, bool), (len(tri),)).copy(),
                        np.zeros(e + 1, np.int64) if tri_start is None else np.asarray(tri_start, np.int64),
                        samples, np.asarray(start, np.int64),
                        map_index=np.zeros(e, np.int64) if table is not None else None,
                        maps=() if table is None else (table,))

    @staticmethod
    def concatenate(tables) -> "Emitters | None":
        """One table of all emitters of ``tables`` (None entries skipped), in order."""
        tables = [t for t in tables if t is not None and len(t)]
        if not tables:
            return None
        if len(tables) == 1:
            return tables[0]
        cat = {f: np.concatenate([getattr(t, f) for t in tables])
               for f in ("kind", "radiance", "centre", "axis_u", "axis_v", "normal", "radius", "soft", "tri",
                         "tri_normal", "tri_size", "tri_two_sided", "weight")}

        def starts(name, count):
            offs = np.cumsum([0] + [count(t) for t in tables])
            return np.concatenate([[0]] + [getattr(t, name)[1:] + o for t, o in zip(tables, offs[:-1])])

        samples = type(tables[0].samples).concatenate([t.samples for t in tables])
        offs = np.cumsum([0] + [len(t.maps) for t in tables])
        map_index = np.concatenate([np.where(t.map_index >= 0, t.map_index + o, -1) for t, o in zip(tables, offs)])
        return Emitters(**cat, tri_start=starts("tri_start", lambda t: len(t.tri)), samples=samples,
                        start=starts("start", lambda t: len(t.samples)), map_index=map_index,
                        maps=sum((t.maps for t in tables), ()))

    def irradiance(self, index, position, normal) -> np.ndarray:
        """U (b, k) float64 [W/m², luminance]: the unshadowed irradiance L_e P_e(x) of emitters
        ``index`` (k,) at receivers position (b, 3) [m] with unit shading normals normal (b, 3)."""
        index = np.asarray(index, np.int64)
        p = np.asarray(position, np.float64)
        n = np.asarray(normal, np.float64)
        n = n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
        out = np.zeros((len(p), len(index)))
        kinds = self.kind[index]
        for kind, fn in ((POLYGON, self._polygons), (ELLIPSE, self._ellipses), (SPHERE, self._spheres),
                         (SUN, self._suns)):
            cols = np.flatnonzero(kinds == kind)
            if len(cols) and len(p):
                out[:, cols] = fn(index[cols], p, n)
        out[:, kinds == SKY] = np.pi
        for c in np.flatnonzero(kinds == ENVIRONMENT):  # E(n) itself: its radiance is 1
            out[:, c] = self.maps[self.map_index[index[c]]](n)
        out *= self.radiance[index][None, :]
        out[~np.isfinite(out)] = 0.0
        return out

    # -- per kind: projected solid angle P (b, k) [sr] -----------------------------------------------

    def _polygons(self, index, p, n):
        rows = np.concatenate([np.arange(self.tri_start[e], self.tri_start[e + 1]) for e in index])
        counts = self.tri_start[index + 1] - self.tri_start[index]
        out = np.zeros((len(p), len(index)))
        if not len(rows):
            return out
        first = np.concatenate([[0], np.cumsum(counts)[:-1]])  # every POLYGON emitter has a triangle
        tri, tn = self.tri[rows], self.tri_normal[rows]
        eps, two = PLANE_TOLERANCE * self.tri_size[rows], self.tri_two_sided[rows]
        step = max(1, BLOCK // len(rows))
        for a in range(0, len(p), step):
            pb, nb = p[a:a + step], n[a:a + step]
            v = tri[None] - pb[:, None, None, :]  # (b, t, 3, 3) corners relative to the receivers
            s = -np.einsum("btj,tj->bt", v[:, :, 0], tn)  # signed height of x over each plane
            front = np.where(two[None], np.abs(s), s) > eps[None]
            psa = np.abs(triangle_projected_solid_angle(v, nb[:, None, :]))
            psa = np.where(front, psa, 0.0)
            out[a:a + step] = np.add.reduceat(psa, first, axis=1)  # each emitter's own triangles
        return out

    def _ellipses(self, index, p, n):
        c = self.centre[index][None] - p[:, None, :]  # (b, k, 3)
        a, b = self.axis_u[index][None], self.axis_v[index][None]
        emit = self.normal[index][None]
        size = self.radius[index][None]
        h = -np.einsum("bki,bki->bk", c, np.broadcast_to(emit, c.shape))  # height in front of the disk
        front = h > PLANE_TOLERANCE * size
        d = np.linalg.norm(c, axis=2)
        far = d > FAR_FIELD * size
        out = np.zeros(h.shape)
        near = front & ~far
        if np.any(near):
            bi, ki = np.nonzero(near)
            au, av = a[0, ki], b[0, ki]
            ru, rv = np.linalg.norm(au, axis=1), np.linalg.norm(av, axis=1)
            circle = (np.abs(ru - rv) <= 1e-9 * ru) & (np.abs(np.sum(au * av, 1)) <= 1e-9 * ru * rv)
            for sel, cone in ((circle, disk_cone), (~circle, ellipse_cone)):
                if np.any(sel):
                    e1, e2, e3, alpha, beta = cone(c[bi, ki][sel], au[sel], av[sel], -emit[0, ki][sel])
                    nn = n[bi[sel]]
                    out[bi[sel], ki[sel]] = cone_projected_solid_angle(
                        np.sum(nn * e1, 1), np.sum(nn * e2, 1), np.sum(nn * e3, 1), alpha, beta)
        point = front & far
        if np.any(point):  # a point of area A: A cos_l max(0, cos_i) / d²
            area = np.pi * np.linalg.norm(np.cross(a, b), axis=2)
            cos_i = np.maximum(np.einsum("bki,bi->bk", c, n), 0.0) / np.maximum(d, 1e-300)
            out = np.where(point, area * (h / np.maximum(d, 1e-300)) * cos_i / np.maximum(d * d, 1e-300), out)
        return out

    def _spheres(self, index, p, n):
        c = self.centre[index][None] - p[:, None, :]  # (b, k, 3)
        d = np.linalg.norm(c, axis=2)
        r = self.radius[index][None]
        soft = self.soft[index][None]
        with np.errstate(divide="ignore", invalid="ignore"):
            tan = np.where(soft, r / d, r / np.sqrt(np.maximum(d * d - r * r, 0.0)))
        inside = ~soft & (d <= r)
        tan = np.where(np.isfinite(tan), np.minimum(tan, ALPHA_MAX), ALPHA_MAX)
        axis = c / np.maximum(d, 1e-300)[..., None]
        out = _cap(axis, tan, n)
        return np.where(inside, np.pi, out)

    def _suns(self, index, p, n):
        axis = np.broadcast_to(self.axis_u[index][None], (len(p), len(index), 3))
        tan = np.broadcast_to(np.tan(np.minimum(self.radius[index], np.pi / 2 - 1e-9))[None], axis.shape[:2])
        return _cap(axis, tan, n)


def _cap(axis, tan, n):
    """P of circular cones: axes (b, k, 3) unit, tan (b, k) of the half opening, normals n (b, 3)."""
    e1, e2 = orthonormal_basis(axis.reshape(-1, 3))
    shape = axis.shape[:2]
    nn = np.broadcast_to(n[:, None, :], axis.shape).reshape(-1, 3)
    t = tan.reshape(-1)
    return cone_projected_solid_angle(np.sum(nn * e1, 1), np.sum(nn * e2, 1), np.sum(nn * axis.reshape(-1, 3), 1),
                                      t, t).reshape(shape)


# -- Lambert's polygon formula -----------------------------------------------------------------------

def edge_terms(a, b, n):
    """n · ∫ (x × dx)/|x|² along the straight segments a → b (..., 3) seen from the origin:
    Θ n·Γ with Θ = ∠(a, b) = atan2(|a × b|, a·b) and Γ = (a × b)/|a × b| (0 for a degenerate segment)."""
    a, b, n = (tuple(np.moveaxis(np.asarray(x, np.float64), -1, 0)) for x in (a, b, n))
    return _edge(a, b, n)


def _edge(a, b, n):
    """``edge_terms`` on component tuples (x, y, z) of broadcastable arrays."""
    cx = a[1] * b[2] - a[2] * b[1]
    cy = a[2] * b[0] - a[0] * b[2]
    cz = a[0] * b[1] - a[1] * b[0]
    s = np.sqrt(cx * cx + cy * cy + cz * cz)
    theta = np.arctan2(s, a[0] * b[0] + a[1] * b[1] + a[2] * b[2])
    with np.errstate(divide="ignore", invalid="ignore"):
        out = (cx * n[0] + cy * n[1] + cz * n[2]) * (theta / s)
    return np.where(s > 0, out, 0.0)


def triangle_projected_solid_angle(v, n):
    """½ Σ_k Θ_k n·Γ_k over the triangles v (..., 3, 3) (corners relative to the receiver) clipped
    to the half space n·x ≥ 0 (n (..., 3) unit, broadcast): ± the projected solid angle [sr] of the
    part above the horizon, its sign the triangle's winding as seen from the receiver.

    Clipping a convex polygon by a plane through the receiver: the part of each edge with n·x ≥ 0
    stays (cut where n·x = 0), and the boundary closes along the horizon from the point where it
    left the half space to the point where it came back in (one of each for a triangle). Only the
    triangles the horizon cuts take that path; the others sum their three edges as they are."""
    v = np.asarray(v, np.float64)
    n = np.broadcast_to(np.asarray(n, np.float64), v.shape[:-2] + (3,))
    h = np.einsum("...kj,...j->...k", v, n)
    above = h >= 0
    whole, cut = np.all(above, -1), np.any(above, -1) & ~np.all(above, -1)
    out = np.zeros(h.shape[:-1])
    if np.any(whole):
        vw, nw = v[whole], tuple(n[whole].T)
        c = [tuple(vw[:, k].T) for k in range(3)]
        out[whole] = 0.5 * (_edge(c[0], c[1], nw) + _edge(c[1], c[2], nw) + _edge(c[2], c[0], nw))
    if np.any(cut):
        out[cut] = _clipped(v[cut], n[cut], h[cut], above[cut])
    return out


def _clipped(v, n, h, above):
    """The horizon-cut triangles of ``triangle_projected_solid_angle``: v (k, 3, 3), n (k, 3), h and
    above (k, 3) the corners' heights over the horizon."""
    n = tuple(n.T)
    corners = [tuple(v[:, k].T) for k in range(3)]
    total = 0.0
    leave = enter = (0.0, 0.0, 0.0)
    for k in range(3):
        a, b = corners[k], corners[(k + 1) % 3]
        ha, hb, ua, ub = h[:, k], h[:, (k + 1) % 3], above[:, k], above[:, (k + 1) % 3]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.where(ua != ub, ha / (ha - hb), 0.0)
        x = tuple(a[j] + t * (b[j] - a[j]) for j in range(3))
        start = tuple(np.where(ua, a[j], x[j]) for j in range(3))
        end = tuple(np.where(ub, b[j], x[j]) for j in range(3))
        total = total + np.where(ua | ub, _edge(start, end, n), 0.0)
        leave = tuple(np.where(ua & ~ub, x[j], leave[j]) for j in range(3))
        enter = tuple(np.where(~ua & ub, x[j], enter[j]) for j in range(3))
    return 0.5 * (total + _edge(leave, enter, n))


# -- elliptic cones ----------------------------------------------------------------------------------

def ellipse_cone(c, a, b, towards):
    """The cone from the origin through the ellipse {c + a cos t + b sin t} (c, a, b (k, 3) [m];
    ``towards`` (k, 3): the ellipse's unit normal pointing away from the origin). Returns the
    right-handed principal frame e1, e2, e3 (k, 3) each (e3 the axis, toward the ellipse) and the
    tangents α, β (k,) of the half openings along e1 and e2."""
    N = towards / np.linalg.norm(towards, axis=1, keepdims=True)
    # dual axes in the ellipse's plane: a*·a = 1, a*·b = 0, a*·N = 0 (a/|a|² for orthogonal axes)
    bn, na = np.cross(b, N), np.cross(N, a)
    a_dual = bn / np.sum(a * bn, 1, keepdims=True)
    b_dual = na / np.sum(b * na, 1, keepdims=True)
    h = np.sum(c * N, 1, keepdims=True)
    ra = h * a_dual - np.sum(c * a_dual, 1, keepdims=True) * N
    rb = h * b_dual - np.sum(c * b_dual, 1, keepdims=True) * N
    Q = ra[:, :, None] * ra[:, None, :] + rb[:, :, None] * rb[:, None, :] - N[:, :, None] * N[:, None, :]
    scale = np.max(np.abs(Q), axis=(1, 2), keepdims=True)
    w, vec = np.linalg.eigh(Q / scale)  # ascending: λ₃ < 0 < λ₁ ≤ λ₂
    lam3 = np.minimum(w[:, 0], -1e-300)
    e3 = vec[:, :, 0] * np.where(np.sum(vec[:, :, 0] * N, 1) < 0, -1.0, 1.0)[:, None]
    e1, e2 = vec[:, :, 1], vec[:, :, 2]
    e2 = e2 * np.where(np.sum(np.cross(e1, e2) * e3, 1) < 0, -1.0, 1.0)[:, None]
    with np.errstate(divide="ignore", invalid="ignore"):
        alpha = np.sqrt(-lam3 / w[:, 1])
        beta = np.sqrt(-lam3 / w[:, 2])
    alpha = np.where(np.isfinite(alpha) & (w[:, 1] > 0), np.minimum(alpha, ALPHA_MAX), ALPHA_MAX)
    beta = np.where(np.isfinite(beta) & (w[:, 2] > 0), np.minimum(beta, ALPHA_MAX), ALPHA_MAX)
    return e1, e2, e3, alpha, beta


def disk_cone(c, a, b, towards):
    """``ellipse_cone`` for circles (a ⟂ b, |a| = |b| = R), in closed form. In the frame (x̂ along
    the centre's offset in the disk's plane, ŷ, N), with c = (ρ, 0, h), the quadric is
    R⁻² [[h², 0, −hρ], [0, h², 0], [−hρ, 0, ρ² − R²]]: ŷ is a principal axis (λ = h²) and the
    x–z block's eigenvalues are λ± = (A + C)/2 ± √(((A − C)/2)² + B²), λ₋ = (AC − B²)/λ₊ = −h²R²/λ₊
    (A = h², B = −hρ, C = ρ² − R²)."""
    N = towards / np.linalg.norm(towards, axis=1, keepdims=True)
    R = np.linalg.norm(a, axis=1)
    h = np.sum(c * N, 1)
    inplane = c - h[:, None] * N
    rho = np.linalg.norm(inplane, axis=1)
    ex = np.where((rho > 1e-12 * R)[:, None], inplane / np.maximum(rho, 1e-300)[:, None], a / R[:, None])
    A, B, C = h * h, -h * rho, rho * rho - R * R
    lam_pos = 0.5 * (A + C) + np.hypot(0.5 * (A - C), B)
    lam_neg = -(h * R) ** 2 / lam_pos
    # eigenvector of λ₋ in the x–z plane: (B, λ₋ − A) or (λ₋ − C, B), whichever is longer
    v1 = np.stack([B, lam_neg - A], 1)
    v2 = np.stack([lam_neg - C, B], 1)
    v = np.where((np.sum(v1 * v1, 1) >= np.sum(v2 * v2, 1))[:, None], v1, v2)
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    v *= np.where(v[:, 1] < 0, -1.0, 1.0)[:, None]  # the axis toward the disk
    e3 = v[:, :1] * ex + v[:, 1:] * N
    e1 = v[:, 1:] * ex - v[:, :1] * N
    e2 = np.cross(e3, e1)
    with np.errstate(divide="ignore", invalid="ignore"):
        alpha = np.sqrt(-lam_neg / lam_pos)
        beta = R / np.sqrt(lam_pos)  # √(−λ₋/h²)
    alpha = np.where(np.isfinite(alpha), np.minimum(alpha, ALPHA_MAX), ALPHA_MAX)
    beta = np.where(np.isfinite(beta), np.minimum(beta, ALPHA_MAX), ALPHA_MAX)
    return e1, e2, e3, alpha, beta


def _atan_ratio(z):
    """atan(√z)/√z for z > 0, atanh(√−z)/√−z for −1 < z < 0, continuous through 1 at z = 0."""
    z = np.asarray(z, np.float64)
    small = np.abs(z) < 1e-6
    zs = np.where(small, 1.0, z)
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.sqrt(np.abs(zs))
        pos = np.arctan(r) / r
        neg = np.arctanh(np.minimum(r, 1 - 1e-16)) / r
    series = 1 - z / 3 + z * z / 5
    return np.where(small, series, np.where(zs > 0, pos, neg))


def _quadratic_integral(u, a, k):
    """∫_0^u dv / (a + k v²) = (u/a) · atan_ratio(k u²/a), for a > 0, a + k v² > 0 on [0, u]."""
    return u / a * _atan_ratio(k * u * u / a)


def cone_projected_solid_angle(nx, ny, nz, alpha, beta):
    """P = ∫ max(0, n·ω) dω over the elliptic cone (x/α)² + (y/β)² ≤ z², z > 0 [sr], for the
    receiver's unit normal (nx, ny, nz) in the cone's frame (all (k,) arrays).

    On the boundary X(t) = (α cos t, β sin t, 1), n·(X × X')/|X|² = (n_z αβ − n_x β cos t −
    n_y α sin t)/(A cos²t + B sin²t), A = 1 + α², B = 1 + β², whose antiderivatives are

        J₀ = atan2(√B sin t, √A cos t)/√(AB) (unwrapped along t),
        J₁ = ∫_0^{sin t} du/(A + (B − A)u²),    J₂ = −∫_0^{cos t} dv/(B + (A − B)v²).

    The horizon n·X = 0 meets the boundary where R cos(t − ψ) = −n_z, R = |(n_x α, n_y β)|,
    ψ = atan2(n_y β, n_x α): the arc t ∈ [ψ − δ, ψ + δ], δ = acos(−n_z/R), lies above it, and
    the chord from X(ψ + δ) back to X(ψ − δ) closes the region along the horizon."""
    nx, ny, nz, alpha, beta = np.broadcast_arrays(*(np.asarray(x, np.float64) for x in (nx, ny, nz, alpha, beta)))
    A, B = 1 + alpha * alpha, 1 + beta * beta
    sab = np.sqrt(A * B)
    full = np.pi * alpha * beta * nz / sab
    R = np.hypot(nx * alpha, ny * beta)
    partial = R > np.abs(nz)
    out = np.where(partial, 0.0, np.where(nz > 0, full, 0.0))
    if not np.any(partial):
        return out
    i = np.flatnonzero(partial.reshape(-1))
    nx, ny, nz, alpha, beta = (x.reshape(-1)[i] for x in (nx, ny, nz, alpha, beta))
    A, B, sab, R = A.reshape(-1)[i], B.reshape(-1)[i], sab.reshape(-1)[i], R.reshape(-1)[i]
    psi = np.arctan2(ny * beta, nx * alpha)
    delta = np.arccos(np.clip(-nz / R, -1.0, 1.0))
    ta, tb = psi - delta, psi + delta
    sA, sB = np.sqrt(A), np.sqrt(B)

    def j0(t):
        w = np.arctan2(sB * np.sin(t), sA * np.cos(t))
        return (w + 2 * np.pi * np.round((t - w) / (2 * np.pi))) / sab

    def j1(t):
        return _quadratic_integral(np.sin(t), A, B - A)

    def j2(t):
        return -_quadratic_integral(np.cos(t), B, A - B)

    arc = 0.5 * (nz * alpha * beta * (j0(tb) - j0(ta)) - nx * beta * (j1(tb) - j1(ta))
                 - ny * alpha * (j2(tb) - j2(ta)))
    P = np.stack([alpha * np.cos(tb), beta * np.sin(tb), np.ones_like(tb)], 1)
    Q = np.stack([alpha * np.cos(ta), beta * np.sin(ta), np.ones_like(ta)], 1)
    chord = 0.5 * edge_terms(P, Q, np.stack([nx, ny, nz], 1))
    flat = out.reshape(-1).copy()
    flat[i] = np.maximum(arc + chord, 0.0)
    return flat.reshape(out.shape)
