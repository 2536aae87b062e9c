"""The lightmap UV map of a mesh: which UV map a texel bake reads, its
per-corner coordinates, and whether it can hold a texel bake (``prt.texels.check_uv``).

The choice for ``uv_map=""``: a UV map named for lightmaps (``LIGHTMAP_NAMES``, case
aside: "Lightmap", "UVMap_Lightmap", "LightmapUV", "UV2"), else the mesh's second UV
map (the usual place for one: glTF's TEXCOORD_1, three.js's uv1), else the active one.
"""

import numpy as np

from ...prt import texels

LIGHTMAP_NAMES = ("lightmap", "uvmap_lightmap", "lightmapuv", "lightmap_uv", "uv2")
LIGHTMAP_UV = "Lightmap"  # the name bpy.ops.prt.lightmap_uv gives the UV map it makes


class LightmapError(ValueError):
    """No UV map fits; the message says what is wrong and what to do."""


def choose(mesh, name: str = ""):
    """(UV layer, why in words) for a texel bake of ``mesh``; LightmapError if none."""
    layers = mesh.uv_layers
    if name:
        layer = layers.get(name)
        if layer is None:
            raise LightmapError(f"{mesh.name} has no UV map '{name}' (it has: "
                                f"{', '.join(l.name for l in layers) or 'none'}); name one it has, or make one "
                                f"with PRT > Make Lightmap UV")
        return layer, f"UV map '{name}', as asked"
    if not len(layers):
        raise LightmapError(f"{mesh.name} has no UV map; make one with PRT > Make Lightmap UV "
                            "(bpy.ops.prt.lightmap_uv)")
    named = next((l for l in layers if l.name.lower() in LIGHTMAP_NAMES), None)
    if named is not None:
        return named, f"UV map '{named.name}', named for lightmaps"
    if len(layers) >= 2:
        return layers[1], f"UV map '{layers[1].name}', the second (no UV map is named for lightmaps)"
    return layers.active, f"UV map '{layers.active.name}', the active and only one"


def corner_uv(mesh, layer) -> np.ndarray:
    """(F, 3, 2) float64 UV of each loop triangle's corners in ``layer``."""
    mesh.calc_loop_triangles()
    loops = np.empty(len(mesh.loop_triangles) * 3, dtype=np.int64)
    mesh.loop_triangles.foreach_get("loops", loops)
    uv = np.empty(len(mesh.loops) * 2, dtype=np.float32)
    layer.uv.foreach_get("vector", uv)
    return uv.reshape(-1, 2).astype(np.float64)[loops.reshape(-1, 3)]


def problem(mesh, layer, resolution: int) -> str | None:
    """Why ``layer`` cannot hold a texel bake of ``mesh`` at ``resolution``, or None."""
    return texels.check_uv(corner_uv(mesh, layer), resolution, f"{mesh.name}'s UV map '{layer.name}'")
