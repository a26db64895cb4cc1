"""Tensor clustering for animations (Hašan, Velázquez-Armendáriz, Pellacini and Bala 2008).

An animation is a tensor A_ijt: gather point i × light j × frame t. With ``temporal = 'TENSOR'``
RowCol renders it a chunk of ``frame_chunk`` frames at a time (chunks counted from the start
frame, :func:`chunk_frames`), as matrix row-column sampling (``core.mrcs``) extended to time:

1. **Rows** (:func:`plan_chunk`). Every frame of the chunk is rendered up to its gather points by
   ``core.render.render`` itself (its solve hook takes the rows instead of solving), one pass at a
   time, so the light set (VPLs included, regenerated per frame from the same random numbers) and
   the gather points are those the frame's own render sees. The image is cut into ≈ T · r tiles
   (T the chunk's frames, r = ``rows``) and each frame samples its own ≈ r of them
   (:func:`tile_groups`, a balanced random assignment that is the same for every chunk), in each
   the gather point whose *pixel* has the smallest key (the keys drawn once per pass): the chunk's
   rows cover T × as many places as one frame's r rows, at one frame's r · n rays per frame, so
   that the chunk's clustering sees the lights that matter anywhere in the image (a light no row
   sees is left out: on the benchmark's hall, Rows 38 and 900 columns over chunks of 8 frames
   erred 28.9 % with the same 38 tiles at every frame, 23.2 % with each frame's own).
   ``matrix.reduced_matrix`` gives frame t's reduced columns ρ_jt ∈ R^{3 r_t}; the reduced tensor
   R (slots × Σ_t 3 r_t, float32) puts the frames side by side, so light j's row is
   [ρ_j0 | ρ_j1 | …] and a range of frames is a range of columns. A *slot* is a light identity
   (``vpl.light_identities``), one row of R for every identity any frame of the chunk holds: a
   direct light is its index (emitter samples and environment directions draw the same random
   numbers in every frame, so index j follows one light or sample as it moves), a VPL is the light
   path that deposited it and its bounce, so that when a path misses or ends in one frame the
   other paths' VPLs keep their slots (matched by index, every VPL after the first path that
   changed would move to another slot and stack unrelated lights in one row of R). A frame that
   does not hold a slot's light has zeros there.
2. **Clusters** are rectangles, a set of slots L × a range of frames [a, b]. A cluster's estimate
   at a frame t ∈ [a, b] is the column of one representative slot k, the same at all its frames,
   drawn ∝ ‖ρ_k‖ over [a, b] and scaled by W/‖ρ_k‖ (W = Σ_{j∈L} ‖ρ_j‖ over [a, b]). That is
   unbiased at every frame of the range, and its cost is MRCS's on the stacked columns,

       cost(L × [a, b]) = 2 (W² − Σ_{t=a..b} ‖Σ_{j∈L} ρ_jt‖²),

   the variance summed over the sampled rows of the frames. Each frame spends one column on every
   cluster whose range holds it: at most ``columns`` (c) per frame, c · m shadow rays as MRCS.
3. **Clustering** (``core.tensor_clustering``). MRCS's sampling phase on whole-chunk columns
   (``clustering.sampling_phase``: ⌊2c/3⌋ clusters over every frame), then the costliest cluster is
   split, in lights (``clustering.best_split`` on its stacked columns: one more column in each of
   its frames) or in time (at the frame boundary that minimises the children's cost, which prefix
   sums of the norms over frames give without reading the columns: no more columns), whichever
   lowers the cost more. A light split needs a free column in every frame of the range; a
   cluster some of whose frames have none is split in time between the frames that have one and
   those that do not, and one whose frames have none is kept.
   A time split never raises the cost (Minkowski: W² ≥ W_left² + W_right²) and lowers it only when
   the lights' relative contributions change over the range. A render's frames sample different
   tiles (step 1), so the norms change over the frames even where nothing moves, and a time split
   would follow the tiles, not time: ``plan_chunk`` clusters with light splits only
   (``split_in_time=False``; ``INTERLEAVE``), every cluster over the whole chunk, each
   representative kept over the chunk (a static chunk renders the same image at every frame).
   ``tensor_clustering`` keeps the time splits for rows sampled at the same tiles in every frame.
4. **Representatives**: one per cluster, drawn ∝ the members' norms over the cluster's range by an
   exponential race on one uniform per slot identity (``tensor_clustering.tensor_representatives``),
   the same numbers in every chunk, so that the representatives carry over chunk boundaries.
5. **Frames** (:func:`render_frame`): each frame is rendered by ``core.render.render``, whose solve
   hook shades the representatives of the clusters that hold the frame (``matrix.shade_sum``).
   Analytic emitters take the shadow ratio over those representatives, as MRCS's columns
   (``mrcs.RATIO_FROM_REPRESENTATIVES``; :meth:`FrameColumns.shares`): a light is carried by the
   emitter of its cluster's representative, weighed by its slot's luminance on the chunk's
   sampled rows (``RATIO_ROWS``), so no pixel sums D_e over all of an emitter's samples.

A chunk of one frame is MRCS itself (rendered as ``'PER_FRAME'``). With solver AUTO the chunk's
first frame is rendered by AUTO (:func:`auto_choice`), and the chunk is clustered as MRCS with the
rows and columns AUTO reached there, or, when AUTO kept Lightcuts or brute force, each frame of the
chunk is rendered by AUTO on its own. With pixel samples, each pass
has its own chunk clustering (its own rows and representatives), as each pass is a full solve. A
light that the sampled rows of a range do not see is left out there, as MRCS leaves out the lights
its rows do not see; when the columns cover every seen slot, each gets its own cluster over the
whole chunk and the spare columns go to the brightest unseen slots, so c ≥ lights is exact.

Random numbers (``core.streams``): the row keys of pass k come from the ``rows`` stream's child
``SeedSequence(seed, spawn_key=(rows key, k))`` (the same for every frame of the chunk), the
representatives' per-slot numbers from a salt of ``SeedSequence(seed, spawn_key=(representatives
key, k))`` (:func:`representative_salt`, the same for every chunk), the clustering's centres and
split-line ends from per-slot numbers salted by ``SeedSequence(seed, spawn_key=(clustering key, k))``
(``tensor_clustering.SlotDraws``, ``SLOT_DRAWS``; the same for every chunk, so the clusters stay
where the data stay over a chunk boundary), its other draws from the render seed's ``clustering``
stream, each chunk's afresh and its passes in order. A frame's image therefore
depends on the seed, the frames of its chunk and its own scene, never on which frame was rendered
first or on what other chunks hold: any split of an animation into whole chunks renders the same.

Cost per chunk of T frames: T · r · n rays for the rows (as MRCS per frame) and c · m per frame for
the columns; the clustering runs once on the T × wider reduced tensor, which takes T × MRCS's
memory (12 · r · T bytes per light), one pass's at a time. Shadow catchers' unshadowed light is
still solved per frame (``core.render``).
"""
from __future__ import annotations

