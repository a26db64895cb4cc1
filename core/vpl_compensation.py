"""The light the VPL clamp removes, put back: bias compensation after Kollig and Keller 2004
("Illumination in the presence of weak singularities"), docs/architecture.md §4.

A VPL's element at gather point x is f · I · cos θ_l cos θ_x / max(d², d_c²) (``core.vpl``). Where
a VPL is closer than d_c the clamp keeps 1 − max(0, 1 − d²/d_c²) of its unclamped term. In the
limit of many VPLs the light lost at x is an integral over the directions ω of x's hemisphere,

    ΔL(x) = ∫ f(x, ω, ω_o) · L_o(y(ω) → x) · max(0, 1 − |x − y|²/d_c²) · cos θ_x dω,

y(ω) the first surface point x sees along ω and L_o(y → x) the light that the VPLs at y stand for:
y's Lambert reflection (ρ_d/π, the diffuse part VPLs reflect) of the direct light and of the VPLs
of bounce < B (B = ``indirect_bounces``: a VPL of bounce k carries light that bounced k − 1 times
before y). ``ClampCompensation.radiance`` estimates it per gather point with K =
``clamp_compensation`` directions, cosine-weighted about the shading normal and stratified per
gather point (an nx × ny jittered grid):

    ΔL(x) ≈ (1/K) Σ_k π f(x, ω_k) L_o(y_k) (1 − t_k²/d_c²),

with one closest-hit ray of length d_c per direction (a farther hit adds nothing, so the rays are
short and most of them find nothing away from corners and contacts) against the surfaces light
paths hit (the shadow casters), and L_o(y_k) for the hits only, by brute force (``core.matrix``)
over the light set above, or where it has more than ``SUBSET_LIGHTS`` = S lights over at most S
of them drawn afresh for each group of ``SUBSET_GROUP`` hits (``light_subset``: the brightest as
they are, the others systematically ∝ luminance and reweighted, each analytic emitter's drawn
samples its own ratio estimator, so an unoccluded emitter's light stays exact; the groups' errors
are independent and average out over the image). The estimate is unbiased given the VPLs (up to
the ratio estimator's own bias in a subset's penumbrae), so brute force plus ΔL converges to the
unclamped light, Cycles', as ``vpl_count`` grows.
Not recursive: for B ≥ 2 the VPLs that light y are themselves clamped there (a second-order loss).

Where no surface is within d_c of a gather point ΔL is exactly 0 and the image is the uncompensated
one. It is an additive per-gather-point term, so it works after every solver's solve, in chunks of
``POINT_CHUNK`` gather points (K rays each). Its random numbers come from their own stream per pass
(``core.streams.compensation_rng``), drawn on the main thread in a fixed order: the same image at
any thread count. Cost: K · m closest-hit rays of length d_c per pass, plus at most
min(S, |lights at y|) shadow rays per hit (``RenderStats.compensation_rays``, ``compensation_points``).
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from . import sampling
from .brdf import lobe_terms
from .gather import GatherPoints
from .lights import LightSet
from .matrix import shade_sum_tasks
from .vpl import VPLs, cosine_hemisphere, diffuse_albedo

POINT_CHUNK = 1 << 15  # gather points per chunk: K closest-hit rays each, bounded temporaries
SUBSET_LIGHTS = 256  # lights that shade a secondary point, at most (an unbiased subset of larger light sets)
SUBSET_GROUP = 1024  # secondary points that share one subset (each group draws its own: errors average out);
# 1024 × S = 2¹⁸ elements, so each group's shadow rays reach Embree in large batches


def luminance(rgb) -> np.ndarray:
    return np.asarray(rgb, np.float64) @ np.array([0.2126, 0.7152, 0.0722])


def secondary_lights(direct: LightSet, vpls: VPLs, bounces: int) -> LightSet:
    """What lights the secondary points y: the direct light set and the VPLs of bounce <
    ``bounces`` (none for one bounce)."""
    lower = np.flatnonzero(vpls.bounce < int(bounces)) if len(vpls.bounce) else np.zeros(0, np.int64)
    if not len(lower):
        return direct
    return LightSet.concatenate([direct, vpls.lights.subset(lower)])


def _emitter_by_emitter(emitter) -> bool:
    """Whether the analytic emitters' samples (ids ``emitter`` ≥ 0, (n,)) come in increasing ids,
    each emitter's as one contiguous run of lights."""
    idx = np.flatnonzero(emitter >= 0)
    ids = emitter[idx]
    if np.any(np.diff(ids) < 0):
        return False
    _, first, count = np.unique(ids, return_index=True, return_counts=True)
    return bool(np.all(idx[first + count - 1] - idx[first] == count - 1))


