"""F12-style renders through Blender: result written to EXR equals core.render on the exported scene;
border, passes, solvers, animation frames and the stats line."""
import numpy as np
import pytest

import addon_util as U

bpy = pytest.importorskip("bpy")


@pytest.fixture(autouse=True)
def _need_core(rowcol):
    if not (U.ROOT / "core" / "render.py").exists():
        pytest.skip("core/render.py is not there yet")


def _settings(scene, solver="BRUTE_FORCE", **kw):
    props = scene.rowcol
    props.solver = solver
    for k, v in kw.items():
        setattr(props, k, v)
    return props


def _core_render(core_scene, settings):
    from rowcol.core.render import render
    return render(core_scene, settings)


def test_f12_exr_equals_core_render_of_the_exported_scene(tmp_path, keep_last_render):
    scene = U.lit_plane_scene(32, 24)
    _settings(scene, "BRUTE_FORCE", seed=3)
    ch = U.render_still(scene, tmp_path / "f12.exr")
    img = U.rgba(ch)
    assert img.shape == (24, 32, 4)
    assert np.all(np.isfinite(img))
    assert img[..., :3].max() > 0.01  # the plane is lit

    # the engine's own (render-depsgraph) export, rendered again by core directly
    core_scene = keep_last_render["scene"]
    out = _core_render(core_scene, keep_last_render["settings"])
    assert out.window == (0, 0, 32, 24)
    assert np.allclose(img, out.combined, rtol=1e-5, atol=1e-6)

    # and the viewport depsgraph exports the same scene for this file
    viewport = U.export_current().scene
    assert np.array_equal(viewport.triangles, core_scene.triangles)
    assert np.allclose(viewport.vertices, core_scene.vertices)
    assert np.allclose(viewport.point_lights.power, core_scene.point_lights.power)


def test_mrcs_and_brute_force_both_render_and_agree_on_a_small_light_set(tmp_path):
    scene = U.lit_plane_scene(24, 16)
    U.add_light('AREA', (-1.0, 0.0, 2.0), 150.0, name="Panel", size=1.0)
    _settings(scene, "BRUTE_FORCE", light_budget=16)
    ref = U.rgba(U.render_still(scene, tmp_path / "bf.exr"))
    # columns ≥ lights: MRCS has one light per cluster and must equal brute force
    _settings(scene, "MRCS", rows=20, columns=64, light_budget=16)
    mrcs = U.rgba(U.render_still(scene, tmp_path / "mrcs.exr"))
    assert np.all(np.isfinite(mrcs))
    assert np.allclose(mrcs, ref, rtol=1e-3, atol=1e-5)


@pytest.mark.parametrize("solver,kw", [
    ("MRCS", dict(rows=16, columns=24)),
    ("VISIBILITY_CLUSTERING", dict(rows=16, visibility_clusters=24)),
    ("LIGHTSLICE", dict(slices=16, slice_neighbors=3, global_clusters=8, slice_columns=24)),
])
def test_every_solver_renders_through_blender_as_core_does(tmp_path, keep_last_render, solver, kw):
    scene = U.lit_plane_scene(24, 16)
    U.add_light('AREA', (-1.0, 0.0, 2.0), 150.0, name="Panel", size=1.0)
    U.add_cube(size=0.6, location=(0.3, 0.0, 0.3))
    _settings(scene, solver, light_budget=64, seed=2, **kw)
    img = U.rgba(U.render_still(scene, tmp_path / f"{solver}.exr"))
    assert keep_last_render["settings"].solver == solver
    out = _core_render(keep_last_render["scene"], keep_last_render["settings"])
    assert out.stats.solver == solver  # 65 lights: more than each solver's budget
    assert np.allclose(img, out.combined, rtol=1e-5, atol=1e-6)
    assert img[..., :3].max() > 0.01


def test_intermediate_images_leave_the_final_result_intact(tmp_path, keep_last_render, monkeypatch):
    from rowcol.addon import engine
    monkeypatch.setattr(engine, "SHOW_INTERMEDIATE", True)
    original = engine.RowColRenderEngine._write_result
    calls = []

    def counting(self, *args, **kwargs):
        calls.append(kwargs.get("depth", args[3] if len(args) > 3 else None) is not None)
        return original(self, *args, **kwargs)

    monkeypatch.setattr(engine.RowColRenderEngine, "_write_result", counting)
    scene = U.lit_plane_scene(32, 24)
    _settings(scene, "BRUTE_FORCE")
    img = U.rgba(U.render_still(scene, tmp_path / "f12.exr"))
    assert calls[0] is False and calls[-1] is True  # previews (no passes) first, the final image last
    out = _core_render(keep_last_render["scene"], keep_last_render["settings"])
    assert np.allclose(img, out.combined, rtol=1e-5, atol=1e-6)


