"""Error against wall time, RowCol against brute force and Cycles, on the example scenes.

    .venv/bin/python examples/bench/error_vs_time.py [--scenes cornell,hall,temple,trees,hdri] [--quick]
        [--threads 2]

Every scene is a ``.blend`` file built from nothing by a script (``examples/scenes/``; cached in
.cache/bench/blend/, rebuilt when its script changes) and every image is an F12-style render of
that file through ``bpy.ops.render.render`` — RowCol through the add-on's engine, Cycles as
shipped in bpy — so each wall time includes the engine's scene export or sync. For each scene:

1. the reference: RowCol brute force (every light, every pixel), cached in .cache/bench/ by a
   digest of the exported scene and the settings;
2. converged Cycles: two renders with different seeds at a high sample count (cached likewise);
   their mean is the ground truth, half their difference its noise σ;
3. a sweep of RowCol solvers (MRCS rows × columns, visibility clustering);
4. Cycles CPU at a sweep of sample counts, with the bounces RowCol computes (direct light only,
   or one diffuse bounce), no denoising, adaptive sampling, light threshold or clamping, the same
   thread count, the same pixel filter (0.01 px: the pixel centre, in both renderers).

Each point: wall time, relative L2 error ‖I − I_ref‖/‖I_ref‖ (linear RGB) against the brute-force
reference and against converged Cycles. Writes out/bench/evt_<scene>.csv and .png (error
against time, log–log, one curve per method) and out/bench/evt_summary.md: the brute-force time,
the MRCS / visibility-clustering time to reach 2 % and 1 % error, and RowCol's error against
Cycles' at equal wall time (of every scene's last run: ``--scenes hall`` re-renders the hall and
keeps the others' results). ``--quick`` renders small versions of the scenes with short sweeps
(a few minutes in all). ``--budgets 64,0`` also renders brute force and the headline MRCS at each
of those light budgets (0 = automatic), to compare them against converged Cycles. Every RowCol and
Cycles point logs its CPU time (the process's, all threads) and the load average beside the wall
time, since wall time moves with other processes' load.
"""
from __future__ import annotations

import argparse
import csv
import dataclasses
import hashlib
import os
import sys
import time

import numpy as np

from common import CACHE, OUT, ROOT, error_at_time, plot_error_vs_time, rel_l2, scene_digest, write_csv

# isort: split

import bpy  # noqa: E402  (after common, which puts examples/scenes on sys.path)

import blend  # noqa: E402
import build_blends  # noqa: E402


# -- the scenes --------------------------------------------------------------------------------
@dataclasses.dataclass
class Spec:
    """One benchmark scene (its .blend is ``examples/scenes/build_blends.py``'s of the same name).

    rowcol: scene.rowcol settings of every render (light set, bounces); bounces: diffuse bounces
    for Cycles; sweep: [(label, solver, {setting: value})]; cycles_spp: the first Cycles sample
    counts (then doubling, see run_scene); converged_spp: the converged Cycles render (×2 seeds)."""
    title: str
    rowcol: dict
    bounces: int
    sweep: list
    cycles_spp: tuple
    converged_spp: int


HEADLINE = "MRCS 300×900"  # the default setting, the summary's equal-time comparison
METHODS = {"MRCS": "MRCS", "VISIBILITY_CLUSTERING": "visibility clustering", "AUTO": "AUTO"}
# Part of the cache key of RowCol's cached references: bump it when brute force's image changes for
# the same scene and settings (2: the ray offset of 2026-12-15, 32 float32 steps instead of 1e-5·D).
REFERENCE_VERSION = 2


def _mrcs(r, c):
    return (f"MRCS {r}×{c}", "MRCS", dict(rows=r, columns=c))


def _vc(r, k):
    return (f"VC {r} rows, {k} clusters", "VISIBILITY_CLUSTERING", dict(rows=r, visibility_clusters=k))


def scenes(quick: bool) -> dict:
    """The benchmark scenes (smaller versions and shorter sweeps with ``quick``)."""
    q = quick
    temple = build_blends.scene_module("temple.py").SETTINGS  # sky lights, one bounce, light paths
    temple_settings = dict(temple, **(dict(environment_lights=4000, vpl_count=12000) if q else {}))
    trees_settings = build_blends.scene_module("trees.py").SETTINGS  # 4096 sky lights, sun samples
    hdri_settings = build_blends.scene_module("hdri.py").SETTINGS  # the default 1024 directions
    return {
        "cornell": Spec(
            "Cornell box, 250×250, mesh light + one bounce (VPLs)" if not q else "Cornell box 60×60 (quick)",
            dict(indirect_bounces=1, vpl_count=3000 if q else 10000), 1,
            [_mrcs(100, 300), _mrcs(300, 900)] if q else [_mrcs(100, 300), _mrcs(300, 900), _mrcs(600, 1800),
                                                          _vc(300, 900)],
            (4, 16) if q else (4, 16, 64, 256), 256 if q else 1024),
        "hall": Spec(
            "hall, 20 000 point lights, 320×240, direct light" if not q else "hall, 5000 lights, 80×60 (quick)",
            {}, 0,
            [_mrcs(100, 300), _mrcs(300, 900)] if q else [_mrcs(100, 300), _mrcs(300, 900), _mrcs(600, 1800),
                                                          _vc(300, 900), _vc(300, 1800)],
            (1, 8) if q else (1, 4, 16, 64), 128 if q else 512),
        "temple": Spec(
            "temple, sun + sky + one bounce (≈100 k lights), 320×240" if not q else "temple 80×60 (quick)",
            temple_settings, 1,
            [_mrcs(100, 300), _mrcs(300, 900)] if q else [_mrcs(100, 300), _mrcs(300, 900), _mrcs(600, 1200),
                                                          _vc(300, 900)],
            (4, 16) if q else (4, 16, 64, 256), 256 if q else 1024),
        "trees": Spec(
            "trees, ≥ 200 k triangles under sun and sky, 320×240, direct light" if not q
            else "trees 80×60 (quick)",
            trees_settings, 0,
            [_mrcs(100, 300), _mrcs(300, 900)] if q else [_mrcs(100, 300), _mrcs(300, 900), _mrcs(600, 1800),
                                                          _vc(300, 900)],
            (4, 16) if q else (4, 16, 64, 256), 256 if q else 1024),
        "hdri": Spec(
            "HDRI (bpy's courtyard.exr) over four objects, 320×240, direct light" if not q
            else "HDRI 80×60 (quick)",
            hdri_settings, 0,
            [_mrcs(100, 300), _mrcs(300, 900)] if q else [_mrcs(100, 300), _mrcs(300, 900), _vc(300, 900)],
            (4, 16) if q else (4, 16, 64, 256), 256 if q else 1024),
        "street": Spec(  # not in the default --scenes: the local-light case, for auto_cycles.py and --scenes
            "street at night, 60 000 local point lights, 320×240, direct light" if not q
            else "street, 20 000 lights, 96×72 (quick)",
            {}, 0,
            [_mrcs(100, 300), _mrcs(300, 900)],
            (1, 8) if q else (1, 4, 16, 64), 128 if q else 512),
    }


