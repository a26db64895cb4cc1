"""Export of Mix Shader / Add Shader materials and emission colour textures (issue #3)."""
import numpy as np
import pytest

import addon_util as U

bpy = pytest.importorskip("bpy")


@pytest.fixture(autouse=True)
def _scene(empty_scene):
    yield empty_scene


# -- node helpers --------------------------------------------------------------------------------

def _tree(name):
    mat = bpy.data.materials.new(name)
    tree = U._node_tree(mat)
    tree.nodes.clear()
    return mat, tree, tree.nodes.new('ShaderNodeOutputMaterial')


def _diffuse(tree, color):
    n = tree.nodes.new('ShaderNodeBsdfDiffuse')
    n.inputs['Color'].default_value = (*color, 1.0)
    return n


def _emission(tree, color, strength):
    n = tree.nodes.new('ShaderNodeEmission')
    n.inputs['Color'].default_value = (*color, 1.0)
    n.inputs['Strength'].default_value = strength
    return n


def _principled(tree, color=(0.8, 0.8, 0.8), metallic=0.0, roughness=0.5, level=0.5):
    n = tree.nodes.new('ShaderNodeBsdfPrincipled')
    n.inputs['Base Color'].default_value = (*color, 1.0)
    n.inputs['Metallic'].default_value = metallic
    n.inputs['Roughness'].default_value = roughness
    n.inputs['Specular IOR Level'].default_value = level
    return n


def _mix(tree, fac, a, b):
    m = tree.nodes.new('ShaderNodeMixShader')
    m.inputs['Fac'].default_value = fac
    shaders = [s for s in m.inputs if s.type == 'SHADER']
    if a is not None:
        tree.links.new(a.outputs[0], shaders[0])
    if b is not None:
        tree.links.new(b.outputs[0], shaders[1])
    return m


def _add(tree, a, b):
    m = tree.nodes.new('ShaderNodeAddShader')
    shaders = [s for s in m.inputs if s.type == 'SHADER']
    tree.links.new(a.outputs[0], shaders[0])
    tree.links.new(b.outputs[0], shaders[1])
    return m


def _export_material(mat):
    U.add_plane(1.0, "P", mat)
    U.add_camera()
    ex = U.export_current()
    m = ex.scene.materials
    return ex, m, m.names.index(mat.name)


def _image(name, rgb):
    h, w = rgb.shape[:2]
    im = bpy.data.images.new(name, w, h, alpha=False, float_buffer=True)
    im.pixels.foreach_set(np.concatenate([rgb, np.ones((h, w, 1))], 2).astype(np.float32).ravel())
    im.update()
    return im


def _uv_plane(mat):
    ob = U.add_plane(1.0, "P", mat)
    layer = ob.data.uv_layers.new(name="UVMap")
    corners = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], np.float32)
    layer.uv.foreach_set('vector', corners[[lp.vertex_index for lp in ob.data.loops]].ravel())
    return ob


# -- Mix / Add -----------------------------------------------------------------------------------

def test_mix_of_two_diffuse_mixes_the_albedo_linearly():
    mat, tree, out = _tree("Mix")
    m = _mix(tree, 0.3, _diffuse(tree, (0.9, 0.1, 0.1)), _diffuse(tree, (0.8, 0.8, 0.8)))
    tree.links.new(m.outputs[0], out.inputs['Surface'])
    ex, mats, i = _export_material(mat)
    np.testing.assert_allclose(mats.albedo[i], 0.7 * np.float32([0.9, 0.1, 0.1]) + 0.3 * 0.8, rtol=1e-5)
    np.testing.assert_allclose(mats.emission[i], 0)
    assert mats.specular_f0[i] == 0 and mats.metallic[i] == 0
    assert not any("Mix" in w for w in ex.warnings), ex.warnings


