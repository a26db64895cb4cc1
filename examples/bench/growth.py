"""Cost growth: time and error of every solver on the hall as the lights and the pixels grow.

    .venv/bin/python examples/bench/growth.py [--lights 1000 10000 100000 1000000]
        [--pixel-lights 10000] [--sizes 160x120 320x240 640x480 1920x1080]
        [--solvers MRCS VISIBILITY_CLUSTERING LIGHTSLICE LIGHTCUTS] [--threads 2]
        [--max-seconds 300] [--reference-rays 2e8] [--minutes 0] [--plot-only]

Two sweeps of the hall (examples/scenes/hall.py: point lights low between stone blocks, each lit
from a small part of the image), every solver at its default settings (RenderSettings()):

- **lights**: 1k, 10k, 100k and 1M lights at the first size (160×120);
- **pixels**: 160×120 up to 1920×1080 at ``--pixel-lights`` (10k) lights.

Each render's wall time, CPU time (``time.process_time``: every thread of the process, so less
moved by other processes' load than wall time), rays, the load average, the process's peak RSS so far
(``ru_maxrss``: with the scene and any reference) and the relative L2 error
are written to out/bench/growth.csv (one row as each render ends, so a cut-short run keeps what it
measured). The error is against a brute-force reference only where brute force fits
(pixels × lights ≤ ``--reference-rays``, cached in .cache/bench); everywhere, the render's own
estimate (``RenderStats.error_estimate``, core/error_estimate.py: held-out pixels shaded by brute
force) is recorded as well. A solver is not run at a size its previous sizes predict would take
more than ``--max-seconds`` of wall time (a power law through its last two points), nor once
``--minutes`` (0: no limit) have passed; the CSV and the printout say what was skipped and why.

The plots (docs/bench/growth_lights.png, docs/bench/growth_pixels.png) are log–log: CPU and wall
time, and the error, against lights and against pixels, one colour per solver; each curve's
measured exponent (the least-squares slope of log value against log size) is in its legend and in
the printed table. ``--plot-only`` redraws them from the CSV.
"""
from __future__ import annotations

import argparse
import csv
import math
import os
import resource
import time

import numpy as np

from common import OUT, ROOT, RenderSettings, reference, rel_l2, write_csv

# isort: split

from core.render import render  # noqa: E402

import hall  # noqa: E402  (examples/scenes, put on sys.path by common)

CSV = os.path.join(OUT, "growth.csv")
DOCS = os.path.join(ROOT, "docs", "bench")
FIELDS = ["sweep", "solver", "lights", "width", "height", "pixels", "status", "wall_s", "cpu_s", "load",
          "rays", "ray_s", "error", "est_error", "solver_ran", "phases", "peak_rss_gb", "note"]
SOLVERS = ("MRCS", "VISIBILITY_CLUSTERING", "LIGHTSLICE", "LIGHTCUTS")
SHORT = {"MRCS": "MRCS", "VISIBILITY_CLUSTERING": "VC", "LIGHTSLICE": "LightSlice", "LIGHTCUTS": "Lightcuts",
         "BRUTE_FORCE": "brute force"}


def parse_size(text: str) -> tuple[int, int]:
    w, h = text.lower().split("x")
    return int(w), int(h)


def exponent(xs, ys) -> float | None:
    """Least-squares slope of log y against log x (None with fewer than two points)."""
    pts = [(x, y) for x, y in zip(xs, ys) if x > 0 and y is not None and y > 0 and math.isfinite(y)]
    if len(pts) < 2 or len({x for x, _ in pts}) < 2:
        return None
    lx, ly = np.log([p[0] for p in pts]), np.log([p[1] for p in pts])
    return float(np.polyfit(lx, ly, 1)[0])


def predicted_seconds(done: list[tuple[float, float]], size: float) -> float | None:
    """Wall seconds at ``size`` on the power law through the last two (size, seconds) points (a
    single point: linear in size); None without points."""
    if not done:
        return None
    if len(done) == 1:
        return done[0][1] * size / done[0][0]
    (x0, y0), (x1, y1) = done[-2], done[-1]
    k = math.log(max(y1, 1e-3) / max(y0, 1e-3)) / math.log(x1 / x0)
    return y1 * (size / x1) ** max(k, 0.0)


