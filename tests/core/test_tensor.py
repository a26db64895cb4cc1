"""Tensor clustering over frames (core/tensor.py): chunks, the clustering in lights × time, and
renders of animations against per-frame MRCS and brute force."""
import copy
import dataclasses

import numpy as np
import pytest

from core import clustering, tensor, tensor_clustering, vpl
from core.errors import RenderCancelled
from core.render import render
from core.scene import AreaLights, Camera
from core.settings import RenderSettings

from scenes import mixed_scene, occluded_scene

PLANE_VERTICES = 4  # occluded_scene: the plane's 4 vertices, then the box's 8


def moving(base, frames, dx=0.35, light_dz=0.0, camera=False, deform=False):
    """``frames`` scenes of ``base`` with the box moving along x (dx per frame), the point lights
    rising (light_dz per frame), optionally the camera orbiting and the box squashed per frame."""
    out = []
    for t in range(frames):
        s = copy.deepcopy(base)
        v = s.vertices.copy()
        box = v[PLANE_VERTICES:PLANE_VERTICES + 8]
        if deform:
            box[:, 2] *= 1.0 + 0.4 * t
        box[:, 0] += dx * t - 0.5
        s.vertices = v
        if light_dz and len(s.point_lights):
            s.point_lights.position = s.point_lights.position + np.float32([0, 0, light_dz * t])
        if camera:
            a = 0.12 * t
            s.camera = Camera.look_at([6 * np.sin(a), -6 * np.cos(a), 6], [0, 0, 0], fov_y=0.8)
        out.append(s)
    return out


def images(outs):
    return [o.combined for o in outs]


def tensor_settings(**kw):
    base = dict(solver="MRCS", rows=24, columns=30, temporal="TENSOR", frame_chunk=4)
    base.update(kw)
    return RenderSettings(**base)


@pytest.fixture(scope="module")
def animation():
    return moving(occluded_scene(300, 24), 4)


@pytest.fixture(scope="module")
def brute(animation):
    return [render(s, RenderSettings(solver="BRUTE_FORCE")).combined for s in animation]


def rel(a, b):
    return float(np.linalg.norm(a[..., :3] - b[..., :3]) / np.linalg.norm(b[..., :3]))


# -- chunks --------------------------------------------------------------------------------------

def test_chunks_are_counted_from_the_start_frame():
    assert tensor.chunk_frames(1, 1, 16, 1, 8) == tuple(range(1, 9))
    assert tensor.chunk_frames(8, 1, 16, 1, 8) == tuple(range(1, 9))
    assert tensor.chunk_frames(9, 1, 16, 1, 8) == tuple(range(9, 17))
    assert tensor.chunk_frames(18, 1, 20, 1, 8) == (17, 18, 19, 20)  # the last chunk is shorter
    assert tensor.chunk_frames(5, 3, 20, 1, 4) == (3, 4, 5, 6)
    assert tensor.chunk_frames(7, 1, 15, 2, 2) == (5, 7)  # steps count frames: 1 3 | 5 7 | …
    assert tensor.chunk_frames(-3, -5, 5, 1, 4) == (-5, -4, -3, -2)
    # outside the range, or off its step: a chunk of its own
    assert tensor.chunk_frames(0, 1, 16, 1, 8) == (0,)
    assert tensor.chunk_frames(17, 1, 16, 1, 8) == (17,)
    assert tensor.chunk_frames(4, 1, 15, 2, 4) == (4,)
    assert tensor.chunk_frames(4, 1, 16, 1, 1) == (4,)
    assert tensor.chunks(7, 3) == [range(0, 3), range(3, 6), range(6, 7)]


