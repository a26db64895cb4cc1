"""Ray-throughput probe (issue #4): occlusion rays per second of RowCol's visibility layer against
embreex called directly, on the same shadow rays of the same scene.

    .venv/bin/python examples/bench/rays.py [--rays 4000000] [--threads 1,2] [--repeats 3]
        [--scenes trees,hall] [--width 160 --height 120] [--quick] [--stages]

For each scene (the trees: ~300 k triangles of incoherent foliage, sun + sky; the hall: a few
hundred triangles, 20 000 point lights) the camera rays of a width × height frame give the
gather points; shadow rays are built as the solvers build them (``core.matrix``: blocks of 512
consecutive gather points × 1024 random lights of the light set, one ray per element with G > 0,
origins offset along the normal, segments shortened by 2δ) until --rays rays. Then, at each thread
count T, the same rays go through

- ``embreex``: ``EmbreeScene.run(..., query="OCCLUDED")`` in one call per thread on 1/T of the
  rays (T plain threads, no chunking): the floor of what Embree costs;
- ``RayTracer``: ``core.visibility.RayTracer.submit_occluded`` once per block with up to
  ``core.matrix.PIPELINE_DEPTH`` blocks in flight (chunks on its thread pool, the ray clock,
  contiguity copies, result concatenation): the visibility layer alone;
- ``evaluate``: ``core.matrix.evaluate`` over the same blocks with a consumer that does nothing —
  the whole solver path: G, ray set-up in numpy, the queries (its rays are the same set), each
  block one unit of ``RayTracer.map_ordered`` on the T ray threads and the calling thread.

--stages: before that, each stage of evaluate's blocks (G, the exact factor and the G of the
samples its D_e sums over, the skip mask, the ray set-up, Embree, the zeroing of occluded
elements) timed in one thread, in thread CPU time, the fastest of --repeats passes: where the
time around Embree goes. Both probes share one Embree scene (the same BVH). ``ratio`` is the probe's rays/s over
embreex's at the same T (1 = no overhead); ``cpu ratio`` the same in process CPU time, which
other load on a shared machine disturbs less than wall time. Each figure (wall and CPU apart) is the least of
--repeats runs. Prints a table and writes out/bench/rays.csv. --quick: 1 M rays, one repeat (< 30 s).
"""
from __future__ import annotations

import argparse
import os
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from common import OUT, write_csv

# isort: split

from core import matrix  # noqa: E402
from core.gather import gather  # noqa: E402
from core.lights import build_light_set  # noqa: E402
from core.render import clean_geometry, ray_offset  # noqa: E402
from core.visibility import RayTracer  # noqa: E402

import hall  # noqa: E402  (examples/scenes, put on sys.path by common)
import trees  # noqa: E402

BLOCK_GATHER, BLOCK_LIGHTS = 512, 1024  # 2^19 elements = matrix.BLOCK_ELEMENTS


def scene_and_lights(name, width, height):
    """(Scene, LightSet) with the light counts the benchmarks use."""
    rng = np.random.default_rng(0)
    if name == "trees":
        s = trees.build(width, height)
        return s, build_light_set(s, trees.SETTINGS["light_budget"], rng, trees.SETTINGS["environment_lights"])
    if name == "hall":
        s = hall.build(20000, width, height)
        return s, build_light_set(s, 64, rng)
    raise SystemExit(f"unknown scene {name!r} (trees, hall)")


