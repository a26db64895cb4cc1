"""AUTO and the error estimate (issue 13) on the bench scenes, core only.

    .venv/bin/python examples/bench/auto.py [--scenes hall street temple trees box demo] [--targets 0.05 0.02 0.01]
                                            [--threads 2] [--seed 0]
                                            [--model before after] [--brute-force-cpu] [--no-sweep]

Scenes at the quick sizes of the other benchmarks (this machine is shared; the full sizes take
brute force tens of minutes): the hall (5000 point lights, 80×60), the street (20,000 lights,
96×72), the temple (sun, sky of 4000 directions, one bounce of 12,000 light paths, 80×60), the
trees (4096 sky directions, sun samples, 80×60) and a box room with an area light and one bounce
(``tests/core/kinds.py``'s, 64×48, 3000 light paths), and the demo's Cornell box (``make demo``:
256×256, light budget 4096, exported through bpy). The reference of each is brute force of the
same light set (cached in .cache/bench/).

1. **The estimate against the truth**: every solver's sweep (MRCS 100×300, 300×900, 600×1800;
   visibility clustering 300 rows × 300 clusters; Lightcuts cut size 100, 300, 1000), the
   estimated error beside the true relative L2 error and their ratio (the aim: within 2×).
2. **AUTO at each target**: wall time, CPU time (the process's), true error, estimated error, what
   AUTO chose, and brute force's time beside it (its CPU time too with --brute-force-cpu); with
   ``--model before after`` each target with the cost model before the refit and after it, side
   by side (``use_model``).

Writes out/bench/auto_estimate.csv, auto_targets.csv and auto_estimate.png (estimate against
truth, log–log, with the 2× band), and prints both tables with the load average.
"""
from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import time

from common import OUT, ROOT, RenderSettings, reference, rel_l2, render, write_csv

# isort: split

import street  # noqa: E402

import hall  # noqa: E402
import temple  # noqa: E402
import trees  # noqa: E402

sys.path.insert(0, os.path.join(ROOT, "tests", "core"))
import kinds  # noqa: E402

from core import auto as core_auto  # noqa: E402
from core.solvers import SOLVERS  # noqa: E402


def _box():
    return kinds.refining("area light + bounce")


def _demo():
    """The demo's scene (``make demo``: examples/demo.py's Cornell box, 256×256, light budget 4096,
    its other settings the defaults) built in bpy and exported to core (``addon.export``)."""
    import bpy

    import cornell_box
    cornell_box.register_rowcol()
    bpy.ops.wm.read_factory_settings(use_empty=True)
    cornell_box.register_rowcol()
    scene = bpy.context.scene
    cornell_box.build(scene, resolution=(256, 256))
    from rowcol.addon import export
    return export.export_scene(bpy.context.evaluated_depsgraph_get()).scene, dict(light_budget=4096)


SCENES = {
    "hall": lambda: (hall.build(5000, 80, 60), {}),
    "street": lambda: (street.build(20000, 96, 72), {}),
    "temple": lambda: (temple.build(80, 60), dict(temple.SETTINGS, environment_lights=4000, vpl_count=12000)),
    "trees": lambda: (trees.build(80, 60), dict(trees.SETTINGS)),
    "box": _box,
    "demo": _demo,
}
SWEEP = [("MRCS", dict(rows=100, columns=300)), ("MRCS", dict(rows=300, columns=900)),
         ("MRCS", dict(rows=600, columns=1800)), ("VISIBILITY_CLUSTERING", dict(rows=300, visibility_clusters=300)),
         ("LIGHTCUTS", dict(cut_size=100, cut_error=0.04)), ("LIGHTCUTS", dict(cut_size=300, cut_error=0.02)),
         ("LIGHTCUTS", dict(cut_size=1000, cut_error=0.01))]


