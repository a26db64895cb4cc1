"""Ray queries through Embree (embreex): occlusion for the matrix, closest hit for camera rays.

A column of the matrix (one light, all gather points) is the shadow map of the seed talk, a row its
dual; both reach Embree as big batches of independent rays. Batches are split into chunks of
``chunk_rays`` and run on a thread pool — embreex releases the GIL while it traces, so the chunks
run in parallel and numpy shading of the next batch can overlap them. Results never depend on the
thread count: each ray's answer is independent of how the batch was split.

``RayTracer.map_ordered`` runs whole units of work — a block's numpy set-up, its queries
(``occluded_here``, in the thread that runs the unit) and its shading — on the pool workers and on
the calling thread while it waits, and hands the results back in submission order, so sums over
them are made in a fixed order whatever the thread count.
"""
from __future__ import annotations

import os
import threading
import time
from collections import deque
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from .errors import RenderCancelled

MIN_CHUNK = 1 << 16


def thread_count(threads: int) -> int:
    """Worker threads for ``threads`` (0 = all cores)."""
    return max(1, int(threads) if threads and threads > 0 else (os.cpu_count() or 1))


class _RayClock:
    """Wall time during which at least one ray query ran (union of the query intervals)."""

    def __init__(self):
        self._lock = threading.Lock()
        self._active = 0
        self._since = 0.0
        self.seconds = 0.0

    def __enter__(self):
        with self._lock:
            if self._active == 0:
                self._since = time.perf_counter()
            self._active += 1

    def __exit__(self, *exc):
        with self._lock:
            self._active -= 1
            if self._active == 0:
                self.seconds += time.perf_counter() - self._since


class PendingRays:
    """Occlusion results of a submitted batch; ``result()`` → (n,) bool, True = occluded."""

    def __init__(self, futures, n):
        self._futures = futures
        self._n = n

    def result(self) -> np.ndarray:
        if not self._futures:
            return np.zeros(self._n, bool)
        return np.concatenate([f.result() for f in self._futures])


class _Unit:
    """One unit of work of ``map_ordered``: run once, by a pool worker or by the waiting thread."""

    __slots__ = ("fn", "arg", "_lock", "_done", "_claimed", "value", "error")

    def __init__(self, fn, arg):
        self.fn, self.arg = fn, arg
        self._lock = threading.Lock()
        self._done = threading.Event()
        self._claimed = False
        self.value = self.error = None

    def _claim(self) -> bool:
        with self._lock:
            if self._claimed:
                return False
            self._claimed = True
            return True

    def run(self) -> bool:
        """Run the unit here unless another thread has taken it; True if it ran here."""
        if not self._claim():
            return False
        try:
            self.value = self.fn(self.arg)
        except BaseException as e:  # handed to the thread that waits for the result
            self.error = e
        finally:
            self.arg = None
            self._done.set()
        return True

    def drop(self):
        """Never run it (a cancelled or abandoned walk)."""
        if self._claim():
            self._done.set()

    def done(self) -> bool:
        return self._done.is_set()

    def result(self):
        self._done.wait()
        if self.error is not None:
            raise self.error
        return self.value


