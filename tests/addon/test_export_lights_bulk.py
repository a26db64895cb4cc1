"""The bulk light export (addon/export/lights.py: each light datablock read once, all instances
transformed at once) against the per-object export it replaced, kept here as the reference: the
same arrays, bit for bit, and the same warnings in the same order, on a scene of many lights of
every kind (tests/addon/many_lights.py)."""
import math
import warnings as pywarnings

import numpy as np
import pytest

import addon_util as U
import many_lights

bpy = pytest.importorskip("bpy")


@pytest.fixture(autouse=True)
def _scene(empty_scene):
    yield empty_scene


class _Warnings(list):
    def add(self, message):
        if message not in self:
            self.append(message)


def _reference_emission(light, what, warnings):
    """The node tree's factor as the per-object export read it: always the general folding."""
    from rowcol.addon.export import lights
    tree = getattr(light, "node_tree", None)
    with pywarnings.catch_warnings():
        pywarnings.simplefilter("ignore", DeprecationWarning)
        nodes_on = bool(getattr(light, "use_nodes", True))
    if tree is None or not nodes_on:
        return np.ones(3)
    out = tree.get_output_node('CYCLES')
    if out is None:
        return np.zeros(3)
    return lights._emission(out.inputs.get('Surface'), what, warnings)


def _reference_unit(v):
    v = np.asarray(v, np.float64)
    n = np.linalg.norm(v)
    return v / n if n > 0 and np.isfinite(n) else np.float64([0, 0, -1])


def _reference_lights(depsgraph):
    """(points, suns, areas, warnings): the per-object light export (before the bulk path): every
    light instance read on its own, numpy per light."""
    from rowcol.core.scene import AREA_SHAPES
    ws = _Warnings()
    point = {k: [] for k in ("position", "power", "radius", "direction", "spot_size", "spot_blend", "soft")}
    sun = {k: [] for k in ("direction", "strength", "angle")}
    area = {k: [] for k in ("matrix", "shape", "size", "power")}
    for inst in depsgraph.object_instances:
        ob = inst.object
        if ob.hide_render or ob.type != 'LIGHT' or not inst.show_self:
            continue
        light = ob.data
        what = f"Light '{ob.name}'"
        color = np.float64(light.color[:3])
        if light.use_temperature:
            color = color * np.float64(light.temperature_color[:3])
        power = color * float(light.energy) * 2.0 ** float(light.exposure)
        power = power * _reference_emission(light, what, ws)
        if not np.all(np.isfinite(power)):
            ws.add(f"{what} has a non-finite power and was skipped")
            continue
        if np.any(power < 0):
            ws.add(f"{what} has negative power, which RowCol does not support; skipped")
            continue
        if not np.any(power > 0):
            continue
        m = np.array(inst.matrix_world, np.float64)
        if not np.all(np.isfinite(m)):
            ws.add(f"{what} has a non-finite transform and was skipped")
            continue
        if not light.use_shadow:
            ws.add(f"{what}: 'Cast Shadow' off is not supported yet; the light casts shadows")
        if light.type in {'POINT', 'SPOT'}:
            radius = max(float(light.shadow_soft_size), 0.0)
            if not light.normalize and radius > 0:
                power = power * math.pi * radius * radius
            point["position"].append(m[:3, 3])
            point["power"].append(power)
            point["radius"].append(radius)
            point["direction"].append(_reference_unit(-m[:3, 2]))
            point["soft"].append(bool(light.use_soft_falloff))
            spot = light.type == 'SPOT'
            point["spot_size"].append(float(light.spot_size) if spot else 4.0)
            point["spot_blend"].append(float(light.spot_blend) if spot else 0.0)
        elif light.type == 'SUN':
            angle = max(float(light.angle), 0.0)
            if not light.normalize and angle > 0:
                power = power * math.pi * math.tan(angle / 2) ** 2
            sun["direction"].append(_reference_unit(-m[:3, 2]))
            sun["strength"].append(power)
            sun["angle"].append(angle)
        else:
            shape = AREA_SHAPES[light.shape]
            sx = float(light.size)
            sy = float(light.size_y) if light.shape in {'RECTANGLE', 'ELLIPSE'} else sx
            if not light.normalize:
                scale = np.linalg.norm(m[:3, :2], axis=0)
                power = power * (sx * scale[0] * sy * scale[1] * (math.pi / 4 if shape in (2, 3) else 1.0))
            if light.spread < math.pi - 1e-6:
                ws.add(f"{what}: area light spread is not supported yet; rendered with 180°")
            area["matrix"].append(m)
            area["shape"].append(shape)
            area["size"].append((sx, sy))
            area["power"].append(power)

    def f32(lst, shape):
        return np.array(lst, np.float32).reshape((-1,) + shape)
    points = dict(position=f32(point["position"], (3,)), power=f32(point["power"], (3,)),
                  radius=f32(point["radius"], ()), direction=f32(point["direction"], (3,)),
                  spot_size=f32(point["spot_size"], ()), spot_blend=f32(point["spot_blend"], ()),
                  soft_falloff=np.array(point["soft"], bool))
    suns = dict(direction=f32(sun["direction"], (3,)), strength=f32(sun["strength"], (3,)),
                angle=f32(sun["angle"], ()))
    areas = dict(matrix=f32(area["matrix"], (4, 4)), shape=np.array(area["shape"], np.int32),
                 size=f32(area["size"], (2,)), power=f32(area["power"], (3,)))
    return points, suns, areas, list(ws)