def test_stats_line_is_kept_for_the_panel(tmp_path):
    from rowcol.addon import engine
    scene = U.lit_plane_scene(16, 16)
    U.render_still(scene, tmp_path / "s.exr")
    line = engine.last_stats(scene.name)
    assert "rays" in line and "lights" in line
    # the phases from F12 on: the add-on's export first, then core's, in the order they ran
    phases = line.split(" | ")[0].split(" s (", 1)[1].rstrip(")").split(", ")
    labels = [p.rsplit(" ", 1)[0] for p in phases]
    assert labels[:3] == ["export", "setup", "lights"] and "film" in labels
    assert "gather" in labels and "brute force" in labels  # one light: the exact solver (a budget shortcut)


@pytest.mark.parametrize("crop", [False, True])
def test_border_render_writes_the_border_region(tmp_path, crop):
    scene = U.lit_plane_scene(40, 30)
    full = U.rgba(U.render_still(scene, tmp_path / "full.exr"))
    r = scene.render
    r.use_border = True
    r.border_min_x, r.border_max_x = 0.25, 0.75
    r.border_min_y, r.border_max_y = 0.2, 0.6
    r.use_crop_to_border = crop
    part = U.rgba(U.render_still(scene, tmp_path / f"border{int(crop)}.exr"))
    x0, x1, y0, y1 = 10, 30, 6, 18  # int(0.25*40), int(0.75*40), int(0.2*30), int(0.6*30)
    if crop:
        assert part.shape == (y1 - y0, x1 - x0, 4)
        inside = part
    else:
        assert part.shape == full.shape
        inside = part[y0:y1, x0:x1]
        outside = part.copy()
        outside[y0:y1, x0:x1] = 0
        assert np.all(outside == 0)
    assert np.allclose(inside, full[y0:y1, x0:x1], rtol=1e-5, atol=1e-6)
    assert inside[..., 3].min() > 0.99


def test_depth_and_normal_passes(tmp_path):
    scene = U.reset_scene(20, 16)
    U.add_plane(2.0, material=U.diffuse_material("Grey"))  # the plane covers only the middle
    U.add_light('POINT', (0.0, 0.0, 2.0), 100.0, shadow_soft_size=0.0)
    U.add_camera((0.0, 0.0, 3.0), (0.0, 0.0, 0.0), lens=20.0)
    U.set_world((0.0, 0.0, 0.0))
    vl = bpy.context.view_layer
    vl.use_pass_z = True
    vl.use_pass_normal = True
    ch = U.render_still(scene, tmp_path / "passes.exr", multilayer=True)
    layer = vl.name
    assert f"{layer}.Depth.Z" in ch
    assert all(f"{layer}.Normal.{c}" in ch for c in "XYZ")
    depth = ch[f"{layer}.Depth.Z"]
    normal = np.stack([ch[f"{layer}.Normal.{c}"] for c in "XYZ"], axis=-1)
    hit = depth < 1e9  # background depth is 1e10, as in Cycles
    assert hit.sum() > 20 and (~hit).sum() > 20
    assert np.allclose(depth[hit], 3.0, rtol=1e-4)  # the plane is 3 m in front, facing the camera
    assert np.allclose(depth[~hit], 1e10, rtol=1e-6)
    assert not hit[0, 0] and hit[8, 10]  # background in the corner, plane in the middle
    assert np.allclose(normal[hit], (0, 0, 1), atol=1e-4)
    assert np.allclose(normal[~hit], 0)


def test_no_passes_registered_without_the_view_layer_flags(tmp_path):
    scene = U.lit_plane_scene(8, 8)
    vl = bpy.context.view_layer
    vl.use_pass_z = False
    vl.use_pass_normal = False
    ch = U.render_still(scene, tmp_path / "plain.exr", multilayer=True)
    assert not any(".Depth." in k or ".Normal." in k for k in ch)
    assert f"{vl.name}.Combined.R" in ch


