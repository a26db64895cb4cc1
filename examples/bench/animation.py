"""Animation benchmark: Temporal = Tensor against Per Frame MRCS and per-frame brute force on the hall
with a moving occluder (core only, no Blender).

    python examples/bench/animation.py [--lights 20000] [--width 320 --height 240] [--frames 24]
                                       [--chunk 8] [--columns 450,900,1800] [--rows 300]

The scene is the hall (examples/scenes/hall.py: n point lights low between stone blocks) with a
5 m tall wall segment, 4 m wide, sliding across the hall in front of the camera over the frames, so
that every frame's visibility changes. Each configuration renders every frame (``core.tensor
.render_animation``: a chunk's clustering is computed when its first frame renders, and its time
counts in that frame), and is compared with the per-frame brute-force reference R (cached in
.cache/bench/):

- error: the relative L2 ‖I_t − R_t‖ / ‖R_t‖ on linear RGB, averaged over the frames;
- flicker (temporal error): the relative L2 of the frame-to-frame change against the reference's,
  ‖(I_t − I_{t−1}) − (R_t − R_{t−1})‖ / ‖R_t‖, averaged over t = 1 … T − 1 (0 for an image that
  is wrong the same way in every frame; a solver whose error changes from frame to frame flickers);
- seconds per frame: wall time of the whole sequence over its frames, and its CPU time (the
  process's, which other processes' load moves less); the equal-time table uses the CPU time.

With ``--seeds 0,1,…`` each configuration renders the sequence once per seed, and every number is
the mean over the seeds (a chunk's clustering is one draw for all its frames, so one seed's mean
error over 24 frames rests on three draws only).

Results go to out/bench/animation.csv, and a table (every configuration, then Tensor interpolated
log–log at each Per Frame configuration's time: equal time) is printed.
"""
from __future__ import annotations

import argparse
import copy
import dataclasses
import os
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
for _p in (HERE, os.path.join(HERE, "..", ".."), os.path.join(HERE, "..", "scenes")):
    sys.path.insert(0, os.path.abspath(_p))
from core import shapes, tensor  # noqa: E402
from core.settings import RenderSettings  # noqa: E402

import hall  # noqa: E402  (examples/scenes)
from common import OUT, error_at_time, reference, rel_l2, write_csv  # noqa: E402

STONE = 2  # the hall's stone material


def frames(n_lights: int, width: int, height: int, count: int) -> list:
    """``count`` scenes of the hall with a wall segment (x from −9 m to 9 m over the frames, at
    y = −2 m, 4 m × 0.6 m × 5 m) in front of the camera."""
    base = hall.build(n_lights, width, height)
    out = []
    for t in range(count):
        x = -9.0 + 18.0 * t / max(count - 1, 1)
        v, tri = shapes.box((x - 2.0, -2.3, 0.0), (x + 2.0, -1.7, 5.0))
        s = copy.deepcopy(base)
        s.triangles = np.concatenate([s.triangles, tri + len(s.vertices)]).astype(np.int32)
        s.vertices = np.concatenate([s.vertices, v]).astype(np.float32)
        s.material_index = np.concatenate([s.material_index, np.full(len(tri), STONE, np.int32)])
        s.camera_visible = np.concatenate([s.camera_visible, np.ones(len(tri), bool)])
        s.casts_shadow = np.concatenate([s.casts_shadow, np.ones(len(tri), bool)])
        s.holdout = np.concatenate([s.holdout, np.zeros(len(tri), bool)])
        s.shadow_catcher = np.concatenate([s.shadow_catcher, np.zeros(len(tri), bool)])
        out.append(s)
    return out


def flicker(images, refs) -> float:
    """Mean over t ≥ 1 of ‖(I_t − I_{t−1}) − (R_t − R_{t−1})‖ / ‖R_t‖ (linear RGB)."""
    vals = []
    for t in range(1, len(images)):
        d = (images[t][..., :3] - images[t - 1][..., :3]) - (refs[t][..., :3] - refs[t - 1][..., :3])
        vals.append(float(np.linalg.norm(d) / np.linalg.norm(refs[t][..., :3])))
    return float(np.mean(vals)) if vals else 0.0


