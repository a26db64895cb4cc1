"""RowCol's direct and indirect light against Cycles: the Cornell box's direct light at the default
light budget, the box with one diffuse bounce (virtual point lights), and the add-on's Indirect
settings.

**Direct light.** The lamp is an emissive quad 1 cm under the ceiling, emitting from both faces.
Its unshadowed light is exact at every receiver (Lambert's polygon formula, core/analytic.py) and
its 64 samples (the default budget) only estimate the shadows' visibility ratio. Cycles (2048 spp
× 2 seeds, max_bounces = 0) has σ ≈ 0.04 %; RowCol's own noise between seeds is 0.04 %, and it
changes by < 0.05 % from 64 to 16384 samples. The tolerance is

    ‖R − C‖/‖C‖ ≤ 3σ + 3σ_R + 0.5 %,   |mean R/mean C − 1| ≤ 3σ_mean + 3σ_R,mean + 0.4 %,

whose model terms are what is left between the two renderers once the light set is exact: measured
0.35 % in L2 and +0.24 % in the mean, the same with 16384 samples and with the sample-only light set
at 16384 samples (so it is not the light set; the receivers are Principled BSDFs with their
dielectric specular layer). The sample-only light set that preceded it (issue 11) was 84 % off in
L2 and 50 % dark at this budget (the ceiling above the lamp), and test_cycles_units.py needed 2048
samples, 8 × 8 gather points per pixel and a 3 % model term for the same box.

**One bounce.**

Cycles renders the imported Cornell box (its emissive quad is the only light) with max_bounces =
diffuse_bounces = 1 and every other bounce 0, no denoising, no adaptive sampling, no sample
clamping, twice with different seeds: σ = ‖C₁ − C₂‖ / (2‖C‖) is the relative noise of their mean C
and must be below 1 %. Its pixel filter is narrowed to 0.01 px, so both renderers see the pixel
centre (RowCol's pixel_samples = 1): at Cycles' default 1.5 px the bright sliver of ceiling right
above the lamp needs 8 × 8 gather points per pixel to match (test_cycles_units.py), 64× the rays.

RowCol renders it with brute force, 10 000 light paths (≈ 9 100 VPLs; the box is open at the
front) and 256 lamp samples (the lamp's unshadowed light is exact, so its near field on the
ceiling no longer needs samples closer than the 1 cm gap, as the 8192 of the sample-only light set
did), twice with different seeds for RowCol's own noise σ_R, at d_clamp = c and c/2. The clamp
bias is about linear in d_clamp (tests/core/test_vpl.py), so R(c/2) − R(c) estimates the bias left
at c/2, and twice that the bias at c. The tolerance is

    ‖R − C‖/‖C‖ ≤ 3σ + 3σ_R + bias(c) + 0.5 %,   |mean R/mean C − 1| ≤ 3σ_mean + 3σ_R,mean + bias + 0.4 %,

where the model terms are the direct light's (above; they were 1 % and 0.5 % with the
sample-only light set, whose lamp near field was within 0.6 % of Cycles with 8192 samples).
Halving d_clamp must move RowCol toward Cycles: checked at
c = 0.1 (its bias, ≈ 0.8 % of the mean, is well above the VPL noise) and reported at the default
c = 0.01 (its bias, < 0.01 %, is below the noise). A missing π or ρ in the VPL intensity, or a wrong
path flux, is ≥ 15 % off in the mean (indirect light is 17 % of this image) and fails.
"""
import math

import numpy as np
import pytest

import addon_util as au

pytestmark = pytest.mark.usefixtures("rowcol")

RES = (32, 32)
CYCLES_SAMPLES = 2048
MODEL, MODEL_MEAN = 0.005, 0.004  # direct light: RowCol against Cycles once the light set is exact
LAMP_SAMPLES = 256


def cornell_scene():
    return au.import_cornell_box(*RES)


def cycles_one_bounce(scene, tmp_path, seed):
    # filter 0.01 px: the pixel centre, as RowCol's single gather point per pixel
    return au.cycles_render(scene, tmp_path / f"cycles_gi_{seed}.exr", CYCLES_SAMPLES, seed,
                            diffuse_bounces=1, filter_width=0.01)