def run_one(scene, solver: str, threads: int) -> dict:
    """One render: wall and CPU seconds, rays, phases, the estimated error, the image."""
    load = os.getloadavg()[0]
    t, c = time.perf_counter(), time.process_time()
    out = render(scene, RenderSettings(solver=solver, threads=threads))
    wall, cpu = time.perf_counter() - t, time.process_time() - c
    st = out.stats
    return dict(wall_s=round(wall, 3), cpu_s=round(cpu, 3), load=round((load + os.getloadavg()[0]) / 2, 2),
                rays=st.rays_cast, ray_s=round(st.ray_seconds, 3), solver_ran=st.solver,
                est_error=None if st.error_estimate is None else round(float(st.error_estimate), 5),
                phases=" ".join(f"{k}={v:.2f}" for k, v in st.phase_seconds.items()), image=out.combined,
                peak_rss_gb=round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20, 2))


def sweep(name, points, solvers, threads, max_seconds, reference_rays, deadline, rows, write, done):
    """Render every (solver, point) of one sweep in order of size; ``points``: (size, lights, w, h);
    ``done``: solver → its (size, wall seconds) so far in this sweep (for the predictions)."""
    for size, n_lights, w, h in points:
        scene = hall.build(n_lights=n_lights, width=w, height=h)
        base = dict(sweep=name, lights=n_lights, width=w, height=h, pixels=w * h)
        ref = None
        if any(r["sweep"] == name and r["solver"] == "BRUTE_FORCE" and (r["lights"], r["width"], r["height"])
               == (n_lights, w, h) for r in rows) and all(
                any(r["sweep"] == name and r["solver"] == s and r["status"] == "ok" and
                    (r["lights"], r["width"], r["height"]) == (n_lights, w, h) for r in rows) for s in solvers):
            ref_needed = False  # every solver's error here is known already (--append)
        else:
            ref_needed = w * h * n_lights <= reference_rays
        if ref_needed and time.time() < deadline:
            print(f"[{name}] brute-force reference {n_lights} lights {w}x{h} ...", flush=True)
            ref, ref_seconds, ref_rays, _ = reference(scene, f"growth_{n_lights}_{w}x{h}", threads=threads)
            if not any(r["sweep"] == name and r["solver"] == "BRUTE_FORCE" and (r["lights"], r["width"],
                                                                                 r["height"]) == (n_lights, w, h)
                       for r in rows):
                rows.append(dict(base, solver="BRUTE_FORCE", status="reference", wall_s=round(ref_seconds, 3),
                                 load=round(os.getloadavg()[0], 2), rays=ref_rays, error=0.0,
                                 note="wall time of its first run (cached in .cache/bench)"))
                write()
        for solver in solvers:
            guess = predicted_seconds(done[solver], size)
            row = dict(base, solver=solver)
            same = [r for r in rows if r["solver"] == solver and r["status"] == "ok" and
                    (r["lights"], r["width"], r["height"]) == (n_lights, w, h)]
            if any(r["sweep"] == name for r in same):  # measured by an earlier run (--append)
                done[solver].append((size, next(r for r in same if r["sweep"] == name)["wall_s"]))
                continue
            if same:  # the other sweep rendered this very scene: its row, not a second render
                row = dict(same[0], sweep=name, note=f"the {same[0]['sweep']} sweep's render")
                done[solver].append((size, row["wall_s"]))
            elif time.time() >= deadline:
                row.update(status="skipped: out of time")
            elif guess is not None and guess > max_seconds:
                row.update(status=f"skipped: predicted {guess:.0f} s > {max_seconds:.0f} s")
            else:
                r = run_one(scene, solver, threads)
                image = r.pop("image")
                row.update(r, status="ok", error=None if ref is None else round(rel_l2(image, ref), 5))
                done[solver].append((size, r["wall_s"]))
            print(f"[{name}] {SHORT[solver]:>10} {n_lights:>8} lights {w}x{h}: "
                  + (f"wall {row['wall_s']:.1f} s, CPU {row['cpu_s']:.1f} s, load {row['load']}, "
                     f"error {row['error']}, est. {row['est_error']}" if row["status"] == "ok" else row["status"]),
                  flush=True)
            rows.append(row)
            write()


def read_rows(path=CSV) -> list[dict]:
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    for r in rows:
        for k in ("lights", "width", "height", "pixels", "rays"):
            r[k] = int(r[k]) if r.get(k) not in (None, "") else None
        for k in ("wall_s", "cpu_s", "load", "error", "est_error", "peak_rss_gb"):
            r[k] = float(r[k]) if r.get(k) not in (None, "") else None
    return rows