def run(scenes, settings, refs, label, seeds):
    """One configuration over ``seeds`` (each a whole sequence): the means over seeds."""
    seconds, cpu, errors, flickers, clusterings, splits = [], [], [], [], 0, 0
    for seed in seeds:
        s = dataclasses.replace(settings, seed=seed)
        t, c = time.perf_counter(), time.process_time()
        outs = tensor.render_animation(scenes, s)
        seconds.append((time.perf_counter() - t) / len(scenes))
        cpu.append((time.process_time() - c) / len(scenes))
        images = [o.combined for o in outs]
        errors.append([rel_l2(i, r) for i, r in zip(images, refs)])
        flickers.append(flicker(images, refs))
        clusterings += sum(o.stats.clusterings for o in outs)
        splits += sum(int(o.stats.temporal.split(", ")[1].split()[0]) for o in outs
                      if o.stats.temporal.endswith("clustered"))
    row = dict(config=label, temporal=settings.temporal, rows=settings.rows, columns=settings.columns,
               seeds=len(seeds), seconds_per_frame=round(float(np.mean(seconds)), 3),
               cpu_seconds_per_frame=round(float(np.mean(cpu)), 3),
               error=round(float(np.mean(errors)), 5), error_max=round(float(np.max(errors)), 5),
               flicker=round(float(np.mean(flickers)), 5), clusterings=clusterings // len(seeds),
               time_splits=splits // len(seeds))
    print(f"  {label:<22} {row['seconds_per_frame']:7.2f} s/frame ({row['cpu_seconds_per_frame']:.2f} s CPU)  "
          f"error {row['error']:.4f}  "
          f"flicker {row['flicker']:.4f}  clusterings {row['clusterings']}  time splits {row['time_splits']}",
          flush=True)
    return row


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--lights", type=int, default=20000)
    ap.add_argument("--width", type=int, default=320)
    ap.add_argument("--height", type=int, default=240)
    ap.add_argument("--frames", type=int, default=24)
    ap.add_argument("--chunk", type=int, default=8)
    ap.add_argument("--rows", type=int, default=300)
    ap.add_argument("--columns", default="450,900,1800")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--refs-only", action="store_true", help="compute (and cache) the references, then stop")
    ap.add_argument("--seeds", default="0", help="comma-separated seeds; every metric is their mean")
    a = ap.parse_args()
    scenes = frames(a.lights, a.width, a.height, a.frames)
    print(f"hall, {a.lights} lights, {a.width}×{a.height}, {a.frames} frames, chunks of {a.chunk}, seeds {a.seeds}",
          flush=True)
    base = RenderSettings(rows=a.rows, threads=a.threads, frame_chunk=a.chunk)
    refs, ref_seconds = [], []
    for t, s in enumerate(scenes):
        # the light set's settings (the defaults): the reference does not depend on rows, chunks or temporal
        img, sec, _, _ = reference(s, f"anim_hall_{a.lights}_{a.width}x{a.height}", a.threads, RenderSettings())
        refs.append(img)
        ref_seconds.append(sec)
        print(f"  reference frame {t + 1}/{len(scenes)}: {sec:.1f} s", flush=True)
    if a.refs_only:
        return
    seeds = [int(x) for x in a.seeds.split(",")]
    rows = [dict(config="brute force", temporal="PER_FRAME", rows=0, columns=0, seeds=1,
                 seconds_per_frame=round(float(np.mean(ref_seconds)), 3), cpu_seconds_per_frame=None,
                 error=0.0, error_max=0.0, flicker=0.0,
                 clusterings=0, time_splits=0)]
    columns = [int(c) for c in a.columns.split(",")]
    for temporal in ("PER_FRAME", "TENSOR"):
        for c in columns:
            s = dataclasses.replace(base, columns=c, temporal=temporal)
            rows.append(run(scenes, s, refs, f"{temporal.lower()} {a.rows}×{c}", seeds))
    write_csv(os.path.join(OUT, "animation.csv"), rows)
    print("\n| configuration | s/frame | error | flicker | clusterings | time splits |")
    print("| --- | --- | --- | --- | --- | --- |")
    for r in rows:
        print(f"| {r['config']} | {r['seconds_per_frame']:.2f} | {r['error']:.4f} | {r['flicker']:.4f} | "
              f"{r['clusterings']} | {r['time_splits']} |")
    tens = [r for r in rows if r["temporal"] == "TENSOR"]
    # CPU time: on a shared machine the wall time of one configuration moves with the others' load
    print("\nat equal CPU time (Tensor interpolated log–log at Per Frame's CPU time):")
    print("| CPU s/frame | Per Frame error | Tensor error | Per Frame flicker | Tensor flicker |")
    print("| --- | --- | --- | --- | --- |")
    for r in rows:
        if r["temporal"] != "PER_FRAME" or r["config"] == "brute force":
            continue
        sec = r["cpu_seconds_per_frame"]
        e = error_at_time([(x["cpu_seconds_per_frame"], x["error"]) for x in tens], sec)
        f = error_at_time([(x["cpu_seconds_per_frame"], x["flicker"]) for x in tens], sec)
        fmt = lambda v: "outside" if v is None else f"{v:.4f}"  # noqa: E731
        print(f"| {sec:.2f} | {r['error']:.4f} | {fmt(e)} | {r['flicker']:.4f} | {fmt(f)} |")


if __name__ == "__main__":
    main()
