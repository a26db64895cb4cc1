"""Issue 14's numba prototype: the whole solver path with G, the skip mask and the ray set-up in
compiled loops, against embreex and against the numpy path, on the ray probe's blocks.

    .venv-numba/bin/python examples/bench/prototypes/numba_ray_path.py [--rays 4000000] [--threads 1,2]
        [--repeats 3] [--scenes hall,trees] [--check-only] [--stages]

A measurement, not a product path: ``core/`` and the tests never import this file, and numba is
not a RowCol dependency. Without numba it says so and exits (status 0). Run it from a venv with
the pinned requirements plus numba (numba 0.68.1 accepts numpy < 2.6, so bpy's numpy 2.5.5).

Kernels (``@njit(nogil=True, cache=False, error_model="numpy")``, float32 throughout, the same
operations in the same order as ``core.matrix``'s numpy passes, so the same bits; the loops over
the lights are branch-free with unit stride, so LLVM vectorises them):

- ``g_kernel``: G and the toward-light vectors (wx, wy, wz, d²) of a (b, l) block of receivers ×
  omni, oriented (one- or two-sided, d² clamp) and directional lights — ``geometry_term`` without
  the exact factor, spot cones and soft spheres (blocks with a spot cone or a soft sphere take the
  numpy ``geometry_term``);
- ``rays_kernel``: the skip mask (G > 0) and each kept element's ray (origin offset by δ along
  the offset normal, unit direction toward the light from that origin, tfar shortened by 2δ, FAR
  for directional lights) — ``shadow_rays``;
- ``fused_kernel``: both in one loop, where G is final in it (no analytic emitter's sample in the
  block: the hall), so each element is read once and its ray written at once.

Blocks with analytic emitters (the trees' sky and sun) run ``g_kernel``, then the numpy exact
factor (``matrix._finish_geometry_term``, whose D_e sums over the emitters' samples take their G
from ``g_kernel`` too, through ``matrix.geometry_term`` replaced for the numba runs), then
``rays_kernel``. ``numba_evaluate`` is ``matrix.evaluate``'s block loop with these (each block one
unit of ``RayTracer.map_ordered`` on the ray threads and the calling thread, the rays traced in
the unit's thread, occluded elements zeroed in numpy); the kernels write into preallocated
buffers of each thread.

It prints the compile time of the first calls, then checks, on made-up blocks of every kind the
kernels cover and on every block of the probe, that the numba path gives the numpy path's G,
vectors, element indices and rays (the largest absolute difference, the counts of differing
values and bit patterns; the run stops if the indices differ). Then it measures, like
``examples/bench/rays.py``, embreex alone, ``matrix.evaluate`` (numpy), ``numba_evaluate`` and
``numba_evaluate`` with G's outputs in each thread's own memory (``numba+reuse``: possible only
where nothing holds a block once the next starts, as with the probe's consumer) at each thread
count in the same process, the least wall and the least process CPU time of --repeats runs each.
ratio = embreex's time over the path's (1 = no overhead). --stages: first each stage's thread CPU
over the blocks in one thread (numpy G, mask, set-up; numba G + mask + rays; Embree; zeroing; the
page faults of fresh outputs). Writes out/bench/numba_ray_path.csv.
"""
from __future__ import annotations

import argparse
import os
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
from common import OUT, write_csv  # noqa: E402  (first: the paths)

# isort: split

from core import matrix  # noqa: E402
from core.lights import DIRECTIONAL, NO_SPOT, ORIENTED, LightSet  # noqa: E402
from core.render import clean_geometry  # noqa: E402
from core.visibility import RayTracer  # noqa: E402

# isort: split

import rays as probe  # noqa: E402  (examples/bench/rays.py: scenes, blocks, embreex runs)

_t0 = time.perf_counter()
try:
    import numba
    from numba import njit
except ImportError:  # the prototype needs numba; RowCol does not
    numba = None
IMPORT_SECONDS = time.perf_counter() - _t0

