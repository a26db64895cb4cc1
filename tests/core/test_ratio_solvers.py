"""The ratio estimator in Lightcuts and visibility clustering, and the one walk over the samples
(issues 11 and 14; docs/architecture.md §4).

``matrix.sample_groups`` is the one walk over analytic emitters' samples that D_e
(``exact_factor``) and the glossy lobes' sums (``glossy_factor``) share: each emitter whole and in
order in one group, so the factors do not depend on how the emitters fall into groups.
"""
import numpy as np
import pytest

from scenes import Prepared


@pytest.fixture(scope="module")
def glossy_lit():
    """A glossy dielectric plane (roughness 0.3) with a coated box on it, under a square light, a
    disk light, a sphere light and a sky: every analytic kind, shadows, both GGX lobes."""
    from core import shapes
    from core.scene import AREA_DISK, AREA_SQUARE, AreaLights, Camera, Materials, PointLights, Scene
    v, t, m = shapes.merge([(*shapes.plane(4), 0), (*shapes.box((-0.3, -0.3, 0), (0.3, 0.3, 0.4)), 1)])
    mats = Materials([[0.5, 0.5, 0.5], [0.2, 0.3, 0.6]], [[0, 0, 0]] * 2, ["floor", "box"], roughness=[0.3, 0.5],
                     specular_f0=[0.04, 0.04], coat_weight=[0.0, 1.0], coat_roughness=[0.03, 0.1])
    m1, m2 = np.eye(4), np.eye(4)
    m1[:3, 3] = [0.4, 0.3, 0.9]
    m2[:3, 3] = [-0.7, -0.2, 0.7]
    s = Scene(vertices=v, triangles=t, material_index=m, materials=mats,
              area_lights=AreaLights(matrix=[m1, m2], shape=[AREA_SQUARE, AREA_DISK], size=[[0.6, 0.6], [0.4, 0.4]],
                                     power=[[30.0] * 3, [15.0] * 3]),
              point_lights=PointLights(position=[[0.9, -0.8, 0.5]], power=[[20.0] * 3], radius=[0.1]),
              camera=Camera.look_at([0, -3, 2.5], [0, 0, 0], fov_y=0.8), resolution=(20, 20))
    s.world_color = np.float32([0.05, 0.06, 0.08])
    return Prepared(s, budget=16)


def test_the_factors_do_not_depend_on_the_groups_of_the_sample_walk(glossy_lit, monkeypatch):
    """D_e's factor and the glossy factor (with its Fresnel corrections) over all emitters at once
    equal those of each emitter alone and those with one emitter per group, bit for bit: the
    walk keeps every emitter whole and in order."""
    from core import matrix
    s = glossy_lit
    em = s.lights.emitters
    index = np.arange(len(em))
    assert len(index) >= 4 and np.all(em.start[1:] > em.start[:-1])
    rows = s.gp.f0[:, 0] > 0  # receivers with the base GGX lobe
    p, n, v, a = s.gp.position[rows], s.gp.normal[rows], s.gp.view[rows], s.gp.alpha[rows].astype(np.float64)
    eta = np.full(len(p), 1.5)

    def factors():
        return [matrix.exact_factor(p, n, em, index)] + list(matrix.glossy_factor(p, n, v, a, em, index, True, eta))

    together = factors()
    assert np.all(np.isfinite(together[0])) and np.any(together[0] > 0)
    alone = [np.concatenate(x, axis=1) for x in zip(*[
        [matrix.exact_factor(p, n, em, [e])] + list(matrix.glossy_factor(p, n, v, a, em, [e], True, eta))
        for e in index])]
    monkeypatch.setattr(matrix, "BLOCK_ELEMENTS", len(p))  # about one sample per group: one emitter each
    apart = factors()
    for x, y, z in zip(together, alone, apart):
        np.testing.assert_array_equal(x, y)
        np.testing.assert_array_equal(x, z)


def disk_over_plane(budget=64):
    """A disk light (64 samples) over a plane, nothing in between: brute force is U_e exactly."""
    from core.scene import AREA_DISK, AreaLights

    from scenes import plane_scene
    m = np.eye(4)
    m[:3, 3] = [0.3, 0.0, 0.7]
    lights = AreaLights(matrix=[m], shape=[AREA_DISK], size=[[0.8, 0.8]], power=[[20.0] * 3])
    return Prepared(plane_scene(res=16, area_lights=lights), budget=budget)


def lightcuts(s, seed=0, **settings):
    from core import lightcuts as lc
    return lc.solve(s.context(seed, **settings)).radiance


def rel(img, ref):
    return float(np.linalg.norm(img - ref) / np.linalg.norm(ref))