def shadow_rays(scene, lights, n_rays, seed=0):
    """Gather points of the scene's camera rays and shadow rays toward random lights, built as
    ``core.matrix`` builds them. Returns (gather points, tasks for matrix.evaluate,
    origins (n, 3), directions (n, 3), tfar (n,) float32, block sizes, δ)."""
    rng = np.random.default_rng(seed)
    keep = clean_geometry(scene, [])
    cam_sel = keep[scene.camera_visible[keep]]
    cam = RayTracer(scene.vertices, scene.triangles[cam_sel], threads=0)
    try:
        gp, _ = gather(scene, cam, 1, rng, camera_triangles=cam_sel)
    finally:
        cam.close()
    delta = ray_offset(scene)
    tasks, parts, sizes, total = [], [], [], 0
    while total < n_rays:
        a = int(rng.integers(0, max(1, len(gp) - BLOCK_GATHER)))
        gi = np.arange(a, min(a + BLOCK_GATHER, len(gp)))
        ls = lights.subset(np.sort(rng.choice(len(lights), min(BLOCK_LIGHTS, len(lights)), replace=False)))
        pos, off = gp.position[gi], gp.offset_normal[gi]
        g, seg = matrix.geometry_term(pos, gp.normal[gi], ls)
        idx = np.flatnonzero(g.reshape(-1) > 0)
        rows = idx // g.shape[1]
        offset = off[rows] * np.float32(delta)
        dirs, d = seg.rays(idx, offset)
        tfar = np.maximum(d - np.float32(2 * delta), np.float32(0))
        parts.append((pos[rows] + offset, dirs, tfar))
        tasks.append((gi, ls))
        sizes.append(len(idx))
        total += len(idx)
    o, d, t = (np.ascontiguousarray(np.concatenate([p[k] for p in parts]), np.float32) for k in range(3))
    return gp, tasks, o, d, t, sizes, delta


def run_embreex(escene, o, d, t, pool=None):
    """One EmbreeScene.run per thread of ``pool`` (None: this thread) on contiguous equal shares of
    the rays: (n,) bool, True = occluded."""
    if pool is None:
        return escene.run(o, d, dists=t, query="OCCLUDED") != -1
    cuts = np.linspace(0, len(o), pool._max_workers + 1).astype(np.int64)
    spans = list(zip(cuts[:-1], cuts[1:]))  # row slices of C-contiguous arrays: views, no copies
    res = pool.map(lambda ab: escene.run(o[ab[0]:ab[1]], d[ab[0]:ab[1]], dists=t[ab[0]:ab[1]], query="OCCLUDED"),
                   spans)
    return np.concatenate(list(res)) != -1


def run_tracer(tracer, o, d, t, sizes):
    """The blocks through RayTracer.submit_occluded, PIPELINE_DEPTH in flight."""
    out, pending, a = [], [], 0
    for n in sizes:
        pending.append(tracer.submit_occluded(o[a:a + n], d[a:a + n], t[a:a + n]))
        a += n
        if len(pending) > matrix.PIPELINE_DEPTH:
            out.append(pending.pop(0).result())
    out += [p.result() for p in pending]
    return np.concatenate(out)


def run_evaluate(gp, tasks, tracer, delta):
    """matrix.evaluate over the blocks with a consumer that only counts: rays cast."""
    count = [0]

    def consume(t, gi, ls, gv, seg):
        count[0] += 1

    matrix.evaluate(gp, tasks, tracer, delta, consume)
    return count[0]


