"""Depsgraph → core.Scene: geometry, instancing, normals, materials, lights, world, camera."""
import math

import numpy as np
import pytest

import addon_util as U

bpy = pytest.importorskip("bpy")


@pytest.fixture(autouse=True)
def _scene(empty_scene):
    yield empty_scene


def _export():
    return U.export_current()


# -- geometry ------------------------------------------------------------------------------------

def test_cube_vertices_follow_the_object_transform():
    ob = U.add_cube(size=2.0)
    ob.location = (1.0, 2.0, 3.0)
    ob.rotation_euler = (0.3, -0.2, 0.9)
    ob.scale = (2.0, 1.0, 0.5)
    U.add_camera()
    bpy.context.view_layer.update()
    s = _export().scene

    m = U.matrix_np(ob.matrix_world)
    local = np.array([v.co[:] for v in ob.data.vertices])
    expected = local @ m[:3, :3].T + m[:3, 3]
    assert s.triangles.shape == (12, 3)
    assert s.vertices.dtype == np.float32 and s.triangles.dtype == np.int32
    used = s.vertices[np.unique(s.triangles)]
    # every exported vertex is a transformed cube corner and every corner is there
    d = np.linalg.norm(used[:, None, :] - expected[None, :, :], axis=2)
    assert np.all(d.min(axis=1) < 1e-5) and np.all(d.min(axis=0) < 1e-5)
    assert s.corner_normals.shape == (12, 3, 3)
    assert np.allclose(np.linalg.norm(s.corner_normals, axis=2), 1.0, atol=1e-5)
    assert np.all(s.material_index == 0) and s.materials.names[0] == "default"
    assert np.allclose(s.materials.albedo[0], 0.8)


def test_collection_instances_and_array_modifier_triangle_counts():
    cube = U.add_cube("Src")
    arr = cube.modifiers.new("Array", 'ARRAY')
    arr.count = 3
    coll = bpy.data.collections.new("Inst")
    other = bpy.data.objects.new("Other", U.add_cube("Tmp").data)
    bpy.data.objects.remove(bpy.data.objects["Tmp"])
    coll.objects.link(other)
    bpy.context.scene.collection.children.link(coll)
    bpy.context.view_layer.layer_collection.children["Inst"].exclude = True
    for i in range(4):
        e = U.link(bpy.data.objects.new(f"E{i}", None))
        e.instance_type = 'COLLECTION'
        e.instance_collection = coll
        e.location = (0.0, 5.0 * (i + 1), 0.0)
    U.add_camera()
    result = _export()
    s = result.scene
    assert len(s.triangles) == 12 * 3 + 12 * 4
    assert result.counts["instances"] == 5
    assert result.counts["meshes"] == 2  # the arrayed cube and the instanced cube, each read once
    # the four instances sit at their empties
    centres = []
    tri_centres = s.vertices[s.triangles].mean(axis=1)
    for i in range(4):
        y = 5.0 * (i + 1)
        near = np.abs(tri_centres[:, 1] - y) < 1.01
        centres.append(int(near.sum()))
    assert centres == [12, 12, 12, 12]


def test_geometry_nodes_instances_are_exported():
    grid_ob = U.add_plane(1.0, "Points")
    cube = U.add_cube("Piece", size=0.2)
    cube.hide_render = True  # only its instances are rendered
    tree = bpy.data.node_groups.new("Scatter", 'GeometryNodeTree')
    tree.interface.new_socket("Geometry", in_out='INPUT', socket_type='NodeSocketGeometry')
    tree.interface.new_socket("Geometry", in_out='OUTPUT', socket_type='NodeSocketGeometry')
    n_in = tree.nodes.new('NodeGroupInput')
    n_out = tree.nodes.new('NodeGroupOutput')
    inst = tree.nodes.new('GeometryNodeInstanceOnPoints')
    info = tree.nodes.new('GeometryNodeObjectInfo')
    info.inputs['Object'].default_value = cube
    tree.links.new(n_in.outputs[0], inst.inputs['Points'])
    tree.links.new(info.outputs['Geometry'], inst.inputs['Instance'])
    tree.links.new(inst.outputs['Instances'], n_out.inputs[0])
    mod = grid_ob.modifiers.new("GN", 'NODES')
    mod.node_group = tree
    U.add_camera()
    result = _export()
    # 4 points of the plane → 4 cube instances; the hidden source cube itself is not exported
    assert len(result.scene.triangles) == 4 * 12
    assert result.counts["meshes"] == 1


