"""Numerical stress tests (docs/architecture.md §7): extreme intensities and scene scales, lights on surfaces
and on top of each other, rows that see no light, degenerate sizes, bad triangles, identical and
nearly parallel columns.

Each case checks that the image has no NaN/Inf, that bad input gives a clear warning or a
``SceneError`` rather than a crash, and, where an exact answer exists, MRCS against brute force.
Hypothesis runs each property on a fixed, derandomised set of examples (deterministic in CI) on
scenes of a few triangles at 1×1 to 16×16 pixels.
"""
import functools

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from core import clustering, shapes
from core.render import render
from core.scene import AreaLights, Camera, Materials, PointLights, Scene, SunLights
from core.settings import RenderSettings

from scenes import Prepared, occluded_scene, plane_scene

STRESS = settings(max_examples=25, deadline=None, derandomize=True, database=None,
                  suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
BRUTE = RenderSettings(solver="BRUTE_FORCE")


def image(out):
    """The RGB of a RenderOutput as float64, after checking that it is finite."""
    rgb = out.combined[..., :3]
    assert np.all(np.isfinite(out.combined)) and out.stats.nonfinite_values == 0
    return rgb.astype(np.float64)


def rel(a, b):
    return float(np.linalg.norm(a - b) / max(np.linalg.norm(b), 1e-300))


def scene_like(s: Scene, **changes) -> Scene:
    """A new Scene with the fields of s, some replaced (re-runs the field checks)."""
    fields = dict(vertices=s.vertices, triangles=s.triangles, material_index=s.material_index,
                  materials=s.materials, point_lights=s.point_lights, sun_lights=s.sun_lights,
                  area_lights=s.area_lights, world_color=s.world_color, camera=s.camera,
                  resolution=s.resolution)
    fields.update(changes)
    return Scene(**fields)


# -- intensities from 1e-6 to 1e6 W in one scene ---------------------------------------------------

def walled_scene(exponents, left, seed, res=16) -> Scene:
    """A 6 m floor split by a 3 m wall at x = 0, seen from above; point lights of power 10^e W over
    the left (left[i]) or right half. No light reaches the other half, so a half lit only by
    1e-6 W lights must come out right on its own, not merely next to the 1e6 W half."""
    v, t, m = shapes.merge([(*shapes.plane(6), 0), (*shapes.box((-0.05, -3, 0), (0.05, 3, 3)), 0)])
    rng = np.random.default_rng(seed)
    n = len(exponents)
    x = rng.uniform(0.2, 2.8, n) * np.where(left, -1, 1)
    pos = np.c_[x, rng.uniform(-2.8, 2.8, n), rng.uniform(0.3, 2.5, n)]
    power = 10.0 ** np.asarray(exponents, np.float64)[:, None] * rng.uniform(0.5, 1, (n, 3))
    return Scene(vertices=v, triangles=t, material_index=m,
                 materials=Materials([[0.7, 0.6, 0.5]], [[0, 0, 0]], ["m"]),
                 point_lights=PointLights(position=pos, power=power),
                 camera=Camera.look_at([0, 0, 12], [0, 0, 0], up=[0, 1, 0], ortho_scale=6.0),
                 resolution=(res, res))


@STRESS
@given(lights=st.lists(st.tuples(st.floats(-6, 6), st.booleans()), min_size=2, max_size=30),
       seed=st.integers(0, 2 ** 16))
@example(lights=[(6.0, True)] * 10 + [(-6.0, False)] * 10, seed=0)  # bright first: 1e12 apart
@example(lights=[(6.0, False)] * 10 + [(-6.0, False)] * 10, seed=1)  # one half, both extremes
def test_intensities_from_1e_6_to_1e6(lights, seed):
    exps, left = (np.array(v) for v in zip(*lights))
    s = walled_scene(exps, left, seed)
    n = len(exps)
    ref = image(render(s, BRUTE))
    out = render(s, RenderSettings(rows=8, columns=max(1, n // 2), seed=seed))
    assert out.warnings == []
    img = image(out)
    # MRCS bounds the total squared error: a half lit by 1e-6 W only may come out black next to a
    # 1e6 W half (its lights join bright clusters whose representative is bright), the image may not
    assert rel(img, ref) < 0.05  # measured: < 1e-3
    # MRCS with a column per light is brute force for every pixel, however faint: each light is
    # its own cluster with weight exactly 1 (regression: a faint cluster after bright ones lost
    # its weight to cancellation in one prefix sum of all norms and came out black or off by %)
    p = Prepared(s)
    exact = p.mrcs(8, n, seed)
    np.testing.assert_allclose(exact.radiance, p.reference, rtol=1e-6, atol=0)


# -- scene scale from 1e-3 to 1e4 ------------------------------------------------------------------

def scaled_scene(k: float) -> Scene:
    """occluded_scene's floor and box × k with every emitter kind: point lights (two of them
    spheres), a spot, an area light, a sun disc; powers × k² so the irradiance, and so the image,
    does not depend on k. Two lights sit 1 cm × k above the floor, where contact shadows and
    self-occlusion depend on the ray offsets."""
    base = occluded_scene(40, 16)
    lights = base.point_lights
    pos = lights.position.astype(np.float64)
    pos[:2, 2] = 0.01
    radius = np.zeros(len(pos))
    radius[2:4] = [0.2, 0.3]
    size = np.full(len(pos), 4.0)
    size[4] = 0.6  # a spot cone
    cam = Camera.look_at(np.array([0, -6, 6]) * k, [0, 0, 0], fov_y=0.8)
    cam.clip_start, cam.clip_end = cam.clip_start * k, cam.clip_end * k
    area = np.eye(4)
    area[:3, 3] = np.array([1.5, 1.5, 2.0]) * k
    return scene_like(base, vertices=base.vertices * np.float32(k), camera=cam,
                      point_lights=PointLights(position=pos * k, power=lights.power * k * k, radius=radius * k,
                                               spot_size=size),
                      area_lights=AreaLights(matrix=[area], shape=[0], size=[[0.5 * k, 0.5 * k]],
                                             power=[[100 * k * k, 80 * k * k, 60 * k * k]]),
                      sun_lights=SunLights(direction=[[0.3, 0.2, -1]], strength=[[2, 2, 2]], angle=[0.1]))


def scale_settings(solver, bounces):
    return RenderSettings(solver=solver, rows=10, columns=20, light_budget=8, seed=1, indirect_bounces=bounces,
                          vpl_count=200)


@functools.lru_cache(maxsize=None)
def unit_scale_image(solver, bounces):
    return image(render(scaled_scene(1.0), scale_settings(solver, bounces)))


@STRESS
@given(log_k=st.floats(-3, 4), solver=st.sampled_from(["BRUTE_FORCE", "MRCS"]), bounces=st.sampled_from([0, 1]))
@example(log_k=-3.0, solver="MRCS", bounces=1)
@example(log_k=4.0, solver="MRCS", bounces=1)
def test_the_same_scene_at_any_scale_gives_the_same_image(log_k, solver, bounces):
    # ray offsets, d_clamp, sample spacings and degeneracy thresholds are all relative to the
    # bounding box, so only float32 rounding may differ (measured: 5e-7 of the maximum)
    out = render(scaled_scene(10.0 ** log_k), scale_settings(solver, bounces))
    assert out.warnings == [] and out.stats.solver == solver
    ref = unit_scale_image(solver, bounces)
    np.testing.assert_allclose(image(out), ref, rtol=0, atol=1e-4 * ref.max())


# -- a light exactly on a surface, coincident duplicates ------------------------------------------

ROOM = occluded_scene(30, 16, seed=5)  # a floor and a box on it: axis-aligned faces
FACE_AXIS = np.argmax(np.abs(np.cross(*(ROOM.vertices[ROOM.triangles[:, 1:]] - ROOM.vertices[ROOM.triangles[:, :1]])
                                      .transpose(1, 0, 2))), axis=1)  # the normal axis of each triangle


@STRESS
@given(tri=st.integers(0, len(ROOM.triangles) - 1),
       a=st.one_of(st.sampled_from([0.0, 0.5, 1.0]), st.floats(0, 1)),
       b=st.one_of(st.sampled_from([0.0, 0.5, 1.0]), st.floats(0, 1)),
       log_power=st.floats(-6, 6), radius=st.sampled_from([0.0, 0.0, 0.05]))
@example(tri=4, a=0.0, b=0.5, log_power=6.0, radius=0.0)  # the centre of the box top; 1e6 W
def test_light_exactly_on_a_surface(tri, a, b, log_power, radius):
    if a + b > 1:  # fold into the triangle
        a, b = 1 - a, 1 - b
    v = ROOM.vertices.astype(np.float64)[ROOM.triangles[tri]]
    on = v[0] + a * (v[1] - v[0]) + b * (v[2] - v[0])  # a corner, an edge or inside the face
    lights = ROOM.point_lights
    s = scene_like(ROOM, point_lights=PointLights(
        position=np.r_[[on], lights.position], power=np.r_[[[10.0 ** log_power] * 3], lights.power],
        radius=np.r_[radius, np.zeros(len(lights))]))
    for settings_ in (BRUTE, RenderSettings(rows=8, columns=12)):
        out = render(s, settings_)
        image(out)
        assert out.warnings == []
    p = Prepared(s, budget=8)
    np.testing.assert_allclose(p.mrcs(8, len(p.lights), seed=0).radiance, p.reference, rtol=1e-6, atol=0)
    if radius == 0:
        # it lights nothing in its own plane: n·ω = 0 there, exactly (the faces are axis-aligned)
        alone = Prepared(scene_like(s, point_lights=PointLights(position=[on], power=[[10.0 ** log_power] * 3])))
        axis = FACE_AXIS[tri]
        coplanar = alone.gp.position[:, axis] == np.float32(on[axis])
        assert np.all(alone.reference[coplanar] == 0)
        assert np.all(np.isfinite(alone.reference))


def duplicated(s: Scene, copies, seed) -> Scene:
    """s with its i-th point light replaced by copies[i] lights at the same point that share its
    power, in shuffled order."""
    pl = s.point_lights
    copies = np.asarray(copies)
    pos = np.repeat(pl.position, copies, 0)
    power = np.repeat(pl.power.astype(np.float64) / copies[:, None], copies, 0)
    order = np.random.default_rng(seed).permutation(len(pos))
    return scene_like(s, point_lights=PointLights(position=pos[order], power=power[order]))


@STRESS
@given(copies=st.lists(st.integers(1, 30), min_size=1, max_size=5), extra=st.integers(0, 3),
       seed=st.integers(0, 2 ** 16))
@example(copies=[25, 25, 25], extra=0, seed=0)
def test_coincident_duplicates_are_one_light_to_mrcs(copies, extra, seed):
    # k copies of a light at one point, each with 1/k of its power, light the scene as it does
    s = occluded_scene(len(copies), 16, seed=seed)
    d = duplicated(s, copies, seed)
    np.testing.assert_allclose(image(render(d, BRUTE)), image(render(s, BRUTE)), rtol=2e-5, atol=1e-7)
    # and their reduced columns are identical, so MRCS needs one cluster per distinct point to be
    # exact (regression: copies drawn as separate sampling-phase centres held a cluster each, so the
    # budget ran out with different lights still sharing a cluster: 20-50 % error)
    p = Prepared(d)
    res = p.mrcs(16, len(copies) + extra, seed)
    np.testing.assert_allclose(res.radiance, p.reference, rtol=1e-5, atol=1e-9 * p.reference.max())


@STRESS
@given(sizes=st.lists(st.integers(1, 40), min_size=1, max_size=8), dim=st.integers(3, 24),
       spare=st.integers(0, 4), seed=st.integers(0, 2 ** 16))
def test_identical_columns_never_share_a_cluster_with_others(sizes, dim, spare, seed):
    # groups of identical columns (many lights at one point): with a cluster per group to spare
    # the clustering separates every group, and costs stay ≥ 0 without NaN
    rng = np.random.default_rng(seed)
    groups = np.abs(rng.standard_normal((len(sizes), dim))).astype(np.float32) * rng.uniform(1e-3, 1e3, (len(sizes), 1))
    group = rng.permutation(np.repeat(np.arange(len(sizes)), sizes))
    rho = groups[group]
    labels = clustering.cluster_columns(rho, len(sizes) + spare, np.random.default_rng(seed))
    for k in np.unique(labels):
        assert len(np.unique(group[labels == k])) == 1
    costs = clustering.cluster_costs(rho, clustering.column_norms(rho), labels)
    assert np.all(np.isfinite(costs)) and np.all(costs >= 0)
    norms = clustering.column_norms(rho)
    assert costs.sum() <= 1e-9 * norms.sum() ** 2


# -- an all-zero reduced matrix -----------------------------------------------------------------

def lights_below_the_floor(n=40, seed=0):
    rng = np.random.default_rng(seed)
    return PointLights(position=np.c_[rng.uniform(-2, 2, (n, 2)), -rng.uniform(0.1, 1, n)], power=np.full((n, 3), 50.0))


def spots_on_a_corner(n=40, seed=0):
    """Narrow spots that light a few pixels near one corner of plane_scene, so a handful of rows
    most likely misses them."""
    rng = np.random.default_rng(seed)
    pos = np.tile([1.9, 1.9, 1.0], (n, 1)) + rng.uniform(-0.01, 0.01, (n, 3))
    return PointLights(position=pos, power=rng.uniform(10, 100, (n, 3)), direction=np.tile([0, 0, -1.0], (n, 1)),
                       spot_size=np.full(n, 0.05))


@pytest.mark.parametrize("lights", [lights_below_the_floor(), spots_on_a_corner()], ids=["facing-away", "missed"])
def test_rows_that_see_no_light_warn(lights):
    s = plane_scene(16, point_lights=lights)
    ref = image(render(s, BRUTE))
    out = render(s, RenderSettings(solver="MRCS", rows=4, columns=8))
    img = image(out)
    assert out.stats.solver == "MRCS"
    assert any("see none of the 40 lights" in w for w in out.warnings), out.warnings
    # the brightest lights with weight 1 each: a partial sum, never more than the truth
    assert np.all(img <= ref * (1 + 1e-6) + 1e-12)
    # with a column for every light nothing is lost, and nothing needs saying
    full = render(s, RenderSettings(solver="MRCS", rows=4, columns=40))
    np.testing.assert_allclose(image(full), ref, rtol=1e-6)
    assert full.warnings == []


# -- degenerate sizes: more columns than lights, more rows than gather points, 1×1, one light -----

@STRESS
@given(w=st.integers(1, 6), h=st.integers(1, 6), n=st.integers(1, 40), rows=st.integers(1, 60),
       columns=st.integers(1, 50), seed=st.integers(0, 2 ** 16))
@example(w=1, h=1, n=1, rows=1, columns=1, seed=0)
@example(w=1, h=1, n=40, rows=5, columns=3, seed=0)
@example(w=6, h=2, n=30, rows=60, columns=2, seed=0)
def test_tiny_images_few_lights_and_oversized_budgets(w, h, n, rows, columns, seed):
    s = occluded_scene(n, 1, seed=seed)
    s.resolution = (w, h)
    s.point_lights.power[:] = s.point_lights.power[:, :1]  # white lights: see the 1×1 case below
    out = render(s, RenderSettings(rows=rows, columns=columns, seed=seed))
    img = image(out)
    assert out.warnings == []
    if out.stats.solver == "MRCS":
        assert 1 <= out.stats.rows <= out.stats.gather_points
    ref = image(render(s, BRUTE))
    if w * h == 1:
        # one gather point is its own only row, where white lights' reduced columns are all
        # parallel (RGB ∝ the albedo): every cluster costs 0 and MRCS is exact
        np.testing.assert_allclose(img, ref, rtol=1e-5)
    # columns ≥ lights is exact at any row count, even one above the number of gather points
    p = Prepared(s)
    res = p.mrcs(rows, n + columns, seed)
    assert len(np.unique(res.rows)) == len(res.rows) <= len(p.gp)
    np.testing.assert_allclose(res.radiance, p.reference, rtol=1e-6, atol=0)


# -- degenerate, NaN and Inf triangles ------------------------------------------------------------

BAD_KINDS = {  # name: (three corners or vertex indices, the warning that counts it)
    "nan": ([[np.nan, 0, 1], [0, 0, 1], [1, 1, 1]], "NaN or infinite vertices"),
    "inf": ([[np.inf, 0, 1], [0, 0, 1], [1, 1, 1]], "NaN or infinite vertices"),
    "-inf": ([[0, 0, 1], [0, -np.inf, 1], [1, 1, -np.inf]], "NaN or infinite vertices"),
    "collinear": ([[0, 0, 1], [1, 1, 1], [2, 2, 1]], "zero-area"),
    "repeated": ([[0, 0, 1], [0, 0, 1], [1, 0, 1]], "zero-area"),
    "point": ([[0.3, 0.2, 1]] * 3, "zero-area"),
    "out-of-range": ("high", "out-of-range vertex indices"),
    "negative": ("negative", "out-of-range vertex indices"),
}


def with_bad_triangles(s: Scene, kinds, offsets, slots, loose):
    """s with a bad triangle of each kind inserted before triangle slots[i], its corners moved by
    offsets[i] (far ones stretch the box of all vertices), and loose vertices (in no triangle)."""
    v = [s.vertices.astype(np.float64)]
    n = len(s.vertices)
    tris, mats = list(s.triangles), list(s.material_index)
    for kind, off, slot in zip(kinds, offsets, slots):
        corners, _ = BAD_KINDS[kind]
        if isinstance(corners, str):
            t = [0, 1, n + 10 ** 6] if corners == "high" else [0, -1, 2]
        else:
            v.append(np.asarray(corners, np.float64) + off)
            t = [n, n + 1, n + 2]
            n += 3
        slot = min(slot, len(tris))
        tris.insert(slot, t)
        mats.insert(slot, 0)
    v.append(np.asarray(loose, np.float64).reshape(-1, 3))
    return scene_like(s, vertices=np.concatenate(v), triangles=tris, material_index=mats)


CLEAN = occluded_scene(30, 16, seed=7)
CLEAN.point_lights.position[:10, 2] = 0.01  # contact shadows: a stretched box (epsilon) would show


@functools.lru_cache(maxsize=None)
def clean_image(bounces):
    return image(render(CLEAN, RenderSettings(solver="BRUTE_FORCE", indirect_bounces=bounces, vpl_count=200)))


@STRESS
@given(bad=st.lists(st.tuples(st.sampled_from(sorted(BAD_KINDS)), st.sampled_from([0.0, 50.0, -1e4, 1e5]),
                              st.integers(0, 30)), min_size=0, max_size=6),
       loose=st.lists(st.sampled_from([[0, 0, 0], [1e4, 0, 0], [0, -3e4, 1e4]]), max_size=2),
       bounces=st.sampled_from([0, 1]))
@example(bad=[("nan", 0.0, 99), ("repeated", 0.0, 99), ("out-of-range", 0.0, 99)], loose=[], bounces=0)
@example(bad=[("collinear", 1e5, 0)], loose=[], bounces=1)  # far away: used to move the epsilons
@example(bad=[], loose=[[1e4, 0, 0]], bounces=1)  # a loose vertex far away: likewise
def test_bad_triangles_are_skipped_with_a_count_and_change_nothing(bad, loose, bounces):
    kinds = [k for k, _, _ in bad]
    s = with_bad_triangles(CLEAN, kinds, [o for _, o, _ in bad], [i for _, _, i in bad], loose)
    out = render(s, RenderSettings(solver="BRUTE_FORCE", indirect_bounces=bounces, vpl_count=200))
    for message in {BAD_KINDS[k][1] for k in kinds}:
        count = sum(BAD_KINDS[k][1] == message for k in kinds)
        assert any(w.startswith(f"{count} ") and message in w for w in out.warnings), (message, out.warnings)
    assert len(out.warnings) == len({BAD_KINDS[k][1] for k in kinds})
    # the same image: the box, ray offsets and d_clamp come from the kept triangles only
    np.testing.assert_allclose(image(out), clean_image(bounces), rtol=1e-6, atol=1e-9)


def test_only_bad_triangles_render_the_world():
    s = with_bad_triangles(CLEAN, sorted(BAD_KINDS), [0.0] * len(BAD_KINDS), [0] * len(BAD_KINDS), [])
    s = scene_like(s, triangles=s.triangles[:len(BAD_KINDS)], material_index=s.material_index[:len(BAD_KINDS)],
                   world_color=[0.1, 0.2, 0.3])
    out = render(s)
    assert any("no renderable geometry" in w for w in out.warnings)
    np.testing.assert_allclose(image(out), np.broadcast_to([0.1, 0.2, 0.3], image(out).shape), rtol=1e-6)


# -- float32 cancellation in the cluster cost -----------------------------------------------------

@STRESS
@given(log_scale=st.floats(-20, 30), log_noise=st.one_of(st.just(-np.inf), st.floats(-12, 0)),
       n=st.integers(2, 40), dim=st.integers(3, 30), clusters=st.integers(1, 12), seed=st.integers(0, 2 ** 16))
@example(log_scale=30.0, log_noise=-9.0, n=40, dim=30, clusters=5, seed=0)  # huge, nearly parallel
@example(log_scale=0.0, log_noise=-np.inf, n=10, dim=3, clusters=3, seed=0)  # exactly parallel
def test_cluster_costs_of_nearly_parallel_float32_columns(log_scale, log_noise, n, dim, clusters, seed):
    # reduced columns are float32 (the matrix rows); costs are float64 differences of nearly equal
    # squares W² − ‖Σρ‖², clamped at 0. Their rounding error is a few ulps of W², never a NaN,
    # a negative cost or a cost far from the pairwise definition.
    rng = np.random.default_rng(seed)
    base = rng.random(dim) + 0.1
    lengths = rng.uniform(0.5, 2.0, n)[:, None] * 10.0 ** log_scale
    rho = (lengths * (base + 10.0 ** log_noise * rng.random((n, dim)))).astype(np.float32)
    norms = clustering.column_norms(rho)
    W2 = norms.sum() ** 2
    assert np.isfinite(W2)
    cost = clustering.cluster_cost(rho, norms)
    assert 0 <= cost == pytest.approx(clustering.pairwise_cost(rho.astype(np.float64)), abs=1e-12 * W2)
    left, cl, cr = clustering.best_split(rho, norms, np.random.default_rng(seed))
    assert 0 < left.sum() < n and 0 <= cl and 0 <= cr and cl + cr <= cost + 1e-12 * W2
    labels = clustering.cluster_columns(rho, clusters, np.random.default_rng(seed), norms)
    assert labels.min() == 0 and labels.max() < min(clusters, n)
    per = clustering.cluster_costs(rho, norms, labels)
    assert np.all(np.isfinite(per)) and np.all(per >= 0) and per.sum() <= cost + 1e-12 * W2
