"""AUTO: a target error instead of a solver and its counts (issue 13; docs/architecture.md §14).

One pass of AUTO is a sequence of **refinements**, each a complete, independent solve of the pass's
gather points by a registered solver at a budget that doubles from one refinement to the next:

1. **Brute force where it is cheaper.** With n lights and m gather points, when brute force's
   m · n shadow rays cost at most ``BRUTE_FORCE_SHARE`` × the least that refining costs
   (``refining_floor``: MRCS's first refinement and the cheaper of Lightcuts' trial and MRCS's
   second), by the CPU cost model below, the pass is brute force: exact, and no dearer.
2. **The first refinement measures the matrix.** MRCS with ``FIRST_ROWS`` rows and
   ``FIRST_COLUMNS`` columns, then Lightcuts with cut size ``FIRST_CUT`` unless MRCS is predicted
   to reach ``TRIAL_ERROR`` for less than that trial alone costs, or MRCS's rows show lights that
   matter widely and the trial costs more than MRCS's next refinement (``lightcuts_trial_pays``:
   the demo's Cornell box, the temple, whose Lightcuts overhead is large). After the
   first, the held-out pixels of the error estimate are drawn from its image and their exact
   radiance subsampled (``core.error_estimate``: the same pixels, rays and stream the render's
   estimate uses, so the render adopts them and pays nothing more). Each refinement's own squared
   error e_k² on them gives its efficiency 1 / (e_k² · work_k), work_k its CPU time predicted by
   the cost model (``cost``, in nanoseconds: rays × the scene's ray cost, which ``ray_cost``
   predicts from its shadow casters' triangle count (``scene_features``), MRCS's clustering,
   Lightcuts' overheads per point, analytic emitter and refinement; weighted by constants a bench
   measured; counted, so
   deterministic): MRCS wins where the reduced matrix is low rank (a
   few clusters of lights explain every pixel: sky, sun, area lights, indirect light), Lightcuts
   where lights are local (a light matters to a few pixels only: the hall, the street). The more
   efficient solver is kept for the refinements that follow. With ``LOCALITY_RULE`` the column
   locality of MRCS's first rows chooses instead (``locality_choice``) and the other solver's step
   is skipped (off: docs/benchmarks.md says why).
3. **Refinements** double the kept solver's budget (MRCS: rows and columns; Lightcuts: the cut size,
   its cut error falling by √2), each with the streams where the last one left them: new rows where
   the last image was least certain ("row/column alternation": MRCS's rows are drawn half in
   uniform tiles, half ∝ the squared difference of the last two refinements' images, an unbiased
   per-pixel estimate of their summed squared error, weighted by 1/√(r · p) so that the clustering
   still minimises the image's error, and the clusters that carry it are split by MRCS's
   clustering on those rows), and twice the columns. No column is thrown away: the refinements'
   images are unbiased and independent, and AUTO's image is their average weighted by 1/e_k²,
   whose error is estimated on the held-out pixels directly.
4. **It stops** when the estimated relative error of the pass's image (film included) is at most
   ``target_error``; when the next refinement, predicted to take twice the last one's time, would
   end after ``time_limit`` (seconds per render, shared evenly by the pixel-sample passes; 0 = no
   limit); when brute force of the pass is predicted to be cheaper than the refinements still
   needed to bring the estimate to the target (``remaining_work``, from the kept solver's measured
   work growth and convergence; the pass is then finished by brute force: exact); or at Esc,
   after at least one complete refinement: the result is then the last complete refinement
   (``AutoResult.stopped``).

The refinement budgets and the trial rule do not depend on the target, so a tighter target runs the
same refinements as a looser one, and more, or finishes by brute force sooner (exact): its error is
never larger (tests/core/test_auto.py). Each refinement goes to ``ctx.preview`` (the Image Editor
while F12 runs).
"""
from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from . import clustering, error_estimate, lightcuts, matrix, mrcs
from .errors import RenderCancelled
from .stats import phase

if TYPE_CHECKING:
    from .solve_context import SolveContext

