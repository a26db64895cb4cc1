"""The render pipeline: Scene → light set → gather points → solver → image and passes.

``render(scene, settings)`` is what the Blender engine, the demo, benchmarks and tests call.
"""
from __future__ import annotations

import dataclasses
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from . import adaptive as adaptive_mask
from . import geometry, mrcs, vpl, vpl_compensation
from .error_estimate import ErrorEstimate
from .errors import RenderCancelled, SceneError
from .gather import PixelPattern, gather, render_window
from .lights import LightSet, build_light_set, emissive_triangles, has_sampled_emitters
from .matrix import PREVIEW_SECONDS
from .scene import Scene
from .settings import RenderSettings
from .solve_context import SolveContext
from .solvers import REFERENCE_SOLVER, SOLVERS
from .stats import RenderStats
from .streams import Streams, compensation_rng, light_pass_rng, vpl_pass_rng
from .visibility import RayTracer

__all__ = ["render", "RenderOutput", "RenderCancelled", "SceneError", "ray_offset", "clean_geometry"]

# ray offsets and segment shortening: this many float32 rounding steps (2^-23, relative) at the largest
# coordinate of the scene's bounding box (docs/architecture.md §7)
RAY_OFFSET_ULPS = 32
PASS_SAMPLES = 1  # gather points per pixel in one pass (one solve); memory is one pass's


@dataclass
class RenderOutput:
    """The rendered window (w × h pixels, row 0 at the bottom).

    combined: (h, w, 4) float32 linear RGBA; depth: (h, w) float32 camera Z [m], 1e10 background;
    normal: (h, w, 3) float32 world shading normal; window: (x0, y0, w, h) in the full frame."""
    combined: np.ndarray
    depth: np.ndarray
    normal: np.ndarray
    window: tuple
    stats: RenderStats
    warnings: list = field(default_factory=list)


def ray_offset(scene: Scene, triangles=None) -> float:
    """Ray origin offset and segment shortening δ [m], tied to the scene's bounding box (of the
    triangles kept, ``triangles``, see ``Scene.bounds``): RAY_OFFSET_ULPS float32 rounding steps
    at its largest absolute coordinate M, δ = 32 · 2⁻²³ · M ≈ 3.8e-6 · M (≥ 1.1e-6 · D, since
    M ≥ D / (2√3)). That is the least offset the float32 gather points, light samples and Embree's
    own rounding cannot undercut anywhere in the box; every occluder nearer a receiver than δ is
    missed, so δ is no larger (a fixed fraction 1e-5 of D let sunlight through crossing leaves
    under a 200 m ground: docs/benchmarks.md, 'Brute force against Cycles')."""
    lo, hi = scene.bounds(triangles)
    largest = max(float(np.max(np.abs(lo))), float(np.max(np.abs(hi))), 1e-6)
    return RAY_OFFSET_ULPS * 2.0 ** -23 * largest


def clean_geometry(scene: Scene, warnings: list) -> np.ndarray:
    """Indices (k,) int64 of usable triangles by core.geometry's one rule (valid indices, finite
    vertices, an area that does not vanish against the triangle's own longest edge). Problems are
    appended to ``warnings`` as one counted message each."""
    return geometry.usable_triangles(scene.vertices, scene.triangles, warnings)


def _check(scene: Scene, settings: RenderSettings):
    problems = settings.validate()
    if problems:
        raise SceneError("Invalid RowCol settings: " + "; ".join(problems))
    if scene.camera is None:
        raise SceneError("The scene has no active camera: add a camera and set it as the scene camera")
    if not np.all(np.isfinite(scene.camera.matrix)) or not np.all(np.isfinite(scene.camera.viewplane)):
        raise SceneError("The camera transform or lens is not finite")
    w, h = scene.resolution
    if w < 1 or h < 1 or w * h > 1 << 28:
        raise SceneError(f"Resolution {w}×{h} is outside what RowCol renders (1 to 2^28 pixels)")
    vp = scene.camera.viewplane
    if not (vp[1] > vp[0] and vp[3] > vp[2]):
        raise SceneError("The camera's view plane is empty (zero focal length or sensor?)")
    win = render_window(scene)
    if win.pixels == 0:
        raise SceneError("The render border is empty: enlarge it or disable it")


