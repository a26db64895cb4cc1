"""Indirect light by virtual point lights: instant radiosity (Keller 1997), docs/architecture.md §4.

Light paths leave the emitters in proportion to their power and bounce diffusely through the
scene. At every diffuse hit a path deposits a virtual point light (VPL): an ORIENTED light of the
light set with the path's flux Φ [W] as it arrives,

    position = hit + δ·n,  normal n (the geometric normal on the side the path came from),
    intensity I = Φ · ρ_d / π  [W/sr at normal incidence],  one-sided,  d2_min = d_clamp²,

so its matrix element f_i · I · cos θ_l · cos θ_i / max(d², d_clamp²) is the Lambert reflection
of Φ toward gather point i: the one-bounce-further contribution. The path then continues with a
cosine-weighted direction and throughput × ρ_d (Lambert: f·cos/pdf = ρ_d), Russian roulette from
the second bounce on. Bounce N of the panel deposits the VPLs of hit N, so ``bounces`` = 1 gives
what Cycles renders with one diffuse bounce.

Emission, in the units of ``core.lights`` (Cycles'); each emitter e has a power F_e [W] (RGB):

- point / spot light of power P and radius r ≥ 0: intensity I = P/(4π) times the spot's
  smoothstep s(cos θ); F = I · 2π (1 − cos θ_o − w/2) with cos θ_o = cos(size/2) and
  w = (1 − cos θ_o)·blend (the smoothstep integrates to w/2 over its band), 4π I = P for omni.
  A sphere of uniform radiance L = P/(4π² r²) sends a beam of cross-section π r² and power
  L π r² s dω = I s dω into every direction, so a path picks ω uniformly in the cone (or sphere)
  and starts on the front hemisphere of the sphere at a uniform point of the beam's disc;
- area light of power P: F = P (radiance P/(πA) over the one-sided shape); uniform point on the
  shape, cosine-weighted direction around local −Z;
- emissive triangle of radiance L and area A: F = 2π L A (both faces); uniform point, a face
  with probability ½, cosine-weighted direction; with an emission texture L is the material's
  mean radiance L̄ and a path's flux is weighted by L(x)/L̄ at its start point x;
- sun of irradiance E (at normal incidence): parallel rays through a disc of radius R (the
  geometry's bounding sphere) perpendicular to each sampled direction: F = E · π R²; an angle
  > 0 spreads the directions uniformly over the sun's cone, as ``core.lights`` does;
- uniform world of radiance L: every direction ω carries L · π R² per steradian through the
  disc of the bounding sphere ⟂ ω, F = L · π R² · 4π = 4π² R² L (= πL, the irradiance of a
  uniform sky, times the sphere's area 4π R²); ω uniform on the sphere. An environment map
  (``core.environment``) is importance-sampled instead: a path from direction ω_k carries
  π R² · E_k with E_k = L(ω_k) / (m p(ω_k)) for the world's m paths.

N paths are allotted to emitters by systematic sampling of F (mean over RGB): emitter e gets
⌊N p_e⌋ or ⌈N p_e⌉ paths, p_e = F̄_e / Σ F̄, each carrying F_e / (N p_e). Within an emitter the
start point and the direction come from two shifted Hammersley sets of its path count, the second
in a shuffled order (padding), so both are stratified. All paths of a bounce are traced in one
batched closest-hit query. Randomness comes from its own generator (``core.streams``: the ``vpl``
stream, ``streams.vpl_rng``), so the direct light set and the solver see the same random numbers
with or without indirect light.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import sampling, textures
from .lights import ORIENTED, LightSet
from .scene import AREA_DISK, AREA_ELLIPSE, Scene

POINT, AREA, TRIANGLE, SUN, WORLD = 0, 1, 2, 3, 4
@dataclass
class VPLs:
    """The result of tracing light paths.

    lights: (n) LightSet of ORIENTED VPLs, ready to append to the direct light set
    bounce: (n,) int16, the diffuse hit that deposited each VPL (1 = first hit of the light)
    flux: (n, 3) float64, Φ [W] arriving with the path at each VPL (intensity = Φ · ρ_d / π)
    paths: light paths started; rays: closest-hit rays traced
    dropped: VPLs left out because a value was not finite
    path: (n,) int64, the light path (0 … paths − 1, in ``emit``'s order) that deposited each VPL:
        with ``bounce`` the VPL's identity (:func:`light_identities`), which stays with the path when
        other paths miss or end (the arrays themselves hold only the VPLs deposited); None when
        unknown
    """
    lights: LightSet
    bounce: np.ndarray
    flux: np.ndarray
    paths: int = 0
    rays: int = 0
    dropped: int = 0
    path: np.ndarray | None = None

    @staticmethod
    def empty() -> "VPLs":
        return VPLs(LightSet.empty(), np.zeros(0, np.int16), np.zeros((0, 3)), path=np.zeros(0, np.int64))


# A VPL's identity (light_identities): VPL_IDENTITY + bounce · 2^32 + path, above any direct light's index
VPL_IDENTITY = 1 << 56


def light_identities(n_direct: int, vpls: VPLs) -> np.ndarray:
    """(n_direct + len(vpls.lights),) int64: an identity for each light of a pass's light set (the
    direct lights, then ``vpls``' lights, as ``core.render`` concatenates them). A direct light is
    its index (its emitter sample, drawn from the same random numbers in every frame); a VPL is
    (bounce, path), so that the VPL of one light path keeps its identity from frame to frame when
    other paths miss, end or leave no VPL (``core.tensor`` matches lights across frames by it).
    Increasing along the light set (VPLs are stored by bounce, then path). VPLs of unknown path:
    numbered on from the direct lights."""
    n = len(vpls.lights)
    direct = np.arange(int(n_direct), dtype=np.int64)
    if vpls.path is None or len(vpls.path) != n:
        return np.concatenate([direct, int(n_direct) + np.arange(n, dtype=np.int64)])
    ids = VPL_IDENTITY + (np.asarray(vpls.bounce, np.int64) << 32) + np.asarray(vpls.path, np.int64)
    return np.concatenate([direct, ids])


@dataclass
class Emitters:
    """Every emitter of a scene with its emitted power.

    kind: (u,) int8, POINT / AREA / TRIANGLE / SUN / WORLD
    index: (u,) int64, into the scene's point, area or sun lights or its triangles (WORLD: 0)
    power: (u, 3) float64, F_e [W] leaving the emitter (see the module docstring)
    """
    kind: np.ndarray
    index: np.ndarray
    power: np.ndarray


# -- helpers ---------------------------------------------------------------------------------------

def _unit(v):
    v = np.asarray(v, np.float64)
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.maximum(n, 1e-300)


def _to_world(local, axis):
    """Local (k, 3) vectors around unit axes (k, 3) → world."""
    t, s = sampling.orthonormal_basis(axis)
    return local[:, :1] * t + local[:, 1:2] * s + local[:, 2:3] * axis


def cosine_hemisphere(u, normal):
    """Cosine-weighted unit directions (k, 3) around unit normals (k, 3) from u (k, 2) in [0, 1)²
    (Malley: the concentric disc lifted to the hemisphere, stratification preserved)."""
    d = sampling.concentric_disk(u)
    z = np.sqrt(np.maximum(0.0, 1.0 - np.sum(d * d, 1)))
    return _to_world(np.stack([d[:, 0], d[:, 1], z], 1), normal)


def _disc_origin(u, direction, centre, radius):
    """Start points (k, 3) of parallel rays along ``direction`` (k, 3) through a disc of radius R
    ⟂ to each direction around ``centre``, set back outside the bounding sphere."""
    d = sampling.concentric_disk(u) * radius
    t, s = sampling.orthonormal_basis(direction)
    return centre + d[:, :1] * t + d[:, 1:2] * s - direction * (1.01 * radius + 1e-6)


def _spot_params(pl, index):
    """cos θ_o (cos of the half cone, −1 for omni) and smoothstep width w in cos."""
    spot = pl.spot_size[index] < np.pi
    cos_o = np.where(spot, np.cos(np.minimum(pl.spot_size[index].astype(np.float64), np.pi) / 2), -1.0)
    width = np.where(spot, (1.0 - cos_o) * np.clip(pl.spot_blend[index].astype(np.float64), 0, 1), 0.0)
    return cos_o, width


def _smoothstep_cone(c, cos_o, width):
    """The spot's weight at cos θ = c (``core.matrix.geometry_term``'s smoothstep)."""
    t = np.clip((c - cos_o) / np.where(width > 0, width, 1.0), 0.0, 1.0)
    return np.where(width > 0, t * t * (3 - 2 * t), (c > cos_o).astype(np.float64))


def _triangle_geometry(scene: Scene, tri):
    v = scene.vertices.astype(np.float64)
    p0, p1, p2 = (v[scene.triangles[tri, c]] for c in range(3))
    cross = np.cross(p1 - p0, p2 - p0)
    return p0, p1, p2, cross


def _environment(scene: Scene):
    """``core.environment`` when the world is an environment map, else None."""
    if int(getattr(scene, "world_texture", -1)) < 0:
        return None
    from . import environment
    return environment if environment.has_environment(scene) else None


def geometry_sphere(scene: Scene, triangles=None):
    """(centre (3,), radius) of a sphere holding the triangles' vertices (those that light paths can
    hit; all of the scene's by default)."""
    tri = scene.triangles if triangles is None else scene.triangles[triangles]
    if not len(tri):
        return np.zeros(3), 0.0
    p = scene.vertices[np.unique(tri)].astype(np.float64)
    p = p[np.all(np.isfinite(p), 1)]
    if not len(p):
        return np.zeros(3), 0.0
    lo, hi = p.min(0), p.max(0)
    return 0.5 * (lo + hi), max(0.5 * float(np.linalg.norm(hi - lo)), 1e-6)