def fell_back(r) -> bool:
    """A render whose budget covered every light, so the exact brute force ran instead (error 0)."""
    return r["status"] == "ok" and r.get("solver_ran") not in (None, "", r["solver"])


def curves(rows, sweep_name, axis, value):
    """{solver: ([x], [y])} of the sweep's measured rows in order of x (status ok and the solver
    itself ran; brute force's reference time too for the time plots)."""
    out = {}
    for r in sorted(rows, key=lambda r: r[axis]):
        if r["sweep"] != sweep_name or r.get(value) is None or fell_back(r):
            continue
        if r["status"] != "ok" and not (r["solver"] == "BRUTE_FORCE" and value in ("wall_s", "cpu_s")):
            continue
        xs, ys = out.setdefault(r["solver"], ([], []))
        xs.append(r[axis])
        ys.append(r[value])
    return out


def plot(rows, sweep_name, axis, xlabel, path, note):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    fig, (ax_t, ax_e) = plt.subplots(1, 2, figsize=(11, 4.4), dpi=100)
    colours = {s: f"C{i}" for i, s in enumerate(SOLVERS + ("BRUTE_FORCE",))}
    for solver, (xs, ys) in curves(rows, sweep_name, axis, "cpu_s").items():
        k = exponent(xs, ys)
        ax_t.plot(xs, ys, "o-", color=colours.get(solver, "k"),
                  label=f"{SHORT.get(solver, solver)} CPU" + (f" (∝ x^{k:.2f})" if k is not None else ""))
    for solver, (xs, ys) in curves(rows, sweep_name, axis, "wall_s").items():
        ax_t.plot(xs, ys, ".:", color=colours.get(solver, "k"), alpha=0.6,
                  label="brute force wall (reference)" if solver == "BRUTE_FORCE" else None)
    exact = sorted({f"{SHORT.get(r['solver'], r['solver'])} at {r[axis]:,}" for r in rows
                    if r["sweep"] == sweep_name and fell_back(r)})
    for solver, (xs, ys) in curves(rows, sweep_name, axis, "error").items():
        k = exponent(xs, ys)
        xs, ys = [x for x, y in zip(xs, ys) if y > 0], [y for y in ys if y > 0]
        ax_e.plot(xs, ys, "o-", color=colours.get(solver, "k"),
                  label=f"{SHORT.get(solver, solver)} vs brute force" + (f" (∝ x^{k:.2f})" if k is not None else ""))
    for solver, (xs, ys) in curves(rows, sweep_name, axis, "est_error").items():
        k = exponent(xs, ys)
        xs, ys = [x for x, y in zip(xs, ys) if y > 0], [y for y in ys if y > 0]
        ax_e.plot(xs, ys, "s--", mfc="none", color=colours.get(solver, "k"),
                  label=f"{SHORT.get(solver, solver)} estimated" + (f" (∝ x^{k:.2f})" if k is not None else ""))
    for ax, ylabel in ((ax_t, "seconds (solid: CPU, dotted: wall)"), (ax_e, "relative L2 error")):
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())  # decades only: no crowded labels
        ax.set_xlabel(xlabel)
        ax.set_ylabel(ylabel)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
    ax_t.set_title(f"time against {xlabel}")
    ax_e.set_title(f"error against {xlabel}")
    if exact:  # a budget at or above the lights: the exact brute force ran (error 0), not on the curves
        ax_e.text(0.02, 0.02, "ran as brute force (budget ≥ lights; error 0, left out): " + ", ".join(exact),
                  transform=ax_e.transAxes, fontsize=7)
    fig.suptitle(note, fontsize=8)
    fig.tight_layout()
    os.makedirs(os.path.dirname(path), exist_ok=True)
    fig.savefig(path)
    plt.close(fig)


def table(rows) -> str:
    """The measured exponents, one line per (sweep, solver): CPU and wall time, error."""
    lines = ["| sweep | solver | sizes run | CPU time exponent | wall time exponent | error exponent (vs brute "
             "force) | estimated-error exponent |", "| --- | --- | --- | --- | --- | --- | --- |"]
    for sweep_name, axis in (("lights", "lights"), ("pixels", "pixels")):
        for solver in SOLVERS + ("BRUTE_FORCE",):
            got = {v: curves(rows, sweep_name, axis, v).get(solver, ([], [])) for v in
                   ("cpu_s", "wall_s", "error", "est_error")}
            if not got["wall_s"][0]:
                continue

            def fmt(v):
                k = exponent(*got[v])
                return "–" if k is None else f"{k:.2f}"
            sizes = ", ".join(f"{x:,}" for x in got["wall_s"][0])
            lines.append(f"| {sweep_name} | {SHORT[solver]} | {sizes} | {fmt('cpu_s')} | {fmt('wall_s')} | "
                         f"{fmt('error')} | {fmt('est_error')} |")
    return "\n".join(lines)


