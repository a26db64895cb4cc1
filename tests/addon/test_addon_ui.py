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
            props.seed, props.threads) == ('AUTO', 300, 900, 0, 1, 0, 0)  # AUTO: issue 13 (was MRCS); 0: issue 11
    rna = props.bl_rna.properties
    for name in ("solver", "rows", "columns", "light_budget", "pixel_samples", "seed", "threads", "target_error",
                 "time_limit"):
        assert len(rna[name].description) > 40, f"{name} needs a tooltip that says cost and gain"
    assert "cost" in rna["rows"].description and "cost" in rna["columns"].description
    assert "cost" in rna["target_error"].description


def test_properties_convert_to_core_settings():
    props = bpy.context.scene.rowcol
    props.solver = 'BRUTE_FORCE'
    props.rows, props.columns, props.light_budget = 10, 20, 30
    props.pixel_samples, props.seed, props.threads = 2, 7, 1
    s = props.to_render_settings()
    assert (s.solver, s.rows, s.columns, s.light_budget, s.pixel_samples, s.seed, s.threads) == \
        ('BRUTE_FORCE', 10, 20, 30, 2, 7, 1)
    assert s.validate() == []


def test_sampling_panel_greys_out_the_default_solver_s_settings_for_brute_force():
    from rowcol.addon import ui
    props = bpy.context.scene.rowcol
    props.solver = 'MRCS'
    log = _draw(ui.ROWCOL_PT_sampling)
    assert [e[1] for e in log] == ["solver", "rows", "columns", "pixel_samples", "adaptive_samples",
                                   "adaptive_threshold"]
    assert all(active for _, name, active in log if name != "adaptive_threshold")
    props.solver = 'BRUTE_FORCE'
    log = _draw(ui.ROWCOL_PT_sampling)
    active = {name: a for _, name, a in log}
    # brute force reads nothing: the default solver's (AUTO's) settings, greyed out
    assert active == {"solver": True, "target_error": False, "time_limit": False, "pixel_samples": True,
                      "adaptive_samples": True, "adaptive_threshold": False}
    # Pixel Samples, as Cycles' samples, sits in Sampling, after the solver's own settings, then Adaptive
    # Samples and its threshold (greyed out while it is off)
    assert [e[1] for e in log][-3:] == ["pixel_samples", "adaptive_samples", "adaptive_threshold"]


def test_other_panels_draw():
    from rowcol.addon import ui
    assert [e[1] for e in _draw(ui.ROWCOL_PT_lights)] == ["light_budget", "environment_lights"]
    assert [e[1] for e in _draw(ui.ROWCOL_PT_performance)] == ["threads", "seed"]
    assert [e[1] for e in _draw(ui.ROWCOL_PT_passes)] == ["use_pass_combined", "use_pass_z", "use_pass_normal"]
    assert [e[1] for e in _draw(ui.ROWCOL_PT_film)] == ["film_transparent"]
    cube = U.add_cube()
    assert [e[1] for e in _draw(ui.ROWCOL_OBJECT_PT_visibility, object=cube)] == ["visible_camera", "visible_shadow",
                                                                                 "is_shadow_catcher"]


def _settings():
    from rowcol.core import settings
    return settings