# -- emission --------------------------------------------------------------------------------------

def emitters(scene: Scene, radius: float) -> Emitters:
    """Every emitter with positive, finite power F_e [W] (``radius``: of the sphere that sun and
    world paths enter)."""
    kinds, index, power = [], [], []

    def add(kind, idx, f):
        f = np.asarray(f, np.float64).reshape(-1, 3)
        ok = np.all(np.isfinite(f), 1) & np.all(f >= 0, 1) & np.any(f > 0, 1)
        kinds.append(np.full(int(ok.sum()), kind, np.int8))
        index.append(np.asarray(idx, np.int64)[ok])
        power.append(f[ok])

    pl = scene.point_lights
    if len(pl):
        i = np.arange(len(pl))
        cos_o, width = _spot_params(pl, i)
        # I · ∫ s dω = P/(4π) · 2π (1 − cos θ_o − w/2); omni: cos θ_o = −1, w = 0 → P
        frac = 0.5 * (1.0 - cos_o - 0.5 * width)
        ok = np.all(np.isfinite(pl.position), 1)
        add(POINT, i, np.where(ok[:, None], pl.power.astype(np.float64) * frac[:, None], np.nan))
    al = scene.area_lights
    if len(al):
        area = np.array([_area_light_area(al, i) for i in range(len(al))])
        ok = (area > 0) & np.all(np.isfinite(al.matrix.reshape(-1, 16)), 1)
        add(AREA, np.arange(len(al)), np.where(ok[:, None], al.power.astype(np.float64), np.nan))
    emits = scene.materials.emits(len(scene.textures))
    if len(scene.triangles) and np.any(emits):
        tri = np.flatnonzero(emits[scene.material_index])
        *_, cross = _triangle_geometry(scene, tri)
        area = 0.5 * np.linalg.norm(cross, axis=1)
        # an emission texture: its mean texel here, the texel at each path's start in ``emit``
        radiance = textures.mean_emission(scene)[scene.material_index[tri]]
        add(TRIANGLE, tri, 2 * np.pi * radiance * area[:, None])
    if radius > 0:
        sl = scene.sun_lights
        if len(sl):
            ok = np.all(np.isfinite(sl.direction), 1) & (np.linalg.norm(sl.direction, axis=1) > 0)
            add(SUN, np.arange(len(sl)),
                np.where(ok[:, None], sl.strength.astype(np.float64) * np.pi * radius ** 2, np.nan))
        env = _environment(scene)
        world = env.mean_radiance(scene) if env is not None else scene.world_color.astype(np.float64)
        if np.any(world > 0):
            add(WORLD, [0], world * 4 * np.pi ** 2 * radius ** 2)
    if not kinds:
        return Emitters(np.zeros(0, np.int8), np.zeros(0, np.int64), np.zeros((0, 3)))
    return Emitters(np.concatenate(kinds), np.concatenate(index), np.concatenate(power))


