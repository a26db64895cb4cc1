"""Hair as thin tubes of triangles (addon/export/hair.py): Curves objects and particle hair export
the expected triangle counts and bounds (the radius as Cycles reads it, world space, instances),
their materials and warnings, the triangle budget, empty systems; and one tiny comparison with
Cycles' own hair: a patch of strands over a plane under a sun, their coverage and shadows."""
import math

import numpy as np
import pytest

import addon_util as U

bpy = pytest.importorskip("bpy")


@pytest.fixture(autouse=True)
def _scene(empty_scene):
    yield empty_scene


def _hair():
    from rowcol.addon.export import hair
    return hair


def _tubes():
    from rowcol.addon.export import tubes
    return tubes


def add_curves(name, strands, radius=None, location=(0.0, 0.0, 0.0), material=None):
    """A Curves object of ``strands`` (a list of (k, 3) point arrays, local space) with a per-point
    'radius' attribute (a list of (k,) arrays) unless radius is None."""
    cv = bpy.data.hair_curves.new(name)
    cv.add_curves([len(s) for s in strands])
    cv.position_data.foreach_set('vector', np.concatenate(strands).astype(np.float32).ravel())
    if radius is not None:
        attr = cv.attributes.new('radius', 'FLOAT', 'POINT')
        attr.data.foreach_set('value', np.concatenate(radius).astype(np.float32))
    if material is not None:
        cv.materials.append(material)
    ob = U.link(bpy.data.objects.new(name, cv))
    ob.location = location
    return ob


def add_particle_hair(ob, count=100, length=0.4, **settings):
    """A hair particle system of ``count`` strands of ``length`` [m] on mesh object ``ob``."""
    mod = ob.modifiers.new("Hair", 'PARTICLE_SYSTEM')
    part = mod.particle_system.settings
    part.type = 'HAIR'
    part.count = count
    part.hair_length = length
    for k, v in settings.items():
        setattr(part, k, v)
    return mod.particle_system


def vertical_strands(n_points=(3, 4, 2), height=1.0, spacing=0.5):
    """Straight strands along +z, one per entry of n_points, along x."""
    return [np.stack([np.full(k, i * spacing), np.zeros(k), np.linspace(0.0, height, k)], axis=1)
            for i, k in enumerate(n_points)]


def ring_distances(vertices, points):
    """(distance from each vertex to its nearest strand point, index of that point)."""
    d = np.linalg.norm(vertices[:, None, :] - points[None, :, :], axis=2)
    i = np.argmin(d, axis=1)
    return d[np.arange(len(vertices)), i], i


def world(ob, local):
    m = U.matrix_np(ob.matrix_world)
    return local @ m[:3, :3].T + m[:3, 3]


def hair_triangles(segments, strands, sides=6, collapsed_tips=0):
    """Tube triangles: 2·sides per segment, sides − 2 per cap at both ends, minus what a closed
    tip removes (its cap and one triangle per side of its last segment)."""
    return 2 * sides * segments + 2 * (sides - 2) * strands - collapsed_tips * (sides + sides - 2)


# -- Curves objects -------------------------------------------------------------------------------

def test_curves_object_exports_tubes_in_world_space_with_their_radius():
    tubes = _tubes()
    strands = vertical_strands((3, 4, 2))
    radius = [np.linspace(0.02, 0.01, len(s)) for s in strands]
    ob = add_curves("Hair", strands, radius, location=(1.0, 2.0, 3.0))
    ob.rotation_euler = (0.0, 0.0, math.radians(30))
    ob.scale = (2.0, 2.0, 2.0)
    U.add_camera()
    bpy.context.view_layer.update()
    ex = U.export_current()
    s = ex.scene
    assert not any("curves" in w for w in ex.warnings), ex.warnings  # no longer skipped
    assert len(s.triangles) == hair_triangles(segments=2 + 3 + 1, strands=3)
    assert ex.counts["hair_strands"] == 3 and ex.counts["hair_sides"] == 6
    pts = world(ob, np.concatenate(strands))
    r = np.concatenate(radius)
    dist, nearest = ring_distances(s.vertices.astype(np.float64), pts)
    # every ring vertex at the (scaled) ring radius of its own point, in world space
    np.testing.assert_allclose(dist, 2.0 * tubes.ring_radius(r[nearest], 6), rtol=1e-4, atol=1e-6)
    assert np.all(np.bincount(nearest, minlength=len(pts)) == 6)
    # the radius is respected on average: the polygon's mean width is the circle's
    assert tubes.ring_radius(1.0, 6) * 6 * 2 * math.sin(math.pi / 6) / math.pi == pytest.approx(2.0)
    # normals: unit, radial, and the winding agrees with them
    p = s.vertices[s.triangles].astype(np.float64)
    g = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    assert np.all(np.einsum('ij,ij->i', g, s.corner_normals.mean(axis=1)) > 0)
    np.testing.assert_allclose(np.linalg.norm(s.corner_normals, axis=2), 1.0, atol=1e-5)
    assert np.all(s.camera_visible) and np.all(s.casts_shadow)