if numba is not None:
    F0, F1, TINY, FAR = np.float32(0), np.float32(1), np.float32(1e-30), matrix.FAR

    @njit(nogil=True, cache=False, error_model="numpy")
    def _element_g(px, py, pz, nx, ny, nz, lx, ly, lz, pf, any_oriented, mnx, my, mz, two_sided, not_oriented,
                   d2_floor):
        """(G, wx, wy, wz, d²) of one element: ``geometry_term``'s numpy steps in its order."""
        x = lx - px * pf  # p·1 = p exactly, p·0 = ±0: the numpy path's lp − p·positional
        y = ly - py * pf
        z = lz - pz * pf
        d2 = x * x
        d2 = d2 + y * y
        d2 = d2 + z * z
        fl = d2 if (d2 >= TINY or d2 != d2) else TINY  # np.maximum(d2, 1e-30), NaN kept
        inv = F1 / np.sqrt(fl)
        g = x * nx
        g = g + y * ny
        g = g + z * nz
        if g < F0:  # np.maximum(g, 0): −0 and NaN kept
            g = F0
        g = g * inv
        if any_oriented:
            c = x * mnx
            c = c - y * my
            c = c - z * mz
            c = c * inv
            if two_sided:
                c = abs(c)
            c = c + not_oriented
            if c < F0:
                c = F0
            g = g * c
        fl2 = d2 if (d2 >= d2_floor or d2 != d2) else d2_floor
        g = g / fl2
        if not np.isfinite(g):
            g = F0
        return g, x, y, z, d2

    @njit(nogil=True, cache=False, error_model="numpy")
    def _g_row(r, position, normal, lp, pf, any_oriented, mn, two_sided, not_oriented, d2_floor, g, wx, wy, wz, d2):
        """Receiver r's row of G and vectors; the light arrays are rows (lp, mn (3, l)), so the loop
        over the lights reads them with unit stride and is vectorised (one loop per value of
        any_oriented, the test out of the loop)."""
        px, py, pz = position[r, 0], position[r, 1], position[r, 2]
        nx, ny, nz = normal[r, 0], normal[r, 1], normal[r, 2]
        lx, ly, lz, mx, my, mz = lp[0], lp[1], lp[2], mn[0], mn[1], mn[2]
        gr, xr, yr, zr, dr = g[r], wx[r], wy[r], wz[r], d2[r]
        if any_oriented:
            for j in range(len(lx)):
                gr[j], xr[j], yr[j], zr[j], dr[j] = _element_g(px, py, pz, nx, ny, nz, lx[j], ly[j], lz[j], pf[j],
                                                               True, mx[j], my[j], mz[j], two_sided[j],
                                                               not_oriented[j], d2_floor[j])
        else:
            for j in range(len(lx)):
                gr[j], xr[j], yr[j], zr[j], dr[j] = _element_g(px, py, pz, nx, ny, nz, lx[j], ly[j], lz[j], pf[j],
                                                               False, F0, F0, F0, False, F0, d2_floor[j])

    @njit(nogil=True, cache=False, error_model="numpy")
    def g_kernel(position, normal, lp, pf, any_oriented, mn, two_sided, not_oriented, d2_floor, g, wx, wy, wz, d2):
        """G and the vectors of a (b, l) block into g, wx, wy, wz, d2 (b, l) float32."""
        for r in range(g.shape[0]):
            _g_row(r, position, normal, lp, pf, any_oriented, mn, two_sided, not_oriented, d2_floor, g, wx, wy, wz, d2)

    @njit(nogil=True, cache=False, error_model="numpy")
    def _row_rays(r, k, g, wx, wy, wz, position, offset_normal, pf, delta, two_delta, idx, origin, direction, tfar):
        """Append at k the rays of receiver r's elements with G > 0 (``shadow_rays``'s numpy steps
        in its order): every light's ray written at k + j with unit stride (vectorised), then,
        where some G is 0, the kept ones moved down over the others (branch-free) and the row's
        origins written. Needs room for l rays at k. Returns the new k."""
        gr, xr, yr, zr = g[r], wx[r], wy[r], wz[r]
        n = len(gr)
        ox, oy, oz = offset_normal[r, 0] * delta, offset_normal[r, 1] * delta, offset_normal[r, 2] * delta
        d0, d1, d2, tf, ix = direction[0, k:k + n], direction[1, k:k + n], direction[2, k:k + n], tfar[k:k + n], \
            idx[k:k + n]
        m = 0
        for j in range(n):
            p = pf[j]
            dx = xr[j] - ox * p
            dy = yr[j] - oy * p
            dz = zr[j] - oz * p
            d = dx * dx
            d = d + dy * dy
            d = d + dz * dz
            d = np.sqrt(d)
            t = d if (d >= TINY or d != d) else TINY
            d0[j] = dx / t
            d1[j] = dy / t
            d2[j] = dz / t
            d = FAR if p == F0 else d
            d = d - two_delta
            tf[j] = d if (d >= F0 or d != d) else F0
            m += 1 if gr[j] > F0 else 0
        base = r * n
        if m == n:
            for j in range(n):
                ix[j] = base + j
        else:
            w = 0
            for j in range(n):
                d0[w], d1[w], d2[w], tf[w] = d0[j], d1[j], d2[j], tf[j]
                ix[w] = base + j
                w += 1 if gr[j] > F0 else 0
        origin[0, k:k + m] = position[r, 0] + ox
        origin[1, k:k + m] = position[r, 1] + oy
        origin[2, k:k + m] = position[r, 2] + oz
        return k + m

    @njit(nogil=True, cache=False, error_model="numpy")
    def rays_kernel(g, wx, wy, wz, position, offset_normal, pf, delta, two_delta, idx, origin, direction, tfar):
        """The skip mask and the rays of a block's elements with G > 0: idx (k,) their flat
        indices, origin and direction (3, ≥ b·l), tfar (≥ b·l,). Returns k."""
        k = 0
        for r in range(g.shape[0]):
            k = _row_rays(r, k, g, wx, wy, wz, position, offset_normal, pf, delta, two_delta, idx, origin, direction,
                          tfar)
        return k

    @njit(nogil=True, cache=False, error_model="numpy")
    def fused_kernel(position, normal, offset_normal, lp, pf, any_oriented, mn, two_sided, not_oriented, d2_floor,
                     delta, two_delta, g, wx, wy, wz, d2, idx, origin, direction, tfar):
        """``g_kernel`` and ``rays_kernel`` receiver by receiver (G final: no exact factor), each
        row's rays built while its G and vectors are in L1. Returns k."""
        k = 0
        for r in range(g.shape[0]):
            _g_row(r, position, normal, lp, pf, any_oriented, mn, two_sided, not_oriented, d2_floor, g, wx, wy, wz, d2)
            k = _row_rays(r, k, g, wx, wy, wz, position, offset_normal, pf, delta, two_delta, idx, origin, direction,
                          tfar)
        return k


