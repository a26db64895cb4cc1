"""Local lights (issue 12): Lightcuts against MRCS, visibility clustering and LightSlice, error against time.

    .venv/bin/python examples/bench/local_lights.py [--scenes hall street] [--quick] [--seed 0] [--solvers ...]
        [--cycles]

Scenes: the hall (20,000 point lights between stone blocks, 320×240) and the street (60,000 small
lights under balconies, at windows and on festoons, 160×120: its brute force at 320×240 would take
over 10 minutes); on request (``--scenes hall_glossy``) the hall with glossy receivers at 120×90
(Lightcuts' bound of the GGX lobes, ``light_tree.glossy_bound``). For each solver a sweep of
settings (fewer on the street); each point: wall time, shadow rays, and two errors against the
cached brute-force reference (.cache/bench/):

- relative L2, ‖I − I_ref‖ / ‖I_ref‖ on linear RGB;
- hot spots: the 99.9th percentile over the lit pixels of the per-pixel relative error
  ‖I − I_ref‖ / (‖I_ref‖ + 0.01 · mean ‖I_ref‖) (RGB norms; the floor keeps the darkest pixels
  from dividing by nearly 0).

CPU time (the process's, all threads) is recorded beside wall time, for machines shared with other
work. Writes out/bench/local_<scene>.csv and local_<scene>.png (both errors against time, log–log) and
prints a table, the times to 2 % and 1 % relative L2 (interpolated) and the issue's aims: ≤ 2 % in
≤ 1/10 of brute force's time, ≤ 1 % in ≤ 1/5, no hot spot above 20 %. About 10 minutes from cold
caches on a quiet 2-core machine (the two brute-force references are most of it); --quick: 5000
lights at 160×120 and 20,000 at 96×72, two settings per solver, about 2 minutes.

--cycles (needs bpy; the hall at 320×240 only): the hall's .blend (``error_vs_time.blend_file``, with
the core scene's pixel filter, so that it exports the scene of the core runs and their cached brute
force is its reference) rendered as F12 does it, so every wall time includes the scene export
(RowCol) or sync (Cycles): Lightcuts' sweep and MRCS 300×900 through the add-on, and Cycles (the
bounces and threads of error_vs_time) at 1, 2, 4, … spp until it has taken more CPU time than the
slowest RowCol point; both errors of every point against the brute force,
and Cycles' relative L2 interpolated (log–log) at each RowCol point's wall time and at its CPU time
(all threads of the process: Cycles' too; on a shared machine wall time moves with others' load).
Writes out/bench/local_hall_cycles.csv. About 3 minutes with a cached reference.
"""
from __future__ import annotations

import argparse
import os
import time

import numpy as np

from common import OUT, RenderSettings, error_at_time, reference, rel_l2, timed_render, write_csv

# isort: split

import street  # noqa: E402

import blend  # noqa: E402
import hall  # noqa: E402

LIGHTCUTS = [dict(cut_size=1000, cut_error=0.04), dict(cut_size=1000, cut_error=0.02),
             dict(cut_size=1000, cut_error=0.01), dict(cut_size=2000, cut_error=0.005),
             dict(cut_size=4000, cut_error=0.0025)]
SWEEPS = {  # per scene: the street's brute force and its m × n shading terms cost more, so fewer points
    "hall": {"LIGHTCUTS": LIGHTCUTS,
             "MRCS": [dict(rows=300, columns=900), dict(rows=600, columns=1800)],
             "VISIBILITY_CLUSTERING": [dict(rows=300, visibility_clusters=300),
                                       dict(rows=300, visibility_clusters=900)],
             "LIGHTSLICE": [dict(slices=300, global_clusters=300, slice_columns=900)]},
    "street": {"LIGHTCUTS": LIGHTCUTS[1:4],
               "MRCS": [dict(rows=300, columns=900)],
               "VISIBILITY_CLUSTERING": [dict(rows=300, visibility_clusters=300)],
               "LIGHTSLICE": [dict(slices=300, global_clusters=300, slice_columns=900)]},
    "hall_glossy": {"LIGHTCUTS": LIGHTCUTS[1:4],
                    "MRCS": [dict(rows=300, columns=900), dict(rows=600, columns=1800)]},
}
QUICK = {"LIGHTCUTS": LIGHTCUTS[1:3], "MRCS": [dict(rows=300, columns=900)],
         "VISIBILITY_CLUSTERING": [dict(rows=300, visibility_clusters=300)],
         "LIGHTSLICE": [dict(slices=300, global_clusters=300, slice_columns=900)]}


