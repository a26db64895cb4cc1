"""LightSlice's per-slice work on the hall, the exact rounds over all lights against the sampled
refinement over the slice's own lights (core/lightslice.py), on the same slices.

    .venv/bin/python examples/bench/slice_refine.py [--lights 100000] [--size 160x120] [--slices 6]
        [--threads 1]

Renders the hall with LightSlice's default settings up to its global clustering (rows and
clusters as in a render), then times ``--slices`` slices both ways with ``time.process_time``
(CPU: less moved by other processes' load than wall time):

- **exact rounds** (the refinement before issue 14's session 6): the slice's columns of ρ for
  every light, ``clustering.split_in_rounds`` over the lights they see (with the exact local
  cost before and after, which it reported), ``keep_unseen`` and ``mrcs.representatives`` over
  all n lights;
- **sampled**: ``rows_seen``'s bits, ``local_columns`` of the lights the rows see, ``refine``
  and ``slice_representatives`` (what ``lightslice.solve`` runs).

For each it prints the CPU seconds per slice by step and the exact local cost of the refined
clusters on the slice's rows (``clustering.total_cost``: the quantity both minimise), and the
process's peak RSS.
"""
from __future__ import annotations

import argparse
import resource
import sys
import time

import numpy as np

from common import RenderSettings  # noqa: F401  (puts the repository and examples/scenes on sys.path)

# isort: split

from core import clustering, lightslice, mrcs  # noqa: E402
from core.render import render  # noqa: E402

import hall  # noqa: E402


class _Captured(Exception):
    pass


def capture(n_lights: int, width: int, height: int, threads: int) -> dict:
    """The per-slice loop's inputs of ``lightslice.solve``, taken where its global clustering returns."""
    grabbed = {}
    original = lightslice.global_clustering

    def grab(*args, **kwargs):
        out = original(*args, **kwargs)
        f = sys._getframe(1).f_locals
        grabbed.update(rho=f["rho"], norms=f["norms"], near=f["near"], rows=f["rows"], candidates=f["candidates"],
                       glabels=out[0], light_sums=f["light_sums"])
        raise _Captured

    lightslice.global_clustering = grab
    try:
        render(hall.build(n_lights=n_lights, width=width, height=height),
               RenderSettings(solver="LIGHTSLICE", threads=threads))
    except _Captured:
        pass
    finally:
        lightslice.global_clustering = original
    return grabbed


def exact_rounds(g, s, budget, rng, t):
    """The refinement before session 6: every light's columns, split_in_rounds, keep_unseen."""
    n = len(g["candidates"])
    local = np.take(g["rho"].reshape(n, len(g["rows"]), 3), g["near"][s], axis=1).reshape(n, -1)
    t.tick("columns")
    norms = clustering.column_norms(local)
    seen = np.flatnonzero((norms > 0) & (g["glabels"] >= 0))
    lab = np.full(n, -1, np.int64)
    start = np.unique(g["glabels"][seen], return_inverse=True)[1].ravel()
    rho_seen = np.take(local, seen, axis=0)
    clustering.total_cost(rho_seen, start, norms[seen])  # the old refine reported its cost before and after
    lab[seen] = clustering.split_in_rounds(rho_seen, norms[seen], start, budget, rng)
    cost = clustering.total_cost(rho_seen, lab[seen], norms[seen])
    t.tick("refine")
    lab, p = lightslice.keep_unseen(lab, norms, g["glabels"], g["norms"])
    chosen, weight = mrcs.representatives(g["candidates"], lab, p, rng)
    t.tick("representatives")
    return cost, len(seen)


def sampled(g, s, budget, rng, t, bits, spread):
    """What lightslice.solve runs per slice."""
    mine = lightslice.seen_by(bits, g["near"][s], len(g["candidates"]))
    local = lightslice.local_columns(g["rho"], mine, g["near"][s])
    t.tick("columns")
    sub, lnorm, _, _ = lightslice.refine(local, g["glabels"][mine], budget, rng)
    t.tick("refine")
    ok = sub >= 0
    cost = clustering.total_cost(local[ok], sub[ok], lnorm[ok])
    t.skip()
    lightslice.slice_representatives(mine, sub, lnorm, g["glabels"], g["norms"], spread, rng)
    t.tick("representatives")
    return cost, int(ok.sum())


class Ticks:
    """CPU seconds per named step (``skip``: not counted, e.g. the exact cost computed for the report)."""

    def __init__(self):
        self.seconds, self.last = {}, time.process_time()

    def tick(self, name):
        now = time.process_time()
        self.seconds[name] = self.seconds.get(name, 0.0) + now - self.last
        self.last = now

    def skip(self):
        self.last = time.process_time()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--lights", type=int, default=100_000)
    ap.add_argument("--size", default="160x120")
    ap.add_argument("--slices", type=int, default=6, help="slices timed (the first ones)")
    ap.add_argument("--threads", type=int, default=1)
    a = ap.parse_args(argv)
    w, h = (int(v) for v in a.size.lower().split("x"))
    c = time.process_time()
    g = capture(a.lights, w, h, a.threads)
    budget = RenderSettings().slice_columns
    print(f"hall {a.lights} lights {w}x{h}: rows and global clustering {time.process_time() - c:.1f} s CPU, "
          f"{len(g['rows'])} slices, {len(g['candidates'])} lights some row sees")
    c = time.process_time()
    bits = lightslice.rows_seen(g["rho"], len(g["rows"]))
    spread = lightslice.GlobalClusters(g["glabels"], g["norms"])
    once = time.process_time() - c
    for name in ("exact rounds", "sampled"):
        t, costs, seen = Ticks(), [], []
        for s in range(min(a.slices, len(g["rows"]))):
            rng = np.random.default_rng(s)
            t.skip()
            cost, k = (exact_rounds(g, s, budget, rng, t) if name == "exact rounds"
                       else sampled(g, s, budget, rng, t, bits, spread))
            costs.append(cost)
            seen.append(k)
        per = {k: v / len(costs) for k, v in t.seconds.items()}
        print(f"{name:>13}: {sum(per.values()):.3f} s CPU per slice (" +
              ", ".join(f"{k} {v:.3f}" for k, v in per.items()) + f"); local cost after Σ {sum(costs):.4g}; "
              f"lights seen per slice {np.mean(seen):.0f}"
              + (f"; once per solve {once:.2f} s" if name == "sampled" else ""), flush=True)
    print(f"peak RSS {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20:.2f} GB")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
