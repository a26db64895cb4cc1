"""The pipeline around the solvers: bad input, determinism, cancellation, border, film, I/O."""
import numpy as np
import pytest

from core.errors import RenderCancelled, SceneError
from core.exr import read_exr, write_exr
from core.render import render
from core.scene import Camera, PointLights, Scene
from core.settings import RenderSettings

from scenes import mixed_scene, occluded_scene, plane_scene

LIGHT = PointLights(position=[[0, 0, 1]], power=[[100] * 3])


def test_no_camera_is_a_clear_error():
    s = plane_scene(point_lights=LIGHT)
    s.camera = None
    with pytest.raises(SceneError, match="camera"):
        render(s)


@pytest.mark.parametrize("field,value", [("rows", 0), ("columns", -3), ("light_budget", 10 ** 9),
                                         ("pixel_samples", 0), ("solver", "FASTEST"), ("threads", -1)])
def test_absurd_settings_are_refused(field, value):
    with pytest.raises(SceneError, match=field if field != "solver" else "solver"):
        render(plane_scene(point_lights=LIGHT), RenderSettings(**{field: value}))


def test_empty_border_and_zero_resolution_are_refused():
    s = plane_scene(point_lights=LIGHT)
    s.border = (0.5, 0.5, 0.5, 0.9)
    with pytest.raises(SceneError, match="border"):
        render(s)
    s.border, s.resolution = None, (0, 10)
    with pytest.raises(SceneError, match="Resolution"):
        render(s)


def test_no_lights_warns_and_renders_the_background():
    s = plane_scene()
    out = render(s)
    assert any("no light sources" in w for w in out.warnings)
    assert np.all(out.combined[..., :3] == 0) and np.all(out.combined[..., 3] == 1)


def test_no_geometry_warns_and_shows_the_world():
    s = Scene(world_color=[0.2, 0.3, 0.4], camera=Camera.look_at([0, 0, 5], [0, 0, 0], up=[0, 1, 0]),
              resolution=(8, 6))
    out = render(s)
    assert any("no renderable geometry" in w for w in out.warnings)
    np.testing.assert_allclose(out.combined[..., :3], np.broadcast_to([0.2, 0.3, 0.4], (6, 8, 3)), rtol=1e-6)


def test_same_seed_same_image_at_any_thread_count():
    s = occluded_scene(400, 24)
    a = render(s, RenderSettings(solver="MRCS", rows=20, columns=30, threads=1, seed=7, chunk_rays=4096))
    b = render(s, RenderSettings(solver="MRCS", rows=20, columns=30, threads=2, seed=7))
    c = render(s, RenderSettings(solver="MRCS", rows=20, columns=30, threads=2, seed=8))
    assert a.stats.solver == "MRCS"
    np.testing.assert_array_equal(a.combined, b.combined)
    assert not np.array_equal(a.combined, c.combined)


def test_cancel_stops_with_render_cancelled():
    calls = []

    def cancelled():
        calls.append(1)
        return len(calls) > 2

    with pytest.raises(RenderCancelled):
        render(occluded_scene(400, 24), RenderSettings(solver="MRCS", rows=20, columns=30), cancelled=cancelled)


def test_progress_is_monotone_and_reaches_one():
    seen = []
    render(occluded_scene(400, 24), RenderSettings(rows=20, columns=30), progress=lambda f, m: seen.append(f))
    assert seen[-1] == 1.0 and all(b >= a for a, b in zip(seen, seen[1:]))


def test_border_renders_the_same_pixels_as_the_full_frame():
    s = mixed_scene(32)
    full = render(s, RenderSettings(solver="BRUTE_FORCE"))
    s.border = (0.25, 0.5, 0.75, 1.0)
    part = render(s, RenderSettings(solver="BRUTE_FORCE"))
    assert part.window == (8, 16, 16, 16)
    np.testing.assert_allclose(part.combined, full.combined[16:32, 8:24], rtol=1e-5, atol=1e-7)


def test_pixel_samples_antialias_edges():
    s = occluded_scene(30, 24)
    one = render(s, RenderSettings(solver="BRUTE_FORCE", pixel_samples=1)).combined[..., 0]
    four = render(s, RenderSettings(solver="BRUTE_FORCE", pixel_samples=4)).combined[..., 0]
    # same overall brightness, but intermediate values appear along the box's silhouette
    assert four.mean() == pytest.approx(one.mean(), rel=0.05)
    assert len(np.unique(np.round(four, 4))) > len(np.unique(np.round(one, 4)))


