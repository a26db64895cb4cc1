"""AUTO at target errors against Cycles on the .blend bench scenes (issue 13's benchmark), via bpy.

    OMP_NUM_THREADS=1 .venv/bin/python examples/bench/auto_cycles.py [--scenes cornell hall temple trees hdri]
                                                                     [--targets 0.05 0.02 0.01] [--threads 2]
                                                                     [--full]

The scenes, their .blend files, brute-force references and converged Cycles renders are
examples/bench/error_vs_time.py's quick ones (the caches are shared; ``--full``: its full-size
ones). For each scene, F12-style
renders through ``bpy.ops.render.render``:

1. AUTO at each target: wall time, CPU time (the process's, all threads), its true error (relative
   L2 against brute force of its own light set), its estimated error (the stats line's
   ``est. error``) and its error against converged Cycles;
2. Cycles at 1, 2, 4, … samples until its error against converged Cycles is below the smallest
   AUTO reached against it, or at the converged count: wall and CPU time and that error (each
   render cached in .cache/bench/ with its times and load, so a rerun of AUTO alone reuses them);
3. the wall and CPU time Cycles needs for AUTO's true error (log–log interpolated between its
   sample counts; None where it never got there, below the converged renders' own noise), and for
   AUTO's error against converged Cycles (the light set's bias included);
4. Cycles' error against RowCol's brute force too (where converged Cycles is itself noisy, as on
   the hall's thousands of lights, and the light set is the scene's own, the fairer reference), and
   the CPU time it needs for AUTO's true error by it: interpolated, or beyond its last sample count
   extrapolated as error ∝ 1/√samples from its last point at the CPU per sample of its last two
   (``cycles_cpu_to_true_vs_bf``, ``cycles_cpu_to_true_vs_bf_extrapolated``).

Writes out/bench/auto_cycles.csv and prints the table with the load average.
"""
from __future__ import annotations

import argparse
import os
import re

import numpy as np

from common import OUT, rel_l2, scene_digest, write_csv

# isort: split

import error_vs_time as evt  # noqa: E402  (imports bpy; its scenes, caches and render helpers)


def _estimate(stats_line: str) -> float:
    m = re.search(r"est\. error ([0-9.]+) %", stats_line)
    return float(m.group(1)) / 100 if m else float("nan")


def _cycles_time(curve, error, key):
    """The time (key: 'seconds' or 'cpu') Cycles' curve needs for ``error``: log–log interpolation."""
    return evt.time_to([(p[key], p["error"]) for p in curve], error)


def _extrapolated_cpu(curve, error, key="vs_bf"):
    """CPU seconds Cycles needs for ``error`` by ``key``: interpolated along its curve, else beyond
    its last point as error ∝ 1/√samples at the CPU per sample of its last two points."""
    t = evt.time_to([(p["cpu"], p[key]) for p in curve], error)
    if t is not None or len(curve) < 2 or not error > 0:
        return t, False
    a, b = curve[-2], curve[-1]
    per = max((b["cpu"] - a["cpu"]) / (b["spp"] - a["spp"]), 1e-9)
    need = b["spp"] * (b[key] / error) ** 2
    return b["cpu"] + (need - b["spp"]) * per, True