def test_curves_without_a_radius_attribute_use_cycles_default():
    hair = _hair()
    strands = vertical_strands((5,))
    add_curves("Hair", strands)
    U.add_camera()
    s = U.export_current().scene
    dist, _ = ring_distances(s.vertices.astype(np.float64), strands[0])
    np.testing.assert_allclose(dist, _tubes().ring_radius(hair.CURVES_RADIUS, 6), rtol=1e-4)


def test_curves_instances_share_one_read_and_follow_their_transforms():
    strands = vertical_strands((4, 4))
    ob = add_curves("Hair", strands, [np.full(4, 0.01)] * 2)
    coll = bpy.data.collections.new("HairColl")
    bpy.context.scene.collection.objects.unlink(ob)
    coll.objects.link(ob)
    bpy.context.scene.collection.children.link(coll)
    for i in range(2):
        e = U.link(bpy.data.objects.new(f"E{i}", None))
        e.instance_type = 'COLLECTION'
        e.instance_collection = coll
        e.location = (0.0, 5.0 * (i + 1), 0.0)
        e.rotation_euler = (math.radians(90) * i, 0.0, 0.0)
    U.add_camera()
    ex = U.export_current()
    s = ex.scene
    per_copy = hair_triangles(segments=6, strands=2)
    assert len(s.triangles) == 3 * per_copy  # the object itself and two instances
    assert ex.counts["hair_strands"] == 2  # one datablock, read and tessellated once
    c = s.vertices[s.triangles].mean(axis=1)
    assert np.count_nonzero(np.abs(c[:, 1] - 5.0) < 0.05) == per_copy  # upright at y = 5
    lying = (c[:, 1] > 8.99) & (c[:, 1] < 10.01) & (np.abs(c[:, 2]) < 0.05)  # turned 90° about x: z → −y
    assert np.count_nonzero(lying) == per_copy


def test_curves_material_slot_and_hair_shader_fallbacks():
    mat = U.diffuse_material("HairDiffuse", (0.6, 0.3, 0.1))
    add_curves("A", vertical_strands((3,)), material=mat)
    hair_mat = bpy.data.materials.new("HairPrincipled")
    tree = U._node_tree(hair_mat)
    tree.nodes.clear()
    out = tree.nodes.new('ShaderNodeOutputMaterial')
    node = tree.nodes.new('ShaderNodeBsdfHairPrincipled')
    node.parametrization = 'COLOR'
    node.inputs['Color'].default_value = (0.2, 0.4, 0.7, 1.0)
    tree.links.new(node.outputs[0], out.inputs['Surface'])
    add_curves("B", vertical_strands((3,)), material=hair_mat, location=(3.0, 0.0, 0.0))
    melanin = hair_mat.copy()
    melanin.name = "HairMelanin"
    m_node = next(n for n in melanin.node_tree.nodes if n.bl_idname == 'ShaderNodeBsdfHairPrincipled')
    m_node.parametrization = 'MELANIN'
    add_curves("C", vertical_strands((3,)), material=melanin, location=(6.0, 0.0, 0.0))
    U.add_plane(1.0, "Plane", hair_mat, location=(0.0, 5.0, 0.0))  # the same material on a mesh
    U.add_camera()
    ex = U.export_current()
    s, mats = ex.scene, ex.scene.materials
    x, y = s.vertices[s.triangles].mean(axis=1)[:, :2].T
    idx = {name: np.unique(s.material_index[sel & (y < 2)]) for name, sel in
           (("A", x < 1.5), ("B", (x > 1.5) & (x < 4.5)), ("C", x > 4.5))}
    assert all(len(v) == 1 for v in idx.values())
    a, bb, c = (int(idx[k][0]) for k in "ABC")
    np.testing.assert_allclose(mats.albedo[a], (0.6, 0.3, 0.1), atol=1e-6)  # a Diffuse BSDF as is
    np.testing.assert_allclose(mats.albedo[bb], (0.2, 0.4, 0.7), atol=1e-6)  # the hair shader's colour
    assert mats.roughness[bb] == pytest.approx(0.5) and mats.metallic[bb] == 0 and mats.specular_f0[bb] == 0
    # melanin 0.8, redness 1: Cycles' pheomelanin absorption turned back into a colour (reddish brown)
    col = mats.albedo[c]
    assert col[0] > col[1] > col[2] and 0.0 < col[2] < col[0] < 1.0
    for name in ("HairPrincipled", "HairMelanin"):
        assert any(f"Material '{name}'" in w and "Principled Hair BSDF" in w and "diffuse" in w
                   for w in ex.warnings), ex.warnings
    assert not any("HairDiffuse" in w for w in ex.warnings)
    # on a mesh the same material keeps its own reading (and the mesh path's warning)
    plane = np.unique(s.material_index[s.vertices[s.triangles].mean(axis=1)[:, 1] > 4])
    assert len(plane) == 1 and int(plane[0]) != bb