FIRST_ROWS, FIRST_COLUMNS = 100, 300   # MRCS's first refinement
FIRST_CUT, FIRST_CUT_ERROR = 100, 0.04  # Lightcuts' first refinement
GROWTH = 2                             # budget factor from one refinement to the next
MAX_REFINEMENTS = 12                   # 2^11 × the first budget at most
BRUTE_FORCE_SHARE = 2.0                # brute force when its work ≤ this × the least refining costs
IMPORTANCE_ROWS = 0.5                  # share of MRCS's rows drawn where the last images disagree
# AUTO's CPU cost model: a refinement's CPU time in nanoseconds (of the machine it was fitted on),
# predicted from counted quantities and the scene's shadow-casting geometry only, so that the
# choices do not depend on the machine's load or the thread count. A scene's ray cost, ``ray_ns``:
# brute force's CPU time per shadow ray (its shading and skipped elements included), RAY_NS[0] +
# RAY_NS[1] · √triangles (``scene_features``; measured 108-475 ns, predicted within 0.89-1.13×).
# Each solver's rays cost RAY_COST × that; its clustering and its overheads (per gather point, per
# analytic emitter, per refinement) are the same in every scene. Fitted by
# examples/bench/auto_cost.py (relative least squares, non-negative, on brute force and 4
# refinements of each solver, Lightcuts' trial always run, on the five quick bench scenes and the
# demo's Cornell box, 2026-12-15 15:23-15:27 UTC, load 8-11, after Lightcuts' pure cuts
# (PURE_GROWTH 3); predictions 0.59-1.30× the measured CPU; docs/benchmarks.md).
RAY_NS = (103.0, 0.623)                # brute force's CPU per ray: base + per √triangle [ns]
RAY_COST = {"MRCS": 1.27, "LIGHTCUTS": 1.0, "BRUTE_FORCE": 1.0}  # per shadow ray cast, × ray_ns
SKIP_COST = 0.0                        # per element evaluated without a ray [ns]
BOUND_COST = 0.0                       # per light-tree node bound [ns] (the fit: nothing apart from the overhead)
CLUSTER_COST = 0.167                   # per MRCS rows × lights × clusters (its clustering) [ns]
POINT_COST = {"LIGHTCUTS": 32.9e3}     # per gather point (Lightcuts: pilot, slices, cuts, small tasks) [ns]
ANALYTIC_POINT_COST = {"LIGHTCUTS": 0.0}  # per gather point of a pass with analytic emitters [ns] (the fit: 0)
EMITTER_POINT_COST = {"LIGHTCUTS": 0.0}   # per gather point × analytic emitter [ns] (the fit: 0 since pure cuts)
EMITTER_COST = {"LIGHTCUTS": 325e6}    # per analytic emitter and refinement (Lightcuts since pure cuts) [ns]
REFINEMENT_COST = {"LIGHTCUTS": 104e6}  # per refinement (Lightcuts: its tree and tasks) [ns]
TRIAL_ERROR = 0.01                     # Lightcuts' trial is skipped when MRCS reaches this error for less (below)
PRIOR_ALPHA = {"MRCS": 2.0}            # error² ∝ work^(−α) before two refinements measure α (MRCS's bench
                                       # median 2; Lightcuts' ranges 0.7-4: none, its second measures it)
WIDE_ABOVE = 0.5                       # ... or its rows' column locality is at least this and the trial is dear
MIN_WORK_GROWTH = 1.05                 # the least work growth per refinement ``remaining_work`` assumes,
MIN_ERROR_FALL, MAX_ERROR_FALL = 1.25, 16.0  # and the range of its fall of error² per refinement
ROW_BYTES = 1 << 29                    # MRCS's rows grow while the reduced matrix stays below 512 MB
LOCALITY_RULE = False                  # choose the solver by column locality instead of a step of each
LOCAL_BELOW, DIRECTIONAL_ABOVE = 0.25, 0.95  # the rule's thresholds (docs/benchmarks.md)


@dataclass
class Refinement:
    """One refinement: the solver and budget it ran with, its shadow rays, wall and CPU seconds
    (the process's), its squared error estimated on the held-out pixels (absolute, Σ over pixels
    of ‖ΔI‖²) and relative (``relative``: its image's own estimated relative error), and its work
    (``work``: ``cost`` of its ``counts``, what AUTO's choices compare, deterministic)."""
    solver: str
    budget: dict
    rays: int
    seconds: float
    error2: float
    cpu: float = 0.0
    work: float = 0.0
    relative: float = float("inf")
    counts: dict = field(default_factory=dict)


@dataclass
class AutoResult:
    """radiance: (m, 3) float64 [W/(m²·sr)], AUTO's image of the pass; held_out: the error
    estimate's held-out pixels (None when exact); estimate: the pass's estimated relative error;
    exact: brute force made it exact; solver: the solver AUTO kept; refinements: what ran, in order;
    stopped: '' when it reached its target, else why it stopped ('Esc', 'time limit');
    warnings: user-facing messages; measure: MRCS's first rows' column locality, directional share
    and the locality rule's choice (``locality_choice``); clustering: the last MRCS refinement's
    (None without one), which the adaptive passes shade from (``mrcs.columns``)."""
    radiance: np.ndarray
    held_out: error_estimate.HeldOut | None
    estimate: float
    exact: bool
    solver: str
    refinements: list = field(default_factory=list)
    stopped: str = ""
    warnings: list = field(default_factory=list)
    measure: dict = field(default_factory=dict)
    clustering: mrcs.Clustering | None = None


FEATURE_CHUNK = 1 << 20                # triangles whose areas are summed at once (scene_features)


