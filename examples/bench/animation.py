"""Animation benchmark: Temporal = Tensor against Per Frame MRCS and per-frame brute force on the hall
with a moving occluder, or (``--scene courtyard``) on stone blocks lit by four square area lights and a
sky with a moving wall (core only, no Blender).

    python examples/bench/animation.py [--lights 20000] [--width 320 --height 240] [--frames 24]
                                       [--chunk 8] [--columns 450,900,1800] [--rows 300]
                                       [--configs TEMPORAL:rows:columns,…] [--reference-share 1]
                                       [--seeds 0] [--threads 2] [--brute-force-cpu] [--refs-only]
                                       [--scene hall|courtyard] [--light-budget 0] [--exact-d]
                                       [--ratio-rows CHUNK|FRAME]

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
import re
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
for _p in (HERE, os.path.join(HERE, "..", ".."), os.path.join(HERE, "..", "scenes")):
    sys.path.insert(0, os.path.abspath(_p))
from core import matrix, shapes, tensor  # noqa: E402
from core.render import render  # noqa: E402
from core.scene import AreaLights, Camera, Materials, Scene  # noqa: E402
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


def courtyard_frames(width: int, height: int, count: int) -> list:
    """``count`` scenes of a courtyard lit by analytic emitters only (``--scene courtyard``): a 16 m
    ground with a grid of 3 × 3 stone blocks (1–2.5 m tall), four square area lights (1 m, facing
    down, 2.5–3.5 m high, 300–500 W) and a uniform sky, with a 3 m × 0.4 m × 2.5 m wall sliding
    across the blocks (x from −6 m to 6 m over the frames, at y = −1 m): every frame's soft shadows
    change. The light set is the default's (light budget 0: each emitter's own sample count)."""
    rng = np.random.default_rng(7)
    meshes = [(*shapes.plane(16), 0)]
    for ix in (-1, 0, 1):
        for iy in (-1, 0, 1):
            hgt = 1.0 + 1.5 * rng.random()
            meshes.append((*shapes.box((3 * ix - 0.6, 3 * iy + 0.9, 0), (3 * ix + 0.6, 3 * iy + 2.1, hgt)), 1))
    v0, t0, m0 = shapes.merge(meshes)
    mats = []
    for (x, y, z) in ((-3.5, -2.5, 3.0), (3.0, -3.0, 2.5), (-2.0, 3.5, 3.5), (2.5, 2.0, 3.2)):
        m = np.eye(4)
        m[:3, 3] = [x, y, z]
        mats.append(m)
    lights = AreaLights(matrix=mats, shape=[0] * 4, size=[[1.0, 1.0]] * 4,
                        power=[[500, 450, 400], [300, 320, 360], [420, 400, 380], [350, 350, 350]])
    out = []
    for t in range(count):
        x = -6.0 + 12.0 * t / max(count - 1, 1)
        v, tri = shapes.box((x - 1.5, -1.2, 0.0), (x + 1.5, -0.8, 2.5))
        out.append(Scene(vertices=np.concatenate([v0, v]).astype(np.float32),
                         triangles=np.concatenate([t0, tri + len(v0)]).astype(np.int32),
                         material_index=np.concatenate([m0, np.full(len(tri), 1, np.int32)]).astype(np.int32),
                         materials=Materials([[0.6, 0.6, 0.55], [0.55, 0.45, 0.4]], np.zeros((2, 3)),
                                             ["ground", "stone"]),
                         area_lights=lights, camera=Camera.look_at([0, -13, 8], [0, 0, 0.5], fov_y=0.75),
                         resolution=(width, height), world_color=np.float32([0.3, 0.35, 0.45])))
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
    if not pts:  # no Per Frame configuration
        return None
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


def subset_reference(scene, key: str, threads: int, mask: np.ndarray, light_budget: int = 0):
    """(P, 4) brute force at the pixels of ``mask`` (the rest 0), its wall and CPU seconds, cached
    in .cache/bench/ like ``common.reference``."""
    share = int(mask.sum())
    path = os.path.join(CACHE, f"{key}_at{share}_{tensor.scene_digest(scene)[:12]}.npz")
    if os.path.exists(path):
        z = np.load(path)
        return z["image"], float(z["seconds"]), float(z["cpu"])
    t, c = time.perf_counter(), time.process_time()
    # so that the hook runs; the light set of the renders (light_budget)
    cheap = RenderSettings(solver="MRCS", rows=1, columns=1, threads=threads, light_budget=light_budget)
    out = render(scene, cheap, solve=_BruteForceAt(mask))
    sec, cpu = time.perf_counter() - t, time.process_time() - c
    os.makedirs(CACHE, exist_ok=True)
    np.savez(path, image=out.combined.reshape(-1, 4), seconds=sec, cpu=cpu)
    return out.combined.reshape(-1, 4), sec, cpu


class MeasuredColumns:
    """While active (``with``), every ``matrix.shade_sum`` over a whole image's gather points (the
    columns of MRCS and of Tensor's frames, ``len(gp) == pixels``) shades only the gather points of
    the measured pixels (``mask``) and leaves the others 0. A pixel's value is its own gather point's
    (one per pixel), and a column's value at a gather point does not depend on the others, so the
    measured pixels get the values of a whole-image render, for ≈ share × the columns' rays; the
    rows and clustering are the whole image's. The columns' CPU seconds and rays are counted
    (``cpu``, ``rays``), so that a whole image's CPU time is cpu_run + (1/share − 1) · cpu (checked
    against whole-image renders with ``--time-frames``)."""

    def __init__(self, mask: np.ndarray):
        self.mask, self.cpu, self.rays, self._orig = mask, 0.0, 0, None

    def __enter__(self):
        self._orig = matrix.shade_sum

        def shade_sum(gp, lights, tracer, delta, stats=None, progress=None, preview=None):
            if len(gp) != len(self.mask):
                return self._orig(gp, lights, tracer, delta, stats, progress, preview)
            c, r = time.process_time(), 0 if stats is None else stats.rays_cast
            sel = np.flatnonzero(self.mask[gp.pixel])
            out = np.zeros((len(gp), 3))
            out[sel] = self._orig(gp.subset(sel), lights, tracer, delta, stats, progress, None)
            self.cpu += time.process_time() - c
            self.rays += 0 if stats is None else stats.rays_cast - r
            return out

        matrix.shade_sum = shade_sum
        return self

    def __exit__(self, *exc):
        matrix.shade_sum = self._orig


def run_path(key: str, tag: str, label: str, seed: int) -> str:
    """Where one configuration's sequence for one seed is kept (.cache/bench/anim_runs/<key>/<tag>/)."""
    return os.path.join(CACHE, "anim_runs", key, tag, f"{label.replace(' ', '_').replace('×', 'x')}_s{seed}.npz")


