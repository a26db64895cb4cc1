"""Animations with Temporal = Tensor through Blender (core/tensor.py, addon/engine.py): each chunk
clustered once, when its first frame renders, from every frame of the chunk (exported with
RenderEngine.frame_set); frames equal core's render of the exported frames; chunk-aligned ranges,
Overwrite, Placeholders, frame steps and stills render the frames a whole animation renders."""
import numpy as np
import pytest

import addon_util as U

bpy = pytest.importorskip("bpy")


@pytest.fixture(autouse=True)
def _fresh(rowcol):
    from rowcol.addon import engine
    engine._chunk_plans.clear()  # each test starts as a fresh Blender process would
    yield
    engine._chunk_plans.clear()


@pytest.fixture
def plans(monkeypatch):
    """The chunks the engine clustered, in order (a spy on core.tensor.plan_chunk)."""
    from rowcol.core import tensor
    calls = []
    real = tensor.plan_chunk

    def spy(scenes, settings, frames=None, *args, **kwargs):
        calls.append(tuple(frames))
        return real(scenes, settings, frames, *args, **kwargs)

    monkeypatch.setattr(tensor, "plan_chunk", spy)
    return calls


def animated_scene(frame_end=8, frame_chunk=4, width=16, height=12):
    """A plane with a box sliding and squashing (object animation and a shape key) under an area
    light, a sun with an angle, two point lights, an emissive quad and a grey world, seen by a
    camera moving sideways; RowCol MRCS with few rows and columns, Temporal = Tensor; frames 1 to
    ``frame_end``; no date, time or render time stamped into the files, so equal renders give
    equal files."""
    scene = U.reset_scene(width, height)
    U.add_plane(6.0, material=U.diffuse_material("Grey"))
    box = U.add_cube(size=0.8, material=U.diffuse_material("Box", (0.7, 0.5, 0.3)), location=(-1.5, 0.0, 0.4))
    box.keyframe_insert("location", frame=1)
    box.location.x = 1.5
    box.keyframe_insert("location", frame=frame_end)
    box.shape_key_add(name="Basis")
    squash = box.shape_key_add(name="Squash")
    for p in squash.data:
        p.co.z *= 0.3
    squash.value = 0.0
    squash.keyframe_insert("value", frame=1)
    squash.value = 1.0
    squash.keyframe_insert("value", frame=frame_end)
    U.add_light('AREA', (0.0, 1.2, 2.0), 300.0, name="Panel", size=1.0, target=(0.0, 0.0, 0.0))
    U.add_light('SUN', (0.0, 0.0, 5.0), 2.0, name="Sun", angle=0.2, target=(0.3, 0.2, 0.0))
    for i, (x, y) in enumerate([(-2.0, -1.0), (2.0, -0.5)]):
        U.add_light('POINT', (x, y, 1.2), 60.0, name=f"Lamp{i}", shadow_soft_size=0.0)
    U.add_mesh("Glow", [(-0.3, -2.5, 0.6), (0.3, -2.5, 0.6), (0.3, -2.5, 1.2), (-0.3, -2.5, 1.2)], [(0, 1, 2, 3)],
               U.emission_material("Glow", (1.0, 0.9, 0.8), 20.0))
    cam = U.add_camera((-0.5, -4.0, 4.0), (0.0, 0.0, 0.0))
    cam.keyframe_insert("location", frame=1)
    cam.location.x = 0.5
    cam.keyframe_insert("location", frame=frame_end)
    U.set_world((0.05, 0.05, 0.06))
    props = scene.rowcol
    props.solver, props.rows, props.columns, props.light_budget = 'MRCS', 6, 10, 8
    props.temporal, props.frame_chunk = 'TENSOR', frame_chunk
    scene.frame_start, scene.frame_end = 1, frame_end
    r = scene.render
    for stamp in ("date", "time", "render_time", "memory", "hostname", "filename", "frame", "frame_range",
                  "camera", "lens", "scene", "marker", "sequencer_strip", "note"):
        if hasattr(r, f"use_stamp_{stamp}"):
            setattr(r, f"use_stamp_{stamp}", False)
    return scene


def render_animation(scene, folder):
    U.set_exr_output(scene, folder / "frame_####")
    bpy.ops.render.render(animation=True)
    return {int(p.stem.split("_")[1]): p for p in sorted(folder.glob("frame_*.exr"))}


