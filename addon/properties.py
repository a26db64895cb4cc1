"""``scene.rowcol``: the render settings shown in Render Properties, one property per exposed
setting declared in :data:`core.settings.SETTINGS`."""
from __future__ import annotations

import struct

import bpy
from bpy.props import BoolProperty, EnumProperty, FloatProperty, IntProperty, PointerProperty

from ..core.settings import EXPOSED, RenderSettings, Setting

_PROPERTY = {int: IntProperty, float: FloatProperty, str: EnumProperty, bool: BoolProperty}
# Setting fields passed on to bpy.props when declared (None: Blender's default).
_OPTIONS = ("min", "max", "soft_min", "soft_max", "step", "precision", "subtype")


def blender_property(setting: Setting):
    """The ``bpy.props`` property that holds ``setting`` in ``scene.rowcol``."""
    kwargs = dict(name=setting.label, description=setting.tooltip, default=setting.default)
    if setting.items is not None:
        kwargs["items"] = list(setting.items)
    for option in _OPTIONS:
        value = getattr(setting, option)
        if value is not None:
            kwargs[option] = value
    return _PROPERTY[setting.type](**kwargs)


def _float32(x: float) -> float:
    return struct.unpack("f", struct.pack("f", x))[0]


def _shortest(x: float) -> float:
    """The shortest decimal that Blender's float32 ``x`` stands for (0.01, not 0.009999999776)."""
    for digits in range(1, 10):
        y = float(f"{x:.{digits}g}")
        if _float32(y) == x:
            return y
    return float(x)


def core_value(setting: Setting, value):
    """A ``scene.rowcol`` value as the core's type."""
    if setting.type is float:
        return _shortest(float(value))
    return setting.type(value)


class RowColSettings(bpy.types.PropertyGroup):
    """RowCol render settings of a scene."""

    __annotations__ = {s.name: blender_property(s) for s in EXPOSED}

    def to_render_settings(self) -> RenderSettings:
        """The core settings these properties describe (validate them before rendering); core-only
        settings keep their defaults."""
        return RenderSettings(**{s.name: core_value(s, getattr(self, s.name)) for s in EXPOSED})


def render_settings(scene) -> RenderSettings:
    """Core settings of ``scene`` (original or evaluated); defaults when the add-on's
    properties are missing on it."""
    props = getattr(scene, "rowcol", None)
    if props is None:
        return RenderSettings()
    return props.to_render_settings()


classes = (RowColSettings,)


def register():
    for cls in classes:
        bpy.utils.register_class(cls)
    bpy.types.Scene.rowcol = PointerProperty(type=RowColSettings, name="RowCol",
                                             description="RowCol render settings")


def unregister():
    del bpy.types.Scene.rowcol
    for cls in reversed(classes):
        bpy.utils.unregister_class(cls)