def test_the_frames_of_a_chunk_sample_different_tiles():
    # r rows per frame at T frames: the chunk's rows cover ≈ T · r tiles, each frame ≈ r of them,
    # so its clustering sees the lights of T × as many places as one frame's rows (at one frame's cost)
    from core.gather import Window
    window = Window(0, 0, 64, 48)
    pixel = np.arange(64 * 48)
    gp = type("GatherPixels", (), {"pixel": pixel, "__len__": lambda self: len(pixel)})()
    key = tensor.pixel_keys(0, 0, len(pixel))
    T, r = 4, 30
    nx, ny = tensor.tile_grid(window, T * r)
    groups = tensor.tile_groups(0, 0, nx * ny, T)
    assert np.bincount(groups, minlength=T).max() - np.bincount(groups, minlength=T).min() <= 1
    picked = [tensor.tile_rows(gp, window, r, key, groups, t, T) for t in range(T)]
    assert all(abs(len(p) - r) <= 2 for p in picked)
    union = np.concatenate(picked)
    assert len(np.unique(union)) == len(union) and abs(len(union) - T * r) <= 4
    tile = (union // 64 * ny // 48) * nx + (union % 64 * nx // 64)
    assert len(np.unique(tile)) == len(union)  # one row per tile
    # the same for every chunk: the assignment depends on the seed and the pass only
    np.testing.assert_array_equal(groups, tensor.tile_groups(0, 0, nx * ny, T))


def test_tensor_applies_to_mrcs_only():
    assert tensor.applies(tensor_settings()) and not tensor.applies(RenderSettings())
    assert not tensor.applies(tensor_settings(solver="VISIBILITY_CLUSTERING"))


# -- the clustering ------------------------------------------------------------------------------

def _tensor(blocks):
    """R and offsets from per-frame reduced columns [(n, d_t)]."""
    offsets = np.concatenate([[0], np.cumsum([b.shape[1] for b in blocks])]).astype(np.int64)
    return np.ascontiguousarray(np.concatenate(blocks, 1), np.float32), offsets


def test_a_static_tensor_is_never_split_in_time():
    rng = np.random.default_rng(1)
    block = rng.random((200, 12)) * rng.random((200, 1)) ** 3
    R, offsets = _tensor([block] * 5)
    Q = tensor_clustering.frame_norms2(R, offsets)
    tc = tensor_clustering.tensor_clustering(R.copy(), offsets, Q, 40, np.zeros(200), np.random.default_rng(2))
    assert tc.time_splits == 0 and tc.light_splits > 0
    assert np.all(tc.first == 0) and np.all(tc.last == 4)
    assert list(tc.columns_per_frame(5)) == [40] * 5
    assert sorted(np.concatenate(tc.members).tolist()) == list(range(200))  # a partition of the slots


def test_a_time_split_costs_no_column():
    rng = np.random.default_rng(3)
    # A lights the sampled rows in frames 0-2 and is dark after, B the other way round: one cluster
    # of both (c = 2: a single sampling-phase centre) is split in time, which costs no column, and
    # each half is then split in lights with the column that is left
    a, b = rng.random((60, 9)), rng.random((60, 9))
    z = np.zeros((60, 9))
    R, offsets = _tensor([np.vstack([a, z])] * 3 + [np.vstack([z, b])] * 3)
    Q = tensor_clustering.frame_norms2(R, offsets)
    tc = tensor_clustering.tensor_clustering(R.copy(), offsets, Q, 2, np.zeros(120), np.random.default_rng(4))
    assert tc.time_splits == 1 and tc.light_splits == 2
    assert list(tc.columns_per_frame(6)) == [2] * 6
    for m, lo, hi in zip(tc.members, tc.first, tc.last):
        assert (lo, hi) in ((0, 2), (3, 5))
        assert np.all(m < 60) if hi == 2 else np.all(m >= 60)  # a range holds only the lights it sees
    # better than one MRCS clustering of the whole chunk with the same two columns per frame
    mrcs = clustering.cluster_columns(R, 2, np.random.default_rng(4))
    assert tc.cost.sum() < clustering.total_cost(R, mrcs)


def test_rectangle_costs_equal_the_pairwise_definition_on_stacked_columns():
    rng = np.random.default_rng(5)
    blocks = [rng.random((80, 6)) * (1 + t * rng.random((80, 1))) for t in range(4)]
    R, offsets = _tensor(blocks)
    Q = tensor_clustering.frame_norms2(R, offsets)
    tc = tensor_clustering.tensor_clustering(R.copy(), offsets, Q, 12, np.zeros(80), np.random.default_rng(6))
    for m, lo, hi, cost in zip(tc.members, tc.first, tc.last, tc.cost):
        stacked = R[m, offsets[lo]:offsets[hi + 1]]
        assert cost == pytest.approx(clustering.pairwise_cost(stacked), rel=1e-6, abs=1e-9)


def test_representatives_are_unbiased_at_every_frame():
    rng = np.random.default_rng(7)
    blocks = [rng.random((50, 6)) ** 2 * (1 + t) for t in range(3)]
    R, offsets = _tensor(blocks)
    Q = tensor_clustering.frame_norms2(R, offsets)
    tc = tensor_clustering.tensor_clustering(R.copy(), offsets, Q, 8, np.zeros(50), np.random.default_rng(8))
    draws = np.random.default_rng(9)
    mean = np.zeros_like(R, dtype=np.float64)
    n = 4000
    for _ in range(n):
        slot, weight = tensor_clustering.tensor_representatives(tc, Q, draws.random(len(Q)))
        for s, w, lo, hi in zip(slot, weight, tc.first, tc.last):
            cols = slice(offsets[lo], offsets[hi + 1])
            mean[0, cols] += w * R[s, cols] / n
    np.testing.assert_allclose(mean[0], R.sum(0, dtype=np.float64), rtol=0.05)


def test_a_light_that_wins_a_cluster_wins_every_cluster_of_it_it_falls_in():
    # the exponential race: the winner of a cluster also wins any other cluster (another chunk's)
    # that holds it among a subset of the same lights with the same norms, so the representatives
    # carry over a chunk boundary where the clusters change little
    rng = np.random.default_rng(11)
    n = 400
    Q = (rng.random((n, 2)) ** 4)
    u = tensor_clustering.slot_uniforms(12345, np.arange(n))
    whole = tensor_clustering.TensorClusters([np.arange(n)], np.zeros(1, np.int64), np.ones(1, np.int64), np.zeros(1))
    (winner,), _ = tensor_clustering.tensor_representatives(whole, Q, u)
    for _ in range(20):
        sub = np.union1d(rng.choice(n, 50, replace=False), [winner])
        part = tensor_clustering.TensorClusters([sub, np.setdiff1d(np.arange(n), sub)], np.zeros(2, np.int64),
                                                np.ones(2, np.int64), np.zeros(2))
        slots, _ = tensor_clustering.tensor_representatives(part, Q, u)
        assert slots[0] == winner
    # the per-identity numbers: the same identity the same number, whatever else is drawn
    ids = np.array([5, 10**12, 7, 3])
    np.testing.assert_array_equal(tensor_clustering.slot_uniforms(9, ids)[[0, 2]],
                                  tensor_clustering.slot_uniforms(9, np.array([5, 7])))
    many = tensor_clustering.slot_uniforms(9, np.arange(100_000))
    assert 0 < many.min() and many.max() < 1 and abs(many.mean() - 0.5) < 0.005
    assert abs(np.corrcoef(many[:-1], many[1:])[0, 1]) < 0.02
    assert not np.array_equal(many[:100], tensor_clustering.slot_uniforms(10, np.arange(100)))


# -- renders -------------------------------------------------------------------------------------

def test_the_slots_own_draws_keep_centres_and_split_ends_unbiased():
    rng = np.random.default_rng(5)
    p = rng.random(50) ** 4
    p /= p.sum()
    trials = 4000
    counts = np.zeros(50)
    for _ in range(trials):  # E[count_i] = n_draws · p_i, as n_draws draws with replacement
        centres, c = tensor_clustering.rounded_counts(p, 30, rng.random(50))
        assert np.all(c > 0) and np.all(np.diff(centres) > 0)
        counts[centres] += c
    lam = 30 * p
    assert np.all(np.abs(counts / trials - lam) < 5 * np.sqrt(lam * (1 - lam % 1 + 1e-9) / trials) + 1e-3)
    norms = np.array([1.0, 2.0, 3.0, 4.0])
    first = np.bincount([tensor_clustering.race_ends(norms, rng.random(4))[0] for _ in range(trials)], minlength=4)
    assert np.all(np.abs(first / trials - norms / norms.sum()) < 0.025)  # the first end is drawn ∝ norm


def test_the_slots_own_draws_keep_the_representatives_where_the_data_stay():
    # the next chunk's reduced tensor: the same but for 10 % of its slots, 0.8–1.25 × as bright.
    # Draws in sequence from a generator move most centres and split lines (they are taken by
    # position over the slots); the slots' own numbers keep them, and so the representatives
    rng = np.random.default_rng(1)
    kept = {False: [], True: []}
    for _ in range(10):
        n = 400
        R = (rng.random((n, 24)) * rng.random((n, 1)) ** 3).astype(np.float32)
        offsets = np.array([0, 12, 24])
        R2 = R.copy()
        changed = rng.choice(n, 40, replace=False)
        R2[changed] *= rng.uniform(0.8, 1.25, (40, 1)).astype(np.float32)
        u = tensor_clustering.slot_uniforms(7, np.arange(n))
        for own in (False, True):
            draws = tensor_clustering.SlotDraws.of(99, np.arange(n)) if own else None
            reps = []
            for X in (R, R2):
                Q = tensor_clustering.frame_norms2(X, offsets)
                tc = tensor_clustering.tensor_clustering(X.copy(), offsets, Q, 40, np.zeros(n),
                                                         np.random.default_rng(2), split_in_time=False, draws=draws)
                reps.append(set(tensor_clustering.tensor_representatives(tc, Q, u)[0].tolist()))
            kept[own].append(len(reps[0] & reps[1]) / len(reps[0] | reps[1]))
    assert np.mean(kept[True]) > 0.8 and np.mean(kept[True]) > np.mean(kept[False]) + 0.25, kept


def test_a_one_frame_chunk_is_per_frame_mrcs(animation):
    per_frame = images(tensor.render_animation(animation[:3], RenderSettings(solver="MRCS", rows=24, columns=30)))
    one = images(tensor.render_animation(animation[:3], tensor_settings(frame_chunk=1)))
    assert all(np.array_equal(a, b) for a, b in zip(per_frame, one))
    # a chunk of 2 over 3 frames: the last frame is a chunk of one
    last = tensor.render_animation(animation[:3], tensor_settings(frame_chunk=2))[-1]
    assert np.array_equal(last.combined, per_frame[-1]) and last.stats.temporal == ""
    alone = render(animation[0], RenderSettings(solver="MRCS", rows=24, columns=30))
    assert np.array_equal(alone.combined, per_frame[0])


def test_columns_covering_every_light_give_brute_force_on_every_frame(animation, brute):
    outs = tensor.render_animation(animation, tensor_settings(columns=400))
    assert all(np.array_equal(o.combined, b) for o, b in zip(outs, brute))  # §6: brute force is no dearer


@pytest.mark.parametrize("case", ["occluded", "every emitter, light paths, camera, deformation"])
def test_the_chunk_clustering_with_a_column_per_light_is_exact(case):
    if case == "occluded":
        frames, extra = moving(occluded_scene(120, 16), 3, light_dz=0.2), {}
    else:
        frames = moving(mixed_scene(16), 3, camera=True, deform=True)
        extra = dict(indirect_bounces=1, vpl_count=200, light_budget=8)
    settings = tensor_settings(rows=12, columns=100_000, frame_chunk=3, **extra)
    plan = tensor.plan_chunk(frames, settings)
    assert plan.passes[0].time_splits == 0
    lights = plan.passes[0].lights
    # a slot per light identity of the chunk (a VPL's path and bounce), each frame shading its own
    assert len(plan.passes[0].slot) == len(plan.passes[0].ids) >= lights.max()
    assert np.all(plan.passes[0].weight == 1.0)
    cheap = dataclasses.replace(settings, rows=1, columns=1)  # so that the hook, not brute force, runs
    for t, s in enumerate(frames):
        out = render(s, cheap, solve=tensor.FrameColumns(plan, t))
        ref = render(s, dataclasses.replace(settings, solver="BRUTE_FORCE"))
        assert out.stats.solver == "MRCS" and out.stats.clusters == lights[t]
        np.testing.assert_allclose(out.combined, ref.combined, rtol=2e-5, atol=1e-7)


def test_unbiased_per_frame_over_seeds(animation, brute):
    frames = animation[:3]
    seeds = 30
    sums = np.array([[o.combined[..., :3].sum((0, 1), dtype=np.float64)
                      for o in tensor.render_animation(frames, tensor_settings(seed=s, frame_chunk=3))]
                     for s in range(seeds)])  # (seeds, frames, 3)
    ref = np.array([b[..., :3].sum((0, 1), dtype=np.float64) for b in brute[:3]])
    mean, se = sums.mean(0), sums.std(0, ddof=1) / np.sqrt(seeds)
    assert np.all(se > 0)
    assert np.all(np.abs(mean - ref) < 4 * se + 1e-9 * ref), (mean, ref, se)


def test_a_static_chunk_is_clustered_once():
    base = occluded_scene(300, 24)
    frames = [copy.deepcopy(base) for _ in range(4)]
    outs = tensor.render_animation(frames, tensor_settings())
    assert [o.stats.clusterings for o in outs] == [1, 0, 0, 0]
    assert outs[0].stats.temporal.endswith("clustered") and outs[1].stats.temporal.endswith("shared")
    # the frames sample different tiles, so the clusters span the chunk: the line says so, and
    # counts the light splits, instead of "0 time splits"
    assert "0 time splits" not in outs[0].stats.temporal and "no time splits" in outs[0].stats.temporal
    assert int(outs[0].stats.temporal.split(", ")[1].split()[0]) > 0  # "N light splits"
    assert all(np.array_equal(o.combined, outs[0].combined) for o in outs)  # the same representatives
    per_frame = tensor.render_animation(frames, RenderSettings(solver="MRCS", rows=24, columns=30))
    assert [o.stats.clusterings for o in per_frame] == [1, 1, 1, 1]
    # each pass its own clustering, once per chunk
    two = tensor.render_animation(frames, tensor_settings(pixel_samples=2))
    assert [o.stats.clusterings for o in two] == [2, 0, 0, 0]
    # the planning's rays are reported by the frame that clustered
    assert outs[0].stats.rays_cast > outs[1].stats.rays_cast
    assert "tensor rows" in outs[0].stats.phase_seconds and "tensor rows" not in outs[1].stats.phase_seconds


def test_the_stats_line_counts_the_splits_the_clustering_could_make(animation, monkeypatch):
    settings = tensor_settings()
    plan = tensor.plan_chunk(animation, settings)
    light = sum(p.light_splits for p in plan.passes)
    assert light > 0 and plan.describe().startswith(f"tensor chunk 0–3, {light} light split")
    assert "no time splits" in plan.describe()  # the frames sample different tiles (INTERLEAVE)
    monkeypatch.setattr(tensor, "INTERLEAVE", False)  # the same tiles in every frame: time splits allowed
    plan = tensor.plan_chunk(animation, settings)
    made = sum(p.time_splits for p in plan.passes)
    assert all(p.split_in_time for p in plan.passes)
    assert f", {made} time split" in plan.describe() and "no time splits" not in plan.describe()


def test_any_split_into_whole_chunks_renders_the_same_frames(animation):
    frames = animation + moving(occluded_scene(300, 24), 6)[4:]  # 6 frames, chunks of 3
    s = tensor_settings(frame_chunk=3)
    whole = images(tensor.render_animation(frames, s))
    parts = images(tensor.render_animation(frames[:3], s)) + images(tensor.render_animation(frames[3:], s))
    assert all(np.array_equal(a, b) for a, b in zip(whole, parts))
    threads = images(tensor.render_animation(frames[:3], dataclasses.replace(s, threads=1)))
    assert all(np.array_equal(a, b) for a, b in zip(whole[:3], threads))


def test_error_is_that_of_per_frame_mrcs(animation, brute):
    s = tensor_settings(columns=60, rows=48)
    err_t = [rel(o.combined, b) for o, b in zip(tensor.render_animation(animation, s), brute)]
    err_p = [rel(o.combined, b) for o, b in
             zip(tensor.render_animation(animation, dataclasses.replace(s, temporal="PER_FRAME")), brute)]
    assert max(err_t) < 0.25 and np.mean(err_t) < 1.5 * np.mean(err_p), (err_t, err_p)


def test_a_vpl_keeps_its_slot_when_other_light_paths_change():
    # the box moves far: light paths that hit it in one frame miss it (or hit the plane) in the
    # other, so the frames hold different numbers of VPLs; a VPL's identity is its light path
    # and bounce, and a first-bounce VPL of a path that hits the plane away from the box in both
    # frames is the same light in both (same start, same direction: the same hit)
    frames = moving(occluded_scene(40, 16), 2, dx=2.5)
    settings = tensor_settings(rows=8, columns=10, frame_chunk=2, indirect_bounces=2, vpl_count=2000)
    seen = []

    def capture(ctx, pass_index):
        seen.append((ctx.lights, tensor.identities(ctx)))
        return tensor._Radiance(np.zeros((len(ctx.gp), 3)))

    for f in frames:
        render(f, settings, solve=capture)
    (l0, i0), (l1, i1) = seen
    assert len(l0) != len(l1) and len(np.unique(i0)) == len(i0) and np.all(np.diff(i0) > 0)
    direct = len(frames[0].point_lights.position)
    np.testing.assert_array_equal(i0[:direct], np.arange(direct))
    first = vpl.VPL_IDENTITY + (1 << 32)
    common, a, b = np.intersect1d(i0, i1, return_indices=True)
    one = (common >= first) & (common < first + (1 << 32))
    same = np.all(l0.position[a[one]] == l1.position[b[one]], 1)
    assert one.sum() > 200 and same.mean() > 0.7, same.mean()
    # matched by index instead, the VPLs after the first path that changed are other lights
    n = min(len(l0), len(l1))
    by_index = np.mean(np.all(l0.position[direct:n] == l1.position[direct:n], 1))
    assert same.mean() > by_index + 0.2, (same.mean(), by_index)
    # and the chunk's plan puts a VPL of both frames in one slot: its slot count is the union's
    plan = tensor.plan_chunk(frames, settings)
    assert len(plan.passes[0].ids) == len(np.union1d(i0, i1)) < len(l0) + len(l1) - direct


def test_every_emitter_kind_with_moving_camera_light_paths_and_pixel_samples():
    frames = moving(mixed_scene(16), 3, camera=True, deform=True, light_dz=0.1)
    s = tensor_settings(rows=16, columns=24, frame_chunk=3, indirect_bounces=1, vpl_count=300, light_budget=8,
                        pixel_samples=2)
    outs = tensor.render_animation(frames, s)
    refs = [render(f, dataclasses.replace(s, solver="BRUTE_FORCE")).combined for f in frames]
    for o, r in zip(outs, refs):
        assert np.all(np.isfinite(o.combined)) and o.stats.vpls > 0
        assert rel(o.combined, r) < 0.3


def test_a_stale_plan_is_refused_and_other_solvers_warn(animation):
    s = tensor_settings(frame_chunk=2)
    plan = tensor.plan_chunk(animation[:2], s)
    with pytest.raises(ValueError, match="not the scene"):
        tensor.render_frame(animation[2], s, plan, 0)
    with pytest.raises(ValueError, match="other settings"):
        tensor.render_frame(animation[0], dataclasses.replace(s, columns=31), plan, 0)
    tensor.render_frame(animation[0], dataclasses.replace(s, threads=1), plan, 0)
    out = tensor.render_frame(animation[0], tensor_settings(solver="BRUTE_FORCE"), None)
    assert any("renders each frame on its own" in w for w in out.warnings)


def test_auto_chooses_once_per_chunk_on_its_first_frame():
    # few lights: AUTO keeps brute force, and every frame is AUTO's own render of it
    small = moving(occluded_scene(300, 24), 3)
    s = RenderSettings(temporal="TENSOR", frame_chunk=3, target_error=0.05)
    assert tensor.applies(s)
    outs = tensor.render_animation(small, s)
    assert all(np.array_equal(o.combined, render(f, s).combined) for o, f in zip(outs, small))
    assert all("AUTO kept brute force" in o.stats.temporal for o in outs) and not outs[0].warnings
    # many lights: AUTO keeps MRCS on the first frame, and the chunk is clustered once with its rows
    # and summed columns: the frames are those of Tensor MRCS with these settings, near AUTO's target
    big = moving(occluded_scene(6000, 48), 3)  # many: brute force costs more CPU than refining (core.auto.cost)
    plan = tensor.plan_chunk(big, s)
    mrcs = plan.solve_settings
    assert not plan.per_frame and mrcs.solver == "MRCS" and f"MRCS {mrcs.rows}×{mrcs.columns}" in plan.auto
    outs = tensor.render_animation(big, s)
    assert [o.stats.clusterings for o in outs] == [1, 0, 0] and "tensor auto" in outs[0].stats.phase_seconds
    same = tensor.render_animation(big, dataclasses.replace(mrcs, solver="MRCS"))
    assert all(np.array_equal(a.combined, b.combined) for a, b in zip(outs, same))
    for o, f in zip(outs, big):
        assert rel(o.combined, render(f, RenderSettings(solver="BRUTE_FORCE")).combined) < 2 * s.target_error


def test_cancel_is_polled_while_planning(animation):
    calls = []

    def cancelled():
        calls.append(1)
        return len(calls) > 3

    with pytest.raises(RenderCancelled):
        tensor.plan_chunk(animation, tensor_settings(), cancelled=cancelled)


# -- analytic emitters: the frames' ratio over their representatives -----------------------------

def lit_animation(frames=3, res=16, dx=0.6, sky=True):
    """``frames`` scenes of a plane under a square area light (and a uniform sky), a box moving
    along x under the light (dx per frame; its shadow's umbra and penumbrae move)."""
    base = occluded_scene(1, res)
    base.point_lights = dataclasses.replace(base.point_lights, position=np.zeros((0, 3), np.float32),
                                            power=np.zeros((0, 3), np.float32))
    m = np.eye(4)
    m[:3, 3] = [0.3, 0.2, 2.6]
    base.area_lights = AreaLights(matrix=[m], shape=[0], size=[[1.2, 1.2]], power=[[160, 150, 140]])
    if sky:
        base.world_color = np.float32([0.25, 0.3, 0.4])
    return moving(base, frames, dx=dx)


def test_the_frames_ratio_over_representatives_converges_and_is_exact_with_a_column_per_light():
    """A square light and a sky over a moving box, chunks of 3 frames: each frame's representatives
    carry the emitters' shadow ratio (``LightSet.ratio``, as MRCS's), the error falls to brute force
    as the columns grow (mean over seeds), and a column per light is brute force."""
    frames = lit_animation()
    extra = dict(light_budget=48, rows=12, frame_chunk=3)
    refs = [render(s, RenderSettings(solver="BRUTE_FORCE", **extra)).combined for s in frames]
    ratios = []

    def error(columns, seeds=4):
        errs = []
        for seed in range(seeds):
            settings = tensor_settings(columns=columns, seed=seed, **extra)
            plan = tensor.plan_chunk(frames, settings)
            cheap = dataclasses.replace(settings, rows=1, columns=1)  # the hook, not brute force
            for t, s in enumerate(frames):
                hook = tensor.FrameColumns(plan, t)

                def keep(ctx, k, hook=hook):
                    res = hook(ctx, k)
                    ratios.append(res.representatives.ratio)
                    return res
                errs.append(rel(render(s, cheap, solve=keep).combined, refs[t]))
        return float(np.mean(errs))

    errors = [error(c) for c in (4, 10, 24)]
    assert all(r is not None and len(r) == 2 and np.all(np.isfinite(r)) and np.all(r >= 0) for r in ratios)
    assert errors[0] > errors[1] > errors[2] and errors[2] < 0.03, errors
    assert error(100_000, seeds=1) < 2e-5


def test_the_frames_ratio_is_exact_for_an_unoccluded_emitter():
    """One square light over a plane, the box moved away out of its light and the view: N̂_e = D̂_e
    for every pixel, so each frame is brute force at 3 columns of its 64 samples (the exact-D path,
    ``mrcs.RATIO_FROM_REPRESENTATIVES`` False, carries the clusters' error instead)."""
    frames = lit_animation(res=12, dx=0.0, sky=False)
    for s in frames:
        s.vertices = s.vertices.copy()
        s.vertices[PLANE_VERTICES:PLANE_VERTICES + 8, :2] += np.float32([40, 40])
    settings = tensor_settings(rows=8, columns=3, frame_chunk=3, light_budget=64)
    ref = [render(s, dataclasses.replace(settings, solver="BRUTE_FORCE")).combined for s in frames]
    outs = images(tensor.render_animation(frames, settings))
    for o, r in zip(outs, ref):
        np.testing.assert_allclose(o, r, rtol=1e-5, atol=1e-9)
    from core import mrcs
    try:
        mrcs.RATIO_FROM_REPRESENTATIVES = False
        old = images(tensor.render_animation(frames, settings))
    finally:
        mrcs.RATIO_FROM_REPRESENTATIVES = True
    assert rel(old[0], ref[0]) > 1e-3


def test_a_static_chunk_lit_by_emitters_is_clustered_once_and_renders_one_image():
    frames = lit_animation(dx=0.0)
    outs = tensor.render_animation(frames, tensor_settings(columns=10, rows=12, frame_chunk=3, light_budget=48))
    assert [o.stats.clusterings for o in outs] == [1, 0, 0]
    assert all(np.array_equal(o.combined, outs[0].combined) for o in outs)  # the chunk's rows weigh β_e