_scratch = threading.local()
_numpy_geometry_term = matrix.geometry_term


def _buffers(size: int):
    """This thread's ray buffers for up to ``size`` rays: idx (size,) int64, origin, direction
    (3, size), tfar (size,) float32, grown when too small."""
    buf = getattr(_scratch, "rays", None)
    if buf is None or len(buf[0]) < size:
        buf = (np.empty(size, np.int64), np.empty((3, size), np.float32), np.empty((3, size), np.float32),
               np.empty(size, np.float32))
        _scratch.rays = buf
    return buf


def _light_arrays(lights: LightSet):
    """The per-light inputs of the kernels (l,) / (l, 3) float32, as ``geometry_term`` derives them."""
    is_dir = lights.kind == DIRECTIONAL
    oriented = lights.kind == ORIENTED
    m = lights.normal * oriented[:, None]
    mn = np.ascontiguousarray(np.stack([-m[:, 0], m[:, 1], m[:, 2]]), np.float32)  # rows: unit-stride loops
    return dict(lp=np.ascontiguousarray(lights.position.T, np.float32), pf=(~is_dir).astype(np.float32),
                any_oriented=bool(np.any(oriented)), mn=mn, two_sided=np.ascontiguousarray(lights.two_sided, np.bool_),
                not_oriented=(~oriented).astype(np.float32),
                d2_floor=np.maximum(lights.d2_min, np.float32(1e-30)).astype(np.float32))


