"""The exported look: every material unlit (KHR_materials_unlit), COLOR_0 the radiance on
white, or in LIGHT mode (Scene.prt.color_output) the light arriving under the material's
own Base Color texture, so that a glTF viewer shows texture x light. Read back with the
Khronos validator, pygltflib and matplotlib's PNG reader, never with the export's code."""

import io
import math

import bpy
import numpy as np
import pytest
from matplotlib import image as mpimg
from scipy.spatial import cKDTree

import scenes
from gltf_readers import Glb, matched, to_blender, validate

EXPOSURE = -2.0  # the forest lights Suzanne below 1 at this exposure: nothing clamps, the products are exact


def _srgb_to_linear(c):
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def _principled(obj, name, base=None, image=None, procedural=False, shader="ShaderNodeBsdfPrincipled"):
    mat = bpy.data.materials.new(name)
    scenes._use_nodes(mat)
    tree = mat.node_tree
    if shader != "ShaderNodeBsdfPrincipled":
        tree.nodes.remove(tree.nodes["Principled BSDF"])
        bsdf = tree.nodes.new(shader)
        tree.links.new(bsdf.outputs[0], tree.nodes["Material Output"].inputs["Surface"])
    bsdf = next(n for n in tree.nodes if n.bl_idname == shader)
    socket = bsdf.inputs["Base Color" if shader == "ShaderNodeBsdfPrincipled" else "Color"]
    if base is not None:
        socket.default_value = (*base, 1.0)
    if image is not None:
        tex = tree.nodes.new("ShaderNodeTexImage")
        tex.image = image
        tree.links.new(tex.outputs["Color"], socket)
    if procedural:
        noise = tree.nodes.new("ShaderNodeTexNoise")
        tree.links.new(noise.outputs["Color"], socket)
    obj.data.materials.clear()
    obj.data.materials.append(mat)
    return mat


def _bake_under_forest(scene, *objects):
    scenes.world_with_hdri(scene, "forest")
    scene.prt.light_extraction = "NONE"
    scenes.select_only(*objects)
    assert bpy.ops.prt.bake(order=3, effects="SHADOWED", rays=32) == {"FINISHED"}
    scene.prt.exposure = EXPOSURE


def _radiance(scene, obj):
    """Blender's relit radiance (color_output RADIANCE), linear."""
    scene.prt.color_output = "RADIANCE"
    radiance = scenes.colors(obj.data).copy()
    scene.prt.color_output = "LIGHT"
    return radiance


def _positions(mesh):
    out = np.empty(len(mesh.vertices) * 3, dtype=np.float32)
    mesh.vertices.foreach_get("co", out)
    return out.reshape(-1, 3).astype(np.float64)


def _albedo(mesh):
    out = np.empty(len(mesh.vertices) * 3, dtype=np.float32)
    mesh.attributes["_prt_albedo"].data.foreach_get("vector", out)
    return out.reshape(-1, 3).astype(np.float64)


def _matching_vertex(positions, values, blender_positions, blender_values):
    """The Blender vertex of each file vertex: at its position (glTF splits vertices at
    seams; where Blender has several there, as Suzanne does, the closest in value)."""
    dist, index = cKDTree(blender_positions).query(positions, k=4)
    gap = np.abs(np.clip(blender_values[index], 0.0, 1.0) - values[:, None, :]).max(axis=2)
    gap[dist > 1e-5 * np.abs(blender_positions).max()] = np.inf
    assert np.isfinite(gap.min(axis=1)).all(), "a vertex of the file is at no Blender vertex"
    return index[np.arange(len(positions)), gap.argmin(axis=1)]


def _material(glb, node_name):
    (primitive,) = glb.gltf.meshes[glb.nodes()[node_name].mesh].primitives
    return glb.gltf.materials[primitive.material]


def _texture_pixels(glb, material):
    """(H, W, 3) sRGB values of the material's base colour texture, decoded from the file."""
    texture = glb.gltf.textures[material.pbrMetallicRoughness.baseColorTexture.index]
    image = glb.gltf.images[texture.source]
    assert image.mimeType == "image/png"
    view = glb.gltf.bufferViews[image.bufferView]
    png = glb.blob[view.byteOffset or 0:(view.byteOffset or 0) + view.byteLength]
    return mpimg.imread(io.BytesIO(png), format="png")[:, :, :3].astype(np.float64)


def _sample(pixels, uv):
    """Bilinear sample at glTF UVs (origin at the image's top left, as the PNG's rows)."""
    h, w = pixels.shape[:2]
    x = np.mod(uv[:, 0], 1.0) * w - 0.5
    y = np.mod(uv[:, 1], 1.0) * h - 0.5
    x0, y0 = np.floor(x).astype(int), np.floor(y).astype(int)
    fx, fy = (x - x0)[:, None], (y - y0)[:, None]
    at = lambda yy, xx: pixels[np.mod(yy, h), np.mod(xx, w)]  # noqa: E731 - repeat wrap, Blender's default
    return ((1 - fy) * ((1 - fx) * at(y0, x0) + fx * at(y0, x0 + 1))
            + fy * ((1 - fx) * at(y0 + 1, x0) + fx * at(y0 + 1, x0 + 1)))


