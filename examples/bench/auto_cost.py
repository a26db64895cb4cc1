"""Calibrate AUTO's CPU cost model (core/auto.py: RAY_COST, SKIP_COST, BOUND_COST, CLUSTER_COST,
POINT_COST, EMITTER_POINT_COST) on the quick bench scenes of examples/bench/auto.py, core only.

    OMP_NUM_THREADS=1 .venv/bin/python examples/bench/auto_cost.py [--scenes hall street temple trees box]
                                                                   [--threads 2] [--refinements 4]

For each scene: brute force (the solver alone timed: CPU seconds of the process, all threads, with
its shadow rays and skipped elements), then AUTO twice with its solver forced, MRCS and Lightcuts,
never finished by brute force, ``--refinements`` refinements each: every refinement's CPU time
and its counts (rays, skipped elements, light-tree bounds, MRCS's rows × lights × clusters, gather
points, gather points × analytic emitters).

The fit (``fit``), by least squares with non-negative coefficients, of each solve's CPU time in
units of its scene's brute-force CPU time per ray (which folds in that scene's ray cost and its
skipped elements): MRCS = a_m · rays + c · cluster; Lightcuts = rays + p · points + e ·
emitter_points (gather points, and gather points × analytic emitters), its overhead fitted in
seconds and converted at the median scene's unit.
Writes out/bench/auto_cost.csv (every timed solve) and prints the constants to paste into
core/auto.py, with each solve's predicted against measured CPU time and the load average.
"""
from __future__ import annotations

import argparse
import dataclasses
import os
import time

import numpy as np

from common import OUT, RenderSettings, render, write_csv

# isort: split

from auto import SCENES  # noqa: E402  (examples/bench/auto.py's scenes)

from core import auto  # noqa: E402
from core.solvers import SOLVERS  # noqa: E402


