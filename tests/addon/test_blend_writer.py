"""examples/scenes/blend.py, the benchmarks' core Scene → .blend writer: what the add-on exports
from the written file is the scene that was written (so RowCol and Cycles render the same thing),
and what it cannot write it refuses."""
import dataclasses

import numpy as np
import pytest

import addon_util as U

bpy = pytest.importorskip("bpy")


@pytest.fixture
def blend(rowcol):
    return U.blend_module()


def _scene():
    from rowcol.core import shapes
    from rowcol.core.scene import Camera, Materials, PointLights, Scene, SunLights
    from rowcol.core.textures import Textures
    v, t, m = shapes.merge([(*shapes.box((-2, -2, -0.1), (2, 2, 0)), 0),
                            (*shapes.box((-0.3, -0.3, 0), (0.3, 0.3, 0.6)), 1)])
    sky = np.random.default_rng(2).random((8, 16, 3)).astype(np.float32)
    return Scene(vertices=v, triangles=t, material_index=m,
                 materials=Materials([[0.6, 0.5, 0.4], [0.2, 0.7, 0.3]], np.zeros((2, 3)), ["floor", "box"]),
                 point_lights=PointLights(position=[[1, 0, 1], [-1, 0.5, 0.8], [0, -1, 1.5]],
                                          power=[[10, 5, 2], [3, 3, 3], [0.5, 1, 2]], radius=[0, 0.1, 0.05],
                                          direction=[[0, 0, -1], [0, 0, -1], [0.3, 0.2, -0.93]],
                                          spot_size=[4, 4, 1.0], spot_blend=[0, 0, 0.3],
                                          soft_falloff=[False, True, False]),
                 sun_lights=SunLights(direction=[[0.3, 0.4, -0.866]], strength=[[2, 1.8, 1.5]], angle=[0.02]),
                 textures=Textures([sky]), world_texture=0, world_strength=[0.7, 0.7, 0.7],
                 camera=Camera.look_at((0, -4, 3), (0, 0, 0.3), fov_y=np.radians(40), aspect=4 / 3),
                 resolution=(40, 30))


def test_the_add_on_exports_what_was_written(blend, tmp_path):
    s = _scene()
    path = blend.write(s, tmp_path / "written.blend")
    bpy.ops.wm.open_mainfile(filepath=path)
    e = U.export_current().scene

    def canonical(scene):  # triangles as sorted vertex triples with their albedo (order-free)
        tri = scene.vertices[scene.triangles].round(5).reshape(-1, 9)
        alb = scene.materials.albedo[scene.material_index].round(5)
        return np.array(sorted(map(tuple, np.hstack([tri, alb]))))
    assert np.allclose(canonical(e), canonical(s), atol=1e-5)
    for f in ("position", "power", "radius", "spot_size", "spot_blend"):
        assert np.allclose(getattr(e.point_lights, f), getattr(s.point_lights, f), rtol=1e-5, atol=1e-6), f
    assert np.array_equal(e.point_lights.soft_falloff, s.point_lights.soft_falloff)
    unit = s.point_lights.direction[2] / np.linalg.norm(s.point_lights.direction[2])
    assert np.allclose(e.point_lights.direction[2], unit, atol=1e-5)
    unit = s.sun_lights.direction / np.linalg.norm(s.sun_lights.direction)
    assert np.allclose(e.sun_lights.direction, unit, atol=1e-5)
    assert np.allclose(e.sun_lights.strength, s.sun_lights.strength, rtol=1e-6)
    assert np.allclose(e.sun_lights.angle, s.sun_lights.angle)
    assert np.allclose(e.textures.images[e.world_texture], s.textures.images[0])
    assert np.allclose(e.world_strength, s.world_strength)
    assert np.allclose(e.camera.matrix, s.camera.matrix, atol=1e-5)
    assert np.allclose(e.camera.viewplane, s.camera.viewplane, rtol=1e-5)
    assert e.resolution == s.resolution
    assert e.filter_width == pytest.approx(blend.BENCH_FILTER_WIDTH)


def test_unsupported_features_are_refused_not_written_wrong(blend, tmp_path):
    from rowcol.core.scene import Materials
    s = _scene()
    glossy = dataclasses.replace(s, materials=Materials([[0.6, 0.5, 0.4], [0.2, 0.7, 0.3]], np.zeros((2, 3)),
                                                        ["floor", "box"], metallic=[0, 1]))
    with pytest.raises(NotImplementedError, match="glossy"):
        blend.write(glossy, tmp_path / "glossy.blend")
    emissive = dataclasses.replace(s, materials=Materials([[0.6, 0.5, 0.4], [0.2, 0.7, 0.3]], [[0, 0, 0], [1, 1, 1]],
                                                          ["floor", "box"]))
    with pytest.raises(NotImplementedError, match="emissive"):
        blend.write(emissive, tmp_path / "emissive.blend")
    coloured = dataclasses.replace(s, world_strength=[1.0, 0.5, 0.5])
    with pytest.raises(NotImplementedError, match="coloured"):
        blend.write(coloured, tmp_path / "coloured.blend")
    holdout = dataclasses.replace(s, materials=Materials([[0.6, 0.5, 0.4], [0.2, 0.7, 0.3]], np.zeros((2, 3)),
                                                         ["floor", "box"], holdout=[0, 1]))
    with pytest.raises(NotImplementedError, match="holdout"):
        blend.write(holdout, tmp_path / "holdout.blend")
    t = len(s.triangles)
    for field, value, match in (("shadow_catcher", np.ones(t, bool), "shadow catchers"),
                                ("camera_visible", np.zeros(t, bool), "hidden from the camera"),
                                ("casts_shadow", np.zeros(t, bool), "cast no shadow"),
                                ("border", (0.25, 0.25, 0.75, 0.75), "border")):
        with pytest.raises(NotImplementedError, match=match):
            blend.write(dataclasses.replace(s, **{field: value}), tmp_path / f"{field}.blend")
    lens = dataclasses.replace(s, camera=dataclasses.replace(s.camera, aperture_size=0.05, focal_distance=3.0))
    with pytest.raises(NotImplementedError, match="depth of field"):
        blend.write(lens, tmp_path / "lens.blend")


def test_meshes_are_flat_shaded(blend, tmp_path):
    """Core triangles without corner normals are flat; a smooth-shaded mesh would export (and
    render, in both engines) with interpolated normals."""
    s = _scene()
    bpy.ops.wm.open_mainfile(filepath=blend.write(s, tmp_path / "flat.blend"))
    e = U.export_current().scene
    v = e.vertices[e.triangles]
    face_n = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])
    face_n /= np.linalg.norm(face_n, axis=1, keepdims=True)
    if e.corner_normals is not None and len(e.corner_normals):
        assert np.allclose(e.corner_normals, face_n[:, None, :], atol=1e-5)
