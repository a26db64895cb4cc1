"""MRCS at scale: the light, pixel and block chunks and the thread count bound memory and change nothing
in the image."""
import tracemalloc

import numpy as np
import pytest

from core import clustering, gather, lightslice, matrix, mrcs
from core.errors import RenderCancelled
from core.lights import DIRECTIONAL
from core.render import render
from core.settings import RenderSettings
from core.visibility import RayTracer

from scenes import Prepared, mixed_scene, occluded_scene


@pytest.fixture
def tiny_chunks(monkeypatch):
    """Chunks far smaller than the scene: a few lights per ρ task, a few elements per block
    (so the representatives of one gather point are split over blocks), 37 camera rays at a time."""
    def set_chunks():
        monkeypatch.setattr(matrix, "LIGHT_CHUNK", 3)
        monkeypatch.setattr(matrix, "BLOCK_ELEMENTS", 97)
        monkeypatch.setattr(gather, "PIXEL_CHUNK", 37)
    return set_chunks


def traced_peak(call):
    """(call()'s result, the peak of the memory tracemalloc traced during it above what was traced
    before it) [bytes]."""
    tracemalloc.start()
    try:
        tracemalloc.reset_peak()
        base = tracemalloc.get_traced_memory()[0]
        res = call()
        peak = tracemalloc.get_traced_memory()[1] - base
    finally:
        tracemalloc.stop()
    return res, peak


@pytest.mark.parametrize("make", [lambda: occluded_scene(120, 20), lambda: mixed_scene(20)])
def test_mrcs_image_does_not_depend_on_chunks_or_threads(make, tiny_chunks):
    scene = make()
    settings = RenderSettings(solver="MRCS", rows=24, columns=30, seed=7, light_budget=4)
    ref = render(scene, settings)
    assert ref.stats.solver == "MRCS"
    tiny_chunks()
    for threads in (1, 2):
        out = render(scene, RenderSettings(**{**settings.__dict__, "threads": threads}))
        assert out.stats.rays_cast == ref.stats.rays_cast
        # the same rows, clusters and representatives; only the order of the float64 sums over
        # the representatives of a pixel changes with the block size
        np.testing.assert_allclose(out.combined, ref.combined, rtol=1e-6, atol=1e-12)
        np.testing.assert_array_equal(out.depth, ref.depth)


def test_reduced_matrix_and_clusters_are_bit_identical_for_any_chunk(monkeypatch):
    s = Prepared(mixed_scene(20), budget=4)
    rows = mrcs.pick_rows(s.gp, s.film.window, 16, np.random.default_rng(0))
    R = matrix.rows(s.gp.subset(rows), s.lights, s.tracer, s.delta)
    rho = matrix.reduced_matrix(s.gp.subset(rows), s.lights, s.tracer, s.delta)
    np.testing.assert_array_equal(rho, mrcs.reduced_columns(R))
    for chunk in (1, 5, len(s.lights) + 3):
        np.testing.assert_array_equal(
            matrix.reduced_matrix(s.gp.subset(rows), s.lights, s.tracer, s.delta, light_chunk=chunk), rho)
    ref = s.mrcs(16, 20, seed=3)
    monkeypatch.setattr(matrix, "LIGHT_CHUNK", 2)
    monkeypatch.setattr(matrix, "BLOCK_ELEMENTS", 50)
    res = s.mrcs(16, 20, seed=3)
    np.testing.assert_array_equal(res.labels, ref.labels)
    np.testing.assert_array_equal(res.representatives.intensity, ref.representatives.intensity)
    np.testing.assert_allclose(res.radiance, ref.radiance, rtol=1e-12, atol=1e-300)


def test_mrcs_holds_one_reduced_matrix_and_no_copy_of_it(monkeypatch):
    """The float32 ρ (n, 3r) is the only O(n·r) allocation: no (r, n, 3) rows beside it, no
    float64 or fancy-indexed copy while clustering (at 1M lights and 300 rows ρ alone is 3.6 GB)."""
    n = 60000
    s = Prepared(occluded_scene(n, 24), budget=4)
    monkeypatch.setattr(matrix, "BLOCK_ELEMENTS", 1 << 14)  # blocks of ~0.2 MB each
    monkeypatch.setattr(clustering, "CHUNK", 256)  # and float64 chunks of 0.4 MB while clustering
    res, peak = traced_peak(lambda: mrcs.solve(s.context(1, rows=60, columns=200)))
    assert res.labels.max() + 1 == 200
    rho_bytes = n * 3 * len(res.rows) * 4
    # the rest: blocks in flight and a few (n,) index and norm arrays
    assert rho_bytes < peak < 1.35 * rho_bytes, (peak, rho_bytes)


