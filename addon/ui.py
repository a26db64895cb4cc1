"""RowCol's panels, and the standard Blender panels made to show for the RowCol engine."""
from __future__ import annotations

import bpy
from bpy.types import Panel

from ..core.settings import ANIMATION, INDIRECT, LIGHTS, PERFORMANCE, SAMPLING, panel_groups

ENGINE = 'ROWCOL'


class RowColButtonsPanel:
    bl_space_type = "PROPERTIES"
    bl_region_type = "WINDOW"
    bl_context = "render"
    COMPAT_ENGINES = {ENGINE}

    @classmethod
    def poll(cls, context):
        return context.engine in cls.COMPAT_ENGINES


def draw_settings(layout, props, panel):
    """Draw the settings ``core.settings`` assigns to ``panel``: one aligned column per group,
    greyed out while the group does not matter."""
    layout.use_property_split = True
    layout.use_property_decorate = False
    for active, names in panel_groups(panel, props):
        col = layout.column(align=True)
        col.active = active
        for name in names:
            col.prop(props, name)


def auto_choice(summary: str) -> list[str]:
    """What AUTO chose in the stats line ``summary`` (its solver, refinements and last counts, and
    the estimated error, or where it stopped), one label each; [] without an AUTO render."""
    parts = summary.split(" | ") if summary else []
    if not any(p.startswith("AUTO:") for p in parts):
        return []
    return [p for p in parts if p.startswith("AUTO:") or "est. error" in p]


class ROWCOL_PT_sampling(RowColButtonsPanel, Panel):
    """Sampling: the solver, then its settings (AUTO: Target Error and Time Limit, and what the last
    render chose)."""
    bl_label = SAMPLING

    def draw(self, context):
        props = context.scene.rowcol
        draw_settings(self.layout, props, SAMPLING)
        if props.solver == 'AUTO':
            from .engine import last_stats
            chosen = auto_choice(last_stats(context.scene.name))
            if chosen:
                col = self.layout.column(align=True)
                col.label(text="Last render:")
                for text in chosen:
                    col.label(text=text)


class ROWCOL_PT_lights(RowColButtonsPanel, Panel):
    bl_label = LIGHTS

    def draw(self, context):
        draw_settings(self.layout, context.scene.rowcol, LIGHTS)


class ROWCOL_PT_indirect(RowColButtonsPanel, Panel):
    bl_label = INDIRECT

    def draw(self, context):
        draw_settings(self.layout, context.scene.rowcol, INDIRECT)


class ROWCOL_PT_film(RowColButtonsPanel, Panel):
    bl_label = "Film"
    bl_options = {'DEFAULT_CLOSED'}

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        layout.use_property_decorate = False
        layout.prop(context.scene.render, "film_transparent", text="Transparent")


class ROWCOL_PT_film_pixel_filter(RowColButtonsPanel, Panel):
    """Film ▸ Pixel Filter: the width of the Blackman–Harris filter the gather points are spread by.
    It is Cycles' own setting (``scene.cycles.filter_width``), so a file renders with the same
    filter in both engines and changing it here changes it for Cycles too; while the Cycles add-on
    is disabled, the width the file holds is shown and used, and cannot be changed."""
    bl_label = "Pixel Filter"
    bl_parent_id = "ROWCOL_PT_film"

    def draw(self, context):
        from .export.camera import filter_width
        layout = self.layout
        layout.use_property_split = True
        layout.use_property_decorate = False
        scene = context.scene
        cycles = getattr(scene, "cycles", None)
        col = layout.column()
        if cycles is not None and hasattr(cycles, "filter_width"):
            col.prop(cycles, "filter_width", text="Width")
            kind = getattr(cycles, "pixel_filter_type", 'BLACKMAN_HARRIS')
            if kind != 'BLACKMAN_HARRIS':
                col.label(text=f"Cycles' filter is {kind.replace('_', ' ').title()}: RowCol uses "
                               f"Blackman-Harris of this width", icon='INFO')
        else:
            col.label(text=f"Blackman-Harris, width {filter_width(scene):.2f} px", icon='INFO')
            col.label(text="Cycles' setting: enable the Cycles add-on to change it")


class ROWCOL_PT_performance(RowColButtonsPanel, Panel):
    bl_label = PERFORMANCE
    bl_options = {'DEFAULT_CLOSED'}

    def draw(self, context):
        draw_settings(self.layout, context.scene.rowcol, PERFORMANCE)


class ROWCOL_PT_animation(RowColButtonsPanel, Panel):
    """Animation: how frames share work (Temporal, Frame Chunk; core/tensor.py)."""
    bl_label = ANIMATION
    bl_options = {'DEFAULT_CLOSED'}

    def draw(self, context):
        rc = context.scene.rowcol
        draw_settings(self.layout, rc, ANIMATION)
        if rc.temporal == 'TENSOR':  # what Tensor does with the chosen solver (core/tensor.py)
            if rc.solver == 'AUTO':
                text = "Automatic: chooses on each chunk's first frame"
            elif rc.solver != 'MRCS':
                text = "Tensor needs Row-Column Sampling or Automatic: frames render on their own"
            else:
                text = ""
            if text:
                self.layout.label(text=text, icon='INFO')