def _area_light_area(al, i) -> float:
    m = al.matrix[i].astype(np.float64)
    sx, sy = float(al.size[i, 0]), float(al.size[i, 1])
    if int(al.shape[i]) in (0, 2):  # square, disk: size_y follows size
        sy = sx
    a = sx * sy * np.linalg.norm(m[:3, 0]) * np.linalg.norm(m[:3, 1])
    return float(a * (np.pi / 4 if int(al.shape[i]) in (AREA_DISK, AREA_ELLIPSE) else 1.0))


def allot(power: np.ndarray, n_paths: int, rng: np.random.Generator) -> np.ndarray:
    """Systematic sampling of n_paths emitters ∝ mean RGB power: (n_paths,) int64 emitter
    indices, non-decreasing (emitter e gets ⌊N p_e⌋ or ⌈N p_e⌉ paths)."""
    w = np.asarray(power, np.float64).mean(1)
    cdf = np.cumsum(w)
    cdf /= cdf[-1]
    picks = np.searchsorted(cdf, (np.arange(n_paths) + rng.random()) / n_paths, side="right")
    return np.minimum(picks, len(w) - 1)


def _stratified_pairs(picks: np.ndarray, rng: np.random.Generator):
    """Two (N, 2) point sets in [0, 1)², each stratified within every emitter's run of paths:
    a randomly shifted Hammersley set ((rank + ½)/m, radical inverse of rank) per emitter, the
    second set over a shuffled rank (padding: the two are paired at random)."""
    n = len(picks)
    first = np.flatnonzero(np.r_[True, picks[1:] != picks[:-1]])
    counts = np.diff(np.r_[first, n])
    run = np.repeat(np.arange(len(first)), counts)
    rank = np.arange(n) - first[run]
    m = counts[run].astype(np.float64)
    shuffled = np.lexsort((rng.random(n), run))  # path order within each run, at random
    rank2 = np.empty(n, np.int64)
    rank2[shuffled] = rank
    shift = rng.random((len(first), 4))[run]

    def hammersley(r, s):
        return np.mod(np.stack([(r + 0.5) / m, sampling.radical_inverse(r)], 1) + s, 1.0)

    return hammersley(rank, shift[:, :2]), hammersley(rank2, shift[:, 2:])