def _nnls(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """min ‖a x − b‖ with x ≥ 0, by dropping the most negative coefficient until none is left."""
    active = list(range(a.shape[1]))
    x = np.zeros(a.shape[1])
    while active:
        sol = np.linalg.lstsq(a[:, active], b, rcond=None)[0]
        if np.all(sol >= 0):
            x[active] = sol
            break
        active.pop(int(np.argmin(sol)))
    return x


def collect(names, threads: int, refinements: int) -> list[dict]:
    rows = []
    original_solve = auto.solve
    original_brute = SOLVERS["BRUTE_FORCE"].solve

    def timed_brute(ctx):
        st = ctx.stats
        r0, s0, c0 = st.rays_cast, st.rays_skipped, time.process_time()
        res = original_brute(ctx)
        rows.append(dict(scene=ctx_name[0], solver="BRUTE_FORCE", cpu=time.process_time() - c0,
                         rays=st.rays_cast - r0, skipped=st.rays_skipped - s0, bounds=0, cluster=0, points=0,
                         emitter_points=0,
                         m=len(ctx.gp), n=len(ctx.lights), load=os.getloadavg()[0]))
        return res

    def spy(ctx):
        res = original_solve(ctx)
        for r in res.refinements:
            rows.append(dict(scene=ctx_name[0], solver=r.solver, cpu=r.cpu, rays=r.counts.get("rays", 0),
                             skipped=r.counts.get("skipped", 0), bounds=r.counts.get("bounds", 0),
                             cluster=r.counts.get("cluster", 0), points=r.counts.get("points", 0),
                             emitter_points=r.counts.get("emitter_points", 0),
                             m=len(ctx.gp), n=len(ctx.lights),
                             load=os.getloadavg()[0]))
        return res

    ctx_name = [""]
    SOLVERS["BRUTE_FORCE"] = dataclasses.replace(SOLVERS["BRUTE_FORCE"], solve=timed_brute)
    SOLVERS["AUTO"] = dataclasses.replace(SOLVERS["AUTO"], solve=spy)
    auto.MAX_REFINEMENTS = refinements
    auto._brute_force_is_cheaper = lambda *a, **k: False
    auto.BRUTE_FORCE_SHARE = 0.0
    for name in names:
        scene, light_set = SCENES[name]()
        ctx_name[0] = name
        base = dict(threads=threads, seed=0, **light_set)
        render(scene, RenderSettings(solver="BRUTE_FORCE", **base))
        for forced in ("MRCS", "LIGHTCUTS"):
            auto._more_efficient = lambda done, forced=forced: forced
            render(scene, RenderSettings(solver="AUTO", target_error=1e-6, **base))
        print(f"  {name}: {sum(r['scene'] == name for r in rows)} solves timed, load {os.getloadavg()[0]:.1f}",
              flush=True)
    return rows


def fit(rows: list[dict]) -> dict:
    """The model's constants from the timed solves, by non-negative least squares. A scene's unit is
    its brute force's CPU time per shadow ray (its skipped elements folded in). MRCS: each solve's
    CPU time in its scene's unit on rays and clustering (rows × lights × clusters). Lightcuts: its
    CPU time less its rays at the scene's unit (weight 1: left free, the fit gives them 0), in
    seconds, on gather points and gather points × analytic emitters (its small tasks' overhead),
    converted to units at the median of the scenes' units."""
    unit = {r["scene"]: r["cpu"] / max(r["rays"], 1) for r in rows if r["solver"] == "BRUTE_FORCE"}
    median = float(np.median(list(unit.values())))
    mrcs = [r for r in rows if r["solver"] == "MRCS" and r["scene"] in unit]
    ray_m, cluster = _nnls(np.array([[float(r["rays"]), float(r["cluster"])] for r in mrcs]),
                           np.array([r["cpu"] / unit[r["scene"]] for r in mrcs]))
    lc = [r for r in rows if r["solver"] == "LIGHTCUTS" and r["scene"] in unit]
    point, emitter_point = _nnls(np.array([[float(r["points"]), float(r["emitter_points"])] for r in lc]),
                                 np.array([r["cpu"] - float(r["rays"]) * unit[r["scene"]] for r in lc]))
    return dict(unit=unit, median_unit=median, RAY_COST={"MRCS": ray_m, "LIGHTCUTS": 1.0, "BRUTE_FORCE": 1.0},
                SKIP_COST=0.0, BOUND_COST=0.0, CLUSTER_COST=cluster, POINT_COST={"LIGHTCUTS": point / median},
                EMITTER_POINT_COST={"LIGHTCUTS": emitter_point / median})


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scenes", nargs="+", default=list(SCENES))
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--refinements", type=int, default=4)
    a = ap.parse_args(argv)
    rows = collect(a.scenes, a.threads, a.refinements)
    write_csv(os.path.join(OUT, "auto_cost.csv"), rows)
    model = fit(rows)
    print("\nbrute force's CPU per ray: " + ", ".join(f"{k} {1e9 * v:.0f} ns" for k, v in model["unit"].items())
          + "; in those units:")
    for key in ("RAY_COST", "SKIP_COST", "BOUND_COST", "CLUSTER_COST", "POINT_COST", "EMITTER_POINT_COST"):
        v = model[key]
        print(f"  {key} = " + (repr({k: float(f'{x:.3g}') for k, x in v.items()}) if isinstance(v, dict)
                               else f"{v:.3g}"))
    for k, v in model.items():
        if k not in ("unit", "median_unit"):
            setattr(auto, k, v)
    print("\nscene   solver       CPU s  predicted s  (rays, skipped, bounds, cluster)")
    for r in rows:
        pred = auto.cost(r["solver"], r) * model["unit"][r["scene"]]
        print(f"  {r['scene']:<7} {r['solver']:<11} {r['cpu']:6.2f}  {pred:6.2f}   "
              f"({r['rays']}, {r['skipped']}, {r['bounds']}, {r['cluster']}; load {r['load']:.1f})")


if __name__ == "__main__":
    main()
