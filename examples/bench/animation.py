"""Animation benchmark: Temporal = Tensor against Per Frame MRCS and per-frame brute force on the hall
with a moving occluder (core only, no Blender).

    python examples/bench/animation.py [--lights 20000] [--width 320 --height 240] [--frames 24]
                                       [--chunk 8] [--columns 450,900,1800] [--rows 300]
                                       [--configs TEMPORAL:rows:columns,…] [--reference-share 1]
                                       [--seeds 0] [--threads 2] [--brute-force-cpu] [--refs-only]

The scene is the hall (examples/scenes/hall.py: n point lights low between stone blocks) with a
5 m tall wall segment, 4 m wide, sliding across the hall in front of the camera over the frames, so
that every frame's visibility changes. Each configuration (both MRCS; ``--configs`` lists them as
PER_FRAME:300:900,TENSOR:38:900, …, else --rows × each of --columns for both) renders every frame
(``core.tensor.render_animation``: a chunk's clustering is computed when its first frame renders,
and its time counts in that frame), and is compared with the per-frame brute-force reference R
(cached in .cache/bench/; with ``--reference-share s`` brute force only at a fixed random share s
of the pixels, the same in every frame, and every error measured there: the references then cost
s of the whole image's, and brute force's time per frame is extrapolated from them):

- error: the relative L2 ‖I_t − R_t‖ / ‖R_t‖ on linear RGB, averaged over the frames;
- flicker (temporal error): the relative L2 of the frame-to-frame change against the reference's,
  ‖(I_t − I_{t−1}) − (R_t − R_{t−1})‖ / ‖R_t‖, averaged over t = 1 … T − 1 (0 for an image that
  is wrong the same way in every frame; a solver whose error changes from frame to frame flickers),
  and apart over the frame pairs that straddle a chunk boundary and those inside a chunk;
- seconds per frame: wall time of the whole sequence over its frames, and its CPU time (the
  process's, which other processes' load moves less); the comparisons use the CPU time;
- shadow rays per frame, the error estimate's held-out rays included.

With ``--seeds 0,1,…`` each configuration renders the sequence once per seed, and every number is
the mean over the seeds (a chunk's clustering is one draw for all its frames, so one seed's mean
error over 24 frames rests on three draws only).

Results go to out/bench/animation.csv, and tables are printed: every configuration; at equal error
(Per Frame's CPU time and flicker interpolated log–log at each Tensor point's error: the time and
flicker ratios, and brute force's CPU time over Tensor's); at equal CPU time.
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
from core import matrix, shapes, tensor  # noqa: E402
from core.render import render  # noqa: E402
from core.settings import RenderSettings  # noqa: E402

import hall  # noqa: E402  (examples/scenes)
from common import CACHE, OUT, error_at_time, reference, rel_l2, write_csv  # noqa: E402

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


def flicker_terms(images, refs) -> np.ndarray:
    """(T − 1,) ‖(I_t − I_{t−1}) − (R_t − R_{t−1})‖ / ‖R_t‖ for t = 1 … T − 1 (linear RGB)."""
    vals = []
    for t in range(1, len(images)):
        d = (images[t][..., :3] - images[t - 1][..., :3]) - (refs[t][..., :3] - refs[t - 1][..., :3])
        vals.append(float(np.linalg.norm(d) / np.linalg.norm(refs[t][..., :3])))
    return np.array(vals)


def flicker(images, refs) -> float:
    """Mean over t ≥ 1 of ‖(I_t − I_{t−1}) − (R_t − R_{t−1})‖ / ‖R_t‖ (linear RGB)."""
    vals = flicker_terms(images, refs)
    return float(np.mean(vals)) if len(vals) else 0.0


def time_at_error(points, e):
    """CPU time of a curve [(seconds, error)] at error e, log–log interpolated over the points
    sorted by error (None outside it)."""
    pts = sorted((p[1], p[0]) for p in points)
    es, ts = np.log([max(p[0], 1e-9) for p in pts]), np.log([p[1] for p in pts])
    if not (es[0] <= np.log(e) <= es[-1]):
        return None
    return float(np.exp(np.interp(np.log(e), es, ts)))


def along_error(points, e):
    """A curve's value [(error, value)] at error e, log–log interpolated (None outside it)."""
    return time_at_error([(v, x) for x, v in points], e)