import dataclasses
import hashlib
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from . import matrix, mrcs
from .errors import RenderCancelled
from .render import RenderOutput, render
from .settings import RenderSettings
from .stats import phase, sub_progress
from .streams import PHASE_KEYS, Streams
from .tensor_clustering import SlotDraws, frame_norms2, slot_uniforms, tensor_clustering, tensor_representatives

PER_FRAME, TENSOR = "PER_FRAME", "TENSOR"
TENSOR_SOLVER = "MRCS"  # the solver tensor clustering extends; other solvers render each frame on its own
INTERLEAVE = True  # the frames of a chunk sample different tiles (``tile_groups``), no time splits
# the clustering's centres and split lines drawn by the slots' own numbers (tensor_clustering.SlotDraws),
# the same in every chunk, instead of in sequence from the clustering stream
SLOT_DRAWS = True
# analytic emitters: the frames take the shadow ratio over their representatives, as MRCS's columns
# (with mrcs.RATIO_FROM_REPRESENTATIVES; False: each pixel sums D_e over all of an emitter's samples)
RATIO_FROM_REPRESENTATIVES = True
# the rows whose luminance weighs each light in the
# emitter shares β_e of a frame's representatives (FrameColumns): "CHUNK", all the chunk's rows (the
# clustering's own, so a static chunk renders the same image at every frame), or "FRAME", the frame's
RATIO_ROWS = "CHUNK"
AUTO = "AUTO"  # chooses once per chunk, on its first frame: MRCS's rows and columns, or frames on their own