def test_add_of_diffuse_and_emission_sums_both():
    mat, tree, out = _tree("Glow")
    a = _add(tree, _diffuse(tree, (0.5, 0.4, 0.3)), _emission(tree, (1.0, 0.5, 0.25), 4.0))
    tree.links.new(a.outputs[0], out.inputs['Surface'])
    ex, mats, i = _export_material(mat)
    np.testing.assert_allclose(mats.albedo[i], [0.5, 0.4, 0.3], rtol=1e-6)
    np.testing.assert_allclose(mats.emission[i], [4.0, 2.0, 1.0], rtol=1e-6)
    assert not ex.warnings, ex.warnings


def test_add_above_one_is_clamped_with_a_warning():
    mat, tree, out = _tree("Bright")
    a = _add(tree, _diffuse(tree, (0.8, 0.3, 0.3)), _diffuse(tree, (0.7, 0.3, 0.3)))
    tree.links.new(a.outputs[0], out.inputs['Surface'])
    ex, mats, i = _export_material(mat)
    np.testing.assert_allclose(mats.albedo[i], [1.0, 0.6, 0.6], rtol=1e-6)
    assert any("Material 'Bright'" in w and "Add Shader" in w and "clamp" in w for w in ex.warnings), ex.warnings


def test_nested_mix_with_principled_combines_glossy_parameters_by_weight():
    mat, tree, out = _tree("Nested")
    gold = _principled(tree, (1.0, 0.8, 0.3), metallic=1.0, roughness=0.2)
    plastic = _principled(tree, (0.1, 0.2, 0.9), metallic=0.0, roughness=0.6, level=0.5)
    inner = _mix(tree, 0.5, gold, plastic)                        # gold 0.5, plastic 0.5
    outer = _mix(tree, 0.4, _diffuse(tree, (0.2, 0.2, 0.2)), inner)  # diffuse 0.6, gold 0.2, plastic 0.2
    tree.links.new(outer.outputs[0], out.inputs['Surface'])
    ex, mats, i = _export_material(mat)
    expect = 0.6 * np.float32([0.2] * 3) + 0.2 * np.float32([1.0, 0.8, 0.3]) + 0.2 * np.float32([0.1, 0.2, 0.9])
    np.testing.assert_allclose(mats.albedo[i], expect, rtol=1e-5)
    np.testing.assert_allclose(mats.metallic[i], 0.2, rtol=1e-5)
    np.testing.assert_allclose(mats.specular_f0[i], 0.2 * 0.04 + 0.2 * 0.04, rtol=1e-4)  # (0.5/2.5)²·2·0.5
    np.testing.assert_allclose(mats.roughness[i], 0.4, rtol=1e-5)  # (0.2·0.2 + 0.2·0.6) / 0.4
    assert sum("Material 'Nested'" in w and "roughness" in w for w in ex.warnings) == 1, ex.warnings


def test_unlinked_shader_input_adds_nothing_and_factor_is_clamped():
    mat, tree, out = _tree("Half")
    m = _mix(tree, 0.25, _emission(tree, (1, 1, 1), 2.0), None)
    tree.links.new(m.outputs[0], out.inputs['Surface'])
    ex, mats, i = _export_material(mat)
    np.testing.assert_allclose(mats.emission[i], 1.5, rtol=1e-6)
    np.testing.assert_allclose(mats.albedo[i], 0)
    m.inputs['Fac'].default_value = 1.0  # everything from the empty input: black
    ex = U.export_current()
    k = ex.scene.materials.names.index("Half")
    np.testing.assert_allclose(ex.scene.materials.emission[k], 0)


def test_mix_factor_from_a_value_node_is_a_constant():
    mat, tree, out = _tree("Valued")
    m = _mix(tree, 0.0, _diffuse(tree, (1, 0, 0)), _diffuse(tree, (0, 0, 1)))
    val = tree.nodes.new('ShaderNodeValue')
    val.outputs[0].default_value = 0.75
    tree.links.new(val.outputs[0], m.inputs['Fac'])
    tree.links.new(m.outputs[0], out.inputs['Surface'])
    ex, mats, i = _export_material(mat)
    np.testing.assert_allclose(mats.albedo[i], [0.25, 0, 0.75], rtol=1e-6)


