"""What a render did: phase times, rays cast and skipped, lights, rows, clusters, skips taken."""
from __future__ import annotations

import time
import tracemalloc
from contextlib import contextmanager, nullcontext
from dataclasses import dataclass, field

# The stats line's name of a phase whose key says less (the keys stay: benchmarks read them).
PHASE_LABELS = {"cluster": "clustering", "vpl": "VPLs", "brute": "brute force"}


def _seconds(v: float) -> str:
    """A phase's time, compactly: two decimals below 10 s, one below 100 s, none above."""
    return f"{v:.2f}" if v < 10 else f"{v:.1f}" if v < 100 else f"{v:.0f}"


@dataclass
class RenderStats:
    """Counters filled in by every stage of a render.

    phase_seconds: wall time per phase name, in the order phases ran (the summary shows them all;
        the add-on's export comes first: :meth:`add_phase`)
    solver: the solver that ran; structure: its registry entry's account of what it built (a format
        string over ``rows`` and ``clusters``, see core.solvers.SolverInfo)
    pixel_samples: gather points per pixel; passes: solves they were traced in (one per sample)
    adaptive: the passes after the first traced only the pixels that need them (``core.adaptive``);
    adaptive_pixels: those pixels, of window_pixels
    rays_cast: occlusion rays traced (shadow rays); camera_rays: primary rays
    row_rays: the shadow rays of MRCS's sampled rows (AUTO's MRCS refinements' too), in ``rays_cast``
    rays_skipped: matrix elements whose unoccluded term was 0, so no ray was cast
    shading_evaluations: unoccluded terms computed without a ray (visibility clustering)
    bound_evaluations: light-tree node bounds computed without a ray (lightcuts' cuts)
    ray_seconds: wall time during which at least one occlusion query was running
    vpls: virtual point lights (indirect light) among ``lights``; vpl_paths: light paths started;
    path_rays: their closest-hit rays; vpl_dropped: VPLs left out for a non-finite value
    compensation_rays: the VPL clamp compensation's closest-hit rays (``core.vpl_compensation``, at
    most the clamp distance long); compensation_points: their hits, each shaded by brute force
    phase_peak_bytes: peak traced memory per phase, filled only while ``tracemalloc`` is tracing
        (a benchmark's choice: numpy's arrays are traced, at some cost in speed); phases restart
        tracemalloc's peak, so the render's overall peak is ``peak_traced_bytes``
    peak_traced_bytes: the largest traced memory seen from the first phase on (0 untraced)
    clusterings: light clusterings this render computed (one per solve of a clustering solver; a
        tensor chunk's, shared by its frames, counts in the first of them rendered: ``core.tensor``)
    reused_clusterings: solves that shaded a kept clustering instead of clustering (``mrcs.columns``:
        the adaptive passes with MRCS)
    temporal: how frames shared work, for the stats line ('' for a frame rendered on its own)
    error_estimate: the render's estimated relative L2 error against brute force of its light set
        (core/error_estimate.py; 0 for brute force, None when nothing was solved);
        estimate_rays: the shadow rays of its held-out pixels (not in ``rays_cast``)
    auto: what AUTO chose, for the stats line ('' for other solvers); stopped: why a render ended
        before its target ('' when it did not: Esc, the time limit)
    light_budget: the ``light_budget`` setting (samples per emitter; 0 automatic)
    budgets: ((emitter, K), …) the samples each emitter got from the automatic light budget
        (``core.lights.auto_budgets``; empty with a fixed budget)
    """
    solver: str = ""
    structure: str = ""
    lights: int = 0
    gather_points: int = 0
    pixel_samples: int = 0
    passes: int = 0
    adaptive: bool = False
    adaptive_pixels: int = 0
    window_pixels: int = 0
    rows: int = 0
    clusters: int = 0
    camera_rays: int = 0
    rays_cast: int = 0
    row_rays: int = 0
    rays_skipped: int = 0
    ray_seconds: float = 0.0
    shading_evaluations: int = 0
    bound_evaluations: int = 0
    nonfinite_values: int = 0
    vpls: int = 0
    vpl_paths: int = 0
    path_rays: int = 0
    vpl_dropped: int = 0
    compensation_rays: int = 0
    compensation_points: int = 0
    phase_seconds: dict = field(default_factory=dict)
    phase_peak_bytes: dict = field(default_factory=dict)
    peak_traced_bytes: int = 0
    clusterings: int = 0
    reused_clusterings: int = 0
    temporal: str = ""
    error_estimate: float | None = None
    estimate_rays: int = 0
    auto: str = ""
    stopped: str = ""
    light_budget: int = 0
    budgets: tuple = ()
    skips: list = field(default_factory=list)
    _t0: float = field(default_factory=time.perf_counter, repr=False)
    _open: list = field(default_factory=list, repr=False)

    def _fold_peak(self):
        """Fold tracemalloc's peak so far into every open phase, then restart the peak."""
        peak = tracemalloc.get_traced_memory()[1]
        self.peak_traced_bytes = max(self.peak_traced_bytes, peak)
        for name in self._open:
            self.phase_peak_bytes[name] = max(self.phase_peak_bytes.get(name, 0), peak)
        tracemalloc.reset_peak()

    @contextmanager
    def phase(self, name: str):
        """Time a phase: ``with stats.phase('rows'): ...``; its peak memory too while tracemalloc
        traces (phases may nest: an inner phase's peak counts for the outer one as well)."""
        t = time.perf_counter()
        tracing = tracemalloc.is_tracing()
        if tracing:
            self._fold_peak()
            self._open.append(name)
        try:
            yield
        finally:
            self.phase_seconds[name] = self.phase_seconds.get(name, 0.0) + time.perf_counter() - t
            if tracing and tracemalloc.is_tracing():
                self._fold_peak()
            if tracing:
                self._open.remove(name)

    def skip(self, message: str) -> None:
        """Record a work-saving rule that fired (docs/architecture.md §6)."""
        if message not in self.skips:
            self.skips.append(message)

    def add_phase(self, name: str, seconds: float, first: bool = False) -> None:
        """Count ``seconds`` of wall time spent outside core's own phases as phase ``name`` (the
        add-on's scene export, before the render); ``first`` puts it before the phases timed so far."""
        total = self.phase_seconds.get(name, 0.0) + float(seconds)
        if first:
            self.phase_seconds = {name: total, **{k: v for k, v in self.phase_seconds.items() if k != name}}
        else:
            self.phase_seconds[name] = total

    def phase_breakdown(self) -> str:
        """The phases' wall times [s] in the order they first ran, e.g. ``export 0.41, lights 0.05,
        setup 0.02, gather 0.10, rows 0.82, clustering 0.31, columns 1.50, film 0.02``; a phase's
        name as PHASE_LABELS gives it (the keys of ``phase_seconds`` stay as they are)."""
        return ", ".join(f"{PHASE_LABELS.get(k, k)} {_seconds(v)}" for k, v in self.phase_seconds.items())

    @property
    def total_seconds(self) -> float:
        return sum(self.phase_seconds.values())

    @property
    def ray_share(self) -> float:
        """Fraction of the render's wall time spent inside occlusion queries."""
        return self.ray_seconds / self.total_seconds if self.total_seconds > 0 else 0.0

    def summary(self) -> str:
        """One line for Blender's stats bar and the CLI."""
        parts = [f"{self.solver} {self.total_seconds:.2f} s"
                 + (f" ({self.phase_breakdown()})" if self.phase_seconds else ""),
                 f"{self.rays_cast / 1e6:.2f} M rays"
                 + (f" + {self.estimate_rays / 1e6:.2f} M estimate rays" if self.estimate_rays else "")
                 + f" ({self.rays_skipped / 1e6:.2f} M skipped)",
                 f"{self.lights} lights" + (f" ({self.vpls} VPLs)" if self.vpls else "")]
        if self.structure:
            parts.append(self.structure.format(rows=self.rows, clusters=self.clusters)
                         + (" in pass 0, its clusters in the adaptive passes" if self.reused_clusterings
                            else " per pass" if self.passes > 1 else ""))
        if self.pixel_samples > 1 and self.adaptive:
            parts.append(f"{self.pixel_samples} samples at {self.adaptive_pixels} of {self.window_pixels} pixels "
                         "(adaptive), 1 elsewhere")
        elif self.pixel_samples > 1:
            parts.append(f"{self.pixel_samples} samples")
        if self.budgets:
            ks = [int(k) for _, k in self.budgets]
            parts.append(f"K auto {min(ks)}" + (f"–{max(ks)}" if max(ks) > min(ks) else ""))
        elif self.light_budget > 0:
            parts.append(f"K {self.light_budget}")
        if self.shading_evaluations:
            parts.append(f"{self.shading_evaluations / 1e6:.1f} M shading terms")
        if self.bound_evaluations:
            parts.append(f"{self.bound_evaluations / 1e6:.1f} M bounds")
        if self.temporal:
            parts.append(self.temporal)
        if self.auto:
            parts.append(self.auto)
        if self.error_estimate is not None:
            parts.append((f"stopped ({self.stopped}) at " if self.stopped else "")
                         + f"est. error {100 * self.error_estimate:.1f} %")
        return " | ".join(parts)

    def report(self) -> str:
        """Several lines: the summary, each phase, ray share and the skips."""
        lines = [self.summary()]
        lines += [f"  {k:<10} {v:8.3f} s" + (f"  peak {self.phase_peak_bytes[k] / 1e6:9.1f} MB traced"
                                             if k in self.phase_peak_bytes else "")
                  for k, v in self.phase_seconds.items()]
        lines.append(f"  in ray queries {self.ray_seconds:.3f} s ({100 * self.ray_share:.0f} % of wall time)")
        if self.passes > 1 and self.adaptive:
            lines.append(f"  adaptive: 1 sample per pixel, then {self.pixel_samples - 1} passes at the "
                         f"{self.adaptive_pixels} of {self.window_pixels} pixels with edges, a solve each")
        elif self.passes > 1:
            lines.append(f"  {self.pixel_samples} samples per pixel in {self.passes} passes, a solve each")
        if self.estimate_rays:
            lines.append(f"  error estimate: {self.estimate_rays / 1e6:.2f} M rays (held-out pixels)")
        lines += self._budget_lines()
        if self.vpl_paths:
            lines.append(f"  {self.vpl_paths} light paths, {self.path_rays} path rays, {self.vpls} VPLs")
        if self.compensation_rays:
            lines.append(f"  clamp compensation: {self.compensation_rays} rays, "
                         f"{self.compensation_points} points shaded")
        if self.vpl_dropped:
            lines.append(f"  {self.vpl_dropped} VPLs with non-finite values were left out")
        lines += [f"  skip: {s}" for s in self.skips]
        if self.nonfinite_values:
            lines.append(f"  {self.nonfinite_values} non-finite values were set to 0")
        return "\n".join(lines)

    def _budget_lines(self) -> list:
        """The samples per emitter: each emitter and its K, or per kind (its count and K's range)
        when a kind has more than BUDGET_LINES emitters."""
        if not self.budgets:
            return [f"  light budget: {self.light_budget} samples per emitter"] if self.light_budget > 0 else []
        kinds: dict = {}
        for label, k in self.budgets:
            kinds.setdefault(str(label).split(" ")[0], []).append((str(label), int(k)))
        items = []
        for kind, entries in kinds.items():
            if len(entries) > BUDGET_LINES:
                ks = [k for _, k in entries]
                items.append(f"{len(entries)} {kind} {min(ks)}–{max(ks)}" if max(ks) > min(ks)
                             else f"{len(entries)} {kind} {ks[0]}")
            else:
                items += [f"{label} {k}" for label, k in entries]
        return ["  light budget automatic, samples per emitter: " + ", ".join(items)]


BUDGET_LINES = 4  # emitters of one kind listed one by one in the report; more are summarised


def phase(stats: "RenderStats | None", name: str):
    """``stats.phase(name)``, or a no-op context when there are no stats."""
    return stats.phase(name) if stats is not None else nullcontext()


def sub_progress(progress, start: float, end: float, message: str):
    """progress(fraction, message) mapped onto [start, end] of an outer progress, as a
    one-argument callback; None without an outer progress."""
    if progress is None:
        return None
    return lambda f: progress(start + (end - start) * f, message)
