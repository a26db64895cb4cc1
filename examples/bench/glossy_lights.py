"""Glossy receivers under many area lights (issue 11, core/ltc.py): what the glossy lobes' own
ratio costs, and what it changes, side by side in one run.

    .venv/bin/python examples/bench/glossy_lights.py [--lights 150] [--res 96 72] [--threads 2]

A glossy floor (Principled dielectric, roughness 0.25) and four glossy metal boxes under a grid of
square area lights 0.3–0.8 m up (every analytic emitter a POLYGON). Brute force and default MRCS
render it with the glossy ratio (``ltc.ENABLED``) and without it (the glossy lobe under the
Lambert ratio, as before), alternately, and print wall time, the process's CPU time, the load
average beside them and MRCS's relative L2 against brute force of the same mode.
"""
from __future__ import annotations

import argparse
import os
import time

import numpy as np

from common import RenderSettings, rel_l2

# isort: split

from core import ltc, shapes  # noqa: E402
from core.render import render  # noqa: E402
from core.scene import AREA_SQUARE, AreaLights, Camera, Materials, Scene  # noqa: E402


def build(n_lights=150, res=(96, 72), seed=0) -> Scene:
    rng = np.random.default_rng(seed)
    parts = [(*shapes.plane(12), 0)]
    for x, y in ((-2, -1), (2, -1), (-1, 2), (1.5, 1.5)):
        parts.append((*shapes.box((x - 0.3, y - 0.3, 0), (x + 0.3, y + 0.3, 0.5)), 1))
    v, t, m = shapes.merge(parts)
    mats = Materials([[0.5, 0.5, 0.5], [0.9, 0.7, 0.4]], [[0, 0, 0]] * 2, ["floor", "metal"],
                     roughness=[0.25, 0.3], metallic=[0.0, 1.0], specular_f0=[0.04, 0.0])
    side = int(np.ceil(np.sqrt(n_lights)))
    xs = (np.arange(side) - (side - 1) / 2) * (10 / side)
    grid = np.stack(np.meshgrid(xs, xs), -1).reshape(-1, 2)[:n_lights]
    matrices = []
    for x, y in grid:
        mm = np.eye(4)
        mm[:3, 3] = [x + rng.uniform(-0.2, 0.2), y + rng.uniform(-0.2, 0.2), rng.uniform(0.3, 0.8)]
        matrices.append(mm)
    return Scene(vertices=v, triangles=t, material_index=m, materials=mats,
                 area_lights=AreaLights(matrix=matrices, shape=[AREA_SQUARE] * len(matrices),
                                        size=[[0.3, 0.3]] * len(matrices),
                                        power=rng.uniform(5, 20, (len(matrices), 3))),
                 camera=Camera.look_at([0, -7, 4], [0, 0, 0], fov_y=0.9, aspect=res[0] / res[1]),
                 resolution=res)


def run(scene, solver, glossy, threads):
    ltc.ENABLED = glossy
    load = os.getloadavg()[0]
    t0, c0 = time.perf_counter(), time.process_time()
    out = render(scene, RenderSettings(solver=solver, threads=threads))
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    return out.combined[..., :3].astype(np.float64), wall, cpu, load


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--lights", type=int, default=150)
    ap.add_argument("--res", type=int, nargs=2, default=(96, 72))
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args(argv)
    scene = build(args.lights, tuple(args.res))
    images = {}
    print(f"{args.lights} area lights, {args.res[0]}×{args.res[1]}, {args.threads} threads")
    print(f"{'solver':12} {'glossy ratio':12} {'wall s':>8} {'CPU s':>8} {'load':>6} {'L2 vs brute':>12}")
    for solver in ("BRUTE_FORCE", "MRCS"):
        for glossy in (False, True):
            img, wall, cpu, load = run(scene, solver, glossy, args.threads)
            images[solver, glossy] = img
            err = rel_l2(img, images["BRUTE_FORCE", glossy]) if solver != "BRUTE_FORCE" else 0.0
            print(f"{solver:12} {str(glossy):12} {wall:8.2f} {cpu:8.2f} {load:6.2f} {err:12.4f}")
    ltc.ENABLED = True
    diff = rel_l2(images["BRUTE_FORCE", False], images["BRUTE_FORCE", True])
    print(f"brute force with / without the glossy ratio differ by {diff:.2%} relative L2")


if __name__ == "__main__":
    main()
