"""Lights: Blender light objects in Cycles' units, collected into core's light arrays.

This module owns the light units. A light's power is its colour (× blackbody colour) × energy ×
2^exposure × what its node tree emits, in W for point, spot and area lights and W/m² (irradiance)
for suns, as Cycles reads them; "Normalize" off multiplies by the emitting area as Cycles does.
Positions and directions are in world space [m]; angles in radians. Point and spot lights share
``core.scene.PointLights`` (a non-spot has a cone of OMNI_SPOT_SIZE); area shapes are
``core.scene.AREA_SHAPES`` codes.

Node-tree inputs (Emission strength and colour, Blackbody, Math, Mix…) are folded to constants by
``folding``; a light whose tree is textured keeps its sockets' own values, with a warning.

Speed (a scene may have tens of thousands of lights): each light datablock is read once per export
into an :class:`Emitter` (Python floats, Blender's default Emission tree read from its two sockets
without the general folding), each instance keeps only its emitter, matrix and name, and
:meth:`LightLists.build` transforms all instances at once in numpy. The arrays are bit for bit
those of reading every object on its own (tests/addon/test_export_lights_bulk.py).
"""
from __future__ import annotations

import dataclasses
import math
import warnings
from typing import NamedTuple

import numpy as np

from ...core.scene import AREA_SHAPES, AreaLights, PointLights, SunLights
from .context import Warnings
from .folding import MAX_DEPTH, constant_or_own, link_source, node_label, pass_through

OMNI_SPOT_SIZE = 4.0  # any cone angle >= π means "not a spot" to core
_POINT_FIELDS = {f.name for f in dataclasses.fields(PointLights)}

# -- lights ------------------------------------------------------------------------------------------

def light_strength(light) -> tuple:
    """Cycles' light strength (r, g, b) floats: colour (× temperature colour) × energy ×
    2^exposure [W; W/m² for a sun], before any "Normalize" off area factor and the node tree.
    Python floats (float64 arithmetic) rather than small numpy arrays: this runs once per light."""
    r, g, b = light.color[:3]
    if getattr(light, "use_temperature", False):
        tr, tg, tb = light.temperature_color[:3]
        r, g, b = r * tr, g * tg, b * tb
    energy = float(light.energy)
    gain = 2.0 ** float(getattr(light, "exposure", 0.0))
    return (r * energy * gain, g * energy * gain, b * energy * gain)


_TEXTURED = "using the socket's own value (RowCol does not texture lights)"


def _emission(socket, what, warnings, depth=0) -> np.ndarray:
    """RGB (3,) float64 that the shader feeding ``socket`` of a light's node tree emits: Emission
    (or Background) colour × strength, Add Shader sums, Mix Shader blends (factor clamped to
    [0, 1]); nothing connected emits nothing."""
    source = link_source(socket)
    if source is None or depth > MAX_DEPTH:
        return np.zeros(3)
    node, out = source
    kind = node.bl_idname
    if kind == 'NodeReroute' or node.mute:
        return _emission(pass_through(node, out), what, warnings, depth + 1)
    if kind in {'ShaderNodeEmission', 'ShaderNodeBackground'}:
        color = np.float64(constant_or_own(node, 'Color', what, warnings, np.ones(3), _TEXTURED))
        strength = float(constant_or_own(node, 'Strength', what, warnings, 1.0, _TEXTURED))
        return color * strength
    if kind == 'ShaderNodeAddShader':
        return sum((_emission(s, what, warnings, depth + 1) for s in list(node.inputs)[:2]), np.zeros(3))
    if kind == 'ShaderNodeMixShader':
        fac = float(constant_or_own(node, 'Fac', what, warnings, 0.5, _TEXTURED))
        fac = min(max(fac, 0.0), 1.0) if math.isfinite(fac) else 0.0
        a, b = list(node.inputs)[1:3]
        return (1.0 - fac) * _emission(a, what, warnings, depth + 1) + fac * _emission(b, what, warnings, depth + 1)
    warnings.add(f"{what}: the {node_label(node)} node in the light's node tree is not an emission shader; "
                 f"RowCol treats it as black")
    return np.zeros(3)