def stage_profile(gp, tasks, tracer, delta, repeats):
    """Thread CPU seconds of each stage of ``matrix.evaluate``'s block, run serially in this thread
    on the probe's blocks, the fastest of ``repeats`` passes per stage: G (``geometry_term``
    without its exact factor), the exact factor (``_scale_exact``: c_e = U_e/D_e, of which the G of
    every sample its D_e sums over), the skip mask (G > 0), the ray set-up (``shadow_rays``), Embree
    (``occluded_here``) and the zeroing of occluded elements. Returns {stage: seconds}."""
    clock = time.thread_time
    inner = dict(exact=0.0, sample_g=0.0)
    depth = [0]
    geometry_term, scale_exact = matrix.geometry_term, matrix._scale_exact

    def timed_g(*args, **kw):
        depth[0] += 1
        t0 = clock()
        try:
            return geometry_term(*args, **kw)
        finally:
            depth[0] -= 1
            if depth[0]:
                inner["sample_g"] += clock() - t0

    def timed_exact(*args, **kw):
        t0 = clock()
        try:
            return scale_exact(*args, **kw)
        finally:
            inner["exact"] += clock() - t0

    best = {}
    matrix.geometry_term, matrix._scale_exact = timed_g, timed_exact
    try:
        for _ in range(repeats):
            spent = dict.fromkeys(("G", "exact factor", "of which sample G", "skip mask", "ray set-up", "Embree",
                                   "zeroing"), 0.0)
            inner.update(exact=0.0, sample_g=0.0)
            for gi, ls in tasks:
                pos, off = gp.position[gi], gp.offset_normal[gi]
                t0 = clock()
                g, seg = matrix.geometry_term(pos, gp.normal[gi], ls)
                t1 = clock()
                positive = g.reshape(-1) > 0
                idx = np.flatnonzero(positive) if np.count_nonzero(positive) < g.size else None
                t2 = clock()
                o, d, t = matrix.shadow_rays(pos, off, seg, idx, delta)
                t3 = clock()
                blocked = tracer.occluded_here(o, d, t)
                t4 = clock()
                if idx is None:
                    np.multiply(g, ~blocked.reshape(g.shape), out=g)
                else:
                    g.reshape(-1)[idx[blocked]] = 0.0
                t5 = clock()
                for k, v in zip(("G", "skip mask", "ray set-up", "Embree", "zeroing"),
                                (t1 - t0, t2 - t1, t3 - t2, t4 - t3, t5 - t4)):
                    spent[k] += v
            spent["G"] -= inner["exact"]
            spent["exact factor"], spent["of which sample G"] = inner["exact"], inner["sample_g"]
            for k, v in spent.items():
                best[k] = min(best.get(k, np.inf), v)
    finally:
        matrix.geometry_term, matrix._scale_exact = geometry_term, scale_exact
    return best


def best_of(repeats, fn):
    """(wall seconds, process CPU seconds, result) of ``repeats`` calls: the least wall time and,
    apart from it, the least CPU time (on a loaded machine the two minima fall on different calls)."""
    wall_best, cpu_best, res = np.inf, np.inf, None
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        res = fn()
        wall_best = min(wall_best, time.perf_counter() - t0)
        cpu_best = min(cpu_best, time.process_time() - c0)
    return wall_best, cpu_best, res


