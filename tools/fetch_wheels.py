#!/usr/bin/env python3
"""Download the wheels that blender_manifest.toml lists into ./wheels/.

The manifest is the single source of truth: every ``./wheels/<file>.whl`` entry is
parsed into (project, version, python, abi, platform tags) and fetched with

    pip download --only-binary=:all: --no-deps --implementation cp
                 --python-version X.Y --abi cpXY --platform <tag> ... <project>==<version>

``--no-deps`` because Blender ships numpy (the only dependency of embreex and
OpenEXR). Wheels already present with the recorded SHA-256 are not downloaded
again. After downloading, each file is checked against tools/wheels.sha256.

Usage: python3 tools/fetch_wheels.py [--check] [--update-hashes]
  --check          only verify that every listed wheel is present and matches its hash
  --update-hashes  (re)write tools/wheels.sha256 from the files in wheels/
Runs on any Python >= 3.11 that has pip (it only downloads, never installs).
"""

from __future__ import annotations

import argparse
import hashlib
import subprocess
import sys
import tempfile
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
MANIFEST = ROOT / "blender_manifest.toml"
WHEELS = ROOT / "wheels"
HASHES = ROOT / "tools" / "wheels.sha256"


def manifest_wheels() -> list[str]:
    with MANIFEST.open("rb") as fh:
        manifest = tomllib.load(fh)
    names = []
    for entry in manifest.get("wheels", []):
        path = Path(entry)
        if path.parent != Path("wheels") or path.suffix != ".whl":
            sys.exit(f"fetch_wheels: unexpected wheel path in manifest: {entry!r}")
        names.append(path.name)
    if not names:
        sys.exit("fetch_wheels: blender_manifest.toml lists no wheels")
    return names


def pip_args(filename: str) -> list[str]:
    """pip download arguments that select exactly ``filename``."""
    stem = filename[: -len(".whl")]
    parts = stem.split("-")
    if len(parts) != 5:  # no build tag expected for our pins
        sys.exit(f"fetch_wheels: cannot parse wheel filename {filename!r}")
    project, version, python_tag, abi_tag, platform_tag = parts
    if not python_tag.startswith("cp") or len(python_tag) < 4:
        sys.exit(f"fetch_wheels: expected a CPython wheel, got {filename!r}")
    python_version = f"{python_tag[2]}.{python_tag[3:]}"
    args = [
        "--only-binary=:all:", "--no-deps", "--implementation", "cp",
        "--python-version", python_version, "--abi", abi_tag,
    ]
    for tag in platform_tag.split("."):
        args += ["--platform", tag]
    return args + [f"{project}=={version}"]


def sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with path.open("rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def recorded_hashes() -> dict[str, str]:
    if not HASHES.exists():
        return {}
    table = {}
    for line in HASHES.read_text().splitlines():
        line = line.strip()
        if line and not line.startswith("#"):
            digest, name = line.split()
            table[name] = digest
    return table


def verify(names: list[str], hashes: dict[str, str]) -> list[str]:
    problems = []
    for name in names:
        path = WHEELS / name
        if not path.is_file():
            problems.append(f"missing: wheels/{name}")
        elif name not in hashes:
            problems.append(f"no recorded hash for {name} in {HASHES.relative_to(ROOT)}")
        elif sha256(path) != hashes[name]:
            problems.append(f"hash mismatch: wheels/{name}")
    return problems


def download(name: str) -> None:
    with tempfile.TemporaryDirectory(prefix="rowcol-wheel-") as tmp:
        cmd = [sys.executable, "-m", "pip", "download", "--disable-pip-version-check",
               "--no-input", "--quiet", "--dest", tmp, *pip_args(name)]
        print("fetch_wheels:", " ".join(cmd[3:]), flush=True)
        result = subprocess.run(cmd)
        if result.returncode != 0:
            sys.exit(f"fetch_wheels: pip download failed for {name} "
                     "(no such wheel on the index for this platform/python?)")
        got = sorted(p.name for p in Path(tmp).glob("*.whl"))
        if got != [name]:
            sys.exit(f"fetch_wheels: expected exactly {name}, pip gave {got}; "
                     "update the manifest to the file the index really has")
        WHEELS.mkdir(exist_ok=True)
        (Path(tmp) / name).replace(WHEELS / name)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true")
    parser.add_argument("--update-hashes", action="store_true")
    opts = parser.parse_args()

    names = manifest_wheels()
    hashes = recorded_hashes()

    if opts.update_hashes:
        lines = ["# sha256  wheel (written by tools/fetch_wheels.py --update-hashes)"]
        for name in names:
            lines.append(f"{sha256(WHEELS / name)}  {name}")
        HASHES.write_text("\n".join(lines) + "\n")
        print(f"fetch_wheels: wrote {HASHES.relative_to(ROOT)} ({len(names)} wheels)")
        return 0

    if not opts.check:
        for name in names:
            path = WHEELS / name
            if path.is_file() and hashes.get(name) == sha256(path):
                continue
            download(name)

    problems = verify(names, hashes)
    for problem in problems:
        print("fetch_wheels:", problem, file=sys.stderr)
    if problems:
        return 1
    print(f"fetch_wheels: {len(names)} wheels present and verified in wheels/")
    return 0


if __name__ == "__main__":
    sys.exit(main())
