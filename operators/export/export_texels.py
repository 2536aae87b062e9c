"""A texel bake's part of the glTF export: its relit light as an 8-bit sRGB
PNG that an unlit material shows through the lightmap's TEXCOORD (so any glTF viewer
shows the bake), and, with the transfer, the transfer, its bounced part, the albedo and
the normals as float16 layers in buffer views (``prt.gltf_texels``), named in the node's
``extras.prt.texels``. The light is the radiance (the light leaving the surface) in
either Colours mode: glTF's core material cannot multiply a texture by a lightmap.
"""

import dataclasses

import numpy as np

from ...prt import gltf, gltf_texels
from ..data import texel_io
from ..live import relight as live


class TexelExportError(gltf.GltfError):
    """A texel bake cannot be exported as it is; the message says why and what to do."""


@dataclasses.dataclass
class TexelExport:
    """What the export adds to the .glb for one texel-baked object."""

    name: str
    png: bytes
    texcoord: int
    resolution: int
    arrays: dict  # name -> (L, P, 4) float16 layers; empty without the transfer


def _texcoord(mesh) -> int:
    """The glTF TEXCOORD index of the bake's lightmap: Blender's exporter writes every UV
    map, in order."""
    names = [layer.name for layer in mesh.uv_layers]
    if mesh.prt.uv_map not in names:
        raise TexelExportError(f"{mesh.name}: its lightmap UV map '{mesh.prt.uv_map}' is gone; re-bake")
    return names.index(mesh.prt.uv_map)


def prepare(obj, light, exposure: float, include_transfer: bool) -> TexelExport:
    """The PNG and layers of ``obj``'s texel bake under ``light`` (a SceneLight) and
    ``exposure``, made with the live relight's own colours. TexelExportError if its
    bake cannot be read."""
    mesh = obj.data
    rec = mesh.prt
    rgb, problem = live.object_colors(obj, light, exposure, light_only=False)
    if rgb is None:
        raise TexelExportError(str(problem))
    try:
        rows = texel_io.read(mesh, "pixel_row", rec.resolution ** 2)
    except KeyError as missing:
        raise TexelExportError(f"{obj.name}: its texel array {missing} is missing; re-bake") from missing
    image = rgb.reshape(rec.resolution, rec.resolution, 3)[::-1]  # a PNG's first row is the top
    arrays = _arrays(mesh, rows) if include_transfer else {}
    return TexelExport(obj.name, gltf_texels.png(gltf_texels.srgb8(image)), _texcoord(mesh), rec.resolution, arrays)


def _arrays(mesh, rows: np.ndarray) -> dict:
    rec = mesh.prt
    count = rec.texel_count
    transfer = texel_io.read(mesh, "transfer", count, rec.order, rec.channels).reshape(count, -1)
    arrays = {"transfer": gltf_texels.layers(transfer, rows)}
    if rec.bounces and texel_io.has(mesh, "bounced"):
        bounced = texel_io.read(mesh, "bounced", count, rec.order, rec.channels).reshape(count, -1)
        arrays["bounced"] = gltf_texels.layers(bounced, rows)
    surface = np.concatenate([texel_io.read(mesh, "albedo", count), texel_io.read(mesh, "normal", count)], axis=1)
    arrays["albedo_normal"] = gltf_texels.layers(surface, rows)
    return arrays


def add_to(document: dict, binary: bytearray, exports) -> None:
    """Every texel export into the exported glTF's JSON and BIN chunk, its block in its
    node's ``extras.prt.texels`` (when the extras were written). In place."""
    for export in exports:
        block = gltf_texels.add_texel_bake(document, binary, export.name, export.png, export.texcoord,
                                           export.resolution, export.arrays)
        node = next(n for n in document["nodes"] if n.get("name") == export.name and "mesh" in n)
        prt = node.get("extras", {}).get(gltf.EXTRAS_KEY)
        if isinstance(prt, dict):
            prt["texels"] = block


def missing(document: dict, export: TexelExport, include_transfer: bool) -> str:
    """What the written ``document`` lacks of ``export`` ('' if nothing)."""
    node = next((n for n in document.get("nodes", []) if n.get("name") == export.name and "mesh" in n), None)
    if node is None:
        return f"the mesh of {export.name}"
    for primitive in document["meshes"][node["mesh"]].get("primitives", []):
        material = document.get("materials", [])[primitive.get("material", -1)] if "material" in primitive else {}
        texture = material.get("pbrMetallicRoughness", {}).get("baseColorTexture", {})
        if texture.get("texCoord") != export.texcoord:
            return f"the light texture of {export.name}"
    if include_transfer:
        block = node.get("extras", {}).get(gltf.EXTRAS_KEY, {}).get("texels") or {}
        if any(name not in block for name in export.arrays):
            return f"the texel transfer of {export.name}"
    return ""


def temporary_without_arrays(mesh, undo) -> None:
    """Take the texel arrays off ``mesh`` for the exporter (it would write them as JSON
    extras); ``undo`` (an ExitStack) puts them back."""
    taken = texel_io.take_all(mesh)
    undo.callback(texel_io.put_all, mesh, taken)