@dataclasses.dataclass
class _Shaded:
    radiance: np.ndarray
    warnings: list = dataclasses.field(default_factory=list)
    rows_only: bool = True  # no error estimate of its own (the hall has no VPLs or shadow catchers)


class _BruteForceAt:
    """A ``core.render.render`` solve hook: brute force at the gather points of the pixels in
    ``mask`` (window pixels,) bool only, 0 elsewhere (one gather point per pixel, its centre, so a
    pixel's value is its own gather point's)."""

    def __init__(self, mask):
        self.mask = mask

    def __call__(self, ctx, pass_index):
        sel = np.flatnonzero(self.mask[ctx.gp.pixel])
        radiance = np.zeros((len(ctx.gp), 3))
        if len(sel):
            radiance[sel] = matrix.shade_sum(ctx.gp.subset(sel), ctx.lights, ctx.tracer, ctx.delta, ctx.stats)
        return _Shaded(radiance)


def pixel_subset(width: int, height: int, share: float) -> np.ndarray:
    """(width · height,) bool: a fixed random ``share`` of the pixels (all for share ≥ 1), the same
    in every frame."""
    if share >= 1:
        return np.ones(width * height, bool)
    return np.random.default_rng(20261215).random(width * height) < share


def subset_reference(scene, key: str, threads: int, mask: np.ndarray):
    """(P, 4) brute force at the pixels of ``mask`` (the rest 0), its wall and CPU seconds, cached
    in .cache/bench/ like ``common.reference``."""
    share = int(mask.sum())
    path = os.path.join(CACHE, f"{key}_at{share}_{tensor.scene_digest(scene)[:12]}.npz")
    if os.path.exists(path):
        z = np.load(path)
        return z["image"], float(z["seconds"]), float(z["cpu"])
    t, c = time.perf_counter(), time.process_time()
    cheap = RenderSettings(solver="MRCS", rows=1, columns=1, threads=threads)  # so that the hook runs
    out = render(scene, cheap, solve=_BruteForceAt(mask))
    sec, cpu = time.perf_counter() - t, time.process_time() - c
    os.makedirs(CACHE, exist_ok=True)
    np.savez(path, image=out.combined.reshape(-1, 4), seconds=sec, cpu=cpu)
    return out.combined.reshape(-1, 4), sec, cpu