# -- files and caches ------------------------------------------------------------------------------
def _sources_digest(name) -> str:
    h = hashlib.sha1()
    for path in build_blends.sources(name):
        with open(path, "rb") as f:
            h.update(f.read())
    return h.hexdigest()[:10]


def blend_file(name, quick) -> str:
    """The scene's .blend (build_blends.write), built when missing or when its scripts changed."""
    path = os.path.join(CACHE, "blend", f"{name}{'_quick' if quick else ''}_{_sources_digest(name)}.blend")
    if not os.path.exists(path):
        t = time.perf_counter()
        build_blends.write(name, path + ".tmp.blend", quick)
        os.replace(path + ".tmp.blend", path)
        print(f"  built {os.path.relpath(path, ROOT)} in {time.perf_counter() - t:.0f} s", flush=True)
    return path


def _rowcol():
    """The add-on, registered (the repository imported as package ``rowcol``)."""
    import cornell_box
    return cornell_box.register_rowcol()


def open_scene(path):
    bpy.ops.wm.open_mainfile(filepath=path)
    _rowcol()
    return bpy.context.scene


def _loadavg() -> float:
    try:
        return os.getloadavg()[0]
    except OSError:
        return float("nan")


CPU = {"last": 0.0}  # CPU seconds of the process (all its threads) during the last render


def _timed_still(scene):
    cpu = time.process_time()
    img, sec = blend.render_still(scene)
    CPU["last"] = time.process_time() - cpu
    return img, sec


def render_rowcol(scene, solver, settings: dict, threads: int):
    """(image, seconds, stats line) of an F12 render with RowCol (its CPU time in CPU["last"])."""
    from rowcol.addon import engine
    scene.render.engine = 'ROWCOL'
    props = scene.rowcol
    for k, v in {"solver": solver, "threads": threads, "seed": 0, "pixel_samples": 1, "adaptive_samples": False,
                 **settings}.items():
        setattr(props, k, v)
    img, sec = _timed_still(scene)
    return img, sec, engine.last_stats(scene.name)


def render_cycles(scene, spp, seed, bounces, threads):
    blend.configure_cycles(scene, spp, seed, bounces, threads)
    return _timed_still(scene)


def cached(path, make):
    """np.load(path) or make() → dict of arrays/scalars, saved to path."""
    if os.path.exists(path):
        z = np.load(path, allow_pickle=False)
        return {k: z[k] for k in z.files}
    d = make()
    os.makedirs(os.path.dirname(path), exist_ok=True)
    np.savez(path + ".tmp.npz", **d)
    os.replace(path + ".tmp.npz", path)
    return d


def time_to(points, target):
    """First time a curve [(seconds, error)] reaches ``target`` error, log–log interpolated
    between the sweep's points (None when it never does)."""
    pts = sorted(points)
    for (t0, e0), (t1, e1) in zip([(None, None)] + pts[:-1], pts):
        if e1 <= target:
            if t0 is None or e0 <= target:
                return t1
            f = (np.log(e0) - np.log(target)) / (np.log(e0) - np.log(e1))
            return float(np.exp(np.log(t0) + f * (np.log(t1) - np.log(t0))))
    return None