def render_sequence(scenes, settings, mask, path, measured_only=False):
    """Render the sequence with ``settings`` (``tensor.render_animation``) and keep in ``path`` what the
    tables need: the images at the mask's pixels (T, P, 4) float32, wall and CPU seconds of the whole
    sequence, rays, clusterings, light and time splits, the summed wall seconds per phase, the load
    average before and after. A kept run is read back instead of rendered (so configurations can run
    in separate processes and be reported together, ``--report``)."""
    if os.path.exists(path):
        z = np.load(path, allow_pickle=True)
        return {k: z[k] for k in z.files}
    load0 = os.getloadavg()[0]
    columns = MeasuredColumns(mask) if measured_only else None
    t, c = time.perf_counter(), time.process_time()
    if columns is None:
        outs = tensor.render_animation(scenes, settings)
    else:
        with columns:
            outs = tensor.render_animation(scenes, settings)
    wall, cpu = time.perf_counter() - t, time.process_time() - c
    measured_cpu = cpu
    if columns is not None:  # the whole image's columns: (1/share − 1) × the measured pixels' more
        more = len(mask) / max(int(mask.sum()), 1) - 1.0
        cpu += more * columns.cpu
        rays_more = int(more * columns.rays)
    else:
        rays_more = 0
    images = np.stack([o.combined.reshape(-1, 4)[mask] if mask is not None else o.combined.reshape(-1, 4)
                       for o in outs]).astype(np.float32)
    phases: dict = {}
    for o in outs:
        for k, v in o.stats.phase_seconds.items():
            phases[k] = phases.get(k, 0.0) + v
    light_splits = time_splits = 0
    for o in outs:  # the stats line of the frame that clustered its chunk: "…, N light splits, M time splits, …"
        if o.stats.temporal.endswith("clustered"):
            found = dict((w, int(n)) for n, w in re.findall(r"(\d+) (light|time) splits?", o.stats.temporal))
            light_splits += found.get("light", 0)
            time_splits += found.get("time", 0)
    rec = dict(images=images, wall=wall, cpu=cpu,
               rays=sum(o.stats.rays_cast + o.stats.estimate_rays for o in outs) + rays_more,
               clusterings=sum(o.stats.clusterings for o in outs), light_splits=light_splits,
               time_splits=time_splits, phase_names=np.array(list(phases)),
               phase_seconds=np.array(list(phases.values())),
               load=np.array([load0, os.getloadavg()[0]]), measured_cpu=measured_cpu,
               columns_cpu=0.0 if columns is None else columns.cpu,
               columns_rays=0 if columns is None else columns.rays,
               measured_only=measured_only)
    os.makedirs(os.path.dirname(path), exist_ok=True)
    np.savez(path, **rec)
    return rec


