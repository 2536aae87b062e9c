"""A texel bake in a .glb (no bpy): the relit light as an 8-bit sRGB PNG an
unlit material shows through the lightmap's TEXCOORD, and the transfer as half-float
RGBA layers for a runtime relight, both added to what Blender's exporter wrote.

* ``srgb8(linear)``: linear light clamped to [0, 1] and encoded as 8-bit sRGB.
* ``png(rgb8)``: a PNG file of (H, W, 3) uint8 rows, top row first (numpy and zlib).
* ``layers(values, pixel_rows)``: per-texel values (T, m) spread over the lightmap's
  pixels (each pixel its own texel's, a gutter pixel its nearest covered texel's) as
  ceil(m / 4) float16 RGBA layers, rows bottom first (Blender's).
* ``add_texel_bake(document, binary, ...)``: the PNG, an image, a texture, an unlit
  material on the node's primitives and the layers' buffer views, appended to a glTF's
  JSON and BIN chunk; returns the ``texels`` block of the node's ``extras.prt``.
* ``rewrite_glb(path, edit)``: apply ``edit(document, binary)`` to a .glb in place.

Encoding, chosen by measurement (docs/texels.md; tests/blender/test_texel_export.py):
half floats move the relit light by at most 6.0e-4 of its mean, within the 1e-3 the
viewer is held to; 8 bits a coefficient over each texel's largest would halve the
bytes and move it by 2.2e-2.
"""

from __future__ import annotations

import json
import struct
import zlib
from typing import Callable

import numpy as np
import numpy.typing as npt

from . import gltf

__all__ = ["srgb8", "png", "layers", "add_texel_bake", "append_view", "rewrite_glb", "LAYOUT"]

LAYOUT = ("layer k of a bufferView holds, for every pixel of the resolution x resolution lightmap (rows bottom "
          "first: address it with (u, 1 - v) of the glTF TEXCOORD), the 4 values 4k .. 4k+3 as float16 RGBA, "
          "pixels row by row; values are m = j (grey transfer) or m = 3 j + c (RGB: coefficient j of channel c), "
          "zero past the last; a gutter pixel holds its nearest covered texel's values, so a bilinear read at a "
          "chart's edge stays on the chart")
_LINEAR = 9729  # glTF sampler filters and wrap
_LINEAR_MIPMAP_LINEAR = 9987
_CLAMP_TO_EDGE = 33071


def srgb8(linear: npt.ArrayLike) -> np.ndarray:
    """uint8 sRGB of linear light ``linear``, clamped to [0, 1] first."""
    x = np.clip(np.nan_to_num(np.asarray(linear, dtype=np.float64)), 0.0, 1.0)
    encoded = np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1.0 / 2.4) - 0.055)
    return np.round(encoded * 255.0).astype(np.uint8)


def _png_chunk(kind: bytes, payload: bytes) -> bytes:
    return struct.pack(">I", len(payload)) + kind + payload + struct.pack(">I", zlib.crc32(kind + payload))


def png(rgb8: npt.ArrayLike) -> bytes:
    """A PNG (8-bit RGB, no interlace) of ``rgb8`` (H, W, 3) uint8, row 0 at the top."""
    pixels = np.ascontiguousarray(rgb8, dtype=np.uint8)
    if pixels.ndim != 3 or pixels.shape[2] != 3:
        raise gltf.GltfError(f"a PNG takes (H, W, 3) uint8 pixels, got shape {pixels.shape}")
    height, width = pixels.shape[:2]
    rows = np.concatenate([np.zeros((height, 1), np.uint8), pixels.reshape(height, -1)], axis=1)  # filter 0
    return (b"\x89PNG\r\n\x1a\n" + _png_chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0))
            + _png_chunk(b"IDAT", zlib.compress(rows.tobytes(), 6)) + _png_chunk(b"IEND", b""))


