"""The pixel filter in RowCol's Film panel, and RowCol's filter against Cycles' on a sharp edge.

RowCol's Film ▸ Pixel Filter sub-panel draws Cycles' own width (``scene.cycles.filter_width``), so
a file renders with the same filter in both engines and a user who changes it in either engine's
panel changes it for both; while the Cycles add-on is disabled, the width the file holds is shown
and exported.

The edge test renders a white emitter (strength 1) whose straight edge crosses a 32 × 32 view at
20° over a black world, so each pixel is the filter-weighted share of the emitter, at the default
width and at 3 px (set in RowCol's panel): Cycles (512 samples) and RowCol (256 pixel samples,
brute force) twice each with different seeds. On the pixels the filter spreads the edge over,
σ = ‖C₁ − C₂‖ / (2‖C‖) and σ_R = ‖R₁ − R₂‖ / (2‖R‖) are the relative noise of the means C and R,
and

    ‖R − C‖ / ‖C‖  ≤  3 σ + 3 σ_R + 0.2 %,

the 0.2 % for the filter tables (1024 entries in both, inverted differently). Measured: 0.4 % at
1.5 px and 0.6 % at 3 px (σ 0.2–0.3 %, σ_R 0.3–0.5 %); the other width's image is 13–14 % off,
over 3× the tolerance, so a filter width RowCol ignored would fail.
"""
import math
from types import SimpleNamespace

import numpy as np
import pytest

import addon_util as au

bpy = pytest.importorskip("bpy")
pytestmark = pytest.mark.usefixtures("rowcol")

RES = (32, 32)
CYCLES_SAMPLES = 512
ROWCOL_SAMPLES = 256
MODEL = 0.002


class Recorder:
    """A layout that records what a panel's draw() puts in it."""

    def __init__(self, log=None):
        self.log = [] if log is None else log
        self.active = self.enabled = True
        self.use_property_split = False
        self.use_property_decorate = True

    def _child(self, *args, **kwargs):
        return Recorder(self.log)

    column = row = box = split = _child

    def prop(self, data, name, **kwargs):
        assert hasattr(data, name), f"{type(data).__name__} has no property {name!r}"
        self.log.append(("prop", data, name, kwargs.get("text")))

    def label(self, text="", **kwargs):
        self.log.append(("label", None, text, None))

    def separator(self, **kwargs):
        pass


def draw_filter_panel(scene=None):
    from rowcol.addon import ui
    layout = Recorder()
    ctx = SimpleNamespace(scene=scene or bpy.context.scene, engine='ROWCOL')
    ui.ROWCOL_PT_film_pixel_filter.draw(SimpleNamespace(layout=layout), ctx)
    return layout.log


def exported_width():
    return au.export_current().scene.filter_width


def test_the_film_panel_has_a_pixel_filter_subpanel():
    from rowcol.addon import ui
    au.reset_scene()
    cls = ui.ROWCOL_PT_film_pixel_filter
    assert cls.is_registered and cls.bl_parent_id == ui.ROWCOL_PT_film.__name__ == "ROWCOL_PT_film"
    assert hasattr(bpy.types, "ROWCOL_PT_film_pixel_filter")
    assert cls.bl_label == "Pixel Filter" and cls.bl_context == "render"
    assert cls.poll(SimpleNamespace(engine='ROWCOL')) and not cls.poll(SimpleNamespace(engine='CYCLES'))
    assert ui.ROWCOL_PT_film in ui.classes and ui.classes.index(cls) == ui.classes.index(ui.ROWCOL_PT_film) + 1


def test_the_panel_draws_cycles_filter_width_which_the_export_reads():
    scene = au.lit_plane_scene()
    log = draw_filter_panel()
    assert [(kind, name, text) for kind, _, name, text in log] == [("prop", "filter_width", "Width")]
    assert log[0][1] == scene.cycles  # Cycles' own property: one setting for both engines
    assert scene.cycles.filter_width == pytest.approx(1.5) and exported_width() == pytest.approx(1.5)
    scene.cycles.filter_width = 3.25  # what the user types into RowCol's panel
    assert exported_width() == pytest.approx(3.25)


def test_another_cycles_filter_type_is_named_in_the_panel():
    scene = au.reset_scene()
    scene.cycles.pixel_filter_type = 'GAUSSIAN'
    labels = [name for kind, _, name, _ in draw_filter_panel() if kind == "label"]
    assert len(labels) == 1 and "Gaussian" in labels[0] and "Blackman-Harris" in labels[0]


@pytest.mark.parametrize("kind", ['BOX', 'GAUSSIAN'])
def test_another_cycles_filter_type_is_named_in_a_warning(kind):
    au.lit_plane_scene().cycles.pixel_filter_type = kind
    named = [w for w in au.export_current().warnings if "Pixel filter type" in w]
    assert len(named) == 1 and kind.title() in named[0] and "Blackman-Harris" in named[0]
    bpy.context.scene.cycles.pixel_filter_type = 'BLACKMAN_HARRIS'
    assert not [w for w in au.export_current().warnings if "Pixel filter type" in w]