# -- one scene --------------------------------------------------------------------------------------
def run_scene(name, spec, quick, threads, log, budgets=(), pixel_samples=1, ps_sweep=(), ps_auto=None, ps_split=None,
              ps_adaptive=(), adaptive_solvers=("BRUTE_FORCE", "AUTO")):
    log(f"\n== {name}: {spec.title}")
    path = blend_file(name, quick)
    scene = open_scene(path)
    from rowcol.addon import export
    exported = export.export_scene(bpy.context.evaluated_depsgraph_get())
    digest = scene_digest(exported.scene)
    n_tris = len(exported.scene.triangles)
    setting_key = hashlib.sha1(repr(sorted(spec.rowcol.items())).encode()).hexdigest()[:8]
    tag = f"{name}{'_quick' if quick else ''}_{digest}"
    w, h = exported.scene.resolution
    log(f"  {w}×{h}, {n_tris} triangles, {exported.counts.get('point_lights', 0)} point lights, "
        f"{exported.counts.get('sun_lights', 0)} suns, {threads} threads; load average {_loadavg():.1f}")

    # 1. brute-force reference
    def make_ref():
        log("  brute force (cached afterwards) ...")
        img, sec, stats = render_rowcol(scene, "BRUTE_FORCE", spec.rowcol, threads)
        return dict(image=img, seconds=sec, stats=np.array(stats), load=_loadavg(), cpu=CPU["last"])
    ref = cached(os.path.join(CACHE, f"evt_{tag}_bf_{setting_key}_t{threads}_v{REFERENCE_VERSION}.npz"), make_ref)
    ref_img, ref_sec = ref["image"], float(ref["seconds"])
    log(f"  brute force: {ref_sec:.1f} s ({ref['stats']}; load {float(ref['load']):.1f} when measured)")

    # 2. converged Cycles, two seeds
    conv = []
    for seed in (101, 102):
        def make_conv(seed=seed):
            log(f"  Cycles {spec.converged_spp} spp seed {seed} (converged reference, cached afterwards) ...")
            img, sec = render_cycles(scene, spec.converged_spp, seed, spec.bounces, threads)
            return dict(image=img, seconds=sec)
        conv.append(cached(os.path.join(CACHE, f"evt_{tag}_cycles_{spec.converged_spp}spp_s{seed}_b{spec.bounces}"
                                               f"_{bpy.app.version_string}.npz"), make_conv))
    cyc = 0.5 * (conv[0]["image"].astype(np.float64) + conv[1]["image"])
    sigma = float(np.linalg.norm(conv[0]["image"] - conv[1]["image"]) / (2 * np.linalg.norm(cyc)))
    bf_vs_cyc = rel_l2(ref_img, cyc)
    log(f"  converged Cycles: {spec.converged_spp} spp × 2 in {float(conv[0]['seconds']):.0f} s + "
        f"{float(conv[1]['seconds']):.0f} s, noise of their mean σ = {sigma:.4f}; brute force vs it "
        f"{bf_vs_cyc:.4f} (mean ratio {ref_img.mean() / cyc.mean():.4f})")

    rows = [dict(scene=name, method="brute force", setting="", seconds=round(ref_sec, 2), rel_l2_vs_brute=0.0,
                 rel_l2_vs_cycles=round(bf_vs_cyc, 5), cycles_sigma=round(sigma, 5), stats=str(ref["stats"]),
                 cpu_seconds=round(float(ref["cpu"]), 2) if "cpu" in ref else "", load=round(float(ref["load"]), 1))]
    rows.append(dict(scene=name, method="Cycles converged", setting=f"{spec.converged_spp} spp × 2",
                     seconds=round(float(conv[0]["seconds"]) + float(conv[1]["seconds"]), 2),
                     rel_l2_vs_brute=round(rel_l2(cyc, ref_img), 5), rel_l2_vs_cycles=round(sigma, 5),
                     cycles_sigma=round(sigma, 5), stats="error vs Cycles = its own noise σ", cpu_seconds="",
                     load=""))
    from core.png import write_png
    os.makedirs(OUT, exist_ok=True)
    prefix = os.path.join(OUT, f"evt_{name}{'_quick' if quick else ''}")
    write_png(prefix + "_brute.png", ref_img)
    write_png(prefix + "_cycles.png", cyc)

    # 3. RowCol sweep
    for label, solver, settings in spec.sweep:
        img, sec, stats = render_rowcol(scene, solver, {**spec.rowcol, **settings}, threads)
        e_bf, e_cy = rel_l2(img, ref_img), rel_l2(img, cyc)
        bad = int(np.count_nonzero(~np.isfinite(img)))
        rows.append(dict(scene=name, method=METHODS[solver],
                         setting=label, seconds=round(sec, 2), rel_l2_vs_brute=round(e_bf, 5),
                         rel_l2_vs_cycles=round(e_cy, 5), cycles_sigma=round(sigma, 5), stats=stats,
                         cpu_seconds=round(CPU["last"], 2), load=round(_loadavg(), 1)))
        log(f"  {label:<28} {sec:7.1f} s ({CPU['last']:.1f} s CPU, load {_loadavg():.1f})  vs brute force {e_bf:.4f}"
            f"  vs Cycles {e_cy:.4f}"
            f"{f'  {bad} non-finite pixels!' if bad else ''}")
        write_png(prefix + "_" + label.split()[0].lower() + "_" + "x".join(
            str(v) for v in settings.values()) + ".png", img)

    # 3b. the light budget (issue 11): brute force and the headline MRCS at each light_budget asked
    #     for (0 = automatic), against converged Cycles (brute force: the light set's own error)
    for budget in budgets:
        for method, solver, settings in (("brute force", "BRUTE_FORCE", {}), (HEADLINE, "MRCS", dict(rows=300,
                                                                                                   columns=900))):
            img, sec, stats = render_rowcol(scene, solver, {**spec.rowcol, **settings, "light_budget": budget},
                                            threads)
            e_bf, e_cy = rel_l2(img, ref_img), rel_l2(img, cyc)
            rows.append(dict(scene=name, method=f"{method} K={budget or 'auto'}",
                             setting=f"{method}, light_budget={budget}",
                             seconds=round(sec, 2), rel_l2_vs_brute=round(e_bf, 5), rel_l2_vs_cycles=round(e_cy, 5),
                             cycles_sigma=round(sigma, 5), stats=stats, cpu_seconds=round(CPU["last"], 2),
                             load=round(_loadavg(), 1)))
            log(f"  {method + ' K=' + str(budget or 'auto'):<28} {sec:7.1f} s ({CPU['last']:.1f} s CPU, load "
                f"{_loadavg():.1f})  vs brute force {e_bf:.4f}  vs Cycles {e_cy:.4f}  [{stats}]")

    # 3c. brute force with N gather points per pixel through the same 0.01 px filter. Cycles'
    #     converged pixel is the integral over that footprint (±0.01 px); one gather point, the
    #     pixel centre, is not, and where sub-pixel geometry crosses the footprint (the trees'
    #     leaves and twigs against the sky: 2 % of the quick image's pixels) the two differ by
    #     whole pixels of contrast. Each pass also draws its own light set (sun and sky samples).
    if pixel_samples > 1:
        def make_ref_n():
            log(f"  brute force, {pixel_samples} pixel samples (cached afterwards) ...")
            img, sec, stats = render_rowcol(scene, "BRUTE_FORCE", {**spec.rowcol, "pixel_samples": pixel_samples},
                                            threads)
            return dict(image=img, seconds=sec, stats=np.array(stats), load=_loadavg(), cpu=CPU["last"])
        refn = cached(os.path.join(CACHE, f"evt_{tag}_bf_{setting_key}_n{pixel_samples}_t{threads}"
                                          f"_v{REFERENCE_VERSION}.npz"), make_ref_n)
        e_bf, e_cy = rel_l2(refn["image"], ref_img), rel_l2(refn["image"], cyc)
        rows.append(dict(scene=name, method=f"brute force N={pixel_samples}",
                         setting=f"brute force, {pixel_samples} pixel samples",
                         seconds=round(float(refn["seconds"]), 2),
                         rel_l2_vs_brute=round(e_bf, 5), rel_l2_vs_cycles=round(e_cy, 5), cycles_sigma=round(sigma, 5),
                         stats=str(refn["stats"]), cpu_seconds=round(float(refn["cpu"]), 2),
                         load=round(float(refn["load"]), 1)))
        log(f"  brute force, {pixel_samples} pixel samples: {float(refn['seconds']):.1f} s ({float(refn['cpu']):.1f} s "
            f"CPU, load {float(refn['load']):.1f} when measured)  vs brute force {e_bf:.4f}  vs Cycles {e_cy:.4f} "
            f"(mean ratio {refn['image'].mean() / cyc.mean():.4f})")
        write_png(prefix + f"_brute_n{pixel_samples}.png", refn["image"])

    # 3d. equal pixel samples (issue 11): brute force and AUTO (the default solver) at each pixel-sample
    #     count N of ``ps_sweep``, through the same 0.01 px filter whose footprint converged Cycles
    #     integrates (anti-aliasing both renderers must pay). Each pass draws its own light set and,
    #     with indirect light, its own vpl_count light paths; there brute force is also rendered with
    #     vpl_count/N paths per pass (the same paths in all, spread over the passes) to decide which
    #     of the two the passes should draw, by error against CPU time.
    ps_rows = ps_sweep_rows(name, spec, scene, tag, setting_key, threads, ref, ref_img, cyc, sigma, prefix, log,
                            ps_sweep, ps_auto, ps_split, ps_adaptive, adaptive_solvers)
    rows += ps_rows

    # 4. Cycles sweep: the listed sample counts, then doubling until Cycles has taken longer than
    #    the slowest RowCol point (so every RowCol time has a Cycles error to compare with; brute
    #    force at other settings is a reference, not a point to compare)
    slowest = max(r["seconds"] for r in rows[2:] if not r["method"].startswith("brute force"))
    spp, listed = None, list(spec.cycles_spp)
    while True:
        spp = listed.pop(0) if listed else 2 * spp
        if spp > spec.converged_spp:
            break
        img, sec = render_cycles(scene, spp, 7, spec.bounces, threads)
        e_bf, e_cy = rel_l2(img, ref_img), rel_l2(img, cyc)
        rows.append(dict(scene=name, method="Cycles", setting=f"{spp} spp", seconds=round(sec, 2),
                         rel_l2_vs_brute=round(e_bf, 5), rel_l2_vs_cycles=round(e_cy, 5),
                         cycles_sigma=round(sigma, 5), stats="", cpu_seconds=round(CPU["last"], 2),
                         load=round(_loadavg(), 1)))
        log(f"  Cycles {spp:5d} spp{'':<16} {sec:7.1f} s ({CPU['last']:.1f} s CPU, load {_loadavg():.1f})"
            f"  vs brute force {e_bf:.4f}  vs Cycles {e_cy:.4f}")
        if not listed and sec > 1.2 * slowest:
            break
    write_png(prefix + f"_cycles_{spp}spp.png", img)

    if ps_rows:
        equal_cpu(name, spec, rows, sigma, bf_vs_cyc, prefix, log)
    summary = summarise(name, rows, ref_sec, sigma, bf_vs_cyc, log)
    write_csv(prefix + ".csv", rows)
    curves = {}
    for r in rows[2:]:
        curves.setdefault(f"{r['method']} vs converged Cycles", []).append((r["seconds"], r["rel_l2_vs_cycles"]))
        curves.setdefault(f"{r['method']} vs brute force", []).append((r["seconds"], r["rel_l2_vs_brute"]))
    plot_error_vs_time(prefix + ".png", spec.title, curves, ref_sec,
                       ylabel="relative L2 error", floor=sigma)
    return rows, summary