def layers(values: npt.ArrayLike, pixel_rows: npt.ArrayLike) -> np.ndarray:
    """(L, P, 4) float16: ``values`` (T, m) at the P pixels, pixel p holding row
    ``pixel_rows[p]``, four values a layer, zero past the last."""
    v = np.asarray(values, dtype=np.float32)
    v = v.reshape(len(v), -1)
    count = -(-v.shape[1] // 4)
    padded = np.zeros((len(v), 4 * count), np.float16)
    padded[:, :v.shape[1]] = v.astype(np.float16)
    per_pixel = padded[np.asarray(pixel_rows, dtype=np.int64)]
    return np.ascontiguousarray(per_pixel.reshape(-1, count, 4).transpose(1, 0, 2))


def append_view(document: dict, binary: bytearray, data: bytes) -> int:
    """A bufferView of buffer 0 over ``data``, appended 4-byte aligned; its index."""
    binary.extend(b"\x00" * (-len(binary) % 4))
    views = document.setdefault("bufferViews", [])
    views.append({"buffer": 0, "byteOffset": len(binary), "byteLength": len(data)})
    binary.extend(data)
    return len(views) - 1


def _node(document: dict, name: str) -> dict:
    node = next((n for n in document.get("nodes", []) if n.get("name") == name and "mesh" in n), None)
    if node is None:
        raise gltf.GltfError(f"the exported file has no mesh node {name!r}")
    return node


def add_texel_bake(document: dict, binary: bytearray, node_name: str, light_png: bytes, texcoord: int,
                   resolution: int, arrays: dict) -> dict:
    """Add to ``document`` and ``binary`` (buffer 0) the light PNG, shown by a new unlit
    material on node ``node_name``'s primitives through TEXCOORD_``texcoord``, and a
    buffer view per ``arrays`` entry (name -> (L, P, 4) float16 layers). Returns the
    node's ``texels`` block for ``extras.prt``. In place."""
    node = _node(document, node_name)
    primitives = document["meshes"][node["mesh"]].get("primitives", [])
    if any(f"TEXCOORD_{texcoord}" not in p.get("attributes", {}) for p in primitives):
        raise gltf.GltfError(f"{node_name}: the exporter wrote no TEXCOORD_{texcoord} for its lightmap")
    image_view = append_view(document, binary, light_png)
    document.setdefault("images", []).append({"bufferView": image_view, "mimeType": "image/png",
                                              "name": f"{node_name} PRT light"})
    document.setdefault("samplers", []).append({"magFilter": _LINEAR, "minFilter": _LINEAR_MIPMAP_LINEAR,
                                                "wrapS": _CLAMP_TO_EDGE, "wrapT": _CLAMP_TO_EDGE})
    document.setdefault("textures", []).append({"sampler": len(document["samplers"]) - 1,
                                                "source": len(document["images"]) - 1})
    document.setdefault("materials", []).append({
        "name": f"{node_name} PRT light", "extensions": {gltf.UNLIT: {}},
        "pbrMetallicRoughness": {"baseColorTexture": {"index": len(document["textures"]) - 1, "texCoord": texcoord},
                                 "baseColorFactor": [1.0, 1.0, 1.0, 1.0], "metallicFactor": 0.0,
                                 "roughnessFactor": 1.0}})
    material = len(document["materials"]) - 1
    for primitive in primitives:
        primitive["material"] = material
    used = document.setdefault("extensionsUsed", [])
    if gltf.UNLIT not in used:
        used.append(gltf.UNLIT)
    block: dict = {"resolution": int(resolution), "texcoord": int(texcoord), "image": len(document["images"]) - 1,
                   "layout": LAYOUT}
    for name, stack in arrays.items():
        stack = np.ascontiguousarray(stack, dtype="<f2")
        block[name] = {"bufferView": append_view(document, binary, stack.tobytes()), "layers": int(stack.shape[0])}
    return block


def rewrite_glb(path: str, edit: Callable[[dict, bytearray], None]) -> None:
    """Apply ``edit(document, binary)`` to the JSON and the BIN chunk of the .glb at
    ``path`` and write both back in place (on a temporary file: ``gltf.write_atomically``)."""
    with open(path, "rb") as f:
        data = f.read()
    chunks = gltf.glb_chunks(data)
    document = json.loads(chunks[0][1])
    binary = bytearray(chunks[1][1]) if len(chunks) > 1 and chunks[1][0] == b"BIN\x00" else bytearray()
    if not document.get("buffers"):
        document["buffers"] = [{"byteLength": 0}]
    edit(document, binary)
    binary.extend(b"\x00" * (-len(binary) % 4))
    document["buffers"][0]["byteLength"] = len(binary)
    gltf.write_glb(path, document, [(b"BIN\x00", bytes(binary))])