_ALWAYS_USES_NODES: dict = {}  # datablock class → its Use Nodes is deprecated and always True


def use_nodes(idblock) -> bool:
    """The datablock's Use Nodes (Blender 5.0 lights can have it off). Later versions always use
    the tree and deprecate the property, which then always reads True (RNA's ``is_deprecated``,
    asked once per datablock class): it is not read there, so reading stays quiet and fast."""
    cls = type(idblock)
    always = _ALWAYS_USES_NODES.get(cls)
    if always is None:
        prop = idblock.bl_rna.properties.get('use_nodes')
        always = _ALWAYS_USES_NODES[cls] = prop is None or bool(getattr(prop, "is_deprecated", False))
    if always:
        return True
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        return bool(getattr(idblock, "use_nodes", True))


def _default_tree_emission(tree):
    """(r, g, b) float emission of a node tree that is exactly Blender's default, or None: one
    unmuted Emission node linked to the Surface of the Light Output (the tree's only other node,
    the active output), its inputs unlinked, read as Color × Strength: the value
    :func:`_emission` folds that tree to, from a few properties instead of the general folding."""
    links = tree.links
    if len(links) != 1 or len(tree.nodes) != 2:
        return None
    link = links[0]
    node = link.from_node
    if (node.bl_idname != 'ShaderNodeEmission' or node.mute or link.is_muted or not link.is_valid
            or link.to_socket.identifier != 'Surface'):
        return None
    inputs = node.inputs
    r, g, b = inputs['Color'].default_value[:3]
    strength = float(inputs['Strength'].default_value)
    return (r * strength, g * strength, b * strength)


def node_emission(light, what, warnings) -> tuple:
    """The factor (r, g, b) floats a light's node tree puts on its strength, as in Cycles: what the
    shader at the Light Output's Surface emits (1 for the default Emission node, black when nothing
    is connected); 1 without a node tree or with Use Nodes off (Blender 5.0)."""
    tree = getattr(light, "node_tree", None)
    if tree is None or not use_nodes(light):
        return (1.0, 1.0, 1.0)
    out = tree.get_output_node('CYCLES')
    if out is None:
        return (0.0, 0.0, 0.0)
    default = _default_tree_emission(tree)  # the other node is then ``out``: the only one left
    if default is not None:
        return default
    return tuple(float(x) for x in _emission(out.inputs.get('Surface'), what, warnings))


def _unit_rows(v: np.ndarray) -> np.ndarray:
    """Rows of v (k, 3) float64 as unit vectors; straight down (0, 0, −1) for a row that has no
    direction (zero or non-finite length)."""
    v = np.asarray(v, np.float64).reshape(-1, 3)
    n = np.sqrt(v[:, 0] * v[:, 0] + v[:, 1] * v[:, 1] + v[:, 2] * v[:, 2])
    ok = (n > 0) & np.isfinite(n)
    out = np.empty_like(v)
    out[:] = (0.0, 0.0, -1.0)
    out[ok] = v[ok] / n[ok, None]
    return out


POINT, SUN, AREA = 0, 1, 2  # Emitter.kind: core's PointLights (point and spot), SunLights, AreaLights


class Emitter(NamedTuple):
    """What one light datablock exports, before any object's transform.

    kind: POINT (point or spot), SUN or AREA; power: (r, g, b) floats [W; W/m² for a sun], with a
    point or sun light's "Normalize" off factor; an area light with Normalize off (``per_area``)
    still multiplies it by its world-space area, ``size`` × the transform's scale ×
    ``area_factor`` (π/4 for a disc or ellipse). radius [m], spot_size, spot_blend [rad]
    (spot_size = OMNI_SPOT_SIZE for a point light), soft_falloff: point and spot; angle [rad]: sun;
    shape (AREA_SHAPES code), size (sx, sy) [m]: area."""
    kind: int
    power: tuple
    radius: float = 0.0
    spot_size: float = OMNI_SPOT_SIZE
    spot_blend: float = 0.0
    soft_falloff: bool = False
    angle: float = 0.0
    shape: int = 0
    size: tuple = (0.0, 0.0)
    per_area: bool = False
    area_factor: float = 1.0