def test_stats_record_peak_memory_per_phase_only_while_tracing():
    scene = occluded_scene(400, 16)
    settings = RenderSettings(solver="MRCS", rows=40, columns=60)
    assert render(scene, settings).stats.phase_peak_bytes == {}
    tracemalloc.start()
    try:
        st = render(scene, settings).stats
    finally:
        tracemalloc.stop()
    assert list(st.phase_peak_bytes) == list(st.phase_seconds)
    assert st.phase_peak_bytes["rows"] >= 400 * 3 * st.rows * 4  # ρ lives through the rows phase
    assert st.peak_traced_bytes >= max(st.phase_peak_bytes.values())
    assert "MB traced" in st.report()


def test_shadow_rays_are_bit_identical_to_the_segments_rays():
    """The batched ray set-up (broadcast for full blocks, repeated per receiver for sparse ones)
    builds exactly the rays of ``Segments.rays``, directional lights included."""
    s = Prepared(mixed_scene(16), budget=4)
    rng = np.random.default_rng(5)
    gi = np.arange(40)
    lights = s.lights.subset(np.sort(rng.choice(len(s.lights), 60, replace=False)))
    assert np.any(lights.kind == DIRECTIONAL) and np.any(lights.kind != DIRECTIONAL)
    pos, off = s.gp.position[gi], s.gp.offset_normal[gi]
    g, seg = matrix.geometry_term(pos, s.gp.normal[gi], lights)
    for idx in (np.flatnonzero(g.reshape(-1) > 0), np.arange(g.size), np.flatnonzero(rng.random(g.size) < 0.3)):
        rows = idx // g.shape[1]
        offset = off[rows] * np.float32(s.delta)
        dirs, d = seg.rays(idx, offset)
        origin, direction, tfar = matrix.shadow_rays(pos, off, seg, idx, s.delta)
        np.testing.assert_array_equal(origin, pos[rows] + offset)
        np.testing.assert_array_equal(direction, dirs)
        np.testing.assert_array_equal(tfar, np.maximum(d - np.float32(2 * s.delta), np.float32(0)))
    origin, direction, tfar = matrix.shadow_rays(pos, off, seg, None, s.delta)
    np.testing.assert_array_equal(direction, seg.rays(np.arange(g.size), off[np.arange(g.size) // g.shape[1]]
                                                      * np.float32(s.delta))[0])


@pytest.mark.parametrize("solver", ["BRUTE_FORCE", "MRCS", "VISIBILITY_CLUSTERING", "LIGHTSLICE"])
def test_images_are_bit_identical_for_any_thread_count(solver, monkeypatch):
    """Blocks run on the ray threads and the calling thread, their sums are made in plan order:
    the same image, bit for bit, with 1, 2 or 3 threads (small blocks: many in flight)."""
    scene = mixed_scene(20)
    settings = RenderSettings(solver=solver, rows=24, columns=30, visibility_clusters=20, slices=12,
                              global_clusters=12, slice_columns=20, seed=7, light_budget=4, threads=1)
    monkeypatch.setattr(matrix, "BLOCK_ELEMENTS", 211)
    ref = render(scene, settings)
    for threads in (2, 3):
        out = render(scene, RenderSettings(**{**settings.__dict__, "threads": threads}))
        np.testing.assert_array_equal(out.combined, ref.combined)
        assert out.stats.rays_cast == ref.stats.rays_cast
    assert np.all(np.isfinite(ref.combined)) and ref.combined[..., :3].max() > 0


def test_map_ordered_keeps_order_propagates_errors_and_drops_on_cancel():
    tracer = RayTracer(np.zeros((0, 3), np.float32), np.zeros((0, 3), np.int32), threads=2)
    try:
        assert list(tracer.map_ordered(lambda x: x * x, range(50))) == [x * x for x in range(50)]

        def fail(x):
            if x == 7:
                raise ValueError("unit 7")
            return x
        with pytest.raises(ValueError, match="unit 7"):
            list(tracer.map_ordered(fail, range(20)))
        ran, polls = [], [0]

        def cancelled():
            polls[0] += 1
            return polls[0] > 5
        tracer.cancelled = cancelled
        with pytest.raises(RenderCancelled):
            for _ in tracer.map_ordered(ran.append, range(100)):
                pass
        tracer.cancelled = None
        assert len(ran) <= 5  # units never submitted are never run
    finally:
        tracer.close()


@pytest.mark.parametrize("hidden", [0, 30000])
def test_lightslice_holds_one_reduced_matrix_and_no_rows_beside_it(monkeypatch, hidden):
    """LightSlice builds ρ (n, 3r) float32 straight from the blocks, as MRCS, and takes each
    slice's local columns from it: no (r, n, 3) rows beside ρ (they doubled its memory), and no
    copy of its seen rows where the rows see only some of the lights (``hidden`` lights under
    the plane: their rows of ρ are compacted away in place)."""
    from core.scene import PointLights
    scene = occluded_scene(60000, 24)
    if hidden:
        rng = np.random.default_rng(2)
        under = np.stack([rng.uniform(-2, 2, hidden), rng.uniform(-2, 2, hidden), np.full(hidden, -0.5)], 1)
        scene.point_lights = PointLights(position=np.concatenate([scene.point_lights.position, under]),
                                         power=np.concatenate([scene.point_lights.power, np.ones((hidden, 3))]))
    n = 60000 + hidden
    s = Prepared(scene, budget=4)
    monkeypatch.setattr(matrix, "BLOCK_ELEMENTS", 1 << 14)
    monkeypatch.setattr(clustering, "CHUNK", 256)
    tracemalloc.start()
    try:
        tracemalloc.reset_peak()
        base = tracemalloc.get_traced_memory()[0]
        res = lightslice.solve(s.context(1, slices=60, slice_neighbors=2, global_clusters=100, slice_columns=100))
        peak = tracemalloc.get_traced_memory()[1] - base
    finally:
        tracemalloc.stop()
    assert len(res.rows) == 60 and np.all(np.isfinite(res.radiance)) and res.radiance.max() > 0
    rho_bytes = n * 3 * len(res.rows) * 4
    assert rho_bytes < peak < 1.35 * rho_bytes, (peak, rho_bytes)


def test_visibility_clustering_is_bit_identical_for_any_split_piece(monkeypatch):
    """VC's row terms gathered a few lights at a time (each cluster's prefix sums carried from piece
    to piece, a large cluster's totals from a first pass) and its rows' shading kept in light
    pieces give the same terms, clusters, representatives, cost and image, bit for bit."""
    from core import visibility_clustering as vc
    s = Prepared(mixed_scene(20), budget=4)
    ref = s.vc(16, 20, seed=3)
    for piece, chunk in ((5, 2), (8, 8), (64, 3), (1, 1)):
        monkeypatch.setattr(vc, "SPLIT_PIECE_BYTES", piece * 16 * len(ref.rows))  # pieces of `piece` lights
        monkeypatch.setattr(vc, "SPLIT_CHUNK", chunk)
        res = s.vc(16, 20, seed=3)
        np.testing.assert_array_equal(res.labels, ref.labels)
        np.testing.assert_array_equal(res.representatives, ref.representatives)
        np.testing.assert_array_equal(res.radiance, ref.radiance)
        assert res.cost == ref.cost
    monkeypatch.setattr(vc, "TERM_CHUNK", 7)
    gp = s.gp.subset(ref.rows)
    S, V = vc.rows_split(gp, s.lights, s.tracer, s.delta)
    b = vc.RowTerms.from_rows(S, V)
    for piece_bytes, width in ((1, 7), (12 * len(gp) * 7 * 2 + 1, 21)):  # pieces of 1 and 3 TERM_CHUNKs
        monkeypatch.setattr(vc, "ROW_PIECE_BYTES", piece_bytes)
        parts, V2 = vc.rows_split(gp, s.lights, s.tracer, s.delta, pieces=True)
        assert [p.shape[1] for p in parts[:-1]] == [width] * (len(parts) - 1) and len(parts) > 2
        np.testing.assert_array_equal(np.concatenate(parts, axis=1), S)
        a = vc.RowTerms.from_rows(parts, V2)
        assert parts == []  # consumed
        for x, y in ((a.v, b.v), (a.B, b.B), (a.A, b.A), (a.w, b.w)):
            np.testing.assert_array_equal(x, y)


def test_visibility_clustering_holds_no_second_copy_of_its_row_terms(monkeypatch):
    """VC's terms are v (n, r) bool and b − 2a (n, r) float64 (9 bytes per row and light, w v formed
    where gathered), built while the rows S (r, n, 3) float32 are freed piece by piece, and no split
    gathers a whole cluster's terms. tracemalloc counts b − 2a's allocation whole from its start, so
    its peak is S + V + v + b − 2a ≈ 22·r·n bytes (the resident peak is lower: b − 2a's pages are
    written as S's are freed); before, S, V and float64 terms [w v | b − 2a] side by side, and a
    split's gathered copy of those terms, made ≥ 29·r·n (8.7 GB at 1M lights and 300 rows)."""
    from core import visibility_clustering as vc
    n = 60000
    s = Prepared(occluded_scene(n, 24), budget=4)
    monkeypatch.setattr(matrix, "BLOCK_ELEMENTS", 1 << 14)
    monkeypatch.setattr(vc, "TERM_CHUNK", 512)
    monkeypatch.setattr(vc, "ROW_PIECE_BYTES", 1)  # pieces of S of one TERM_CHUNK
    monkeypatch.setattr(vc, "SPLIT_PIECE_BYTES", 1 << 20)
    res, peak = traced_peak(lambda: vc.solve(s.context(1, rows=60, visibility_clusters=100)))
    assert len(res.representatives) == 100 and np.all(np.isfinite(res.radiance)) and res.radiance.max() > 0
    rn = n * len(res.rows)
    assert 22 * rn < peak < 24 * rn, (peak / rn)