def light_subset(lights: LightSet, rng: np.random.Generator, limit: int | None = None) -> LightSet:
    """``lights`` itself when it has at most ``limit`` lights; otherwise an unbiased subset of at most
    ``limit``: the lights bright enough to be drawn whatever the offset (luminance ≥ the rest's sum
    over the draws left) as they are, and the others by systematic sampling ∝ the luminance of their
    intensity (one uniform number), each distinct light once with its intensity × (its draws)/(r ·
    p_j), r the draws left. limit: None = ``SUBSET_LIGHTS``.

    The drawn samples of each analytic emitter (``core.analytic``) become that emitter's own sample
    table, their D_e weights the luminance of their scaled intensity divided by q_e, the chance
    that the emitter has a light in the subset at all: so c_e =
    U_e/D_e is the ratio over the drawn samples, and unoccluded they sum to U_e/q_e — to U_e exactly
    where the emitter is always drawn, and to U_e in expectation otherwise. (With the table's own
    D_e instead a subset would be unbiased but as noisy as the few samples that dominate D_e near
    the emitter.)"""
    limit = SUBSET_LIGHTS if limit is None else int(limit)
    if len(lights) <= limit:
        return lights
    w = np.maximum(luminance(lights.intensity), 0.0)
    if not w.sum() > 0:
        return lights
    # lights that would be drawn at least once whatever the offset are taken as they are (weight 1)
    certain = np.zeros(len(w), bool)
    for _ in range(16):
        rest, rest_total = limit - int(certain.sum()), w[~certain].sum()
        new = ~certain & (w * rest >= rest_total)
        if rest <= 0 or not np.any(new):
            break
        certain |= new
    rest, rest_total = limit - int(certain.sum()), w[~certain].sum()
    weight = np.zeros(len(w))
    weight[certain] = 1.0
    if rest > 0 and rest_total > 0:
        others = np.flatnonzero(~certain)
        cdf = np.cumsum(w[others]) / rest_total
        drawn = others[np.minimum(np.searchsorted(cdf, (np.arange(rest) + rng.random()) / rest, side="right"),
                                  len(others) - 1)]
        drawn, draws = np.unique(drawn, return_counts=True)
        weight[drawn] = draws * rest_total / (rest * w[drawn])
    picks = np.flatnonzero(weight > 0)
    sub = lights.subset(picks)
    sub.intensity = sub.intensity * weight[picks][:, None]
    em = lights.emitters
    if em is None or not np.any(sub.emitter >= 0) or not _emitter_by_emitter(lights.emitter):
        return sub  # not emitter by emitter: the table's own D_e (still unbiased)
    # q_e: 1 with a certain sample, else its uncertain samples' chance of a draw (one run of the CDF)
    own = lights.emitter >= 0
    share = np.bincount(lights.emitter[own & ~certain], weights=w[own & ~certain], minlength=len(em.kind))
    q = np.minimum(1.0, rest * share / rest_total) if rest > 0 and rest_total > 0 else np.zeros(len(em.kind))
    q[np.unique(lights.emitter[own & certain])] = 1.0
    analytic = np.flatnonzero(sub.emitter >= 0)
    ids = sub.emitter[analytic]
    table = sub.subset(analytic)
    start = np.concatenate([[0], np.cumsum(np.bincount(ids, minlength=len(em.kind)))]).astype(np.int64)
    sub.emitters = dataclasses.replace(em, samples=table, start=start,
                                       weight=luminance(table.intensity) / np.maximum(q[ids], 1e-300))
    return sub


