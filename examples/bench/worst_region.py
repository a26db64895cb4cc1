"""The worst region of images against a reference, side by side, with their difference maps.

    .venv/bin/python examples/bench/worst_region.py OUT.png REFERENCE LABEL=IMAGE [LABEL=IMAGE ...]
        [--size 64] [--scale 4] [--exposure 1]

REFERENCE and every IMAGE are ``.npy`` or ``.npz`` files of (h, w, 3|4) linear RGB, row 0 at the
bottom (``error_vs_time.py``'s cached references hold theirs under ``image``; an ``.npz`` of two
Cycles seeds may be given as ``a.npz+b.npz`` for their mean; ``LABEL=IMAGE@REF`` measures that
image against its own reference REF, e.g. a scene before a change against its own Cycles). The region is the size × size
window (clipped to the image) whose squared error summed over every IMAGE is largest. The figure's
top row is the reference and each image in the window, its bottom row each image's signed
difference from the reference (red brighter, blue darker; the scale is the largest difference of
all), magnified ``scale`` times without interpolation. Each title gives the image's relative L2
error over the whole image and over the window.
"""
from __future__ import annotations

import argparse

import numpy as np


def load(spec: str) -> np.ndarray:
    """(h, w, 3) float64 of a ``.npy``/``.npz`` file, or the mean of several joined by '+'."""
    parts = []
    for path in spec.split("+"):
        z = np.load(path)
        a = z["image"] if hasattr(z, "files") else z
        parts.append(np.asarray(a, np.float64)[..., :3])
    return sum(parts) / len(parts)


def worst_window(err2: np.ndarray, size: int) -> tuple[int, int, int, int]:
    """(y0, x0, h, w) of the size × size window (clipped to err2's (h, w)) of largest sum."""
    h, w = err2.shape
    sh, sw = min(size, h), min(size, w)
    c = np.pad(err2, ((1, 0), (1, 0))).cumsum(0).cumsum(1)
    sums = c[sh:, sw:] - c[:-sh, sw:] - c[sh:, :-sw] + c[:-sh, :-sw]
    y0, x0 = np.unravel_index(np.argmax(sums), sums.shape)
    return int(y0), int(x0), sh, sw


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("output")
    ap.add_argument("reference")
    ap.add_argument("images", nargs="+", help="LABEL=FILE")
    ap.add_argument("--size", type=int, default=64)
    ap.add_argument("--scale", type=int, default=4)
    ap.add_argument("--exposure", type=float, default=1.0)
    ap.add_argument("--reference-label", default="converged Cycles")
    ap.add_argument("--window", default="", help="X,Y: the window's corner (from the bottom left) instead of the worst")
    ap.add_argument("--window-only", action="store_true", help="titles without the whole image's error (for "
                                                                  "images rendered in the window alone)")
    a = ap.parse_args(argv)
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from core.png import linear_to_srgb
    ref = load(a.reference)
    images, refs = [], []
    for label, spec in (s.rsplit("=", 1) for s in a.images):
        path, _, own = spec.partition("@")
        images.append((label, load(path)))
        refs.append(load(own) if own else ref)
    err2 = sum(((img - r) ** 2).sum(-1) for (_, img), r in zip(images, refs))
    y0, x0, h, w = worst_window(err2, a.size)
    if a.window:
        x0, y0 = (int(c) for c in a.window.split(","))
    win = (slice(y0, y0 + h), slice(x0, x0 + w))
    diffs = [(img - r)[win].mean(-1) for (_, img), r in zip(images, refs)]
    top = max(float(np.abs(d).max()) for d in diffs) or 1.0
    n = len(images) + 1
    fig, axes = plt.subplots(2, n, figsize=(2.2 * n, 4.6), dpi=100, squeeze=False)

    def show(ax, rgb, title):
        ax.imshow(linear_to_srgb(rgb[win][::-1] * a.exposure), interpolation="nearest")
        ax.set_title(title, fontsize=7)
        ax.axis("off")
    show(axes[0, 0], ref, f"{a.reference_label}\nwindow x {x0}–{x0 + w}, y {y0}–{y0 + h} (from the bottom)")
    axes[1, 0].axis("off")
    for k, ((label, img), d, r) in enumerate(zip(images, diffs, refs), start=1):
        whole = np.linalg.norm(img - r) / np.linalg.norm(r)
        local = np.linalg.norm((img - r)[win]) / np.linalg.norm(r[win])
        show(axes[0, k], img, f"{label}\n" + (f"window {local:.2%}" if a.window_only else
                                               f"{whole:.2%} (window {local:.2%})"))
        axes[1, k].imshow(d[::-1], cmap="RdBu_r", vmin=-top, vmax=top, interpolation="nearest")
        axes[1, k].set_title(f"{label} − reference\n(±{top:.3g})", fontsize=7)
        axes[1, k].axis("off")
    fig.tight_layout()
    fig.savefig(a.output)
    plt.close(fig)
    print(f"{a.output}: window x {x0}..{x0 + w}, y {y0}..{y0 + h}")
    return 0


if __name__ == "__main__":
    import os
    import sys
    sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", ".."))
    sys.exit(main())