@pytest.fixture
def textured(scene):
    """Suzanne (its own UV map) with a smooth image texture on a Principled BSDF's Base
    Color, baked under the forest, colours in LIGHT mode."""
    obj = scenes.suzanne(levels=1, rotation=(0.0, 0.0, 0.4))
    image = scenes.image("smooth", 128, 128, scenes.smooth_rgb())
    _principled(obj, "Textured", image=image)
    _bake_under_forest(scene, obj)
    scene.prt.color_output = "LIGHT"
    return obj, image


def test_light_mode_writes_the_texture_unlit_and_color_0_is_the_light(scene, textured, tmp_path, capfd):
    obj, image = textured
    radiance = _radiance(scene, obj)
    capfd.readouterr()
    assert bpy.ops.prt.export_gltf(filepath=str(tmp_path / "light.glb")) == {"FINISHED"}
    assert "the light, times each material's base colour" in capfd.readouterr().out
    (report,) = validate(tmp_path / "light.glb")
    assert (report["errors"], report["warnings"]) == (0, 0), report["messages"]
    glb = Glb(tmp_path / "light.glb")
    assert "KHR_materials_unlit" in glb.gltf.extensionsUsed
    material = _material(glb, obj.name)
    assert "KHR_materials_unlit" in material.extensions
    # The factor is the Principled BSDF's diffuse weight (its specular layer takes 3.75 %:
    # Cycles' diffuse colour of Base Color 0.8 is 0.770), which the texture is multiplied by.
    assert material.pbrMetallicRoughness.baseColorFactor == pytest.approx([0.770 / 0.8] * 3 + [1.0], abs=1e-3)
    pixels = _texture_pixels(glb, material)
    own = np.array(image.pixels[:]).reshape(128, 128, 4)[::-1, :, :3]  # Blender's rows go up, the PNG's down
    assert np.abs(pixels - own).max() <= 1.0 / 255.0

    positions = to_blender(glb.attribute(obj.name, "POSITION"))
    color_0 = glb.attribute(obj.name, "COLOR_0")[:, :3]
    light = radiance / _albedo(obj.data)  # radiance over the albedo: the light arriving
    index = _matching_vertex(positions, color_0, _positions(obj.data), light)
    assert np.abs(color_0 - np.clip(light[index], 0.0, 1.0)).max() <= 1.0 / 255.0 + 1e-6
    assert color_0.max() < 1.0, "the test needs colours a viewer's product can reproduce unclamped"

    # What a viewer shows at each vertex: the factor times the texture there times COLOR_0; the bake's
    # albedo is the texture averaged around the vertex, so the two agree closely, but on
    # UV seams (a vertex the file splits), where the albedo mixes both sides' texture.
    factor = np.array(material.pbrMetallicRoughness.baseColorFactor[:3])
    shown = factor * _srgb_to_linear(_sample(pixels, glb.attribute(obj.name, "TEXCOORD_0"))) * color_0
    inside = np.bincount(index, minlength=len(radiance))[index] == 1
    assert inside.mean() > 0.7
    error = np.abs(shown - radiance[index]).max(axis=1)[inside] / radiance[index].max(axis=1)[inside]
    assert np.median(error) < 0.02 and np.percentile(error, 95) < 0.08, (np.median(error),
                                                                           np.percentile(error, 95))


def test_the_prt_material_shown_in_renders_is_not_what_is_exported(scene, textured, tmp_path):
    obj, _ = textured
    assert bpy.ops.prt.material() == {"FINISHED"}
    shown = [s.material.name for s in obj.material_slots]
    assert shown[0].startswith("PRT ")
    assert bpy.ops.prt.export_gltf(filepath=str(tmp_path / "light.glb")) == {"FINISHED"}
    material = _material(Glb(tmp_path / "light.glb"), obj.name)
    assert material.name == "Textured" and material.pbrMetallicRoughness.baseColorTexture is not None
    assert [s.material.name for s in obj.material_slots] == shown  # the render set-up is as it was
    assert bpy.ops.prt.material() == {"FINISHED"}
    assert [s.material.name for s in obj.material_slots] == ["Textured"]