class ROWCOL_PT_last_render(RowColButtonsPanel, Panel):
    bl_label = "Last Render"
    bl_options = {'DEFAULT_CLOSED'}

    def draw(self, context):
        from .engine import last_stats
        layout = self.layout
        summary = last_stats(context.scene.name)
        if not summary:
            layout.label(text="No RowCol render yet")
            return
        col = layout.column(align=True)
        for part in summary.split(" | "):
            col.label(text=part)


class ROWCOL_PT_passes(RowColButtonsPanel, Panel):
    bl_label = "Passes"
    bl_context = "view_layer"

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        layout.use_property_decorate = False
        view_layer = context.view_layer

        col = layout.column(heading="Include", align=True)
        col.prop(view_layer, "use_pass_combined")
        col.prop(view_layer, "use_pass_z")
        col.prop(view_layer, "use_pass_normal")


class ROWCOL_OBJECT_PT_visibility(RowColButtonsPanel, Panel):
    bl_label = "Ray Visibility"
    bl_context = "object"
    bl_parent_id = "OBJECT_PT_visibility"

    @classmethod
    def poll(cls, context):
        ob = context.object
        return super().poll(context) and ob is not None and ob.type in {
            'MESH', 'CURVE', 'SURFACE', 'META', 'FONT'}

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        ob = context.object

        col = layout.column(heading="Ray Visibility")
        col.prop(ob, "visible_camera", text="Camera", toggle=False)
        col.prop(ob, "visible_shadow", text="Shadow", toggle=False)
        # Holdout is drawn by OBJECT_PT_visibility itself (Mask); the catcher is Cycles' flag
        col = layout.column(heading="Mask")
        col.prop(ob, "is_shadow_catcher", toggle=False)


classes = (
    ROWCOL_PT_sampling,
    ROWCOL_PT_lights,
    ROWCOL_PT_indirect,
    ROWCOL_PT_film,
    ROWCOL_PT_film_pixel_filter,
    ROWCOL_PT_performance,
    ROWCOL_PT_animation,
    ROWCOL_PT_last_render,
    ROWCOL_PT_passes,
    ROWCOL_OBJECT_PT_visibility,
)


# -- Blender's own panels ------------------------------------------------------------------------

# Panels that Blender's simple engines show ('BLENDER_RENDER' in COMPAT_ENGINES) and that make no
# sense for RowCol.
_EXCLUDE = {
    'DATA_PT_light',            # draws only the type; DATA_PT_EEVEE_light below draws it all
    'DATA_PT_preview',          # RowCol renders no previews
    'RENDER_PT_freestyle',
    'VIEWLAYER_PT_freestyle',
    'VIEWLAYER_PT_freestyle_lineset',
    'VIEWLAYER_PT_freestyle_linestyle_strokes',
    'VIEWLAYER_PT_freestyle_linestyle_color',
    'VIEWLAYER_PT_freestyle_linestyle_alpha',
    'VIEWLAYER_PT_freestyle_linestyle_thickness',
    'VIEWLAYER_PT_freestyle_linestyle_geometry',
    'VIEWLAYER_PT_freestyle_linestyle_texture',
    'VIEWLAYER_PT_freestyle_animation',
    'MATERIAL_PT_freestyle_line',
    'NODE_DATA_PT_light',
}

# EEVEE panels that draw only engine-neutral properties RowCol reads: the light's colour,
# power, radius, shape and size; the world and material node views.
_INCLUDE = {
    'DATA_PT_EEVEE_light',
    'NODE_DATA_PT_EEVEE_light',
    'EEVEE_WORLD_PT_surface',
    'EEVEE_MATERIAL_PT_context_material',
    'EEVEE_MATERIAL_PT_surface',
    'DATA_PT_camera_dof',           # focus distance/object; RowCol's thin lens reads them as Cycles
    'DATA_PT_camera_dof_aperture',  # f-stop, blades, rotation, ratio
}

_added: list = []


def compat_panels():
    """Blender's panel classes that should also show for RowCol."""
    panels = []
    for panel in bpy.types.Panel.__subclasses__():
        engines = getattr(panel, 'COMPAT_ENGINES', None)
        if not isinstance(engines, set):
            continue
        name = panel.__name__
        if name.startswith(("ROWCOL_", "CYCLES_", "NODE_CYCLES_")) or name in _EXCLUDE:
            continue
        if 'BLENDER_RENDER' in engines or name in _INCLUDE:
            panels.append(panel)
    return panels


def _add_compat():
    for panel in compat_panels():
        engines = panel.COMPAT_ENGINES
        if ENGINE not in engines:
            engines.add(ENGINE)
            _added.append(engines)


def _remove_compat():
    while _added:
        _added.pop().discard(ENGINE)


def register():
    for cls in classes:
        parent = getattr(cls, "bl_parent_id", "")
        if parent and not hasattr(bpy.types, parent):
            continue  # the parent panel does not exist in this Blender version
        bpy.utils.register_class(cls)
    _add_compat()


def unregister():
    _remove_compat()
    for cls in reversed(classes):
        if getattr(cls, "is_registered", False):
            bpy.utils.unregister_class(cls)