def test_lightcuts_ratio_is_exact_for_an_unoccluded_emitter(monkeypatch):
    """A cut of 4 nodes over the disk's 64 samples: every point sees all of its representatives, so
    N̂_e = D̂_e and it gets U_e, brute force's closed form; dividing by all 64 samples' D_e instead
    keeps the representatives' noise in the unshadowed sum."""
    from core import lightcuts as lc
    s = disk_over_plane()
    assert len(s.lights) == 64
    for cut in (4, 16):
        np.testing.assert_allclose(lightcuts(s, cut_size=cut), s.reference, rtol=1e-5, atol=1e-10)
    monkeypatch.setattr(lc, "RATIO_FROM_REPRESENTATIVES", False)
    assert rel(lightcuts(s, cut_size=4), s.reference) > 1e-2


def test_lightcuts_ratio_converges_to_brute_force_as_the_cut_grows(glossy_lit):
    """Shadows of a box, glossy lobes, four emitters and a plain light: the error against brute
    force falls as the cut grows, and a cut of every light is brute force."""
    s = glossy_lit
    n = len(s.lights)

    def error(cut, seeds=3):
        return np.mean([rel(lightcuts(s, k, cut_size=cut, cut_error=0.0), s.reference) for k in range(seeds)])

    errors = [error(c) for c in (4, 12, 40)]
    assert errors[0] > errors[1] > errors[2], errors
    assert errors[2] < 0.02, errors
    np.testing.assert_allclose(lightcuts(s, cut_size=n), s.reference, rtol=1e-5, atol=1e-9)


def test_lightcuts_keeps_exact_d_for_emitters_a_node_mixes():
    """``lightcuts.slice_tasks``: per slice, the representatives of emitters whose samples lie only in
    pure nodes of the cut (and of no emitter) form the ratio's task; an emitter that a node mixes
    with another keeps the exact D_e, in a second task; without analytic emitters one task."""
    from types import SimpleNamespace

    from core import lightcuts as lc
    from core.analytic import POLYGON, Emitters
    from core.lights import ORIENTED, LightSet
    samples = LightSet.make(ORIENTED, np.zeros((6, 3)), np.ones((6, 3)))
    table = Emitters.make(POLYGON, [1.0, 1.0, 1.0], samples, [0, 2, 4, 6])
    lights = LightSet.concatenate([samples, LightSet.make(ORIENTED, np.zeros((1, 3)), np.ones((1, 3)))])
    lights.emitter[:6] = [0, 0, 1, 1, 2, 2]
    lights.emitters = table
    # nodes: 0 pure e0, 1 pure e1, 2 mixes e1 and e2, 3 pure e2, 4 the plain light
    pure = (np.array([0, 1, 1, 2, -1]), np.array([0, 1, 2, 2, -1]))
    cut = SimpleNamespace(slice_=np.array([0, 0, 0, 1, 1, 1]), node=np.array([0, 2, 4, 0, 1, 3]),
                          size=np.array([3, 3]))
    light = np.array([1, 4, 6, 0, 2, 5])
    weight = np.array([2.0, 3.0, 1.0, 2.0, 2.0, 2.0])
    points = [np.array([0, 1]), np.array([2])]
    tasks = lc.slice_tasks(lights, cut, light, weight, points, pure)
    # slice 0: e0's and the plain light's representatives by the ratio, e2's (node 2 mixes it) exact
    assert [len(t[1]) for t in tasks] == [2, 1, 3]
    assert [t[1].ratio is not None for t in tasks] == [True, False, True]
    np.testing.assert_array_equal(tasks[0][1].emitter, [0, -1])
    np.testing.assert_array_equal(tasks[1][1].emitter, [2])
    np.testing.assert_array_equal(tasks[1][1].intensity, [[3.0] * 3])
    np.testing.assert_array_equal(tasks[2][1].emitter, [0, 1, 2])
    assert all(t[0] is p for t, p in zip(tasks, [points[0], points[0], points[1]]))
    plain = lights.plain()
    assert [len(t[1]) for t in lc.slice_tasks(plain, cut, light, weight, points, pure)] == [3, 3]


def test_lightcuts_without_emitters_is_unchanged_by_the_ratio(monkeypatch):
    """Point lights only (the hall's case): the ratio changes nothing, bit for bit."""
    from core import lightcuts as lc

    from scenes import occluded_scene
    s = Prepared(occluded_scene(200, res=16))
    on = lightcuts(s, cut_size=30)
    monkeypatch.setattr(lc, "RATIO_FROM_REPRESENTATIVES", False)
    np.testing.assert_array_equal(lightcuts(s, cut_size=30), on)