def read_emitter(light, what, warnings) -> Emitter | None:
    """The :class:`Emitter` of light datablock ``light`` (evaluated), or None when it exports
    nothing: zero power (silently), or non-finite or negative power, an unknown type or area shape
    or a zero size (each with a warning naming ``what``). Options RowCol does not render (Cast
    Shadow off, an area light's spread) are warned about; the light is exported without them."""
    strength = light_strength(light)
    factor = node_emission(light, what, warnings)
    power = (strength[0] * factor[0], strength[1] * factor[1], strength[2] * factor[2])
    if not all(math.isfinite(x) for x in power):
        warnings.add(f"{what} has a non-finite power and was skipped")
        return None
    if min(power) < 0:
        warnings.add(f"{what} has negative power, which RowCol does not support; skipped")
        return None
    if not max(power) > 0:
        return None  # zero power: nothing to export (docs/architecture.md §6)
    normalize = getattr(light, "normalize", True)
    if not getattr(light, "use_shadow", True):
        warnings.add(f"{what}: 'Cast Shadow' off is not supported yet; the light casts shadows")
    kind = light.type
    if kind in {'POINT', 'SPOT'}:
        radius = max(float(light.shadow_soft_size), 0.0)
        if not normalize and radius > 0:
            power = tuple(x * math.pi * radius * radius for x in power)  # Cycles: unnormalised = no 1/area
        soft = bool(getattr(light, "use_soft_falloff", False))
        if kind == 'SPOT':
            return Emitter(POINT, power, radius, float(light.spot_size), float(light.spot_blend), soft)
        return Emitter(POINT, power, radius, OMNI_SPOT_SIZE, 0.0, soft)
    if kind == 'SUN':
        angle = max(float(light.angle), 0.0)
        if not normalize and angle > 0:
            disc = math.tan(angle / 2) ** 2
            power = tuple(x * math.pi * disc for x in power)
        return Emitter(SUN, power, angle=angle)
    if kind == 'AREA':
        shape = AREA_SHAPES.get(light.shape)
        if shape is None:
            warnings.add(f"{what}: unknown area shape {light.shape!r}; skipped")
            return None
        sx = float(light.size)
        sy = float(light.size_y) if light.shape in {'RECTANGLE', 'ELLIPSE'} else sx
        if not (sx > 0 and sy > 0):
            warnings.add(f"{what} has zero size and was skipped")
            return None
        spread = float(getattr(light, "spread", math.pi))
        if spread < math.pi - 1e-6:
            warnings.add(f"{what}: area light spread is not supported yet; rendered with 180°")
        return Emitter(AREA, power, shape=shape, size=(sx, sy), per_area=not normalize,
                       area_factor=math.pi / 4 if shape in (2, 3) else 1.0)
    warnings.add(f"{what}: light type {kind} is not supported; skipped")
    return None