def rowcol_image(ex, clamp, seed, compensation=0):
    """A brute-force render of the exported scene with one indirect bounce: (h, w, 3); the clamp's
    compensation off by default (the clamp's own bias is what the test below measures)."""
    from rowcol.core.render import render
    from rowcol.core.settings import RenderSettings
    r = render(ex.scene, RenderSettings(solver="BRUTE_FORCE", light_budget=LAMP_SAMPLES, indirect_bounces=1,
                                        vpl_count=10000, clamp=clamp, seed=seed, clamp_compensation=compensation))
    assert r.stats.vpls > 8000 and r.stats.path_rays == 10000
    return r.combined[..., :3].astype(np.float64)


def test_cornell_box_direct_light_against_cycles(tmp_path):
    scene = cornell_scene()
    c1, c2 = au.cycles_pair(scene, tmp_path, "cycles_direct", CYCLES_SAMPLES, filter_width=0.01)
    cyc = 0.5 * (c1 + c2)
    norm, mean = np.linalg.norm(cyc), cyc.mean()
    sigma, sigma_mean = au.cycles_noise(c1, c2)
    assert sigma < 0.005, "Cycles is not converged enough for this test"

    from rowcol.core.render import render
    from rowcol.core.settings import RenderSettings
    scene.render.engine = 'ROWCOL'
    ex = au.export_current(scene)
    a, b = (render(ex.scene, RenderSettings(solver="BRUTE_FORCE", seed=seed)).combined[..., :3].astype(np.float64)
            for seed in (0, 1))  # the default light budget, 64 samples
    sigma_r = np.linalg.norm(a - b) / (2 * norm)
    sigma_r_mean = abs(a.mean() - b.mean()) / (2 * mean)
    img = 0.5 * (a + b)
    err, ratio = np.linalg.norm(img - cyc) / norm, img.mean() / mean
    tol = 3 * sigma + 3 * sigma_r + MODEL
    tol_mean = 3 * sigma_mean + 3 * sigma_r_mean + MODEL_MEAN
    msg = (f"direct light: rel L2 {err:.4f} (tolerance {tol:.4f}; Cycles σ {sigma:.4f}, RowCol σ {sigma_r:.4f}), "
           f"mean ratio {ratio:.4f} (tolerance {tol_mean:.4f})")
    print("\n" + msg)
    assert err <= tol, msg
    assert abs(ratio - 1) <= tol_mean, msg


def test_cornell_box_one_diffuse_bounce_against_cycles(tmp_path):
    scene = cornell_scene()
    c1 = cycles_one_bounce(scene, tmp_path, 1)
    c2 = cycles_one_bounce(scene, tmp_path, 2)
    cyc = 0.5 * (c1 + c2)
    norm, mean = np.linalg.norm(cyc), cyc.mean()
    sigma = np.linalg.norm(c1 - c2) / (2 * norm)
    sigma_mean = abs(c1.mean() - c2.mean()) / (2 * mean) + sigma / math.sqrt(cyc.size)
    print(f"\nCycles (one bounce, {CYCLES_SAMPLES} spp × 2): noise {sigma:.4f}, mean {mean:.5f}")
    assert sigma < 0.01, "Cycles is not converged enough for this test"

    scene.render.engine = 'ROWCOL'
    ex = au.export_current(scene)
    # c = 0.1 and c/2: the mean of two seeds each, whose difference is RowCol's noise
    pairs = {c: (rowcol_image(ex, c, 0), rowcol_image(ex, c, 1)) for c in (0.1, 0.05)}
    res = {}
    for c, (a, b) in pairs.items():
        res[c] = dict(img=0.5 * (a + b), sigma_r=np.linalg.norm(a - b) / (2 * norm),
                      sigma_r_mean=abs(a.mean() - b.mean()) / (2 * mean))
    # the default c = 0.01 and c/2: one seed, whose noise is √2 that of a two-seed mean
    for c in (0.01, 0.005):
        res[c] = dict(img=rowcol_image(ex, c, 0), sigma_r=math.sqrt(2) * res[0.05]["sigma_r"],
                      sigma_r_mean=math.sqrt(2) * res[0.05]["sigma_r_mean"])
    for c, r in res.items():
        r["err"] = np.linalg.norm(r["img"] - cyc) / norm
        r["ratio"] = r["img"].mean() / mean
        print(f"RowCol clamp {c:<6}: rel L2 {r['err']:.4f}, mean ratio {r['ratio']:.4f} "
              f"(RowCol noise {r['sigma_r']:.4f})")

    for c, half in ((0.1, 0.05), (0.01, 0.005)):
        a, b = res[c], res[half]
        # the same VPLs at both clamps (same seeds): the step is the clamping bias, ≈ half the bias at c
        step = np.linalg.norm(b["img"] - a["img"]) / norm
        step_mean = (b["img"].mean() - a["img"].mean()) / mean
        assert step_mean >= 0  # a smaller clamp only adds light
        for r, bias, bias_mean, name in ((a, 2 * step, 2 * step_mean, f"clamp {c}"),
                                         (b, step, step_mean, f"clamp {half}")):
            tol = 3 * sigma + 3 * r["sigma_r"] + bias + MODEL
            tol_mean = 3 * sigma_mean + 3 * r["sigma_r_mean"] + bias_mean + MODEL_MEAN
            msg = (f"{name}: rel L2 {r['err']:.4f} (tolerance {tol:.4f}), mean ratio {r['ratio']:.4f} "
                   f"(tolerance {tol_mean:.4f}), clamping bias ≈ {bias:.4f} in L2, {bias_mean:.4f} in the mean")
            print(msg)
            assert r["err"] <= tol, msg
            assert abs(r["ratio"] - 1) <= tol_mean, msg
    # halving d_clamp where its bias dominates moves RowCol toward Cycles, in L2 and in brightness
    assert res[0.05]["err"] < res[0.1]["err"]
    assert abs(res[0.05]["ratio"] - 1) < abs(res[0.1]["ratio"] - 1)
    assert res[0.1]["ratio"] < 1  # the clamp loses light: darker corners