@dataclass
class ClampCompensation:
    """The compensation of one render (``build``), applied per pass (``radiance``).

    scene: the core Scene; tracer: the shadow casters' RayTracer (what light paths hit);
    triangle_index: (t,) int64 scene triangle of each of its primitives; lights: what lights the
    secondary points (``secondary_lights``); d_clamp: the VPL clamp distance [m]; delta: ray offset
    [m]; rays: K, directions per gather point; stats: RenderStats or None."""
    scene: object
    tracer: object
    triangle_index: np.ndarray
    lights: LightSet
    d_clamp: float
    delta: float
    rays: int
    stats: object = None

    @staticmethod
    def build(scene, direct: LightSet, vpls: VPLs, bounces: int, rays: int, clamp: float, diagonal: float,
              tracer, triangle_index, delta: float, stats=None):
        """The compensation, or None where it is 0 by construction: no bounce, K = 0, no clamp
        (d_c = clamp · diagonal = 0), no VPL or no light."""
        d_clamp = float(clamp) * float(diagonal)
        if int(bounces) <= 0 or int(rays) <= 0 or not d_clamp > 0 or not len(vpls.lights) or not len(direct):
            return None
        return ClampCompensation(scene, tracer, np.asarray(triangle_index, np.int64),
                                 secondary_lights(direct, vpls, bounces), d_clamp, float(delta), int(rays), stats)

    def radiance(self, gp: GatherPoints, rng: np.random.Generator, progress=None) -> np.ndarray:
        """ΔL (m, 3) float64 [W/(m²·sr)] at every gather point of ``gp`` (0 where no surface is
        within d_c). rng: this pass's stream; progress(fraction in [0, 1], message) or None."""
        out = np.zeros((len(gp), 3))
        reflects = np.flatnonzero(np.any(gp.albedo > 0, 1) | np.any(gp.f0 > 0, 1))
        chunks = range(0, len(reflects), POINT_CHUNK)
        for k, a in enumerate(chunks):
            if progress is not None:
                progress(k / len(chunks), "Clamp compensation")
            self._chunk(gp, reflects[a:a + POINT_CHUNK], rng, out)
        if progress is not None:
            progress(1.0, "Clamp compensation")
        out[~np.isfinite(out)] = 0.0
        return out

    def _chunk(self, gp: GatherPoints, idx, rng, out):
        K = self.rays
        nx, ny = sampling.grid_shape(K)
        cell = np.arange(K)
        # stratified per gather point: direction k in cell k of an nx × ny grid (K ≤ nx·ny)
        u = (np.stack([cell % nx, cell // nx], 1)[None] + rng.random((len(idx), K, 2))) / np.array([nx, ny])
        owner = np.repeat(idx, K)
        n = gp.normal[owner].astype(np.float64)
        ng = gp.offset_normal[owner].astype(np.float64)
        d = cosine_hemisphere(u.reshape(-1, 2), n)
        up = np.flatnonzero(np.sum(d * ng, 1) > 0)  # below the geometric surface: no light arrives
        owner, d, ng = owner[up], d[up], ng[up]
        origin = gp.position[owner].astype(np.float64) + ng * self.delta
        stats = self.stats
        before = stats.camera_rays if stats is not None else 0
        prim, t, bu, bv = self.tracer.intersect(origin.astype(np.float32), d.astype(np.float32),
                                                tfar=np.full(len(d), self.d_clamp, np.float32))
        if stats is not None:  # short closest-hit rays of the compensation, not camera rays
            stats.camera_rays = before
            stats.compensation_rays += len(d)
        hit = np.flatnonzero((prim >= 0) & (t < self.d_clamp))
        if not len(hit):
            return
        scene = self.scene
        tri = self.triangle_index[prim[hit]]
        verts = scene.vertices.astype(np.float64)
        corners = scene.triangles[tri]
        p0, p1, p2 = (verts[corners[:, c]] for c in range(3))
        b1 = bu[hit].astype(np.float64)
        b2 = bv[hit].astype(np.float64)
        y = (1.0 - b1 - b2)[:, None] * p0 + b1[:, None] * p1 + b2[:, None] * p2
        face = np.cross(p1 - p0, p2 - p0)
        face /= np.maximum(np.linalg.norm(face, axis=1, keepdims=True), 1e-300)
        d_in = d[hit]
        cos_in = np.sum(face * d_in, 1)
        n_y = face * np.where(cos_in > 0, -1.0, 1.0)[:, None]  # the face x sees, as a VPL there would
        rho = diffuse_albedo(scene, tri, b1, b2, np.abs(cos_in))
        lit = np.flatnonzero(np.any(rho > 0, 1) & np.all(np.isfinite(rho), 1))
        if not len(lit):
            return
        hit, y, n_y, rho, d_in = hit[lit], y[lit], n_y[lit], rho[lit], d_in[lit]
        f32 = np.float32
        secondary = GatherPoints(y.astype(f32), n_y.astype(f32), n_y.astype(f32), rho.astype(f32),
                                 np.zeros(len(y), np.int64), 1.0, n_y.astype(f32))
        if stats is not None:
            stats.compensation_points += len(y)
        # ρ_d/π × irradiance at y: over all the lights, or each group of points over its own subset
        if len(self.lights) <= SUBSET_LIGHTS:
            tasks = [(None, self.lights)]
        else:
            tasks = [(np.arange(a, min(a + SUBSET_GROUP, len(y))), light_subset(self.lights, rng))
                     for a in range(0, len(y), SUBSET_GROUP)]
        L_y = shade_sum_tasks(secondary, tasks, self.tracer, self.delta, stats)
        # f(x, ω) of the gather point's full BRDF (the VPLs' elements use it): lobe_terms with g = 1
        who = owner[hit]
        ones = np.ones((len(who), 1), np.float32)
        w = tuple(d_in[:, a:a + 1].astype(np.float32) for a in range(3))
        f = np.zeros((len(who), 3))
        for weight, colour in lobe_terms(ones, w, ones, gp.normal[who], gp.view[who],
                                         gp.albedo[who].astype(np.float64), gp.f0[who].astype(np.float64),
                                         gp.alpha[who]):
            f += weight.astype(np.float64) * colour
        tt = t[hit].astype(np.float64)
        share = np.maximum(0.0, 1.0 - tt * tt / self.d_clamp ** 2)
        contrib = np.pi * f * L_y * (share / K)[:, None]
        contrib[~np.isfinite(contrib)] = 0.0
        np.add.at(out, who, contrib)