def _cheaper_solver(solver: str, settings: RenderSettings, n_lights: int, stats: RenderStats,
                    points: int | None = None) -> str:
    """Brute force when it casts no more rays than the chosen solver would (docs/architecture.md §6):
    at or below the solver's registered budget. points: the gather points of an adaptive pass
    (``core.adaptive``; None otherwise): there brute force also takes over where its points × lights
    rays are no more than the solver's rows × lights + budget × points (its rows' setting, rows or
    slices: a pass at a few pixels would spend its rays on rows)."""
    info = SOLVERS[solver]
    budget = info.budget(settings) if info.budget is not None else None
    if budget is not None and n_lights <= budget:
        stats.skip(f"{n_lights} lights ≤ the {solver} budget of {budget}: brute force is exact and no dearer")
        return REFERENCE_SOLVER
    if budget is not None and points is not None:
        rows = int(getattr(settings, info.row_setting, 0)) if info.row_setting else 0
        if points * n_lights <= rows * n_lights + budget * points:
            stats.skip(f"adaptive passes of ≤ {points} gather points: brute force is exact and no dearer than "
                       f"{solver}")
            return REFERENCE_SOLVER
    return solver


def _with_vpls(scene: Scene, settings: RenderSettings, lights: LightSet, tracer, tracer_triangles, delta: float,
               diagonal: float, rng, stats: RenderStats, say) -> tuple[LightSet, vpl.VPLs]:
    """The direct light set with the VPLs of indirect light appended (docs/architecture.md §4), so every solver
    clusters and shades them together, and the VPLs; no light path at all without indirect bounces (§6).
    rng: the pass's light-path stream (``streams.vpl_pass_rng``); ``pass_vpl_paths`` paths are traced."""
    if settings.indirect_bounces <= 0:
        stats.skip("indirect bounces = 0: no light paths traced")
        return lights, vpl.VPLs.empty()
    if not len(lights):
        stats.skip("no emitters: no light paths traced")
        return lights, vpl.VPLs.empty()
    say(0.0, "Light paths")
    with stats.phase("vpl"):
        v = vpl.trace(scene, tracer, tracer_triangles, pass_vpl_paths(settings), settings.indirect_bounces,
                      settings.clamp, delta, rng, stats, diagonal)
    if not stats.vpls:
        stats.vpls = len(v.lights)  # the first pass's (every pass draws as many paths)
    return LightSet.concatenate([lights, v.lights]), v


def pass_vpl_paths(settings: RenderSettings) -> int:
    """The light paths each pixel-sample pass traces: ``vpl_count``, in every pass. Each pass draws
    its own (``streams.vpl_pass_rng``), so the VPLs' noise falls as 1/√passes like the rest of the
    pixel samples' (issue 11; docs/benchmarks.md compares this with vpl_count/passes per pass)."""
    return int(settings.vpl_count)


def pass_light_set(scene: Scene, settings: RenderSettings, first_sample: int, cache: dict) -> LightSet:
    """The direct light set of the pass whose first pixel sample is ``first_sample``: its own draw of
    every sampled emitter (``streams.light_pass_rng``), so that the discretisation of area, mesh,
    sphere, sun-disc and world samples changes from pass to pass and averages out over the pixel
    samples as noise instead of steps (issue 11, part 4); the first pass's is the render's own.
    cache: ``build_light_set``'s, shared by the passes of one render."""
    return build_light_set(scene, settings.light_budget, light_pass_rng(settings.seed, first_sample),
                           settings.environment_lights, cache=cache)


CATCHER_LAYERS = 14  # compose's layers with shadow catchers: matte RGB, alpha, catcher share, full, free, behind