# AUTO's cost model before the refit after Lightcuts' pure cuts (main at 56aba16, fitted 12:32-12:56
# UTC before PURE_GROWTH): its constants, and the brute-force finish compared with the doubling
# schedule's 2 W_t - W_last for one refinement reaching the target alone (``remaining_work``
# replaced); ``--model before`` restores it.
def _doubling_remaining(own, estimate, target, left):
    last = own[-1]
    w_t = last.work * (last.relative / target) ** (2.0 / core_auto.convergence(own))
    return max(core_auto.GROWTH * last.work, 2.0 * w_t - last.work)


BEFORE = dict(RAY_NS=(165.0, 1.38), RAY_COST={"MRCS": 1.34, "LIGHTCUTS": 1.0, "BRUTE_FORCE": 1.0}, CLUSTER_COST=0.348,
              POINT_COST={"LIGHTCUTS": 93.0e3}, ANALYTIC_POINT_COST={"LIGHTCUTS": 394e3},
              EMITTER_POINT_COST={"LIGHTCUTS": 90.5e3}, EMITTER_COST={}, REFINEMENT_COST={},
              remaining_work=_doubling_remaining)


def use_model(name: str, saved: dict) -> None:
    """Set core.auto's cost model to ``name``: 'after' (the module's own, ``saved``) or 'before'."""
    for k, v in saved.items():
        setattr(core_auto, k, v)
    if name == "before":
        for k, v in BEFORE.items():
            setattr(core_auto, k, v)


def _timed(scene, settings):
    t, c = time.perf_counter(), time.process_time()
    out = render(scene, settings)
    return out, time.perf_counter() - t, time.process_time() - c