def test_empty_curves_and_no_curves_are_fine():
    cv = bpy.data.hair_curves.new("Empty")
    U.link(bpy.data.objects.new("Empty", cv))
    U.add_camera()
    ex = U.export_current()
    assert len(ex.scene.triangles) == 0 and ex.counts["hair_strands"] == 0
    assert not any("hair" in w.lower() for w in ex.warnings), ex.warnings


# -- particle hair --------------------------------------------------------------------------------

def _co_hair_points(ob, steps):
    """World-space hair points of the evaluated ``ob``'s first particle system (the test's truth)."""
    dg = bpy.context.evaluated_depsgraph_get()
    ev = ob.evaluated_get(dg)
    psys = ev.particle_systems[0]
    n = len(psys.particles)
    pts = np.array([psys.co_hair(ev, particle_no=i, step=k)[:] for i in range(n) for k in range(steps)])
    return pts.reshape(n, steps, 3)


def test_particle_hair_counts_radius_and_world_space():
    tubes = _tubes()
    plane = U.add_plane(2.0, location=(0.5, -0.5, 1.0))
    plane.scale = (1.5, 1.5, 1.5)
    psys = add_particle_hair(plane, count=60, length=0.4, display_step=3, root_radius=1.0, tip_radius=0.0,
                             radius_scale=0.01, use_close_tip=True)
    U.add_camera()
    ex = U.export_current()
    s = ex.scene
    steps = (1 << 3) + 1
    pts = _co_hair_points(plane, steps)
    assert np.allclose(pts[:, 0, 2], 1.0, atol=1e-5) and np.allclose(pts[:, -1, 2], 1.4, atol=1e-4)
    # 60 strands of 8 segments, closed tips (no tip cap, one triangle per side in the last
    # segment), a root cap; plus the plane's 2 triangles
    assert ex.counts["hair_strands"] == 60
    assert len(s.triangles) == 2 + hair_triangles(segments=60 * 8, strands=60, collapsed_tips=60)
    p = s.vertices[s.triangles].astype(np.float64)
    small = np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1) < 0.01  # not the plane
    hair_v = s.vertices[np.unique(s.triangles[small])].astype(np.float64)
    dist, nearest = ring_distances(hair_v, pts.reshape(-1, 3))
    arc = np.concatenate([np.zeros((60, 1)), np.cumsum(np.linalg.norm(np.diff(pts, axis=1), axis=2), axis=1)], 1)
    t = (arc / arc[:, -1:]).reshape(-1)[nearest]  # Cycles' time: the arc-length fraction
    expected = 1.5 * tubes.ring_radius(0.01 * 0.5 * (1.0 - t), 6)  # radius scale · ½ · root→tip, × object scale
    np.testing.assert_allclose(dist, expected, rtol=2e-3, atol=2e-6)
    assert psys.settings.material == 1


