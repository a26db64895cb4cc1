"""The temple of ``temple.py`` built in Blender (the bpy module) and rendered with Cycles: the
"Cycles converged" reference of ``examples/bench/temple.py``.

    python examples/scenes/temple_blend.py out.npy [--width 320 --height 240] [--samples 1024] [--seed 1]
        [--save temple.blend]

``blend.add_core_scene`` writes the core scene: the same triangles, Diffuse BSDF materials of
the same albedo, a sun of the same strength and direction (angle 0), the same gradient sky as an
Environment Texture (a float image, so Blender reads it as linear), the same camera (vertical
sensor fit, the same vertical field of view). Cycles (``blend.configure_cycles``): one diffuse
bounce, every other bounce 0, no denoising, adaptive sampling, light threshold or sample
clamping, a 0.01 px pixel filter (the pixel centre, as RowCol's one gather point per pixel).
Writes the linear RGB image (h, w, 3) float32, row 0 at the bottom (RowCol's order), as .npy and
prints the render time.
"""
from __future__ import annotations

import argparse
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(__file__))
import blend  # noqa: E402
import temple  # noqa: E402


def build(width=320, height=240):
    """Reset bpy to an empty file and build the temple; returns the bpy scene."""
    scene = blend.new_file()
    blend.add_core_scene(scene, temple.build(width, height))
    return scene


def render_cycles(scene, samples=1024, seed=1, threads=2) -> tuple[np.ndarray, float]:
    """(linear RGB (h, w, 3) float32, row 0 at the bottom; seconds) of a Cycles render, one bounce."""
    blend.configure_cycles(scene, samples, seed, diffuse_bounces=1, threads=threads,
                           filter_width=blend.BENCH_FILTER_WIDTH)
    return blend.render_still(scene)


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("output")
    ap.add_argument("--width", type=int, default=320)
    ap.add_argument("--height", type=int, default=240)
    ap.add_argument("--samples", type=int, default=1024)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--save", help="also save the .blend")
    a = ap.parse_args()
    sc = build(a.width, a.height)
    if a.save:
        import bpy
        bpy.ops.wm.save_as_mainfile(filepath=os.path.abspath(a.save))
    img, sec = render_cycles(sc, a.samples, a.seed, a.threads)
    np.save(a.output, img)
    print(f"cycles {a.width}x{a.height} {a.samples} spp seed {a.seed}: {sec:.1f} s -> {a.output}")