def test_flat_and_smooth_shading_normals():
    bpy.ops.mesh.primitive_uv_sphere_add(segments=16, ring_count=8, radius=1.0)
    sphere = bpy.context.object
    U.add_camera()

    bpy.ops.object.shade_flat()
    s = _export().scene
    cn = s.corner_normals
    assert np.allclose(cn[:, 0], cn[:, 1], atol=1e-5) and np.allclose(cn[:, 0], cn[:, 2], atol=1e-5)
    p = s.vertices[s.triangles].astype(np.float64)
    geo = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    geo /= np.linalg.norm(geo, axis=1, keepdims=True)
    assert np.all(np.einsum('ij,ij->i', geo, cn[:, 0]) > 0.999)

    bpy.ops.object.shade_smooth()
    s = _export().scene
    radial = s.vertices[s.triangles] / np.linalg.norm(s.vertices[s.triangles], axis=2, keepdims=True)
    # smooth: each corner gets its vertex's averaged normal, close to the sphere's radial one
    assert np.all(np.einsum('tci,tci->tc', s.corner_normals, radial) > 0.99)
    same_vertex = s.vertices[s.triangles].reshape(-1, 3)
    flat_n = s.corner_normals.reshape(-1, 3)
    key = np.round(same_vertex, 5)
    _, inv = np.unique(key, axis=0, return_inverse=True)
    for k in range(inv.max() + 1):  # one normal per vertex, whichever triangle it is read from
        group = flat_n[inv.ravel() == k]
        assert np.allclose(group, group[0], atol=1e-5)
    assert not np.allclose(s.corner_normals[:, 0], s.corner_normals[:, 1], atol=1e-3)
    assert sphere.name in bpy.data.objects


def test_mirrored_instance_keeps_winding_consistent_with_normals():
    ob = U.add_cube()
    ob.scale = (-1.0, 1.0, 1.0)
    U.add_camera()
    s = _export().scene
    p = s.vertices[s.triangles].astype(np.float64)
    geo = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    geo /= np.linalg.norm(geo, axis=1, keepdims=True)
    outward = p.mean(axis=1)
    assert np.all(np.einsum('ij,ij->i', geo, s.corner_normals[:, 0]) > 0.999)
    assert np.all(np.einsum('ij,ij->i', geo, outward) > 0)


def test_text_objects_are_exported_through_to_mesh():
    bpy.ops.object.text_add()
    U.add_camera()
    s = _export().scene
    assert len(s.triangles) > 10


def test_hidden_objects_and_visibility_flags():
    a = U.add_cube("Seen")
    b = U.add_cube("Hidden", location=(5, 0, 0))
    c = U.add_cube("NoCamNoShadow", location=(-5, 0, 0))
    b.hide_render = True
    c.visible_camera = False
    c.visible_shadow = False
    U.add_camera()
    s = _export().scene
    assert len(s.triangles) == 24
    x = s.vertices[s.triangles].mean(axis=1)[:, 0]
    assert np.all(s.camera_visible[x > -2.5]) and not np.any(s.camera_visible[x < -2.5])
    assert np.all(s.casts_shadow[x > -2.5]) and not np.any(s.casts_shadow[x < -2.5])
    assert a.name == "Seen"


def test_degenerate_and_nan_triangles_are_removed_with_a_warning():
    verts = [(0, 0, 0), (1, 0, 0), (0, 1, 0),      # good
             (2, 0, 0), (3, 0, 0), (4, 0, 0),      # collinear: zero area
             (5, 5, 5), (5, 5, 5), (6, 5, 5),      # repeated vertex: zero area
             (7, 0, 0), (8, 0, 0), (7, 1, 0)]      # will get a NaN vertex
    ob = U.add_mesh("Bad", verts, [(0, 1, 2), (3, 4, 5), (6, 7, 8), (9, 10, 11)])
    ob.data.vertices[10].co = (float("nan"), 0.0, 0.0)
    U.add_camera()
    result = _export()
    s = result.scene
    assert len(s.triangles) == 1
    assert np.all(np.isfinite(s.vertices))
    assert any("3 degenerate or non-finite triangles" in w for w in result.warnings)