def test_indirect_light_brightens_the_cornell_box():
    # through scene.rowcol: the same seed shares the direct light set, so the difference is the VPLs'
    # light alone. Cycles' one-bounce image above is 20.6 % brighter than its direct light; with
    # 1024 lamp samples RowCol's direct light is ~1.5 % darker near the lamp, and 2000 paths are noisy.
    from rowcol.core.render import render
    scene = cornell_scene()
    props = scene.rowcol
    props.solver = 'BRUTE_FORCE'
    props.light_budget = 1024
    ex = au.export_current(scene)
    direct = render(ex.scene, props.to_render_settings())
    props.indirect_bounces, props.vpl_count = 1, 2000
    one = render(ex.scene, props.to_render_settings())
    assert direct.stats.vpls == 0 and one.stats.vpls > 1500
    gain = one.combined[..., :3].mean() / direct.combined[..., :3].mean() - 1
    assert 0.18 < gain < 0.26, gain


def test_indirect_properties_map_to_render_settings():
    import bpy
    au.reset_scene()
    props = bpy.context.scene.rowcol
    assert (props.indirect_bounces, props.vpl_count) == (0, 10000)
    assert props.clamp == pytest.approx(0.01)
    rna = props.bl_rna.properties
    for name in ("indirect_bounces", "vpl_count", "clamp", "clamp_compensation"):
        assert len(rna[name].description) > 60, name  # tooltips say what it costs and buys
    assert "darker corners" in rna["clamp"].description
    props.indirect_bounces, props.vpl_count, props.clamp = 3, 5000, 0.02
    s = props.to_render_settings()
    assert (s.indirect_bounces, s.vpl_count) == (3, 5000) and s.clamp == pytest.approx(0.02)
    assert not s.validate()


class _Layout:
    """Records the properties a panel draws and whether they are active."""

    def __init__(self, log, active=True):
        self.log, self.active = log, active
        self.use_property_split = self.use_property_decorate = None

    def column(self, **kwargs):
        return _Layout(self.log, self.active)

    def prop(self, data, name, **kwargs):
        assert hasattr(data, name), name
        self.log.append((name, self.active))


def test_indirect_panel_rows():
    from types import SimpleNamespace

    import bpy

    from rowcol.addon import ui
    au.reset_scene()
    scene = bpy.context.scene
    assert ui.ROWCOL_PT_indirect.is_registered and ui.ROWCOL_PT_indirect.bl_context == "render"
    for bounces, active in ((0, False), (2, True)):
        scene.rowcol.indirect_bounces = bounces
        log = []
        ui.ROWCOL_PT_indirect.draw(SimpleNamespace(layout=_Layout(log)), SimpleNamespace(scene=scene))
        assert log == [("indirect_bounces", True), ("vpl_count", active), ("clamp", active),
                       ("clamp_compensation", active)]


# -- the clamp's compensation in a corner -------------------------------------------------------

CORNER_CLAMP = 0.05  # d_clamp = 5 % of the diagonal, 0.16 m: a bias well above the noise near the edge
CORNER_RAYS = 64  # compensation rays per gather point: its own noise below the VPLs'
CORNER_RES = (32, 32)


