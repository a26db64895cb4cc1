"""Render settings shared by every solver, each declared once.

:data:`SETTINGS` declares every setting: name, type, default, bounds, label, tooltip, the Blender
presentation and the panel that shows it. From it come :class:`RenderSettings` (the dataclass the
core renders with) and its ``validate()``; the add-on builds ``scene.rowcol``'s properties, their
conversion to ``RenderSettings`` and its panels' rows (:func:`panel_groups`) from it too. The solver
enum is :data:`core.solvers.SOLVERS`, and the Sampling panel shows the chosen solver's ``settings``.

``scene.rowcol.<name>`` is a stable interface for batch scripts: a setting's name, type and default
do not change.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

from .solvers import DEFAULT_SOLVER, SOLVERS

# The panels of Render Properties that show settings (their names are the panels' labels).
SAMPLING, LIGHTS, INDIRECT, PERFORMANCE = "Sampling", "Lights", "Indirect", "Performance"
ANIMATION = "Animation"
PANELS = (SAMPLING, LIGHTS, INDIRECT, PERFORMANCE, ANIMATION)


@dataclass(frozen=True)
class Setting:
    """The declaration of one setting.

    name: the ``RenderSettings`` field and the ``scene.rowcol`` property; type: int, float, bool or
    str (str: one of ``items``); default.
    min, max: hard bounds (None: unbounded) — validate() refuses values outside them, Blender
    clamps to them; soft_min, soft_max: the range of Blender's slider (None: the hard bound).
    label: the panel's name for it; tooltip: what a larger value buys and what it costs.
    step, precision, subtype: how Blender shows a float (None: Blender's default).
    items: for str, the allowed values as (id, label, description), in the enum's order.
    exposed: False for a core-only setting (no ``scene.rowcol`` property; renders from Blender
    use its default).
    panel: the panel that draws it (None: none); order: its place there. A setting some solver
    reads is drawn by the Sampling panel while that solver is chosen, in the solver's order; there,
    settings no solver reads come before the solver's (order ≤ 0) or after them (order > 0).
    active_when: the name of a setting that must be non-zero for this one to matter (the panel
    greys it out otherwise).
    """
    name: str
    type: type
    default: Any
    label: str
    tooltip: str
    min: int | float | None = None
    max: int | float | None = None
    soft_min: int | float | None = None
    soft_max: int | float | None = None
    step: float | None = None
    precision: int | None = None
    subtype: str | None = None
    items: tuple[tuple[str, str, str], ...] | None = None
    exposed: bool = True
    panel: str | None = None
    order: int = 0
    active_when: str | None = None

    def problem(self, value) -> str | None:
        """Why ``value`` is not allowed for this setting, or None."""
        if self.items is not None:
            ids = [item[0] for item in self.items]
            if isinstance(value, str) and value in ids:
                return None
            return f"unknown {self.name} {value!r}; choose one of {', '.join(ids)}"
        if self.type is bool:
            return None if isinstance(value, bool) else f"{self.name} = {value!r} is not True or False"
        allowed = (int,) if self.type is int else (int, float)
        inside = (not isinstance(value, bool) and isinstance(value, allowed) and value == value
                  and (self.min is None or value >= self.min) and (self.max is None or value <= self.max))
        if inside:
            return None
        lo = "(-∞" if self.min is None else f"[{_number(self.min)}"
        hi = "∞)" if self.max is None else f"{_number(self.max)}]"
        if isinstance(value, bool) or not isinstance(value, allowed):
            kind = "an integer" if self.type is int else "a number"
            return f"{self.name} = {value!r} is not {kind} in {lo}, {hi}"
        return f"{self.name} = {value!r} is outside {lo}, {hi}"


def _number(x) -> str:
    return f"{x:g}" if isinstance(x, float) else str(x)


_SOLVER = Setting(
    "solver", str, DEFAULT_SOLVER, "Solver", "How the pixels × lights matrix is evaluated",
    items=tuple((info.id, info.label, info.description) for info in SOLVERS.values()),
    panel=SAMPLING)

SETTINGS: tuple[Setting, ...] = (
    _SOLVER,
    Setting(
        "rows", int, 300, "Rows",
        "Gather points whose full row of lights is computed with shadow rays to learn the "
        "lights' structure; more rows = better clustering, cost rows × lights shadow rays",
        min=1, max=1_000_000, soft_max=2000, panel=SAMPLING),
    Setting(
        "columns", int, 900, "Columns",
        "Light clusters, each rendered as one representative light's full column (a shadow "
        "map); more columns = less error and noise, cost columns × pixels shadow rays",
        min=1, max=10_000_000, soft_max=5000, panel=SAMPLING),
    Setting(
        "visibility_clusters", int, 300, "Visibility Clusters",
        "Visibility clustering: shadow rays per pixel, one toward each cluster's "
        "representative; more clusters = more accurate shadows, cost clusters × pixels rays. "
        "Shading from all lights is always exact",
        min=1, max=10_000_000, soft_max=5000, panel=SAMPLING),
    Setting(
        "slices", int, 300, "Slices",
        "LightSlice: groups of pixels with similar position and normal, one sampled row each; "
        "more slices = clustering adapted more locally, cost slices × lights shadow rays",
        min=1, max=1_000_000, soft_max=4000, panel=SAMPLING),
    Setting(
        "slice_neighbors", int, 8, "Neighbor Slices",
        "LightSlice: nearby slices whose rows also refine a slice's clustering; more "
        "neighbours = steadier per-slice clusters, less local; costs clustering time only",
        min=0, max=1000, soft_max=32, panel=SAMPLING),
    Setting(
        "global_clusters", int, 300, "Global Clusters",
        "LightSlice: light clusters from all sampled rows, the starting point of every "
        "slice's refinement; costs clustering time only",
        min=1, max=10_000_000, soft_max=5000, panel=SAMPLING),
    Setting(
        "slice_columns", int, 900, "Slice Columns",
        "LightSlice: representative lights per slice after refinement; more = less error, "
        "cost slice columns × pixels shadow rays",
        min=1, max=10_000_000, soft_max=5000, panel=SAMPLING),
    Setting(
        "cut_size", int, 1000, "Cut Size",
        "Lightcuts: most lights or clusters of lights in the cut of a slice of similar pixels, "
        "one shadow ray per pixel each; more = less noise where many lights matter, cost up to "
        "cut size × pixels shadow rays (three times that where it splits clusters that mix area lights' samples)",
        min=1, max=10_000_000, soft_max=10000, panel=SAMPLING),
    Setting(
        "cut_error", float, 0.01, "Cut Error",
        "Lightcuts: a cluster of lights is split until none of its lights could add more than this "
        "fraction of a pixel's brightness, so lights that matter to a pixel are shaded one by "
        "one; smaller = less noise and no hot spots, cost more shadow rays per pixel (up to Cut Size)",
        min=0.0, max=1.0, soft_max=0.1, step=0.1, precision=3, subtype='FACTOR', panel=SAMPLING),
    Setting(
        "light_budget", int, 0, "Light Budget",
        "Point samples per area light, sphere light, sun disc, emissive mesh and uniform world "
        "colour, which estimate their shadows (their unshadowed light is exact); more samples = "
        "smoother soft shadows, cost more lights (matrix columns). 0 (the default) = automatic: "
        "each emitter's own count (4 to 1024) from its solid angle and brightness. Files from "
        "before 2026-12-15 rendered with 64: set 64 to keep their look",
        min=0, max=1_000_000, soft_max=1024, panel=LIGHTS, order=0),
    Setting(
        "environment_lights", int, 1024, "Environment Lights",
        "Directional lights a world environment image is importance-sampled into (bright "
        "parts of the image get more); more = less noise in its light and smoother soft "
        "shadows, cost more lights (matrix columns) for the solver to cluster and shade. "
        "A uniform world colour uses the light budget instead",
        min=1, max=10_000_000, soft_min=64, soft_max=16384, panel=LIGHTS, order=1),
    Setting(
        "pixel_samples", int, 1, "Pixel Samples",
        "Gather points per pixel, as Cycles' samples: stratified in the pixel and spread by the "
        "pixel filter (Film > Pixel Filter); 1 = the pixel centre. Rendered in passes of one "
        "gather point per pixel, each a full solve with its own rows and clusters, so more "
        "samples anti-alias edges and average out the solver's error, cost samples × one pass's "
        "time (with Adaptive Samples, the samples after the first only at edge pixels) and no more "
        "memory. Older RowCol read a value N as N × N gather points: type N² to keep an old file's "
        "anti-aliasing",
        min=1, max=1 << 24, soft_max=256, panel=SAMPLING, order=1),
    Setting(
        "adaptive_samples", bool, False, "Adaptive Samples",
        "With Pixel Samples above 1: the first sample at every pixel, the others only at the pixels "
        "where something crosses the pixel's filter footprint: a silhouette, a change of material, a "
        "crease or step in depth, a sun's shadow edge (up to 16 probe camera rays per pixel and their shadow "
        "rays to the suns), and with a Pixel Filter of 0.5 px or more contrast with a neighbour in the "
        "first sample's image; every other pixel keeps its one sample. The later samples shade the "
        "first's lights and light paths, and with MRCS (or Auto on MRCS) its clusters, with "
        "representatives of their own. Anti-aliases edges for a fraction of the time, but does not "
        "average out noise away from edges (indirect light's, the solver's)",
        panel=SAMPLING, order=2),
    Setting(
        "adaptive_threshold", float, 0.05, "Adaptive Threshold",
        "Adaptive Samples: the contrast between neighbouring pixels (as a fraction of the brighter "
        "one) above which both get every pixel sample, with a Pixel Filter of 0.5 px or more; lower = "
        "more pixels sampled (smoother shadow and texture edges), higher = fewer (faster). Geometric "
        "and sun-shadow edges are sampled at any value",
        min=0.0, max=1e3, soft_max=1.0, step=1, precision=3, panel=SAMPLING, order=3,
        active_when="adaptive_samples"),
    Setting(
        "seed", int, 0, "Seed",
        "Seed for the row, cluster and light samples; the same seed gives the same image at "
        "any thread count, another seed gives another (equally valid) noise pattern",
        min=0, panel=PERFORMANCE, order=1),
    Setting(
        "threads", int, 0, "Threads",
        "Worker threads for the ray queries and the shading around them, beside the render's own "
        "thread (0 = all cores); fewer threads leave cores free for other work at the cost of a "
        "slower render, the image does not change",
        min=0, max=1024, panel=PERFORMANCE, order=0),
    Setting(
        "chunk_rays", int, 1 << 18, "Chunk Rays",
        "Rays per Embree call for camera rays and Lightcuts' batches (the matrix's blocks trace "
        "their rays in one call each); at least 65536 keeps the per-call overhead small",
        min=1024, max=1 << 26, exposed=False),
    Setting(
        "indirect_bounces", int, 0, "Indirect Bounces",
        "Diffuse bounces of indirect light, by virtual point lights (instant radiosity): light "
        "paths from the emitters leave a point light at every hit. 0 = direct light only, no "
        "light paths; each bounce adds light paths' rays and up to VPL Count more lights",
        min=0, max=64, soft_max=8, panel=INDIRECT, order=0),
    Setting(
        "vpl_count", int, 10000, "VPL Count",
        "Light paths traced from the emitters for indirect light, each leaving one virtual "
        "point light per bounce; more = smoother indirect light (fewer blotches), cost more "
        "lights (matrix columns) for the solver to cluster and shade. Every pixel sample traces "
        "this many paths of its own, so more Pixel Samples smooth indirect light too",
        min=1, max=100_000_000, soft_min=100, soft_max=200_000, panel=INDIRECT, order=1,
        active_when="indirect_bounces"),
    Setting(
        "clamp", float, 0.01, "Clamp",
        "Distance, as a fraction of the scene's diagonal, below which a virtual point light's "
        "1/d² falloff stops growing. Larger = fewer bright spots near corners and less noise, "
        "but more indirect light lost there (darker corners); smaller = more accurate corners, "
        "more blotches. Costs nothing",
        min=0.0, max=1.0, soft_max=0.1, step=0.1, precision=3, subtype='FACTOR', panel=INDIRECT,
        order=2, active_when="indirect_bounces"),
    Setting(
        "clamp_compensation", int, 16, "Clamp Compensation",
        "Rays per pixel sample that put back the indirect light the Clamp removes near corners and "
        "contacts (Kollig and Keller): each looks for a surface closer than the clamp distance and "
        "shades it with the direct light, so corners converge to their true brightness as VPL Count "
        "grows. More = less noise in corners; costs that many short rays per pixel sample and "
        "shadow rays to every direct light for each ray that finds a surface. 0 = off",
        min=0, max=1024, soft_max=64, panel=INDIRECT, order=3, active_when="indirect_bounces"),
    Setting(
        "temporal", str, "PER_FRAME", "Temporal",
        "How the frames of an animation share Row-Column Sampling's work: Per Frame samples and "
        "clusters every frame on its own; Tensor clusters the lights once per chunk of frames, by "
        "their light in all its frames, and keeps each cluster's representative over the chunk "
        "(less flicker)",
        items=(("PER_FRAME", "Per Frame",
                "Every frame sampled and clustered on its own, as a still: where anything moves, the "
                "clusters and the noise pattern change from frame to frame (flicker)"),
               ("TENSOR", "Tensor",
                "Tensor clustering (Hasan et al. 2008): Rows rows at every frame of a chunk, each frame "
                "at its own places in the image, the lights clustered once per chunk by their light in "
                "all its frames, each representative kept over the chunk. Less flicker, and fewer Rows "
                "suffice than per frame; the chunk's rows are computed when its first frame renders, and "
                "its reduced matrix takes Frame Chunk times MRCS's memory. With Row-Column Sampling, or with "
                "Automatic, which chooses on each chunk's first frame: Row-Column Sampling with the rows "
                "and columns it reached there, or, if it keeps Lightcuts or brute force, every frame "
                "rendered by Automatic on its own. Other solvers render every frame on their own")),
        panel=ANIMATION, order=0),
    Setting(
        "frame_chunk", int, 8, "Frame Chunk",
        "Tensor: frames that share one clustering, counted in chunks from the start frame (render "
        "farms: make each task's range a whole number of chunks). Longer = steadier lighting over "
        "more frames; costs Frame Chunk times the rows' memory and exported scenes while clustering",
        min=1, max=1024, soft_max=64, panel=ANIMATION, order=1),
    Setting(
        "target_error", float, 0.02, "Target Error",
        "Automatic: the estimated relative error (against brute force of the light set) at which "
        "refining stops; half the error costs about four times the shadow rays and time. 0 = refine "
        "until brute force is cheaper (exact) or the time limit",
        min=0.0, max=1.0, soft_min=0.001, soft_max=0.2, step=0.1, precision=3, subtype='FACTOR',
        panel=SAMPLING),
    Setting(
        "time_limit", float, 0.0, "Time Limit",
        "Automatic: seconds of refining at most (shared by the pixel-sample passes); no refinement "
        "starts that would end after it, the best image reached is the result. 0 = no limit: "
        "refine until the target error",
        min=0.0, max=1e6, soft_max=3600.0, step=100, precision=1, subtype='TIME_ABSOLUTE', panel=SAMPLING),
)

SETTING: dict[str, Setting] = {s.name: s for s in SETTINGS}
EXPOSED: tuple[Setting, ...] = tuple(s for s in SETTINGS if s.exposed)
_SOLVER_READS = {name for info in SOLVERS.values() for name in info.settings}


def panel_groups(panel: str, values) -> list[tuple[bool, tuple[str, ...]]]:
    """What ``panel`` draws for the current ``values`` (``scene.rowcol`` or a RenderSettings):
    groups of setting names, each one aligned column, with whether it is active (False: greyed out).

    Settings no solver reads come by their ``order``; consecutive ones with the same
    ``active_when`` share a column. The Sampling panel then shows the chosen solver's settings in
    the solver's order; a solver that reads none shows the default solver's, greyed out."""
    fixed = sorted((s for s in SETTINGS if s.panel == panel and s.name not in _SOLVER_READS),
                   key=lambda s: s.order)
    if panel != SAMPLING:
        return _fixed_groups(fixed, values)
    solver = getattr(values, _SOLVER.name)
    info = SOLVERS[solver] if isinstance(solver, str) and solver in SOLVERS else SOLVERS[_SOLVER.default]
    names = tuple(n for n in (info.settings or SOLVERS[_SOLVER.default].settings)
                  if SETTING[n].panel == SAMPLING)
    own = [(bool(info.settings), names)] if names else []
    return (_fixed_groups([s for s in fixed if s.order <= 0], values) + own
            + _fixed_groups([s for s in fixed if s.order > 0], values))


def _fixed_groups(fixed, values) -> list[tuple[bool, tuple[str, ...]]]:
    """``panel_groups``' columns of settings no solver reads (``fixed``, in their order):
    consecutive ones with the same ``active_when`` share a column."""
    groups: list[tuple[bool, tuple[str, ...]]] = []
    for s in fixed:
        active = s.active_when is None or bool(getattr(values, s.active_when))
        if groups and s.active_when == SETTING[groups[-1][1][-1]].active_when:
            groups[-1] = (groups[-1][0], groups[-1][1] + (s.name,))
        else:
            groups.append((active, (s.name,)))
    return groups


def _validate(self) -> list[str]:
    """Return a list of problems (empty when the settings are usable)."""
    return [p for p in (s.problem(getattr(self, s.name)) for s in SETTINGS) if p is not None]


def _docstring() -> str:
    lines = ["What the panel sets (declared in core.settings.SETTINGS).", ""]
    for s in SETTINGS:
        where = "" if s.exposed else " (core only)"
        lines.append(f"{s.name}: {s.label}{where} — {s.tooltip}")
    return "\n".join(lines)


RenderSettings = dataclasses.make_dataclass(
    "RenderSettings", [(s.name, s.type, dataclasses.field(default=s.default)) for s in SETTINGS],
    namespace={"validate": _validate, "__doc__": _docstring(), "__module__": __name__})
