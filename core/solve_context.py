"""What every solver is given and what it gives back (the registry: ``core.solvers``).

A solver is a function ``solve(ctx: SolveContext) -> SolveResult``: it reads the gather points,
lights, tracer and its own settings from the context, draws only from the context's streams, and
returns the radiance of every gather point with any warning meant for the user.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Callable, Protocol

if TYPE_CHECKING:  # type hints only: core.settings imports the registry, which imports this module
    import numpy as np

    from .gather import GatherPoints, Window
    from .lights import LightSet
    from .settings import RenderSettings
    from .stats import RenderStats
    from .streams import Streams
    from .visibility import RayTracer


@dataclass(frozen=True)
class SolveContext:
    """One solve: the matrix's rows (gather points) and columns (lights) and how to evaluate them.

    gp: the m gather points (rows); window: the film window they lie in (pixel indices of gp.pixel);
    lights: the n lights (columns), VPLs included; tracer: the shadow-ray tracer (its
    ``check_cancel()`` raises RenderCancelled); delta: ray offset and segment shortening [m];
    scale: the scene diagonal [m] (the kept triangles' box); settings: the RenderSettings (each
    solver reads the fields its ``SolverInfo.settings`` names); streams: the render's random
    streams (``core.streams``); stats: RenderStats to fill in, or None; progress(fraction in
    [0, 1], message) or None; preview(partial radiance (m, 3) float64) about once a second during
    the final pass, or None; film: the pass's Film (``core.gather``: its ``radiance`` (P, 3) holds
    the light the camera sees without a solve, the background and visible emitters), or None
    (AUTO measures its error against the image, film included); light_ids: (n,) int64, each
    light's identity across frames (``vpl.light_identities``: a direct light's index, a VPL's
    bounce and light path; ``core.tensor`` matches a chunk's frames by it), or None (the index)."""
    gp: GatherPoints
    window: Window
    lights: LightSet
    tracer: RayTracer
    delta: float
    scale: float
    settings: RenderSettings
    streams: Streams
    stats: RenderStats | None = None
    progress: Callable[[float, str], None] | None = None
    preview: Callable[[np.ndarray], None] | None = None
    film: object | None = None
    light_ids: np.ndarray | None = None


class SolveResult(Protocol):
    """What ``solve`` returns (each solver's result dataclass has these and more).

    radiance: (m, 3) float64 outgoing radiance of every gather point [W/(m²·sr)];
    warnings: user-facing messages about this solve (e.g. rows that saw no light)."""
    radiance: np.ndarray
    warnings: list[str]
