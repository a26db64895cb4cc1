"""Shared pieces of the benchmarks: cached brute-force references, timing, error, CSV and plots."""
from __future__ import annotations

import csv
import os
import sys
import time

import numpy as np

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", ".."))
for p in (ROOT, os.path.join(ROOT, "examples", "scenes")):
    if p not in sys.path:
        sys.path.insert(0, p)

from core.render import render  # noqa: E402
from core.settings import RenderSettings  # noqa: E402

CACHE = os.path.join(ROOT, ".cache", "bench")
OUT = os.path.join(ROOT, "out", "bench")


def rel_l2(img, ref) -> float:
    """‖I − I_ref‖ / ‖I_ref‖ on linear RGB."""
    return float(np.linalg.norm(img[..., :3] - ref[..., :3]) / np.linalg.norm(ref[..., :3]))


def error_at_time(points, t):
    """Error of a curve [(seconds, error)] at time t, log–log interpolated (None outside it)."""
    pts = sorted(points)
    ts, es = np.log([p[0] for p in pts]), np.log([max(p[1], 1e-9) for p in pts])
    if not (ts[0] <= np.log(t) <= ts[-1]):
        return None
    return float(np.exp(np.interp(np.log(t), ts, es)))


def timed_render(scene, settings):
    """(RenderOutput, wall seconds)."""
    t = time.perf_counter()
    out = render(scene, settings)
    return out, time.perf_counter() - t


def scene_digest(scene) -> str:
    """A short hash of everything in ``scene`` that changes its image (cache key)."""
    import dataclasses
    import hashlib

    h = hashlib.sha1()

    def feed(v):
        if dataclasses.is_dataclass(v):
            for f in dataclasses.fields(v):
                feed(getattr(v, f.name))
        elif isinstance(v, np.ndarray):
            h.update(np.ascontiguousarray(v).tobytes())
        else:
            h.update(repr(v).encode())

    feed(scene)
    return h.hexdigest()[:12]


def reference(scene, key: str, threads: int = 0, settings: RenderSettings | None = None, progress=None):
    """Brute-force (image, seconds, rays, ray share) of ``scene``, cached under
    .cache/bench/<key>_<scene digest> (RowCol's default light budget and pixel samples, or the
    light set of ``settings`` — its solver is replaced by brute force; progress(fraction, message)
    as for ``core.render.render``)."""
    import dataclasses
    os.makedirs(CACHE, exist_ok=True)
    digest = scene_digest(scene)
    if settings is not None:
        settings = dataclasses.replace(settings, solver="BRUTE_FORCE", threads=threads)
        digest += "_" + scene_digest(settings)[:8]
    path = os.path.join(CACHE, f"{key}_{digest}.npz")
    if os.path.exists(path):
        z = np.load(path)
        return z["image"], float(z["seconds"]), int(z["rays"]), float(z["ray_share"])
    t = time.perf_counter()
    out = render(scene, settings or RenderSettings(solver="BRUTE_FORCE", threads=threads), progress=progress)
    sec = time.perf_counter() - t
    np.savez(path, image=out.combined, seconds=sec, rays=out.stats.rays_cast, ray_share=out.stats.ray_share)
    return out.combined, sec, out.stats.rays_cast, out.stats.ray_share


def write_csv(path: str, rows: list[dict]) -> None:
    os.makedirs(os.path.dirname(path), exist_ok=True)
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)


def plot_error_vs_time(path: str, title: str, curves: dict, reference_seconds: float | None = None,
                       ylabel: str = "relative L2 error vs brute force", floor: float | None = None) -> None:
    """Log–log plot of relative L2 error against wall time; curves: {label: [(seconds, error), ...]}
    in sweep order
    (labels "<method> vs <reference>": one colour per method; those ending in "vs brute force" are
    dashed when other curves are not); floor: a horizontal line at the reference's own noise."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.4), dpi=110)
    mixed = any(not k.endswith("vs brute force") for k in curves)
    colours = {}
    for label, pts in curves.items():  # in sweep order: timing noise must not zigzag a curve
        style = "o--" if mixed and label.endswith("vs brute force") else "o-"
        method = label.split(" vs ")[0]
        colours.setdefault(method, f"C{len(colours)}")
        ax.plot([p[0] for p in pts], [max(p[1], 1e-5) for p in pts], style, color=colours[method], label=label)
    if floor:
        ax.axhline(floor, color="k", ls=":", lw=1, label=f"converged Cycles noise σ ({floor:.3f})")
    if reference_seconds:
        ax.axvline(reference_seconds, color="grey", ls="--", lw=1, label=f"brute force ({reference_seconds:.0f} s)")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("wall time [s]")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
