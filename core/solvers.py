"""The solver registry: the one place a solver is named.

``SOLVERS`` maps a solver id (the value of ``RenderSettings.solver`` and of ``scene.rowcol.solver``)
to its :class:`SolverInfo`. The render pipeline, the panel's enum and tooltips, and the settings'
validation all read it, so a new solver is one module plus one entry here (in the spirit of
pbrt-v4's ``LightSampler::Create``).

A solver module provides ``solve(ctx: SolveContext) -> result`` (``core.solve_context``): the
context carries the gather points, the film window, the lights, the tracer, the ray offset, the
scene diagonal, the RenderSettings, the random streams, the stats and the progress and preview
callbacks; the result has ``radiance`` (m, 3) float64 and ``warnings`` (user-facing messages).

Imports: ``core.settings`` imports this module, so neither it nor a solver module imports
``core.settings`` or ``core.render`` when it is imported (type hints under ``TYPE_CHECKING``).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Callable

from . import auto, lightcuts, lightslice, matrix, mrcs, visibility_clustering

if TYPE_CHECKING:
    from .settings import RenderSettings


@dataclass(frozen=True)
class SolverInfo:
    """One solver.

    id: the enum value ('MRCS'); label: the panel's name; description: the tooltip (what it does,
    what it costs in shadow rays); settings: names of the RenderSettings fields it reads, in the
    order the Sampling panel shows them; solve(ctx) → result with ``radiance`` (m, 3) float64;
    budget(settings) → the light count at or below which brute force is exact and no dearer
    (None: no such shortcut); structure: the stats line's account of what it built, formatted with
    the RenderStats fields ``rows`` and ``clusters`` ('' when there is nothing to say); row_setting: the
    setting that counts its sampled rows ('rows', 'slices'; None: no rows), whose rows × lights rays an
    adaptive pass at few pixels weighs against brute force (``core.render._cheaper_solver``)."""
    id: str
    label: str
    description: str
    settings: tuple[str, ...]
    solve: Callable | None = None
    budget: Callable | None = None
    structure: str = ""
    row_setting: str | None = None


# budgets: the rule render.py applied before the registry (docs/architecture.md §6); with as many
# columns as lights a solver is brute force at an extra rows' cost, so brute force takes over

def _mrcs_budget(s: RenderSettings) -> int:
    """MRCS: rows + columns lights."""
    return s.rows + s.columns


def _visibility_clustering_budget(s: RenderSettings) -> int:
    """Visibility clustering: visibility_clusters lights (its shadow rays per gather point)."""
    return s.visibility_clusters


def _lightslice_budget(s: RenderSettings) -> int:
    """LightSlice: slice_columns lights (its shadow rays per gather point)."""
    return s.slice_columns


def _lightcuts_budget(s: RenderSettings) -> int:
    """Lightcuts: cut_size lights (at most its shadow rays per gather point, beside the pilot)."""
    return s.cut_size


SOLVERS: dict[str, SolverInfo] = {info.id: info for info in (
    SolverInfo(
        'MRCS', "Row-Column Sampling",
        "Matrix row-column sampling (Hasan et al. 2007): compute a few full rows to learn how the "
        "lights relate, cluster the lights and render one representative column per cluster. "
        "Cost rows × lights + columns × pixels shadow rays instead of pixels × lights",
        ("rows", "columns"),
        solve=mrcs.solve, budget=_mrcs_budget, structure="{rows} rows, {clusters} clusters", row_setting="rows"),
    SolverInfo(
        'VISIBILITY_CLUSTERING', "Visibility Clustering",
        "Visibility clustering (Davidovic et al. 2010): every light shades every pixel exactly "
        "(no rays), only visibility is shared within clusters of lights. Cost rows × lights + "
        "visibility clusters × pixels shadow rays plus the shading terms of the visible clusters' "
        "lights (at most pixels × lights); least error "
        "where shadows are coherent but lights are many",
        ("rows", "visibility_clusters"),
        solve=visibility_clustering.solve, budget=_visibility_clustering_budget,
        structure="{rows} rows, {clusters} clusters", row_setting="rows"),
    SolverInfo(
        'LIGHTSLICE', "LightSlice",
        "LightSlice (Ou and Pellacini 2011): row-column sampling whose light clustering is refined "
        "per slice of similar pixels, so each part of the image gets representatives of the lights "
        "that matter there. Cost slices × lights + slice columns × pixels shadow rays",
        ("slices", "slice_neighbors", "global_clusters", "slice_columns"),
        solve=lightslice.solve, budget=_lightslice_budget, structure="{rows} slices, {clusters} clusters per slice",
        row_setting="slices"),
    SolverInfo(
        'LIGHTCUTS', "Lightcuts",
        "Stochastic lightcuts per slice of similar pixels (Walter et al. 2005, Yuksel 2019): a tree of "
        "the lights is cut per slice so that each light that matters there is shaded on its own and "
        "the others in clusters, each by one randomly drawn light; unbiased, no hot spots next to "
        "lights. Cost up to cut size + 32 shadow rays per pixel, no rows",
        ("cut_size", "cut_error"),
        solve=lightcuts.solve, budget=_lightcuts_budget, structure="{rows} slices, {clusters} nodes per cut"),
    SolverInfo(
        'BRUTE_FORCE', "Brute Force",
        "Every pixel against every light with a shadow ray each: the exact reference, "
        "cost pixels × lights shadow rays",
        (),
        solve=matrix.brute_force),
    SolverInfo(  # last: Blender keeps an enum's index in files, so earlier entries keep theirs
        'AUTO', "Automatic",
        "Refine until the estimated error is below Target Error (or Time Limit is reached): brute "
        "force where it is cheaper, otherwise Row-Column Sampling or Lightcuts, whichever the first "
        "refinement measures to be more efficient, with rows and columns doubled at every "
        "refinement. Each refinement is shown as it completes; Esc keeps the last one",
        ("target_error", "time_limit"),
        solve=auto.solve, structure=""),
)}

DEFAULT_SOLVER = 'AUTO'      # what a new scene renders with (MRCS before issue 13)
REFERENCE_SOLVER = 'BRUTE_FORCE'  # exact: the fallback where a solver's budget covers every light