class RayTracer:
    """Occlusion and closest-hit queries against a triangle set.

    vertices: (v, 3) float32 world space; triangles: (t, 3) int32 (the shadow casters or the camera-
    visible set). threads: 0 = all cores. cancelled: callable polled before each batch; raises
    RenderCancelled when it returns True. stats: a RenderStats to count rays into, or None.
    """

    def __init__(self, vertices, triangles, threads=0, chunk_rays=1 << 18, cancelled=None, stats=None,
                 pool=None, clock=None):
        self.threads = thread_count(threads)
        self.chunk = max(MIN_CHUNK, int(chunk_rays) // self.threads) if chunk_rays else MIN_CHUNK
        self.cancelled = cancelled
        self.stats = stats
        self._own_pool = pool is None
        self.pool = pool or ThreadPoolExecutor(self.threads, thread_name_prefix="rowcol-rays")
        self.clock = clock or _RayClock()
        self.scene = None
        tris = np.ascontiguousarray(triangles, np.int32).reshape(-1, 3)
        if len(tris):
            from embreex import mesh_construction, rtcore_scene
            self.scene = rtcore_scene.EmbreeScene()
            # keep references: embreex shares the buffers with Embree
            self._v = np.ascontiguousarray(vertices, np.float32).reshape(-1, 3)
            self._t = tris
            mesh_construction.TriangleMesh(self.scene, self._v, self._t)

    def close(self):
        if self._own_pool:
            self.pool.shutdown(wait=True)

    def check_cancel(self):
        if self.cancelled is not None and self.cancelled():
            raise RenderCancelled()

    def _chunks(self, n):
        """Spans of at least MIN_CHUNK rays, at most self.chunk, spread over the threads."""
        step = max(MIN_CHUNK, min(self.chunk, -(-n // self.threads)))
        return [(a, min(a + step, n)) for a in range(0, n, step)]

    def map_ordered(self, fn, items, ahead: int | None = None):
        """Yield fn(item) for every item, in the order of ``items``.

        Up to ``ahead`` units (None: threads + 1) are in flight: the pool workers run them, and the
        calling thread runs the oldest itself or a later one that no worker has taken while it
        waits, so with T threads T + 1 cores work. fn runs in any of these threads: it must not
        wait on this pool (call ``occluded_here``, not ``submit_occluded``) and must only write
        what no other unit writes. ``check_cancel`` is polled in the calling thread before each
        unit; on cancellation (or when the caller stops iterating) units not yet started are dropped."""
        ahead = max(1, self.threads + 1 if ahead is None else int(ahead))
        units = deque()
        try:
            for item in items:
                self.check_cancel()
                unit = _Unit(fn, item)
                units.append(unit)
                self.pool.submit(unit.run)
                if len(units) > ahead:
                    yield self._next(units)
            while units:
                yield self._next(units)
        finally:
            for unit in units:
                unit.drop()

    @staticmethod
    def _next(units):
        """The oldest unit's result; the waiting thread helps with unstarted units meanwhile."""
        head = units[0]
        while not head.done():
            if not any(u.run() for u in units):
                break  # every unit is taken: wait
        units.popleft()
        return head.result()

    def occluded_here(self, origins, directions, tfar) -> np.ndarray:
        """Occlusion of rays (n, 3) float32 origins and unit directions (any strides) with segment
        lengths tfar (n,) float32 [m], traced in the calling thread in one Embree call: (n,) bool,
        True = occluded. Counts nothing in ``stats`` (the caller does)."""
        if self.scene is None or len(origins) == 0:
            return np.zeros(len(origins), bool)
        with self.clock:
            return self.scene.run(origins, directions, dists=tfar, query="OCCLUDED") != -1

    def _occluded_chunk(self, o, d, t):
        with self.clock:
            return self.scene.run(o, d, dists=t, query="OCCLUDED") != -1

    def submit_occluded(self, origins, directions, tfar) -> PendingRays:
        """Start occlusion queries for rays (n, 3) float32 origins and unit directions with
        segment lengths tfar (n,) float32 [m]; returns at once."""
        self.check_cancel()
        n = len(origins)
        if self.stats is not None:
            self.stats.rays_cast += n
        if self.scene is None or n == 0:
            return PendingRays([], n)
        o = np.ascontiguousarray(origins, np.float32)
        d = np.ascontiguousarray(directions, np.float32)
        t = np.ascontiguousarray(tfar, np.float32)
        futures = [self.pool.submit(self._occluded_chunk, o[a:b], d[a:b], t[a:b]) for a, b in self._chunks(n)]
        return PendingRays(futures, n)

    def occluded(self, origins, directions, tfar) -> np.ndarray:
        """(n,) bool, True where the segment is blocked (see ``submit_occluded``)."""
        return self.submit_occluded(origins, directions, tfar).result()

    def _intersect_chunk(self, o, d, t=None):
        with self.clock:
            if t is None:
                return self.scene.run(o, d, query="INTERSECT", output=1)
            return self.scene.run(o, d, dists=t, query="INTERSECT", output=1)

    def intersect(self, origins, directions, tfar=None):
        """Closest hits of rays (n, 3) float32, within tfar (n,) float32 [m] of their origins (None:
        unbounded). Returns (prim (n,) int32, -1 = miss; t (n,) float32; u, v (n,) float32
        barycentrics of corners 1 and 2)."""
        self.check_cancel()
        n = len(origins)
        if self.stats is not None:
            self.stats.camera_rays += n
        prim = np.full(n, -1, np.int32)
        t = np.full(n, np.inf, np.float32)
        u = np.zeros(n, np.float32)
        v = np.zeros(n, np.float32)
        if self.scene is None or n == 0:
            return prim, t, u, v
        o = np.ascontiguousarray(origins, np.float32)
        d = np.ascontiguousarray(directions, np.float32)
        spans = self._chunks(n)
        far = None if tfar is None else np.ascontiguousarray(tfar, np.float32)
        futures = [self.pool.submit(self._intersect_chunk, o[a:b], d[a:b], None if far is None else far[a:b])
                   for a, b in spans]
        for (a, b), f in zip(spans, futures):
            r = f.result()
            prim[a:b] = r["primID"]
            hit = r["primID"] >= 0
            t[a:b] = np.where(hit, r["tfar"], np.inf)
            u[a:b] = r["u"]
            v[a:b] = r["v"]
        return prim, t, u, v