def compose(film, gp, radiance, unshadowed=None) -> tuple[np.ndarray, int]:
    """The window's image from the film and per-gather-point radiance (m, 3) [W/(m²·sr)], and the
    number of non-finite values that were set to 0.

    Without shadow catchers (``film.catcher`` None) the image is the (h, w, 4) float32 RGBA.
    With them it is (h, w, CATCHER_LAYERS) float32 linear layers, which sum over passes like the
    RGBA does and which :func:`finish_film` turns into the RGBA: 0–2 the matte (everything but the
    catchers' own shading), 3 Cycles' combined alpha (catchers opaque), 4 the share of samples on
    a catcher, 5–7 the catchers' radiance as rendered (all shadows), 8–10 the same with only
    catchers casting shadows (``unshadowed``: (m_c, 3) for the gather points ``film.catcher``; None
    = not known yet, as in previews: taken as unshadowed, so no shadow shows), 11–13 the world
    behind the samples that missed or hit a catcher (opaque film; 0 with a transparent one)."""
    rgb = film.radiance.copy()
    win = film.window
    shape = (win.height, win.width)
    if film.catcher is None:
        np.add.at(rgb, gp.pixel, radiance * gp.weight)
        bad = ~np.isfinite(rgb)
        rgb[bad] = 0.0
        combined = np.empty(shape + (4,), np.float32)
        combined[..., :3] = rgb.reshape(*shape, 3)
        combined[..., 3] = film.alpha.reshape(shape)
        return combined, int(bad.sum())
    on = np.zeros(len(gp), bool)
    on[film.catcher] = True
    weight = np.broadcast_to(np.asarray(gp.weight, np.float64), (len(gp),))[:, None]
    np.add.at(rgb, gp.pixel[~on], radiance[~on] * weight[~on])
    full = film.catcher_emission.copy()
    np.add.at(full, gp.pixel[on], radiance[on] * weight[on])
    free = full.copy() if unshadowed is None else film.catcher_emission.copy()
    if unshadowed is not None:
        np.add.at(free, gp.pixel[film.catcher], unshadowed * weight[film.catcher])
    behind = film.background if film.background is not None else np.zeros_like(rgb)
    layers = np.concatenate([rgb, film.alpha[:, None], film.catcher_coverage[:, None], full, free, behind], 1)
    bad = ~np.isfinite(layers)
    layers[bad] = 0.0
    return layers.reshape(*shape, CATCHER_LAYERS).astype(np.float32), int(bad.sum())


def finish_film(image: np.ndarray, film_transparent: bool) -> np.ndarray:
    """(h, w, 4) float32 RGBA of a composed image (:func:`compose`'s, or a sum of them over passes,
    or a multiple of that sum): the RGBA itself, or from shadow-catcher layers the Combined pass as
    Cycles writes it when the Shadow Catcher pass is off (its approximate shadow catcher). Per
    pixel, with ratio = full / free per channel (1 where free is 0 or no sample hit a catcher),
    α the combined alpha and α_m = α − the catchers' share (the matte's alpha):

        shadow = (1 − α) + α · ratio,   a = (1 − α_m) · (1 − clamp(mean(shadow), 0, 1)) + α_m,

    RGBA = (matte, a) with a transparent film, so that over a plate P it gives matte + P · (1 − a):
    the plate darkened by the shadowed / unshadowed light ratio; with an opaque film
    (matte + behind · (1 − a), 1), the world behind the catcher darkened the same way."""
    image = np.asarray(image)
    if image.shape[-1] == 4:
        return image.astype(np.float32)
    layers = image.astype(np.float64)
    matte, alpha, share = layers[..., 0:3], layers[..., 3], layers[..., 4]
    full, free, behind = layers[..., 5:8], layers[..., 8:11], layers[..., 11:14]
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(free != 0, full / np.where(free != 0, free, 1.0), 1.0)
    ratio = np.where((share > 0)[..., None], ratio, 1.0)
    a_c = np.clip(alpha, 0.0, 1.0)[..., None]
    shadow = (1.0 - a_c) + a_c * ratio
    a_m = np.clip(alpha - share, 0.0, 1.0)
    a = (1.0 - a_m) * (1.0 - np.clip(np.mean(shadow, -1), 0.0, 1.0)) + a_m
    out = np.empty(layers.shape[:-1] + (4,), np.float32)
    if film_transparent:
        out[..., :3] = matte
        out[..., 3] = a
    else:
        out[..., :3] = matte + behind * (1.0 - a)[..., None]
        out[..., 3] = 1.0
    return np.nan_to_num(out, nan=0.0, posinf=0.0, neginf=0.0)