def _kernel_ok(lights: LightSet, spot: bool) -> bool:
    """The kernels cover the block: no soft sphere, and no spot cone unless cones are off."""
    return not np.any(lights.soft_r2 > 0) and not (spot and np.any(lights.spot_cos > NO_SPOT))


def numba_geometry_term(position, normal, lights: LightSet, exact: bool = True, spot: bool = True, glossy=None,
                        reuse: bool = False):
    """``matrix.geometry_term`` with G and the vectors from ``g_kernel`` where it covers the lights
    (the numpy one elsewhere): the same (G, Segments), the exact factor applied in numpy."""
    if not _kernel_ok(lights, spot):
        return _numpy_geometry_term(position, normal, lights, exact, spot, glossy)
    position = np.ascontiguousarray(position, np.float32)
    normal = np.ascontiguousarray(normal, np.float32)
    wx, wy, wz, d2, g = _outputs(len(position), len(lights), reuse)
    g_kernel(position, normal, g=g, wx=wx, wy=wy, wz=wz, d2=d2, **_light_arrays(lights))
    seg = matrix.Segments(wx, wy, wz, d2, lights.kind == DIRECTIONAL)
    return matrix._finish_geometry_term(position, normal, lights, g, seg, exact, glossy, (), None)


def _outputs(b: int, n: int, reuse: bool):
    """G's five (b, n) float32 outputs (wx, wy, wz, d2, g): fresh, as ``geometry_term`` allocates
    them, or (reuse) this thread's, the same memory for every block (only where nothing holds a
    block's G after the next one starts, as here with a consumer that does nothing)."""
    if not reuse:
        return np.empty((5, b, n), np.float32)
    buf = getattr(_scratch, "outputs", None)
    if buf is None or buf.size < 5 * b * n:
        buf = _scratch.outputs = np.empty(5 * b * n, np.float32)
    return buf[:5 * b * n].reshape(5, b, n)


def numba_geometry_and_rays(position, normal, offset_normal, lights: LightSet, delta: float, glossy=None,
                            reuse: bool = False):
    """(G, Segments, idx or None (every element), (origins (k, 3), directions (k, 3), tfar (k,)))
    of a block, as the numpy path's ``geometry_term``, G > 0 and ``shadow_rays`` give them.
    reuse: G's outputs in this thread's buffer (``_outputs``), not fresh memory."""
    b, n = len(position), len(lights)
    idx, origin, direction, tfar = _buffers(b * n)
    position = np.ascontiguousarray(position, np.float32)
    offset_normal = np.ascontiguousarray(offset_normal, np.float32)
    pf = (lights.kind != DIRECTIONAL).astype(np.float32)
    d, two_d = np.float32(delta), np.float32(2 * delta)
    scaled = lights.emitters is not None and bool(np.any(lights.emitter >= 0))
    if _kernel_ok(lights, True) and not scaled:  # G final in the loop: one pass
        normal = np.ascontiguousarray(normal, np.float32)
        wx, wy, wz, d2, g = _outputs(b, n, reuse)
        k = fused_kernel(position, normal, offset_normal, delta=d, two_delta=two_d, g=g, wx=wx, wy=wy, wz=wz, d2=d2,
                         idx=idx, origin=origin, direction=direction, tfar=tfar, **_light_arrays(lights))
        seg = matrix.Segments(wx, wy, wz, d2, lights.kind == DIRECTIONAL)
    else:
        g, seg = numba_geometry_term(position, normal, lights, glossy=glossy, reuse=reuse)
        k = rays_kernel(g, *seg.w, position, offset_normal, pf, d, two_d, idx, origin, direction, tfar)
    return g, seg, (None if k == g.size else idx[:k]), (origin[:, :k].T, direction[:, :k].T, tfar[:k])


