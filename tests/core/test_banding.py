"""No banding (issue 11, part 4): the discretisation of an area light's samples shows as fine noise
that averages out over the pixel samples, not as the same steps in every pass (core.render draws a
light set of its own for each pass, ``streams.light_pass_rng``)."""
import numpy as np
import pytest
from test_analytic import plate_scene, rectangle_parallel

from core import lights, streams
from core.render import render
from core.scene import Camera
from core.settings import RenderSettings

from scenes import ALBEDO, occluded_scene

FEWER = dict(rows=8, columns=24, slice_columns=24, cut_size=24, visibility_clusters=24)  # < 64 lights: no shortcut
W = 160  # pixels across x ∈ [0.2, 1.0]: the plate's penumbra 0.4 < x < 0.8 spans 80 of them


def profile_scene():
    """``plate_scene`` seen as a strip of W × 2 pixels over x ∈ [0.2, 1], y ≈ 0: the umbra's edge,
    the penumbra and the fully lit floor; a narrow pixel filter, so every gather point lies at its
    pixel's centre (within 0.5 % of a pixel) and the closed form at the centres is the reference."""
    s = plate_scene()
    s.camera = Camera.look_at([0.6, 0.0, 10], [0.6, 0.0, 0], up=[0, 1, 0], aspect=W / 2, ortho_scale=0.8)
    s.resolution = (W, 2)
    s.filter_width = 0.01
    return s


def profile_reference():
    """The floor's radiance (W,) at the strip's pixel centres: the light minus the plate's shadow."""
    x = 0.2 + (np.arange(W) + 0.5) / W * 0.8
    y = np.zeros_like(x)
    L = 20.0 / (np.pi * 0.16)
    full = rectangle_parallel(x, y, 1.0, -0.2, 0.2, -0.2, 0.2)
    x0, x1 = np.maximum(-0.2, -0.6 - x), np.minimum(0.2, 0.6 - x)
    hidden = np.where(x1 > x0, rectangle_parallel(x, y, 1.0, x0, x1, -0.2, 0.2), 0.0)
    return ALBEDO * L * (full - hidden)


def steps(solver, pixel_samples, budget=64):
    """(largest step between neighbouring pixels of the error profile, relative L2 error), both
    relative to the fully lit floor: a step is a jump the reference does not make."""
    ref = profile_reference()
    img = render(profile_scene(), RenderSettings(solver=solver, light_budget=budget, pixel_samples=pixel_samples,
                                                 **FEWER)).combined[..., 0].astype(np.float64)
    r = img.mean(0) - ref
    return float(np.abs(np.diff(r)).max() / ref.max()), float(np.linalg.norm(r) / np.linalg.norm(ref))


def test_the_penumbra_steps_only_as_fine_noise_over_the_pixel_samples():
    # measured (K = 64, brute force): one pass steps by up to 9.6 % of the lit floor (several
    # samples' shadows cross within one pixel) and is 3.2 % from the closed form; with a light set
    # per pass, 16 samples step by at most 1.2 % and are 0.66 % from it (the steps of 16
    # independent patterns, each 1/16 as high)
    one, err_one = steps("BRUTE_FORCE", 1)
    many, err_many = steps("BRUTE_FORCE", 16)
    assert one > 0.05  # the bands the passes remove: a single pattern's steps
    assert many < 0.02, many
    assert err_many < 0.35 * err_one, (err_one, err_many)


@pytest.mark.parametrize("solver", ["MRCS", "LIGHTSLICE", "LIGHTCUTS", "VISIBILITY_CLUSTERING"])
def test_every_solver_averages_the_passes_light_sets(solver):
    # each pass solves over its own light set, so the solvers' estimates (unbiased for MRCS and
    # LightSlice) average the patterns too. Measured (K = 64, 24 columns), steps and error at 1 → 16
    # samples: MRCS 11.5 → 2.4 % and 4.8 → 1.1 %, LightSlice 9.6 → 1.2 % and 3.2 → 0.66 %,
    # Lightcuts 6.7 → 1.8 % and 5.5 → 1.8 %, visibility clustering 12.6 → 2.6 % and 5.0 → 1.3 %
    one, err_one = steps(solver, 1)
    many, err_many = steps(solver, 16)
    assert many < 0.03 and many < 0.5 * one, (solver, one, many)
    assert err_many < 0.6 * err_one and err_many < 0.025, (solver, err_one, err_many)


def test_pass_light_sets_are_their_own_and_reproducible():
    s = plate_scene()
    first = lights.build_light_set(s, 64, streams.light_pass_rng(5, 0))
    np.testing.assert_array_equal(first.position, lights.build_light_set(s, 64, streams.lights_rng(5)).position)
    a = lights.build_light_set(s, 64, streams.light_pass_rng(5, 3))
    b = lights.build_light_set(s, 64, streams.light_pass_rng(5, 3))
    np.testing.assert_array_equal(a.position, b.position)
    assert not np.array_equal(a.position, first.position)
    assert not np.array_equal(a.position, lights.build_light_set(s, 64, streams.light_pass_rng(5, 4)).position)
    assert lights.has_sampled_emitters(s) and not lights.has_sampled_emitters(occluded_scene(10, 8))


def test_same_image_at_any_thread_count_with_pass_light_sets():
    base = dict(solver="MRCS", rows=20, columns=24, pixel_samples=4, light_budget=32, seed=2)
    a = render(profile_scene(), RenderSettings(threads=1, **base)).combined
    b = render(profile_scene(), RenderSettings(threads=2, **base)).combined
    np.testing.assert_array_equal(a, b)