def test_orthographic_camera_renders(tmp_path):
    scene = U.lit_plane_scene(16, 12)
    scene.camera.data.type = 'ORTHO'
    scene.camera.data.ortho_scale = 3.0
    img = U.rgba(U.render_still(scene, tmp_path / "ortho.exr"))
    assert np.all(img[..., 3] > 0.99)  # the 6 m plane fills a 3 m wide orthographic view
    assert img[..., :3].max() > 0


def test_animation_renders_every_frame(tmp_path):
    scene = U.lit_plane_scene(8, 8)
    light = bpy.data.objects["Point"]
    light.data.energy = 50.0
    light.data.keyframe_insert("energy", frame=1)
    light.data.energy = 200.0
    light.data.keyframe_insert("energy", frame=2)
    scene.frame_start, scene.frame_end = 1, 2
    U.set_exr_output(scene, tmp_path / "frame_####")
    bpy.ops.render.render(animation=True)
    files = sorted(tmp_path.glob("frame_*.exr"))
    assert [f.name for f in files] == ["frame_0001.exr", "frame_0002.exr"]
    a, b = (U.rgba(U.read_exr(f)) for f in files)
    assert np.allclose(b[..., :3], 4.0 * a[..., :3], rtol=1e-4, atol=1e-7)  # linear in power


def test_film_transparent_background_alpha(tmp_path):
    scene = U.reset_scene(20, 16)
    U.add_plane(1.0, material=U.diffuse_material("Grey"))
    U.add_light('POINT', (0.0, 0.0, 2.0), 100.0)
    U.add_camera((0.0, 0.0, 3.0), (0.0, 0.0, 0.0), lens=20.0)
    U.set_world((0.2, 0.2, 0.2))
    scene.render.film_transparent = True
    img = U.rgba(U.render_still(scene, tmp_path / "alpha.exr"))
    assert img[..., 3].min() == 0.0 and img[..., 3].max() > 0.99


def test_each_view_layer_gets_its_own_result(tmp_path):
    scene = U.lit_plane_scene(12, 10)
    second = scene.view_layers.new("Second")
    second.use_pass_z = True
    ch = U.render_still(scene, tmp_path / "layers.exr", multilayer=True)
    first = scene.view_layers[0].name
    for layer in (first, "Second"):
        assert f"{layer}.Combined.R" in ch
    assert "Second.Depth.Z" in ch and f"{first}.Depth.Z" not in ch
    assert np.allclose(U.rgba(ch, f"{first}.Combined."), U.rgba(ch, "Second.Combined."))


def test_demo_runs_end_to_end(tmp_path, capsys, rowcol):
    import importlib.util

    from rowcol.addon import engine
    spec = importlib.util.spec_from_file_location("rowcol_demo", U.ROOT / "examples" / "demo.py")
    demo = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(demo)
    cornell = demo.load_cornell_box()
    if not cornell.DATA.exists():
        pytest.skip(f"Cornell box data not found at {cornell.DATA}")
    try:
        code = demo.main(["--resolution", "24", "--light-budget", "600", "--out", str(tmp_path)])
        assert code == 0
        out = capsys.readouterr().out
        # the default: AUTO, with what it chose and the error it estimated for itself beside the true one
        assert "relative L2 error of AUTO against brute force" in out and "its own estimate: " in out
        assert "AUTO" in out.split("relative L2")[0].split("shadow rays", 1)[1]
        code = demo.main(["--solver", "mrcs", "--resolution", "24", "--light-budget", "600", "--rows", "40",
                          "--columns", "80", "--out", str(tmp_path)])
        assert code == 0
        assert "relative L2 error of MRCS against brute force" in capsys.readouterr().out
        with pytest.raises(SystemExit) as e:
            demo.main(["--solver", "BRUTE_FORCE", "--resolution", "24", "--out", str(tmp_path)])
        assert e.value.code == 2 and "--solver must be one of" in capsys.readouterr().err
    finally:
        engine.KEEP_LAST_RENDER = False
    for name in ("cornell_auto", "cornell_mrcs", "cornell_brute_force"):
        assert (tmp_path / f"{name}.exr").exists() and (tmp_path / f"{name}.png").exists()
    img = U.rgba(U.read_exr(tmp_path / "cornell_brute_force.exr"))
    assert img.shape == (24, 24, 4) and img[..., :3].max() > 0.05