def _assert_same(exported, reference):
    for name, ref in reference.items():
        got = getattr(exported, name)
        assert got.dtype == ref.dtype and got.shape == ref.shape, name
        assert np.array_equal(got, ref), name


def test_bulk_light_export_equals_the_per_object_export():
    made = many_lights.build(400)
    depsgraph = bpy.context.evaluated_depsgraph_get()
    result = U.export_current()
    points, suns, areas, ref_warnings = _reference_lights(depsgraph)
    s = result.scene
    # the scene holds what the builder promises: instances of every kind, some of them hidden
    assert len(s.point_lights) > 300 and len(s.sun_lights) >= 20 and len(s.area_lights) >= 40
    assert len(s.point_lights) + len(s.sun_lights) + len(s.area_lights) > made
    _assert_same(s.point_lights, points)
    _assert_same(s.sun_lights, suns)
    _assert_same(s.area_lights, areas)
    light_warnings = [w for w in result.warnings if w.startswith("Light '")]
    assert light_warnings == ref_warnings
    # the warnings of every kind the builder sets up, each object named (a shared datablock: both)
    for text in ("NoShadow0", "NoShadow1", "'ObNarrow': area light spread", "'ObNegative' has negative power",
                 "Noise Texture"):
        assert any(text in w for w in light_warnings), text


def test_instanced_light_rows_follow_the_instancer():
    """One light datablock instanced 300 times by a collection: 300 rows, each at instancer matrix
    × light matrix (a closed form of the transforms), all with the one datablock's power."""
    rig = bpy.data.collections.new("Rig")
    bpy.context.scene.collection.children.link(rig)
    light = bpy.data.lights.new("Spot", 'SPOT')
    light.energy, light.spot_size = 30.0, 1.0
    ob = bpy.data.objects.new("Spot", light)
    ob.location, ob.rotation_euler = (0.5, 0.0, 1.0), (0.4, 0.0, 0.0)
    rig.objects.link(ob)
    bpy.context.view_layer.layer_collection.children["Rig"].exclude = True
    instancers = []
    for k in range(300):
        e = U.link(bpy.data.objects.new(f"E{k}", None))
        e.instance_type, e.instance_collection = 'COLLECTION', rig
        e.location, e.rotation_euler = (k * 0.1, -k * 0.05, 0.0), (0.0, 0.0, k * 0.02)
        instancers.append(e)
    U.add_camera()
    bpy.context.view_layer.update()
    p = U.export_current().scene.point_lights
    assert len(p) == 300
    expected = np.array([U.matrix_np(e.matrix_world) @ U.matrix_np(ob.matrix_world) for e in instancers])
    order = np.lexsort((p.position[:, 1], p.position[:, 0]))
    want = np.lexsort((expected[:, 1, 3], expected[:, 0, 3]))
    assert np.allclose(p.position[order], expected[want, :3, 3], atol=1e-5)
    down = -expected[want, :3, 2] / np.linalg.norm(expected[want, :3, 2], axis=1, keepdims=True)
    assert np.allclose(p.direction[order], down, atol=1e-5)
    assert np.allclose(p.power, 30.0) and np.allclose(p.spot_size, 1.0)
