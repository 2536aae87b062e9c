"""The texel parts of a .glb (``prt.gltf_texels``): sRGB encoding against the standard's
formula at its fixed points, the layer layout against a direct gather, and a texel bake
added to a minimal glTF: buffer views aligned and in bounds, the primitive's material
unlit and textured through the lightmap's TEXCOORD, the binary that was there kept."""

import json
import struct

import numpy as np
import pytest

from prt import gltf, gltf_texels


def test_srgb8_is_the_standards_encoding():
    linear = np.array([0.0, 0.0031308, 0.5, 1.0, 2.0, -1.0])
    # IEC 61966-2-1: 12.92 x below 0.0031308, else 1.055 x^(1/2.4) - 0.055; clamped to [0, 1]
    np.testing.assert_array_equal(gltf_texels.srgb8(linear), [0, 10, 188, 255, 255, 0])


def test_png_has_the_signature_size_and_chunks():
    data = gltf_texels.png(np.zeros((3, 5, 3), np.uint8))
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    assert struct.unpack(">II", data[16:24]) == (5, 3) and data[12:16] == b"IHDR" and data.endswith(b"IEND\xaeB`\x82")
    with pytest.raises(gltf.GltfError, match="PNG"):
        gltf_texels.png(np.zeros((3, 5), np.uint8))


def test_layers_put_four_values_a_layer_at_every_pixel():
    values = np.arange(2 * 6, dtype=np.float32).reshape(2, 6)  # 2 texels, 6 values: 2 layers
    rows = np.array([1, 0, 0, 1, 1])  # 5 pixels
    out = gltf_texels.layers(values, rows)
    assert out.shape == (2, 5, 4) and out.dtype == np.float16
    for p, r in enumerate(rows):
        np.testing.assert_array_equal(out[0, p], values[r, :4])
        np.testing.assert_array_equal(out[1, p], np.r_[values[r, 4:], 0.0, 0.0])


def _document():
    return {"asset": {"version": "2.0"}, "buffers": [{"byteLength": 6}],
            "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": 6}],
            "nodes": [{"name": "Floor", "mesh": 0, "extras": {"prt": {"format": "prt-bake", "texels": {}}}}],
            "meshes": [{"primitives": [{"attributes": {"POSITION": 0, "TEXCOORD_0": 1, "TEXCOORD_1": 2}}]}]}


def test_a_texel_bake_added_to_a_gltf():
    document, binary = _document(), bytearray(b"abcdef")
    stack = np.ones((2, 16, 4), np.float16)
    block = gltf_texels.add_texel_bake(document, binary, "Floor", b"PNGDATA", 1, 4, {"transfer": stack})
    assert binary[:6] == b"abcdef"
    for view in document["bufferViews"][1:]:
        assert view["byteOffset"] % 4 == 0 and view["byteOffset"] + view["byteLength"] <= len(binary)
    image = document["images"][block["image"]]
    png_view = document["bufferViews"][image["bufferView"]]
    assert bytes(binary[png_view["byteOffset"]:png_view["byteOffset"] + 7]) == b"PNGDATA"
    material = document["materials"][document["meshes"][0]["primitives"][0]["material"]]
    assert gltf.UNLIT in material["extensions"] and gltf.UNLIT in document["extensionsUsed"]
    assert material["pbrMetallicRoughness"]["baseColorTexture"]["texCoord"] == 1
    view = document["bufferViews"][block["transfer"]["bufferView"]]
    np.testing.assert_array_equal(np.frombuffer(bytes(binary), "<f2", count=view["byteLength"] // 2,
                                                offset=view["byteOffset"]), stack.ravel())
    assert block["transfer"]["layers"] == 2 and block["resolution"] == 4 and json.dumps(block)
    with pytest.raises(gltf.GltfError, match="TEXCOORD_3"):
        gltf_texels.add_texel_bake(_document(), bytearray(6), "Floor", b"x", 3, 4, {})
    with pytest.raises(gltf.GltfError, match="Ceiling"):
        gltf_texels.add_texel_bake(_document(), bytearray(6), "Ceiling", b"x", 0, 4, {})


def test_rewrite_glb_keeps_the_json_and_binary_it_does_not_change(tmp_path):
    path = tmp_path / "a.glb"
    gltf.write_glb(str(path), _document(), [(b"BIN\x00", b"abcdef\x00\x00")])
    gltf_texels.rewrite_glb(str(path), lambda document, binary: binary.extend(b"xy"))
    chunks = gltf.glb_chunks(path.read_bytes())
    document = json.loads(chunks[1 - 1][1])
    assert chunks[1][1][:10] == b"abcdef\x00\x00xy" and len(chunks[1][1]) % 4 == 0
    assert document["buffers"][0]["byteLength"] == len(chunks[1][1]) and document["nodes"][0]["name"] == "Floor"