def emit(scene: Scene, em: Emitters, n_paths: int, centre, radius: float, delta: float,
         rng: np.random.Generator):
    """Start n_paths light paths: (origins (N, 3), directions (N, 3) unit, flux (N, 3) [W]),
    float64, in emitter order. E[Σ flux] = Σ F_e."""
    picks = allot(em.power, n_paths, rng)
    u_pos, u_dir = _stratified_pairs(picks, rng)
    p_e = em.power.mean(1) / em.power.mean(1).sum()
    # each path carries F_e / (N p_e), times a per-path weight w with E[w] = 1
    flux = em.power[picks] / (n_paths * p_e[picks])[:, None]
    origin = np.zeros((n_paths, 3))
    direction = np.zeros((n_paths, 3))
    weight = np.ones(n_paths)
    kind = em.kind[picks]
    idx = em.index[picks]

    sel = np.flatnonzero(kind == POINT)
    if len(sel):
        pl = scene.point_lights
        i = idx[sel]
        cos_o, width = _spot_params(pl, i)
        axis = _unit(pl.direction[i])
        # uniform_cap is equal-area and takes per-path cone cosines (cos θ_o = −1: the whole sphere)
        local = sampling.uniform_cap(u_dir[sel], cos_o)
        z = local[:, 2]
        w = _to_world(local, axis)
        # uniform in the cone (pdf 1/Ω, Ω = 2π(1 − cos θ_o)): w = s(cos θ) · Ω / ∫ s dω
        spot = cos_o > -1.0
        weight[sel] = np.where(spot, _smoothstep_cone(z, cos_o, width) * (1.0 - cos_o)
                               / np.maximum(1.0 - cos_o - 0.5 * width, 1e-300), 1.0)
        # the start point: uniform on the beam's disc, lifted onto the sphere's front hemisphere
        b = sampling.concentric_disk(u_pos[sel])
        lift = np.sqrt(np.maximum(0.0, 1.0 - np.sum(b * b, 1)))
        r = pl.radius[i].astype(np.float64)[:, None]
        origin[sel] = pl.position[i].astype(np.float64) + r * _to_world(np.stack([b[:, 0], b[:, 1], lift], 1), w)
        direction[sel] = w

    sel = np.flatnonzero(kind == AREA)
    if len(sel):
        al = scene.area_lights
        i = idx[sel]
        m = al.matrix[i].astype(np.float64)
        shape = al.shape[i]
        sx = al.size[i, 0].astype(np.float64)
        sy = np.where(np.isin(shape, (0, 2)), sx, al.size[i, 1].astype(np.float64))
        round_ = np.isin(shape, (AREA_DISK, AREA_ELLIPSE))
        local = np.where(round_[:, None], sampling.concentric_disk(u_pos[sel]) * 0.5, u_pos[sel] - 0.5)
        origin[sel] = (m[:, :3, 3] + (local[:, :1] * sx[:, None]) * m[:, :3, 0]
                       + (local[:, 1:2] * sy[:, None]) * m[:, :3, 1])
        direction[sel] = cosine_hemisphere(u_dir[sel], _unit(-m[:, :3, 2]))

    sel = np.flatnonzero(kind == TRIANGLE)
    if len(sel):
        p0, p1, p2, cross = _triangle_geometry(scene, idx[sel])
        pos = sampling.triangle_points(u_pos[sel], p0, p1, p2)
        textured = textures.textured_emission(scene)[scene.material_index[idx[sel]]]
        if np.any(textured):
            # F_e used the material's mean radiance L̄: weight by L(x)/L̄ at the start point x
            # (E over x = the triangle's mean / L̄, so the emitted power is the texture's)
            t_sel = np.flatnonzero(textured)
            s = np.sqrt(u_pos[sel][t_sel, 0])
            b1 = u_pos[sel][t_sel, 1] * s
            tri = idx[sel][t_sel]
            here = textures.emission_color(scene, tri, b1, s - b1)
            mean = textures.mean_emission(scene)[scene.material_index[tri]]
            ratio = np.divide(here, mean, out=np.zeros_like(here), where=mean > 0)
            flux[sel[t_sel]] *= ratio
        # one face or the other with probability ½, the rest of the coordinate for the direction
        front = u_dir[sel, 0] < 0.5
        u = np.stack([np.mod(2.0 * u_dir[sel, 0], 1.0), u_dir[sel, 1]], 1)
        n = _unit(cross) * np.where(front, 1.0, -1.0)[:, None]
        origin[sel] = pos + n * delta
        direction[sel] = cosine_hemisphere(u, n)

    sel = np.flatnonzero(kind == SUN)
    if len(sel):
        sl = scene.sun_lights
        i = idx[sel]
        travel = _unit(sl.direction[i])
        cos_max = np.cos(np.minimum(np.maximum(sl.angle[i].astype(np.float64), 0.0), np.pi) / 2)
        w = _to_world(sampling.uniform_cap(u_dir[sel], cos_max), travel)
        direction[sel] = w
        origin[sel] = _disc_origin(u_pos[sel], w, centre, radius)

    sel = np.flatnonzero(kind == WORLD)
    if len(sel):
        env = _environment(scene)
        if env is None:
            w = sampling.uniform_sphere(u_dir[sel])
        else:
            # the map's importance samples: E_k (Σ_k E_k ≈ ∫ L dω) through the disc, π R² E_k each,
            # scaled as every path of this emitter is (m paths stand for m / (N p_e) of its power)
            toward, e = env.sample(scene, len(sel), rng)
            shuffle = rng.permutation(len(toward))  # its order follows its strata: pair with the disc at random
            toward, e = toward[shuffle], e[shuffle]
            w = np.tile([0.0, 0.0, 1.0], (len(sel), 1))
            w[:len(toward)] = -toward
            f = np.zeros((len(sel), 3))
            f[:len(e)] = e * (np.pi * radius ** 2 * len(sel) / n_paths / p_e[picks[sel]])[:len(e), None]
            flux[sel] = f
        direction[sel] = w
        origin[sel] = _disc_origin(u_pos[sel], w, centre, radius)

    return origin, _unit(direction), flux * weight[:, None]