def scene_features(vertices: np.ndarray, triangles: np.ndarray) -> dict:
    """What predicts a scene's CPU time per shadow ray, from its shadow-casting geometry alone
    (deterministic): ``triangles``, their count t, and ``depth`` = 2 A / S, A the triangles' total
    area and S the surface area of their bounding box: by Cauchy–Crofton the mean number of
    triangles a random line through the box crosses (2 for a closed room's walls, more for
    clutter), i.e. how many surfaces a ray meets. Only the count predicts the bench scenes' ray
    cost (docs/benchmarks.md); the depth is reported beside it.

    vertices: (v, 3) float32 [m]; triangles: (t, 3) int32 into them. Sums in float64 over chunks
    of ``FEATURE_CHUNK`` triangles."""
    tris = np.asarray(triangles).reshape(-1, 3)
    if not len(tris):
        return dict(triangles=0, depth=0.0)
    v = np.asarray(vertices, np.float32).reshape(-1, 3)
    used = v[np.unique(tris)]
    lo, hi = used.min(0).astype(np.float64), used.max(0).astype(np.float64)
    e = np.maximum(hi - lo, 1e-12 * max(float(np.max(hi - lo)), 1e-30))
    box = 2.0 * (e[0] * e[1] + e[1] * e[2] + e[2] * e[0])
    area = 0.0
    for a in range(0, len(tris), FEATURE_CHUNK):
        t = tris[a:a + FEATURE_CHUNK]
        p0 = v[t[:, 0]].astype(np.float64)
        cross = np.cross(v[t[:, 1]] - p0, v[t[:, 2]] - p0)
        area += 0.5 * float(np.sum(np.sqrt(np.einsum("ij,ij->i", cross, cross))))
    return dict(triangles=int(len(tris)), depth=float(2.0 * area / box) if box > 0 else 0.0)