def draw(rows, threads):
    loads = [r["load"] for r in rows if r.get("load") is not None]
    note = (f"hall, RenderSettings() defaults, {threads} threads; load average {min(loads):.1f}–{max(loads):.1f} "
            f"on {os.cpu_count()} cores" if loads else "")
    plot(rows, "lights", "lights", "lights", os.path.join(DOCS, "growth_lights.png"), note)
    plot(rows, "pixels", "pixels", "pixels", os.path.join(DOCS, "growth_pixels.png"), note)
    print(table(rows))
    for r in rows:
        if r["status"].startswith("skipped"):
            print(f"  {r['sweep']}: {SHORT[r['solver']]} at {r['lights']} lights {r['width']}x{r['height']}: "
                  f"{r['status']}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--lights", type=int, nargs="+", default=[1000, 10000, 100000, 1000000])
    ap.add_argument("--pixel-lights", type=int, default=10000, help="lights of the pixel sweep")
    ap.add_argument("--sizes", nargs="+", default=["160x120", "320x240", "640x480", "1920x1080"],
                    help="the pixel sweep (the first is the lights sweep's size)")
    ap.add_argument("--solvers", nargs="+", default=list(SOLVERS), choices=SOLVERS)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--max-seconds", type=float, default=300.0, help="skip a render predicted to take longer")
    ap.add_argument("--reference-rays", type=float, default=2e8, help="brute force where pixels × lights ≤ this")
    ap.add_argument("--minutes", type=float, default=0.0, help="stop starting renders after this long (0: never)")
    ap.add_argument("--plot-only", action="store_true", help="redraw the plots and the table from the CSV")
    ap.add_argument("--csv", default=CSV, help="the CSV to read (--append, --plot-only) and write; "
                    "a separate one lets two runs go at once (merge them with --merge)")
    ap.add_argument("--merge", nargs="+", default=[], metavar="CSV",
                    help="with --plot-only: add these CSVs' rows to --csv's first (a later row replaces an "
                         "earlier one of the same sweep, solver, lights and size) and write --csv back")
    ap.add_argument("--append", action="store_true",
                    help="keep the CSV's measured rows and render only what it does not have (a longer "
                         "--max-seconds for the points a first run skipped)")
    a = ap.parse_args(argv)
    if a.plot_only:
        rows = read_rows(a.csv)
        if a.merge:
            key = ("sweep", "solver", "lights", "width", "height")
            merged = {tuple(r[k] for k in key): r for r in rows}
            for path in a.merge:
                merged.update({tuple(r[k] for k in key): r for r in read_rows(path)})
            rows = list(merged.values())
            write_csv(a.csv, [{k: r.get(k) for k in FIELDS} for r in rows])
        draw(rows, a.threads)
        return 0
    sizes = [parse_size(s) for s in a.sizes]
    deadline = time.time() + a.minutes * 60 if a.minutes > 0 else math.inf
    rows: list[dict] = []
    if a.append and os.path.exists(a.csv):
        rows = [r for r in read_rows(a.csv) if r["status"] in ("ok", "reference")]

    def write():
        write_csv(a.csv, [{k: r.get(k) for k in FIELDS} for r in rows])

    w0, h0 = sizes[0]
    plan = {"lights": [(n, n, w0, h0) for n in sorted(a.lights)],
            "pixels": [(w * h, a.pixel_lights, w, h) for w, h in sorted(sizes, key=lambda s: s[0] * s[1])]}
    done = {name: {s: [] for s in a.solvers} for name in plan}
    # every size but the largest of both sweeps first, then the two largest: a run cut short by
    # --minutes still has both curves
    for stage in (slice(None, -1), slice(-1, None)):
        for name, points in plan.items():
            sweep(name, points[stage], a.solvers, a.threads, a.max_seconds, a.reference_rays, deadline, rows,
                  write, done[name])
    print(f"wrote {a.csv}")
    draw(read_rows(a.csv), a.threads)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