# -- materials -----------------------------------------------------------------------------------

def _principled(name, base=(0.2, 0.4, 0.6), emission=(1.0, 0.5, 0.25), strength=3.0):
    mat = bpy.data.materials.new(name)
    tree = U._node_tree(mat)
    bsdf = next(n for n in tree.nodes if n.bl_idname == 'ShaderNodeBsdfPrincipled')
    bsdf.inputs['Base Color'].default_value = (*base, 1.0)
    bsdf.inputs['Emission Color'].default_value = (*emission, 1.0)
    bsdf.inputs['Emission Strength'].default_value = strength
    return mat


def test_materials_diffuse_principled_emission_fallback_and_none():
    glossy = bpy.data.materials.new("Shiny")
    tree = U._node_tree(glossy)
    tree.nodes.clear()
    out = tree.nodes.new('ShaderNodeOutputMaterial')
    g = tree.nodes.new('ShaderNodeBsdfGlossy')
    tree.links.new(g.outputs[0], out.inputs['Surface'])
    mats = [U.diffuse_material("Red", (0.9, 0.1, 0.05)), _principled("Princ"),
            U.emission_material("Lamp", (1.0, 0.8, 0.6), 5.0), glossy, None]
    for i, m in enumerate(mats):
        U.add_plane(1.0, f"P{i}", m, location=(2.0 * i, 0, 0))
    U.add_camera()
    result = _export()
    s = result.scene
    by_name = {n: i for i, n in enumerate(s.materials.names)}
    x = s.vertices[s.triangles].mean(axis=1)[:, 0]
    plane = np.rint(x / 2.0).astype(int)

    def mat_of(i):
        idx = np.unique(s.material_index[plane == i])
        assert len(idx) == 1
        return int(idx[0])

    assert np.allclose(s.materials.albedo[by_name["Red"]], (0.9, 0.1, 0.05), atol=1e-6)
    assert np.allclose(s.materials.emission[by_name["Red"]], 0)
    assert np.allclose(s.materials.albedo[by_name["Princ"]], (0.2, 0.4, 0.6), atol=1e-6)
    assert np.allclose(s.materials.emission[by_name["Princ"]], (3.0, 1.5, 0.75), atol=1e-5)
    assert np.allclose(s.materials.albedo[by_name["Lamp"]], 0)
    assert np.allclose(s.materials.emission[by_name["Lamp"]], (5.0, 4.0, 3.0), atol=1e-5)
    assert np.allclose(s.materials.albedo[by_name["Shiny"]], 0.8)
    assert [mat_of(i) for i in range(5)] == [by_name[n] for n in ("Red", "Princ", "Lamp", "Shiny", "default")]
    assert sum("Shiny" in w for w in result.warnings) == 1


def test_multi_material_mesh_uses_per_face_slots():
    red = U.diffuse_material("Red", (1.0, 0.0, 0.0))
    blue = U.diffuse_material("Blue", (0.0, 0.0, 1.0))
    ob = U.add_mesh("Two", [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0), (2, 0, 0), (2, 1, 0)],
                    [(0, 1, 2, 3), (1, 4, 5, 2)])
    ob.data.materials.append(red)
    ob.data.materials.append(blue)
    ob.data.polygons[1].material_index = 1
    U.add_camera()
    s = _export().scene
    names = np.array(s.materials.names)[s.material_index]
    x = s.vertices[s.triangles].mean(axis=1)[:, 0]
    assert set(names[x < 1]) == {"Red"} and set(names[x > 1]) == {"Blue"}


