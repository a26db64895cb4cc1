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