def probe(name, width, height, n_rays, thread_counts, repeats, stages=False, stage_rows=None):
    scene, lights = scene_and_lights(name, width, height)
    t0 = time.perf_counter()
    gp, tasks, o, d, t, sizes, delta = shadow_rays(scene, lights, n_rays)
    n = len(o)
    keep = clean_geometry(scene, [])
    shadow_tris = scene.triangles[keep[scene.casts_shadow[keep]]]
    print(f"{name}: {len(shadow_tris)} triangles, {len(lights)} lights, {len(gp)} gather points, "
          f"{n / 1e6:.2f} M shadow rays in {len(sizes)} blocks (built in {time.perf_counter() - t0:.1f} s)")
    rows = []
    if stages:
        tracer = RayTracer(scene.vertices, shadow_tris, threads=1)
        try:
            run_embreex(tracer.scene, o[:1024], d[:1024], t[:1024])
            best = stage_profile(gp, tasks, tracer, delta, repeats)
        finally:
            tracer.close()
        elements = sum(len(gi) * len(ls) for gi, ls in tasks)
        numpy_s = sum(v for k, v in best.items() if k not in ("Embree", "of which sample G"))
        print(f"{name}: stages of evaluate's blocks in one thread (thread CPU, fastest of {repeats}), "
              f"{elements / 1e6:.2f} M elements, {n / 1e6:.2f} M rays:")
        for k, v in best.items():
            per = "" if k == "of which sample G" else f"{v / elements * 1e9:.1f} ns/element" \
                if k in ("G", "exact factor", "skip mask") else f"{v / n * 1e9:.1f} ns/ray"
            print(f"  {k:<18}{v:8.3f} s  {per}")
        print(f"  Embree / (Embree + numpy) = {best['Embree'] / (best['Embree'] + numpy_s):.3f}")
        stage_rows.append(dict(scene=name, elements=elements, rays=n,
                               **{k.replace(" ", "_"): round(v, 4) for k, v in best.items()}))
    for threads in thread_counts:
        tracer = RayTracer(scene.vertices, shadow_tris, threads=threads)
        pool = ThreadPoolExecutor(threads) if threads > 1 else None
        try:
            run_embreex(tracer.scene, o[:1024], d[:1024], t[:1024])  # warm up (Embree may commit lazily)
            sec_e, cpu_e, occ_e = best_of(repeats, lambda: run_embreex(tracer.scene, o, d, t, pool))
            sec_r, cpu_r, occ_r = best_of(repeats, lambda: run_tracer(tracer, o, d, t, sizes))
            sec_v, cpu_v, _ = best_of(repeats, lambda: run_evaluate(gp, tasks, tracer, delta))
        finally:
            tracer.close()
            if pool is not None:
                pool.shutdown()
        if not np.array_equal(occ_e, occ_r):
            raise SystemExit(f"{name}: RayTracer and embreex disagree on {int(np.sum(occ_e != occ_r))} rays")
        for method, sec, cpu in (("embreex", sec_e, cpu_e), ("RayTracer", sec_r, cpu_r),
                                 ("evaluate", sec_v, cpu_v)):
            rows.append(dict(scene=name, triangles=len(shadow_tris), rays=n, threads=threads, method=method,
                             seconds=round(sec, 4), mrays_per_s=round(n / sec / 1e6, 3), ratio=round(sec_e / sec, 3),
                             cpu_seconds=round(cpu, 4), mrays_per_cpu_s=round(n / cpu / 1e6, 3),
                             cpu_ratio=round(cpu_e / cpu, 3), occluded=round(float(occ_e.mean()), 3)))
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rays", type=int, default=4_000_000)
    ap.add_argument("--threads", default="1,2", help="comma-separated thread counts")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--scenes", default="trees,hall")
    ap.add_argument("--width", type=int, default=160)
    ap.add_argument("--height", type=int, default=120)
    ap.add_argument("--quick", action="store_true", help="1 M rays, one repeat")
    ap.add_argument("--stages", action="store_true",
                    help="also time each stage of the blocks in one thread (out/bench/rays_stages.csv)")
    a = ap.parse_args(argv)
    if a.quick:
        a.rays, a.repeats = 1_000_000, 1
    thread_counts = [int(x) for x in a.threads.split(",")]
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    rows, stage_rows = [], []
    for name in a.scenes.split(","):
        rows += probe(name, a.width, a.height, a.rays, thread_counts, a.repeats, a.stages, stage_rows)
    path = os.path.join(OUT, "rays.csv")
    write_csv(path, rows)
    if stage_rows:
        write_csv(os.path.join(OUT, "rays_stages.csv"), stage_rows)
    print(f"\n{'scene':<7}{'triangles':>10}{'M rays':>8}{'threads':>8}  {'method':<10}{'time s':>8}"
          f"{'M rays/s':>10}{'ratio':>7}{'cpu s':>8}{'M rays/cpu s':>14}{'cpu ratio':>10}")
    for r in rows:
        print(f"{r['scene']:<7}{r['triangles']:>10}{r['rays'] / 1e6:>8.2f}{r['threads']:>8}  {r['method']:<10}"
              f"{r['seconds']:>8.3f}{r['mrays_per_s']:>10.2f}{r['ratio']:>7.2f}{r['cpu_seconds']:>8.3f}"
              f"{r['mrays_per_cpu_s']:>14.2f}{r['cpu_ratio']:>10.2f}")
    print("\nratio = embreex wall time / method wall time at the same thread count (1 = no overhead);"
          f" cpu ratio the same in process CPU time (insensitive to other load); wrote {path}")


if __name__ == "__main__":
    main()