def test_each_chunk_is_clustered_once_and_frames_equal_core(tmp_path, plans):
    from rowcol.core import tensor
    from rowcol.core.render import render
    scene = animated_scene(frame_end=8, frame_chunk=4)
    files = render_animation(scene, tmp_path / "anim")
    assert sorted(files) == list(range(1, 9))
    assert plans == [(1, 2, 3, 4), (5, 6, 7, 8)]  # the later frames of a chunk reuse its clustering
    # core, from the frames as the viewport exports them, clusters and renders the same frames
    core_scenes = []
    for f in range(1, 9):
        scene.frame_set(f)
        core_scenes.append(U.export_current().scene)
    settings = scene.rowcol.to_render_settings()
    outs = tensor.render_animation(core_scenes, settings)
    for f, out in zip(range(1, 9), outs):
        img = U.rgba(U.read_exr(files[f]))
        np.testing.assert_allclose(img, out.combined, rtol=1e-5, atol=1e-6)
    assert [o.stats.clusterings for o in outs] == [1, 0, 0, 0] * 2
    # it is the tensor clustering, not eight MRCS ones: frames differ from per-frame MRCS
    per_frame = render(core_scenes[2], settings.__class__(**{**settings.__dict__, "temporal": "PER_FRAME"}))
    assert not np.allclose(U.rgba(U.read_exr(files[3])), per_frame.combined)


def test_chunk_aligned_ranges_render_identical_files(tmp_path, plans):
    from rowcol.addon import engine
    scene = animated_scene(frame_end=16, frame_chunk=8)
    whole = render_animation(scene, tmp_path / "whole")
    assert plans == [tuple(range(1, 9)), tuple(range(9, 17))]
    parts = {}
    for start, end in ((1, 8), (9, 16)):  # as blender -b -s START -e END -a on two machines
        engine._chunk_plans.clear()
        scene.frame_start, scene.frame_end = start, end
        parts.update(render_animation(scene, tmp_path / "parts"))
    assert sorted(parts) == sorted(whole) == list(range(1, 17))
    for f in whole:
        assert whole[f].read_bytes() == parts[f].read_bytes(), f"frame {f}"


def test_overwrite_placeholders_steps_and_stills_render_the_animations_frames(tmp_path, plans):
    from rowcol.addon import engine
    scene = animated_scene(frame_end=8, frame_chunk=4)
    whole = render_animation(scene, tmp_path / "whole")
    out = tmp_path / "resume"
    out.mkdir()
    # frame 2 already there: Blender skips it without Overwrite, and the chunk's other frames are
    # the whole animation's (chunk 1-4 is clustered at frame 1, from frames 1 to 4 all the same)
    (out / "frame_0002.exr").write_bytes(b"done elsewhere")
    engine._chunk_plans.clear()
    plans.clear()
    scene.render.use_overwrite = False
    scene.render.use_placeholder = True
    files = render_animation(scene, out)
    assert (out / "frame_0002.exr").read_bytes() == b"done elsewhere"
    for f in (1, 3, 4, 5, 6, 7, 8):
        assert files[f].read_bytes() == whole[f].read_bytes(), f"frame {f}"
    assert plans == [(1, 2, 3, 4), (5, 6, 7, 8)]
    scene.render.use_overwrite, scene.render.use_placeholder = True, False
    # a still of frame 6 (F12) is frame 6 of the animation: its chunk is clustered as the animation's
    engine._chunk_plans.clear()
    scene.frame_set(6)
    U.set_exr_output(scene, tmp_path / "still.exr")
    bpy.ops.render.render(write_still=True)
    assert np.array_equal(U.rgba(U.read_exr(tmp_path / "still.exr")), U.rgba(U.read_exr(whole[6])))
    # frame steps: chunks of rendered frames, 1 3 | 5 7
    engine._chunk_plans.clear()
    plans.clear()
    scene.frame_step = 2
    scene.rowcol.frame_chunk = 2
    stepped = render_animation(scene, tmp_path / "stepped")
    assert sorted(stepped) == [1, 3, 5, 7] and plans == [(1, 3), (5, 7)]


def test_the_summary_says_which_frames_shared_a_chunk(tmp_path):
    from rowcol.addon import engine
    scene = animated_scene(frame_end=4, frame_chunk=4)
    render_animation(scene, tmp_path / "anim")
    summary = engine.last_stats(scene.name)
    parts = summary.split(" | ")
    assert any(p.startswith("tensor chunk 1–4") and p.endswith("shared") for p in parts), summary
    # Per Frame renders each frame on its own, and says nothing of chunks
    scene.rowcol.temporal = 'PER_FRAME'
    render_animation(scene, tmp_path / "per_frame")
    assert "tensor" not in engine.last_stats(scene.name)