# the equal-pixel-sample sweep's renderers (and "… V/N" below); "… adaptive": adaptive_samples on
PS_METHODS = ("brute force", "AUTO", "brute force adaptive", "AUTO adaptive", "MRCS adaptive")
ADAPTIVE_METHODS = {"BRUTE_FORCE": "brute force adaptive", "AUTO": "AUTO adaptive", "MRCS": "MRCS adaptive"}


def ps_sweep_rows(name, spec, scene, tag, setting_key, threads, ref, ref_img, cyc, sigma, prefix, log, ps_sweep,
                  ps_auto=None, ps_split=None, ps_adaptive=(), adaptive_solvers=("BRUTE_FORCE", "AUTO")):
    """The rows of the equal-pixel-sample sweep (3d): for each N in ps_sweep, brute force (cached in
    .cache/bench/, as the one-sample reference is; N = 1 is that reference), AUTO where N is in
    ps_auto (None: every N), and on scenes with light paths brute force with vpl_count/N paths per
    pass where N > 1 is in ps_split (None: every N); then for each N of ps_adaptive each of
    adaptive_solvers (AUTO only where N is in ps_auto; MRCS at its defaults, 300 × 900) with
    adaptive_samples on (rendered afresh every run: the code under test).
    Method "<renderer> N=<N>"."""
    from core import png as core_png
    rows = []
    paths = int(spec.rowcol.get("vpl_count", 10000)) if spec.rowcol.get("indirect_bounces", 0) else 0
    # brute force at N > 1 with light paths changed when the passes got their own (2026-12-15)
    per_pass = "_vp1" if paths else ""
    plan = []
    for n in ps_sweep:
        renders = [("brute force", "BRUTE_FORCE", {})]
        if ps_auto is None or n in ps_auto:
            renders.append(("AUTO", "AUTO", {}))
        if paths and n > 1 and (ps_split is None or n in ps_split):
            renders.append(("brute force V/N", "BRUTE_FORCE", {"vpl_count": max(1, paths // n)}))
        plan.append((n, renders))
    for n in ps_adaptive:
        renders = [(ADAPTIVE_METHODS[solver], solver, {"adaptive_samples": True}) for solver in adaptive_solvers
                   if solver != "AUTO" or ps_auto is None or n in ps_auto]
        plan.append((n, renders))
    for n, renders in plan:
        for method, solver, extra in renders:
            settings = {**spec.rowcol, **extra, "pixel_samples": n}
            if method == "brute force" and n == 1:
                img, sec, stats, cpu, load = (ref_img, float(ref["seconds"]), str(ref["stats"]),
                                              float(ref.get("cpu", np.nan)), float(ref["load"]))
            elif method.startswith("brute force") and "adaptive" not in method:
                def make(settings=settings, method=method):
                    log(f"  {method}, {n} pixel samples (cached afterwards) ...")
                    img, sec, stats = render_rowcol(scene, "BRUTE_FORCE", settings, threads)
                    return dict(image=img, seconds=sec, stats=np.array(stats), load=_loadavg(), cpu=CPU["last"])
                key = f"n{n}" + (f"_p{settings['vpl_count']}" if extra else "") + per_pass
                c = cached(os.path.join(CACHE, f"evt_{tag}_bf_{setting_key}_{key}_t{threads}_v{REFERENCE_VERSION}.npz"),
                           make)
                img, sec, stats, cpu, load = (c["image"], float(c["seconds"]), str(c["stats"]), float(c["cpu"]),
                                              float(c["load"]))
            else:
                img, sec, stats = render_rowcol(scene, solver, settings, threads)
                cpu, load = CPU["last"], _loadavg()
            e_bf, e_cy = rel_l2(img, ref_img), rel_l2(img, cyc)
            rows.append(dict(scene=name, method=f"{method} N={n}", setting=f"{method}, {n} pixel samples"
                             + (f", {settings['vpl_count']} paths per pass" if paths else ""),
                             seconds=round(sec, 2), rel_l2_vs_brute=round(e_bf, 5), rel_l2_vs_cycles=round(e_cy, 5),
                             cycles_sigma=round(sigma, 5), stats=stats, cpu_seconds=round(cpu, 2), load=round(load, 1)))
            log(f"  {method + f' N={n}':<28} {sec:7.1f} s ({cpu:.1f} s CPU, load {load:.1f})  vs brute force "
                f"{e_bf:.4f}  vs Cycles {e_cy:.4f}  [{stats}]")
            tail = "_vn" if "vpl_count" in extra else "_adaptive" if extra else ""
            core_png.write_png(prefix + f"_ps{n}_{method.split()[0].lower()}{tail}.png", img)
    return rows


def without_sigma(e, sigma):
    """An error against converged Cycles with the reference's own noise σ taken out in quadrature,
    √(e² − σ²) (0 where e ≤ σ)."""
    return float(np.sqrt(max(e * e - sigma * sigma, 0.0)))


def cycles_at_cpu(points, cpu, sigma):
    """(error against converged Cycles, the same with σ taken out, extrapolated?) of Cycles at CPU
    time ``cpu`` [s], from its sweep ``points`` [(spp, CPU s, error)]: log–log between its points;
    beyond its last one (converged_spp caps the sweep: a render as converged as the reference
    cannot be measured against it) extrapolated from the last point, Cycles' own error falling as
    1/√spp with spp = (cpu − a)/b, the CPU time a + b·spp fitted over the points of ≥ 32 spp.
    None before its first point."""
    pts = sorted(points, key=lambda p: p[1])
    if not pts or cpu < pts[0][1]:
        return None
    if cpu <= pts[-1][1]:
        e = error_at_time([(t, e) for _, t, e in pts], cpu)
        return e, without_sigma(e, sigma), False
    fit = [p for p in pts if p[0] >= 32] or pts
    spp, t = np.array([p[0] for p in fit], np.float64), np.array([p[1] for p in fit], np.float64)
    b, a = np.polyfit(spp, t, 1) if len(fit) > 1 else (t[0] / spp[0], 0.0)
    s_last, _, e_last = pts[-1]
    s_at = max((cpu - a) / max(b, 1e-12), s_last)
    own = without_sigma(e_last, sigma) * np.sqrt(s_last / s_at)
    return float(np.hypot(own, sigma)), float(own), True


def equal_cpu(name, spec, rows, sigma, bf_vs_cyc, prefix, log):
    """The equal-pixel-sample sweep against Cycles at equal CPU time: each point's error against
    converged Cycles beside Cycles' own at the same CPU time (``cycles_at_cpu``; CPU time, all
    threads, since wall time moves with the machine's load), both also with the reference's σ
    taken out. Writes <prefix>_ps.md (a table) and <prefix>_ps.png (error against CPU time, one
    curve per renderer over N)."""
    cycles = [(int(r["setting"].split()[0]), float(r["cpu_seconds"]), float(r["rel_l2_vs_cycles"])) for r in rows
              if r["method"] == "Cycles" and r["cpu_seconds"] != ""]
    lines = [f"{spec.title}: converged Cycles σ = {sigma:.4f}; brute force (1 sample) vs it {bf_vs_cyc:.4f}", "",
             "| render | wall / CPU [s] | load | vs converged Cycles (σ out) | vs brute force (1 sample) "
             "| Cycles at equal CPU (σ out) | ratio Cycles / RowCol, σ out |",
             "| --- | --- | --- | --- | --- | --- | --- |"]
    curves = {}
    for r in rows:
        r.setdefault("cycles_at_equal_cpu", "")
        m = r["method"]
        if " N=" not in m or not (m.split(" N=")[0] in PS_METHODS or m.startswith("brute force V/N")):
            continue
        cpu, e = float(r["cpu_seconds"]), float(r["rel_l2_vs_cycles"])
        c = cycles_at_cpu(cycles, cpu, sigma) if np.isfinite(cpu) else None
        if c is None and cycles:
            c = (cycles[0][2], without_sigma(cycles[0][2], sigma), False)  # Cycles' first point is slower (≥)
            early = True
        else:
            early = False
        mark = "≥ " if early else ""
        cell = "–" if c is None else f"{mark}{c[0]:.4f} ({c[1]:.4f}{', extrapolated' if c[2] else ''})"
        ratio = "–" if c is None else f"{mark}{c[1] / max(without_sigma(e, sigma), 1e-9):.2f}×"
        r["cycles_at_equal_cpu"] = "" if c is None else round(c[0], 5)
        lines.append(f"| {r['setting']} | {float(r['seconds']):.1f} / {cpu:.1f} | {r['load']} | "
                     f"{e:.4f} ({without_sigma(e, sigma):.4f}) | {float(r['rel_l2_vs_brute']):.4f} | {cell} "
                     f"| {ratio} |")
        curves.setdefault(m.split(" N=")[0], []).append((cpu, e, m.split(" N=")[1]))
    for r in rows:
        if r["method"] == "Cycles":
            e = float(r["rel_l2_vs_cycles"])
            lines.append(f"| Cycles {r['setting']} | {float(r['seconds']):.1f} / {float(r['cpu_seconds']):.1f} | "
                         f"{r['load']} | {e:.4f} ({without_sigma(e, sigma):.4f}) | {float(r['rel_l2_vs_brute']):.4f} "
                         "| | |")
    curves["Cycles"] = [(t, e, "") for _, t, e in sorted(cycles)]
    with open(prefix + "_ps.md", "w") as f:
        f.write("\n".join(lines) + "\n")
    log("\n".join("  " + x for x in lines))
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(6.4, 4.4), dpi=110)
    for label, pts in curves.items():
        ax.plot([p[0] for p in pts], [max(p[1], 1e-5) for p in pts], "o-", label=label + " vs converged Cycles")
        for t, e, n in pts:
            if n:
                ax.annotate(f"N={n}", (t, e), textcoords="offset points", xytext=(4, 4), fontsize=7)
    far = max((p[0] for k, pts in curves.items() if k != "Cycles" for p in pts), default=0.0)
    if cycles and far > max(t for _, t, _ in cycles):
        ts = np.geomspace(max(t for _, t, _ in cycles), far, 16)
        ax.plot(ts, [cycles_at_cpu(cycles, t, sigma)[0] for t in ts], "--", color="grey",
                label="Cycles, extrapolated (1/√spp)")
    if sigma:
        ax.axhline(sigma, color="k", ls=":", lw=1, label=f"converged Cycles noise σ ({sigma:.3f})")
    ax.set_xscale("log")
    ax.set_yscale("log")
    from matplotlib.ticker import NullFormatter
    ax.xaxis.set_minor_formatter(NullFormatter())
    ax.set_xlabel("CPU time [s] (all threads)")
    ax.set_ylabel("relative L2 error vs converged Cycles")
    ax.set_title(spec.title + ": N pixel samples")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(prefix + "_ps.png")
    plt.close(fig)


def summarise(name, rows, ref_sec, sigma, bf_vs_cyc, log) -> dict:
    """Times to 2 % / 1 % and equal-time ratios against Cycles for one scene."""
    curve = {}
    for r in rows[2:]:
        curve.setdefault(r["method"], []).append((r["seconds"], r["rel_l2_vs_brute"], r["rel_l2_vs_cycles"]))
    out = dict(scene=name, brute_seconds=ref_sec, sigma=sigma, bf_vs_cycles=bf_vs_cyc)
    for m in ("MRCS", "visibility clustering"):
        pts = [(t, e) for t, e, _ in curve.get(m, [])]
        for target in (0.02, 0.01):
            out[f"{m} to {target:.0%}"] = time_to(pts, target) if pts else None
    cycles = curve.get("Cycles", [])
    cyc_pts = {"bf": [(t, e) for t, e, _ in cycles], "cy": [(t, e) for t, _, e in cycles]}
    t_first = min((t for t, _ in cyc_pts["bf"]), default=None)
    # Every RowCol point against Cycles at the same wall time, judged against brute force (Cycles'
    # error there is its noise: brute force is exact for the same light set) and against converged
    # Cycles (which also charges RowCol's light-set and clamp bias). A RowCol point faster than
    # Cycles' first image is compared with that image (Cycles shows nothing sooner): "≥".
    points = []
    for r in rows[2:]:
        if r["method"] == "Cycles" or r["method"].startswith("brute force") or t_first is None:
            continue  # (brute force at another light budget is a reference, not a contender)
        early = r["seconds"] < t_first
        tt = max(r["seconds"], t_first)
        c_bf, c_cy = error_at_time(cyc_pts["bf"], tt), error_at_time(cyc_pts["cy"], tt)
        r["cycles_at_equal_time_vs_brute"] = "" if c_bf is None else round(c_bf, 5)
        r["cycles_at_equal_time_vs_cycles"] = "" if c_cy is None else round(c_cy, 5)
        if c_bf is None:
            continue
        points.append(dict(label=r["setting"], seconds=r["seconds"], err_bf=r["rel_l2_vs_brute"], cycles_bf=c_bf,
                           ratio_bf=c_bf / max(r["rel_l2_vs_brute"], 1e-9), err_cy=r["rel_l2_vs_cycles"],
                           cycles_cy=c_cy, ratio_cy=c_cy / max(r["rel_l2_vs_cycles"], 1e-9), early=early))
    for r in rows:
        r.setdefault("cycles_at_equal_time_vs_brute", "")
        r.setdefault("cycles_at_equal_time_vs_cycles", "")
    # the headline: the default setting (MRCS 300 × 900); and the point with the largest advantage
    out["equal_time"] = next((p for p in points if p["label"] == HEADLINE), None)
    out["best"] = max(points, key=lambda p: p["ratio_cy"], default=None)
    log(f"  summary: brute force {ref_sec:.0f} s; " + "; ".join(
        f"{k} {'not reached' if v is None else f'{v:.1f} s ({ref_sec / v:.0f}× faster)'}"
        for k, v in out.items() if k.endswith("%")))
    for p in points:
        ge = "≥ " if p["early"] else ""
        log(f"  equal time, {p['label']} at {p['seconds']:.1f} s: vs brute force {p['err_bf']:.4f} against "
            f"Cycles' {p['cycles_bf']:.4f} ({ge}{p['ratio_bf']:.2f}× lower); vs converged Cycles "
            f"{p['err_cy']:.4f} against {p['cycles_cy']:.4f} ({ge}{p['ratio_cy']:.2f}×)"
            f"{' — RowCol is done before Cycles shows its first image' if p['early'] else ''}")
    if not points:
        log("  equal time: no Cycles point to compare with")
    return out


def summary_from_csv(path, name):
    """summarise() of a scene's last run, from its CSV (rows 0 and 1: brute force, converged Cycles)."""
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    for r in rows:
        for k in ("seconds", "rel_l2_vs_brute", "rel_l2_vs_cycles", "cycles_sigma"):
            r[k] = float(r[k])
    return summarise(name, rows, rows[0]["seconds"], rows[0]["cycles_sigma"], rows[0]["rel_l2_vs_cycles"],
                     lambda msg: None)


def write_summary(path, summaries, quick):
    def fmt(v, ref):
        return "not reached" if v is None else f"{v:.1f} s ({ref / v:.0f}×)"
    lines = ["| scene | brute force | MRCS to 2 % | MRCS to 1 % | VC to 2 % | VC to 1 % "
             f"| {HEADLINE} against Cycles at equal time: error vs brute force, RowCol / Cycles; vs converged Cycles "
             "| RowCol's best point against Cycles (largest ratio vs converged Cycles) "
             "| brute force vs converged Cycles (its noise σ) |",
             "|---|---|---|---|---|---|---|---|---|"]
    for s in summaries:
        cells = []
        for key in ("equal_time", "best"):
            b = s[key]
            ge = "≥ " if b and b["early"] else ""
            cells.append(f"{b['seconds']:.1f} s: {b['err_bf']:.3f} / {b['cycles_bf']:.3f} = "
                         f"**{ge}{b['ratio_bf']:.2g}×**; {b['err_cy']:.3f} / {b['cycles_cy']:.3f} = "
                         f"**{ge}{b['ratio_cy']:.2g}×**"
                         + ("" if key == "equal_time" else f" ({b['label']})") if b else "–")
        ref = s["brute_seconds"]
        lines.append(f"| {s['scene']} | {ref:.0f} s | {fmt(s['MRCS to 2%'], ref)} | {fmt(s['MRCS to 1%'], ref)} | "
                     f"{fmt(s['visibility clustering to 2%'], ref)} | {fmt(s['visibility clustering to 1%'], ref)} | "
                     f"{cells[0]} | {cells[1]} | {s['bf_vs_cycles']:.3f} ({s['sigma']:.3f}) |")
    with open(path, "w") as f:
        head = "Quick mode (small scenes): not the published numbers.\n\n" if quick else ""
        f.write(head + "\n".join(lines) + "\n")
    return lines


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenes", default="cornell,hall,temple,trees,hdri")
    ap.add_argument("--threads", type=int, default=2, help="threads for RowCol and Cycles alike")
    ap.add_argument("--quick", action="store_true", help="small scenes, short sweeps (a few minutes)")
    ap.add_argument("--budgets", type=lambda v: [int(x) for x in v.split(",") if x.strip()], default=[],
                    help="light_budget values (0 = automatic) at which to render brute force and the headline "
                         "MRCS as well, against converged Cycles (e.g. 64,0)")
    ap.add_argument("--pixel-samples", type=int, default=1,
                    help="also render brute force with this many gather points per pixel (the 0.01 px filter's "
                         "footprint, which converged Cycles integrates), against converged Cycles")
    ap.add_argument("--ps-sweep", type=lambda v: [int(x) for x in v.split(",") if x.strip()], default=[],
                    help="equal pixel samples (issue 11): brute force and AUTO at each of these pixel-sample "
                         "counts (e.g. 1,4,16), against converged Cycles and against Cycles at equal CPU time "
                         "(out/bench/evt_<scene>_ps.md and .png); the solver sweep is then only --sweep's")
    ap.add_argument("--ps-auto", type=lambda v: [int(x) for x in v.split(",") if x.strip()], default=None,
                    help="AUTO only at these of --ps-sweep's counts (default: all)")
    ap.add_argument("--ps-split", type=lambda v: [int(x) for x in v.split(",") if x.strip()], default=None,
                    help="brute force with vpl_count/N paths per pass only at these counts N (default: all > 1)")
    ap.add_argument("--ps-adaptive", type=lambda v: [int(x) for x in v.split(",") if x.strip()], default=[],
                    help="also brute force (and AUTO at --ps-auto's counts) with adaptive_samples on at these "
                         "pixel-sample counts (rendered every run, not cached)")
    ap.add_argument("--ps-adaptive-solvers", default="BRUTE_FORCE,AUTO",
                    help="the solvers of --ps-adaptive (of BRUTE_FORCE, AUTO, MRCS)")
    ap.add_argument("--converged-spp", type=int, default=0,
                    help="samples per seed of the converged Cycles references (default: the scene's)")
    ap.add_argument("--sweep", default="",
                    help="only these sweep points, by label (comma-separated, e.g. 'MRCS 300×900,AUTO')")
    ap.add_argument("--summary-only", action="store_true",
                    help="render nothing: rebuild the summary from the scenes' CSVs in out/bench/")
    a = ap.parse_args(argv)
    specs = scenes(a.quick)
    names = [s.strip() for s in a.scenes.split(",") if s.strip()]
    unknown = [n for n in names if n not in specs]
    if unknown:
        ap.error(f"unknown scene(s) {', '.join(unknown)}; choose from {', '.join(specs)}")
    os.makedirs(OUT, exist_ok=True)
    log_path = os.path.join(OUT, f"evt{'_quick' if a.quick else ''}.log")
    logf = open(log_path, "a")

    def log(msg):
        print(msg, flush=True)
        logf.write(msg + "\n")
        logf.flush()

    log(f"# {time.strftime('%Y-%m-%d %H:%M:%S')} error_vs_time {' '.join(sys.argv[1:])}; Blender "
        f"{bpy.app.version_string}, {os.cpu_count()} CPUs")
    t0 = time.perf_counter()
    for n in names if not a.summary_only else ():
        spec = specs[n]
        if a.converged_spp:
            spec = dataclasses.replace(spec, converged_spp=a.converged_spp)
        if a.ps_sweep and not a.sweep:
            spec = dataclasses.replace(spec, sweep=[])
        if a.sweep:
            want = [w.strip() for w in a.sweep.split(",") if w.strip()]
            sweep = [p for p in spec.sweep if p[0] in want]
            if "AUTO" in want:
                sweep.append(("AUTO", "AUTO", {}))  # the default solver at its default target
            spec = dataclasses.replace(spec, sweep=sweep)
        run_scene(n, spec, a.quick, a.threads, log, a.budgets, a.pixel_samples, a.ps_sweep, a.ps_auto, a.ps_split,
                  a.ps_adaptive, tuple(x.strip() for x in a.ps_adaptive_solvers.split(",") if x.strip()))
    # the summary and the combined CSV hold every scene's last run (this one's and earlier ones')
    summaries, all_rows = [], []
    for n in specs:
        path = os.path.join(OUT, f"evt_{n}{'_quick' if a.quick else ''}.csv")
        if os.path.exists(path):
            summaries.append(summary_from_csv(path, n))
            with open(path, newline="") as f:
                all_rows += list(csv.DictReader(f))
    if not summaries:
        log("no results yet")
        return
    write_csv(os.path.join(OUT, f"evt{'_quick' if a.quick else ''}_all.csv"), all_rows)
    lines = write_summary(os.path.join(OUT, f"evt{'_quick' if a.quick else ''}_summary.md"), summaries, a.quick)
    log("\n" + "\n".join(lines))
    log(f"\n{time.perf_counter() - t0:.0f} s in all; CSV, PNG and the summary in {os.path.relpath(OUT, ROOT)}/")


if __name__ == "__main__":
    main()