def test_film_transparent_background_alpha():
    s = plane_scene(res=16, size=2.0, point_lights=LIGHT)
    s.camera = Camera.look_at([0, 0, 10], [0, 0, 0], up=[0, 1, 0], ortho_scale=4.0)
    s.film_transparent = True
    a = render(s).combined[..., 3]
    assert a[8, 8] == 1.0 and a[0, 0] == 0.0


def test_passes_depth_and_normal():
    s = plane_scene(res=8, point_lights=LIGHT)
    out = render(s)
    np.testing.assert_allclose(out.depth, 10.0, rtol=1e-5)
    np.testing.assert_allclose(out.normal, np.broadcast_to([0, 0, 1], (8, 8, 3)), atol=1e-6)


def test_scene_npz_roundtrip(tmp_path):
    s = mixed_scene(16)
    s.border = (0.0, 0.0, 0.5, 0.5)
    s.save(tmp_path / "s.npz")
    t = Scene.load(tmp_path / "s.npz")
    np.testing.assert_array_equal(render(s, RenderSettings(seed=3)).combined,
                                  render(t, RenderSettings(seed=3)).combined)


def test_exr_roundtrip(tmp_path):
    img = np.random.default_rng(0).random((5, 7, 4)).astype(np.float32)
    write_exr(tmp_path / "a.exr", img, {"Z": img[..., 0] * 10})
    back = read_exr(tmp_path / "a.exr")
    np.testing.assert_array_equal(back["R"], img[..., 0])
    np.testing.assert_array_equal(back["A"], img[..., 3])
    np.testing.assert_array_equal(back["Z"], img[..., 0] * 10)


def test_intermediate_images_start_with_the_background_and_end_near_the_result():
    s = occluded_scene(400, 24)
    s.world_color = np.float32([0.1, 0.2, 0.3])
    images = []
    out = render(s, RenderSettings(rows=20, columns=30), image=lambda img: images.append(img.copy()))
    assert images and images[0].shape == out.combined.shape
    bg = np.all(images[0][..., :3] == np.float32([0.1, 0.2, 0.3]), axis=-1)
    assert bg.any() and not bg.all()  # the world is there at once, the lit surfaces not yet
    assert all(np.all(np.isfinite(i)) for i in images)


@pytest.mark.parametrize("solver,extra", [("MRCS", dict(rows=60, columns=200)),
                                          ("VISIBILITY_CLUSTERING", dict(rows=60, visibility_clusters=200)),
                                          ("LIGHTSLICE", dict(slices=60, global_clusters=50, slice_columns=200))])
def test_cancel_is_polled_inside_clustering(solver, extra, monkeypatch):
    # Esc while the lights are being clustered stops there, before the final pass starts
    from core import clustering, lightslice, matrix, visibility_clustering
    state = {"clustering": False, "final_pass": False}

    def starts(fn, key):
        def wrapped(*a, **k):
            state[key] = True
            return fn(*a, **k)
        return wrapped

    monkeypatch.setattr(clustering, "splitting_phase", starts(clustering.splitting_phase, "clustering"))
    monkeypatch.setattr(visibility_clustering, "cluster_visibility",
                        starts(visibility_clustering.cluster_visibility, "clustering"))
    monkeypatch.setattr(lightslice, "refine", starts(lightslice.refine, "clustering"))
    monkeypatch.setattr(matrix, "shade_sum_tasks", starts(matrix.shade_sum_tasks, "final_pass"))
    monkeypatch.setattr(visibility_clustering, "shade_with_clustered_visibility",
                        starts(visibility_clustering.shade_with_clustered_visibility, "final_pass"))
    with pytest.raises(RenderCancelled):
        render(occluded_scene(400, 24), RenderSettings(solver=solver, **extra),
               cancelled=lambda: state["clustering"])
    assert state["clustering"] and not state["final_pass"]


def test_flat_triangles_seen_from_behind_are_lit_on_the_camera_side():
    # a plane wound away from the camera, no corner normals, lit from the camera's side
    s = plane_scene(res=8, point_lights=PointLights(position=[[0, 0, 1]], power=[[100] * 3]))
    front = render(s).combined
    s.triangles = s.triangles[:, ::-1].copy()
    back = render(s).combined
    np.testing.assert_allclose(back, front, rtol=1e-5)
    assert back[..., 0].min() > 0


def test_environment_lights_setting_decides_the_number_of_environment_lights():
    from core.textures import Textures
    s = plane_scene(res=4)
    img = np.ones((8, 16, 3), np.float32)
    img[2, 3] = 50.0
    s.textures = Textures([img])
    s.world_texture = 0
    counts = [render(s, RenderSettings(solver="BRUTE_FORCE", environment_lights=k)).stats.lights for k in (64, 256)]
    assert counts == [64, 256]