def run(name, spec, targets, threads, log, quick=True):
    import hashlib

    import bpy
    path = evt.blend_file(name, quick)
    scene = evt.open_scene(path)
    from rowcol.addon import export
    exported = export.export_scene(bpy.context.evaluated_depsgraph_get())
    digest = scene_digest(exported.scene)
    setting_key = hashlib.sha1(repr(sorted(spec.rowcol.items())).encode()).hexdigest()[:8]
    tag = f"{name}{'_quick' if quick else ''}_{digest}"

    def make_ref():
        img, sec, stats = evt.render_rowcol(scene, "BRUTE_FORCE", spec.rowcol, threads)
        return dict(image=img, seconds=sec, stats=np.array(stats), load=evt._loadavg(), cpu=evt.CPU["last"])
    ref = evt.cached(os.path.join(evt.CACHE, f"autocyc_d32_{tag}_bf_{setting_key}_t{threads}.npz"), make_ref)
    conv = []
    for seed in (101, 102):
        def make_conv(seed=seed):
            img, sec = evt.render_cycles(scene, spec.converged_spp, seed, spec.bounces, threads)
            return dict(image=img, seconds=sec)
        conv.append(evt.cached(os.path.join(evt.CACHE, f"evt_{tag}_cycles_{spec.converged_spp}spp_s{seed}"
                                                        f"_b{spec.bounces}_{bpy.app.version_string}.npz"), make_conv))
    cyc = 0.5 * (conv[0]["image"].astype(np.float64) + conv[1]["image"])
    sigma = float(np.linalg.norm(conv[0]["image"] - conv[1]["image"]) / (2 * np.linalg.norm(cyc)))
    bias = rel_l2(ref["image"], cyc)
    log(f"\n== {name}: {spec.title}; brute force {float(ref['seconds']):.1f} s wall"
        f"{', %.1f s CPU' % float(ref['cpu']) if 'cpu' in ref else ''}; converged Cycles noise σ {sigma:.4f}, "
        f"brute force against it {bias:.4f}; load {evt._loadavg():.1f}")
    rows = []
    for target in targets:
        img, sec, stats = evt.render_rowcol(scene, "AUTO", {**spec.rowcol, "target_error": target}, threads)
        row = dict(scene=name, target=target, seconds=round(sec, 2), cpu=round(evt.CPU["last"], 2),
                   true=rel_l2(img, ref["image"]), estimate=_estimate(stats), vs_cycles=rel_l2(img, cyc),
                   stats=stats, load=round(evt._loadavg(), 1))
        rows.append(row)
        log(f"  AUTO {100 * target:4.1f} %: {sec:6.1f} s wall, {row['cpu']:6.1f} s CPU, "
            f"true {100 * row['true']:5.2f} %, est {100 * row['estimate']:5.2f} %, "
            f"vs Cycles {100 * row['vs_cycles']:5.2f} % (load {row['load']})"
            f"  [{stats}]")
    curve = []
    floor = min(r["true"] for r in rows)
    spp = 1
    while spp <= spec.converged_spp:
        def make_point(spp=spp):
            img, sec = evt.render_cycles(scene, spp, 7, spec.bounces, threads)
            return dict(image=img, seconds=sec, cpu=evt.CPU["last"], load=evt._loadavg())
        c = evt.cached(os.path.join(evt.CACHE, f"autocyc_{tag}_cycles_{spp}spp_s7_b{spec.bounces}_t{threads}"
                                               f"_{bpy.app.version_string}.npz"), make_point)
        p = dict(spp=spp, seconds=float(c["seconds"]), cpu=float(c["cpu"]), error=rel_l2(c["image"], cyc),
                 vs_bf=rel_l2(c["image"], ref["image"]), load=float(c["load"]))
        sec = p["seconds"]
        curve.append(p)
        log(f"  Cycles {spp:4d} spp: {sec:6.1f} s wall, {p['cpu']:6.1f} s CPU, vs converged {100 * p['error']:5.2f} %,"
            f" vs brute force {100 * p['vs_bf']:5.2f} % (load {p['load']:.1f})")
        if (p["error"] <= min(floor, min(r["vs_cycles"] for r in rows)) or p["error"] < 1.5 * sigma
                or p["vs_bf"] <= floor):
            break
        spp *= 2
    for r in rows:
        for what in ("true", "vs_cycles"):
            for key in ("seconds", "cpu"):
                t = _cycles_time(curve, r[what], key)
                r[f"cycles_{key}_to_{what}"] = "" if t is None else round(t, 2)
        t, extra = _extrapolated_cpu(curve, r["true"])
        r["cycles_cpu_to_true_vs_bf"] = "" if t is None else round(t, 2)
        r["cycles_cpu_to_true_vs_bf_extrapolated"] = extra
        r["cycles_sigma"], r["bf_vs_cycles"] = round(sigma, 5), round(bias, 5)
        log(f"  AUTO {100 * r['target']:4.1f} %: Cycles to its true error {100 * r['true']:.2f} %: "
            f"{r['cycles_seconds_to_true'] or '—'} s wall, {r['cycles_cpu_to_true'] or '—'} s CPU; to its error vs "
            f"Cycles {100 * r['vs_cycles']:.2f} %: {r['cycles_seconds_to_vs_cycles'] or '—'} s wall, "
            f"{r['cycles_cpu_to_vs_cycles'] or '—'} s CPU; to its true error against brute force: "
            f"{'~' if extra else ''}{r['cycles_cpu_to_true_vs_bf'] or '—'} s CPU "
            f"(AUTO: {r['seconds']} s wall, {r['cpu']} s CPU)")
    return rows, curve


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scenes", nargs="+", default=["cornell", "hall", "temple", "trees", "hdri"])
    ap.add_argument("--targets", nargs="+", type=float, default=[0.05, 0.02, 0.01])
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--full", action="store_true", help="the full-size scenes (error_vs_time.py's published ones)")
    a = ap.parse_args(argv)
    specs = evt.scenes(not a.full)
    os.makedirs(OUT, exist_ok=True)
    log_file = open(os.path.join(OUT, f"auto_cycles{'_full' if a.full else ''}.log"), "a")

    def log(msg):
        print(msg, flush=True)
        log_file.write(msg + "\n")
        log_file.flush()

    every, curves = [], []
    for name in a.scenes:
        rows, curve = run(name, specs[name], a.targets, a.threads, log, not a.full)
        every += rows
        curves += [dict(scene=name, **p) for p in curve]
        write_csv(os.path.join(OUT, f"auto_cycles{'_full' if a.full else ''}.csv"), every)
        write_csv(os.path.join(OUT, f"auto_cycles{'_full' if a.full else ''}_curves.csv"), curves)


if __name__ == "__main__":
    main()