def test_cornell_box_obj_gives_a_principled_mesh_light():
    import importlib.util
    spec = importlib.util.spec_from_file_location("cornell_box", U.ROOT / "examples/scenes/cornell_box.py")
    if not spec or not (U.ROOT / "examples/scenes/cornell_box.py").exists():
        pytest.skip("examples/scenes/cornell_box.py missing")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    if not mod.DATA.exists():
        pytest.skip(f"Cornell box data not found at {mod.DATA}")
    bpy.context.scene.render.engine = 'BLENDER_EEVEE'
    mod.build(bpy.context.scene)
    s = _export().scene
    names = s.materials.names
    assert "light" in names and "leftWall" in names
    assert np.allclose(s.materials.emission[names.index("light")], (17, 12, 4), atol=1e-4)
    assert np.allclose(s.materials.albedo[names.index("leftWall")], (0.63, 0.065, 0.05), atol=1e-6)
    assert len(s.triangles) == 36
    assert bpy.context.scene.render.engine == 'ROWCOL'
    # the camera looks at the box centre from (0, -3.9, 1) in Blender coordinates
    m = s.camera.matrix
    assert np.allclose(m[:3, 3], (0, -3.9, 1), atol=1e-5)
    assert np.allclose(-m[:3, 2], (0, 1, 0), atol=1e-5)
    assert np.allclose(s.camera.viewplane[3], math.tan(math.radians(39) / 2), rtol=1e-3)


# -- lights --------------------------------------------------------------------------------------

def test_point_and_spot_light_fields():
    U.add_light('POINT', (1, 2, 3), 100.0, name="Pt", color=(1.0, 0.5, 0.25), shadow_soft_size=0.2)
    spot = U.add_light('SPOT', (0, 0, 4), 50.0, name="Sp", target=(0, 0, 0),
                       spot_size=math.radians(60), spot_blend=0.3, shadow_soft_size=0.0)
    U.add_camera()
    bpy.context.view_layer.update()
    s = _export().scene
    p = s.point_lights
    assert len(p) == 2
    i_pt = int(np.argmin(np.abs(p.position[:, 0] - 1)))
    i_sp = 1 - i_pt
    assert np.allclose(p.position[i_pt], (1, 2, 3))
    assert np.allclose(p.power[i_pt], (100, 50, 25))
    assert np.isclose(p.radius[i_pt], 0.2)
    assert p.spot_size[i_pt] >= math.pi
    assert np.allclose(p.power[i_sp], 50)
    assert np.isclose(p.spot_size[i_sp], math.radians(60)) and np.isclose(p.spot_blend[i_sp], 0.3)
    assert np.allclose(p.direction[i_sp], (0, 0, -1), atol=1e-5)
    assert np.allclose(-U.matrix_np(spot.matrix_world)[:3, 2], p.direction[i_sp], atol=1e-5)
    if hasattr(p, "soft_falloff"):  # Blender's use_soft_falloff, on by default
        assert bool(p.soft_falloff[i_pt]) == bpy.data.lights["Pt"].use_soft_falloff
        bpy.data.lights["Sp"].use_soft_falloff = False
        p = _export().scene.point_lights
        assert not p.soft_falloff[np.argmin(np.abs(p.position[:, 2] - 4))]


def test_sun_light_fields():
    sun = U.add_light('SUN', (0, 0, 10), 3.0, color=(1.0, 0.9, 0.8), angle=math.radians(2))
    sun.rotation_euler = (math.radians(30), 0, 0)
    U.add_camera()
    bpy.context.view_layer.update()
    s = _export().scene
    assert len(s.sun_lights) == 1 and len(s.point_lights) == 0
    assert np.allclose(s.sun_lights.strength[0], (3.0, 2.7, 2.4), atol=1e-6)
    assert np.isclose(s.sun_lights.angle[0], math.radians(2))
    expected = -U.matrix_np(sun.matrix_world)[:3, 2]
    assert np.allclose(s.sun_lights.direction[0], expected, atol=1e-6)
    assert np.isclose(np.linalg.norm(s.sun_lights.direction[0]), 1, atol=1e-6)


@pytest.mark.parametrize("shape, size_y, code", [('SQUARE', 9.0, 0), ('RECTANGLE', 0.5, 1),
                                                ('DISK', 9.0, 2), ('ELLIPSE', 0.5, 3)])