def test_particle_hair_uses_its_material_slot_and_shows_without_its_emitter():
    plane = U.add_plane(2.0, material=U.diffuse_material("Skin", (0.9, 0.7, 0.6)))
    plane.data.materials.append(U.diffuse_material("Fur", (0.1, 0.05, 0.02)))
    add_particle_hair(plane, count=20, material=2)
    plane.show_instancer_for_viewport = False
    plane.show_instancer_for_render = False
    U.add_camera()
    ex = U.export_current()
    s = ex.scene
    assert ex.counts["hair_strands"] == 20
    assert np.all(s.vertices[:, 2] > -1e-3)  # hair only: the emitter is not shown
    assert len(s.triangles) == hair_triangles(segments=20 * 4, strands=20, collapsed_tips=20)
    assert set(np.unique(s.material_index)) == {s.materials.names.index("Fur")}


def test_particle_hair_instances_follow_their_transforms():
    plane = U.add_plane(1.0, "Emitter")
    add_particle_hair(plane, count=10, length=0.5)
    coll = bpy.data.collections.new("Furry")
    bpy.context.scene.collection.objects.unlink(plane)
    coll.objects.link(plane)
    bpy.context.scene.collection.children.link(coll)
    bpy.context.view_layer.layer_collection.children["Furry"].exclude = True
    e = U.link(bpy.data.objects.new("E", None))
    e.instance_type = 'COLLECTION'
    e.instance_collection = coll
    e.location = (10.0, 0.0, 0.0)
    e.rotation_euler = (math.radians(180), 0.0, 0.0)  # upside down: hair hangs below z = 0
    U.add_camera()
    ex = U.export_current()
    s = ex.scene
    assert ex.counts["hair_strands"] == 10
    v = s.vertices
    assert np.all(np.abs(v[:, 0] - 10.0) < 0.51) and v[:, 2].min() == pytest.approx(-0.5, abs=1e-3)
    assert v[:, 2].max() < 1e-3


def test_particle_children_are_rendered_as_cycles_does():
    plane = U.add_plane(2.0)
    psys = add_particle_hair(plane, count=10, child_type='INTERPOLATED', child_percent=5)
    U.add_camera()
    ex = U.export_current()
    dg = bpy.context.evaluated_depsgraph_get()
    children = len(plane.evaluated_get(dg).particle_systems[0].child_particles)
    assert children == 50
    assert ex.counts["hair_strands"] == children  # the children only, as Cycles renders them
    assert psys.settings.display_percentage == 100


def test_f12_reads_the_render_steps_and_render_children(keep_last_render, tmp_path):
    scene = bpy.context.scene
    plane = U.add_plane(2.0)
    add_particle_hair(plane, count=20, display_step=2, render_step=3, child_type='INTERPOLATED', child_percent=2,
                      rendered_child_count=5)
    U.add_light('SUN', (0.0, 0.0, 3.0), 3.0)
    U.add_camera((0.0, -3.0, 2.0), (0.0, 0.0, 0.2))
    scene.rowcol.solver = 'BRUTE_FORCE'
    image = U.rgba(U.render_still(scene, tmp_path / "f12.exr"))
    s = keep_last_render["scene"]
    # the render depsgraph: 20 × 5 children of 2^3 segments (the viewport would give 20 × 2 of 2^2)
    assert len(s.triangles) == 2 + hair_triangles(100 * 8, 100, collapsed_tips=100)
    assert np.all(np.isfinite(image)) and image[..., :3].max() > 0


def test_empty_particle_system_and_disabled_hair():
    plane = U.add_plane(2.0)
    add_particle_hair(plane, count=0)
    U.add_camera()
    ex = U.export_current()
    assert len(ex.scene.triangles) == 2 and ex.counts["hair_strands"] == 0
    assert not any("hair" in w.lower() or "particle" in w.lower() for w in ex.warnings), ex.warnings
    # a system of another kind, or the view layer's hair off, exports no hair
    other = U.add_plane(2.0, "Other", location=(5.0, 0.0, 0.0))
    add_particle_hair(other, count=10, render_type='NONE')
    add_curves("Curves", vertical_strands((3,)))
    bpy.context.view_layer.use_strand = False
    ex = U.export_current()
    assert len(ex.scene.triangles) == 4 and ex.counts["hair_strands"] == 0