@contextmanager
def numba_sample_g():
    """``matrix.geometry_term`` replaced by ``numba_geometry_term`` (the exact factor's D_e sums
    call it for the emitters' samples)."""
    matrix.geometry_term = numba_geometry_term
    try:
        yield
    finally:
        matrix.geometry_term = _numpy_geometry_term


def numba_evaluate(gp, tasks, tracer, delta: float, consume, reuse: bool = False):
    """``matrix.evaluate`` (shade None, raw False, no stats) with the numba kernels per block;
    reuse: G's outputs in each thread's own buffer (``_outputs``)."""
    plan = []
    for t, (gather, lights) in enumerate(tasks):
        gather = np.arange(len(gp)) if gather is None else np.asarray(gather, np.int64)
        size = matrix.BLOCK_ELEMENTS if lights.ratio is None else max(matrix.BLOCK_ELEMENTS, len(lights))
        if len(gather) and len(lights):
            plan += [(t, gather[gs], ls) for gs, ls in matrix.block_plan(len(gather), len(lights), size)]

    def block(item):
        t, gi, ls = item
        lights = tasks[t][1].subset(ls)
        g, seg, idx, rays = numba_geometry_and_rays(gp.position[gi], gp.normal[gi], gp.offset_normal[gi], lights,
                                                    delta, matrix.block_glossy(gp, gi, lights), reuse)
        blocked = tracer.occluded_here(*rays)
        if idx is None:
            np.multiply(g, ~blocked.reshape(g.shape), out=g)
        else:
            g.reshape(-1)[idx[blocked]] = 0.0
        return t, gi, ls, g, seg

    with numba_sample_g():
        for args in tracer.map_ordered(block, plan, tracer.threads + matrix.PIPELINE_DEPTH):
            consume(*args)


def run_numba(gp, tasks, tracer, delta, reuse=False):
    count = [0]

    def consume(t, gi, ls, gv, seg):
        count[0] += 1

    numba_evaluate(gp, tasks, tracer, delta, consume, reuse)
    return count[0]


def check(gp, tasks, delta):
    """Compare the numba path with the numpy path on every block: {quantity: (max |difference|,
    differing values, differing bit patterns, values)}. Raises if the element indices differ."""
    out = {}

    def note(name, got, want):
        a, w = (np.ascontiguousarray(x).view(np.int32) for x in (got, want))
        bits = int(np.count_nonzero(a != w))
        got, want = np.asarray(got, np.float64), np.asarray(want, np.float64)
        same = (got == want) | (np.isnan(got) & np.isnan(want))
        diff = np.abs(got - want)[~same]
        m, c, b, n = out.get(name, (0.0, 0, 0, 0))
        out[name] = (max(m, float(diff.max()) if diff.size else 0.0), c + int(diff.size), b + bits, n + got.size)

    for gi, ls in tasks:
        pos, nrm, off = gp.position[gi], gp.normal[gi], gp.offset_normal[gi]
        g_ref, seg_ref = _numpy_geometry_term(pos, nrm, ls, glossy=matrix.block_glossy(gp, gi, ls))
        positive = g_ref.reshape(-1) > 0
        idx_ref = np.flatnonzero(positive) if np.count_nonzero(positive) < g_ref.size else None
        rays_ref = [np.array(r) for r in matrix.shadow_rays(pos, off, seg_ref, idx_ref, delta)]
        with numba_sample_g():
            g, seg, idx, rays = numba_geometry_and_rays(pos, nrm, off, ls, delta, matrix.block_glossy(gp, gi, ls))
        if (idx is None) != (idx_ref is None) or (idx is not None and not np.array_equal(idx, idx_ref)):
            raise SystemExit("numba and numpy select different elements")
        for name, got, want in (("G", g, g_ref), ("wx", seg.w[0], seg_ref.w[0]), ("wy", seg.w[1], seg_ref.w[1]),
                                ("wz", seg.w[2], seg_ref.w[2]), ("d2", seg.d2, seg_ref.d2),
                                ("origin", rays[0], rays_ref[0]), ("direction", rays[1], rays_ref[1]),
                                ("tfar", rays[2], rays_ref[2])):
            note(name, got, want)
    return out