def run(scenes, settings, refs, label, seeds, mask=None, key="", tag="run", render_missing=True, measured_only=False):
    """One configuration over ``seeds`` (each a whole sequence, kept by :func:`render_sequence`): the
    means over seeds (with ``render_missing`` False, over the seeds kept; None if none is). Flicker
    is also split into the frame pairs that straddle a chunk boundary (t a multiple of the chunk) and
    those inside a chunk."""
    seconds, cpu, errors, flickers, clusterings, splits, lsplits = [], [], [], [], 0, 0, 0
    at_boundary, inside, rays, loads, phases = [], [], 0, [], {}
    boundary = np.arange(1, len(scenes)) % max(settings.frame_chunk, 1) == 0
    if not render_missing:  # the seeds kept
        seeds = [seed for seed in seeds if os.path.exists(run_path(key, tag, label, seed))]
        if not seeds:
            return None
    for seed in seeds:
        path = run_path(key, tag, label, seed)
        rec = render_sequence(scenes, dataclasses.replace(settings, seed=seed), mask, path, measured_only)
        if refs is None:  # --render-only: kept for a later --report
            continue
        n = len(scenes)
        seconds.append(float(rec["wall"]) / n)
        cpu.append(float(rec["cpu"]) / n)
        images = list(rec["images"])
        errors.append([rel_l2(i, r) for i, r in zip(images, refs)])
        terms = flicker_terms(images, refs)
        flickers.append(float(np.mean(terms)))
        at_boundary += list(terms[boundary])
        inside += list(terms[~boundary])
        clusterings += int(rec["clusterings"])
        rays += int(rec["rays"])
        splits += int(rec["time_splits"])
        lsplits += int(rec["light_splits"])
        loads += list(rec["load"])
        for k, v in zip(rec["phase_names"], rec["phase_seconds"]):
            phases[str(k)] = phases.get(str(k), 0.0) + float(v) / (n * len(seeds))
    if refs is None:
        print(f"  {label}: kept for --report", flush=True)
        return None
    row = dict(config=label, temporal=settings.temporal, rows=settings.rows, columns=settings.columns,
               seeds=len(seeds), seconds_per_frame=round(float(np.mean(seconds)), 3),
               cpu_seconds_per_frame=round(float(np.mean(cpu)), 3),
               cpu_spread=round(float(np.ptp(cpu)) / 2, 3),
               error=round(float(np.mean(errors)), 5), error_max=round(float(np.max(errors)), 5),
               error_spread=round(float(np.ptp(np.mean(errors, 1))) / 2, 5),
               flicker=round(float(np.mean(flickers)), 5),
               flicker_boundary=round(float(np.mean(at_boundary)), 5) if at_boundary else None,
               flicker_inside=round(float(np.mean(inside)), 5) if inside else None,
               rays_per_frame=rays // (len(seeds) * len(scenes)), clusterings=clusterings // len(seeds),
               light_splits=lsplits // len(seeds), time_splits=splits // len(seeds),
               load=f"{min(loads):.0f}–{max(loads):.0f}",
               phases="; ".join(f"{k} {v:.2f}" for k, v in phases.items()))
    print(f"  {label:<22} {row['seconds_per_frame']:7.2f} s/frame ({row['cpu_seconds_per_frame']:.2f} s CPU)  "
          f"error {row['error']:.4f}  "
          f"flicker {row['flicker']:.4f} (boundaries {row['flicker_boundary']}, inside {row['flicker_inside']})  "
          f"{row['rays_per_frame'] / 1e6:.1f} M rays/frame  clusterings {row['clusterings']}  "
          f"light splits {row['light_splits']}  time splits {row['time_splits']}  load {row['load']}\n"
          f"      wall s/frame per phase: {row['phases']}",
          flush=True)
    return row