def test_ten_thousand_strands_export_time(capsys):
    plane = U.add_plane(2.0)
    add_particle_hair(plane, count=10_000, length=0.3)
    U.add_camera()
    U.export_current()  # evaluate the particle system once
    ex = U.export_current()
    steps = (1 << bpy.data.particles[0].display_step) + 1
    assert ex.counts["hair_strands"] == 10_000
    assert ex.counts["hair_triangles"] == hair_triangles(10_000 * (steps - 1), 10_000, collapsed_tips=10_000)
    with capsys.disabled():
        print(f"\n10k strands × {steps} points: hair {ex.counts['hair_seconds']:.2f} s, export "
              f"{ex.counts['seconds']:.2f} s, {ex.counts['hair_triangles']} triangles")
    assert ex.counts["hair_seconds"] < 10.0  # about 0.3 s measured on an idle core


# -- the budget -----------------------------------------------------------------------------------

def test_budget_drops_sides_then_strands_and_widens_them(monkeypatch):
    hair = _hair()
    n = 40
    strands = [np.array([[0.1 * i, 0.0, 0.0], [0.1 * i, 0.0, 0.5], [0.1 * i, 0.0, 1.0]]) for i in range(n)]
    add_curves("Hair", strands, [np.full(3, 0.01)] * n)
    U.add_camera()
    full = hair_triangles(2 * n, n)
    monkeypatch.setattr(hair, "TRIANGLE_BUDGET", full)
    ex = U.export_current()
    assert ex.counts["hair_sides"] == 6 and ex.counts["hair_stride"] == 1
    assert not any("budget" in w for w in ex.warnings)
    monkeypatch.setattr(hair, "TRIANGLE_BUDGET", hair_triangles(2 * n, n, sides=4))
    ex = U.export_current()
    assert ex.counts["hair_sides"] == 4 and len(ex.scene.triangles) == hair_triangles(2 * n, n, sides=4)
    assert any("budget" in w and "4 sides" in w for w in ex.warnings), ex.warnings
    monkeypatch.setattr(hair, "TRIANGLE_BUDGET", math.ceil(n / 3) * hair_triangles(2, 1, sides=3))  # a third
    ex = U.export_current()
    s = ex.scene
    assert ex.counts["hair_sides"] == 3 and ex.counts["hair_stride"] == 3
    assert ex.counts["hair_strands"] == math.ceil(n / 3) and len(s.triangles) <= _tubes().TRIANGLE_BUDGET
    assert any("one strand in 3" in w and "3× as wide" in w for w in ex.warnings), ex.warnings
    pts = np.concatenate(strands[::3])
    dist, _ = ring_distances(s.vertices.astype(np.float64), pts)
    np.testing.assert_allclose(dist, 3 * _tubes().ring_radius(0.01, 3), rtol=1e-4)


def test_tube_frames_do_not_twist_and_strands_are_cleaned():
    tubes = _tubes()
    k = 400
    a = np.linspace(0, 12 * np.pi, k)
    helix = np.stack([np.cos(a), np.sin(a), 0.05 * a], axis=1)
    tangent, normal = tubes.strand_frames(tubes.Strands(helix, np.full(k, 0.01), np.array([k])))
    assert np.abs(np.einsum('ij,ij->i', tangent, normal)).max() < 1e-9
    assert np.einsum('ij,ij->i', normal[1:], normal[:-1]).min() > 0.99  # consecutive rings barely turn
    pts = np.array([[0, 0, 0], [0, 0, 0], [0, 0, 1], [np.nan, 0, 0], [1, 1, 1], [5, 5, 5]], float)
    clean, bad = tubes.clean_strands(tubes.Strands(pts, np.full(6, 0.1), np.array([3, 2, 1])))
    assert bad == 1 and list(clean.counts) == [2]  # a repeated point, a NaN strand, a single point


# -- against Cycles -------------------------------------------------------------------------------

RES = (48, 48)
CYCLES_SAMPLES = 256
RADIUS = 0.008  # m
HEIGHT = 0.5  # m
TUBE_MODEL = 0.05  # of the hair's own effect on the image, per pixel (rel L2)
TUBE_MEAN_MODEL = 0.03  # of the hair's own effect on the mean brightness