def test_every_exposed_setting_is_a_property_as_declared():
    S = _settings()
    rna = bpy.context.scene.rowcol.bl_rna.properties
    assert [p.identifier for p in rna if p.identifier in S.SETTING] == [s.name for s in S.EXPOSED]
    for s in S.SETTINGS:
        if not s.exposed:
            assert s.name not in rna, f"{s.name} is core-only"
            continue
        p = rna[s.name]
        assert (p.name, p.description) == (s.label, s.tooltip), s.name
        if s.type is str:
            assert (p.type, p.default) == ('ENUM', s.default), s.name
            continue
        if s.type is bool:
            assert (p.type, p.default) == ('BOOLEAN', s.default), s.name
            continue
        assert p.type == {int: 'INT', float: 'FLOAT'}[s.type], s.name
        assert p.default == pytest.approx(s.default, rel=1e-7), s.name
        unbounded = (-2 ** 31, 2 ** 31 - 1) if s.type is int else (p.hard_min, p.hard_max)  # Blender's limits
        hard = (unbounded[0] if s.min is None else s.min, unbounded[1] if s.max is None else s.max)
        assert (p.hard_min, p.hard_max) == pytest.approx(hard, rel=1e-7), s.name
        soft = (hard[0] if s.soft_min is None else s.soft_min, hard[1] if s.soft_max is None else s.soft_max)
        assert (p.soft_min, p.soft_max) == pytest.approx(soft, rel=1e-7), s.name
        if s.type is float:
            assert p.subtype == (s.subtype or 'NONE'), s.name
            if s.precision is not None:
                assert p.precision == s.precision, s.name
            if s.step is not None:
                assert p.step == pytest.approx(s.step, rel=1e-6), s.name


def test_the_solver_enum_is_the_registry():
    from rowcol.core.solvers import SOLVERS
    p = bpy.context.scene.rowcol.bl_rna.properties["solver"]
    assert [(i.identifier, i.name, i.description) for i in p.enum_items] == \
        [(i.id, i.label, i.description) for i in SOLVERS.values()]
    assert p.default == 'AUTO'  # issue 13's sanctioned change (was 'MRCS')


def test_default_properties_are_the_default_settings():
    S = _settings()
    assert bpy.context.scene.rowcol.to_render_settings() == S.RenderSettings()  # clamp 0.01, not float32's


def _other_value(s):
    """A valid value of setting ``s`` other than its default."""
    if s.items is not None:
        return [item[0] for item in s.items if item[0] != s.default][-1]
    if s.type is bool:
        return not s.default
    if s.type is float:
        return 0.02 if s.default != 0.02 else 0.03
    return s.default + 1 if s.max is None or s.default < s.max else s.default - 1


def test_to_render_settings_round_trips_non_default_values():
    S = _settings()
    props = bpy.context.scene.rowcol
    values = {s.name: _other_value(s) for s in S.EXPOSED}
    for name, value in values.items():
        setattr(props, name, value)
    out = props.to_render_settings()
    assert {name: getattr(out, name) for name in values} == values  # exactly: 0.02, not float32's
    assert out == S.RenderSettings(**values) and out.validate() == []
    for name, value in values.items():
        assert type(getattr(out, name)) is type(value), name
    props.clamp = 0.0123
    assert props.to_render_settings().clamp == 0.0123


def test_properties_clamp_to_the_declared_bounds():
    S = _settings()
    props = bpy.context.scene.rowcol
    for s in S.EXPOSED:
        if s.type is int and s.max is not None:
            setattr(props, s.name, min(s.max + 1, 2 ** 31 - 1))
            assert getattr(props, s.name) == s.max, s.name
        if s.type is int and s.min is not None:
            setattr(props, s.name, s.min - 1)
            assert getattr(props, s.name) == s.min, s.name
    assert props.to_render_settings().validate() == []


@pytest.mark.parametrize("solver", ['MRCS', 'VISIBILITY_CLUSTERING', 'LIGHTSLICE', 'LIGHTCUTS', 'BRUTE_FORCE',
                                    'AUTO'])
def test_each_solver_draws_its_settings(solver):
    from rowcol.addon import ui
    from rowcol.core.solvers import DEFAULT_SOLVER, SOLVERS
    assert set(SOLVERS) == {'MRCS', 'VISIBILITY_CLUSTERING', 'LIGHTSLICE', 'LIGHTCUTS', 'BRUTE_FORCE', 'AUTO'}
    bpy.context.scene.rowcol.solver = solver
    log = [e for e in _draw(ui.ROWCOL_PT_sampling) if e[0] == "prop"]
    own = SOLVERS[solver].settings
    shown = own or SOLVERS[DEFAULT_SOLVER].settings
    assert log == [("prop", "solver", True)] + [("prop", name, bool(own)) for name in shown] + \
        [("prop", "pixel_samples", True), ("prop", "adaptive_samples", True), ("prop", "adaptive_threshold", False)]


