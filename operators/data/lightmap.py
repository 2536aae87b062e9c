"""The lightmap UV map of a mesh: which UV map a texel bake reads, its
per-corner coordinates, and whether it can hold a texel bake (``prt.texels.check_uv``).

The choice for ``uv_map=""``: the UV map PRT > Make Lightmap UV made (its record on the
mesh, ``MADE``), else a UV map named for lightmaps (``LIGHTMAP_NAMES``, case aside:
"Lightmap", "UVMap_Lightmap", "LightmapUV", "UV2"), else the mesh's second UV map (the
usual place for one: glTF's TEXCOORD_1, three.js's uv1), else the active one.

The record (``MADE``, a mesh ID property, hidden: ``_`` first) holds the UV map's name,
the resolution and margin it was laid out for and a fingerprint of its coordinates, so
the operator replaces only a map it made and nobody changed since, and a bake at another
resolution can say what the map was made for.
"""

import hashlib

import numpy as np

from ...prt import texels

LIGHTMAP_NAMES = ("lightmap", "uvmap_lightmap", "lightmapuv", "lightmap_uv", "uv2")
LIGHTMAP_UV = "Lightmap"  # the name bpy.ops.prt.lightmap_uv gives the UV map it makes
MADE = "_prt_lightmap"  # mesh ID property: the record of the UV map bpy.ops.prt.lightmap_uv made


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
    made = record(mesh)
    if made is not None and made["uv_map"] in layers:
        return layers[made["uv_map"]], (f"UV map '{made['uv_map']}', made by PRT > Make Lightmap UV for "
                                        f"{made['resolution']} texels")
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


def fingerprint(mesh, layer) -> str:
    """A digest of ``layer``'s coordinates (every corner's, float32): changes with any edit."""
    uv = np.empty(len(mesh.loops) * 2, dtype=np.float32)
    layer.uv.foreach_get("vector", uv)
    return hashlib.sha256(uv.tobytes()).hexdigest()[:32]


def remember(mesh, layer, resolution: int, margin: int) -> None:
    """Record on ``mesh`` that ``layer`` is the lightmap Make Lightmap UV laid out for
    ``resolution`` texels a side with ``margin`` texels between charts."""
    mesh[MADE] = {"uv_map": layer.name, "resolution": int(resolution), "margin": int(margin),
                  "fingerprint": fingerprint(mesh, layer)}


def record(mesh) -> dict | None:
    """The record of the lightmap Make Lightmap UV made on ``mesh`` (uv_map, resolution,
    margin, fingerprint), or None if it made none."""
    made = mesh.get(MADE)
    return None if made is None else {k: made[k] for k in ("uv_map", "resolution", "margin", "fingerprint")}


def made_here(mesh, name: str) -> bool:
    """Whether the UV map ``name`` of ``mesh`` is the one Make Lightmap UV made, unchanged."""
    made = record(mesh)
    layer = mesh.uv_layers.get(name)
    return made is not None and layer is not None and made["uv_map"] == name and \
        made["fingerprint"] == fingerprint(mesh, layer)


def problem(mesh, layer, resolution: int, recorded_on=None) -> str | None:
    """Why ``layer`` cannot hold a texel bake of ``mesh`` at ``resolution``, or None; for a
    map Make Lightmap UV made (its record on ``recorded_on``, else ``mesh``: the record
    lives on the original mesh, the layer may be the evaluated one's) for another
    resolution, the sentence says which too."""
    made = record(recorded_on if recorded_on is not None else mesh)
    fix = texels.make_lightmap_fix(resolution)
    if made is not None and made["uv_map"] == layer.name and made["resolution"] != resolution:
        fix = f"it was laid out for {made['resolution']} texels: {fix}, or bake at {made['resolution']}"
    return texels.check_uv(corner_uv(mesh, layer), resolution, f"{mesh.name}'s UV map '{layer.name}'", fix)
