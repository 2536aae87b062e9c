"""The glTF export of texel bakes (issue 18): the cube on its 4-vertex floor, texel-baked,
exported with its transfer. Read back by independent readers: the Khronos validator
(no errors), pygltflib (the file's own structure), Blender's PNG decoder (the light
texture is the light image, 8-bit sRGB), numpy's float16 (the transfer layers are the
stored transfer)."""

import os
import tempfile

import bpy
import numpy as np
import pytest

import gltf_readers
import scenes

TEXELS = 128


@pytest.fixture
def exported(scene, tmp_path):
    floor, cube = scenes.cube_on_floor(scene, "forest", TEXELS)
    scene.prt.light_extraction = "NONE"
    assert bpy.ops.prt.bake(target="TEXELS", resolution=TEXELS, order=4, rays=64, bounces=1) == {"FINISHED"}
    path = tmp_path / "texels.glb"
    assert bpy.ops.prt.export_gltf(filepath=str(path), include_transfer=True) == {"FINISHED"}
    return path, floor, cube


def _png(glb, image_index):
    """(H, W, 3) the PNG of image ``image_index``, decoded by Blender (rows bottom first),
    as stored (sRGB bytes / 255)."""
    image = glb.gltf.images[image_index]
    view = glb.gltf.bufferViews[image.bufferView]
    path = os.path.join(tempfile.mkdtemp(), "light.png")
    with open(path, "wb") as f:
        f.write(glb.blob[view.byteOffset:view.byteOffset + view.byteLength])
    loaded = bpy.data.images.load(path)
    loaded.colorspace_settings.name = "Non-Color"  # the bytes as they are
    width, height = loaded.size
    pixels = np.empty(width * height * loaded.channels, np.float32)
    loaded.pixels.foreach_get(pixels)
    return pixels.reshape(height, width, loaded.channels)[:, :, :3].astype(np.float64)


