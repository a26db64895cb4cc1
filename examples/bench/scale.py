"""RowCol at scale: a million point lights at 1920×1080 through MRCS, with time and peak memory.

    .venv/bin/python examples/bench/scale.py [--lights 1000000] [--width 1920 --height 1080]
        [--rows 300] [--columns 900] [--threads 0] [--seed 0] [--no-tracemalloc]
        [--max-rss-gb 8] [--quick]

Builds the hall (examples/scenes/hall.py: point lights between stone blocks, so most lights light
only a small part of the image), renders it once with MRCS and prints, and writes to
out/bench/scale.csv (out/bench/scale_quick.csv with --quick, a PNG of the image beside it):

- wall time per phase (RenderStats phases: setup, lights, gather, rows, cluster, columns, film), the
  scene build before them, and the time inside Embree queries;
- occlusion rays cast and skipped (zero unoccluded term), camera rays;
- peak memory two ways: tracemalloc's peak (numpy's arrays are traced; per phase as well,
  see ``RenderStats.phase_peak_bytes``) and the process's maximum resident set size
  (``resource.getrusage(RUSAGE_SELF).ru_maxrss``: everything, with Embree's BVH, the interpreter
  and the libraries). ``/usr/bin/time -v .venv/bin/python examples/bench/scale.py`` reports the
  same maximum from outside as "Maximum resident set size";
- the memory model MRCS follows: the reduced matrix ρ (n lights × 3·rows float32, 12·rows bytes a
  light) is the one O(lights × rows) array; gather points take 84 bytes each and the film 56
  bytes a pixel; everything else is chunked (matrix.BLOCK_ELEMENTS elements per block,
  gather.PIXEL_CHUNK camera rays, clustering.CHUNK columns at a time);
- the machine's load average before and after (other processes on the same cores slow it down).

--quick: 100 000 lights at 480×270 (about a minute). --max-rss-gb G: exit with status 1 when the
maximum RSS exceeds G GB (10^9 bytes). The full run takes many minutes on two cores.
"""
from __future__ import annotations

import argparse
import os
import platform
import resource
import sys
import time
import tracemalloc

import numpy as np

from common import OUT, RenderSettings, write_csv

# isort: split

from core import clustering, gather, matrix  # noqa: E402
from core.png import write_png  # noqa: E402
from core.render import render  # noqa: E402

import hall  # noqa: E402  (examples/scenes, put on sys.path by common)

GATHER_POINT_BYTES = 6 * 12 + 8 + 4  # position, normal, offset normal, albedo, view, F0; pixel; alpha
FILM_PIXEL_BYTES = 24 + 4 + 4 + 12 + 12  # radiance (float64), alpha, depth, normal sum, normal


def max_rss_bytes() -> int:
    """The process's maximum resident set size so far (ru_maxrss is KiB on Linux, bytes on macOS)."""
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return int(rss) if sys.platform == "darwin" else int(rss) * 1024