class LightLists:
    """The scene's light instances, collected by :meth:`add` during the depsgraph walk and turned
    into core's arrays by :meth:`build`, in the order the walk met them.

    Each light datablock is read once (:func:`read_emitter`, keyed by its pointer): thousands of
    objects sharing a light cost one read, and a light without a warning is never read again. A
    datablock whose reading raised a warning is read again for each object of another name, so
    that every object is named as before. Per instance only the emitter's index, the world matrix
    and the object's name are kept; :meth:`build` transforms all instances at once. Lights with
    zero power are left out; bad ones skipped with a warning (a non-finite transform's warning
    comes in :meth:`build`, after the walk's)."""

    def __init__(self, warnings):
        self.warnings = warnings
        self.emitters: list[Emitter] = []
        self._read: dict = {}  # datablock pointer → (index into emitters or -1, warned, object name)
        self._index: list[int] = []  # per instance: its emitter
        self._matrices: list = []  # per instance: world matrix (mathutils.Matrix copy, 4×4)
        self._names: list[str] = []  # per instance: its object's name

    def add(self, ob, matrix):
        """Light object ``ob`` (evaluated) with world matrix ``matrix`` (4×4, read now: an
        instance's matrix is only valid while the walk is on it)."""
        light = ob.data
        key = light.as_pointer()
        name = ob.name
        hit = self._read.get(key)
        if hit is None or (hit[1] and hit[2] != name):
            local = Warnings()
            emitter = read_emitter(light, f"Light '{name}'", local)
            for message in local:
                self.warnings.add(message)
            index = -1
            if emitter is not None:
                index = len(self.emitters)
                self.emitters.append(emitter)
            hit = self._read[key] = (index, bool(local), name)
        if hit[0] < 0:
            return
        self._index.append(hit[0])
        self._matrices.append(matrix.copy())
        self._names.append(name)

    def build(self):
        """(PointLights, SunLights, AreaLights): float32 arrays, one row per light instance.
        Positions, directions and area matrices come from the (k, 4, 4) world matrices of all
        instances at once; an instance whose matrix is not finite is skipped with a warning."""
        k = len(self._index)
        m = np.array(self._matrices, np.float64).reshape(k, 4, 4)
        index = np.array(self._index, np.intp)
        finite = np.all(np.isfinite(m.reshape(k, 16)), axis=1)
        for i in np.flatnonzero(~finite):
            self.warnings.add(f"Light '{self._names[i]}' has a non-finite transform and was skipped")
        columns = list(zip(*self.emitters)) or [()] * len(Emitter._fields)
        col = dict(zip(Emitter._fields, columns))  # Emitter field → its value per emitter

        def field(sel, name, dtype, shape=()):
            return np.array(col[name], dtype).reshape((-1,) + shape)[index[sel]]

        kind = np.array(col["kind"], np.int8)[index]  # per instance
        power = np.array(col["power"], np.float64).reshape(-1, 3)  # per emitter

        p = finite & (kind == POINT)
        point_fields = dict(position=m[p, :3, 3].astype(np.float32), power=power[index[p]].astype(np.float32),
                            radius=field(p, "radius", np.float64).astype(np.float32),
                            direction=_unit_rows(-m[p, :3, 2]).astype(np.float32),
                            spot_size=field(p, "spot_size", np.float64).astype(np.float32),
                            spot_blend=field(p, "spot_blend", np.float64).astype(np.float32))
        if "soft_falloff" in _POINT_FIELDS:  # Blender's use_soft_falloff (core may predate it)
            point_fields["soft_falloff"] = field(p, "soft_falloff", bool)
        points = PointLights(**point_fields)

        s = finite & (kind == SUN)
        suns = SunLights(_unit_rows(-m[s, :3, 2]).astype(np.float32), power[index[s]].astype(np.float32),
                         field(s, "angle", np.float64).astype(np.float32))

        a = finite & (kind == AREA)
        size = field(a, "size", np.float64, (2,))
        area_power = power[index[a]]
        per_area = field(a, "per_area", bool)
        if np.any(per_area):  # Normalize off: × the world-space area (the transform's x and y scale)
            ma = m[a][per_area]
            scale = np.linalg.norm(ma[:, :3, :2], axis=1)
            sa = size[per_area]
            area = sa[:, 0] * scale[:, 0] * sa[:, 1] * scale[:, 1] * field(a, "area_factor", np.float64)[per_area]
            area_power[per_area] = area_power[per_area] * area[:, None]
        areas = AreaLights(m[a].astype(np.float32), field(a, "shape", np.int32), size.astype(np.float32),
                           area_power.astype(np.float32))
        return points, suns, areas