def corner_scene():
    """Two diffuse planes meeting at a right angle (a floor and a wall standing on its far edge),
    one point light in front of the wall, the camera looking into the edge from close by: most
    pixels are within a few clamp distances of the edge."""
    scene = au.reset_scene(*CORNER_RES)
    grey = au.diffuse_material("Grey", (0.8, 0.8, 0.8))
    au.add_mesh("Floor", [(-1, -1.5, 0), (1, -1.5, 0), (1, 0.5, 0), (-1, 0.5, 0)], [(0, 1, 2, 3)], grey)
    au.add_mesh("Wall", [(-1, 0.5, 0), (1, 0.5, 0), (1, 0.5, 2), (-1, 0.5, 2)], [(0, 3, 2, 1)], grey)
    au.add_light('POINT', (0.1, -0.2, 0.9), 60.0, shadow_soft_size=0.0)
    au.add_camera((0.0, -0.5, 0.45), (0.0, 0.5, 0.05))
    au.set_world((0.0, 0.0, 0.0))
    return scene


def test_corner_compensation_converges_to_cycles(tmp_path):
    """Brute force with one bounce at d_clamp = 5 % of the diagonal in a corner, against Cycles
    (2048 spp × 2, σ ≈ 0.03 %): without the compensation the error stays at the clamp's bias
    (measured 4.7 % in L2 and 1.9 % dark at 1000, 4000 and 16 000 light paths) whatever the VPL
    count; with 64 compensation rays per gather point it falls with the VPL count (0.63 %, 0.29 %,
    0.23 %) and ends within 3σ + 3σ_R + MODEL of Cycles (σ_R RowCol's noise between two seeds; MODEL
    the direct light's term above), in L2 and in the mean, where the uncompensated image is not."""
    from rowcol.core.render import render
    from rowcol.core.settings import RenderSettings
    scene = corner_scene()
    c1, c2 = au.cycles_pair(scene, tmp_path, "cycles_corner", CYCLES_SAMPLES, diffuse_bounces=1, filter_width=0.01)
    cyc = 0.5 * (c1 + c2)
    norm, mean = np.linalg.norm(cyc), cyc.mean()
    sigma, sigma_mean = au.cycles_noise(c1, c2)
    print(f"\nCycles corner (one bounce, {CYCLES_SAMPLES} spp × 2): noise {sigma:.4f}, mean {mean:.5f}")
    assert sigma < 0.005, "Cycles is not converged enough for this test"
    scene.render.engine = 'ROWCOL'
    ex = au.export_current(scene)

    def image(n, rays, seed=0):
        out = render(ex.scene, RenderSettings(solver="BRUTE_FORCE", indirect_bounces=1, vpl_count=n,
                                              clamp=CORNER_CLAMP, clamp_compensation=rays, seed=seed))
        assert rays == 0 or out.stats.compensation_points > 0
        return out.combined[..., :3].astype(np.float64)

    err, ratio = {}, {}
    for n in (1000, 4000, 16000):
        for rays in (0, CORNER_RAYS):
            img = image(n, rays)
            err[n, rays], ratio[n, rays] = np.linalg.norm(img - cyc) / norm, img.mean() / mean
            print(f"vpl_count {n:6d}, compensation {rays:3d}: rel L2 {err[n, rays]:.4f}, "
                  f"mean ratio {ratio[n, rays]:.4f}")
    a, b = image(16000, CORNER_RAYS, 0), image(16000, CORNER_RAYS, 1)
    sigma_r = np.linalg.norm(a - b) / (2 * norm) * math.sqrt(2)  # one seed's noise
    sigma_r_mean = abs(a.mean() - b.mean()) / (2 * mean) * math.sqrt(2)
    tol = 3 * sigma + 3 * sigma_r + MODEL
    tol_mean = 3 * sigma_mean + 3 * sigma_r_mean + MODEL_MEAN
    print(f"RowCol σ_R {sigma_r:.4f}: tolerance {tol:.4f} in L2, {tol_mean:.4f} in the mean")
    # without: the clamp's bias, the same at every VPL count, outside the tolerance
    assert err[16000, 0] > 0.8 * err[1000, 0] and err[16000, 0] > tol
    assert all(ratio[n, 0] < 1 - tol_mean for n in (1000, 4000, 16000))
    # with: converging, and at Cycles within its noise, RowCol's and the model term
    assert err[16000, CORNER_RAYS] < 0.6 * err[1000, CORNER_RAYS] < err[1000, 0]
    assert err[16000, CORNER_RAYS] <= tol
    assert abs(ratio[16000, CORNER_RAYS] - 1) <= tol_mean
