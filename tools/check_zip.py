#!/usr/bin/env python3
"""Check what went into the extension zips built by `make extension`.

Each dist/rowcol-<version>-<platform>.zip must hold only the add-on package
(``__init__.py``, ``addon/``, ``core/``), ``blender_manifest.toml`` and
``wheels/`` -- and among the wheels exactly those of its own platform, for both
cp313 and cp311. No tests, examples, tools, caches or dot-files. Every file of the
checkout's ``addon/`` and ``core/`` (data such as ``core/ltc_ggx.npy`` too) must be in it.

Usage: python3 tools/check_zip.py dist/rowcol-0.1.0-linux_x64.zip [...]
"""

from __future__ import annotations

import re
import sys
import zipfile
from pathlib import Path

ALLOWED_TOP = {"__init__.py", "blender_manifest.toml", "addon", "core", "wheels"}
REQUIRED = {"__init__.py", "blender_manifest.toml"}
PLATFORM_WHEEL_TAG = {
    "linux_x64": re.compile(r"manylinux_\d+_\d+_x86_64"),
    "macos_arm64": re.compile(r"macosx_\d+_\d+_arm64"),
    "windows_x64": re.compile(r"win_amd64"),
}
PROJECTS = ("embreex", "openexr")
PYTHONS = ("cp313", "cp311")
FORBIDDEN_PARTS = {"__pycache__", "tests", "examples", "tools"}
ROOT = Path(__file__).resolve().parents[1]


def package_files() -> set[str]:
    """The checkout's add-on package files (``addon/``, ``core/``) as zip names; caches and dot-files
    (which the zip must not hold) left out."""
    files = (p.relative_to(ROOT) for top in ("addon", "core") for p in (ROOT / top).rglob("*") if p.is_file())
    return {f.as_posix() for f in files
            if "__pycache__" not in f.parts and f.suffix != ".pyc" and not any(x.startswith(".") for x in f.parts)}


def check(path: Path) -> list[str]:
    problems = []
    match = re.fullmatch(r"rowcol-[0-9.]+-(\w+)\.zip", path.name)
    if not match or match.group(1) not in PLATFORM_WHEEL_TAG:
        return [f"{path}: unexpected zip name"]
    platform = match.group(1)
    with zipfile.ZipFile(path) as zf:
        names = [n for n in zf.namelist() if not n.endswith("/")]
    top = {n.split("/", 1)[0] for n in names}
    for extra in sorted(top - ALLOWED_TOP):
        problems.append(f"{path.name}: unexpected top-level entry {extra!r}")
    for missing in sorted(REQUIRED - top):
        problems.append(f"{path.name}: missing {missing!r}")
    for missing in sorted(package_files() - set(names)):
        problems.append(f"{path.name}: missing the package file {missing!r}")
    for name in names:
        parts = name.split("/")
        if FORBIDDEN_PARTS & set(parts[:-1]) or any(p.startswith(".") for p in parts) \
                or name.endswith(".pyc"):
            problems.append(f"{path.name}: should not contain {name!r}")
    wheels = [n.split("/", 1)[1] for n in names if n.startswith("wheels/")]
    for wheel in wheels:
        if not PLATFORM_WHEEL_TAG[platform].search(wheel):
            problems.append(f"{path.name}: wheel for another platform: {wheel}")
    for project in PROJECTS:
        for python in PYTHONS:
            hits = [w for w in wheels
                    if w.lower().startswith(project + "-") and f"-{python}-{python}-" in w]
            if len(hits) != 1:
                problems.append(f"{path.name}: expected one {project} {python} wheel, found {hits}")
    print(f"check_zip: {path.name}: {len(names)} files, {len(wheels)} wheels"
          + ("" if problems else ", ok"))
    return problems


def main(argv: list[str]) -> int:
    if not argv:
        print(__doc__, file=sys.stderr)
        return 2
    problems = []
    for arg in argv:
        problems += check(Path(arg))
    for problem in problems:
        print("check_zip:", problem, file=sys.stderr)
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
