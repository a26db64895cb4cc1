"""The ratio estimator in Lightcuts and visibility clustering, and the one walk over the samples
(issues 11 and 14; docs/architecture.md §4).

``matrix.sample_groups`` is the one walk over analytic emitters' samples that D_e
(``exact_factor``) and the glossy lobes' sums (``glossy_factor``) share: each emitter whole and in
order in one group, so the factors do not depend on how the emitters fall into groups.
"""
import numpy as np
import pytest

from scenes import Prepared, glossy_scene


@pytest.fixture(scope="module")
def glossy_lit():
    """scenes.glossy_scene: every analytic kind, shadows, both GGX lobes."""
    return Prepared(glossy_scene(), budget=16)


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
    monkeypatch.setattr(lc, "RATIO_FROM_REPRESENTATIVES", True)
    s = disk_over_plane()
    assert len(s.lights) == 64
    for cut in (4, 16):
        np.testing.assert_allclose(lightcuts(s, cut_size=cut), s.reference, rtol=1e-5, atol=1e-10)
    monkeypatch.setattr(lc, "RATIO_FROM_REPRESENTATIVES", False)
    assert rel(lightcuts(s, cut_size=4), s.reference) > 1e-2


def test_lightcuts_ratio_converges_to_brute_force_as_the_cut_grows(glossy_lit, monkeypatch):
    """Shadows of a box, glossy lobes, four emitters and a plain light, every cut made pure (no
    growth bound): the error against brute force falls as the cut grows, and a cut of every light
    is brute force."""
    from core import lightcuts as lc
    monkeypatch.setattr(lc, "RATIO_FROM_REPRESENTATIVES", True)
    monkeypatch.setattr(lc, "PURE_GROWTH", np.inf)
    s = glossy_lit
    n = len(s.lights)

    def error(cut, seeds=3):
        return np.mean([rel(lightcuts(s, k, cut_size=cut, cut_error=0.0), s.reference) for k in range(seeds)])

    errors = [error(c) for c in (4, 12, 40)]
    assert errors[0] > errors[1] > errors[2], errors
    assert errors[2] < 0.02, errors
    np.testing.assert_allclose(lightcuts(s, cut_size=n), s.reference, rtol=1e-5, atol=1e-9)


def test_lightcuts_without_emitters_is_unchanged_by_the_ratio(monkeypatch):
    """Point lights only (the hall's case): the ratio changes nothing, bit for bit."""
    from core import lightcuts as lc

    from scenes import occluded_scene
    s = Prepared(occluded_scene(200, res=16))
    monkeypatch.setattr(lc, "RATIO_FROM_REPRESENTATIVES", True)
    on = lightcuts(s, cut_size=30)
    monkeypatch.setattr(lc, "RATIO_FROM_REPRESENTATIVES", False)
    np.testing.assert_array_equal(lightcuts(s, cut_size=30), on)


def test_pure_cut_splits_the_nodes_that_mix_emitters(glossy_lit):
    """``light_tree.pure_cut``: every node of the cut that mixes an emitter's samples with other
    lights is replaced by its largest pure descendants: the cut still partitions every light, and
    each node's lights belong to one emitter (or to none)."""
    from core import light_tree
    s = glossy_lit
    tree = light_tree.build(s.lights)
    labels = light_tree.make_slices(s.gp.position, s.gp.normal, s.scale, 64)
    sb = light_tree.slice_bounds(s.gp, labels)
    cut = light_tree.select_cut(tree, sb, np.zeros(len(sb)), 8)
    lo, hi = light_tree.node_emitters(tree, s.lights.emitter)
    assert np.any(lo[cut.node] != hi[cut.node])
    pure = light_tree.pure_cut(tree, cut, lo != hi)
    assert np.all(lo[pure.node] == hi[pure.node]) and np.all(pure.size >= cut.size)
    for k in range(len(pure.size)):
        nodes = pure.node[pure.slice_ == k]
        covered = np.concatenate([tree.order[tree.start[c]:tree.stop[c]] for c in nodes])
        np.testing.assert_array_equal(np.sort(covered), np.arange(len(s.lights)))
        for c in nodes:
            assert len(np.unique(s.lights.emitter[tree.order[tree.start[c]:tree.stop[c]]])) == 1


def test_visibility_clustering_takes_d_from_its_own_block_bit_for_bit(glossy_lit, monkeypatch):
    """Visibility clustering's tiles shade every sample of the emitters their clusters hold in one
    block, so D_e and the glossy sums come from that block's own G (``_EmitterSamples``): the same
    image, bit for bit, as a second pass over all of e's samples per block; and with every light
    its own cluster, brute force."""
    from core import visibility_clustering as vc
    s = glossy_lit
    for clusters in (6, 40):
        one_pass = s.vc(12, clusters, seed=2)
        monkeypatch.setattr(vc._EmitterSamples, "SPARE", 0)  # no such block: D_e over all samples again
        two_passes = s.vc(12, clusters, seed=2)
        monkeypatch.undo()
        np.testing.assert_array_equal(one_pass.radiance, two_passes.radiance)
        assert one_pass.shading_evaluations == two_passes.shading_evaluations
    np.testing.assert_allclose(s.vc(12, len(s.lights), seed=1).radiance, s.reference, rtol=1e-5, atol=1e-9)