def glossy_hall(n, w, h):
    """The hall with polished floor and blocks and a brushed-metal back wall (``hall.build(glossy=True)``)."""
    return hall.build(n, w, h, glossy=True)


SCENES = {"hall": (hall.build, 20000, 320, 240), "street": (street.build, 60000, 160, 120),
          "hall_glossy": (glossy_hall, 20000, 120, 90)}
QUICK_SCENES = {"hall": (hall.build, 5000, 160, 120), "street": (street.build, 20000, 96, 72),
                "hall_glossy": (glossy_hall, 5000, 80, 60)}
AIMS = ((0.02, 10), (0.01, 5))  # (relative L2, brute force's time / this)
HOT_SPOT_AIM = 0.2


def hot_spots(img, ref, q: float = 99.9) -> float:
    """The q-th percentile over the lit pixels of ‖I − I_ref‖ / (‖I_ref‖ + 0.01 · mean ‖I_ref‖)."""
    a, b = np.asarray(img, np.float64)[..., :3], np.asarray(ref, np.float64)[..., :3]
    r = np.linalg.norm(b, axis=-1)
    lit = r > 0
    if not np.any(lit):
        return 0.0
    e = np.linalg.norm(a - b, axis=-1)[lit] / (r[lit] + 0.01 * r[lit].mean())
    return float(np.percentile(e, q))


def time_to(points, target: float):
    """The first time a curve [(seconds, error)] in sweep order reaches ``target`` (log–log
    interpolated between its points), or None."""
    for (t0, e0), (t1, e1) in zip(points, points[1:]):
        if e0 <= target:
            return t0
        if e1 <= target:
            f = (np.log(target) - np.log(e0)) / (np.log(e1) - np.log(e0))
            return float(np.exp(np.log(t0) + f * (np.log(t1) - np.log(t0))))
    return points[0][0] if points and points[0][1] <= target else None