def hair_patch_scene():
    """A 10 × 10 patch of straight vertical strands (radius 8 mm, 0.5 m tall, 10 cm apart) over a
    grey plane, lit by a sun 45° off the zenith and seen from 35° above the horizon."""
    scene = U.reset_scene(*RES)
    U.add_plane(4.0, material=U.diffuse_material("Floor", (0.5, 0.5, 0.5)))
    g = (np.arange(10) - 4.5) * 0.1
    strands = [np.array([[x, y, 0.0], [x, y, HEIGHT / 2], [x, y, HEIGHT]]) for x in g for y in g]
    add_curves("Hair", strands, [np.full(3, RADIUS)] * len(strands),
               material=U.diffuse_material("Strands", (0.8, 0.25, 0.05)))
    U.add_camera((0.0, -2.0, 1.6), (0.0, 0.0, 0.15))
    sun = U.add_light('SUN', (0.0, 0.0, 3.0), 3.0)
    sun.rotation_euler = (0.0, math.radians(45), math.radians(20))
    sun.data.angle = 0.0
    U.set_world((0.0, 0.0, 0.0))
    scene.cycles_curves.shape = 'THICK'  # round 3D curves
    return scene


def rowcol_image(scene, seed):
    from rowcol.core.render import render
    from rowcol.core.settings import RenderSettings
    scene.render.engine = 'ROWCOL'
    ex = U.export_current(scene)
    out = render(ex.scene, RenderSettings(solver="BRUTE_FORCE", pixel_samples=64, seed=seed, threads=2))
    return out.combined[..., :3].astype(np.float64)


def test_hair_patch_coverage_and_shadow_match_cycles(tmp_path):
    """RowCol's tubes against Cycles' round curves.

    Two Cycles renders (seeds 1, 2) give Cycles' noise σ_C, two RowCol renders (seeds 0, 1) its
    own σ_R (64 gather points a pixel resolve the strands' sub-pixel coverage), as in
    test_cycles_units. What the tube approximation may add is stated against the hair's own
    effect on the image, H = (the image with hair) − (RowCol's image without it):

    - a hexagon of the mean width of the circle is up to 9 % narrower or 5 % wider than it seen
      from one side; each strand's ring is turned by its own angle, so this averages over strands
      (4 % RMS per strand, 0.4 % over the patch's 100);
    - Cycles' round curves end in a half sphere, the tubes in a flat cap: r / length ≈ 1.6 % of a
      strand's silhouette and shadow;
    - the corner normals interpolate a cylinder's over six facets (≈ 1 % of the shading).

    So ‖R − C‖ ≤ 3·√(σ_C² + σ_R²)·‖C‖ + 5 %·‖H‖ per pixel, and the means within 3 σ_mean +
    3 %·|mean H|. Radii off by a factor 2 change the image by ‖H‖ and fail by a wide margin."""
    scene = hair_patch_scene()
    c1, c2 = U.cycles_pair(scene, tmp_path, "c", CYCLES_SAMPLES)
    c = 0.5 * (c1 + c2)
    r1, r2 = rowcol_image(scene, 0), rowcol_image(scene, 1)
    r = 0.5 * (r1 + r2)
    bpy.data.objects["Hair"].hide_render = True
    bare = rowcol_image(scene, 0)
    h = r - bare
    assert np.linalg.norm(h) > 0.2 * np.linalg.norm(c), "the hair barely shows: the test scene is wrong"
    norm_c = np.linalg.norm(c)
    sigma_c = np.linalg.norm(c1 - c2) / (2 * norm_c)
    sigma_r = np.linalg.norm(r1 - r2) / (2 * norm_c)
    sigma = math.hypot(sigma_c, sigma_r)
    err = np.linalg.norm(r - c) / norm_c
    model = TUBE_MODEL * np.linalg.norm(h) / norm_c
    sigma_mean = (abs(c1.mean() - c2.mean()) + abs(r1.mean() - r2.mean())) / (2 * c.mean()) + sigma / math.sqrt(c.size)
    ratio = r.mean() / c.mean()
    mean_model = TUBE_MEAN_MODEL * abs(h.mean()) / c.mean()
    msg = (f"rel L2 {err:.4f} (noise: Cycles {sigma_c:.4f}, RowCol {sigma_r:.4f}; tube model {model:.4f}), "
           f"mean ratio {ratio:.4f} (model {mean_model:.4f}); hair's effect ‖H‖/‖C‖ {np.linalg.norm(h) / norm_c:.3f}, "
           f"on the mean {h.mean() / c.mean():+.3f}")
    print(msg)
    assert err <= 3 * sigma + model, msg
    assert abs(ratio - 1) <= 3 * sigma_mean + mean_model, msg