def _unshadowed(gp, film, lights, tracer, delta, diagonal, settings, stats) -> np.ndarray | None:
    """Radiance (m_c, 3) float64 [W/(m²·sr)] of the gather points on shadow catchers
    (``film.catcher``) with only the catchers casting shadows (``tracer``: the shadow-casting
    catchers' triangles), what Cycles' shadow-catcher pass holds: the same solver (or brute force
    when no dearer) on those points alone, over ``lights`` (the direct light set: a catcher sees
    no light bounced off the objects it does not see), with the streams of the render's seed
    afresh; None without catchers."""
    if film.catcher is None:
        return None
    if not len(film.catcher) or not len(lights):
        return np.zeros((len(film.catcher), 3))
    solver = _cheaper_solver(settings.solver, settings, len(lights), stats)
    ctx = SolveContext(gp=gp.subset(film.catcher), window=film.window, lights=lights, tracer=tracer, delta=delta,
                       scale=diagonal, settings=settings, streams=Streams.from_seed(settings.seed), stats=None)
    return np.asarray(SOLVERS[solver].solve(ctx).radiance, np.float64)


def _adaptive_settings(settings: RenderSettings, res) -> RenderSettings | None:
    """The settings of the adaptive passes (core/adaptive.py) after an AUTO pass 0 whose result is
    ``res``: the solver AUTO kept there with the budget of its last refinement of that solver, or
    brute force where AUTO made the pass exact, so that a pass at a few pixels does not refine (pilot,
    held-out pixels, a refinement or two) all over again; None (AUTO again) for another solver or
    when AUTO did not get as far as a refinement."""
    if settings.solver != "AUTO" or not hasattr(res, "refinements"):
        return None
    if res.exact or res.solver == REFERENCE_SOLVER:
        return dataclasses.replace(settings, solver=REFERENCE_SOLVER)
    last = [r for r in res.refinements if r.solver == res.solver]
    if res.solver not in SOLVERS or not last:
        return None
    budget = {k: (int(v) if isinstance(getattr(settings, k), int) else float(v)) for k, v in last[-1].budget.items()
              if hasattr(settings, k)}
    return dataclasses.replace(settings, solver=res.solver, **budget)


def _kept_clustering(settings: RenderSettings, masked_settings: RenderSettings | None, res):
    """The clustering the adaptive passes shade from (``mrcs.columns``; core/adaptive.py), or None
    (each pass solves on its own): an MRCS pass 0's, or the last MRCS refinement's of an AUTO pass 0
    that kept MRCS (``_adaptive_settings``), with REUSE_FIRST_PASS_CLUSTERING. Lightcuts, LightSlice
    and visibility clustering pass 0s keep nothing: their adaptive passes solve again."""
    if not adaptive_mask.REUSE_FIRST_PASS_CLUSTERING or res is None:
        return None
    solver = masked_settings.solver if masked_settings is not None else settings.solver
    if solver != "MRCS" or settings.solver not in ("MRCS", "AUTO"):
        return None
    return getattr(res, "clustering", None)