class Progress:
    """Prints the render's phase messages when they change, and a line every 30 s within one."""

    def __init__(self, t0: float):
        self.t0 = t0
        self.message = None
        self.last = 0.0

    def __call__(self, fraction: float, message: str):
        now = time.perf_counter()
        if message != self.message or now - self.last >= 30.0:
            print(f"  [{now - self.t0:7.1f} s] {100 * fraction:5.1f} % {message}", flush=True)
            self.message, self.last = message, now


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--lights", type=int, default=1_000_000)
    ap.add_argument("--width", type=int, default=1920)
    ap.add_argument("--height", type=int, default=1080)
    ap.add_argument("--rows", type=int, default=300)
    ap.add_argument("--columns", type=int, default=900)
    ap.add_argument("--threads", type=int, default=0, help="ray threads (0 = all cores)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--no-tracemalloc", action="store_true",
                    help="do not trace allocations (max RSS only; numpy-heavy code runs a little faster)")
    ap.add_argument("--max-rss-gb", type=float, default=None, help="fail (exit 1) above this maximum RSS [GB]")
    ap.add_argument("--quick", action="store_true", help="100 000 lights at 480x270")
    ap.add_argument("--out", default=None, help="CSV path (default out/bench/scale.csv, scale_quick.csv with --quick)")
    a = ap.parse_args(argv)
    if a.quick:
        a.lights, a.width, a.height = 100_000, 480, 270
    csv_path = a.out or os.path.join(OUT, "scale_quick.csv" if a.quick else "scale.csv")
    png_path = os.path.splitext(csv_path)[0] + ".png"
    load_before = os.getloadavg()
    print(f"scale: hall with {a.lights} point lights at {a.width}x{a.height}, MRCS {a.rows} rows x "
          f"{a.columns} columns, {os.cpu_count()} cores, load average {load_before[0]:.2f} "
          f"{load_before[1]:.2f} {load_before[2]:.2f}", flush=True)
    if not a.no_tracemalloc:
        tracemalloc.start()
    t0 = time.perf_counter()
    scene = hall.build(n_lights=a.lights, width=a.width, height=a.height)
    build_s = time.perf_counter() - t0
    rss_scene = max_rss_bytes()
    settings = RenderSettings(solver="MRCS", rows=a.rows, columns=a.columns, seed=a.seed, threads=a.threads)
    t1 = time.perf_counter()
    if tracemalloc.is_tracing():
        tracemalloc.reset_peak()
        traced_base = tracemalloc.get_traced_memory()[0]
    out = render(scene, settings, progress=Progress(t1))
    wall = time.perf_counter() - t1
    st = out.stats
    traced_peak = max(st.peak_traced_bytes, tracemalloc.get_traced_memory()[1]) if tracemalloc.is_tracing() else 0
    rss = max_rss_bytes()
    load_after = os.getloadavg()
    if tracemalloc.is_tracing():
        tracemalloc.stop()
    os.makedirs(os.path.dirname(csv_path) or ".", exist_ok=True)
    write_png(png_path, out.combined)

    rho_bytes = st.lights * 3 * st.rows * 4
    model = {"reduced matrix rho": rho_bytes, "gather points": st.gather_points * GATHER_POINT_BYTES,
             "film": a.width * a.height * FILM_PIXEL_BYTES}
    row = dict(lights=st.lights, width=a.width, height=a.height, rows=st.rows, clusters=st.clusters,
               threads=a.threads, solver=st.solver, build_s=round(build_s, 2), wall_s=round(wall, 2))
    row.update({f"{k}_s": round(v, 2) for k, v in st.phase_seconds.items()})
    row.update(ray_s=round(st.ray_seconds, 2), rays_cast=st.rays_cast, rays_skipped=st.rays_skipped,
               camera_rays=st.camera_rays, gather_points=st.gather_points)
    row.update(tracemalloc_peak_mb=round(traced_peak / 1e6, 1) if traced_peak else "",
               render_traced_peak_mb=round((traced_peak - traced_base) / 1e6, 1) if traced_peak else "")
    row.update({f"{k}_peak_mb": round(v / 1e6, 1) for k, v in st.phase_peak_bytes.items()})
    row.update(scene_max_rss_mb=round(rss_scene / 1e6, 1), max_rss_mb=round(rss / 1e6, 1),
               rho_mb=round(rho_bytes / 1e6, 1), load_before=round(load_before[0], 2),
               load_after=round(load_after[0], 2), cores=os.cpu_count(), numpy=np.__version__,
               python=platform.python_version(), block_elements=matrix.BLOCK_ELEMENTS,
               pixel_chunk=gather.PIXEL_CHUNK, cluster_chunk=clustering.CHUNK)
    write_csv(csv_path, [row])

    print()
    print(st.report())
    print(f"\nscene build {build_s:.1f} s; render wall time {wall:.1f} s "
          f"({st.ray_seconds:.1f} s in Embree, {100 * st.ray_share:.0f} %)")
    print(f"rays: {st.rays_cast / 1e6:.1f} M occlusion cast, {st.rays_skipped / 1e6:.1f} M skipped, "
          f"{st.camera_rays / 1e6:.2f} M camera")
    print("memory model: " + ", ".join(f"{k} {v / 1e6:.0f} MB" for k, v in model.items())
          + f" ({12 * st.rows} bytes a light, {GATHER_POINT_BYTES} a gather point, {FILM_PIXEL_BYTES} a pixel)")
    if traced_peak:
        print(f"tracemalloc peak {traced_peak / 1e6:.0f} MB ({(traced_peak - traced_base) / 1e6:.0f} MB above "
              f"the scene); by phase: " + ", ".join(f"{k} {v / 1e6:.0f}" for k, v in st.phase_peak_bytes.items())
              + " MB")
    print(f"max RSS {rss / 1e6:.0f} MB ({rss_scene / 1e6:.0f} MB after building the scene)")
    print(f"load average {load_before[0]:.2f} before, {load_after[0]:.2f} after ({os.cpu_count()} cores)")
    print(f"wrote {csv_path} and {png_path}")
    if a.max_rss_gb is not None and rss > a.max_rss_gb * 1e9:
        print(f"FAIL: max RSS {rss / 1e9:.2f} GB is above {a.max_rss_gb:g} GB")
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