# -- tracing ---------------------------------------------------------------------------------------

def diffuse_albedo(scene: Scene, tri, b1, b2, cos_in):
    """ρ_d (k, 3) at barycentrics (b1, b2) of triangles ``tri`` for light arriving at |cos θ| =
    cos_in: the Lambert part of the receiver model (``core.brdf``, with the base colour's texture
    where there is one), what a diffuse bounce reflects. Light a glossy lobe would reflect is not
    followed."""
    mats = scene.materials
    mat = scene.material_index[tri]
    if getattr(scene, "uv", None) is not None and len(getattr(scene, "textures", ())):
        from .textures import base_color
        base = np.asarray(base_color(scene, tri, b1, b2), np.float64)
    else:
        base = mats.albedo[mat].astype(np.float64)
    metallic = getattr(mats, "metallic", None)
    if metallic is None:
        return base
    from .brdf import receiver_parameters
    diffuse, _, _ = receiver_parameters(base, metallic[mat], mats.roughness[mat], mats.specular_f0[mat], cos_in,
                                        specular_tint=mats.specular_tint[mat], coat_weight=mats.coat_weight[mat],
                                        coat_roughness=mats.coat_roughness[mat], coat_ior=mats.coat_ior[mat],
                                        coat_tint=mats.coat_tint[mat])
    return np.asarray(diffuse, np.float64)