def chunk_frames(frame: int, frame_start: int, frame_end: int, frame_step: int = 1,
                 frame_chunk: int = 8) -> tuple[int, ...]:
    """The frames of the chunk that ``frame`` falls in: the animation's frames are frame_start,
    frame_start + step, … ≤ frame_end, and each run of ``frame_chunk`` of them, counted from
    frame_start, is a chunk (the last one may be shorter). A frame outside the range or off its
    step is a chunk of its own."""
    step, chunk = max(1, int(frame_step)), max(1, int(frame_chunk))
    frame, start, end = int(frame), int(frame_start), int(frame_end)
    if frame < start or frame > end or (frame - start) % step:
        return (frame,)
    first = start + ((frame - start) // step // chunk) * chunk * step
    return tuple(range(first, min(end, first + (chunk - 1) * step) + 1, step))


def applies(settings: RenderSettings) -> bool:
    """Whether ``settings`` render an animation in tensor chunks (Temporal = Tensor, and the solver
    it extends or AUTO, which chooses per chunk: :func:`auto_choice`)."""
    return settings.temporal == TENSOR and settings.solver in (TENSOR_SOLVER, AUTO)


def scene_digest(scene) -> str:
    """A SHA-1 of everything a ``core.Scene`` holds (arrays by dtype, shape and bytes), so that a
    chunk's clustering is only used for the scenes it was computed from."""
    h = hashlib.sha1()

    def feed(v):
        if dataclasses.is_dataclass(v) and not isinstance(v, type):
            h.update(type(v).__name__.encode())
            for f in dataclasses.fields(v):
                h.update(f.name.encode())
                feed(getattr(v, f.name))
        elif isinstance(v, np.ndarray):
            h.update(f"{v.dtype.str}{v.shape}".encode())
            h.update(np.ascontiguousarray(v).tobytes())
        elif isinstance(v, (list, tuple)):
            h.update(f"{type(v).__name__}{len(v)}".encode())
            for x in v:
                feed(x)
        else:
            h.update(repr(v).encode())

    feed(scene)
    return h.hexdigest()


# -- rows -------------------------------------------------------------------------------------

def pixel_keys(seed: int, pass_index: int, pixels: int) -> np.ndarray:
    """(pixels,) float64 in [0, 1): the row keys of pass ``pass_index`` for every window pixel, from
    the rows stream's child (the same for every frame of a chunk, another for every pass)."""
    ss = np.random.SeedSequence(int(seed), spawn_key=(PHASE_KEYS["rows"], int(pass_index)))
    return np.random.default_rng(ss).random(int(pixels))


def tile_grid(window, tiles: int) -> tuple[int, int]:
    """(nx, ny): the grid of ≈ ``tiles`` image tiles of ``mrcs.pick_rows`` over the window."""
    w, h = max(window.width, 1), max(window.height, 1)
    nx = max(1, int(round(np.sqrt(tiles * w / h))))
    return nx, max(1, int(round(tiles / nx)))


def tile_groups(seed: int, pass_index: int, tiles: int, frames: int) -> np.ndarray:
    """(tiles,) int64 in 0 … frames − 1: the frame of a chunk of ``frames`` frames whose rows each
    image tile holds (a balanced random assignment, from the rows stream's child ``SeedSequence(seed,
    spawn_key=(rows key, k, 1))``: the same for every chunk of that length)."""
    ss = np.random.SeedSequence(int(seed), spawn_key=(PHASE_KEYS["rows"], int(pass_index), 1))
    return np.random.default_rng(ss).permutation(int(tiles)) % max(int(frames), 1)


def tile_rows(gp, window, n_rows: int, key: np.ndarray, groups: np.ndarray | None = None, frame: int = 0,
              frames: int = 1) -> np.ndarray:
    """Indices (≤ n_rows,) int64 of gather points, one in each of ≈ n_rows image tiles (the tiles
    of ``mrcs.pick_rows``): the one whose pixel has the smallest ``key`` (pixels,) (tiles without a
    gather point are skipped). groups: (nx · ny,) ``tile_groups`` of the grid ``tile_grid(window,
    frames · n_rows)``: the image is cut into ≈ frames · n_rows tiles instead (T = frames, the
    chunk's length) and only those of group ``frame`` are sampled (≈ n_rows of them), so that the frames of a chunk
    sample different tiles and the chunk's rows cover T × as many."""
    if len(gp) == 0:
        return np.zeros(0, np.int64)
    w, h = max(window.width, 1), max(window.height, 1)
    nx, ny = tile_grid(window, n_rows if groups is None else n_rows * frames)
    py, px = np.divmod(gp.pixel, w)
    tile = (py * ny // h) * nx + (px * nx // w)
    if groups is not None:
        mine = groups[tile] == frame
        sub = np.flatnonzero(mine)
        order = sub[np.lexsort((gp.pixel[sub], key[gp.pixel[sub]], tile[sub]))]
        first = np.ones(len(order), bool)
        first[1:] = tile[order][1:] != tile[order][:-1]
        return np.sort(order[first])
    order = np.lexsort((gp.pixel, key[gp.pixel], tile))
    first = np.ones(len(order), bool)
    first[1:] = tile[order][1:] != tile[order][:-1]
    return np.sort(order[first])


def representative_salt(seed: int, pass_index: int, phase: str = "representatives") -> int:
    """The 64-bit word of pass ``pass_index``'s representative draws (``tensor_clustering
    .slot_uniforms``), from the representatives stream's child ``SeedSequence(seed, spawn_key=
    (representatives key, k))``: the same for every chunk, so a slot's draw carries over chunks.
    phase "clustering": the clustering stream's child, for the clustering's per-slot draws
    (``tensor_clustering.SlotDraws``)."""
    ss = np.random.SeedSequence(int(seed), spawn_key=(PHASE_KEYS[phase], int(pass_index)))
    return int(ss.generate_state(1, np.uint64)[0])


# -- chunks -----------------------------------------------------------------------------------

@dataclass
class PassPlan:
    """One pass's clustering of a chunk: representative ``slot`` (k,) int64 with ``weight`` (k,)
    float64 over the frames ``first`` … ``last`` (k,) int64 (indices into the chunk); ``rows``
    (T,) the sampled rows per frame; ``lights`` (T,) the frames' light counts; ``ids`` (n,) int64
    each slot's light identity (``vpl.light_identities``); plus the clustering's cost, splits and
    seen slots, and whether the clustering could split in time (not when the frames sample
    different tiles, ``INTERLEAVE``)."""
    slot: np.ndarray
    weight: np.ndarray
    first: np.ndarray
    last: np.ndarray
    rows: np.ndarray
    lights: np.ndarray
    ids: np.ndarray
    cost: float = 0.0
    light_splits: int = 0
    time_splits: int = 0
    seen: int = 0
    split_in_time: bool = False
    # per cluster, its (k_c,) int64 slots; and each slot's luminance on each frame's sampled rows (n, T)
    # float64 (``mrcs.light_luminance``; None when no frame has analytic emitters): the emitter shares
    members: list = field(default_factory=list)
    sums: np.ndarray | None = None

    def at(self, t: int):
        """(slots (k_t,), weights (k_t,)) of the clusters that hold frame t."""
        on = (self.first <= t) & (self.last >= t)
        return self.slot[on], self.weight[on]


@dataclass
class ChunkPlan:
    """The shared work of a chunk of frames: per pass a :class:`PassPlan`; ``frames`` the frame
    numbers (or indices) of the chunk; ``digests`` each frame's ``scene_digest``; ``settings`` it was
    computed for; the planning's cost (``seconds`` per phase, rays) is reported once, by the first
    frame rendered with it (``reported``)."""
    frames: tuple
    passes: list
    digests: list
    settings: RenderSettings
    seconds: dict = field(default_factory=dict)
    rays_cast: int = 0
    rays_skipped: int = 0
    camera_rays: int = 0
    path_rays: int = 0
    reported: bool = False
    # AUTO (auto_choice): the MRCS settings the chunk was clustered with (None: ``settings``
    # themselves), whether its frames render on their own (AUTO kept another solver), the first
    # frame's own AUTO render (its image when they do), and what AUTO chose, for the stats line
    solve_settings: RenderSettings | None = None
    per_frame: bool = False
    probe: object = None
    auto: str = ""

    def describe(self) -> str:
        a, b = self.frames[0], self.frames[-1]
        if self.per_frame:
            return f"tensor chunk {a}–{b}, {self.auto}"
        light = sum(p.light_splits for p in self.passes)
        out = f"tensor chunk {a}–{b}, {light} light split{'s' if light != 1 else ''}"
        if any(p.split_in_time for p in self.passes):
            splits = sum(p.time_splits for p in self.passes)
            out += f", {splits} time split{'s' if splits != 1 else ''}"
        elif len(self.frames) > 1:
            # the frames sample different tiles (INTERLEAVE): a cut in time would follow the tiles
            out += ", clusters span the chunk (its frames sample different tiles: no time splits)"
        return out + (f", {self.auto}" if self.auto else "")


class _Rows:
    """The rows of one pass, gathered frame by frame: a render solve hook (``core.render``) that
    samples the frame's rows and returns no light."""

    def __init__(self, settings: RenderSettings, pass_index: int, frame: int = 0, frames: int = 1):
        self.settings, self.pass_index, self.frame, self.frames = settings, pass_index, frame, frames
        self.rho, self.luminance, self.ids, self.sums = None, None, None, None
        self.n_lights = 0

    def __call__(self, ctx, pass_index):
        key = pixel_keys(self.settings.seed, self.pass_index, ctx.window.pixels)
        groups = None
        if INTERLEAVE and self.frames > 1:
            nx, ny = tile_grid(ctx.window, self.settings.rows * self.frames)
            groups = tile_groups(self.settings.seed, self.pass_index, nx * ny, self.frames)
        rows = tile_rows(ctx.gp, ctx.window, self.settings.rows, key, groups, self.frame, self.frames)
        if ctx.stats is not None:
            ctx.stats.rows = len(rows)
        with phase(ctx.stats, "rows"):
            self.rho = matrix.reduced_matrix(ctx.gp.subset(rows), ctx.lights, ctx.tracer, ctx.delta, ctx.stats,
                                             sub_progress(ctx.progress, 0.0, 1.0, "Tensor rows"))
        self.luminance = ctx.lights.power_luminance()
        if _ratio() and ctx.lights.emitters is not None and np.any(ctx.lights.emitter >= 0):
            self.sums = mrcs.light_luminance(self.rho)  # the frames' emitter shares (FrameColumns)
        self.ids = identities(ctx)
        self.n_lights = len(ctx.lights)
        return _Radiance(np.zeros((len(ctx.gp), 3)))


@dataclass
class _Radiance:
    """The rows hook's result: no light (radiance zeros), and ``rows_only`` tells ``core.render`` to
    spend nothing on the image (no error estimate, clamp compensation or shadow catchers' light)."""
    radiance: np.ndarray
    warnings: list = field(default_factory=list)
    rows_only: bool = True


def _ratio() -> bool:
    """Whether the frames take the ratio over their representatives (both switches on)."""
    return RATIO_FROM_REPRESENTATIVES and mrcs.RATIO_FROM_REPRESENTATIVES


def identities(ctx) -> np.ndarray:
    """(n,) int64: the identities of the solve's lights (``vpl.light_identities``; their indices when
    the context has none)."""
    ids = getattr(ctx, "light_ids", None)
    return np.arange(len(ctx.lights), dtype=np.int64) if ids is None else np.asarray(ids, np.int64)


def _stack(parts: list) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The reduced tensor of a pass from its frames' (ρ_t (n_t, 3 r_t) or None, luminance_t (n_t,)
    or None, identities_t (n_t,) or None): (R (n, Σ 3 r_t) float32, offsets (T + 1,), brightness
    (n,), ids (n,) int64), one slot per light identity that any frame holds (sorted), frame t's
    light i in the slot of its identity; each ρ_t is freed once copied."""
    ids = np.unique(np.concatenate([np.zeros(0, np.int64)] + [i for _, _, i in parts if i is not None]))
    widths = [0 if rho is None else rho.shape[1] for rho, _, _ in parts]
    offsets = np.concatenate([[0], np.cumsum(widths)]).astype(np.int64)
    R = np.zeros((len(ids), int(offsets[-1])), np.float32)
    brightness = np.zeros(len(ids))
    for t in range(len(parts)):
        rho, lum, own = parts[t]
        if own is not None:
            at = np.searchsorted(ids, own)
            if rho is not None and rho.size:
                R[at, offsets[t]:offsets[t + 1]] = rho
            if lum is not None:
                brightness[at] = np.maximum(brightness[at], lum)
        parts[t] = None
    return R, offsets, brightness, ids


def _slot_sums(frames: list, ids: np.ndarray) -> np.ndarray | None:
    """(n, T) float64: each slot's luminance on each frame's sampled rows, from the frames' (sums_t
    (n_t,) or None, identities_t (n_t,) or None) (0 where the frame does not hold the slot's light);
    None when no frame has any (no analytic emitters)."""
    if all(sums is None for sums, _ in frames):
        return None
    out = np.zeros((len(ids), len(frames)))
    for t, (sums, own) in enumerate(frames):
        if sums is not None and own is not None and len(own):
            out[np.searchsorted(ids, own), t] = sums
    return out


class _AutoProbe:
    """A render solve hook: AUTO's own solve (``core.auto``), its results kept."""

    def __init__(self):
        self.results = []

    def __call__(self, ctx, pass_index):
        from . import auto
        res = auto.solve(ctx)
        self.results.append(res)
        return res


def auto_choice(scene, settings: RenderSettings, progress=None, cancelled=None):
    """AUTO's choice for a chunk, made on its first frame's ``scene``: that frame rendered by AUTO
    (its own image, as it renders alone), and, when AUTO kept MRCS in every pass (not brute force
    or Lightcuts), the MRCS settings the chunk is clustered with: the largest rows of its MRCS
    refinements and the sum of their columns (AUTO's image averages its refinements, so one
    clustering of their summed columns is at least as accurate). Returns (MRCS settings or None,
    the frame's RenderOutput, a description for the stats line)."""
    probe = _AutoProbe()
    out = render(scene, settings, progress, cancelled, solve=probe)
    kept = {r.solver for r in probe.results}
    if not probe.results or kept != {TENSOR_SOLVER} or any(r.exact for r in probe.results):
        name = "brute force" if not probe.results or any(r.exact for r in probe.results) else \
            ", ".join(sorted(kept)).replace("LIGHTCUTS", "Lightcuts")
        return None, out, f"AUTO kept {name}: each frame rendered by AUTO on its own"
    rows = max(f.budget["rows"] for r in probe.results for f in r.refinements if f.solver == TENSOR_SOLVER)
    columns = max(sum(f.budget["columns"] for f in r.refinements if f.solver == TENSOR_SOLVER)
                  for r in probe.results)
    mrcs = dataclasses.replace(settings, solver=TENSOR_SOLVER, rows=int(rows), columns=int(columns))
    return mrcs, out, f"AUTO chose MRCS {rows}×{columns}"


def plan_chunk(scenes: Sequence, settings: RenderSettings, frames: Sequence | None = None, progress=None,
               cancelled=None) -> ChunkPlan:
    """The shared clustering of the chunk whose frames' scenes are ``scenes`` (``core.Scene``, in
    frame order; any sequence, read once per pass): per pass, every frame's rows (a render of the
    frame up to its gather points), then ``tensor_clustering`` and ``tensor_representatives``.
    frames: the chunk's frame numbers (default 0, 1, …), for the stats line. progress(fraction,
    message) and cancelled() as for ``core.render.render``. With solver AUTO the chunk's first
    frame is rendered by AUTO first (:func:`auto_choice`): the chunk is clustered as MRCS with the
    rows and columns AUTO reached there, or, if AUTO kept another solver, every frame of the chunk
    renders with AUTO on its own (``per_frame``; the first frame's render is that frame's image).

    Memory: one pass's reduced tensor at a time, T × MRCS's ρ (12 · r bytes per light and frame)."""
    if settings.solver != AUTO:
        return _plan_chunk(scenes, settings, frames, progress, cancelled)
    frames = tuple(range(len(scenes))) if frames is None else tuple(frames)
    t0 = time.perf_counter()
    mrcs, probe, note = auto_choice(scenes[0], settings, None if progress is None else
                                    lambda f, m: progress(0.2 * f, f"Tensor: AUTO on frame {frames[0]}: {m}"),
                                    cancelled)
    auto_seconds = time.perf_counter() - t0
    if mrcs is None:
        plan = ChunkPlan(frames, [], [scene_digest(s) for s in scenes], settings, per_frame=True, probe=probe,
                         auto=note)
        plan.reported = True  # the probe is frame 0's own render and reports its own work
        return plan
    plan = _plan_chunk(scenes, mrcs, frames, None if progress is None else lambda f, m: progress(0.2 + 0.8 * f, m),
                       cancelled)
    plan.settings, plan.solve_settings, plan.auto = settings, mrcs, note
    plan.seconds["tensor auto"] = auto_seconds
    st = probe.stats
    plan.rays_cast += st.rays_cast + st.estimate_rays
    plan.rays_skipped += st.rays_skipped
    plan.camera_rays += st.camera_rays
    plan.path_rays += st.path_rays
    return plan


def _plan_chunk(scenes: Sequence, settings: RenderSettings, frames: Sequence | None = None, progress=None,
                cancelled=None) -> ChunkPlan:
    """``plan_chunk`` of MRCS settings."""
    T = len(scenes)
    frames = tuple(range(T)) if frames is None else tuple(frames)
    passes = int(settings.pixel_samples)
    streams = Streams.from_seed(settings.seed)  # the clustering's draws: the chunk's own
    # The frames' renders only gather rows: a budget of 2 lights keeps brute force out of them (the
    # frames' own renders still apply it); the hook's rows_only spares them the image's work.
    gather_settings = dataclasses.replace(settings, rows=1, columns=1)
    plan = ChunkPlan(frames, [], [], settings)
    t0 = time.perf_counter()
    for k in range(passes):
        parts, rows, lights, sums = [], [], [], []
        for t in range(T):
            def say(f, message, t=t, k=k):
                if progress is not None:
                    progress((k * T + t + f) / (passes * T) * 0.95,
                             f"Tensor: frame {frames[t]} ({t + 1}/{T}) " + message)
            hook = _Rows(settings, k, t, T)
            out = render(scenes[t], gather_settings, say, cancelled, solve=hook, passes=[k])
            if k == 0:
                plan.digests.append(scene_digest(scenes[t]))
            plan.rays_cast += out.stats.rays_cast
            plan.rays_skipped += out.stats.rays_skipped
            plan.camera_rays += out.stats.camera_rays
            plan.path_rays += out.stats.path_rays
            parts.append((hook.rho, hook.luminance, hook.ids))
            sums.append((hook.sums, hook.ids))
            rows.append(0 if hook.rho is None else hook.rho.shape[1] // 3)
            lights.append(hook.n_lights)
            hook.rho = None  # parts holds the one reference, freed as the tensor is stacked
        plan.seconds["tensor rows"] = plan.seconds.get("tensor rows", 0.0) + time.perf_counter() - t0
        t1 = time.perf_counter()
        if progress is not None:
            progress((k + 1) / passes * 0.95, "Tensor: clustering")
        R, offsets, brightness, ids = _stack(parts)
        slot_sums = _slot_sums(sums, ids)
        Q = frame_norms2(R, offsets)
        def check():
            if cancelled is not None and cancelled():
                raise RenderCancelled()
        in_time = not INTERLEAVE
        draws = SlotDraws.of(representative_salt(settings.seed, k, "clustering"), ids) if SLOT_DRAWS else None
        tc = tensor_clustering(R, offsets, Q, settings.columns, brightness, streams.clustering, check, in_place=True,
                               split_in_time=in_time, draws=draws)
        del R
        slot, weight = tensor_representatives(tc, Q, slot_uniforms(representative_salt(settings.seed, k), ids))
        plan.passes.append(PassPlan(slot, weight, tc.first, tc.last, np.array(rows), np.array(lights), ids,
                                    float(tc.cost.sum()), tc.light_splits, tc.time_splits, tc.seen, in_time,
                                    tc.members, slot_sums))
        plan.seconds["tensor cluster"] = plan.seconds.get("tensor cluster", 0.0) + time.perf_counter() - t1
        t0 = time.perf_counter()
    return plan


@dataclass
class TensorResult:
    """radiance: (m, 3) float64 per gather point; representatives: the scaled LightSet shaded;
    warnings: user-facing messages about this solve."""
    radiance: np.ndarray
    representatives: object
    warnings: list = field(default_factory=list)


class FrameColumns:
    """The ``core.render.render`` solve hook of frame ``index`` of a planned chunk: the columns of the
    representatives of the clusters that hold the frame (c · m rays, as MRCS's columns)."""

    def __init__(self, plan: ChunkPlan, index: int):
        self.plan, self.index = plan, index
        self.pass_index = 0

    def __call__(self, ctx, pass_index):
        p = self.plan.passes[pass_index]
        t = self.index
        self.pass_index = pass_index
        if len(ctx.lights) != p.lights[t]:
            raise RuntimeError(f"frame {self.plan.frames[t]} has {len(ctx.lights)} lights, its chunk was "
                               f"clustered with {p.lights[t]}: render it with the scene it was planned from")
        slot, weight = p.at(t)
        own = identities(ctx)  # the slot's light in this frame: the one of its identity, if any (VPLs)
        order = np.argsort(own, kind="stable")
        at = np.minimum(np.searchsorted(own, p.ids[slot], sorter=order), max(len(own) - 1, 0))
        here = own[order[at]] == p.ids[slot] if len(own) else np.zeros(len(slot), bool)
        reps = ctx.lights.scaled(order[at[here]], weight[here])
        if p.sums is not None and _ratio() and ctx.lights.emitters is not None and np.any(reps.emitter >= 0):
            reps.ratio = self.shares(ctx.lights, own, reps.emitter, here)
        stats = ctx.stats
        if stats is not None:
            stats.rows, stats.clusters = int(p.rows[t]), len(reps)
        with phase(stats, "columns"):
            radiance = matrix.shade_sum(ctx.gp, reps, ctx.tracer, ctx.delta, stats,
                                        sub_progress(ctx.progress, 0.0, 1.0, "Columns"), ctx.preview)
        warnings = []
        if not p.seen and len(ctx.lights):
            a, b = self.plan.frames[0], self.plan.frames[-1]
            warnings.append(f"Tensor: the sampled rows of frames {a}–{b} see none of the lights, so only the "
                            f"{len(reps)} brightest were rendered and the image may miss light: raise Rows (or "
                            "Columns), or use Brute Force")
        return TensorResult(radiance, reps, warnings)

    def shares(self, lights, own: np.ndarray, rep_emitter: np.ndarray, here: np.ndarray) -> np.ndarray:
        """β (E,) of ``LightSet.ratio`` for this frame's representatives (``mrcs.emitter_shares``): each
        light of the frame (identities ``own``) is carried by the emitter of the representative of the
        cluster that holds its slot at this frame (the clusters that hold a frame are disjoint; −1 when
        that representative is of no emitter or not in this frame, ``here`` False, or the slot is in
        no cluster), weighed by its slot's luminance on the chunk's sampled rows (``RATIO_ROWS``
        "CHUNK") or on this frame's ("FRAME"). rep_emitter: (Σ here,) the representatives'
        emitters, in the order of ``PassPlan.at``'s clusters that are here."""
        p, t = self.plan.passes[self.pass_index], self.index
        on = np.flatnonzero((p.first <= t) & (p.last >= t))
        carrier_of = np.full(on.shape, -1, np.int64)
        carrier_of[here] = rep_emitter
        slot_carrier = np.full(len(p.ids), -1, np.int64)
        if len(on):
            members = [p.members[c] for c in on]
            slot_carrier[np.concatenate(members)] = np.repeat(carrier_of, [len(m) for m in members])
        slot = np.searchsorted(p.ids, own)
        weigh = p.sums[:, t] if RATIO_ROWS == "FRAME" else p.sums.sum(1)
        return mrcs.emitter_shares(lights, slot_carrier[slot], weigh[slot])


def render_frame(scene, settings: RenderSettings, plan: ChunkPlan | None, index: int = 0, progress=None,
                 cancelled=None, image=None) -> RenderOutput:
    """Render frame ``index`` of a planned chunk (``plan_chunk``) from its ``scene``, which must be
    the scene the chunk was planned from, with the settings it was planned with (ValueError
    otherwise; the thread count may differ). plan None: the frame on its own
    (``core.render.render``). The first frame rendered with a plan reports the planning's time and
    rays in its stats (and its clusterings); the others report the chunk they share."""
    if plan is None:
        out = render(scene, settings, progress, cancelled, image)
        if settings.temporal == TENSOR and not applies(settings):
            out.warnings.append(f"Temporal Tensor clusters Row-Column Sampling's lights: {settings.solver} "
                                "renders each frame on its own")
        return out
    if scene_digest(scene) != plan.digests[index]:
        raise ValueError(f"frame {plan.frames[index]} is not the scene its chunk was clustered from")
    if dataclasses.replace(settings, threads=0) != dataclasses.replace(plan.settings, threads=0):
        raise ValueError("the chunk was clustered with other settings (only Threads may differ)")
    if plan.per_frame:  # AUTO kept another solver: each frame its own AUTO render (the first's is done)
        out = plan.probe if index == 0 and plan.probe is not None else render(scene, settings, progress, cancelled,
                                                                                image)
        if index == 0:
            plan.probe = None  # once
        out.stats.temporal = plan.describe()
        return out
    solve_settings = settings if plan.solve_settings is None else \
        dataclasses.replace(plan.solve_settings, threads=settings.threads)
    out = render(scene, solve_settings, progress, cancelled, image, solve=FrameColumns(plan, index))
    stats = out.stats
    if plan.auto:
        stats.auto = plan.auto
    if not plan.reported:
        plan.reported = True
        for name, seconds in plan.seconds.items():
            stats.phase_seconds[name] = stats.phase_seconds.get(name, 0.0) + seconds
        stats.rays_cast += plan.rays_cast
        stats.rays_skipped += plan.rays_skipped
        stats.camera_rays += plan.camera_rays
        stats.path_rays += plan.path_rays
        stats.clusterings += len(plan.passes)
        stats.temporal = plan.describe() + ", clustered"
    else:
        stats.temporal = plan.describe() + ", shared"
    return out


def chunks(n_frames: int, frame_chunk: int) -> list[range]:
    """Frame indices 0 … n_frames − 1 in chunks of ``frame_chunk`` (the last may be shorter)."""
    c = max(1, int(frame_chunk))
    return [range(a, min(a + c, n_frames)) for a in range(0, n_frames, c)]


def render_animation(scenes: Sequence, settings: RenderSettings, progress=None, cancelled=None) -> list[RenderOutput]:
    """Every frame of an animation whose frames' scenes are ``scenes`` (in order, the first at the
    start frame), as the Blender engine renders them: with ``temporal = 'TENSOR'`` (and MRCS) in
    chunks of ``frame_chunk`` frames, each clustered once (``plan_chunk``), otherwise frame by frame.
    progress(fraction, message) over the whole animation."""
    outs: list[RenderOutput] = []
    n = len(scenes)
    for chunk in chunks(n, settings.frame_chunk if applies(settings) else 1):
        def say(f, message, a=chunk.start, size=len(chunk)):
            if progress is not None:
                progress((a + f * size) / n, message)
        plan = None
        share = 0.0
        if len(chunk) > 1:
            share = 0.5
            plan = plan_chunk([scenes[i] for i in chunk], settings, frames=tuple(chunk),
                              progress=lambda f, m: say(f * share, m), cancelled=cancelled)
        for t, i in enumerate(chunk):
            lo, hi = share + (1 - share) * t / len(chunk), share + (1 - share) * (t + 1) / len(chunk)
            frame_progress = lambda f, m, lo=lo, hi=hi: say(lo + (hi - lo) * f, m)  # noqa: E731
            outs.append(render_frame(scenes[i], settings, plan, t, frame_progress, cancelled))
    return outs
