"""Chunk-boundary flicker of Temporal = Tensor, with the clustering's draws taken from the slots' own
numbers (``core.tensor.SLOT_DRAWS``, ``tensor_clustering.SlotDraws``) against draws in sequence from
the clustering stream (core only, small and many seeds).

    python examples/bench/tensor_boundary.py [--lights 2000] [--width 48 --height 36] [--frames 16]
                                             [--chunk 4] [--rows 24] [--columns 60] [--seeds 8]

The scene is examples/bench/animation.py's (the hall with a wall sliding in front of the camera) at a
small size, so that many seeds fit; per-frame brute force is the reference (cached in .cache/bench/).
For each variant and seed the sequence is rendered (``core.tensor.render_animation``) and the
flicker terms ‖(I_t − I_{t−1}) − (R_t − R_{t−1})‖ / ‖R_t‖ are split into the frame pairs that
straddle a chunk boundary and those inside a chunk; printed are their means ± standard errors over
seeds, and the mean error ‖I_t − R_t‖ / ‖R_t‖.
"""
from __future__ import annotations

import argparse
import dataclasses
import os
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
for _p in (HERE, os.path.join(HERE, "..", ".."), os.path.join(HERE, "..", "scenes")):
    sys.path.insert(0, os.path.abspath(_p))
from animation import flicker_terms, frames  # noqa: E402

from core import tensor  # noqa: E402
from core.settings import RenderSettings  # noqa: E402

from common import reference, rel_l2  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--lights", type=int, default=2000)
    ap.add_argument("--width", type=int, default=48)
    ap.add_argument("--height", type=int, default=36)
    ap.add_argument("--frames", type=int, default=16)
    ap.add_argument("--chunk", type=int, default=4)
    ap.add_argument("--rows", type=int, default=24)
    ap.add_argument("--columns", type=int, default=60)
    ap.add_argument("--seeds", type=int, default=8)
    ap.add_argument("--threads", type=int, default=1)
    a = ap.parse_args()
    scenes = frames(a.lights, a.width, a.height, a.frames)
    key = f"anim_hall_{a.lights}_{a.width}x{a.height}"
    refs = [reference(s, key, a.threads, RenderSettings())[0] for s in scenes]
    settings = RenderSettings(solver="MRCS", rows=a.rows, columns=a.columns, temporal="TENSOR",
                              frame_chunk=a.chunk, threads=a.threads)
    boundary = np.arange(1, len(scenes)) % a.chunk == 0
    print(f"hall, {a.lights} lights, {a.width}×{a.height}, {a.frames} frames in chunks of {a.chunk}, "
          f"Tensor {a.rows} × {a.columns}, {a.seeds} seeds", flush=True)
    print("| clustering draws | flicker at boundaries | inside chunks | error |")
    print("| --- | --- | --- | --- |")
    for name, slot_draws in (("in sequence (clustering stream)", False), ("the slots' own (SlotDraws)", True)):
        tensor.SLOT_DRAWS = slot_draws
        at, inside, errors = [], [], []
        for seed in range(a.seeds):
            outs = tensor.render_animation(scenes, dataclasses.replace(settings, seed=seed))
            images = [o.combined for o in outs]
            terms = flicker_terms(images, refs)
            at.append(terms[boundary].mean())
            inside.append(terms[~boundary].mean())
            errors.append(np.mean([rel_l2(i, r) for i, r in zip(images, refs)]))
        se = lambda x: np.std(x, ddof=1) / np.sqrt(len(x))  # noqa: E731
        print(f"| {name} | {np.mean(at):.4f} ± {se(at):.4f} | {np.mean(inside):.4f} ± {se(inside):.4f} | "
              f"{np.mean(errors):.4f} ± {se(errors):.4f} |", flush=True)


if __name__ == "__main__":
    main()