def test_auto_shows_its_target_and_limit_first_and_after_a_render_what_it_chose(tmp_path):
    from rowcol.addon import ui
    scene = U.lit_plane_scene(8, 8)
    scene.rowcol.solver = 'AUTO'
    log = _draw(ui.ROWCOL_PT_sampling)
    assert [e[1] for e in log][:3] == ["solver", "target_error", "time_limit"]
    U.render_still(scene, tmp_path / "auto.exr")
    labels = [text for kind, text, _ in _draw(ui.ROWCOL_PT_sampling) if kind == "label"]
    assert labels[0] == "Last render:" and labels[1].startswith("AUTO: ") and "est. error" in labels[-1]
    assert ui.auto_choice("MRCS 1.00 s | 1 M rays") == []


def test_settings_panels_draw_the_declarations():
    from rowcol.addon import ui
    S = _settings()
    panels = {S.LIGHTS: ui.ROWCOL_PT_lights, S.INDIRECT: ui.ROWCOL_PT_indirect,
              S.PERFORMANCE: ui.ROWCOL_PT_performance, S.SAMPLING: ui.ROWCOL_PT_sampling}
    props = bpy.context.scene.rowcol
    for bounces in (0, 1):
        props.indirect_bounces = bounces
        for panel, cls in panels.items():
            assert cls.bl_label == panel
            expected = [("prop", name, active) for active, names in S.panel_groups(panel, props)
                        for name in names]
            assert [e for e in _draw(cls) if e[0] == "prop"] == expected, panel
    assert [e[1:] for e in _draw(ui.ROWCOL_PT_indirect)] == [
        ("indirect_bounces", True), ("vpl_count", True), ("clamp", True), ("clamp_compensation", True)]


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
              "EEVEE_MATERIAL_PT_context_material", "OBJECT_PT_visibility",
              "DATA_PT_camera_dof", "DATA_PT_camera_dof_aperture"]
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


def test_the_animation_panel_says_what_tensor_does_with_the_solver():
    from rowcol.addon import ui
    props = bpy.context.scene.rowcol
    assert [e[1] for e in _draw(ui.ROWCOL_PT_animation) if e[0] == "label"] == []  # Per Frame: nothing to say
    props.temporal = 'TENSOR'
    for solver, says in (('MRCS', []), ('AUTO', ["Automatic: chooses on each chunk's first frame"]),
                         ('LIGHTCUTS', ["Tensor needs Row-Column Sampling or Automatic: frames render on their own"])):
        props.solver = solver
        assert [e[1] for e in _draw(ui.ROWCOL_PT_animation) if e[0] == "label"] == says, solver


def test_adaptive_samples_are_properties_drawn_in_sampling_that_reach_the_render(tmp_path):
    from rowcol.addon import engine, ui
    props = bpy.context.scene.rowcol
    rna = props.bl_rna.properties
    assert (props.adaptive_samples, props.adaptive_threshold) == (False, pytest.approx(0.05))
    assert rna["adaptive_samples"].type == 'BOOLEAN' and "Pixel Samples" in rna["adaptive_samples"].description
    props.adaptive_samples = True
    log = [e for e in _draw(ui.ROWCOL_PT_sampling) if e[0] == "prop"]
    assert log[-3:] == [("prop", "pixel_samples", True), ("prop", "adaptive_samples", True),
                        ("prop", "adaptive_threshold", True)]
    props.adaptive_threshold = 0.2
    s = props.to_render_settings()
    assert (s.adaptive_samples, s.adaptive_threshold) == (True, 0.2)
    scene = U.lit_plane_scene(8, 8)
    scene.rowcol.pixel_samples, scene.rowcol.adaptive_samples = 4, True
    U.render_still(scene, tmp_path / "adaptive.exr")
    assert "4 samples at " in engine.last_stats(scene.name) and "(adaptive)" in engine.last_stats(scene.name)
