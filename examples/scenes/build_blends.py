"""Build the example scenes as .blend files from nothing (no binary file is kept in the repository).

    .venv/bin/python examples/scenes/build_blends.py [cornell hall temple trees hdri street] [--quick]
                                                     [--out out/scenes]

| scene | what | resolution | light |
| --- | --- | --- | --- |
| cornell | the Cornell box OBJ in examples/data (``cornell_box.py``) | 250×250 | ceiling mesh light, one bounce |
| hall | ``hall.py``: stone blocks with 20 000 small point lights in the gaps | 320×240 | direct |
| temple | ``temple.py``: a peristyle temple under sun and a gradient sky | 320×240 | one diffuse bounce |
| trees | ``trees.py``: a grove of procedural trees, ≥ 200 k triangles, sun and sky | 320×240 | direct |
| hdri | ``hdri.py``: four objects on a ground under bpy's own ``courtyard.exr`` | 320×240 | direct |
| street | ``street.py``: a street at night, 60 000 small local lights (20 000 in the quick one) | 320×240 | direct |

``--quick`` writes the small versions the quick benchmark renders (60×60 or 80×60; the hall with
5000 lights; the street 96×72 with 20 000, as ``examples/bench/auto.py`` renders it). Every file has
its camera, resolution and a 0.01 px pixel filter (see ``blend.BENCH_FILTER_WIDTH``) and renders
with RowCol when the add-on is registered while it is built (otherwise choose RowCol in the Render
Properties after opening it). Needs the ``bpy`` module.
"""
from __future__ import annotations

import argparse
import importlib.util
import os
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
if HERE not in sys.path:
    sys.path.insert(0, HERE)

import blend  # noqa: E402

# scene → (script that defines it, build() arguments of the full and the quick version)
CORE_SCENES = {
    "hall": ("hall.py", dict(n_lights=20000, width=320, height=240), dict(n_lights=5000, width=80, height=60)),
    "temple": ("temple.py", dict(width=320, height=240), dict(width=80, height=60)),
    "trees": ("trees.py", dict(width=320, height=240), dict(width=80, height=60)),
    "hdri": ("hdri.py", dict(width=320, height=240), dict(width=80, height=60)),
    "street": ("street.py", dict(n_lights=60000, width=320, height=240), dict(n_lights=20000, width=96, height=72)),
}
SCENES = ("cornell",) + tuple(CORE_SCENES)
CORNELL, CORNELL_QUICK = (250, 250), (60, 60)


def sources(name: str) -> tuple[str, ...]:
    """Paths of the scripts whose change changes scene ``name``'s file."""
    script = "cornell_box.py" if name == "cornell" else CORE_SCENES[name][0]
    return tuple(os.path.join(HERE, f) for f in (script, "blend.py", "build_blends.py"))


def scene_module(script):
    """A scene script (e.g. "trees.py") loaded by path (``temple`` is also a benchmark's name)."""
    spec = importlib.util.spec_from_file_location("rowcol_scene_" + script[:-3], os.path.join(HERE, script))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def write(name: str, path: str, quick: bool = False) -> str:
    """Write scene ``name`` as a .blend at ``path``; returns the absolute path."""
    if name == "cornell":
        import bpy

        import cornell_box
        scene = blend.new_file()
        # not the box's customary 256×256: there the front edge of the light falls exactly on a
        # row of pixel centres, and a pixel-centre render is 16 % "wrong" in that row alone
        cornell_box.build(scene, resolution=CORNELL_QUICK if quick else CORNELL)
        scene.cycles.filter_width = blend.BENCH_FILTER_WIDTH
        path = os.path.abspath(path)
        os.makedirs(os.path.dirname(path), exist_ok=True)
        bpy.ops.wm.save_as_mainfile(filepath=path, compress=True)
        return path
    script, full, small = CORE_SCENES[name]
    return blend.write(scene_module(script).build(**(small if quick else full)), path)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("scenes", nargs="*", default=list(SCENES), help=f"any of {', '.join(SCENES)} (default: all)")
    ap.add_argument("--quick", action="store_true", help="the small versions")
    ap.add_argument("--out", default=os.path.join(HERE, "..", "..", "out", "scenes"))
    a = ap.parse_args(argv)
    bad = [n for n in a.scenes if n not in SCENES]
    if bad:
        ap.error(f"unknown scene(s) {', '.join(bad)}; choose from {', '.join(SCENES)}")
    for n in a.scenes:
        p = write(n, os.path.join(a.out, f"{n}{'_quick' if a.quick else ''}.blend"), a.quick)
        print(f"wrote {os.path.relpath(p)}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