class SamplePasses(Sequence):
    """The passes of N samples, PASS_SAMPLES (k) per pass: pass i is the range of sample indices
    k·i … min(k·(i + 1), N) − 1. A lazy sequence, so even 2²⁴ samples cost nothing to list."""

    def __init__(self, samples: int, per_pass: int):
        self.samples, self.per_pass = max(1, int(samples)), max(1, int(per_pass))

    def __len__(self) -> int:
        return -(-self.samples // self.per_pass)

    def __getitem__(self, i):
        if isinstance(i, slice):
            return [self[j] for j in range(*i.indices(len(self)))]
        if i < 0:
            i += len(self)
        if not 0 <= i < len(self):
            raise IndexError(i)
        return range(i * self.per_pass, min((i + 1) * self.per_pass, self.samples))


def sample_passes(pixel_samples: int) -> SamplePasses:
    """The passes a render of ``pixel_samples`` gather points per pixel traces, each a range of
    sample indices: PASS_SAMPLES per pass, each pass a full solve of its own gather points, so a
    render holds one pass's gather points whatever the sample count."""
    return SamplePasses(pixel_samples, PASS_SAMPLES)


def _solve_pass(gp, film, lights, tracer, delta, diagonal, settings, streams, stats, progress, preview, solve=None,
                light_ids=None, masked=False):
    """One pass's solve: (radiance (m, 3) float64 per gather point, the solver that ran or None when
    there was nothing to solve, its warnings, its result or None). solve(ctx): replaces the chosen
    solver (not brute force where that is no dearer); light_ids: the lights' identities
    (``vpl.light_identities``) for the solve context; masked: an adaptive pass at some of the pixels
    (brute force where that is no dearer for its gather points, ``_cheaper_solver``)."""
    if not len(lights) or not len(gp):
        stats.skip("no lights or no lit surfaces: nothing to solve")
        return np.zeros((len(gp), 3)), None, [], None
    solver = _cheaper_solver(settings.solver, settings, len(lights), stats, len(gp) if masked else None)
    ctx = SolveContext(gp=gp, window=film.window, lights=lights, tracer=tracer, delta=delta, scale=diagonal,
                       settings=settings, streams=streams, stats=stats, progress=progress, preview=preview,
                       film=film, light_ids=light_ids)
    if solve is not None and solver != REFERENCE_SOLVER:
        res = solve(ctx)
    else:
        res = SOLVERS[solver].solve(ctx)
        stats.clusterings += solver != REFERENCE_SOLVER  # every other solver clusters once per solve
    stats.structure = SOLVERS[solver].structure
    return res.radiance, solver, list(res.warnings), res


def render(scene: Scene, settings: RenderSettings | None = None, progress=None, cancelled=None,
           image=None, solve=None, passes=None) -> RenderOutput:
    """Render ``scene`` with ``settings``.

    progress(fraction in [0, 1], message) is called between phases and ray batches;
    cancelled() → True stops the render with RenderCancelled (polled before every ray batch);
    image(combined (h, w, 4) float32) receives intermediate images: the background as soon as the
    first camera rays are traced, then the partial sums of each pass's final shading and the image
    after each pass, about once a second (each as bright as the finished image).
    The ``pixel_samples`` (N) gather points per pixel are traced in passes (:func:`sample_passes`),
    each pass a full solve of its own gather points through the pixel filter into the image, so
    memory is one pass's whatever N; cancelled() is also polled between passes.
    solve(ctx, pass_index) → SolveResult replaces the chosen solver in every pass it would solve (not
    where brute force is no dearer): a tensor chunk's shared clustering (``core.tensor``); a result
    whose ``rows_only`` is True (the chunk's rows, no image) gets no error estimate, clamp
    compensation or shadow catchers' light. passes: the
    pass indices to trace (None: all); the image then holds only their share (``core.tensor`` samples
    a chunk's rows one pass at a time).
    Raises SceneError with a user-facing message for unrenderable input."""
    settings = settings or RenderSettings()
    _check(scene, settings)
    stats = RenderStats()
    warnings: list[str] = []
    streams = Streams.from_seed(settings.seed)

    def say(f, msg):
        if progress is not None:
            progress(float(min(max(f, 0.0), 1.0)), msg)

    with stats.phase("setup"):
        keep = clean_geometry(scene, warnings)
        if not len(keep):
            warnings.append("The scene has no renderable geometry: only the world background is rendered")
        tris = scene.triangles[keep]
        shadow_tris = tris[scene.casts_shadow[keep]]
        cam_sel = keep[scene.camera_visible[keep]]
    with stats.phase("lights"):
        light_cache: dict = {}  # what the passes' light sets share (an environment's irradiance tables)
        lights = build_light_set(scene, settings.light_budget, streams.lights, settings.environment_lights,
                                 cache=light_cache)
        stats.lights = len(lights)
        stats.light_budget, stats.budgets = int(settings.light_budget), tuple(lights.budgets)
        if not len(lights):
            lit = len(emissive_triangles(scene)) > 0
            warnings.append("The scene has no light sources (no lights with power, no emissive "
                            "materials, black world)" + ("" if lit else ": the image is black"))
    with stats.phase("setup"):
        # the box of the kept triangles: skipped ones and loose vertices must not move the epsilons
        diagonal = scene.diagonal(keep)
        delta = ray_offset(scene, keep)
        shadow = RayTracer(scene.vertices, shadow_tris, settings.threads, settings.chunk_rays, cancelled, stats)
        cam_tracer = RayTracer(scene.vertices, scene.triangles[cam_sel], settings.threads, settings.chunk_rays,
                               cancelled, stats, pool=shadow.pool, clock=shadow.clock)
        # shadow catchers' unshadowed light: the direct lights, with only the catchers casting shadows
        direct_lights, catcher_tracer = lights, None
        if np.any(scene.shadow_catcher[keep]):
            casters = tris[scene.casts_shadow[keep] & scene.shadow_catcher[keep]]
            catcher_tracer = RayTracer(scene.vertices, casters, settings.threads, settings.chunk_rays, cancelled,
                                       stats if len(casters) else None, pool=shadow.pool, clock=shadow.clock)
    try:
        n = settings.pixel_samples
        passes_only = None if passes is None else set(passes)
        passes = sample_passes(n)
        path_casters = keep[scene.casts_shadow[keep]]  # what light paths hit (scene triangle indices)

        def pass_indirect(first_sample, direct, say_pass):
            """(the pass's light set, its VPLs, its clamp compensation or None): the light paths of the
            pass whose first sample is ``first_sample``, drawn from its own stream (the first pass's is
            the ``vpl`` stream: a one-sample render keeps its image), appended to its direct lights
            ``direct``, and the light the VPL clamp removes, put back after the pass's solve
            (core/vpl_compensation.py) from these VPLs."""
            with_vpls, v = _with_vpls(scene, settings, direct, shadow, path_casters, delta, diagonal,
                                      vpl_pass_rng(settings.seed, first_sample), stats, say_pass)
            comp = vpl_compensation.ClampCompensation.build(
                scene, direct, v, settings.indirect_bounces, settings.clamp_compensation, settings.clamp,
                diagonal, shadow, path_casters, delta, stats)
            return with_vpls, v, comp

        redraw = has_sampled_emitters(scene)  # else every pass's draw would be the same light set
        stats.pixel_samples, stats.passes = n, len(passes)
        win = render_window(scene)
        with stats.phase("gather"):
            pattern = PixelPattern(n, win.pixels, scene.filter_width, streams.pixels)
        total = depth = normal = None  # the passes' images summed (h, w, 4) float64; nearest Z; normal sum
        # adaptive pixel samples (core/adaptive.py): pass 0 everywhere, the later passes at ``extra`` only
        adaptive = bool(settings.adaptive_samples) and len(passes) > 1 and passes_only is None
        count = extra = None  # adaptive: (p,) samples per window pixel so far; (k,) the later passes' pixels
        first_lights = None  # adaptive: pass 0's (direct lights, all lights, VPLs, compensation)
        masked_settings = None  # adaptive after an AUTO pass 0: the solver and budget AUTO reached there
        kept = None  # adaptive: pass 0's MRCS clustering, which the later passes shade from (mrcs.columns)
        stats.adaptive = adaptive
        estimate = ErrorEstimate(win.width, streams.estimate)  # held-out pixels (core/error_estimate.py)
        pass_warnings: list[str] = []
        solver, done, shown = "NONE", 0, time.perf_counter()
        for k, samples in enumerate(passes):
            if passes_only is not None and k not in passes_only:
                continue
            if k:
                shadow.check_cancel()  # Esc between passes, before the next camera rays
            if adaptive and k and not len(extra):
                break  # no pixel wants more samples
            label = "" if len(passes) == 1 else f"Sample {samples[-1] + 1}/{n}: "
            lo, hi = k / len(passes), (k + 1) / len(passes)  # this pass's share of the progress
            reuse = adaptive and k > 0 and adaptive_mask.REUSE_FIRST_PASS_LIGHTS
            if reuse:  # an adaptive pass: pass 0's light set, light paths and compensation (core/adaptive.py)
                pass_direct, pass_lights, pass_vpls, pass_compensation = first_lights
            else:
                pass_direct = direct_lights
                if redraw and samples[0] > 0:
                    with stats.phase("lights"):
                        pass_direct = pass_light_set(scene, settings, samples[0], light_cache)
                # every pass its own light paths (issue 11): their noise averages out over the pixel samples
                pass_lights, pass_vpls, pass_compensation = pass_indirect(
                    samples[0], pass_direct, lambda f, m, lo=lo, label=label: say(lo, label + m))
            if adaptive and k == 0:
                first_lights = pass_direct, pass_lights, pass_vpls, pass_compensation
            if not done:
                stats.lights = len(pass_lights)  # the first pass traced: its direct lights and VPLs
            say(lo, label + "Camera rays")
            with stats.phase("gather"):
                gp, film = gather(scene, cam_tracer, n, streams.pixels, camera_triangles=cam_sel, samples=samples,
                                  pattern=pattern, pixels=extra if adaptive and k else None)
            stats.gather_points += len(gp)
            depth = film.depth if depth is None else np.minimum(depth, film.depth)
            normal = film.normal if normal is None else normal + film.normal
            show = None
            if image is not None:
                scale = n / (done + len(samples))  # a partial image as bright as the finished one
                if adaptive and k:
                    now = count.copy()
                    now[extra] += len(samples)
                    scale = (n / now).reshape(win.height, win.width, 1)

                def show(partial, film=film, gp=gp, scale=scale, before=total):
                    part = compose(film, gp, partial)[0]
                    image(finish_film((part if before is None else before + part) * scale, scene.film_transparent))

                if k == 0:
                    show(np.zeros((len(gp), 3)))  # the background as soon as the camera rays are traced
            progress_k = lambda f, m, lo=lo, hi=hi, label=label: say(lo + (hi - lo) * (0.05 + 0.95 * f),  # noqa: E731
                                                                     label + m)
            solve_settings = settings if not (adaptive and k) or masked_settings is None else masked_settings
            pass_solve = None
            if reuse and kept is not None and len(extra) < win.pixels:  # columns only, pass 0's clustering
                def pass_solve(ctx, kept=kept):
                    return mrcs.columns(ctx, kept, adaptive_mask.FRESH_REPRESENTATIVES)
            elif solve is not None:
                def pass_solve(ctx, k=0 if reuse else k):
                    return solve(ctx, k)
            radiance, solved, new_warnings, res = _solve_pass(gp, film, pass_lights, shadow, delta, diagonal,
                                                              solve_settings,
                                                              streams, stats, progress_k, show, pass_solve,
                                                              vpl.light_identities(len(pass_direct), pass_vpls),
                                                              masked=adaptive and k > 0 and len(extra) < win.pixels
                                                              and (kept is None or not reuse))
            if not (adaptive and k):  # the stats name the solver chosen (AUTO), not the adaptive passes' own
                solver = solved or solver
            pass_warnings += [w for w in new_warnings if k == 0 or w not in pass_warnings]
            stopped = getattr(res, "stopped", "")  # AUTO ended early (Esc): its last complete refinement
            rows_only = getattr(res, "rows_only", False)  # a tensor chunk's rows (core.tensor): no image
            if adaptive and k == 0:
                masked_settings = _adaptive_settings(settings, res)
                if solve is None and adaptive_mask.REUSE_FIRST_PASS_LIGHTS:
                    kept = _kept_clustering(settings, masked_settings, res)
            if solved is not None and not rows_only:
                estimate.add_pass(gp, radiance, pass_lights, shadow, delta, stats,
                                  exact=solved == REFERENCE_SOLVER or getattr(res, "exact", False),
                                  own=getattr(res, "held_out", None))
            finish = not stopped and not rows_only  # the pass's image is wanted
            if pass_compensation is not None and len(gp) and finish:  # after the estimate: not the solver's error
                with stats.phase("compensation"):
                    radiance = radiance + pass_compensation.radiance(gp, compensation_rng(settings.seed, k + 1),
                                                                  lambda f, m, p=progress_k: p(1.0, m))
            unshadowed = None if not finish else _unshadowed(gp, film, pass_direct, catcher_tracer, delta, diagonal,
                                                             settings, stats)
            with stats.phase("film"):
                combined, bad = compose(film, gp, radiance, unshadowed)
                stats.nonfinite_values += bad
                total = combined.astype(np.float64) if total is None else total + combined
            done += len(samples)
            del gp, film, radiance, show, res, pass_lights, pass_vpls, pass_compensation  # one pass's at a time
            if adaptive:
                if k == 0:
                    count = np.full(win.pixels, len(samples), np.int64)
                    extra = np.zeros(0, np.int64)
                    if not stopped:
                        with stats.phase("adaptive"):
                            flagged = adaptive_mask.mask(scene, cam_tracer, cam_sel, pattern, win,
                                                         finish_film(total * n, scene.film_transparent),
                                                         settings.adaptive_threshold, shadow, delta, 2.0 * diagonal)
                        extra = np.flatnonzero(flagged)
                    stats.adaptive_pixels, stats.window_pixels = len(extra), win.pixels
                else:
                    count[extra] += len(samples)
            if stopped:
                stats.stopped = stopped
                break
            if image is not None and done < n and time.perf_counter() - shown >= PREVIEW_SECONDS:
                so_far = n / done if not adaptive else (n / count).reshape(win.height, win.width, 1)
                image(finish_film(total * so_far, scene.film_transparent))  # the image so far, after a pass
                shown = time.perf_counter()
        first_lights = kept = None
        stats.solver = solver
        warnings += pass_warnings
        if stats.vpl_dropped:  # over every pass's light paths
            warnings.append(f"{stats.vpl_dropped} virtual point lights with non-finite values were left out")
        brighten = n / done if passes_only is None and done else 1.0  # passes left out by a stop
        if adaptive:  # each pixel the mean of its own samples (count: those it received, a stop's included)
            per_pixel = n / count
            combined = finish_film(total * per_pixel.reshape(win.height, win.width, 1), scene.film_transparent)
            stats.error_estimate = estimate.value(combined, per_pixel)
        else:
            combined = finish_film(total * brighten, scene.film_transparent)
            stats.error_estimate = estimate.value(combined, brighten)
        if len(passes) > 1:
            nl = np.linalg.norm(normal, axis=1, keepdims=True)
            normal = np.where(nl > 0, normal / np.maximum(nl, 1e-30), 0).astype(np.float32)
        if stats.nonfinite_values:
            warnings.append(f"{stats.nonfinite_values} non-finite pixel values were set to 0")
        stats.ray_seconds = shadow.clock.seconds
    finally:
        shadow.close()
    say(1.0, "Done")
    return RenderOutput(combined, depth.reshape(win.height, win.width), normal.reshape(win.height, win.width, 3),
                        win.as_tuple(), stats, warnings)