def check_kinds(delta=1e-3):
    """``check`` on made-up blocks that hold every kind the kernels cover (omni, oriented one- and
    two-sided with a d² clamp, directional), a light on a receiver (d² = 0) and receivers that
    see no light: {quantity: (max |difference|, differing values, differing bit patterns, values)}."""
    rng = np.random.default_rng(5)
    b, n = 300, 1700
    position = rng.uniform(-3, 3, (b, 3)).astype(np.float32)
    normal = rng.normal(size=(b, 3))
    normal = (normal / np.linalg.norm(normal, axis=1, keepdims=True)).astype(np.float32)
    kind = rng.choice([0, ORIENTED, DIRECTIONAL], n).astype(np.int8)
    lpos = rng.uniform(-4, 4, (n, 3))
    direction = rng.normal(size=(n, 3))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    lpos[kind == DIRECTIONAL] = direction[kind == DIRECTIONAL]
    lpos[0], kind[0] = position[0], 0
    position[1:4], normal[1:4] = (0, 0, -20), (0, 0, -1)
    lights = LightSet.make(kind, lpos, rng.uniform(0, 5, (n, 3)), normal=direction,
                           d2_min=np.where(kind == ORIENTED, rng.uniform(0, 0.5, n), 0),
                           two_sided=(kind == ORIENTED) & (rng.random(n) < 0.5))
    gp = type("GP", (), dict(position=position, normal=normal,
                             offset_normal=np.where(rng.random((b, 1)) < 0.5, normal, -normal).astype(np.float32),
                             glossy=None))()
    out = {}
    kinds = (kind != ORIENTED, kind == 0, kind == DIRECTIONAL)
    subsets = [lights] + [lights.subset(np.flatnonzero(keep)) for keep in kinds]
    for sub in subsets:
        for q, v in check(gp, [(np.arange(b), sub)], delta).items():
            m, c, bits, total = out.get(q, (0.0, 0, 0, 0))
            out[q] = (max(m, v[0]), c + v[1], bits + v[2], total + v[3])
    return out


def stages(gp, tasks, tracer, delta, repeats):
    """Thread CPU seconds of each stage over the probe's blocks, run in this thread, the fastest of
    ``repeats`` passes each: the numpy path's G (with the exact factor), skip mask and ray set-up;
    the numba path's G + mask + rays, with fresh and with reused outputs; Embree; the zeroing of
    occluded elements; and the page faults of G's fresh (5, b, l) outputs alone (a fresh array
    written once, less the same writes into a reused one)."""
    clock = time.thread_time
    pre = [(gp.position[gi], gp.normal[gi], gp.offset_normal[gi], ls, matrix.block_glossy(gp, gi, ls))
           for gi, ls in tasks]

    def numpy_path(spent):
        for pos, nrm, off, ls, glossy in pre:
            t0 = clock()
            g, seg = _numpy_geometry_term(pos, nrm, ls, glossy=glossy)
            t1 = clock()
            positive = g.reshape(-1) > 0
            idx = np.flatnonzero(positive) if np.count_nonzero(positive) < g.size else None
            t2 = clock()
            rays = matrix.shadow_rays(pos, off, seg, idx, delta)
            t3 = clock()
            blocked = tracer.occluded_here(*rays)
            t4 = clock()
            if idx is None:
                np.multiply(g, ~blocked.reshape(g.shape), out=g)
            else:
                g.reshape(-1)[idx[blocked]] = 0.0
            t5 = clock()
            for k, v in zip(("numpy G", "numpy mask", "numpy ray set-up", "Embree", "zeroing"),
                            (t1 - t0, t2 - t1, t3 - t2, t4 - t3, t5 - t4)):
                spent[k] = spent.get(k, 0.0) + v

    def numba_path(spent, reuse):
        with numba_sample_g():
            for pos, nrm, off, ls, glossy in pre:
                t0 = clock()
                numba_geometry_and_rays(pos, nrm, off, ls, delta, glossy, reuse)
                key = "numba G + mask + rays" + (", reused outputs" if reuse else "")
                spent[key] = spent.get(key, 0.0) + clock() - t0

    def pages(spent):
        for pos, nrm, off, ls, glossy in pre:
            reused = _outputs(len(pos), len(ls), True)
            t0 = clock()
            reused.fill(1)
            t1 = clock()
            np.empty((5, len(pos), len(ls)), np.float32).fill(1)
            spent["fresh output pages"] = spent.get("fresh output pages", 0.0) + (clock() - t1) - (t1 - t0)

    best = {}
    for _ in range(repeats):
        for fn in (numpy_path, lambda s: numba_path(s, False), lambda s: numba_path(s, True), pages):
            spent = {}
            fn(spent)
            for k, v in spent.items():
                best[k] = min(best.get(k, np.inf), v)
    return best