def mrcs_budget(k: int, n: int = 0) -> dict:
    """MRCS's rows and columns at refinement k of the schedule for n lights: the rows stop growing
    where the reduced matrix (12 bytes per row and light) would pass ``ROW_BYTES``."""
    rows = min(FIRST_ROWS * GROWTH ** k, max(FIRST_ROWS, ROW_BYTES // (12 * max(n, 1))))
    return dict(rows=int(rows), columns=FIRST_COLUMNS * GROWTH ** k)


def lightcuts_budget(k: int, n: int = 0) -> dict:
    """Lightcuts' cut size and cut error at refinement k of the schedule (n: unused)."""
    return dict(cut_size=FIRST_CUT * GROWTH ** k, cut_error=FIRST_CUT_ERROR / np.sqrt(GROWTH) ** k)


SCHEDULES = {"MRCS": mrcs_budget, "LIGHTCUTS": lightcuts_budget}


def predicted_rays(solver: str, budget: dict, m: int, n: int) -> int:
    """Shadow rays a refinement casts at most: MRCS rows · n + columns · m; Lightcuts (pilot + cut
    size) per gather point; never more than brute force's m · n."""
    if solver == "MRCS":
        return min(budget["rows"] * n + budget["columns"] * m, m * n + budget["rows"] * n)
    return m * min(n, lightcuts.PILOT_SIZE + budget["cut_size"])


def _model_counts(solver: str, budget: dict, m: int, n: int, emitters: int) -> dict:
    """The cost model's counts a refinement has by its budget and the pass: MRCS's clustering (rows
    × lights × clusters), the gather points (all; those of a pass with analytic emitters), the
    gather points × analytic emitters, the analytic emitters, and the refinement itself (1)."""
    counts = dict(points=m, emitter_points=m * emitters, analytic_points=m if emitters else 0, emitters=emitters,
                  refinements=1)
    if solver == "MRCS":
        counts["cluster"] = min(budget["rows"], m) * n * min(budget["columns"], n)
    return counts


def predicted_work(solver: str, budget: dict, m: int, n: int, emitters: int = 0,
                   ray_ns: float = RAY_NS[0]) -> float:
    """``cost`` of a refinement predicted from its budget (``predicted_rays``, ``_model_counts``;
    emitters: the analytic emitters among the lights; ray_ns: the scene's ray cost, ``ray_cost``)."""
    counts = _model_counts(solver, budget, m, n, emitters)
    return cost(solver, dict(rays=predicted_rays(solver, budget, m, n), **counts), ray_ns)


def ray_cost(features: dict) -> float:
    """A scene's CPU time per brute-force shadow ray [ns] from ``scene_features``: RAY_NS[0] +
    RAY_NS[1] · √triangles (Embree's traversal grows with the BVH, which leaves the caches)."""
    return float(RAY_NS[0] + RAY_NS[1] * np.sqrt(max(features.get("triangles", 0), 0)))


def refining_floor(m: int, n: int, emitters: int = 0, ray_ns: float = RAY_NS[0]) -> float:
    """The least work refining can cost [ns]: MRCS's first refinement and then the cheaper of
    Lightcuts' trial and MRCS's second refinement (AUTO runs at least two refinements before it
    trusts its estimate)."""
    first = predicted_work("MRCS", mrcs_budget(0, n), m, n, emitters, ray_ns)
    return first + min(predicted_work("LIGHTCUTS", lightcuts_budget(0, n), m, n, emitters, ray_ns),
                       predicted_work("MRCS", mrcs_budget(1, n), m, n, emitters, ray_ns))


def lightcuts_trial_pays(mrcs_first: Refinement, trial_work: float, locality: float = 0.0) -> bool:
    """Whether Lightcuts' first refinement (``trial_work``, predicted) is worth running after
    MRCS's first. It is skipped (1) when MRCS is predicted to reach ``TRIAL_ERROR`` for less than
    the trial alone would cost (then Lightcuts cannot win, however well it converged), i.e. when
    trial_work > max(GROWTH · W, 2 W (e/TRIAL_ERROR)² − W) with W and e MRCS's work and estimated
    relative error (error² ∝ 1/work, the doubling schedule's total); or (2) when MRCS's first rows
    show lights that matter widely (column ``locality`` ≥ ``WIDE_ABOVE``: the low-rank matrix
    MRCS is for) and the trial costs more than MRCS's next refinement (GROWTH · W). The rule does
    not read the target, so a tighter target still runs the same refinements first."""
    e, w = mrcs_first.relative, mrcs_first.work
    if not (np.isfinite(e) and w > 0):
        return True
    if locality >= WIDE_ABOVE and trial_work > GROWTH * w:
        return False
    return trial_work <= max(GROWTH * w, 2.0 * w * (e / TRIAL_ERROR) ** 2 - w)


def _mrcs_rows(ctx: SolveContext, n_rows: int, disagreement: np.ndarray | None):
    """MRCS's rows for a refinement: (indices (r,), row weights (r,)). Without ``disagreement``
    MRCS's own tiles (weight 1); with it (per gather point, ≥ 0), a share IMPORTANCE_ROWS of them
    drawn ∝ a mixture of it and uniform, weighted 1/√(r·p) relative to the tiles' uniform rows."""
    gp, rng = ctx.gp, ctx.streams.rows
    m = len(gp)
    if disagreement is None or not np.any(disagreement > 0) or n_rows >= m:
        return mrcs.pick_rows(gp, ctx.window, n_rows, rng), None
    n_imp = int(n_rows * IMPORTANCE_ROWS)
    tiles = mrcs.pick_rows(gp, ctx.window, n_rows - n_imp, rng)
    p = 0.5 / m + 0.5 * disagreement / disagreement.sum()
    order = error_estimate.morton_order(gp.pixel, ctx.window.width)
    cdf = np.cumsum(p[order])
    cdf /= cdf[-1]
    u = (rng.random() + np.arange(n_imp)) / n_imp
    extra = order[np.minimum(np.searchsorted(cdf, u, side="right"), m - 1)]
    rows = np.concatenate([tiles, extra])
    # a mixture estimator of the rows' population: each row stands for 1/(r_t/m + r_i p) gather points
    dens = len(tiles) / m + n_imp * p[rows]
    weight = 1.0 / np.sqrt(dens * m)
    return rows, weight


def locality_choice(locality: float, directional: float) -> str | None:
    """The solver the measured rule of docs/benchmarks.md ('Which scenes Lightcuts is for') picks
    from MRCS's first rows: Lightcuts where the lights are local (column locality below
    ``LOCAL_BELOW``), MRCS where the light matters widely and comes from directional lights
    (directional share at least ``DIRECTIONAL_ABOVE``), else None (both are tried)."""
    if locality < LOCAL_BELOW:
        return "LIGHTCUTS"
    if directional >= DIRECTIONAL_ABOVE:
        return "MRCS"
    return None


def _mrcs_refinement(ctx: SolveContext, budget: dict, disagreement, measure: dict | None = None,
                     kept: list | None = None):
    """One MRCS refinement (``mrcs.solve``'s steps with AUTO's rows): radiance (m, 3) float64.
    kept: a list that gets its clustering (``mrcs.Clustering``) in place of what it held.
    measure: a dict that gets the rows' ``locality`` and ``directional`` share and the rule's
    ``choice`` (``locality_choice``); with LOCALITY_RULE and the choice Lightcuts, the refinement
    stops after its rows and returns None (no clustering, no columns)."""
    gp, lights, tracer, delta, stats = ctx.gp, ctx.lights, ctx.tracer, ctx.delta, ctx.stats
    rows, weight = _mrcs_rows(ctx, budget["rows"], disagreement)
    with phase(stats, "rows"), mrcs.row_rays(stats):
        rho = matrix.reduced_matrix(gp.subset(rows), lights, tracer, delta, stats)
    if measure is not None:
        measure["locality"] = lightcuts.column_locality(rho)
        measure["directional"] = lightcuts.directional_share(rho, lights)
        measure["choice"] = locality_choice(measure["locality"], measure["directional"])
        if LOCALITY_RULE and measure["choice"] == "LIGHTCUTS":
            return None
    with phase(stats, "cluster"):
        if weight is not None:
            rho.reshape(len(rho), len(rows), 3)[:] *= weight.astype(np.float32)[None, :, None]
        norms = clustering.column_norms(rho)
        light_sums = mrcs.light_luminance(rho) if mrcs.RATIO_FROM_REPRESENTATIVES and lights.emitters is not None \
            else None
        labels, _ = mrcs.global_clustering(rho, norms, budget["columns"], lights, ctx.streams.clustering,
                                           tracer.check_cancel, in_place=True, with_cost=False)
        del rho
        chosen, w = mrcs.representatives(lights, labels, norms, ctx.streams.representatives)
    if stats is not None:
        stats.rows, stats.clusters = len(rows), len(chosen)
    if kept is not None:
        kept[:] = [mrcs.Clustering(labels, norms, light_sums, len(lights), chosen, w, len(rows))]  # the last only
    with phase(stats, "columns"):
        return matrix.shade_sum(gp, mrcs.column_lights(lights, labels, chosen, w, light_sums), tracer, delta, stats)


def _lightcuts_refinement(ctx: SolveContext, budget: dict) -> np.ndarray:
    settings = dataclasses.replace(ctx.settings, cut_size=int(budget["cut_size"]),
                                   cut_error=float(budget["cut_error"]))
    return lightcuts.solve(dataclasses.replace(ctx, settings=settings, preview=None, progress=None)).radiance


def _image(ctx: SolveContext, radiance: np.ndarray) -> np.ndarray:
    """The pass's image (P, 3) float64 from radiance (the film's own light, when known, included)."""
    win = ctx.window
    film = getattr(ctx, "film", None)
    img = np.zeros((win.width * win.height, 3)) if film is None else np.array(film.radiance, np.float64)
    np.add.at(img, ctx.gp.pixel, radiance * ctx.gp.weight)
    return img


def solve(ctx: SolveContext) -> AutoResult:
    """AUTO's radiance of the pass's gather points (module docstring): refinements until the
    estimated error is at most ``ctx.settings.target_error`` or ``time_limit`` is reached.
    Streams: rows, clustering, representatives (the solvers'), estimate (the held-out pixels)."""
    gp, lights, stats, settings = ctx.gp, ctx.lights, ctx.stats, ctx.settings
    m, n = len(gp), len(lights)
    start = time.perf_counter()
    limit = float(settings.time_limit) * float(gp.weight) if settings.time_limit > 0 else np.inf
    target = float(settings.target_error)

    def say(f, msg):
        if ctx.progress is not None:
            ctx.progress(float(min(max(f, 0.0), 1.0)), msg)

    first = [("MRCS", mrcs_budget(0, n)), ("LIGHTCUTS", lightcuts_budget(0, n))]
    emitters = len(np.unique(lights.emitter[lights.emitter >= 0]))
    ray_ns = ray_cost(scene_features(*_shadow_geometry(ctx.tracer)))
    if cost("BRUTE_FORCE", dict(rays=m * n), ray_ns) <= BRUTE_FORCE_SHARE * refining_floor(m, n, emitters, ray_ns):
        say(0.0, "Brute force (cheaper than refining)")
        radiance = matrix.brute_force(dataclasses.replace(ctx, settings=settings)).radiance
        if stats is not None:
            stats.auto = f"AUTO: brute force ({n} lights × {m} points is cheaper than refining)"
        return AutoResult(radiance, None, 0.0, True, "BRUTE_FORCE",
                          [Refinement("BRUTE_FORCE", {}, m * n, time.perf_counter() - start, 0.0)])
    brute_work = np.inf  # the work of brute force of the pass, from the held-out pixels' exact rows

    done: list[Refinement] = []
    images: list[np.ndarray] = []
    held = None
    combined = None
    estimate = np.inf
    stopped = ""
    kept = "MRCS"
    step = {"MRCS": 0, "LIGHTCUTS": 0}
    disagreement = None
    exact = False
    measure: dict = {}  # MRCS's first rows: column locality, directional share, the rule's choice
    rule = None         # the solver the locality rule chose (LOCALITY_RULE)
    trial = True        # Lightcuts' first refinement runs (``lightcuts_trial_pays``)
    clusterings: list = []  # the last MRCS refinement's clustering (AutoResult.clustering)

    def combine():
        """Images weighted by 1/ê_k², their errors over the whole image (``image_errors``), and the
        combination's relative error: the larger of the held-out pixels' estimate of it (which sees
        a bias the images share) and Σ λ_k² ê_k² (which sees hot spots the held-out draws missed)."""
        errors = image_errors()
        lam = _weights(errors)
        radiance = sum(w * im for w, im in zip(lam, images))
        img = _image(ctx, radiance)
        diff = (held.exact - radiance[held.index]) * gp.weight
        noise = held.noise * gp.weight
        held_est = error_estimate.relative_error(img, held.pixel, diff, held.weight, noise)
        ref2 = error_estimate.reference_norm2(img, held.pixel, diff, held.weight, noise)
        model2 = float(np.sum(lam ** 2 * errors)) * float(gp.weight) ** 2
        return radiance, float(np.sqrt(max(held_est ** 2, model2 / ref2 if ref2 > 0 else 0.0)))

    def image_errors() -> np.ndarray:
        """Each refinement's squared error over the whole image, ê_k² (radiance units): from the
        pairwise disagreements of the refinements, E‖I_a − I_b‖² = e_a² + e_b² for independent
        unbiased images (least squares over every pair; two images split their disagreement as
        the held-out pixels split their errors), never below the held-out pixels' own estimate."""
        held_e2 = np.array([r.error2 for r in done])
        # the kept solver's refinements among themselves once it has two (the other solver's one
        # refinement may err far more, and its pairs would only blur the fit), else all of them
        own = [i for i, r in enumerate(done) if r.solver == kept]
        group = own if len(own) >= 2 else list(range(len(done)))
        if len(group) < 2:
            return held_e2
        pairs = [(a, b) for i, a in enumerate(group) for b in group[i + 1:]]
        seen = np.array([float(np.sum((images[a] - images[b]) ** 2)) for a, b in pairs])
        out = held_e2.copy()
        if len(group) == 2:
            total = held_e2[group].sum()
            split = held_e2[group] / total if total > 0 else np.full(2, 0.5)
            out[group] = np.maximum(held_e2[group], seen[0] * split)
            return out
        design = np.zeros((len(pairs), len(group)))
        for row, (a, b) in enumerate(pairs):
            design[row, group.index(a)] = design[row, group.index(b)] = 1.0
        fit = np.linalg.lstsq(design, seen, rcond=None)[0]
        out[group] = np.maximum(held_e2[group], fit)
        return out

    try:
        plan = list(first)
        while len(done) < MAX_REFINEMENTS:
            if done and time.perf_counter() - start + GROWTH * done[-1].seconds > limit:
                stopped = "time limit"
                break
            if plan:
                solver, budget = plan.pop(0)
            else:
                solver, budget = kept, SCHEDULES[kept](step[kept], n)
                if _brute_force_is_cheaper(done, kept, target, brute_work, estimate, MAX_REFINEMENTS - len(done)):
                    say(0.95, "Brute force (cheaper than refining further)")
                    t, r0, c0, k0 = time.perf_counter(), _rays(stats), time.process_time(), _counts(stats)
                    images, exact = [matrix.shade_sum(gp, lights, ctx.tracer, ctx.delta, stats)], True
                    counts = {key: v - k0[key] for key, v in _counts(stats).items()}
                    done.append(Refinement("BRUTE_FORCE", {}, _rays(stats) - r0, time.perf_counter() - t, 0.0,
                                           time.process_time() - c0, cost("BRUTE_FORCE", counts, ray_ns), 0.0, counts))
                    combined, estimate = images[0], 0.0
                    if ctx.preview is not None:
                        ctx.preview(combined)
                    break
            say(1.0 - 0.5 ** (len(done) + 1), f"Refinement {len(done) + 1}: {_describe(solver, budget)}")
            t, r0, c0, k0 = time.perf_counter(), _rays(stats), time.process_time(), _counts(stats)
            image = (_mrcs_refinement(ctx, budget, disagreement, measure if not done and not measure else None,
                                      clusterings)
                     if solver == "MRCS" else _lightcuts_refinement(ctx, budget))
            if LOCALITY_RULE and measure.get("choice") and not rule:
                rule = kept = measure["choice"]  # the rows' locality chose: the other solver's step is skipped
                plan = [p for p in plan if p[0] == kept]
                if image is None:  # local lights: MRCS stopped after its rows
                    step["MRCS"] += 1
                    continue
            step[solver] += 1
            cpu = time.process_time() - c0
            if held is None:  # the held-out pixels, drawn from the first image
                with phase(stats, "estimate"):
                    held = error_estimate.held_out(gp, image, ctx.window.width, lights, ctx.tracer, ctx.delta,
                                                   ctx.streams.estimate, stats,
                                                   solver_rays=sum(predicted_rays(s, b, m, n) for s, b in first))
                    lit = held.full_rays * m / max(len(held.index), 1)  # brute force's rays, predicted
                    brute_work = cost("BRUTE_FORCE", dict(rays=lit, skipped=m * n - lit), ray_ns)
            diff = held.exact - image[held.index]
            raw2 = float(np.sum(held.weight * np.sum(diff * diff, 1)))
            error2, relative = _scores(ctx, held, image)
            if images:
                disagreement = np.sum((image - images[-1]) ** 2, 1)
            images.append(image)
            counts = {key: v - k0[key] for key, v in _counts(stats).items()}
            counts.update(_model_counts(solver, budget, m, n, emitters))
            done.append(Refinement(solver, budget, _rays(stats) - r0, time.perf_counter() - t, error2, cpu,
                                   cost(solver, counts, ray_ns), relative, counts))
            combined, estimate = combine()
            while error_estimate.noisy(held.exact - combined[held.index], held.weight, held.noise):
                more = error_estimate.resample(held, gp, lights, ctx.tracer, ctx.delta, ctx.streams.estimate, stats,
                                               error_estimate.ray_budget(_rays(stats), error_estimate.MAX_RAY_SHARE))
                if more is None:
                    break
                held = more  # the subsample's noise swamped the combination's error: 3× its rays
                for r, im in zip(done, images):
                    r.error2, r.relative = _scores(ctx, held, im)
                combined, estimate = combine()
            if (len(done) == 1 and plan and plan[0][0] == "LIGHTCUTS" and not rule
                    and not lightcuts_trial_pays(done[0], predicted_work("LIGHTCUTS", plan[0][1], m, n, emitters,
                                                                        ray_ns), measure.get("locality", 0.0))):
                plan = []  # Lightcuts' trial is predicted not to pay: MRCS only
                trial = False
            if len(done) == len(first) and not rule and trial:  # the first refinements measured both solvers
                kept = _more_efficient(done)
            if ctx.preview is not None:
                ctx.preview(combined)
            if solver == "MRCS" and budget["columns"] >= n and (raw2 == 0.0 or np.any(held.noise)):
                exact = True  # a column per light: MRCS is brute force
                break
            if estimate <= target and len(done) >= min(len(first), 2):  # both measured: calibrated
                break
    except RenderCancelled:
        if combined is None:
            raise
        stopped = "Esc"
    if stopped == "time limit" and estimate <= target:
        stopped = ""
    if stats is not None:
        stats.auto = _summary(done, kept, exact)
    if held is not None and not exact:
        held = dataclasses.replace(held, estimate=estimate)  # the render reports AUTO's own (combine())
    return AutoResult(combined, None if exact else held, 0.0 if exact else estimate, exact,
                      "BRUTE_FORCE" if exact and done[-1].solver == "BRUTE_FORCE" else kept, done, stopped,
                      measure=measure, clustering=clusterings[-1] if clusterings else None)


def _shadow_geometry(tracer) -> tuple[np.ndarray, np.ndarray]:
    """The shadow tracer's (vertices (v, 3) float32, triangles (t, 3) int32): the geometry its
    Embree scene was built from (none without triangles)."""
    tris = getattr(tracer, "_t", None)
    if tris is None:
        return np.zeros((0, 3), np.float32), np.zeros((0, 3), np.int32)
    return tracer._v, tris


def _scores(ctx: SolveContext, held: error_estimate.HeldOut, image: np.ndarray) -> tuple[float, float]:
    """A refinement's image (m, 3) scored on the held-out pixels: (its squared error Σ w ‖ΔI‖²,
    the subsample's noise taken out (``error_estimate.error2``), its image's relative error)."""
    diff = held.exact - image[held.index]
    w = ctx.gp.weight
    return (error_estimate.error2(diff, held.weight, held.noise),
            error_estimate.relative_error(_image(ctx, image), held.pixel, diff * w, held.weight, held.noise * w))


def _weights(error2) -> np.ndarray:
    """Inverse-variance weights (k,) summing to 1 from squared errors (a zero error takes all)."""
    e2 = np.maximum(np.asarray(error2, np.float64), 1e-300)
    return (1.0 / e2) / np.sum(1.0 / e2)


def _rays(stats) -> int:
    return 0 if stats is None else stats.rays_cast


def _counts(stats) -> dict:
    """What the cost model counts so far: shadow rays cast, elements skipped, light-tree bounds."""
    if stats is None:
        return dict(rays=0, skipped=0, bounds=0)
    return dict(rays=stats.rays_cast, skipped=stats.rays_skipped, bounds=stats.bound_evaluations)


def cost(solver: str, counts: dict, ray_ns: float = RAY_NS[0]) -> float:
    """A refinement's work [ns] from its counts (rays, skipped, bounds, cluster: MRCS's rows ×
    lights × clusters; points: gather points; analytic_points: the same where the lights include
    an analytic emitter, else 0; emitter_points: gather points × analytic emitters; emitters: the
    analytic emitters; refinements: 1 a refinement)
    and the scene's ray cost ``ray_ns`` (``ray_cost``) by the calibrated model (the constants
    above): CPU time predicted from what was counted, not timed, so the same seed makes the same
    choices."""
    return (RAY_COST.get(solver, 1.0) * ray_ns * counts.get("rays", 0) + SKIP_COST * counts.get("skipped", 0)
            + BOUND_COST * counts.get("bounds", 0) + CLUSTER_COST * counts.get("cluster", 0)
            + POINT_COST.get(solver, 0.0) * counts.get("points", 0)
            + ANALYTIC_POINT_COST.get(solver, 0.0) * counts.get("analytic_points", 0)
            + EMITTER_POINT_COST.get(solver, 0.0) * counts.get("emitter_points", 0)
            + EMITTER_COST.get(solver, 0.0) * counts.get("emitters", 0)
            + REFINEMENT_COST.get(solver, 0.0) * counts.get("refinements", 0))


def _more_efficient(done: list) -> str:
    """The solver whose refinement bought the most precision per work, 1/(e² · work)."""
    best = max(done, key=lambda r: 1.0 / (max(r.error2, 1e-300) * max(r.work, 1.0)))
    return best.solver


def convergence(own: list) -> float:
    """The exponent α of the kept solver's error² ∝ work^(−α), from its last two refinements
    (clamped to [0.5, 3]; its ``PRIOR_ALPHA`` with fewer, else 1)."""
    prior = PRIOR_ALPHA.get(own[-1].solver, 1.0) if own else 1.0
    if len(own) < 2:
        return prior
    a, b = own[-2], own[-1]
    if not (a.relative > 0 and b.relative > 0 and b.work > a.work > 0):
        return prior
    return float(np.clip(2 * np.log(a.relative / b.relative) / np.log(b.work / a.work), 0.5, 3.0))


def remaining_work(own: list, estimate: float, target: float, left: int) -> float:
    """The work [ns] the kept solver is predicted to spend from here to bring the pass's estimated
    error ``estimate`` to ``target`` (inf when ``left`` more refinements do not get there).

    own: its refinements so far (the last one's work W and relative error e). Its k-th next
    refinement is predicted to cost W g^k and to err e_k² = e² ρ^(−k), g and ρ measured by its
    last two refinements: g their work's ratio (Lightcuts' cut error stops its cuts early, so its
    work grows far less than the schedule's GROWTH), ρ their squared errors' (per refinement, not
    per work: with g near 1 an exponent of work would be large and ill-measured); after one
    refinement g = GROWTH and ρ = GROWTH^α with its ``PRIOR_ALPHA``. AUTO's image being the
    inverse-variance combination of every refinement, its error after K more is
    1 / √(1/estimate² + Σ_k 1/e_k²). Returns the sum of the K refinements' work for the least K
    that reaches the target."""
    last = own[-1]
    if estimate <= target:
        return 0.0
    if not (last.relative > 0 and last.work > 0 and target > 0):
        return np.inf
    g, rho = float(GROWTH), float(GROWTH) ** PRIOR_ALPHA.get(last.solver, 1.0)
    if len(own) >= 2 and own[-2].work > 0 and own[-2].relative > 0:
        g = float(np.clip(last.work / own[-2].work, MIN_WORK_GROWTH, GROWTH ** 2))
        rho = float(np.clip((own[-2].relative / last.relative) ** 2, MIN_ERROR_FALL, MAX_ERROR_FALL))
    inv2 = 1.0 / estimate ** 2 if estimate > 0 else np.inf
    work = 0.0
    for k in range(1, left + 1):
        work += last.work * g ** k
        inv2 += rho ** k / last.relative ** 2
        if inv2 >= 1.0 / target ** 2:
            return work
    return np.inf


def _brute_force_is_cheaper(done, kept, target, brute_work, estimate=np.inf, left=MAX_REFINEMENTS) -> bool:
    """Whether brute force of the pass (``brute_work``, from the held-out pixels' exact rows) costs
    no more than the refinements the kept solver is predicted to need from here to bring the pass's
    ``estimate`` to the target (``remaining_work``, at most ``left`` more), or than its next
    refinement alone (twice its last): what is already spent does not count. The convergence is
    measured by its last two refinements; after its first, its ``PRIOR_ALPHA`` (MRCS's), while
    Lightcuts, whose α ranged 0.7-4 on the bench scenes, waits for its second. A tighter target
    needs at least as much, so it may finish by brute force sooner: exact, so its error is still
    never larger."""
    own = [r for r in done if r.solver == kept and np.isfinite(r.relative)]
    if not own or not np.isfinite(brute_work):
        return False
    last = own[-1]
    if last.relative <= 0:
        return False
    if target <= 0 or brute_work <= GROWTH * last.work:
        return True
    if len(own) < 2 and kept not in PRIOR_ALPHA:  # no prior: its convergence measured first
        return False
    return brute_work <= remaining_work(own, estimate, target, left)


def _describe(solver: str, budget: dict) -> str:
    if solver == "MRCS":
        return f"MRCS {budget['rows']} rows, {budget['columns']} columns"
    return f"Lightcuts cut size {budget['cut_size']}, cut error {budget['cut_error']:.3g}"


def _summary(done: list, kept: str, exact: bool) -> str:
    """The stats line's account of AUTO: the solver kept, the refinements and the last budget."""
    last = next((r for r in reversed(done) if r.solver == kept), None)
    parts = [f"AUTO: {kept}" if last is not None else "AUTO",
             f"{len(done)} refinement" + ("s" if len(done) != 1 else "")]
    if last is not None:
        parts.append("last " + _describe(kept, last.budget).split(" ", 1)[1])
    if exact:
        parts.append("finished by brute force" if done[-1].solver == "BRUTE_FORCE" else "exact")
    return ", ".join(parts)