def test_a_file_keeps_its_filter_with_the_cycles_addon_disabled(tmp_path):
    import addon_utils

    from rowcol.addon.export.camera import cycles_filter_type, filter_width
    scene = au.lit_plane_scene()
    scene.cycles.filter_width = 2.5
    path = str(tmp_path / "filter.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path)
    bpy.ops.wm.open_mainfile(filepath=path)
    assert exported_width() == pytest.approx(2.5)
    addon_utils.disable("cycles")
    try:
        scene = bpy.context.scene
        assert not hasattr(scene, "cycles")
        assert exported_width() == pytest.approx(2.5)  # the width the file holds
        labels = [name for kind, _, name, _ in draw_filter_panel(scene) if kind == "label"]
        assert any("2.50 px" in text for text in labels) and any("Cycles" in text for text in labels)
        assert filter_width(bpy.data.scenes.new("Never set")) == pytest.approx(1.5)  # Cycles' default
        assert cycles_filter_type(scene) == 'BLACKMAN_HARRIS'
        assert cycles_filter_type(bpy.data.scenes.new("Never set either")) == 'BLACKMAN_HARRIS'
    finally:
        addon_utils.enable("cycles")
    assert hasattr(bpy.context.scene, "cycles")


def edge_scene(angle_deg=20.0):
    """A white emitter (strength 1) filling the view on one side of a straight edge through the
    centre at ``angle_deg``, seen from above by an orthographic camera, black world."""
    scene = au.reset_scene(*RES)
    a = math.radians(angle_deg)
    d, n = np.array([math.cos(a), math.sin(a)]), np.array([-math.sin(a), math.cos(a)])
    offset = np.array([0.013, -0.021])  # the edge off the pixel grid's centre lines too
    corners = [offset - 10 * d, offset + 10 * d, offset + 10 * d + 10 * n, offset - 10 * d + 10 * n]
    au.add_mesh("Emitter", [(x, y, 0.0) for x, y in corners], [(0, 1, 2, 3)],
                au.emission_material("White", (1.0, 1.0, 1.0), 1.0))
    au.add_camera((0.0, 0.0, 5.0), (0.0, 0.0, 0.0), type='ORTHO', ortho_scale=2.0)
    au.set_world((0.0, 0.0, 0.0))
    return scene


def rowcol_edge(scene, seed):
    """RowCol's image (h, w, 3) float64 of ``scene`` (brute force, ROWCOL_SAMPLES pixel samples)
    and the filter width the export read."""
    from rowcol.core.render import render
    from rowcol.core.settings import RenderSettings
    scene.render.engine = 'ROWCOL'
    ex = au.export_current(scene)
    out = render(ex.scene, RenderSettings(solver="BRUTE_FORCE", light_budget=4, pixel_samples=ROWCOL_SAMPLES,
                                          seed=seed))
    assert np.all(np.isfinite(out.combined))
    return out.combined[..., :3].astype(np.float64), ex.scene.filter_width


def cycles_edge(scene, tmp_path, seed):
    """Cycles' image (h, w, 3) float64 of the same file: the filter the panel set (the file's)."""
    au.blend_module().configure_cycles(scene, CYCLES_SAMPLES, seed, threads=2)  # filter_width=None: the file's
    return au.rgba(au.render_still(scene, tmp_path / f"edge_{seed}.exr"))[..., :3].astype(np.float64)


def test_the_filter_matches_cycles_on_a_sharp_edge(tmp_path):
    images = {}
    for width in (1.5, 3.0):
        scene = edge_scene()
        scene.cycles.filter_width = width  # RowCol's Film ▸ Pixel Filter ▸ Width
        (r1, exported), (r2, _) = rowcol_edge(scene, 0), rowcol_edge(scene, 1)
        assert exported == pytest.approx(width)
        c1, c2 = cycles_edge(scene, tmp_path, 1), cycles_edge(scene, tmp_path, 2)
        assert scene.cycles.filter_width == pytest.approx(width) and scene.cycles.pixel_filter_type == 'BLACKMAN_HARRIS'
        images[width] = (r1, r2, c1, c2)
    # only the pixels the edge's filter reaches: elsewhere both are exactly 0 or 1
    edge = np.any([(c > 1e-3) & (c < 1 - 1e-3) for *_, c, _ in images.values()], axis=0)
    assert edge.sum() > 100

    def norm(a):
        return np.linalg.norm(a[edge])

    for width, (r1, r2, c1, c2) in images.items():
        r, c = 0.5 * (r1 + r2), 0.5 * (c1 + c2)
        assert 0.3 < c.mean() < 0.7, "the edge should split the view"
        sigma, sigma_r = norm(c1 - c2) / (2 * norm(c)), norm(r1 - r2) / (2 * norm(r))
        other = images[4.5 - width]
        err, wrong = norm(r - c) / norm(c), norm(r - 0.5 * (other[2] + other[3])) / norm(c)
        tolerance = 3 * sigma + 3 * sigma_r + MODEL
        msg = (f"width {width}: rel L2 {err:.4f} on {edge.sum()} edge pixels (Cycles noise {sigma:.4f}, "
               f"RowCol's {sigma_r:.4f}), against the other width's Cycles {wrong:.4f}")
        print(msg)
        assert err <= tolerance, msg
        assert wrong > 3 * tolerance, msg
