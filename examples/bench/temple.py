"""The temple benchmark (issue #3): sun + gradient sky + one diffuse bounce, ~100 k lights.

    .venv/bin/python examples/bench/temple.py [--width 320 --height 240] [--env 40000 --paths 180000]
        [--cycles-samples 1024] [--no-cycles] [--quick]

1. Brute force over every light (sky environment lights + sun + VPLs): the reference, cached
   in .cache/bench (common.reference).
2. MRCS at (rows, columns) = (100, 300), (300, 900), (600, 1200): wall time, rays, relative L2
   against brute force (the same light set: the same seed gives the same sky lights and VPLs).
3. Cycles, converged: ``examples/scenes/temple_blend.py`` builds the same temple in bpy and
   renders it with one diffuse bounce at --cycles-samples, twice with different seeds (their
   difference gives Cycles' own noise σ); brute force and MRCS are compared with their mean.
   Cycles at a few low sample counts against that mean gives its error-against-time curve.
Writes out/bench/temple_<w>x<h>.csv and .png (error against time, log–log) and a log.
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time

import numpy as np

from common import CACHE, OUT, ROOT, RenderSettings, plot_error_vs_time, reference, rel_l2, timed_render, write_csv

def _scene_module():
    """examples/scenes/temple.py (this file has the same name, so it is loaded by path)."""
    import importlib.util
    spec = importlib.util.spec_from_file_location("temple_scene", os.path.join(ROOT, "examples", "scenes", "temple.py"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


temple = _scene_module()

SWEEP = [(100, 300), (300, 900), (600, 1200)]
CYCLES_CURVE = (16, 64, 256)


def cycles(width, height, samples, seed, threads):
    """(image (h, w, 3) float32, seconds) of a Cycles render of the temple, cached."""
    os.makedirs(CACHE, exist_ok=True)
    path = os.path.join(CACHE, f"temple_cycles_{width}x{height}_{samples}spp_seed{seed}.npy")
    if not os.path.exists(path):
        script = os.path.join(ROOT, "examples", "scenes", "temple_blend.py")
        r = subprocess.run([sys.executable, script, path, "--width", str(width), "--height", str(height),
                            "--samples", str(samples), "--seed", str(seed), "--threads", str(threads)],
                           capture_output=True, text=True)
        if r.returncode != 0:
            raise RuntimeError(f"Cycles render failed:\n{r.stdout[-2000:]}\n{r.stderr[-2000:]}")
        # the render's own time (bpy.ops.render.render), without starting Python and bpy
        line = [ln for ln in r.stdout.splitlines() if ln.startswith("cycles ")][-1]
        with open(path + ".seconds", "w") as f:
            f.write(line.split(": ")[1].split(" s")[0])
    with open(path + ".seconds") as f:
        sec = float(f.read())
    return np.load(path), sec


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--width", type=int, default=320)
    ap.add_argument("--height", type=int, default=240)
    ap.add_argument("--env", type=int, default=temple.SETTINGS["environment_lights"], help="sky lights")
    ap.add_argument("--paths", type=int, default=temple.SETTINGS["vpl_count"], help="light paths (VPLs)")
    ap.add_argument("--cycles-samples", type=int, default=1024)
    ap.add_argument("--threads", type=int, default=0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--no-cycles", action="store_true")
    ap.add_argument("--quick", action="store_true", help="80x60, 4000 sky lights, 12000 paths, 64 spp")
    a = ap.parse_args(argv)
    if a.quick:
        a.width, a.height, a.env, a.paths, a.cycles_samples = 80, 60, 4000, 12000, 64
    os.makedirs(OUT, exist_ok=True)
    key = f"temple_{a.width}x{a.height}_{a.env}env_{a.paths}paths"
    scene = temple.build(a.width, a.height)
    base = RenderSettings(environment_lights=a.env, indirect_bounces=1, vpl_count=a.paths, seed=a.seed,
                          threads=a.threads)
    clock = time.perf_counter()
    last = [0.0]

    def progress(f, msg):
        now = time.perf_counter() - clock
        if now - last[0] >= 30 or f >= 1.0:
            last[0] = now
            print(f"  [{time.strftime('%H:%M:%S')}] brute force {100 * f:5.1f} % after {now:6.0f} s"
                  f"{f' (≈ {now / f:.0f} s in all)' if f > 0.02 else ''}: {msg}", flush=True)

    print(f"temple {a.width}x{a.height}: {a.env} sky lights + sun + {a.paths} light paths, one bounce", flush=True)
    ref, ref_sec, ref_rays, ref_share = reference(scene, key, a.threads, base, progress)
    rows = []
    runs = {}
    for r, c in SWEEP:
        out, sec = timed_render(scene, RenderSettings(**{**base.__dict__, "solver": "MRCS", "rows": r, "columns": c}))
        st = out.stats
        runs[(r, c)] = (out.combined, sec, st.rays_cast)
        rows.append(dict(method="MRCS", rows=r, columns=c, lights=st.lights, vpls=st.vpls, seconds=round(sec, 2),
                         rays=st.rays_cast, ray_seconds=round(st.ray_seconds, 2),
                         rel_l2_vs_brute=round(rel_l2(out.combined, ref), 5)))
        print(f"  MRCS {r:4d} x {c:5d}: {sec:7.1f} s, {st.rays_cast / 1e6:7.1f} M rays, {st.lights} lights "
              f"({st.vpls} VPLs), rel L2 vs brute force {rows[-1]['rel_l2_vs_brute']:.4f}", flush=True)
    n_lights = rows[0]["lights"]
    rows.insert(0, dict(method="brute force", rows="", columns="", lights=n_lights, vpls=rows[0]["vpls"],
                        seconds=round(ref_sec, 1), rays=ref_rays, ray_seconds="", rel_l2_vs_brute=0.0))
    print(f"  brute force: {ref_sec:.0f} s, {ref_rays / 1e6:.0f} M rays ({n_lights} lights: "
          f"{a.env} sky, 1 sun, {rows[0]['vpls']} VPLs)", flush=True)
    curves = {"MRCS vs brute force": [(row["seconds"], row["rel_l2_vs_brute"]) for row in rows[1:]]}
    if not a.no_cycles:
        threads = a.threads or os.cpu_count() or 2
        c1, s1 = cycles(a.width, a.height, a.cycles_samples, 1, threads)
        c2, s2 = cycles(a.width, a.height, a.cycles_samples, 2, threads)
        cyc = 0.5 * (c1 + c2).astype(np.float64)
        sigma = float(np.linalg.norm(c1 - c2) / (2 * np.linalg.norm(cyc)))
        print(f"  Cycles {a.cycles_samples} spp × 2 seeds: {s1:.0f} s + {s2:.0f} s; noise of their mean σ = "
              f"{sigma:.4f}", flush=True)
        for row in rows:
            img = ref if row["method"] == "brute force" else runs[(row["rows"], row["columns"])][0]
            row["rel_l2_vs_cycles"] = round(rel_l2(img, cyc), 5)
            row["mean_ratio_vs_cycles"] = round(float(img[..., :3].mean() / cyc.mean()), 5)
            row["cycles_noise"] = round(sigma, 5)
        print(f"  brute force vs Cycles: rel L2 {rows[0]['rel_l2_vs_cycles']:.4f}, mean ratio "
              f"{rows[0]['mean_ratio_vs_cycles']:.4f}", flush=True)
        curves["MRCS vs Cycles"] = [(row["seconds"], row["rel_l2_vs_cycles"]) for row in rows[1:]]
        curves["Cycles (low spp) vs Cycles"] = []
        for spp in CYCLES_CURVE:
            img, sec = cycles(a.width, a.height, spp, 3, threads)
            e = rel_l2(img, cyc)
            curves["Cycles (low spp) vs Cycles"].append((sec, e))
            rows.append(dict(method=f"Cycles {spp} spp", rows="", columns="", lights="", vpls="",
                             seconds=round(sec, 1), rays="", ray_seconds="", rel_l2_vs_brute="",
                             rel_l2_vs_cycles=round(e, 5), mean_ratio_vs_cycles=round(float(img.mean() / cyc.mean()), 5),
                             cycles_noise=round(sigma, 5)))
            print(f"  Cycles {spp:4d} spp: {sec:6.1f} s, rel L2 vs converged {e:.4f}", flush=True)
    for row in rows:
        row.setdefault("rel_l2_vs_cycles", "")
        row.setdefault("mean_ratio_vs_cycles", "")
        row.setdefault("cycles_noise", "")
    csv_path = os.path.join(OUT, f"temple_{a.width}x{a.height}.csv")
    write_csv(csv_path, rows)
    plot_error_vs_time(os.path.join(OUT, f"temple_{a.width}x{a.height}.png"),
                       f"temple {a.width}×{a.height}, {n_lights} lights (sky + sun + VPLs)", curves, ref_sec)
    from core.png import write_png
    write_png(os.path.join(OUT, f"temple_{a.width}x{a.height}_brute.png"), ref)
    for (r, c), (img, _, _) in runs.items():
        write_png(os.path.join(OUT, f"temple_{a.width}x{a.height}_mrcs_{r}x{c}.png"), img)
    if not a.no_cycles:
        write_png(os.path.join(OUT, f"temple_{a.width}x{a.height}_cycles.png"), cyc)
    print(f"  wrote {csv_path} and .png", flush=True)


if __name__ == "__main__":
    main()
