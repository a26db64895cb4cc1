"""LightSlice's kd-tree of slices (``lightslice.make_slices``) on the hall's gather points, and the
whole LightSlice render around it.

    .venv/bin/python examples/bench/slices_kd.py [--lights 10000] [--size 320x240] [--threads 2]
        [--repeat 2] [--slices-only] [--root PATH]

Renders the hall with LightSlice's default settings (``RenderSettings(solver="LIGHTSLICE")``),
timing ``make_slices`` inside it with ``time.process_time`` (CPU of the whole process: the call
runs on the render's thread alone) and the whole ``render`` call the same way; prints those, the
shadow rays and a hash of the image (equal hashes: bit-identical images). With ``--slices-only``
the render stops where ``make_slices`` returns and the call is timed ``--repeat`` times on the
same features. ``--root`` imports ``core`` from another checkout (a worktree of the commit
before, to time both side by side with one script).
"""
from __future__ import annotations

import argparse
import hashlib
import os
import sys
import time


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--lights", type=int, default=10000)
    ap.add_argument("--size", default="320x240")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--slices-only", action="store_true")
    ap.add_argument("--root", default=None)
    a = ap.parse_args(argv)
    if a.root:  # that checkout's common.py puts it (and its scenes) first on sys.path
        sys.path.insert(0, os.path.join(a.root, "examples", "bench"))
    from common import RenderSettings  # noqa: F401  (puts the repository and examples/scenes on sys.path)

    # isort: split

    from core import lightslice
    from core.render import render

    import hall  # noqa: I001

    width, height = (int(v) for v in a.size.split("x"))
    scene = hall.build(n_lights=a.lights, width=width, height=height)
    original = lightslice.make_slices
    spent, grabbed = [], {}

    class Stop(Exception):
        pass

    def timed(features, n_slices):
        t = time.process_time()
        out = original(features, n_slices)
        spent.append(time.process_time() - t)
        grabbed.update(features=features, n_slices=n_slices, labels=out)
        if a.slices_only:
            raise Stop
        return out

    lightslice.make_slices = timed
    t = time.process_time()
    try:
        out = render(scene, RenderSettings(solver="LIGHTSLICE", threads=a.threads))
    except Stop:
        out = None
    total = time.process_time() - t
    lightslice.make_slices = original
    f = grabbed["features"]
    print(f"core from {lightslice.__file__}")
    print(f"hall {a.lights} lights {a.size}: {len(f)} gather points, {grabbed['n_slices']} slices")
    if out is None:
        for _ in range(a.repeat - 1):
            t = time.process_time()
            labels = original(f, grabbed["n_slices"])
            spent.append(time.process_time() - t)
            assert (labels == grabbed["labels"]).all()
        print("make_slices CPU s: " + ", ".join(f"{s:.3f}" for s in spent))
        print(f"labels sha1 {hashlib.sha1(grabbed['labels'].tobytes()).hexdigest()[:16]}")
        return
    st = out.stats
    print(f"make_slices CPU {spent[0]:.3f} s; whole render CPU {total:.2f} s; {st.rays_cast / 1e6:.1f} M rays; "
          f"image sha1 {hashlib.sha1(out.combined.tobytes()).hexdigest()[:16]}")
    print("phases (wall): " + st.phase_breakdown())


if __name__ == "__main__":
    main()