def test_colours_glTF_cannot_hold_leave_as_radiance_on_white(scene, tmp_path, capfd):
    noisy = scenes.suzanne(levels=0)
    _principled(noisy, "Noise", procedural=True)
    plain = scenes.suzanne(levels=0)
    plain.location.x = 3.0
    _principled(plain, "Terracotta", base=(0.6, 0.3, 0.2), shader="ShaderNodeBsdfDiffuse")
    bare = scenes.suzanne(levels=0)
    bare.location.x = -3.0
    bare.data.materials.clear()  # no material: Blender's grey 0.8
    _bake_under_forest(scene, noisy, plain, bare)
    radiance = {o.name: _radiance(scene, o) for o in (noisy, plain, bare)}
    scene.prt.color_output = "LIGHT"
    capfd.readouterr()
    scenes.select_only(noisy, plain, bare)
    assert bpy.ops.prt.export_gltf(filepath=str(tmp_path / "mixed.glb")) == {"FINISHED"}
    out = capfd.readouterr().out
    assert f"{noisy.name}: material 'Noise' makes its colour with nodes glTF cannot hold" in out
    assert "its COLOR_0 is the radiance (light x albedo), on a white base colour" in out
    (report,) = validate(tmp_path / "mixed.glb")
    assert report["errors"] == 0, report["messages"]
    glb = Glb(tmp_path / "mixed.glb")
    for obj, factor in ((noisy, [1.0, 1.0, 1.0]), (plain, [0.6, 0.3, 0.2]), (bare, [0.8, 0.8, 0.8])):
        material = _material(glb, obj.name)
        assert "KHR_materials_unlit" in material.extensions
        assert material.pbrMetallicRoughness.baseColorTexture is None
        assert material.pbrMetallicRoughness.baseColorFactor == pytest.approx(factor + [1.0], abs=1e-6)
        positions = to_blender(glb.attribute(obj.name, "POSITION"))
        color_0 = glb.attribute(obj.name, "COLOR_0")[:, :3]
        # a constant albedo: what the viewer shows, COLOR_0 x base colour, is the radiance (clamped)
        light = np.clip(radiance[obj.name] / np.array(factor), 0.0, 1.0)
        assert np.abs(color_0 - matched(positions, color_0, _positions(obj.data), light)).max() <= 1 / 255 + 1e-6


@pytest.mark.parametrize("colorspace, float_buffer", [("Non-Color", False), ("Linear Rec.709", False),
                                                     ("sRGB", True)])
def test_a_texture_glTF_would_decode_wrongly_leaves_as_radiance_on_white(scene, tmp_path, capfd, colorspace,
                                                                        float_buffer):
    """glTF decodes a base colour texture as 8-bit sRGB; Blender's exporter writes the
    file's own bytes. A Non-Color or linear image, or a float one, would be shown with
    other colours than PRT baked: it leaves as radiance on white, and the report says why."""
    obj = scenes.suzanne(levels=0)
    image = scenes.image("data", 64, 64, scenes.smooth_rgb(64, 64), float_buffer=float_buffer, colorspace=colorspace)
    _principled(obj, "Data", image=image)
    _bake_under_forest(scene, obj)
    radiance = _radiance(scene, obj)
    scene.prt.color_output = "LIGHT"
    capfd.readouterr()
    scenes.select_only(obj)
    assert bpy.ops.prt.export_gltf(filepath=str(tmp_path / "data.glb")) == {"FINISHED"}
    out = capfd.readouterr().out
    assert f"from the image 'data' in the colour space {colorspace}" in out, out
    glb = Glb(tmp_path / "data.glb")
    material = _material(glb, obj.name)
    assert material.pbrMetallicRoughness.baseColorTexture is None
    assert material.pbrMetallicRoughness.baseColorFactor == pytest.approx([1.0, 1.0, 1.0, 1.0])
    color_0 = glb.attribute(obj.name, "COLOR_0")[:, :3]
    positions = to_blender(glb.attribute(obj.name, "POSITION"))
    want = matched(positions, color_0, _positions(obj.data), np.clip(radiance, 0.0, 1.0))
    assert np.abs(color_0 - want).max() <= 1 / 255 + 1e-6


def test_radiance_mode_writes_no_material_of_the_users_and_shows_unlit(scene, textured, tmp_path):
    obj, _ = textured
    scene.prt.color_output = "RADIANCE"
    assert bpy.ops.prt.export_gltf(filepath=str(tmp_path / "radiance.glb")) == {"FINISHED"}
    glb = Glb(tmp_path / "radiance.glb")
    material = _material(glb, obj.name)
    assert "KHR_materials_unlit" in material.extensions
    assert material.pbrMetallicRoughness.baseColorFactor == [1.0, 1.0, 1.0, 1.0]
    assert not glb.gltf.textures and not glb.gltf.images and len(glb.gltf.materials) == 1
    positions = to_blender(glb.attribute(obj.name, "POSITION"))
    color_0 = glb.attribute(obj.name, "COLOR_0")[:, :3]
    expected = matched(positions, color_0, _positions(obj.data), np.clip(scenes.colors(obj.data), 0.0, 1.0))
    assert np.abs(color_0 - expected).max() <= 1.0 / 255.0 + 1e-6
    assert math.isclose(float(np.mean(color_0)), float(np.mean(expected)), rel_tol=1e-2)