def test_textured_factor_and_unsupported_parts_fall_back_with_a_warning_naming_the_material():
    mat, tree, out = _tree("Noisy")
    m = _mix(tree, 0.5, _diffuse(tree, (1, 0, 0)), _diffuse(tree, (0, 0, 1)))
    noise = tree.nodes.new('ShaderNodeTexNoise')
    tree.links.new(noise.outputs['Fac'], m.inputs['Fac'])
    tree.links.new(m.outputs[0], out.inputs['Surface'])
    ex, mats, i = _export_material(mat)
    np.testing.assert_allclose(mats.albedo[i], 0.8)
    assert sum("Material 'Noisy'" in w for w in ex.warnings) == 1, ex.warnings
    assert any("Noise Texture" in w and "grey diffuse" in w for w in ex.warnings), ex.warnings
    # a Glossy BSDF inside a Mix: the same fallback
    mat2, tree2, out2 = _tree("WithGlossy")
    m2 = _mix(tree2, 0.5, _diffuse(tree2, (1, 0, 0)), tree2.nodes.new('ShaderNodeBsdfGlossy'))
    tree2.links.new(m2.outputs[0], out2.inputs['Surface'])
    U.add_plane(1.0, "Q", mat2, location=(3, 0, 0))
    ex = U.export_current()
    k = ex.scene.materials.names.index("WithGlossy")
    np.testing.assert_allclose(ex.scene.materials.albedo[k], 0.8)
    assert any("Material 'WithGlossy'" in w and "Glossy BSDF" in w for w in ex.warnings), ex.warnings


def test_mixed_base_colour_texture_is_scaled_by_its_weight():
    mat, tree, out = _tree("TexMix")
    im = _image("T", np.random.default_rng(0).random((4, 4, 3)))
    d = _diffuse(tree, (0.5, 0.5, 0.5))
    tex = tree.nodes.new('ShaderNodeTexImage')
    tex.image = im
    tree.links.new(tex.outputs['Color'], d.inputs['Color'])
    m = _mix(tree, 0.4, _diffuse(tree, (0.2, 0.4, 0.6)), d)
    tree.links.new(m.outputs[0], out.inputs['Surface'])
    _uv_plane(mat)
    U.add_camera()
    s = U.export_current().scene
    i = s.materials.names.index("TexMix")
    np.testing.assert_allclose(s.materials.albedo[i], 0.6 * np.float32([0.2, 0.4, 0.6]), rtol=1e-5)
    assert s.materials.albedo_texture[i] == 0
    np.testing.assert_allclose(s.materials.albedo_texture_scale[i], 0.4, rtol=1e-6)
    assert s.uv is not None


# -- emission textures ---------------------------------------------------------------------------

@pytest.mark.parametrize("shader", ["emission", "principled"])
def test_emission_colour_texture_is_exported(shader):
    mat, tree, out = _tree("TexGlow")
    im = _image("E", np.random.default_rng(1).random((2, 4, 3)))
    tex = tree.nodes.new('ShaderNodeTexImage')
    tex.image = im
    if shader == "emission":
        node = _emission(tree, (1, 1, 1), 3.0)
        tree.links.new(tex.outputs['Color'], node.inputs['Color'])
    else:
        node = _principled(tree, (0.3, 0.3, 0.3))
        node.inputs['Emission Strength'].default_value = 3.0
        tree.links.new(tex.outputs['Color'], node.inputs['Emission Color'])
    tree.links.new(node.outputs[0], out.inputs['Surface'])
    _uv_plane(mat)
    U.add_camera()
    ex = U.export_current()
    s = ex.scene
    i = s.materials.names.index("TexGlow")
    assert s.materials.emission_texture[i] == 0 and s.materials.albedo_texture[i] == -1
    np.testing.assert_allclose(s.materials.emission[i], 0)
    np.testing.assert_allclose(s.materials.emission_texture_scale[i], 3.0, rtol=1e-6)
    assert s.uv is not None and s.materials.emits(len(s.textures))[i]
    assert not ex.warnings, ex.warnings
