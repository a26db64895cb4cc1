"""RowCol demo: the Cornell box rendered with RowCol's default solver and with brute force through
Blender (F12-style).

    .venv/bin/python examples/demo.py [--solver AUTO] [--resolution 256] [--light-budget 4096]
                                      [--rows 300] [--columns 900] [--seed 0] [--out out]

Registers the add-on from this repository (imported as the package ``rowcol``), builds the scene
of ``examples/scenes/cornell_box.py``, renders it with ``bpy.ops.render.render(write_still=True)``
with ``--solver`` (AUTO, the add-on's default: it picks the solver and its counts until its own
error estimate is below the scene's Target Error; or MRCS with ``--rows``/``--columns``, or any
other of ``scene.rowcol.solver``'s items) to ``out/cornell_<solver>.exr`` and with brute force to
``out/cornell_brute_force.exr`` (plus PNGs through Blender's colour management), and prints both
wall times, the shadow rays each cast, what the solver chose, the error the render estimated for
itself and the relative L2 error ‖I − I_ref‖ / ‖I_ref‖ it has against brute force on linear RGB.
"""
from __future__ import annotations

import argparse
import importlib.util
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def fail(message: str, code: int = 1):
    print(f"demo: error: {message}", file=sys.stderr)
    sys.exit(code)


def load_cornell_box():
    path = REPO / "examples" / "scenes" / "cornell_box.py"
    spec = importlib.util.spec_from_file_location("rowcol_cornell_box", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def read_rgb(path: Path):
    """Linear RGB (h, w, 3) float64 of a single-layer EXR written by Blender."""
    import numpy as np
    import OpenEXR
    with OpenEXR.File(str(path), separate_channels=True) as f:
        ch = f.parts[0].channels
        return np.stack([np.asarray(ch[c].pixels, np.float64) for c in "RGB"], axis=-1)


def render(scene, solver: str, out_dir: Path, name: str):
    """Render with ``solver``; returns (wall seconds, core stats, EXR path)."""
    import bpy

    from rowcol.addon import engine
    scene.rowcol.solver = solver
    im = scene.render.image_settings
    if hasattr(im, "media_type"):
        im.media_type = 'IMAGE'
    im.file_format = 'OPEN_EXR'
    im.color_depth = '32'
    im.color_mode = 'RGBA'
    exr = out_dir / f"{name}.exr"
    scene.render.filepath = str(exr)
    engine.last_render.clear()
    t = time.perf_counter()
    try:
        bpy.ops.render.render(write_still=True)
    except RuntimeError as e:
        fail(f"the {solver} render failed: {e}")
    seconds = time.perf_counter() - t
    if "output" not in engine.last_render or not exr.exists():
        fail(f"the {solver} render produced no image (see the messages above)")
    stats = engine.last_render["output"].stats

    png = out_dir / f"{name}.png"
    im.file_format = 'PNG'
    im.color_depth = '8'
    im.color_mode = 'RGB'
    bpy.data.images["Render Result"].save_render(str(png), scene=scene)
    return seconds, stats, exr


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--solver", default="AUTO", type=str.upper,
                    help="scene.rowcol.solver for the render compared with brute force (default AUTO, the add-on's)")
    ap.add_argument("--resolution", type=int, default=256, help="width and height in pixels")
    ap.add_argument("--light-budget", type=int, default=4096,
                    help="point samples of the ceiling light (the matrix's columns)")
    ap.add_argument("--rows", type=int, default=300, help="sampled rows of a hand-set solver (not AUTO)")
    ap.add_argument("--columns", type=int, default=900, help="light clusters of a hand-set solver (not AUTO)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=REPO / "out", help="output folder")
    args = ap.parse_args(argv)
    if args.resolution < 1 or args.light_budget < 1 or args.rows < 1 or args.columns < 1:
        fail("resolution, light budget, rows and columns must be at least 1", 2)

    try:
        import bpy
        import numpy as np
    except ImportError as e:
        fail(f"{e}; run the demo with the dev venv: .venv/bin/python examples/demo.py "
             f"(make venv creates it)")
    cornell = load_cornell_box()
    try:
        cornell.register_rowcol()
    except ImportError as e:
        fail(f"the RowCol add-on could not be imported ({e}); is the dev venv complete "
             f"(embreex, OpenEXR)? Try 'make venv'")
    from rowcol.addon import engine

    bpy.ops.wm.read_factory_settings(use_empty=True)
    cornell.register_rowcol()
    scene = bpy.context.scene
    try:
        cornell.build(scene, resolution=(args.resolution, args.resolution))
    except FileNotFoundError as e:
        fail(f"{e} (the scene's data belongs in examples/data/cornell-box of this repository)")
    scene.view_settings.view_transform = 'Standard'
    props = scene.rowcol
    solvers = [item.identifier for item in props.bl_rna.properties["solver"].enum_items
               if item.identifier != "BRUTE_FORCE"]
    if args.solver not in solvers:
        fail(f"--solver must be one of {', '.join(solvers)}", 2)
    props.rows, props.columns = args.rows, args.columns
    props.light_budget, props.seed = args.light_budget, args.seed

    args.out.mkdir(parents=True, exist_ok=True)
    engine.KEEP_LAST_RENDER = True
    counts = "" if args.solver == "AUTO" else f", rows {args.rows}, columns {args.columns}"
    print(f"Cornell box {args.resolution}×{args.resolution}, light budget {args.light_budget}, "
          f"{args.solver}{counts}, seed {args.seed}")
    name = args.solver.lower()
    t_sol, s_sol, exr_sol = render(scene, args.solver, args.out, f"cornell_{name}")
    print(f"  {args.solver:<12} {t_sol:7.2f} s wall  {s_sol.rays_cast / 1e6:8.2f} M shadow rays"
          + (f" + {s_sol.estimate_rays / 1e6:.2f} M for its error estimate" if s_sol.estimate_rays else ""))
    if s_sol.auto:
        print(f"  {s_sol.auto}")
    t_ref, s_ref, exr_ref = render(scene, "BRUTE_FORCE", args.out, "cornell_brute_force")
    print(f"  brute force  {t_ref:7.2f} s wall  {s_ref.rays_cast / 1e6:8.2f} M shadow rays")

    img, ref = read_rgb(exr_sol), read_rgb(exr_ref)
    norm = np.linalg.norm(ref)
    if norm == 0:
        fail("the brute-force reference is black; the scene has no light")
    error = np.linalg.norm(img - ref) / norm
    speedup = t_ref / t_sol if t_sol > 0 else float("inf")
    ray_ratio = s_ref.rays_cast / max(s_sol.rays_cast + s_sol.estimate_rays, 1)
    estimate = "none" if s_sol.error_estimate is None else f"{s_sol.error_estimate:.4f}"
    print(f"  relative L2 error of {args.solver} against brute force: {error:.4f} (its own estimate: {estimate})")
    print(f"  {args.solver}: {speedup:.1f}× faster, {ray_ratio:.1f}× fewer shadow rays")
    print(f"  images: {exr_sol}, {exr_ref} (and .png)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