def plot(path: str, title: str, curves: dict, reference_seconds: float, clock: str = "wall time") -> None:
    """Two log–log panels: relative L2 and hot spots (99.9th percentile) against ``clock`` seconds
    ("wall time" or "CPU time"), with brute force's time (skipped when NaN) and issue 12's aims.
    ``curves`` maps a label to [(seconds, relative L2, hot spots), ...]."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.4), dpi=110)
    for ax, k, label in ((axes[0], 1, "relative L2 vs brute force"),
                         (axes[1], 2, "99.9th percentile of per-pixel relative error")):
        for i, (solver, pts) in enumerate(curves.items()):
            ax.plot([p[0] for p in pts], [max(p[k], 1e-5) for p in pts], "o-", color=f"C{i}", label=solver)
        known = reference_seconds == reference_seconds
        if known:
            ax.axvline(reference_seconds, color="grey", ls="--", lw=1,
                       label=f"brute force ({reference_seconds:.0f} s)")
        for target, factor in AIMS if k == 1 else ((HOT_SPOT_AIM, None),):
            ax.axhline(target, color="k", ls=":", lw=0.8)
            if factor and known:
                ax.axvline(reference_seconds / factor, color="k", ls=":", lw=0.8)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel(f"{clock} [s]" + (" (all threads)" if clock.startswith("CPU") else ""))
        ax.set_ylabel(label)
        ax.grid(True, which="both", alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def cycles_comparison(sweep, threads: int = 2, spp_cap: int = 512) -> list:
    """F12 renders of the hall's .blend (module docstring, --cycles): rows of (method, settings,
    seconds, CPU seconds, load, rel_l2, hot_spots, Cycles' rel_l2 at equal wall and CPU time, ratios)."""
    import bpy
    import error_vs_time as evt

    scene = evt.open_scene(evt.blend_file("hall", False))  # registers the add-on as package rowcol
    from rowcol.addon import export

    core_scene = hall.build(*SCENES["hall"][1:])
    scene.cycles.filter_width = core_scene.filter_width  # the core scene's pixel filter, in both renderers
    exported = export.export_scene(bpy.context.evaluated_depsgraph_get()).scene
    same = all(np.allclose(getattr(exported, k), getattr(core_scene, k), atol=1e-5) for k in ("vertices", "triangles"))
    same = same and np.allclose(exported.point_lights.position, core_scene.point_lights.position, atol=1e-5)
    same = same and exported.filter_width == core_scene.filter_width
    ref_img, ref_sec, _, _ = reference(core_scene, "hall_{}_{}x{}".format(*SCENES["hall"][1:]))
    print(f"\nhall through the add-on (F12, {threads} threads), filter {exported.filter_width:g} px; the .blend "
          f"exports the core scene: {same}; brute force (core, cached) {ref_sec:.1f} s", flush=True)
    rows = []

    def record(method, text, img, sec, cpu):
        rows.append(dict(method=method, settings=text, seconds=round(sec, 3), cpu_seconds=round(cpu, 3),
                         load=round(os.getloadavg()[0], 2), rel_l2=round(rel_l2(img, ref_img), 5),
                         hot_spots=round(hot_spots(img, ref_img), 5)))
    for solver, kw in [("LIGHTCUTS", kw) for kw in sweep] + [("MRCS", dict(rows=300, columns=900))]:
        cpu = time.process_time()
        img, sec, _ = evt.render_rowcol(scene, solver, kw, threads)
        record(solver, " ".join(f"{k}={v}" for k, v in kw.items()), img, sec, time.process_time() - cpu)
    slowest = max(r["cpu_seconds"] for r in rows)
    spp = 1
    while spp <= spp_cap:
        cpu = time.process_time()
        blend.configure_cycles(scene, spp, 7, 0, threads)
        img, sec = blend.render_still(scene)
        record("CYCLES", f"{spp} spp", img, sec, time.process_time() - cpu)
        if rows[-1]["cpu_seconds"] > 1.2 * slowest:
            break
        spp *= 2
    for clock, name in (("seconds", "time"), ("cpu_seconds", "cpu")):  # equal wall time, equal CPU time
        cycles = [(r[clock], r["rel_l2"]) for r in rows if r["method"] == "CYCLES"]
        first = min(t for t, _ in cycles)
        for r in rows:
            c = None
            if r["method"] != "CYCLES":  # before Cycles' first image, its first image
                c = error_at_time(cycles, max(r[clock], first))
            r[f"cycles_rel_l2_at_equal_{name}"] = "" if c is None else round(c, 5)
            r[f"ratio_at_equal_{name}"] = "" if c is None else round(c / max(r["rel_l2"], 1e-9), 2)
    for r in rows:
        print(f"| {r['method']} | {r['settings']} | {r['seconds']:.1f} s | {r['cpu_seconds']:.1f} s "
              f"| {r['rel_l2']:.4f} | {r['hot_spots']:.3f} | {r['cycles_rel_l2_at_equal_time']} "
              f"| {r['ratio_at_equal_time']} | {r['cycles_rel_l2_at_equal_cpu']} | {r['ratio_at_equal_cpu']} |",
              flush=True)
    write_csv(os.path.join(OUT, "local_hall_cycles.csv"), rows)
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenes", nargs="+", default=["hall", "street"], choices=list(SCENES))
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--quick", action="store_true", help="small scenes, two settings per solver")
    ap.add_argument("--cycles", action="store_true", help="only the hall through the add-on against Cycles (bpy)")
    ap.add_argument("--solvers", nargs="+", choices=list(QUICK), help="only these solvers' sweeps")
    a = ap.parse_args(argv)
    scenes = QUICK_SCENES if a.quick else SCENES
    os.makedirs(OUT, exist_ok=True)
    if a.cycles:
        cycles_comparison(SWEEPS["hall"]["LIGHTCUTS"][:4])
        return
    for name in a.scenes:
        sweeps = {k: v for k, v in (QUICK if a.quick else SWEEPS[name]).items() if not a.solvers or k in a.solvers}
        build, n, w, h = scenes[name]
        scene = build(n, w, h)
        key = f"{name}_{n}_{w}x{h}"
        cpu = time.process_time()
        ref, ref_sec, ref_rays, _ = reference(scene, key)
        cpu = time.process_time() - cpu
        side = os.path.join(OUT, f"local_{key}_brute_cpu.txt")  # the reference's CPU time, kept beside it
        if cpu > 0.1 * ref_sec:
            with open(side, "w") as f:
                f.write(f"{cpu}\n")
        ref_cpu = float(open(side).read()) if os.path.exists(side) else float("nan")
        print(f"\n{name}: {n} lights, {w}x{h}; brute force {ref_sec:.1f} s ({ref_cpu:.0f} s CPU), "
              f"{ref_rays / 1e6:.0f} M rays; load average {os.getloadavg()[0]:.1f}")
        print("| solver | settings | time | CPU | rays | rel. L2 | hot spots (99.9 %) |")
        print("| --- | --- | --- | --- | --- | --- | --- |")
        rows, curves = [], {}
        for solver, settings in sweeps.items():
            for kw in settings:
                cpu = time.process_time()
                out, sec = timed_render(scene, RenderSettings(solver=solver, seed=a.seed, **kw))
                cpu = time.process_time() - cpu
                st = out.stats
                err, hot = rel_l2(out.combined, ref), hot_spots(out.combined, ref)
                text = " ".join(f"{k}={v}" for k, v in kw.items())
                rows.append(dict(scene=name, solver=solver, settings=text, seconds=round(sec, 3),
                                 cpu_seconds=round(cpu, 3), load=round(os.getloadavg()[0], 2), rays=st.rays_cast,
                                 rel_l2=round(err, 5), hot_spots=round(hot, 5),
                                 ray_seconds=round(st.ray_seconds, 3), bounds=st.bound_evaluations,
                                 shading_terms=st.shading_evaluations))
                curves.setdefault(solver, []).append((sec, err, hot))
                print(f"| {solver} | {text} | {sec:.1f} s | {cpu:.1f} s | {st.rays_cast / 1e6:.1f} M | {err:.4f} "
                      f"| {hot:.3f} |", flush=True)
        write_csv(os.path.join(OUT, f"local_{key}.csv"), rows)
        plot(os.path.join(OUT, f"local_{key}.png"), f"{name}: {n} lights, {w}×{h}", curves, ref_sec)
        print(f"  aims (brute force {ref_sec:.0f} s):")
        for solver, pts in curves.items():
            reach = []
            for target, factor in AIMS:
                t = time_to([(p[0], p[1]) for p in pts], target)
                ok = t is not None and t <= ref_sec / factor
                reach.append(f"{100 * target:g} % at {t:.1f} s" if t else f"{100 * target:g} % not reached")
                reach[-1] += f" ({'met' if ok else 'missed'}: ≤ {ref_sec / factor:.0f} s)"
            best = min(pts, key=lambda p: p[1])
            met = "met" if best[2] <= HOT_SPOT_AIM else "missed"
            reach.append(f"hot spots {best[2]:.3f} at its best point ({met})")
            print(f"    {solver:<22} " + "; ".join(reach))
        if "MRCS" in curves:
            print("  at equal time (MRCS's times; each solver's curve, or the best it reached by then):")
            for t, e, _ in sorted(curves["MRCS"]):
                text = []
                for s, c in curves.items():
                    if s == "MRCS":
                        continue
                    v = error_at_time([(p[0], p[1]) for p in c], t)
                    done = [p[1] for p in c if p[0] <= t]
                    v = v if v is not None else (min(done) if done else None)
                    text.append(f"{s} {v:.4f}" if v is not None else f"{s} n/a (slower)")
                print(f"    {t:6.1f} s: MRCS {e:.4f}; " + ", ".join(text))
        print(f"  wrote {os.path.join(OUT, f'local_{key}.csv')} and .png")


if __name__ == "__main__":
    main()