def compile_all():
    """Compile every kernel by calling it on a tiny block: {kernel: first-call seconds}."""
    rng = np.random.default_rng(0)
    pos = rng.uniform(-1, 1, (2, 3)).astype(np.float32)
    nrm = np.tile(np.float32([0, 0, 1]), (2, 1))
    ls = LightSet.make(np.array([0, 1, 2], np.int8), rng.uniform(-1, 1, (3, 3)), np.ones((3, 3)),
                       normal=np.tile([0, 0, -1.0], (3, 1)))
    arrays = _light_arrays(ls)
    g, wx, wy, wz, d2 = np.empty((5, 2, 3), np.float32)
    idx, origin, direction, tfar = _buffers(6)
    d, two_d = np.float32(1e-3), np.float32(2e-3)
    times = {}
    for name, call in (("g_kernel", lambda: g_kernel(pos, nrm, g=g, wx=wx, wy=wy, wz=wz, d2=d2, **arrays)),
                       ("rays_kernel", lambda: rays_kernel(g, wx, wy, wz, pos, nrm, arrays["pf"], d, two_d, idx, origin,
                                                           direction, tfar)),
                       ("fused_kernel", lambda: fused_kernel(pos, nrm, nrm, delta=d, two_delta=two_d, g=g, wx=wx, wy=wy,
                                                             wz=wz, d2=d2, idx=idx, origin=origin, direction=direction,
                                                             tfar=tfar, **arrays))):
        t0 = time.perf_counter()
        call()
        times[name] = time.perf_counter() - t0
    return times


