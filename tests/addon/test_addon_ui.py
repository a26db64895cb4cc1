"""Registration, ``scene.rowcol`` properties and the panels (drawn into a recording layout)."""
from types import SimpleNamespace

import pytest

import addon_util as U

bpy = pytest.importorskip("bpy")


@pytest.fixture(autouse=True)
def _scene(empty_scene):
    yield empty_scene


class FakeLayout:
    """Records what a panel's draw() puts in its layout."""

    def __init__(self, log=None, active=True):
        self.log = [] if log is None else log
        self.active = active
        self.enabled = True
        self.use_property_split = False
        self.use_property_decorate = True

    def _child(self, *args, **kwargs):
        return FakeLayout(self.log, self.active)

    column = row = box = split = _child

    def prop(self, data, name, **kwargs):
        assert hasattr(data, name), f"{type(data).__name__} has no property {name!r}"
        self.log.append(("prop", name, self.active))

    def label(self, text="", **kwargs):
        self.log.append(("label", text, self.active))

    def separator(self, **kwargs):
        pass


def _draw(panel_cls, **context):
    values = dict(scene=bpy.context.scene, view_layer=bpy.context.view_layer, engine='ROWCOL',
                  object=None)
    values.update(context)
    ctx = SimpleNamespace(**values)
    layout = FakeLayout()
    panel_cls.draw(SimpleNamespace(layout=layout), ctx)
    return layout.log


def test_engine_and_properties_are_registered():
    scene = bpy.context.scene
    assert 'ROWCOL' in {getattr(cls, 'bl_idname', '') for cls in bpy.types.RenderEngine.__subclasses__()}
    scene.render.engine = 'CYCLES' if hasattr(scene, "cycles") else 'BLENDER_EEVEE'
    scene.render.engine = 'ROWCOL'  # an unknown engine would raise TypeError
    props = scene.rowcol
    assert (props.solver, props.rows, props.columns, props.light_budget, props.pixel_samples,
            props.seed, props.threads) == ('MRCS', 300, 900, 64, 1, 0, 0)
    rna = props.bl_rna.properties
    for name in ("solver", "rows", "columns", "light_budget", "pixel_samples", "seed", "threads"):
        assert len(rna[name].description) > 40, f"{name} needs a tooltip that says cost and gain"
    assert "cost" in rna["rows"].description and "cost" in rna["columns"].description


def test_properties_convert_to_core_settings():
    props = bpy.context.scene.rowcol
    props.solver = 'BRUTE_FORCE'
    props.rows, props.columns, props.light_budget = 10, 20, 30
    props.pixel_samples, props.seed, props.threads = 2, 7, 1
    s = props.to_render_settings()
    assert (s.solver, s.rows, s.columns, s.light_budget, s.pixel_samples, s.seed, s.threads) == \
        ('BRUTE_FORCE', 10, 20, 30, 2, 7, 1)
    assert s.validate() == []


def test_sampling_panel_greys_out_rows_and_columns_for_brute_force():
    from rowcol.addon import ui
    props = bpy.context.scene.rowcol
    props.solver = 'MRCS'
    log = _draw(ui.ROWCOL_PT_sampling)
    assert [e[1] for e in log] == ["solver", "rows", "columns"]
    assert all(active for _, _, active in log)
    props.solver = 'BRUTE_FORCE'
    log = _draw(ui.ROWCOL_PT_sampling)
    active = {name: a for _, name, a in log}
    assert active == {"solver": True, "rows": False, "columns": False}


def test_other_panels_draw():
    from rowcol.addon import ui
    assert [e[1] for e in _draw(ui.ROWCOL_PT_lights)] == ["light_budget", "environment_lights", "pixel_samples"]
    assert [e[1] for e in _draw(ui.ROWCOL_PT_performance)] == ["threads", "seed"]
    assert [e[1] for e in _draw(ui.ROWCOL_PT_passes)] == ["use_pass_combined", "use_pass_z", "use_pass_normal"]
    assert [e[1] for e in _draw(ui.ROWCOL_PT_film)] == ["film_transparent"]
    cube = U.add_cube()
    assert [e[1] for e in _draw(ui.ROWCOL_OBJECT_PT_visibility, object=cube)] == ["visible_camera", "visible_shadow"]


def test_last_render_panel_shows_the_stats_line(tmp_path):
    from rowcol.addon import ui
    if not (U.ROOT / "core" / "render.py").exists():
        pytest.skip("core/render.py is not there yet")
    scene = U.lit_plane_scene(8, 8)
    U.render_still(scene, tmp_path / "s.exr")
    labels = [text for kind, text, _ in _draw(ui.ROWCOL_PT_last_render) if kind == "label"]
    assert len(labels) >= 2 and any("rays" in t for t in labels)


def test_panels_poll_on_the_engine():
    from rowcol.addon import ui
    assert ui.ROWCOL_PT_sampling.poll(SimpleNamespace(engine='ROWCOL'))
    assert not ui.ROWCOL_PT_sampling.poll(SimpleNamespace(engine='CYCLES'))


def test_standard_panels_show_for_rowcol_and_are_restored_on_unregister():
    wanted = ["RENDER_PT_format", "RENDER_PT_output", "RENDER_PT_color_management",
              "DATA_PT_EEVEE_light", "DATA_PT_spot", "DATA_PT_lens", "DATA_PT_camera",
              "EEVEE_WORLD_PT_surface", "EEVEE_MATERIAL_PT_surface",
              "EEVEE_MATERIAL_PT_context_material", "OBJECT_PT_visibility"]
    for name in wanted:
        assert 'ROWCOL' in getattr(bpy.types, name).COMPAT_ENGINES, name
    for name in ("DATA_PT_light", "DATA_PT_preview", "RENDER_PT_freestyle"):
        assert 'ROWCOL' not in getattr(bpy.types, name).COMPAT_ENGINES, name
    eevee_only = bpy.types.EEVEE_MATERIAL_PT_volume.COMPAT_ENGINES
    assert 'ROWCOL' not in eevee_only

    U.ensure_unregistered()
    try:
        for name in wanted:
            assert 'ROWCOL' not in getattr(bpy.types, name).COMPAT_ENGINES, name
        assert not hasattr(bpy.types.Scene, "rowcol")
    finally:
        U.ensure_registered()
    assert 'ROWCOL' in bpy.types.RENDER_PT_format.COMPAT_ENGINES
