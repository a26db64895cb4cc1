"""The light set: every emitter of a scene turned into point-like lights (the matrix columns).

Three kinds of point-like light (docs/architecture.md §4):

- ``OMNI``: a point with radiant intensity I [W/sr], optionally a spot cone;
  element = f · I · spot(ω) · max(0, n·ω) / d²
- ``ORIENTED``: a small emitting patch (area-light, sphere-light or mesh-light sample) with
  Φ [W/sr at normal incidence] = radiance × patch area;
  element = f · Φ · max(0, n_j·(−ω)) · max(0, n·ω) / max(d², d2_min)
- ``DIRECTIONAL``: a direction with irradiance E [W/m²] at normal incidence;
  element = f · E · max(0, n·ω), visibility tested toward infinity.

Units follow Cycles (docs/architecture.md §3); K, the light budget, is the number of samples per area light,
sphere light, sun disc, emissive material and uniform world; an environment map becomes
``environment_lights`` importance-sampled directional lights (``core.environment``), split over
its three colour channels where its irradiance is exact (``environment_channels``).

Analytic emitters (issue 11, ``core.analytic``): the samples of an area light, a sphere light, a
sun with an angle, an untextured emissive material of at most ``analytic.MAX_TRIANGLES`` triangles
and a uniform world carry ``emitter`` ≥ 0, an index into the light set's ``emitters`` table. The
matrix then scales each such sample's geometry term by U_e/D_e (the emitter's exact unshadowed
irradiance over its samples' unshadowed sum at that receiver), so the samples only estimate the
emitter's visibility (Heitz, Hill and McGuire 2018). Their d² clamp stays in their weights, where
it bounds the variance of that estimate, but no longer darkens the unshadowed light.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import analytic, environment, environment_irradiance, sampling, textures
from .analytic import Emitters
from .scene import AREA_DISK, AREA_ELLIPSE, Scene

OMNI, ORIENTED, DIRECTIONAL = 0, 1, 2
NO_SPOT = -2.0  # spot_cos for lights without a cone

LUMINANCE = np.array([0.2126, 0.7152, 0.0722])
ANALYTIC = True  # build_light_set's default: exact unshadowed light for the emitters that have it


@dataclass
class LightSet:
    """n point-like lights.

    kind: (n,) int8, OMNI / ORIENTED / DIRECTIONAL
    position: (n, 3) float32, world position [m]; for DIRECTIONAL the unit vector toward the light
    normal: (n, 3) float32, ORIENTED: unit emitting normal; else 0
    spot_axis: (n, 3) float32, unit cone axis where spot_cos > NO_SPOT; else 0
    intensity: (n, 3) float64, I [W/sr] (OMNI), Φ [W/sr] (ORIENTED), E [W/m²] (DIRECTIONAL)
    spot_cos: (n,) float32, cos of the cone's half angle, NO_SPOT without a cone
    spot_smooth: (n,) float32, (1 − spot_cos) · blend, the smoothstep width in cos
    d2_min: (n,) float32, lower clamp on d² [m²] (the sample spacing² of a split emitter)
    two_sided: (n,) bool, ORIENTED emitters that emit from both faces (mesh lights)
    centre: (n, 3) float32, for samples of a soft-falloff sphere light: the sphere's centre
    soft_r2: (n,) float32, r² of that sphere (0 = none); its samples' terms are scaled by
        d_c²/(d_c² + r²), d_c the distance to the centre, so the light falls off as I/(d² + r²)
    emitter: (n,) int32, the analytic emitter a sample belongs to (an index into ``emitters``),
        −1 for a light that stands for itself
    emitters: the ``analytic.Emitters`` table the ids index (shared by every subset), or None
    ratio: None, or (E,) float64 per emitter of ``emitters``: these lights are representatives
        (MRCS's columns) and each emitter's D_e is estimated from those of its samples that a
        block holds, with ratio[e] · U_e as its unshadowed light (``matrix._scale_exact``)
    """
    kind: np.ndarray
    position: np.ndarray
    normal: np.ndarray
    spot_axis: np.ndarray
    intensity: np.ndarray
    spot_cos: np.ndarray
    spot_smooth: np.ndarray
    d2_min: np.ndarray
    two_sided: np.ndarray
    centre: np.ndarray
    soft_r2: np.ndarray
    emitter: np.ndarray
    emitters: Emitters | None = None
    budgets: tuple = ()  # ((emitter, samples), …) chosen by the automatic light budget (``auto_budgets``)
    ratio: np.ndarray | None = None

    ARRAYS = ("kind", "position", "normal", "spot_axis", "intensity", "spot_cos", "spot_smooth", "d2_min",
              "two_sided", "centre", "soft_r2", "emitter")

    def __len__(self):
        return len(self.kind)

    @staticmethod
    def empty() -> "LightSet":
        return LightSet.make(OMNI, np.zeros((0, 3)), np.zeros((0, 3)))

    @staticmethod
    def make(kind, position, intensity, normal=None, spot_axis=None, spot_cos=None, spot_smooth=None,
             d2_min=None, two_sided=None, centre=None, soft_r2=None, emitter=None, emitters=None) -> "LightSet":
        n = len(position)

        def vec(a):
            return np.zeros((n, 3), np.float32) if a is None else np.asarray(a, np.float32).reshape(n, 3)

        return LightSet(
            kind=np.full(n, kind, np.int8) if np.ndim(kind) == 0 else np.asarray(kind, np.int8),
            position=np.asarray(position, np.float32).reshape(n, 3),
            normal=vec(normal),
            spot_axis=vec(spot_axis),
            intensity=np.asarray(intensity, np.float64).reshape(n, 3),
            spot_cos=np.full(n, NO_SPOT, np.float32) if spot_cos is None else np.asarray(spot_cos, np.float32),
            spot_smooth=np.zeros(n, np.float32) if spot_smooth is None else np.asarray(spot_smooth, np.float32),
            d2_min=np.zeros(n, np.float32) if d2_min is None else np.asarray(d2_min, np.float32),
            two_sided=np.zeros(n, bool) if two_sided is None else np.asarray(two_sided, bool),
            centre=vec(centre),
            soft_r2=np.zeros(n, np.float32) if soft_r2 is None else np.asarray(soft_r2, np.float32),
            emitter=np.full(n, -1, np.int32) if emitter is None else np.asarray(emitter, np.int32).reshape(n),
            emitters=emitters)

    def subset(self, index) -> "LightSet":
        """The lights at ``index`` (int array or slice), same order (the same ``emitters`` table).
        An int array is gathered by ``np.take`` (several times faster than fancy indexing of the
        (n, 3) fields; the same values)."""
        if isinstance(index, np.ndarray) and index.dtype.kind in "iu":
            return LightSet(**{f: np.take(getattr(self, f), index, axis=0) for f in LightSet.ARRAYS},
                            emitters=self.emitters, budgets=self.budgets, ratio=self.ratio)
        return LightSet(**{f: getattr(self, f)[index] for f in LightSet.ARRAYS}, emitters=self.emitters,
                        budgets=self.budgets, ratio=self.ratio)

    def plain(self) -> "LightSet":
        """These lights as their own point-like lights (no analytic emitter)."""
        out = self.subset(slice(None))
        out.emitter = np.full(len(out), -1, np.int32)
        out.emitters = None
        out.ratio = None
        return out

    def scaled(self, index, weight) -> "LightSet":
        """Lights at ``index`` with intensities multiplied by ``weight`` (len(index),)."""
        out = self.subset(index)
        out.intensity = out.intensity * np.asarray(weight, np.float64)[:, None]
        return out

    @staticmethod
    def concatenate(sets) -> "LightSet":
        """One light set of ``sets`` in order; their emitter tables are concatenated as well."""
        sets = [s for s in sets if len(s)]
        if not sets:
            return LightSet.empty()
        arrays = {f: np.concatenate([getattr(s, f) for s in sets]) for f in LightSet.ARRAYS}
        tables = [s.emitters if s.emitters is not None and np.any(s.emitter >= 0) else None for s in sets]
        offset = np.cumsum([0] + [len(t) if t is not None else 0 for t in tables])
        arrays["emitter"] = np.concatenate([np.where(s.emitter >= 0, s.emitter + o, -1) if t is not None
                                            else np.full(len(s), -1, np.int32)
                                            for s, t, o in zip(sets, tables, offset)]).astype(np.int32)
        return LightSet(**arrays, emitters=Emitters.concatenate(tables), budgets=sum((s.budgets for s in sets), ()))

    def power_luminance(self) -> np.ndarray:
        """(n,) float64, a positive size of each light for ordering (luminance of intensity)."""
        return np.abs(self.intensity) @ LUMINANCE


def _per_light(k, n) -> np.ndarray:
    """(n,) int64 samples per light: k itself when it is one number, else the per-light budgets."""
    return np.full(n, int(k), np.int64) if np.ndim(k) == 0 else np.asarray(k, np.int64).reshape(n)


def _with_emitters(samples: LightSet, counts, kind, radiance, **table) -> LightSet:
    """The samples of E analytic emitters of one kind (emitter by emitter, counts (E,) each) tagged
    with their emitter ids and their ``analytic.Emitters`` table (radiance (E,) luminance; table:
    the geometry fields of ``Emitters.make``)."""
    counts = np.asarray(counts, np.int64)
    start = np.concatenate([[0], np.cumsum(counts)])
    samples.emitters = Emitters.make(kind, radiance, samples.plain(), start, **table)
    samples.emitter = np.repeat(np.arange(len(counts), dtype=np.int32), counts)
    return samples


def _point_lights(scene: Scene, k: int, rng) -> list[LightSet]:
    pl = scene.point_lights
    if not len(pl):
        return []
    power = pl.power.astype(np.float64)
    is_spot = pl.spot_size < np.pi
    cos_half = np.where(is_spot, np.cos(np.minimum(pl.spot_size, np.pi) / 2), NO_SPOT).astype(np.float32)
    smooth = np.where(is_spot, (1.0 - cos_half) * np.clip(pl.spot_blend, 0, 1), 0.0).astype(np.float32)
    axis = pl.direction.astype(np.float64)
    axis /= np.maximum(np.linalg.norm(axis, axis=1, keepdims=True), 1e-30)
    out = []
    ideal = pl.radius <= 0
    if np.any(ideal):
        out.append(LightSet.make(OMNI, pl.position[ideal], power[ideal] / (4 * np.pi), spot_axis=axis[ideal],
                                 spot_cos=cos_half[ideal], spot_smooth=smooth[ideal]))
    sph = np.flatnonzero(~ideal)
    if len(sph):
        # A sphere of radius r and power P has radiance L = P / (4π² r²); each of K samples covers
        # 4πr²/K of its surface, so Φ = L · 4πr² / K = P / (π K). A surface point is visible from x
        # exactly when x is in front of its tangent plane, which the ORIENTED cosine term encodes.
        ks = _per_light(k, len(pl))[sph]
        dirs = np.concatenate([sampling.uniform_sphere(sampling.stratified_square(int(ki), rng)) for ki in ks])
        r = np.repeat(pl.radius[sph].astype(np.float64), ks)[:, None]
        kk = np.repeat(ks, ks).astype(np.float64)  # each sample's own sphere's K
        centre = np.repeat(pl.position[sph].astype(np.float64), ks, 0)
        # a spot sphere keeps its cone, evaluated around the spot axis at each sample
        samples = LightSet.make(
            ORIENTED, centre + r * dirs, np.repeat(power[sph], ks, 0) / (np.pi * kk[:, None]), dirs,
            spot_axis=np.repeat(axis[sph], ks, 0), spot_cos=np.repeat(cos_half[sph], ks),
            spot_smooth=np.repeat(smooth[sph], ks), d2_min=(4 * np.pi * r[:, 0] ** 2 / kk),
            centre=centre, soft_r2=np.where(np.repeat(pl.soft_falloff[sph], ks), r[:, 0] ** 2, 0.0))
        # exact: a cap of half angle asin(r/d), or with soft falloff the disc facing the receiver
        rad = pl.radius[sph].astype(np.float64)
        out.append(_with_emitters(samples, ks, analytic.SPHERE,
                                  analytic.luminance(power[sph]) / (4 * np.pi ** 2 * rad ** 2),
                                  centre=pl.position[sph], radius=rad, soft=pl.soft_falloff[sph]))
    return out


def _sun_lights(scene: Scene, k: int, rng) -> list[LightSet]:
    sl = scene.sun_lights
    if not len(sl):
        return []
    out = []
    toward = -sl.direction.astype(np.float64)
    toward /= np.maximum(np.linalg.norm(toward, axis=1, keepdims=True), 1e-30)
    strength = sl.strength.astype(np.float64)
    hard = sl.angle <= 0
    if np.any(hard):
        out.append(LightSet.make(DIRECTIONAL, toward[hard], strength[hard]))
    ks = _per_light(k, len(sl))
    for i in np.flatnonzero(~hard):
        k = int(ks[i])
        local = sampling.uniform_cap(sampling.stratified_square(k, rng), np.cos(min(sl.angle[i], np.pi) / 2))
        t, s = sampling.orthonormal_basis(toward[i:i + 1])
        dirs = local[:, :1] * t + local[:, 1:2] * s + local[:, 2:3] * toward[i:i + 1]
        # exact: a uniform cap of half angle θ and radiance E/Ω, Ω = 2π(1 − cos θ) (E/K per sample)
        half = min(float(sl.angle[i]), np.pi) / 2
        out.append(_with_emitters(LightSet.make(DIRECTIONAL, dirs, np.repeat(strength[i:i + 1] / k, k, 0)), [k],
                                  analytic.SUN, analytic.luminance(strength[i]) / (2 * np.pi * (1 - np.cos(half))),
                                  axis_u=toward[i], radius=half))
    return out


def _area_lights(scene: Scene, k: int, rng) -> list[LightSet]:
    al = scene.area_lights
    out = []
    ks = _per_light(k, len(al))
    for i in range(len(al)):
        k = int(ks[i])
        m = al.matrix[i].astype(np.float64)
        ax, ay, az = m[:3, 0], m[:3, 1], m[:3, 2]
        sx, sy = float(al.size[i, 0]), float(al.size[i, 1])
        shape = int(al.shape[i])
        if shape in (0, 2):  # square, disk: size_y follows size
            sy = sx
        u = sampling.stratified_square(k, rng)
        if shape in (AREA_DISK, AREA_ELLIPSE):
            local = sampling.concentric_disk(u) * 0.5
            area = np.pi / 4 * sx * sy * np.linalg.norm(ax) * np.linalg.norm(ay)
        else:
            local = u - 0.5
            area = sx * sy * np.linalg.norm(ax) * np.linalg.norm(ay)
        if not area > 0:
            continue
        pos = m[:3, 3] + local[:, :1] * sx * ax + local[:, 1:2] * sy * ay
        normal = -az / np.linalg.norm(az)
        # radiance L = P / (π A); each of k samples: Φ = L · A / k = P / (π k)
        power = al.power[i].astype(np.float64)
        samples = LightSet.make(ORIENTED, pos, np.repeat(power[None] / (np.pi * k), k, 0),
                                np.repeat(normal[None], k, 0), d2_min=np.full(k, area / k))
        u_axis, v_axis = 0.5 * sx * ax, 0.5 * sy * ay
        radiance = analytic.luminance(power) / (np.pi * area)
        if shape in (AREA_DISK, AREA_ELLIPSE):
            out.append(_with_emitters(samples, [k], analytic.ELLIPSE, radiance, centre=m[:3, 3], axis_u=u_axis,
                                      axis_v=v_axis, normal=normal,
                                      radius=max(np.linalg.norm(u_axis), np.linalg.norm(v_axis))))
        else:
            corner = m[:3, 3] + np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], np.float64) @ np.stack([u_axis, v_axis])
            tri = corner[[[0, 1, 2], [0, 2, 3]]]
            if np.dot(np.cross(corner[1] - corner[0], corner[2] - corner[0]), normal) < 0:
                tri = tri[:, [0, 2, 1]]  # wound so that the triangles' normal is the emitting side
            out.append(_with_emitters(samples, [k], analytic.POLYGON, radiance, triangles=tri, tri_start=[0, 2],
                                      two_sided=False))
    return out


def emissive_triangles(scene: Scene) -> np.ndarray:
    """Indices (e,) of triangles whose material emits."""
    if not len(scene.triangles):
        return np.zeros(0, np.int64)
    emits = scene.materials.emits(len(scene.textures))
    return np.flatnonzero(emits[scene.material_index])


def _mesh_lights(scene: Scene, k, rng) -> list[LightSet]:
    tri = emissive_triangles(scene)
    if not len(tri):
        return []
    v = scene.vertices.astype(np.float64)
    p0, p1, p2 = (v[scene.triangles[tri, c]] for c in range(3))
    cross = np.cross(p1 - p0, p2 - p0)
    area = 0.5 * np.linalg.norm(cross, axis=1)
    ok = area > 0
    tri, p0, p1, p2, cross, area = tri[ok], p0[ok], p1[ok], p2[ok], cross[ok], area[ok]
    if not len(tri):
        return []
    mat = scene.material_index[tri]
    # triangles are chosen by their material's mean radiance (an emission texture's mean texel);
    # each sample then carries the radiance at its own point, so a texture is sampled exactly
    radiance = textures.mean_emission(scene)[mat]
    n_mats = len(np.unique(mat))
    total = int(k) * n_mats if np.ndim(k) == 0 else int(np.sum(k))  # per material, or the auto budgets
    # power-proportional, systematic (stratified) choice of triangles
    weight = (radiance @ LUMINANCE) * area
    if not weight.sum() > 0:
        return []
    cdf = np.cumsum(weight) / weight.sum()
    picks = np.searchsorted(cdf, (np.arange(total) + rng.random()) / total, side="right")
    picks = np.minimum(picks, len(tri) - 1)
    # stratify samples inside each triangle with a Hammersley pattern over its own samples
    order = np.argsort(picks, kind="stable")
    picks = picks[order]
    counts = np.bincount(picks, minlength=len(tri))
    start = np.concatenate([[0], np.cumsum(counts)[:-1]])
    rank = np.arange(total) - start[picks]
    m = counts[picks].astype(np.float64)
    # a randomly shifted Hammersley set per triangle: (rank + ½)/m and the radical inverse of rank
    shift = rng.random((len(tri), 2))[picks]
    u = np.mod(np.stack([(rank + 0.5) / m, sampling.radical_inverse(rank)], 1) + shift, 1.0)
    pos = sampling.triangle_points(u, p0[picks], p1[picks], p2[picks])
    normal = cross[picks] / np.linalg.norm(cross[picks], axis=1, keepdims=True)
    p_tri = weight[picks] / weight.sum()
    # each sample stands for area/(total·p) of the emitter: Φ = L(x) · A / (total · p)
    per_sample_area = area[picks] / (total * p_tri)
    textured_mat = textures.textured_emission(scene)
    textured = textured_mat[mat[picks]]
    sample_radiance = radiance[picks]
    if np.any(textured):
        # L at each sample's own point: its barycentrics are those of sampling.triangle_points
        sel = np.flatnonzero(textured)
        s = np.sqrt(u[sel, 0])
        b1 = u[sel, 1] * s
        b2 = s - b1
        sample_radiance[sel] = textures.emission_color(scene, tri[picks][sel], b1, b2)
    samples = LightSet.make(ORIENTED, pos, sample_radiance * per_sample_area[:, None], normal,
                            d2_min=per_sample_area, two_sided=np.ones(total, bool))
    # exact: each untextured material of at most analytic.MAX_TRIANGLES triangles is one emitter,
    # its samples grouped together (a material's samples are drawn ∝ area over its own triangles)
    mats, tri_count = np.unique(mat, return_counts=True)
    exact = mats[(tri_count <= analytic.MAX_TRIANGLES) & ~textured_mat[mats]]
    if not len(exact):
        return [samples]
    sample_mat = mat[picks]
    is_exact = np.isin(sample_mat, exact)
    order = np.lexsort((np.arange(total), sample_mat, ~is_exact))  # the exact materials' samples first
    samples, sample_mat, is_exact = samples.subset(order), sample_mat[order], is_exact[order]
    n_exact = int(is_exact.sum())
    present, counts = np.unique(sample_mat[:n_exact], return_counts=True)
    tri_order = np.flatnonzero(np.isin(mat, present))
    tri_order = tri_order[np.argsort(mat[tri_order], kind="stable")]
    corners = np.stack([p0[tri_order], p1[tri_order], p2[tri_order]], 1)
    tri_start = np.concatenate([[0], np.cumsum(np.bincount(mat[tri_order])[present])])
    exact_part = _with_emitters(samples.subset(slice(0, n_exact)), counts, analytic.POLYGON,
                                analytic.luminance(textures.mean_emission(scene)[present]),
                                triangles=corners, tri_start=tri_start, two_sided=True)
    return [exact_part, samples.subset(slice(n_exact, total))]


def _world_lights(scene: Scene, k: int, rng, environment_lights: int = environment.DEFAULT_LIGHTS,
                  exact: bool = True, cache: dict | None = None) -> list[LightSet]:
    if environment.has_environment(scene):
        # E_k = L(ω_k) / (K p(ω_k)), directions importance-sampled from the map; exact: one emitter
        # per colour channel with that channel's irradiance table, so colour is exact too
        # (environment_channels), where the tables reproduce the map's irradiance
        if exact:
            channels = environment_channels(scene, environment_lights, rng, cache)
            if channels is not None:
                return channels
        dirs, e = environment.sample(scene, environment_lights, rng)
        return [LightSet.make(DIRECTIONAL, dirs, e)] if len(dirs) else []
    L = scene.world_color.astype(np.float64)
    if not np.any(L > 0):
        return []
    dirs = sampling.uniform_sphere(sampling.stratified_square(k, rng))
    # each direction stands for 4π/k sr of a uniform sky: E = L · 4π / k; exact: π L on any receiver
    return [_with_emitters(LightSet.make(DIRECTIONAL, dirs, np.repeat(L[None] * (4 * np.pi / k), k, 0)), [k],
                           analytic.SKY, analytic.luminance(L))]


ENV_CHANNEL_SHARE = 0.125  # the fewest of an environment map's directions a lit colour channel gets


def environment_channels(scene: Scene, k: int, rng, cache: dict | None = None) -> list[LightSet] | None:
    """An environment map as three analytic ENVIRONMENT emitters, one per colour channel c (R, G, B):
    K_c directions importance-sampled by channel c's radiance alone, carrying only channel c's
    irradiance, and channel c's irradiance table (``environment_irradiance``) as the exact
    unshadowed value. The ratio estimator's factor c_e = U_e/D_e is one number per receiver and
    emitter, a luminance ratio; an emitter of one colour has its colour fixed, so each channel is
    exact unshadowed and the map's light is exact in colour, not only in brightness (issue 11).
    Each channel's samples estimate that channel's shadows.

    K_c ∝ max(P_c/ΣP, ENV_CHANNEL_SHARE) (P_c the channel's mean radiance), rounded so that they
    sum to K, at least 1 for a lit channel. None when a lit channel's table cannot reproduce its irradiance
    (the map then stays sample-only). cache: the tables, kept across one render's light sets."""
    power = np.maximum(environment.mean_radiance(scene), 0.0) if cache is None or "env_power" not in cache \
        else cache["env_power"]
    if cache is not None:
        cache["env_power"] = power
    lit = np.flatnonzero(power > 0)
    if not len(lit) or not np.isfinite(power.sum()):
        return None
    tables = []
    for c in lit:
        key = f"environment {c}"
        if cache is not None and key in cache:
            table = cache[key]
        else:
            table = environment_irradiance.environment_irradiance(scene, int(c))
            if cache is not None:
                cache[key] = table
        if table is None:
            return None
        tables.append(table)
    share = np.maximum(power[lit] / power[lit].sum(), ENV_CHANNEL_SHARE)
    edges = np.round(np.concatenate([[0.0], np.cumsum(share / share.sum())]) * int(k))
    counts = np.maximum(1, np.diff(edges)).astype(np.int64)  # K in all (each lit channel at least 1)
    out = []
    for c, kc, table in zip(lit, counts, tables):
        dirs, e = environment.sample(scene, int(kc), rng, channel=int(c))
        if len(dirs):
            out.append(_with_emitters(LightSet.make(DIRECTIONAL, dirs, e), [len(dirs)], analytic.ENVIRONMENT, 1.0,
                                      table=table))
    return out


AUTO_FULL = 1024  # automatic budget: the samples of an emitter filling the hemisphere (a sky)
AUTO_BASE = 64  # automatic budget: the fewest samples of the brightest emitter (the former fixed default)
AUTO_MIN = 4  # automatic budget: the fewest samples of an emitter


def auto_budgets(scene: Scene) -> dict:
    """Samples per emitter for ``light_budget`` = 0 (automatic), from each emitter's solid angle Ω
    and irradiance E as seen from the centre of the scene's geometry (at least 5 % of the scene's
    diagonal away):

        K_e = clamp(max(AUTO_FULL · √(Ω_e / 2π) · (E_e / E_max)^¼, AUTO_BASE · (E_e / E_max)^½),
                    AUTO_MIN, AUTO_FULL).

    With the exact unshadowed light (``core.analytic``), an emitter's samples only estimate its
    shadows' visibility: the penumbra they resolve widens with the emitter's angular size (√Ω),
    a dim emitter's shadows matter less, and the brightest emitter keeps at least the former fixed
    default's AUTO_BASE samples (a small sun's penumbrae under far occluders such as leaves are
    wide: 4 samples for the trees' 0.53° sun were 4.8 % from Cycles where 44 were 4.3 %). So a
    sky gets AUTO_FULL directions, the Cornell box's lamp 175 samples, a bright 0.5° sun 64.
    Returns per-kind budgets:
    "point" (n_point,) (used by sphere lights), "sun" (n_sun,), "area" (n_area,), "mesh" (per
    emissive material), "world" (int), and "labels": [(emitter, K), …] for the stats."""
    lo, hi = (scene.vertices.min(0).astype(np.float64), scene.vertices.max(0).astype(np.float64)) \
        if len(scene.vertices) else (np.zeros(3), np.zeros(3))
    ref = 0.5 * (lo + hi)
    d_min = 0.05 * max(float(np.linalg.norm(hi - lo)), 1e-6)

    def omega(area, centre):
        d2 = np.maximum(np.sum((np.asarray(centre, np.float64) - ref) ** 2, -1), d_min * d_min)
        return np.minimum(2 * np.pi, np.asarray(area, np.float64) / d2)

    entries = []  # (kind, index, Ω, E)
    pl = scene.point_lights
    for i in np.flatnonzero(pl.radius > 0):
        om = omega(np.pi * float(pl.radius[i]) ** 2, pl.position[i])
        entries.append(("point", i, om, analytic.luminance(pl.power[i]) / (4 * np.pi ** 2 * pl.radius[i] ** 2) * om))
    sl = scene.sun_lights
    for i in np.flatnonzero(sl.angle > 0):
        om = 2 * np.pi * (1 - np.cos(min(float(sl.angle[i]), np.pi) / 2))
        entries.append(("sun", i, om, analytic.luminance(sl.strength[i])))
    al = scene.area_lights
    for i in range(len(al)):
        m = al.matrix[i].astype(np.float64)
        sx, sy = float(al.size[i, 0]), float(al.size[i, 1 if int(al.shape[i]) not in (0, 2) else 0])
        area = sx * sy * np.linalg.norm(m[:3, 0]) * np.linalg.norm(m[:3, 1])
        area *= np.pi / 4 if int(al.shape[i]) in (AREA_DISK, AREA_ELLIPSE) else 1.0
        om = omega(area, m[:3, 3])
        entries.append(("area", i, om, analytic.luminance(al.power[i]) / (np.pi * max(area, 1e-300)) * om))
    tri = emissive_triangles(scene)
    mats = np.unique(scene.material_index[tri]) if len(tri) else np.zeros(0, np.int64)
    if len(mats):
        v = scene.vertices.astype(np.float64)
        p = v[scene.triangles[tri]]
        tri_area = 0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1)
        mat = scene.material_index[tri]
        radiance = analytic.luminance(textures.mean_emission(scene))
        for m in mats:
            on = mat == m
            a = tri_area[on].sum()
            if not a > 0:
                continue
            centre = (tri_area[on, None] * p[on].mean(1)).sum(0) / a
            om = omega(a, centre)
            entries.append(("mesh", int(m), om, radiance[m] * om))
    if not environment.has_environment(scene) and np.any(scene.world_color > 0):
        entries.append(("world", 0, 2 * np.pi, np.pi * analytic.luminance(scene.world_color)))
    e_max = max([e for *_, e in entries] + [1e-300])
    budget = {"point": np.full(len(pl), AUTO_MIN, np.int64), "sun": np.full(len(sl), AUTO_MIN, np.int64),
              "area": np.full(len(al), AUTO_MIN, np.int64), "mesh": [], "world": AUTO_MIN, "labels": []}
    for kind, i, om, e in entries:
        share = max(float(e) / e_max, 0.0)
        k = max(AUTO_FULL * np.sqrt(om / (2 * np.pi)) * share ** 0.25, AUTO_BASE * np.sqrt(share))
        k = int(np.clip(np.round(k), AUTO_MIN, AUTO_FULL)) if np.isfinite(k) else AUTO_MIN
        if kind == "world":
            budget["world"] = k
        elif kind == "mesh":
            budget["mesh"].append(k)
        else:
            budget[kind][i] = k
        budget["labels"].append((f"{kind} {i}" if kind != "world" else "world", k))
    budget["mesh"] = np.array(budget["mesh"] or [AUTO_MIN], np.int64)
    return budget


def has_sampled_emitters(scene: Scene) -> bool:
    """True when ``build_light_set`` draws random samples for ``scene``: a sphere light, a sun with
    an angle, an area light, an emissive material or a lit world (else every light stands for itself
    and each draw gives the same light set)."""
    return bool(np.any(scene.point_lights.radius > 0) or np.any(scene.sun_lights.angle > 0)
                or len(scene.area_lights) or len(emissive_triangles(scene))
                or environment.has_environment(scene) or np.any(scene.world_color > 0))


def build_light_set(scene: Scene, light_budget: int, rng: np.random.Generator,
                    environment_lights: int = environment.DEFAULT_LIGHTS, exact: bool | None = None,
                    cache: dict | None = None) -> LightSet:
    """All emitters of ``scene`` as one LightSet (order: point/spot, sun, area, mesh, world).

    rng: the light samples' generator (a render's ``lights`` stream, ``core.streams``);
    environment_lights: directional lights for an environment map; exact: the analytic emitters'
    table (None: ``ANALYTIC``), else every sample stands for itself (the light set before issue 11).
    Lights with zero or non-finite intensity are dropped. light_budget ≤ 0: each emitter's own
    budget (``auto_budgets``), listed in the result's ``budgets``. cache: a dict kept across the
    draws of one render (its passes), holding what does not depend on rng (an environment map's
    irradiance table)."""
    exact = ANALYTIC if exact is None else bool(exact)
    if int(light_budget) > 0:
        k = int(light_budget)
        ks = dict(point=k, sun=k, area=k, mesh=k, world=k, labels=[])
    else:
        ks = auto_budgets(scene)
    parts = (_point_lights(scene, ks["point"], rng) + _sun_lights(scene, ks["sun"], rng)
             + _area_lights(scene, ks["area"], rng) + _mesh_lights(scene, ks["mesh"], rng)
             + _world_lights(scene, int(ks["world"]), rng, max(1, int(environment_lights)), exact, cache))
    ls = LightSet.concatenate(parts)
    ls.budgets = tuple(ks["labels"])
    if not exact:
        ls = ls.plain()
    keep = np.all(np.isfinite(ls.intensity), 1) & np.any(ls.intensity > 0, 1) & np.all(np.isfinite(ls.position), 1)
    return ls if np.all(keep) else ls.subset(keep)
