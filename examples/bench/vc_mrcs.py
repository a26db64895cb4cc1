"""Visibility clustering against MRCS at about equal rays, in process CPU time per phase.

    .venv/bin/python examples/bench/vc_mrcs.py [--scenes hall glossy trees] [--threads 2]
        [--vc 300x550] [--trees-vc 300x300] [--trees-budget 1024] [--mrcs 300x900] [--root PATH]

The hall (20,000 point lights, 160×120), the same hall with glossy receivers, and the trees
(160×120, sun and sky); visibility clustering (rows × clusters) and MRCS (rows × columns) on each,
the whole ``render`` call timed with ``time.process_time`` (CPU of every thread of the process:
less moved by the other processes' load than wall time) and each of its phases too (the CPU
spent inside it, every thread). Prints per render the CPU, the phases, the shadow rays, a hash of
the image (equal hashes: bit-identical images) and VC's CPU over MRCS's. ``--root`` imports
``core`` from another checkout (the commit before, side by side with one script).
"""
from __future__ import annotations

import argparse
import hashlib
import os
import sys
import time
from contextlib import contextmanager


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenes", nargs="+", default=["hall", "glossy", "trees"])
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--vc", default="300x550")
    ap.add_argument("--trees-vc", default="300x300", help="VC's rows x clusters on the trees")
    ap.add_argument("--trees-budget", type=int, default=1024, help="light_budget on the trees (2046 lights)")
    ap.add_argument("--mrcs", default="300x900")
    ap.add_argument("--root", default=None)
    a = ap.parse_args(argv)
    if a.root:  # that checkout's common.py puts it (and its scenes) first on sys.path
        sys.path.insert(0, os.path.join(a.root, "examples", "bench"))
    from common import RenderSettings  # (puts the repository and examples/scenes on sys.path)

    # isort: split

    from core.render import render
    from core.stats import RenderStats

    import hall  # noqa: I001
    import trees

    cpu: dict[str, float] = {}
    wall_phase = RenderStats.phase

    @contextmanager
    def phase(self, name):
        t = time.process_time()
        with wall_phase(self, name):
            yield
        cpu[name] = cpu.get(name, 0.0) + time.process_time() - t

    RenderStats.phase = phase
    mr, mc = (int(v) for v in a.mrcs.split("x"))
    print(f"core from {os.path.dirname(sys.modules['core.render'].__file__)}, {a.threads} threads")
    for name in a.scenes:
        scene = trees.build(160, 120) if name == "trees" else hall.build(20000, 160, 120, glossy=name == "glossy")
        vr, vc = (int(v) for v in (a.trees_vc if name == "trees" else a.vc).split("x"))
        times = {}
        for solver, kw in (("MRCS", dict(rows=mr, columns=mc)),
                           ("VISIBILITY_CLUSTERING", dict(rows=vr, visibility_clusters=vc))):
            cpu.clear()
            t = time.process_time()
            extra = dict(light_budget=a.trees_budget) if name == "trees" else {}
            out = render(scene, RenderSettings(solver=solver, threads=a.threads, **kw, **extra))
            times[solver] = time.process_time() - t
            st = out.stats
            phases = ", ".join(f"{k} {v:.2f}" for k, v in cpu.items() if v >= 0.01)
            print(f"{name:<6} {solver:<21} ({st.solver}, {st.lights} lights) CPU {times[solver]:6.2f} s  "
                  f"{st.rays_cast / 1e6:5.2f} M rays  "
                  f"sha1 {hashlib.sha1(out.combined.tobytes()).hexdigest()[:12]}  [{phases}]", flush=True)
        print(f"{name:<6} VC / MRCS CPU {times['VISIBILITY_CLUSTERING'] / times['MRCS']:.2f}", flush=True)


if __name__ == "__main__":
    main()
