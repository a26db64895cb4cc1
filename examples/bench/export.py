"""Export time: Blender's depsgraph walk against RowCol's own export of a scene of many lights.

    .venv/bin/python examples/bench/export.py [--lights 20000] [--repeats 5] [--compare REV]

Builds the hall (examples/scenes/hall.py, ``--lights`` point lights, each its own light object and
datablock, as examples/scenes/build_blends.py writes it) in the ``bpy`` module, then times, on one
evaluated depsgraph, each ``--repeats`` times (the best is reported, wall and CPU seconds):

- **walk**: an empty walk over ``depsgraph.object_instances`` (Blender's iterator alone);
- **walk + object**: the walk reading each instance's object, type and world matrix, the least any
  exporter reads (still Blender's cost: it makes the Python objects);
- **export**: ``addon.export.export_scene``; RowCol's own time is export − walk.

``--compare REV`` also times the export of git revision REV of this repository (its ``addon`` and
``core`` extracted to a temporary folder and imported as a second package), in the same process on
the same depsgraph, and checks that both export the same light arrays. The load average is printed
beside the times (other processes on the same cores slow every number down; CPU time less so).
"""
from __future__ import annotations

import argparse
import importlib.util
import io
import os
import subprocess
import sys
import tarfile
import tempfile
import time

import numpy as np

from common import ROOT

# isort: split

import blend  # noqa: E402  (examples/scenes, put on sys.path by common)
import hall  # noqa: E402


def load_package(root: str, name: str):
    """The repository at ``root`` imported as package ``name``."""
    spec = importlib.util.spec_from_file_location(name, os.path.join(root, "__init__.py"),
                                                  submodule_search_locations=[root])
    pkg = importlib.util.module_from_spec(spec)
    sys.modules[name] = pkg
    spec.loader.exec_module(pkg)
    return pkg


def extract(rev: str, into: str) -> str:
    """``git archive`` of REV's package files into ``into``; returns that folder."""
    data = subprocess.run(["git", "-C", ROOT, "archive", rev, "__init__.py", "blender_manifest.toml", "addon",
                           "core"], check=True, capture_output=True).stdout
    with tarfile.open(fileobj=io.BytesIO(data)) as tar:
        tar.extractall(into, filter="data")
    return into


def best(fn, repeats: int) -> tuple[float, float]:
    """(best wall seconds, best CPU seconds) of ``repeats`` calls of fn()."""
    walls, cpus = [], []
    for _ in range(repeats):
        t, c = time.perf_counter(), time.process_time()
        fn()
        walls.append(time.perf_counter() - t)
        cpus.append(time.process_time() - c)
    return min(walls), min(cpus)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--lights", type=int, default=20000)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--compare", metavar="REV", help="also time the export of this git revision")
    a = ap.parse_args(argv)

    import bpy
    scene = blend.new_file()
    blend.add_core_scene(scene, hall.build(n_lights=a.lights, width=160, height=120))
    new = load_package(ROOT, "rowcol_bench")
    depsgraph = bpy.context.evaluated_depsgraph_get()
    load = os.getloadavg()

    def walk():
        for _ in depsgraph.object_instances:
            pass

    def walk_object():
        for inst in depsgraph.object_instances:
            ob = inst.object
            ob.type, inst.matrix_world.copy()

    results = {"walk": best(walk, a.repeats), "walk + object": best(walk_object, a.repeats)}
    exported = new.addon.export.export_scene(depsgraph)
    results["export"] = best(lambda: new.addon.export.export_scene(depsgraph), a.repeats)
    if a.compare:
        with tempfile.TemporaryDirectory(prefix="rowcol-export-bench-") as tmp:
            old = load_package(extract(a.compare, tmp), "rowcol_bench_old")
            before = old.addon.export.export_scene(depsgraph)
            results[f"export at {a.compare}"] = best(lambda: old.addon.export.export_scene(depsgraph), a.repeats)
        for group in ("point_lights", "sun_lights", "area_lights"):
            x, y = getattr(exported.scene, group), getattr(before.scene, group)
            for field in x.__dataclass_fields__:
                assert np.array_equal(getattr(x, field), getattr(y, field)), f"{group}.{field} differs"
        assert exported.warnings == before.warnings, "warnings differ"
        print(f"the light arrays and warnings are identical to {a.compare}'s")
    load = (load[0] + os.getloadavg()[0]) / 2
    print(f"hall, {a.lights} point lights ({len(exported.scene.point_lights)} exported), best of {a.repeats}; "
          f"load average {load:.1f} on {os.cpu_count()} cores")
    walk_wall, walk_cpu = results["walk"]
    for name, (wall, cpu) in results.items():
        own = f"   RowCol's own: wall {wall - walk_wall:6.3f} s, CPU {cpu - walk_cpu:6.3f} s" \
            if name.startswith("export") else ""
        print(f"  {name:<24} wall {wall:6.3f} s, CPU {cpu:6.3f} s{own}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