def test_area_light_fields(shape, size_y, code):
    ob = U.add_light('AREA', (0, 0, 2), 40.0, shape=shape, size=1.5, size_y=size_y)
    ob.scale = (2.0, 1.0, 1.0)
    U.add_camera()
    bpy.context.view_layer.update()
    s = _export().scene
    a = s.area_lights
    assert len(a) == 1
    assert a.shape[0] == code
    expected_y = size_y if shape in ('RECTANGLE', 'ELLIPSE') else 1.5
    assert np.allclose(a.size[0], (1.5, expected_y))
    assert np.allclose(a.power[0], 40.0)
    assert np.allclose(a.matrix[0], U.matrix_np(ob.matrix_world), atol=1e-6)


def test_light_exposure_temperature_and_unnormalized_area():
    a = U.add_light('POINT', (0, 0, 1), 10.0, name="Exposed", exposure=2.0)
    b = U.add_light('AREA', (3, 0, 1), 10.0, name="Unnorm", size=2.0, normalize=False)
    c = U.add_light('POINT', (6, 0, 1), 10.0, name="Warm", use_temperature=True, temperature=3000)
    U.add_camera()
    s = _export().scene
    x = s.point_lights.position[:, 0]
    assert np.allclose(s.point_lights.power[np.argmin(np.abs(x))], 40.0)
    warm = s.point_lights.power[np.argmin(np.abs(x - 6))]
    assert np.allclose(warm, 10.0 * np.array(c.data.temperature_color[:3]), rtol=1e-5)
    assert warm[0] > warm[2]
    assert np.allclose(s.area_lights.power[0], 10.0 * 4.0)  # 2 m × 2 m without normalisation
    assert a.name and b.name


def test_unsupported_light_options_warn():
    U.add_light('POINT', (0, 0, 1), 10.0, name="NoShadow", use_shadow=False)
    U.add_light('AREA', (0, 0, 2), 10.0, name="Narrow", spread=0.5)
    U.add_camera()
    result = _export()
    assert any("NoShadow" in w and "Cast Shadow" in w for w in result.warnings)
    assert any("Narrow" in w and "spread" in w for w in result.warnings)
    assert len(result.scene.point_lights) == 1 and len(result.scene.area_lights) == 1


def test_zero_power_and_hidden_lights_are_not_exported():
    U.add_light('POINT', (0, 0, 1), 0.0, name="Off")
    U.add_light('SUN', (0, 0, 1), 1.0, name="Black", color=(0.0, 0.0, 0.0))
    hidden = U.add_light('POINT', (0, 0, 1), 100.0, name="Hidden")
    hidden.hide_render = True
    U.add_light('AREA', (0, 0, 1), 100.0, name="On")
    U.add_camera()
    s = _export().scene
    assert (len(s.point_lights), len(s.sun_lights), len(s.area_lights)) == (0, 0, 1)


# -- world ---------------------------------------------------------------------------------------

def test_world_color_from_background_node():
    U.set_world((0.1, 0.2, 0.3), 2.0)
    U.add_camera()
    assert np.allclose(_export().scene.world_color, (0.2, 0.4, 0.6), atol=1e-6)


def test_no_world_is_black():
    bpy.context.scene.world = None
    U.add_camera()
    assert np.allclose(_export().scene.world_color, 0)


def test_world_with_unconnected_output_is_black():
    world = U.set_world((1, 1, 1), 1.0)
    tree = world.node_tree
    for link in list(tree.links):
        tree.links.remove(link)
    U.add_camera()
    assert np.allclose(_export().scene.world_color, 0)


# -- camera, resolution, border ------------------------------------------------------------------

def _projection(cam_ob, scene):
    dg = bpy.context.evaluated_depsgraph_get()
    w, h = U.load_package().addon.export.render_size(scene.render)
    m = cam_ob.calc_matrix_camera(dg, x=w, y=h, scale_x=scene.render.pixel_aspect_x,
                                  scale_y=scene.render.pixel_aspect_y)
    return U.matrix_np(m)