def time_frames(scenes, settings, label) -> None:
    """Render ``scenes`` (the first frames of the animation) over the whole image with ``settings`` and
    print wall and CPU seconds per frame, the load, rays and wall seconds per phase."""
    load0 = os.getloadavg()[0]
    t, c = time.perf_counter(), time.process_time()
    outs = tensor.render_animation(scenes, settings)
    wall, cpu = (time.perf_counter() - t) / len(scenes), (time.process_time() - c) / len(scenes)
    phases: dict = {}
    for o in outs:
        for k, v in o.stats.phase_seconds.items():
            phases[k] = phases.get(k, 0.0) + v / len(scenes)
    rays = sum(o.stats.rays_cast + o.stats.estimate_rays for o in outs) / len(scenes)
    print(f"  {label} whole image, {len(scenes)} frames: {wall:.2f} s/frame wall, {cpu:.2f} s CPU/frame, "
          f"{rays / 1e6:.1f} M rays/frame, load {load0:.1f}–{os.getloadavg()[0]:.1f}\n      wall s/frame per phase: "
          + "; ".join(f"{k} {v:.2f}" for k, v in phases.items()), flush=True)


def plot(path: str, rows: list, brute_cpu: float | None, title: str) -> None:
    """Error and flicker against CPU seconds per frame, Tensor and Per Frame (one curve per rows
    setting), log–log, brute force's CPU time per frame (and its 1/20) as vertical lines."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.4), dpi=110)
    curves: dict = {}
    for r in rows:
        if r["config"] == "brute force":
            continue
        curves.setdefault((r["temporal"], r["rows"]), []).append(r)
    for ax, metric, name in ((axes[0], "error", "error (relative L2, mean over frames)"),
                             (axes[1], "flicker", "flicker (temporal error, mean over frame pairs)")):
        for (temporal, nrows), pts in sorted(curves.items()):
            pts = sorted(pts, key=lambda r: r["cpu_seconds_per_frame"])
            style = "o-" if temporal == "TENSOR" else "s--"
            ax.plot([p["cpu_seconds_per_frame"] for p in pts], [p[metric] for p in pts], style,
                    label=f"{'Tensor' if temporal == 'TENSOR' else 'Per Frame'}, {nrows} rows"
                          + (f" ({pts[0]['seeds']} seeds)" if pts[0]["seeds"] > 1 else ""))
        if brute_cpu:
            ax.axvline(brute_cpu / 20, color="grey", ls=":", lw=1, label=f"brute force / 20 ({brute_cpu / 20:.1f} s)")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("CPU seconds per frame")
        ax.set_ylabel(name)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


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
    ap.add_argument("--tag", default="run",
                    help="the name under which each configuration's sequences are kept (.cache/bench/anim_runs/)")
    ap.add_argument("--report", action="store_true",
                    help="render nothing: tabulate and plot the configurations kept under --tag (each over the "
                         "seeds of --seeds it has), e.g. from several processes")
    ap.add_argument("--measured-only", action="store_true",
                    help="with --reference-share: shade the columns at the measured pixels only (their values are "
                         "a whole image's), and extrapolate the whole image's CPU time from the columns' share")
    ap.add_argument("--time-frames", type=int, default=0,
                    help="instead: render the first N frames of each configuration over the whole image and print "
                         "CPU seconds per frame (no error), to check --measured-only's extrapolation")
    ap.add_argument("--render-only", action="store_true",
                    help="render and keep the configurations' sequences without the references (another process "
                         "may be computing them), for a later --report")
    ap.add_argument("--sequence-draws", action="store_true",
                    help="Tensor's clustering draws in sequence from the clustering stream, not the slots' own "
                         "numbers (core.tensor.SLOT_DRAWS = False; kept under the tag <tag>_seqdraws)")
    ap.add_argument("--scene", default="hall", choices=("hall", "courtyard"),
                    help="hall: point lights and a moving wall (--lights of them); courtyard: four square area "
                         "lights and a sky over stone blocks, a moving wall (analytic emitters only, "
                         ":func:`courtyard_frames`)")
    ap.add_argument("--light-budget", type=int, default=0,
                    help="samples per analytic emitter (RenderSettings.light_budget; 0, the default: automatic), "
                         "for the renders and the references")
    ap.add_argument("--exact-d", action="store_true",
                    help="Tensor's frames sum each analytic emitter's D_e over all of its samples, the path before "
                         "they took the ratio over their representatives (core.tensor.RATIO_FROM_REPRESENTATIVES = "
                         "False; kept under the tag <tag>_exactd)")
    ap.add_argument("--ratio-rows", default="CHUNK", choices=("CHUNK", "FRAME"),
                    help="the rows that weigh the lights in the emitter shares of Tensor's frames "
                         "(core.tensor.RATIO_ROWS; FRAME is kept under the tag <tag>_framerows)")
    ap.add_argument("--plot", default="", help="also plot error and flicker against CPU time into this PNG")
    a = ap.parse_args()
    if a.scene == "courtyard":
        scenes = courtyard_frames(a.width, a.height, a.frames)
        name = "courtyard" + (f"_lb{a.light_budget}" if a.light_budget else "")
    else:
        scenes = frames(a.lights, a.width, a.height, a.frames)
        name = f"hall_{a.lights}" + (f"_lb{a.light_budget}" if a.light_budget else "")
    print(f"{a.scene}, {a.lights if a.scene == 'hall' else 'area'} lights, {a.width}×{a.height}, {a.frames} "
          f"frames, chunks of {a.chunk}, seeds {a.seeds}", flush=True)
    base = RenderSettings(solver="MRCS", rows=a.rows, threads=a.threads, frame_chunk=a.chunk,
                          light_budget=a.light_budget)
    refs, ref_seconds, ref_cpu = [], [], []
    mask = None if a.reference_share >= 1 else pixel_subset(a.width, a.height, a.reference_share)
    for t, s in enumerate([] if a.render_only or a.time_frames else scenes):
        key = f"anim_{name}_{a.width}x{a.height}"
        if mask is None:
            # the light set's settings (the defaults): the reference does not depend on rows, chunks or temporal
            img, sec, _, _ = reference(s, key, a.threads, RenderSettings(light_budget=a.light_budget))
        else:
            img, sec, cpu = subset_reference(s, key, a.threads, mask, a.light_budget)
            # the whole image's brute force, extrapolated from the share's
            img, sec = img[mask], sec * len(mask) / mask.sum()
            ref_cpu.append(cpu * len(mask) / mask.sum())
        refs.append(img.reshape(-1, 4))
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
                 seconds_per_frame=round(float(np.mean(ref_seconds)), 3) if ref_seconds else 0.0,
                 cpu_seconds_per_frame=None if brute_cpu is None else round(brute_cpu, 3),
                 error=0.0, error_max=0.0, flicker=0.0, flicker_boundary=0.0, flicker_inside=0.0, rays_per_frame=0,
                 clusterings=0, light_splits=0, time_splits=0, load="", phases="", cpu_spread=0.0, error_spread=0.0)]
    if a.configs:
        configs = [(c.split(":")[0], int(c.split(":")[1]), int(c.split(":")[2])) for c in a.configs.split(",")]
    else:
        configs = [(t, a.rows, int(c)) for t in ("PER_FRAME", "TENSOR") for c in a.columns.split(",")]
    measured = a.width * a.height if mask is None else int(mask.sum())
    key = f"{name}_{a.width}x{a.height}_{a.frames}f_share{measured}"
    if a.measured_only and mask is None:
        ap.error("--measured-only needs --reference-share < 1")
    tag = a.tag + ("_measured" if a.measured_only else "") + ("_seqdraws" if a.sequence_draws else "") + \
        ("_exactd" if a.exact_d else "") + ("_framerows" if a.ratio_rows == "FRAME" else "")
    tensor.SLOT_DRAWS = not a.sequence_draws
    tensor.RATIO_FROM_REPRESENTATIVES = not a.exact_d
    tensor.RATIO_ROWS = a.ratio_rows
    if a.report:  # every kept configuration of the tag
        folder = os.path.join(CACHE, "anim_runs", key, tag)
        found = set()
        for name in sorted(os.listdir(folder)) if os.path.isdir(folder) else []:
            m = re.match(r"(per_frame|tensor)_(\d+)x(\d+)_c(\d+)_s\d+\.npz$", name)
            if m and int(m.group(4)) == a.chunk:
                found.add((m.group(1).upper(), int(m.group(2)), int(m.group(3))))
        configs = sorted(found, key=lambda x: (x[0], x[1], x[2]))
    for temporal, r, c in configs:
        s = dataclasses.replace(base, rows=r, columns=c, temporal=temporal)
        print(f"  (load {os.getloadavg()[0]:.1f})", end="")
        label = f"{temporal.lower()} {r}×{c} c{a.chunk}"
        if a.time_frames:
            time_frames(scenes[:a.time_frames], s, label)
            continue
        row = run(scenes, s, None if a.render_only else refs, label, seeds, mask, key, tag,
                  render_missing=not a.report,
                  measured_only=a.measured_only)
        if row is None and not a.render_only:
            print(f"  {temporal.lower()} {r}×{c}: not every seed kept, left out")
        else:
            rows.append(row)
    if a.time_frames or a.render_only:
        return
    write_csv(os.path.join(OUT, "animation.csv"), rows)
    if a.plot:
        what = f"hall with a moving wall, {a.lights} lights" if a.scene == "hall" else \
            "courtyard with a moving wall, 4 area lights and a sky"
        plot(a.plot, rows, brute_cpu, f"{what}, {a.width}×{a.height}, {a.frames} frames, Tensor chunks of {a.chunk}")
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
