"""Issue 12's two prototypes side by side: Lightcuts (core) against MRCS with per-slice exceptions
(``mrcs_exceptions.py``), relative L2 and hot spots against CPU time on the hall and the street.

    .venv/bin/python examples/bench/prototypes/exceptions_bench.py [--scenes hall street] [--quick] [--seed 0]
        [--methods ...]

The scenes, sizes, cached brute-force references and both error measures are those of
``examples/bench/local_lights.py`` (relative L2; hot spots: the 99.9th percentile of the per-pixel
relative error). Each point renders through ``core.render.render`` with 2 threads; the prototype
replaces the solver through render's ``solve`` hook (so gather points, light set and film are the
pipeline's). CPU time is the process's (all threads); the load average is printed with every point.
Writes out/bench/exceptions_<scene>.csv and .png (both errors against CPU time, log–log);
--methods runs one side only (the csv and plot then hold only it).
"""
from __future__ import annotations

import argparse
import os
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
from common import OUT, RenderSettings, reference, rel_l2, render, write_csv  # noqa: E402  (first: the paths)

# isort: split

import mrcs_exceptions  # noqa: E402
from local_lights import QUICK_SCENES, SCENES, hot_spots, plot, time_to  # noqa: E402

LIGHTCUTS = [dict(cut_size=1000, cut_error=0.04), dict(cut_size=1000, cut_error=0.02),
             dict(cut_size=1000, cut_error=0.01), dict(cut_size=2000, cut_error=0.005)]
EXCEPTIONS = [dict(rows=100, columns=300, cut_size=2000, cut_error=0.002),
              dict(rows=300, columns=300, cut_size=4000, cut_error=0.001),
              dict(rows=300, columns=900, cut_size=4000, cut_error=0.001),
              dict(rows=600, columns=1800, cut_size=4000, cut_error=0.0005)]
METHODS = {"LIGHTCUTS": LIGHTCUTS, "MRCS_EXCEPTIONS": EXCEPTIONS}


def run(scene, method: str, kw: dict, seed: int, threads: int = 2):
    """(image, wall seconds, CPU seconds, RenderStats) of one render."""
    if method == "LIGHTCUTS":
        settings, hook = RenderSettings(solver="LIGHTCUTS", seed=seed, threads=threads, **kw), None
    else:  # the pipeline as MRCS runs it (its brute-force budget rows + columns), the prototype solving
        settings = RenderSettings(solver="MRCS", seed=seed, threads=threads, **kw)
        hook = lambda ctx, k: mrcs_exceptions.solve(ctx)  # noqa: E731
    cpu, wall = time.process_time(), time.perf_counter()
    out = render(scene, settings, solve=hook)
    return out.combined, time.perf_counter() - wall, time.process_time() - cpu, out.stats


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenes", nargs="+", default=["hall", "street"], choices=list(SCENES))
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--quick", action="store_true", help="local_lights.py's quick sizes")
    ap.add_argument("--methods", nargs="+", default=list(METHODS), choices=list(METHODS))
    a = ap.parse_args(argv)
    os.makedirs(OUT, exist_ok=True)
    for name in a.scenes:
        build, n, w, h = (QUICK_SCENES if a.quick else SCENES)[name]
        scene = build(n, w, h)
        key = f"{name}_{n}_{w}x{h}"
        ref, ref_sec, ref_rays, _ = reference(scene, key)
        side = os.path.join(OUT, f"local_{key}_brute_cpu.txt")
        brute_cpu = float(open(side).read()) if os.path.exists(side) else float("nan")
        print(f"\n{name}: {n} lights, {w}x{h}; brute force {ref_sec:.0f} s wall, {brute_cpu:.0f} s CPU, "
              f"{ref_rays / 1e6:.0f} M rays")
        print("| method | settings | wall | CPU | load | rays | rel. L2 | hot spots (99.9 %) |")
        print("| --- | --- | --- | --- | --- | --- | --- | --- |")
        rows, curves = [], {}
        for method in a.methods:
            for kw in METHODS[method]:
                img, sec, cpu, st = run(scene, method, kw, a.seed)
                err, hot = rel_l2(img, ref), hot_spots(img, ref)
                load = os.getloadavg()[0]
                text = " ".join(f"{k}={v}" for k, v in kw.items())
                rows.append(dict(scene=name, method=method, settings=text, seconds=round(sec, 3),
                                 cpu_seconds=round(cpu, 3), load=round(load, 2), rays=st.rays_cast,
                                 rel_l2=round(err, 5), hot_spots=round(hot, 5), clusters=st.clusters))
                curves.setdefault(method, []).append((cpu, err, hot))
                print(f"| {method} | {text} | {sec:.1f} s | {cpu:.1f} s | {load:.1f} | {st.rays_cast / 1e6:.1f} M "
                      f"| {err:.4f} | {hot:.3f} |", flush=True)
        write_csv(os.path.join(OUT, f"exceptions_{key}.csv"), rows)
        plot(os.path.join(OUT, f"exceptions_{key}.png"), f"{name}: {n} lights, {w}×{h}", curves, brute_cpu,
             clock="CPU time")
        for method, pts in curves.items():
            reach = []
            for target in (0.02, 0.01):
                t = time_to([(p[0], p[1]) for p in pts], target)
                reach.append(f"{100 * target:g} % at {t:.1f} s CPU" if t else f"{100 * target:g} % not reached")
            best = min(pts, key=lambda p: p[1])
            print(f"    {method:<16} " + "; ".join(reach) + f"; hot spots {best[2]:.3f} at its best point")
        print(f"  wrote {os.path.join(OUT, f'exceptions_{key}.csv')} and .png")


if __name__ == "__main__":
    main()