def run(scenes, settings, refs, label, seeds, mask=None):
    """One configuration over ``seeds`` (each a whole sequence): the means over seeds. Flicker is
    also split into the frame pairs that straddle a chunk boundary (t a multiple of the chunk) and
    those inside a chunk."""
    seconds, cpu, errors, flickers, clusterings, splits = [], [], [], [], 0, 0
    at_boundary, inside, rays = [], [], 0
    boundary = np.arange(1, len(scenes)) % max(settings.frame_chunk, 1) == 0
    for seed in seeds:
        s = dataclasses.replace(settings, seed=seed)
        t, c = time.perf_counter(), time.process_time()
        outs = tensor.render_animation(scenes, s)
        seconds.append((time.perf_counter() - t) / len(scenes))
        cpu.append((time.process_time() - c) / len(scenes))
        images = [o.combined.reshape(-1, 4)[mask] if mask is not None else o.combined for o in outs]
        errors.append([rel_l2(i, r) for i, r in zip(images, refs)])
        terms = flicker_terms(images, refs)
        flickers.append(float(np.mean(terms)))
        at_boundary += list(terms[boundary])
        inside += list(terms[~boundary])
        clusterings += sum(o.stats.clusterings for o in outs)
        rays += sum(o.stats.rays_cast + o.stats.estimate_rays for o in outs)
        splits += sum(int(o.stats.temporal.split(", ")[1].split()[0]) for o in outs
                      if o.stats.temporal.endswith("clustered"))
    row = dict(config=label, temporal=settings.temporal, rows=settings.rows, columns=settings.columns,
               seeds=len(seeds), seconds_per_frame=round(float(np.mean(seconds)), 3),
               cpu_seconds_per_frame=round(float(np.mean(cpu)), 3),
               error=round(float(np.mean(errors)), 5), error_max=round(float(np.max(errors)), 5),
               flicker=round(float(np.mean(flickers)), 5),
               flicker_boundary=round(float(np.mean(at_boundary)), 5) if at_boundary else None,
               flicker_inside=round(float(np.mean(inside)), 5) if inside else None,
               rays_per_frame=rays // (len(seeds) * len(scenes)), clusterings=clusterings // len(seeds),
               time_splits=splits // len(seeds))
    print(f"  {label:<22} {row['seconds_per_frame']:7.2f} s/frame ({row['cpu_seconds_per_frame']:.2f} s CPU)  "
          f"error {row['error']:.4f}  "
          f"flicker {row['flicker']:.4f} (boundaries {row['flicker_boundary']}, inside {row['flicker_inside']})  "
          f"{row['rays_per_frame'] / 1e6:.1f} M rays/frame  clusterings {row['clusterings']}  "
          f"time splits {row['time_splits']}",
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
    ap.add_argument("--configs", default="",
                    help="instead of --rows/--columns: comma-separated TEMPORAL:rows:columns, e.g. "
                         "PER_FRAME:300:900,TENSOR:100:900")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--seeds", default="0", help="comma-separated seeds; every metric is their mean")
    ap.add_argument("--brute-force-cpu", action="store_true",
                    help="time brute force afresh on the first frame (wall and CPU, in this run)")
    ap.add_argument("--reference-share", type=float, default=1.0,
                    help="brute force only at this fixed random share of the pixels, and every error and "
                         "flicker measured there (the same pixels in every frame): the references cost that "
                         "share of the whole image's")
    ap.add_argument("--refs-only", action="store_true", help="compute (and cache) the references, then stop")
    a = ap.parse_args()
    scenes = frames(a.lights, a.width, a.height, a.frames)
    print(f"hall, {a.lights} lights, {a.width}×{a.height}, {a.frames} frames, chunks of {a.chunk}, seeds {a.seeds}",
          flush=True)
    base = RenderSettings(solver="MRCS", rows=a.rows, threads=a.threads, frame_chunk=a.chunk)
    refs, ref_seconds, ref_cpu = [], [], []
    mask = None if a.reference_share >= 1 else pixel_subset(a.width, a.height, a.reference_share)
    for t, s in enumerate(scenes):
        key = f"anim_hall_{a.lights}_{a.width}x{a.height}"
        if mask is None:
            # the light set's settings (the defaults): the reference does not depend on rows, chunks or temporal
            img, sec, _, _ = reference(s, key, a.threads, RenderSettings())
        else:
            img, sec, cpu = subset_reference(s, key, a.threads, mask)
            # the whole image's brute force, extrapolated from the share's
            img, sec = img[mask], sec * len(mask) / mask.sum()
            ref_cpu.append(cpu * len(mask) / mask.sum())
        refs.append(img)
        ref_seconds.append(sec)
        print(f"  reference frame {t + 1}/{len(scenes)}: {sec:.1f} s", flush=True)
    if a.refs_only:
        return
    seeds = [int(x) for x in a.seeds.split(",")]
    brute_cpu = float(np.mean(ref_cpu)) if ref_cpu else None
    if brute_cpu is not None:
        print(f"  brute force per frame, extrapolated from the pixel share: {np.mean(ref_seconds):.1f} s wall, "
              f"{brute_cpu:.1f} s CPU", flush=True)
    if a.brute_force_cpu:
        t, c = time.perf_counter(), time.process_time()
        render(scenes[0], RenderSettings(solver="BRUTE_FORCE", threads=a.threads))
        brute_cpu = time.process_time() - c
        print(f"  brute force afresh on frame 1: {time.perf_counter() - t:.1f} s wall, {brute_cpu:.1f} s CPU "
              f"(load {os.getloadavg()[0]:.1f})", flush=True)
    rows = [dict(config="brute force", temporal="PER_FRAME", rows=0, columns=0, seeds=1,
                 seconds_per_frame=round(float(np.mean(ref_seconds)), 3),
                 cpu_seconds_per_frame=None if brute_cpu is None else round(brute_cpu, 3),
                 error=0.0, error_max=0.0, flicker=0.0, flicker_boundary=0.0, flicker_inside=0.0, rays_per_frame=0,
                 clusterings=0, time_splits=0)]
    if a.configs:
        configs = [(c.split(":")[0], int(c.split(":")[1]), int(c.split(":")[2])) for c in a.configs.split(",")]
    else:
        configs = [(t, a.rows, int(c)) for t in ("PER_FRAME", "TENSOR") for c in a.columns.split(",")]
    for temporal, r, c in configs:
        s = dataclasses.replace(base, rows=r, columns=c, temporal=temporal)
        print(f"  (load {os.getloadavg()[0]:.1f})", end="")
        rows.append(run(scenes, s, refs, f"{temporal.lower()} {r}×{c}", seeds, mask))
    write_csv(os.path.join(OUT, "animation.csv"), rows)
    print("\n| configuration | s/frame | CPU s/frame | M rays/frame | error | flicker | at boundaries | inside |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- |")
    for r in rows:
        cpu = "" if r["cpu_seconds_per_frame"] is None else f"{r['cpu_seconds_per_frame']:.2f}"
        print(f"| {r['config']} | {r['seconds_per_frame']:.2f} | {cpu} | {r['rays_per_frame'] / 1e6:.1f} | "
              f"{r['error']:.4f} | {r['flicker']:.4f} | {r['flicker_boundary']} | {r['flicker_inside']} |")
    tens = [r for r in rows if r["temporal"] == "TENSOR"]
    per = [r for r in rows if r["temporal"] == "PER_FRAME" and r["config"] != "brute force"]
    # CPU time: on a shared machine the wall time of one configuration moves with the others' load
    print("\nat equal error (Per Frame's CPU time and flicker interpolated log–log at each Tensor error):")
    print("| Tensor | error | Tensor CPU s/frame | Per Frame CPU s/frame | time ratio | flicker ratio | "
          "brute force / Tensor CPU |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    fmt = lambda v, d=2: "outside" if v is None else f"{v:.{d}f}"  # noqa: E731
    for r in tens:
        e = r["error"]
        t_pf = time_at_error([(x["cpu_seconds_per_frame"], x["error"]) for x in per], e)
        f_pf = along_error([(x["error"], x["flicker"]) for x in per], e)
        ratio = None if t_pf is None else t_pf / r["cpu_seconds_per_frame"]
        fl = None if f_pf is None else f_pf / max(r["flicker"], 1e-12)
        bf = None if brute_cpu is None else brute_cpu / r["cpu_seconds_per_frame"]
        print(f"| {r['config']} | {e:.4f} | {r['cpu_seconds_per_frame']:.2f} | {fmt(t_pf)} | {fmt(ratio)} | "
              f"{fmt(fl)} | {fmt(bf, 1)} |")
    print("\nat equal CPU time (Tensor interpolated log–log at Per Frame's CPU time):")
    print("| CPU s/frame | Per Frame error | Tensor error | Per Frame flicker | Tensor flicker |")
    print("| --- | --- | --- | --- | --- |")
    for r in per:
        sec = r["cpu_seconds_per_frame"]
        e = error_at_time([(x["cpu_seconds_per_frame"], x["error"]) for x in tens], sec)
        f = error_at_time([(x["cpu_seconds_per_frame"], x["flicker"]) for x in tens], sec)
        print(f"| {sec:.2f} | {r['error']:.4f} | {fmt(e, 4)} | {r['flicker']:.4f} | {fmt(f, 4)} |")


if __name__ == "__main__":
    main()
