"""AUTO through Blender (issue 13): each refinement goes to the Image Editor, Esc keeps the last
complete refinement as the result (not an empty image), a time limit writes the best image reached
in time, and the stats line and the Last Render panel say so."""
import numpy as np
import pytest

import addon_util as U

bpy = pytest.importorskip("bpy")


def _sky_scene(width=64, height=48):
    """A plane and a cube under a uniform sky of 8192 directions at 64×48: enough lights and pixels
    that AUTO refines (with fewer, brute force costs less CPU than the least refining costs:
    core.auto.refining_floor)."""
    scene = U.reset_scene(width, height)
    U.add_plane(6.0, material=U.diffuse_material("Grey"))
    U.add_cube(size=1.0, location=(0.3, 0.0, 0.5))
    U.add_camera((0.0, -4.0, 4.0), (0.0, 0.0, 0.0))
    U.set_world((0.8, 0.9, 1.0))
    props = scene.rowcol
    props.solver = 'AUTO'
    props.light_budget = 8192
    return scene


def test_esc_keeps_the_last_complete_refinement(tmp_path, keep_last_render, monkeypatch):
    from rowcol.addon import engine
    monkeypatch.setattr(engine, "SHOW_INTERMEDIATE", True)
    shown = []
    original = engine.RowColRenderEngine._write_result

    def recording(self, depsgraph, combined, window, depth=None, normal=None):
        if depth is None:  # an intermediate image
            shown.append(np.array(combined, np.float32))
        return original(self, depsgraph, combined, window, depth, normal)

    # Esc pressed once the Image Editor has shown the background and the first refinement
    monkeypatch.setattr(engine.RowColRenderEngine, "_write_result", recording)
    monkeypatch.setattr(engine.RowColRenderEngine, "_cancelled", lambda self: len(shown) >= 2)
    scene = _sky_scene()
    scene.rowcol.target_error = 0.0001  # never reached: only Esc ends it
    img = U.rgba(U.render_still(scene, tmp_path / "esc.exr"))
    out = keep_last_render["output"]
    assert out.stats.stopped == "Esc"
    assert len(shown) >= 2 and img[..., :3].max() > 0.01  # an image, not an empty result
    np.testing.assert_allclose(img, shown[-1], rtol=1e-6, atol=1e-7)  # the refinement on screen at Esc
    line = engine.last_stats(scene.name)
    assert "stopped (Esc) at est. error" in line and "AUTO: MRCS, 1 refinement" in line


def test_every_refinement_is_shown_and_the_last_is_the_result(tmp_path, keep_last_render, monkeypatch):
    from rowcol.addon import engine
    monkeypatch.setattr(engine, "SHOW_INTERMEDIATE", True)
    shown = []
    original = engine.RowColRenderEngine._write_result

    def recording(self, depsgraph, combined, window, depth=None, normal=None):
        if depth is None:
            shown.append(np.array(combined, np.float32))
        return original(self, depsgraph, combined, window, depth, normal)

    monkeypatch.setattr(engine.RowColRenderEngine, "_write_result", recording)
    scene = _sky_scene()
    scene.rowcol.target_error = 0.002
    img = U.rgba(U.render_still(scene, tmp_path / "auto.exr"))
    out = keep_last_render["output"]
    refinements = int(out.stats.auto.split(", ")[1].split()[0])
    assert refinements >= 2 and not out.stats.stopped, out.stats.auto
    assert len(shown) == 1 + refinements  # the background, then each refinement
    np.testing.assert_allclose(img, shown[-1], rtol=1e-6, atol=1e-7)
    assert out.stats.error_estimate <= 0.002


def test_a_time_limit_in_the_background_writes_the_best_image_reached(tmp_path, keep_last_render):
    scene = _sky_scene()
    scene.rowcol.target_error = 0.0001
    scene.rowcol.time_limit = 0.001  # no second refinement fits: the first is the result
    img = U.rgba(U.render_still(scene, tmp_path / "limited.exr"))
    out = keep_last_render["output"]
    assert out.stats.stopped == "time limit" and "1 refinement" in out.stats.auto
    assert np.all(np.isfinite(img)) and img[..., :3].max() > 0.01
    np.testing.assert_allclose(img, out.combined, rtol=1e-6, atol=1e-7)
