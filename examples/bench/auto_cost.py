"""Calibrate AUTO's CPU cost model (core/auto.py: RAY_COST, SKIP_COST, BOUND_COST, CLUSTER_COST,
POINT_COST, EMITTER_POINT_COST) on the quick bench scenes of examples/bench/auto.py, core only.

    OMP_NUM_THREADS=1 .venv/bin/python examples/bench/auto_cost.py [--scenes hall street temple trees box demo]
                                                                   [--threads 2] [--refinements 4] [--fit-only]

For each scene: brute force (the solver alone timed: CPU seconds of the process, all threads, with
its shadow rays and skipped elements), then AUTO twice with its solver forced, MRCS and Lightcuts,
never finished by brute force and with Lightcuts' trial always run, ``--refinements`` refinements
each: every refinement's CPU time
and its counts (rays, skipped elements, light-tree bounds, MRCS's rows × lights × clusters, gather
points, gather points × analytic emitters).

The fit (``fit``), by least squares with non-negative coefficients, of each solve's CPU time in
nanoseconds. A scene's ray cost r_s (its brute force's CPU time per ray, skipped elements folded
in) is fitted as RAY_NS[0] + RAY_NS[1] · √triangles (its shadow casters, ``auto.scene_features``:
deterministic, so AUTO can use it before a ray is cast); then MRCS = a_m · r_s · rays + c ·
cluster; Lightcuts = r_s · rays + p · points + e · emitters + f (gather points, analytic
emitters, and one per refinement: since pure cuts its overhead per emitter no longer grows with
the points, and the gather point × emitter term of before fitted 0). Writes
out/bench/auto_cost.csv (every timed solve, with the scene's triangles and depth complexity) and
prints the constants to paste into core/auto.py, with each solve's predicted against measured CPU
time, the ratio's range per scene, R² and the load.
--fit-only refits the CSV.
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


def collect(names, threads: int, refinements: int, path: str | None = None) -> list[dict]:
    """Every timed solve of ``names`` (module docstring), written to ``path`` after each scene."""
    rows = []
    original_solve = auto.solve
    original_brute = SOLVERS["BRUTE_FORCE"].solve

    def timed_brute(ctx):
        st = ctx.stats
        r0, s0, c0 = st.rays_cast, st.rays_skipped, time.process_time()
        res = original_brute(ctx)
        rows.append(dict(scene=ctx_name[0], solver="BRUTE_FORCE", cpu=time.process_time() - c0,
                         rays=st.rays_cast - r0, skipped=st.rays_skipped - s0, bounds=0, cluster=0, points=0,
                         emitter_points=0, analytic_points=0, emitters=0, refinements=0,
                         m=len(ctx.gp), n=len(ctx.lights), load=os.getloadavg()[0], **features[0]))
        return res

    def spy(ctx):
        res = original_solve(ctx)
        for r in res.refinements:
            rows.append(dict(scene=ctx_name[0], solver=r.solver, cpu=r.cpu, rays=r.counts.get("rays", 0),
                             skipped=r.counts.get("skipped", 0), bounds=r.counts.get("bounds", 0),
                             cluster=r.counts.get("cluster", 0), points=r.counts.get("points", 0),
                             emitter_points=r.counts.get("emitter_points", 0),
                             analytic_points=r.counts.get("analytic_points", 0),
                             emitters=r.counts.get("emitters", 0), refinements=r.counts.get("refinements", 1),
                             m=len(ctx.gp), n=len(ctx.lights),
                             load=os.getloadavg()[0], **features[0]))
        return res

    ctx_name, features = [""], [{}]
    SOLVERS["BRUTE_FORCE"] = dataclasses.replace(SOLVERS["BRUTE_FORCE"], solve=timed_brute)
    SOLVERS["AUTO"] = dataclasses.replace(SOLVERS["AUTO"], solve=spy)
    auto.MAX_REFINEMENTS = refinements
    auto._brute_force_is_cheaper = lambda *a, **k: False
    auto.lightcuts_trial_pays = lambda *a, **k: True  # Lightcuts timed on every scene, analytic emitters too
    auto.BRUTE_FORCE_SHARE = 0.0
    for name in names:
        scene, light_set = SCENES[name]()
        ctx_name[0] = name
        tris = scene.triangles[scene.casts_shadow]
        features[0] = auto.scene_features(scene.vertices, tris)
        base = dict(threads=threads, seed=0, **light_set)
        render(scene, RenderSettings(solver="BRUTE_FORCE", **base))
        for forced in ("MRCS", "LIGHTCUTS"):
            auto._more_efficient = lambda done, forced=forced: forced
            render(scene, RenderSettings(solver="AUTO", target_error=1e-6, **base))
        print(f"  {name}: {sum(r['scene'] == name for r in rows)} solves timed, load {os.getloadavg()[0]:.1f}",
              flush=True)
        if path:
            write_csv(path, rows)
    return rows


def fit(rows: list[dict]) -> dict:
    """The model's constants from the timed solves, by non-negative least squares, in CPU
    nanoseconds. A scene's ray cost (``auto.ray_cost``): its brute force's CPU time per shadow ray
    (its skipped elements folded in) fitted as RAY_NS[0] + RAY_NS[1] · √triangles over the scenes.
    MRCS: each solve's CPU time on its rays × the scene's predicted ray cost and its clustering
    (rows × lights × clusters). Lightcuts: its CPU time less its rays at the scene's predicted ray
    cost (weight 1: left free, the fit gives them 0) on gather points and gather points × analytic
    emitters (its small tasks' overhead)."""
    bf = {r["scene"]: r for r in rows if r["solver"] == "BRUTE_FORCE"}
    unit = {s: 1e9 * r["cpu"] / max(r["rays"], 1) for s, r in bf.items()}
    scenes = list(unit)
    # relative least squares (each equation divided by its measured value): every scene and solve
    # counts alike, not only the largest image's
    base, per_root = _nnls(np.array([[1.0 / unit[s], np.sqrt(float(bf[s]["triangles"])) / unit[s]] for s in scenes]),
                           np.ones(len(scenes)))
    ray_ns = {s: base + per_root * np.sqrt(float(bf[s]["triangles"])) for s in scenes}
    mrcs = [r for r in rows if r["solver"] == "MRCS" and r["scene"] in unit]
    ray_m, cluster = _nnls(np.array([[float(r["rays"]) * ray_ns[r["scene"]] / (1e9 * r["cpu"]),
                                      float(r["cluster"]) / (1e9 * r["cpu"])] for r in mrcs]), np.ones(len(mrcs)))
    lc = [r for r in rows if r["solver"] == "LIGHTCUTS" and r["scene"] in unit]
    lc_ns = np.array([1e9 * r["cpu"] for r in lc])
    point, emitter, refinement = _nnls(
        np.array([[float(r["points"]), float(r["emitters"]), float(r["refinements"])] for r in lc])
        / lc_ns[:, None], np.array([1.0 - float(r["rays"]) * ray_ns[r["scene"]] / c for r, c in zip(lc, lc_ns)]))
    return dict(unit=unit, ray_ns=ray_ns, RAY_NS=(base, per_root),
                RAY_COST={"MRCS": ray_m, "LIGHTCUTS": 1.0, "BRUTE_FORCE": 1.0},
                SKIP_COST=0.0, BOUND_COST=0.0, CLUSTER_COST=cluster, POINT_COST={"LIGHTCUTS": point},
                ANALYTIC_POINT_COST={"LIGHTCUTS": 0.0}, EMITTER_POINT_COST={"LIGHTCUTS": 0.0},
                EMITTER_COST={"LIGHTCUTS": emitter}, REFINEMENT_COST={"LIGHTCUTS": refinement})


def _read_csv(path: str) -> list[dict]:
    import csv
    with open(path) as f:
        rows = [{k: (v if k in ("scene", "solver") else float(v)) for k, v in r.items()} for r in csv.DictReader(f)]
    for r in rows:  # CSVs of before the count: a gather point with any analytic emitter
        r.setdefault("analytic_points", r["points"] if r["emitter_points"] > 0 else 0.0)
        r.setdefault("emitters", r["emitter_points"] / r["points"] if r["points"] else 0.0)  # and the emitters
        r.setdefault("refinements", 0.0 if r["solver"] == "BRUTE_FORCE" else 1.0)
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scenes", nargs="+", default=list(SCENES))
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--refinements", type=int, default=4)
    ap.add_argument("--fit-only", action="store_true", help="refit out/bench/auto_cost.csv without timing anew")
    a = ap.parse_args(argv)
    path = os.path.join(OUT, "auto_cost.csv")
    if a.fit_only:
        rows = [r for r in _read_csv(path) if r["scene"] in a.scenes]
    else:
        rows = collect(a.scenes, a.threads, a.refinements, path)
    model = fit(rows)
    print("\nbrute force's CPU per ray, measured (predicted by RAY_NS from √triangles): "
          + ", ".join(f"{k} {v:.0f} ns ({model['ray_ns'][k]:.0f})" for k, v in model["unit"].items()))
    for key in ("RAY_NS", "RAY_COST", "SKIP_COST", "BOUND_COST", "CLUSTER_COST", "POINT_COST", "ANALYTIC_POINT_COST",
                "EMITTER_POINT_COST", "EMITTER_COST", "REFINEMENT_COST"):
        v = model[key]
        print(f"  {key} = " + (repr({k: float(f'{x:.3g}') for k, x in v.items()}) if isinstance(v, dict)
                               else repr(tuple(float(f"{x:.3g}") for x in v)) if isinstance(v, tuple)
                               else f"{v:.3g}"))
    for k, v in model.items():
        if k not in ("unit", "ray_ns"):
            setattr(auto, k, v)
    print("\nscene   solver       CPU s  predicted s  ratio  (rays, skipped, bounds, cluster, points)")
    ratios: dict = {}
    for r in rows:
        features = dict(triangles=int(r["triangles"]), depth=float(r["depth"]))
        pred = 1e-9 * auto.cost(r["solver"], r, auto.ray_cost(features))
        ratio = pred / max(r["cpu"], 1e-9)
        ratios.setdefault(r["scene"], []).append(ratio)
        print(f"  {r['scene']:<7} {r['solver']:<11} {r['cpu']:6.2f}  {pred:6.2f}  {ratio:5.2f}   "
              f"({int(r['rays'])}, {int(r['skipped'])}, {int(r['bounds'])}, {int(r['cluster'])}, {int(r['points'])};"
              f" load {r['load']:.1f})")
    print("\npredicted ÷ measured CPU per scene (min–max): "
          + ", ".join(f"{k} {min(v):.2f}–{max(v):.2f}" for k, v in ratios.items()))
    cpu = np.array([r["cpu"] for r in rows])
    pred = np.array([1e-9 * auto.cost(r["solver"], r, auto.ray_cost(dict(triangles=int(r["triangles"]))))
                     for r in rows])
    r2 = 1 - np.sum((cpu - pred) ** 2) / np.sum((cpu - cpu.mean()) ** 2)
    print(f"R² of every solve's CPU: {r2:.3f}; of log CPU: "
          f"{1 - np.var(np.log(pred / cpu)) / np.var(np.log(cpu)):.3f}")


if __name__ == "__main__":
    main()