def measure(name, width, height, n_rays, thread_counts, repeats, check_only, with_stages):
    scene, lights = probe.scene_and_lights(name, width, height)
    gp, tasks, o, d, t, sizes, delta = probe.shadow_rays(scene, lights, n_rays)
    n = len(o)
    keep = clean_geometry(scene, [])
    shadow_tris = scene.triangles[keep[scene.casts_shadow[keep]]]
    elements = sum(len(gi) * len(ls) for gi, ls in tasks)
    print(f"{name}: {len(shadow_tris)} triangles, {len(lights)} lights, {n / 1e6:.2f} M rays, "
          f"{elements / 1e6:.2f} M elements in {len(sizes)} blocks")
    for q, (m, c, bits, total) in check(gp, tasks, delta).items():
        print(f"  {q:<10} max |numba - numpy| {m:.3g}, {c} of {total} values differ, {bits} bit patterns")
    if check_only:
        return []
    rows = []
    if with_stages:
        tracer = RayTracer(scene.vertices, shadow_tris, threads=1)
        try:
            probe.run_embreex(tracer.scene, o[:1024], d[:1024], t[:1024])
            best = stages(gp, tasks, tracer, delta, repeats)
        finally:
            tracer.close()
        print(f"{name}: stages in one thread (thread CPU, fastest of {repeats}):")
        for k, v in best.items():
            per = f"{v / elements * 1e9:.1f} ns/element" if k != "Embree" else f"{v / n * 1e9:.1f} ns/ray"
            print(f"  {k:<36}{v:8.3f} s  {per:>18}  {v / n * 1e9:6.1f} ns/ray")
            rows.append(dict(scene=name, rays=n, threads=1, method=f"stage: {k}", seconds="", mrays_per_s="",
                             ratio="", cpu_seconds=round(v, 4), cpu_ratio="", load=round(os.getloadavg()[0], 1)))
    for threads in thread_counts:
        tracer = RayTracer(scene.vertices, shadow_tris, threads=threads)
        pool = ThreadPoolExecutor(threads) if threads > 1 else None
        try:
            probe.run_embreex(tracer.scene, o[:1024], d[:1024], t[:1024])
            sec_e, cpu_e, _ = probe.best_of(repeats, lambda: probe.run_embreex(tracer.scene, o, d, t, pool))
            sec_v, cpu_v, _ = probe.best_of(repeats, lambda: probe.run_evaluate(gp, tasks, tracer, delta))
            sec_n, cpu_n, _ = probe.best_of(repeats, lambda: run_numba(gp, tasks, tracer, delta))
            sec_r, cpu_r, _ = probe.best_of(repeats, lambda: run_numba(gp, tasks, tracer, delta, True))
        finally:
            tracer.close()
            if pool is not None:
                pool.shutdown()
        for method, sec, cpu in (("embreex", sec_e, cpu_e), ("evaluate", sec_v, cpu_v), ("numba", sec_n, cpu_n),
                                 ("numba+reuse", sec_r, cpu_r)):
            rows.append(dict(scene=name, rays=n, threads=threads, method=method, seconds=round(sec, 4),
                             mrays_per_s=round(n / sec / 1e6, 3), ratio=round(sec_e / sec, 3),
                             cpu_seconds=round(cpu, 4), cpu_ratio=round(cpu_e / cpu, 3),
                             load=round(os.getloadavg()[0], 1)))
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rays", type=int, default=4_000_000)
    ap.add_argument("--threads", default="1,2")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--scenes", default="hall,trees")
    ap.add_argument("--width", type=int, default=160)
    ap.add_argument("--height", type=int, default=120)
    ap.add_argument("--check-only", action="store_true", help="compare with numpy, measure nothing")
    ap.add_argument("--stages", action="store_true", help="also each stage's thread CPU in one thread")
    a = ap.parse_args(argv)
    if numba is None:
        print("numba_ray_path: numba is not installed in this Python (it is not a RowCol dependency); "
              "run it from a venv with the pinned requirements plus numba. Skipped.")
        return
    print(f"numba {numba.__version__}, numpy {np.__version__}; load average {os.getloadavg()[0]:.2f} "
          f"on {os.cpu_count()} cores")
    print(f"  import numba: {IMPORT_SECONDS:.2f} s")
    for k, v in compile_all().items():
        print(f"  compile + first call of {k}: {v:.2f} s")
    print("made-up blocks of every kind the kernels cover:")
    for q, (m, c, bits, total) in check_kinds().items():
        print(f"  {q:<10} max |numba - numpy| {m:.3g}, {c} of {total} values differ, {bits} bit patterns")
    rows = []
    for name in a.scenes.split(","):
        rows += measure(name, a.width, a.height, a.rays, [int(x) for x in a.threads.split(",")], a.repeats,
                        a.check_only, a.stages)
    if not rows:
        return
    path = os.path.join(OUT, "numba_ray_path.csv")
    write_csv(path, rows)
    print(f"\n{'scene':<7}{'threads':>8}  {'method':<10}{'time s':>8}{'M rays/s':>10}{'ratio':>7}{'cpu s':>8}"
          f"{'cpu ratio':>10}{'load':>6}")
    for r in rows:
        if r["method"].startswith("stage"):
            continue
        print(f"{r['scene']:<7}{r['threads']:>8}  {r['method']:<10}{r['seconds']:>8.3f}{r['mrays_per_s']:>10.2f}"
              f"{r['ratio']:>7.2f}{r['cpu_seconds']:>8.3f}{r['cpu_ratio']:>10.2f}{r['load']:>6}")
    print(f"\nratio = embreex time / path time at the same thread count (1 = no overhead); wrote {path}")


if __name__ == "__main__":
    main()