def _layers(glb, entry, resolution):
    view = glb.gltf.bufferViews[entry["bufferView"]]
    raw = np.frombuffer(glb.blob, dtype="<f2", count=view.byteLength // 2, offset=view.byteOffset)
    return raw.reshape(entry["layers"], resolution * resolution, 4).astype(np.float64)


def test_the_export_is_valid_and_any_viewer_shows_the_light_image(exported):
    path, floor, cube = exported
    report = gltf_readers.validate(str(path))[0]
    assert report["errors"] == 0, report["messages"][:5]
    # The arrays kept on the mesh are not written as JSON extras, and are back on it.
    assert b"_prt_texel_" not in path.read_bytes()
    assert {k for k in floor.data.keys() if k.startswith("_prt_texel_")} >= {"_prt_texel_transfer",
                                                                                "_prt_texel_pixel_row"}
    glb = gltf_readers.Glb(path)
    for obj in (floor, cube):
        prt = glb.extras(obj.name)["prt"]
        assert prt["version"] == 3 and prt["target"] == "texels" and prt["attributes"] == []
        block = prt["texels"]
        assert block["resolution"] == obj.data.prt.resolution  # the cube's fewer: density follows size
        node = glb.nodes()[obj.name]
        primitive = glb.gltf.meshes[node.mesh].primitives[0]
        material = glb.gltf.materials[primitive.material]
        assert "KHR_materials_unlit" in material.extensions
        texture = material.pbrMetallicRoughness.baseColorTexture
        assert texture.texCoord == block["texcoord"] == obj.data.uv_layers.find(obj.data.prt.uv_map)
        assert glb.gltf.textures[texture.index].source == block["image"]
        # Blender's decoder puts the PNG's top row last, as its images are: the PNG's top
        # row is the light image's top (glTF's v runs down the image).
        shown = _png(glb, block["image"])
        light = np.clip(scenes.image_rgb(obj.data.prt.image), 0.0, 1.0)
        encoded = np.where(light <= 0.0031308, 12.92 * light, 1.055 * light ** (1 / 2.4) - 0.055)
        np.testing.assert_allclose(shown, encoded, rtol=0, atol=0.5 / 255 + 1e-6)


def test_the_transfer_layers_are_the_stored_transfer_in_half_floats(exported):
    path, floor, _ = exported
    glb = gltf_readers.Glb(path)
    block = glb.extras(floor.name)["prt"]["texels"]
    mesh = floor.data
    rec = mesh.prt
    count = rec.texel_count
    texel = np.frombuffer(mesh["_prt_texel_texel"], np.int32)
    stored = np.frombuffer(mesh["_prt_texel_transfer"], np.float32).reshape(count, -1).astype(np.float64)
    layers = _layers(glb, block["transfer"], TEXELS)  # (L, P, 4)
    values = layers.transpose(1, 0, 2).reshape(TEXELS * TEXELS, -1)[:, :stored.shape[1]]
    np.testing.assert_allclose(values[texel], stored, rtol=1e-3, atol=1e-4)
    surface = _layers(glb, block["albedo_normal"], TEXELS).transpose(1, 0, 2).reshape(TEXELS * TEXELS, -1)
    albedo = np.frombuffer(mesh["_prt_texel_albedo"], np.float32).reshape(count, 3)
    np.testing.assert_allclose(surface[texel, :3], albedo, rtol=1e-3)
    assert block["bounced"]["layers"] == block["transfer"]["layers"]
    # What half floats cost: the light the layers give against the float32 transfer's.
    light = np.random.default_rng(0).normal(size=stored.shape[1])
    exact, halved = stored @ light, values[texel] @ light
    # The alternative measured: 8 bits a coefficient, signed, over each texel's largest.
    scale = np.abs(stored).max(axis=1, keepdims=True)
    eight = np.round(stored / scale * 127.0) / 127.0 * scale
    mean = np.abs(exact).mean()
    print(f"relit error of the mean: float16 layers {np.abs(halved - exact).max() / mean:.2e}, 8-bit "
          f"{np.abs(eight @ light - exact).max() / mean:.2e}")
    assert np.abs(halved - exact).max() <= 1e-3 * mean < np.abs(eight @ light - exact).max()



def test_the_browser_viewer_relights_texels_as_blender_does(scene, tmp_path):
    """The floor and cube, texel-baked (light extraction off: the environment's SH alone,
    which the page relights per pixel), exported with the transfer, opened in headless
    Chromium: its lightmap() at two turns equals Blender's light image at the same turns
    at every covered texel (within 1e-3 of the mean), and not at the opposite turn."""
    floor, cube = scenes.cube_on_floor(scene, "forest", TEXELS)
    scene.prt.light_extraction = "NONE"
    assert bpy.ops.prt.bake(target="TEXELS", resolution=TEXELS, order=4, rays=64, bounces=1) == {"FINISHED"}
    path = tmp_path / "texels.glb"
    assert bpy.ops.prt.export_gltf(filepath=str(path), include_transfer=True) == {"FINISHED"}
    angles = [0.7, 2.4]
    expected = {}
    for angle in angles + [angle + np.pi for angle in angles]:
        scene.prt.rotation = (0.0, 0.0, angle)
        expected[angle] = {o.name: scenes.image_rgb(o.data.prt.image).reshape(-1, 3) for o in (floor, cube)}
    report = gltf_readers.browser_viewer({"loads": [{"file": str(path), "angles": angles}]}, tmp_path)
    load = report["loads"][0]
    assert "error" not in load and load["errors"] == [], (load.get("error"), load["errors"])
    for mesh in load["meshes"]:
        assert mesh["target"] == "texels"
        obj = bpy.data.objects[mesh["name"]]
        texel = np.frombuffer(obj.data["_prt_texel_texel"], np.int32)
        for k, angle in enumerate(angles):
            page = mesh["lightmaps"][k]
            side = obj.data.prt.resolution  # the cube's fewer than the floor's: density follows size
            assert (page["width"], page["height"]) == (side, side)
            got = np.array(page["data"]).reshape(-1, 4)[texel, :3]
            want = expected[angle][obj.name][texel]
            scale = np.abs(want).mean()
            error = np.abs(got - want).max() / scale
            opposite = np.abs(got - expected[angle + np.pi][obj.name][texel]).max() / scale
            print(f"{obj.name} at {angle}: the page's lightmap within {error:.1e} of Blender's (opposite turn "
                  f"{opposite:.1e})")
            assert error <= 1e-3 < 0.05 <= opposite
