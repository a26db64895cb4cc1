"""Issue 12's second prototype, MRCS with per-slice exceptions (examples/bench/prototypes/mrcs_exceptions.py):
unbiased over seeds, exact when every light is an exception, and the lights no row sees still lit.
It is not a solver of the registry (docs/benchmarks.md says why); these tests hold what the
benchmark's numbers rest on."""
import os
import sys

import numpy as np

from core.lights import LUMINANCE

from scenes import Prepared, occluded_scene

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "..", "examples", "bench", "prototypes"))
import mrcs_exceptions  # noqa: E402

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "..", "examples", "scenes"))
import hall  # noqa: E402


def rel(a, b):
    return float(np.linalg.norm(a - b) / np.linalg.norm(b))


def test_unbiased_over_seeds():
    # few rows (some lights unseen by every row: their own clusters) and few columns, so one seed is
    # noisy; the mean of the seeds converges as 1/√seeds to brute force (a bias would floor it)
    p = Prepared(occluded_scene(400, 32))
    seeds = 40
    kw = dict(rows=20, columns=30, cut_size=60, cut_error=0.05)
    runs = np.array([mrcs_exceptions.solve(p.context(s, **kw)).radiance for s in range(seeds)])
    ref = p.reference
    totals, total = runs.sum(1), ref.sum(0)
    mean, se = totals.mean(0), totals.std(0, ddof=1) / np.sqrt(seeds)
    assert np.all(np.abs(mean - total) < 4 * se + 1e-3 * total), (mean / total, se / total)
    single = np.mean([rel(r, ref) for r in runs])
    assert single > 0.03 and rel(runs.mean(0), ref) < 1.5 * single / np.sqrt(seeds), (single, rel(runs.mean(0), ref))


def test_exact_when_every_light_is_an_exception():
    # a threshold of 0 and a cut as large as the light set: every light that can reach a slice is an
    # exception there, shaded with weight 1, and the representatives left reach nothing
    p = Prepared(occluded_scene(120, 24))
    out = mrcs_exceptions.solve(p.context(1, rows=16, columns=20, cut_size=len(p.lights), cut_error=0.0))
    np.testing.assert_allclose(out.radiance, p.reference, rtol=1e-9, atol=1e-12)
    assert np.all(out.exceptions > 0)


def test_lights_no_row_sees_are_not_dropped():
    # the hall with 2000 lights and 12 rows: 6–14 % of the lights reach no sampled row and MRCS drops
    # them (measured: its mean 0.86 of brute force over 8 seeds); the prototype clusters them apart
    # and keeps the mean within its noise (1.007, standard error 0.04)
    p = Prepared(hall.build(2000, 48, 36))
    ref = p.reference @ LUMINANCE
    kw = dict(rows=12, columns=60, cut_size=200, cut_error=0.05)
    ratio = [float(np.sum(mrcs_exceptions.solve(p.context(s, **kw)).radiance @ LUMINANCE) / ref.sum())
             for s in range(8)]
    dropped = [float(np.sum(p.mrcs(12, 60, s).radiance @ LUMINANCE) / ref.sum()) for s in range(8)]
    assert abs(np.mean(ratio) - 1) < 3 * np.std(ratio, ddof=1) / np.sqrt(8) + 0.01, ratio
    assert np.mean(dropped) < np.mean(ratio) - 0.05, (dropped, ratio)