_diffuse_albedo = diffuse_albedo  # its former name


def trace(scene: Scene, tracer, triangle_index, n_paths: int, bounces: int, clamp: float, delta: float,
          rng: np.random.Generator, stats=None, diagonal: float | None = None) -> VPLs:
    """Trace n_paths light paths for ``bounces`` diffuse bounces and return their VPLs.

    tracer: a ``core.visibility.RayTracer`` over the triangles light can hit (the shadow casters);
    triangle_index: (t_tracer,) int indices mapping its primitive ids to ``scene.triangles``.
    clamp: d_clamp as a fraction of the scene diagonal (``diagonal`` [m], by default
    ``scene.diagonal()``); delta: ray offset [m].
    stats: a RenderStats; gets ``vpl_paths``, ``path_rays`` and ``vpl_dropped`` (the tracer's
    closest-hit rays are moved from ``camera_rays`` to ``path_rays``).
    bounces = 0 or no emitters: no ray at all."""
    bounces = int(bounces)
    triangle_index = np.asarray(triangle_index, np.int64)
    if bounces <= 0 or n_paths <= 0 or not len(triangle_index):
        return VPLs.empty()
    centre, radius = geometry_sphere(scene, triangle_index)
    em = emitters(scene, radius)
    if not len(em.kind):
        return VPLs.empty()
    diagonal = scene.diagonal() if diagonal is None else float(diagonal)
    d2_clamp = np.float32((float(clamp) * diagonal) ** 2)
    origin, direction, flux = emit(scene, em, int(n_paths), centre, radius, delta, rng)
    ok = np.all(np.isfinite(origin), 1) & np.all(np.isfinite(direction), 1) & np.all(np.isfinite(flux), 1)
    dropped = int(np.sum(~ok))
    alive = ok & np.any(flux > 0, 1)
    origin, direction, flux = origin[alive], direction[alive], flux[alive]
    path = np.flatnonzero(alive).astype(np.int64)  # each live path's index among the n_paths started
    flux_ref = flux.max(1)  # Russian roulette keeps a path's flux near what it started with
    verts = scene.vertices.astype(np.float64)
    out_pos, out_nrm, out_int, out_flux, out_bounce, out_path = [], [], [], [], [], []
    rays = 0
    for b in range(1, bounces + 1):
        if not len(origin):
            break
        before = stats.camera_rays if stats is not None else 0
        prim, t, bu, bv = tracer.intersect(origin.astype(np.float32), direction.astype(np.float32))
        rays += len(origin)
        if stats is not None:  # closest-hit rays of light paths are not camera rays
            stats.camera_rays = before
        hit = np.flatnonzero((prim >= 0) & np.isfinite(t))
        if not len(hit):
            break
        tri = triangle_index[prim[hit]]
        corners = scene.triangles[tri]
        p0, p1, p2 = (verts[corners[:, c]] for c in range(3))
        b1 = bu[hit].astype(np.float64)[:, None]
        b2 = bv[hit].astype(np.float64)[:, None]
        pos = (1.0 - b1 - b2) * p0 + b1 * p1 + b2 * p2
        d_in = direction[hit]
        ng = _unit(np.cross(p1 - p0, p2 - p0))
        cos_in = np.sum(ng * d_in, 1)
        n = ng * np.where(cos_in > 0, -1.0, 1.0)[:, None]  # the face the path arrived on
        rho = diffuse_albedo(scene, tri, b1[:, 0], b2[:, 0], np.abs(cos_in))
        phi = flux[hit]
        vpl_pos = pos + n * delta
        intensity = phi * rho / np.pi
        with np.errstate(over="ignore"):
            finite_pos = np.all(np.isfinite(vpl_pos.astype(np.float32)), 1)
        good = np.all(np.isfinite(intensity), 1) & finite_pos & (np.linalg.norm(n, axis=1) > 0.5)
        dropped += int(np.sum(~good & np.any(intensity != 0, 1)))
        keep = good & np.any(intensity > 0, 1) & np.all(intensity >= 0, 1)
        out_pos.append(vpl_pos[keep])
        out_nrm.append(n[keep])
        out_int.append(intensity[keep])
        out_flux.append(phi[keep])
        out_bounce.append(np.full(int(keep.sum()), b, np.int16))
        out_path.append(path[hit][keep])
        if b == bounces:
            break
        # continue: cosine-weighted direction, throughput × ρ_d; Russian roulette after bounce 1
        phi = phi * rho
        q = np.clip(phi.max(1) / flux_ref[hit], 0.0, 1.0)
        q[~(keep & (q > 0))] = 0.0
        go = rng.random(len(hit)) < q
        u = rng.random((len(hit), 2))
        cont = np.flatnonzero(go)
        flux = phi[cont] / q[cont, None]
        flux_ref = flux_ref[hit][cont]
        path = path[hit][cont]
        direction = cosine_hemisphere(u[cont], n[cont])
        origin = vpl_pos[cont]
    if out_pos:
        pos, nrm, inten, phi, bounce, path = (np.concatenate(a) for a in (out_pos, out_nrm, out_int, out_flux,
                                                                            out_bounce, out_path))
    else:
        pos = nrm = inten = phi = np.zeros((0, 3))
        bounce, path = np.zeros(0, np.int16), np.zeros(0, np.int64)
    lights = LightSet.make(ORIENTED, pos, inten, normal=nrm, d2_min=np.full(len(pos), d2_clamp, np.float32))
    if stats is not None:
        stats.vpl_paths += int(n_paths)
        stats.path_rays += rays
        stats.vpl_dropped += dropped
    return VPLs(lights, bounce, phi, int(n_paths), rays, dropped, path)