@pytest.mark.parametrize("fit", ['AUTO', 'HORIZONTAL', 'VERTICAL'])
@pytest.mark.parametrize("res", [(64, 32), (30, 50)])
@pytest.mark.parametrize("shift", [(0.0, 0.0), (0.1, -0.25)])
@pytest.mark.parametrize("aspect", [(1.0, 1.0), (2.0, 1.0)])
def test_perspective_viewplane_matches_calc_matrix_camera(fit, res, shift, aspect):
    scene = bpy.context.scene
    scene.render.resolution_x, scene.render.resolution_y = res
    scene.render.pixel_aspect_x, scene.render.pixel_aspect_y = aspect
    cam = U.add_camera((1, -3, 2), (0, 0, 0), lens=35.0, sensor_width=36.0, sensor_height=20.0,
                       sensor_fit=fit, shift_x=shift[0], shift_y=shift[1])
    s = _export().scene
    xmin, xmax, ymin, ymax = s.camera.viewplane.astype(np.float64)
    p = _projection(cam, scene)
    assert not s.camera.ortho
    assert np.isclose(p[0, 0], 2 / (xmax - xmin), rtol=1e-5)
    assert np.isclose(p[0, 2], (xmax + xmin) / (xmax - xmin), atol=1e-5)
    assert np.isclose(p[1, 1], 2 / (ymax - ymin), rtol=1e-5)
    assert np.isclose(p[1, 2], (ymax + ymin) / (ymax - ymin), atol=1e-5)


@pytest.mark.parametrize("fit", ['AUTO', 'VERTICAL'])
def test_orthographic_viewplane_matches_calc_matrix_camera(fit):
    scene = bpy.context.scene
    scene.render.resolution_x, scene.render.resolution_y = 40, 60
    cam = U.add_camera((0, 0, 5), (0, 0, 0), type='ORTHO', ortho_scale=3.0, sensor_fit=fit,
                       shift_x=0.2)
    s = _export().scene
    xmin, xmax, ymin, ymax = s.camera.viewplane.astype(np.float64)
    p = _projection(cam, scene)
    assert s.camera.ortho
    assert np.isclose(p[0, 0], 2 / (xmax - xmin), rtol=1e-5)
    assert np.isclose(p[0, 3], -(xmax + xmin) / (xmax - xmin), atol=1e-5)
    assert np.isclose(p[1, 1], 2 / (ymax - ymin), rtol=1e-5)
    assert np.isclose(p[1, 3], -(ymax + ymin) / (ymax - ymin), atol=1e-5)
    assert np.isclose(max(xmax - xmin, ymax - ymin), 3.0, rtol=1e-5) or fit == 'VERTICAL'


def test_camera_matrix_ignores_object_scale():
    cam = U.add_camera((1, 2, 3), (0, 0, 0))
    cam.scale = (2.0, 2.0, 2.0)
    s = _export().scene
    m = s.camera.matrix.astype(np.float64)
    assert np.allclose(m[:3, :3].T @ m[:3, :3], np.eye(3), atol=1e-5)
    assert np.allclose(m[:3, 3], (1, 2, 3))


def test_resolution_percentage_and_border():
    scene = bpy.context.scene
    scene.render.resolution_x, scene.render.resolution_y = 200, 101
    scene.render.resolution_percentage = 50
    scene.render.use_border = True
    scene.render.border_min_x, scene.render.border_max_x = 0.25, 0.75
    scene.render.border_min_y, scene.render.border_max_y = 0.1, 0.6
    scene.render.film_transparent = True
    U.add_camera()
    s = _export().scene
    assert s.resolution == (100, 50)
    assert np.allclose(s.border, (0.25, 0.1, 0.75, 0.6))
    assert s.film_transparent is True
    scene.render.use_border = False
    assert _export().scene.border is None


def test_no_camera_is_a_scene_error():
    from rowcol.core.errors import SceneError
    U.add_cube()
    with pytest.raises(SceneError, match="[Cc]amera"):
        _export()


def test_panoramic_camera_is_a_scene_error():
    from rowcol.core.errors import SceneError
    U.add_camera(type='PANO')
    with pytest.raises(SceneError, match="panoramic"):
        _export()