def plot(path, rows):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(6, 5))
    for scene in sorted({r["scene"] for r in rows}):
        pts = [(r["true"], r["estimate"]) for r in rows if r["scene"] == scene and r["true"] > 0]
        ax.scatter(*zip(*pts), label=scene, s=18)
    lo = min(min(r["true"], r["estimate"]) for r in rows if r["true"] > 0) / 1.5
    hi = max(max(r["true"], r["estimate"]) for r in rows) * 1.5
    ax.plot([lo, hi], [lo, hi], "k-", lw=0.8)
    ax.plot([lo, hi], [2 * lo, 2 * hi], "k:", lw=0.8)
    ax.plot([lo, hi], [lo / 2, hi / 2], "k:", lw=0.8)
    ax.set(xscale="log", yscale="log", xlabel="true relative L2 error", ylabel="estimated error",
           title="RowCol's error estimate against the truth (dotted: 2×)")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scenes", nargs="+", default=list(SCENES))
    ap.add_argument("--targets", nargs="+", type=float, default=[0.05, 0.02, 0.01])
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--no-sweep", action="store_true", help="AUTO only")
    ap.add_argument("--no-auto", action="store_true", help="the estimate's sweep only")
    ap.add_argument("--locality-rule", choices=["off", "on", "both"], default="off",
                    help="AUTO with core.auto.LOCALITY_RULE off, on, or each in turn (side by side)")
    ap.add_argument("--brute-force-cpu", action="store_true", help="time brute force afresh (CPU) beside AUTO")
    ap.add_argument("--model", nargs="+", choices=["before", "after"], default=["after"],
                    help="AUTO's cost model: the refit one (after), the one before it, or both side by side")
    a = ap.parse_args(argv)
    os.makedirs(OUT, exist_ok=True)
    last = {}

    def spy(ctx, solve=SOLVERS["AUTO"].solve):
        last["result"] = res = solve(ctx)
        return res

    SOLVERS["AUTO"] = dataclasses.replace(SOLVERS["AUTO"], solve=spy)
    rules = {"off": [False], "on": [True], "both": [False, True]}[a.locality_rule]
    saved = {k: getattr(core_auto, k) for k in BEFORE}
    est_rows, auto_rows = [], []
    for name in a.scenes:
        scene, light_set = SCENES[name]()
        base = RenderSettings(threads=a.threads, seed=a.seed, **light_set)
        # "d32": references rendered since the ray offset became 32 float32 steps (main 5efc10e)
        ref, ref_sec, _, _ = reference(scene, f"auto_d32_{name}", a.threads, base)
        bf_cpu = float("nan")
        from_start = {}  # (model, rule): the row of a brute force from the start (the same at every target)
        if a.brute_force_cpu:  # brute force timed afresh in this run, beside AUTO (the cache's time had another load)
            _, ref_sec, bf_cpu = _timed(scene, RenderSettings(**{**base.__dict__, "solver": "BRUTE_FORCE"}))
        print(f"\n== {name}: brute force {ref_sec:.1f} s wall, {bf_cpu:.1f} s CPU, load {os.getloadavg()[0]:.1f}",
              flush=True)
        for solver, kw in ([] if a.no_sweep else SWEEP):
            out, sec, cpu = _timed(scene, RenderSettings(**{**base.__dict__, "solver": solver, **kw}))
            true = rel_l2(out.combined, ref)
            est = out.stats.error_estimate
            row = dict(scene=name, solver=solver, settings=repr(kw), seconds=round(sec, 2), cpu=round(cpu, 2),
                       true=true, estimate=est, ratio=est / true if true > 0 else float("nan"),
                       solver_rays=out.stats.rays_cast, estimate_rays=out.stats.estimate_rays,
                       load=os.getloadavg()[0])
            est_rows.append(row)
            print(f"  {solver:<22} {kw!s:<42} true {100 * true:6.2f} %  est {100 * est:6.2f} %  "
                  f"ratio {row['ratio']:.2f}  estimate rays {row['estimate_rays'] / max(row['solver_rays'], 1):.0%}"
                  f" of the solver's", flush=True)
        for model, rule, target in [(mo, r, t) for t in ([] if a.no_auto else a.targets) for mo in a.model
                                    for r in rules]:
            core_auto.LOCALITY_RULE = rule
            use_model(model, saved)
            if (model, rule) in from_start:  # brute force from the start does not read the target: timed once
                row = dict(from_start[model, rule], target=target)
                auto_rows.append(row)
                print(f"  AUTO {100 * target:4.1f} % {model:<6}: the same brute force from the start as above",
                      flush=True)
                continue
            out, sec, cpu = _timed(scene, RenderSettings(**{**base.__dict__, "solver": "AUTO", "target_error": target}))
            true = rel_l2(out.combined, ref)
            measure = getattr(last.get("result"), "measure", {}) or {}
            row = dict(scene=name, target=target, model=model, locality_rule=rule, seconds=round(sec, 2),
                       cpu=round(cpu, 2),
                       true=true, estimate=out.stats.error_estimate, auto=out.stats.auto,
                       brute_force_seconds=round(ref_sec, 2), brute_force_cpu=round(bf_cpu, 2),
                       solver_rays=out.stats.rays_cast, estimate_rays=out.stats.estimate_rays,
                       locality=measure.get("locality", float("nan")),
                       directional=measure.get("directional", float("nan")), load=os.getloadavg()[0])
            auto_rows.append(row)
            if "cheaper than refining" in out.stats.auto:
                from_start[model, rule] = row
            print(f"  AUTO {100 * target:4.1f} % {model:<6}{' (rule)' if rule else ''}: {sec:6.1f} s wall, "
                  f"{cpu:6.1f} s CPU, "
                  f"true {100 * true:6.2f} %, est {100 * row['estimate']:6.2f} %, held-out rays "
                  f"{row['estimate_rays'] / max(row['solver_rays'], 1):.0%}, L {row['locality']:.3f}, "
                  f"d {row['directional']:.2f}  ({out.stats.auto}; load {row['load']:.1f})", flush=True)
    if est_rows:
        write_csv(os.path.join(OUT, "auto_estimate.csv"), est_rows)
        plot(os.path.join(OUT, "auto_estimate.png"), est_rows)
    if auto_rows:
        write_csv(os.path.join(OUT, "auto_targets.csv"), auto_rows)
    use_model("after", saved)


if __name__ == "__main__":
    main()
