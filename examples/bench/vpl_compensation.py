"""The VPL clamp's compensation (core/vpl_compensation.py) against converged Cycles: error and time.

    .venv/bin/python examples/bench/vpl_compensation.py [--scenes cornell,temple] [--threads 2]
        [--spp 1024] [--rays 0,4,16] [--vpls 12000,48000] [--size 80x60] [--subset 256]
        [--solvers BRUTE_FORCE,MRCS] [--full]

For each scene (the quick .blend files of ``error_vs_time.py``, optionally at another resolution),
converged Cycles with one diffuse bounce (two seeds, cached in .cache/bench/; their mean is the
truth, half their difference its noise σ), then RowCol through ``core.render`` on the add-on's
export: brute force at each VPL count and default MRCS (300 × 900) at the first, each with every
``--rays`` compensation setting (0 = off) and the same seed. Each line: relative L2 against Cycles,
mean brightness ratio, wall time, CPU time of this process, the compensation phase's wall time,
its rays and shaded points, and the load average (2 cores shared by other processes: compare the
lines of one run side by side, not with other runs). ``--full`` takes the full benchmark's light
set (the temple's 40 000 sky directions and 180 000 light paths) instead of the quick one's.
Writes out/bench/vpl_compensation.csv.
"""
from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

from common import CACHE, OUT, rel_l2, scene_digest, write_csv

# isort: split

import bpy  # noqa: E402
import error_vs_time as evt  # noqa: E402


def loadavg() -> float:
    try:
        return os.getloadavg()[0]
    except OSError:
        return float("nan")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", default="cornell,temple")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--spp", type=int, default=1024, help="converged Cycles samples per seed")
    ap.add_argument("--rays", default="0,4,16", help="clamp_compensation values (0 = off)")
    ap.add_argument("--vpls", default="", help="VPL counts for brute force (default: the scene's)")
    ap.add_argument("--size", default="", help="WxH instead of the quick file's resolution")
    ap.add_argument("--solvers", default="BRUTE_FORCE,MRCS", help="brute force at every VPL count, MRCS at the first")
    ap.add_argument("--full", action="store_true", help="the full benchmark's light set (scene.rowcol) "
                                                         "instead of the quick one's")
    ap.add_argument("--subset", type=int, default=0, help="vpl_compensation.SUBSET_LIGHTS (0: its default)")
    a = ap.parse_args(argv)
    from core import vpl_compensation
    if a.subset:
        vpl_compensation.SUBSET_LIGHTS = a.subset
    from core.render import render
    from core.settings import RenderSettings
    rays = [int(r) for r in a.rays.split(",")]
    specs = evt.scenes(True)
    rows = []
    for name in a.scenes.split(","):
        spec = specs[name]
        scene = evt.open_scene(evt.blend_file(name, True))
        if a.size:
            w, h = (int(x) for x in a.size.split("x"))
            scene.render.resolution_x, scene.render.resolution_y = w, h
            scene.render.resolution_percentage = 100
        from rowcol.addon import export
        ex = export.export_scene(bpy.context.evaluated_depsgraph_get()).scene
        w, h = ex.resolution
        tag = f"vplc_{name}_{w}x{h}_{scene_digest(ex)}"
        conv = []
        for seed in (101, 102):
            def make(seed=seed):
                print(f"  Cycles {a.spp} spp seed {seed} (cached afterwards) ...", flush=True)
                img, sec = evt.render_cycles(scene, a.spp, seed, 1, a.threads)
                return dict(image=img, seconds=sec)
            conv.append(evt.cached(os.path.join(CACHE, f"{tag}_cycles_{a.spp}spp_s{seed}_b1_{bpy.app.version_string}"
                                                       ".npz"), make))
        cyc = 0.5 * (conv[0]["image"].astype(np.float64) + conv[1]["image"])
        sigma = float(np.linalg.norm(conv[0]["image"] - conv[1]["image"]) / (2 * np.linalg.norm(cyc)))
        print(f"\n== {name} {w}×{h}: converged Cycles {a.spp} spp × 2 ({float(conv[0]['seconds']):.0f} s each), "
              f"σ = {sigma:.4f}; load average {loadavg():.1f}", flush=True)
        rowcol = evt.scenes(False)[name].rowcol if a.full else spec.rowcol
        vpls = [int(v) for v in a.vpls.split(",")] if a.vpls else [rowcol.get("vpl_count", 10000)]
        solvers = a.solvers.split(",")
        runs = ([("BRUTE_FORCE", n) for n in vpls] if "BRUTE_FORCE" in solvers else []) + (
            [("MRCS", vpls[0])] if "MRCS" in solvers else [])
        for solver, n in runs:
            for k in rays:
                settings = RenderSettings(**{**rowcol, "solver": solver, "vpl_count": n, "clamp_compensation": k,
                                             "threads": a.threads, "seed": 0})
                load = loadavg()
                t, c = time.perf_counter(), time.process_time()
                out = render(ex, settings)
                wall, cpu = time.perf_counter() - t, time.process_time() - c
                img = out.combined[..., :3].astype(np.float64)
                st = out.stats
                row = dict(scene=name, size=f"{w}x{h}", solver=solver, vpl_count=n, vpls=st.vpls, compensation=k,
                           subset=vpl_compensation.SUBSET_LIGHTS,
                           rel_l2_vs_cycles=round(rel_l2(img, cyc), 5), mean_ratio=round(img.mean() / cyc.mean(), 5),
                           seconds=round(wall, 2), cpu_seconds=round(cpu, 2),
                           compensation_seconds=round(st.phase_seconds.get("compensation", 0.0), 2),
                           compensation_rays=st.compensation_rays, compensation_points=st.compensation_points,
                           shadow_rays=st.rays_cast,
                           cycles_sigma=round(sigma, 5), load=round(load, 2))
                rows.append(row)
                print(f"  {solver:<11} {n:6d} paths ({st.vpls} VPLs), compensation {k:3d}: vs Cycles "
                      f"{row['rel_l2_vs_cycles']:.4f}, mean {row['mean_ratio']:.4f}; {wall:6.1f} s wall, "
                      f"{cpu:6.1f} s CPU, compensation {row['compensation_seconds']:5.1f} s "
                      f"({st.compensation_rays} rays, {st.compensation_points} points); "
                      f"{st.rays_cast / 1e6:.2f} M shadow rays in all; load {load:.1f}", flush=True)
                os.makedirs(OUT, exist_ok=True)
                from core.png import write_png
                write_png(os.path.join(OUT, f"vplc_{name}_{solver.lower()}_{n}_{k}.png"), img)
        from core.png import write_png
        write_png(os.path.join(OUT, f"vplc_{name}_cycles.png"), cyc)
    write_csv(os.path.join(OUT, "vpl_compensation.csv"), rows)
    return 0


if __name__ == "__main__":
    sys.exit(main())
