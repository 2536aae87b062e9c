"""Per-vertex diffuse albedo from an object's materials (linear RGB in [0, 1]).

Each material slot gives a colour per face corner: the Base Color of a Principled BSDF or
the Color of a Diffuse BSDF feeding the active Material Output; where that socket is fed
by a Color Attribute / Attribute node, that attribute's values; by an Image Texture, the
texture averaged around each corner (``textures``); by anything else (a procedural
texture, a mix, another shader), Cycles' own DIFFUSE COLOR bake of the material. A
Principled BSDF's colour is weighed as Cycles' diffuse colour pass weighs it, for its
metal, transmission, specular layer and coat (``principled_inputs``, ``prt.principled``;
a material with other inputs linked, or a sheen, goes through Cycles' bake), so a metal
or glass bakes black, with a note saying why. A vertex takes the mean of its corners'. A
material without a surface shader bakes as Blender's default grey, 0.8, with a note.
While ``bpy.ops.prt.material`` shows the baked light, a slot holds a PRT material: the
albedo is the slot's own material's (``own_materials``).

``gltf_base_color``: whether glTF can hold a material's albedo as its base colour.
"""

import dataclasses
import json

import bpy
import numpy as np

from ...prt import principled
from .. import versions
from . import principled_inputs, textures
from .mesh_io import corner_vertices

DEFAULT_ALBEDO = 0.8  # Blender's default surface
KEPT = "prt_materials"  # on an object showing the PRT material: its slots' own links and materials, as JSON
BLACK = 1e-6  # a diffuse weight or colour at most this gives no diffuse light


def surface_shader(material):
    tree = material.node_tree if versions.uses_nodes(material) else None
    if tree is None:
        return None
    outputs = [n for n in tree.nodes if n.bl_idname == "ShaderNodeOutputMaterial"]
    out = next((n for n in outputs if n.is_active_output), outputs[0] if outputs else None)
    if out is None or not out.inputs["Surface"].is_linked:
        return None
    return out.inputs["Surface"].links[0].from_node


def own_materials(obj) -> list:
    """The material of each of ``obj``'s slots ([None] without slots), the slot's own one
    while the PRT material shows the baked light in it."""
    if KEPT not in obj.keys():
        return [s.material for s in obj.material_slots] or [None]
    kept = json.loads(obj[KEPT])["slots"]
    return [bpy.data.materials.get(k["material"]) if k["material"] else None for k in kept] or [None]


@dataclasses.dataclass
class _Source:
    """Where one material's albedo comes from: a constant ``color``, a colour
    ``attribute``, an image ``texture`` (each the base colour, which a Principled BSDF's
    ``bsdf`` weighs by Cycles' ``generation`` of its model), or ``cycles`` (its bake, and
    ``why``); ``note`` for the user."""

    color: np.ndarray | None = None
    attribute: str | None = None
    texture: textures.ImageTexture | None = None
    cycles: bool = False
    note: str = ""
    bsdf: principled.Principled | None = None
    generation: str = principled.CYCLES_5_3
    why: str = ""


def _layered(base: np.ndarray, source: _Source) -> np.ndarray:
    """(N, 3) diffuse albedo of base colours (N, 3): a Principled BSDF's weighed."""
    return base if source.bsdf is None else principled.diffuse_albedo(base, source.bsdf, source.generation)


def _no_diffuse_note(material, why: str) -> str:
    return (f"material '{material.name}' gives no diffuse light ({why}), so it bakes black, as Cycles' diffuse "
            "colour is; the bake holds diffuse light only (glossy reflections and refraction are a later "
            "capability)")


def _grey(note: str = "") -> _Source:
    return _Source(color=np.full(3, DEFAULT_ALBEDO), note=note)


def _principled_layers(material, shader) -> dict:
    """A Principled BSDF's weighing, as ``_Source`` fields: its ``bsdf`` and
    ``generation`` (and a ``note`` when it gives no diffuse light), or ``why`` Cycles
    must bake it."""
    reading = principled_inputs.read(shader)
    if reading.cycles:
        return {"why": reading.cycles}
    layers = {"bsdf": reading.bsdf, "generation": reading.generation}
    if principled.diffuse_weight(reading.bsdf, reading.generation).max() <= BLACK:
        layers["note"] = _no_diffuse_note(material, principled_inputs.no_diffuse(reading.bsdf))
    return layers


def _slot_albedo(material) -> _Source:
    """Where one material's albedo comes from."""
    if material is None:
        return _grey()
    shader = surface_shader(material)
    if shader is None:
        if not versions.uses_nodes(material):
            return _Source(color=np.array(material.diffuse_color[:3], dtype=np.float64))
        return _grey(f"material '{material.name}' has no surface shader; baked as grey 0.8")
    socket = {"ShaderNodeBsdfPrincipled": "Base Color", "ShaderNodeBsdfDiffuse": "Color"}.get(shader.bl_idname)
    if socket is None:
        return _Source(cycles=True)  # another shader: what Cycles' diffuse colour pass makes of it
    layers = _principled_layers(material, shader) if socket == "Base Color" else {}
    if "why" in layers:
        return _Source(cycles=True, why=layers["why"])
    color = shader.inputs[socket]
    if not color.is_linked:
        return _Source(color=np.array(color.default_value[:3], dtype=np.float64), **layers)
    src = color.links[0].from_node
    if src.bl_idname == "ShaderNodeVertexColor":
        return _Source(attribute=src.layer_name, **layers)
    if src.bl_idname == "ShaderNodeAttribute" and src.attribute_type == "GEOMETRY":
        return _Source(attribute=src.attribute_name, **layers)
    if color.links[0].from_socket.name == "Color":
        texture = textures.image_texture(src)
        if texture is not None:
            return _Source(texture=texture, **layers)
    return _Source(cycles=True)


def layers_weight(material) -> np.ndarray:
    """(3,) what the material's layers leave of its base colour for the diffuse albedo:
    a Principled BSDF's diffuse weight where the bake computes it, else 1."""
    return _layered(np.ones((1, 3)), _slot_albedo(material))[0]


def gltf_base_color(material) -> tuple[np.ndarray | None, bool, str]:
    """How a glTF material holds ``material``'s albedo as its base colour: (linear RGB
    factor, False, '') for a constant colour (a Principled BSDF's weighed as the bake
    weighs it); (its diffuse weight, True, '') for an 8-bit sRGB Image Texture on a
    Principled BSDF's Base Color (the texture Blender's exporter writes, which the factor
    multiplies); (None, False, why not) for anything else."""
    source = _slot_albedo(material)
    name = f"material '{material.name}'" if material is not None else ""
    if source.color is not None:
        return _layered(source.color[None], source)[0], False, ""
    if source.texture is not None and surface_shader(material).bl_idname == "ShaderNodeBsdfPrincipled":
        image = source.texture.image
        space = image.colorspace_settings.name
        if image.is_float or image.colorspace_settings.is_data or space != "sRGB":
            # Blender's exporter writes the file's own bytes, which glTF decodes as sRGB.
            return None, False, (f"{name} takes its Base Color from the image '{image.name}' in the colour space "
                                 f"{space}{' (float)' if image.is_float else ''}, which glTF's base colour (8-bit "
                                 "sRGB) cannot hold as it is")
        return layers_weight(material), True, ""
    if source.texture is not None:
        return None, False, f"{name} takes its texture into a Diffuse BSDF, which glTF's exporter cannot write"
    if source.attribute is not None:
        return None, False, f"{name} takes its colour from the attribute '{source.attribute}' (COLOR_0 holds the light)"
    if source.why:
        return None, False, f"{name} is a Principled BSDF whose diffuse colour only Cycles evaluates ({source.why})"
    return None, False, f"{name} makes its colour with nodes glTF cannot hold (a procedural texture, a mix, " \
                        "another shader)"


def _attribute_per_vertex(mesh, name, corner_vertex):
    """(V, 3) linear RGB of a colour attribute (POINT or CORNER) by vertex, or None."""
    attrs = mesh.color_attributes
    attr = attrs.get(name) if name else (attrs[attrs.active_color_index] if len(attrs) else None)
    if attr is None or attr.domain not in ("POINT", "CORNER"):
        return None
    values = np.empty(len(attr.data) * 4, dtype=np.float32)
    attr.data.foreach_get("color", values)
    rgb = values.reshape(-1, 4)[:, :3].astype(np.float64)
    if attr.domain == "POINT":
        return rgb
    return _corner_mean(rgb, corner_vertex, len(mesh.vertices))


def _corner_mean(values, corner_vertex, count):
    """(V, 3) mean of the corners' values (L, 3) at each vertex; DEFAULT_ALBEDO at a
    vertex no face uses."""
    hits = np.bincount(corner_vertex, minlength=count)
    total = np.stack([np.bincount(corner_vertex, weights=values[:, c], minlength=count) for c in range(3)], axis=1)
    return np.where(hits[:, None] > 0, total / np.maximum(hits, 1)[:, None], DEFAULT_ALBEDO)


def _corner_slots(mesh, slot_count):
    """(L,) material slot of each face corner, or None when every face uses slot 0."""
    index = mesh.attributes.get("material_index")
    if slot_count == 1 or index is None or index.domain != "FACE":
        return None
    face_slot = np.empty(len(mesh.polygons), dtype=np.int32)
    index.data.foreach_get("value", face_slot)
    loop_total = np.empty(len(mesh.polygons), dtype=np.int64)
    mesh.polygons.foreach_get("loop_total", loop_total)
    return np.repeat(np.clip(face_slot, 0, slot_count - 1), loop_total)


def _loop_triangle_slots(mesh, slot_count: int) -> np.ndarray:
    """(T,) material slot of each loop triangle."""
    slots = np.empty(len(mesh.loop_triangles), dtype=np.int32)
    mesh.loop_triangles.foreach_get("material_index", slots)
    return np.clip(slots, 0, slot_count - 1)


class _Cycles:
    """Cycles' bake of an object's albedo, made once, on first need."""

    def __init__(self, obj, mesh, depsgraph, paused, slots):
        self.args = (obj, depsgraph, len(mesh.vertices), paused, slots)
        self.found = None

    def values(self):
        if self.found is None:
            obj, depsgraph, count, paused, slots = self.args
            if depsgraph is None or paused is None:
                self.found = (None, "its node tree needs Cycles to evaluate, which is not available here; "
                                    "baked as grey 0.8")
            else:
                self.found = textures.cycles_albedo(obj, depsgraph, count, paused, slots)
        return self.found


def _slot_corners(source, index, mesh, slots, corner_vertex, mask, cycles) -> tuple[np.ndarray, str]:
    """(M, 3) albedo of the corners ``mask`` of slot ``index``, and a note ('' if none)."""
    if source.color is not None:
        return np.broadcast_to(_layered(source.color[None], source), (int(mask.sum()), 3)), ""
    if source.attribute is not None:
        by_vertex = _attribute_per_vertex(mesh, source.attribute, corner_vertex)
        if by_vertex is None:
            return np.full((int(mask.sum()), 3), DEFAULT_ALBEDO), (
                f"colour attribute '{source.attribute}' is missing; baked as grey 0.8")
        return _layered(by_vertex[corner_vertex[mask]], source), ""
    if source.texture is not None:
        mesh.calc_loop_triangles()
        values, note = textures.corner_albedo(mesh, source.texture, _loop_triangle_slots(mesh, len(slots)) == index)
        note = f"material '{slots[index].name}': {note}" if note else ""
        if values is None:
            return np.full((int(mask.sum()), 3), DEFAULT_ALBEDO), note
        return _layered(np.nan_to_num(values[mask], nan=DEFAULT_ALBEDO), source), note
    values, note = cycles.values()
    if values is None:
        return np.full((int(mask.sum()), 3), DEFAULT_ALBEDO), note
    values = values[corner_vertex[mask]]
    if values.max(initial=0.0) <= BLACK:
        return values, _no_diffuse_note(slots[index], "Cycles' diffuse colour pass is black on it: a metal, glass, "
                                                      "an emission or another shader that reflects no diffuse light")
    return values, ""


def corner_albedo(obj, mesh, depsgraph=None, paused=None) -> tuple[np.ndarray, set]:
    """(L, 3) albedo at each face corner of ``mesh`` (its face's material there: a
    texture read around the corner, a colour, a colour attribute, or Cycles' bake) and
    notes, unclamped. ``depsgraph`` and ``paused`` as ``vertex_albedo`` takes them."""
    corner_vertex = corner_vertices(mesh)
    slots = own_materials(obj)
    per_slot = [_slot_albedo(m) for m in slots]
    notes = {source.note for source in per_slot if source.note}
    corner_slot = _corner_slots(mesh, len(per_slot))
    if corner_slot is None:
        corner_slot = np.zeros(len(corner_vertex), dtype=np.int32)
    corner_rgb = np.empty((len(corner_vertex), 3))
    cycles = _Cycles(obj, mesh, depsgraph, paused, slots)
    for index, source in enumerate(per_slot):
        mask = corner_slot == index
        if mask.any():
            corner_rgb[mask], note = _slot_corners(source, index, mesh, slots, corner_vertex, mask, cycles)
            notes |= {note} - {""}
    return corner_rgb, notes


def clamped(albedo: np.ndarray, notes: set) -> tuple[np.ndarray, set]:
    """``albedo`` within [0, 1], with a note when it was not."""
    if albedo.min() < 0.0 or albedo.max() > 1.0:
        return albedo.clip(0.0, 1.0), notes | {"albedo outside [0, 1] was clamped (a diffuse surface cannot "
                                               "reflect more than it gets)"}
    return albedo, notes


def vertex_albedo(obj, mesh, depsgraph=None, paused=None) -> tuple[np.ndarray, list]:
    """(V, 3) albedo of ``mesh`` (``obj``'s shown surface, or its base mesh) and notes.
    ``depsgraph`` and ``paused`` (a context manager keeping the live relight out of
    temporary changes) let Cycles bake the materials it alone can evaluate."""
    corner_rgb, notes = corner_albedo(obj, mesh, depsgraph, paused)
    albedo, notes = clamped(_corner_mean(corner_rgb, corner_vertices(mesh), len(mesh.vertices)), notes)
    return albedo, [f"{obj.name}: {n}" for n in sorted(notes)]


def row_albedo(obj, mesh, corner_row: np.ndarray, rows: int, depsgraph=None, paused=None) -> tuple[np.ndarray, list]:
    """(rows, 3) albedo of the rows a bake whose shading splits keeps (``corner_row`` (L,)
    each face corner's row): the mean of each row's corners, so two materials meeting at
    an edge stay apart; notes and arguments as ``vertex_albedo``'s."""
    corner_rgb, notes = corner_albedo(obj, mesh, depsgraph, paused)
    albedo, notes = clamped(_corner_mean(np.nan_to_num(corner_rgb, nan=DEFAULT_ALBEDO), corner_row, rows), notes)
    return albedo, [f"{obj.name}: {n}" for n in sorted(notes)]


def sample_albedo(obj, mesh, loops: np.ndarray, lightmap_uv: np.ndarray, resolution: int, triangles: np.ndarray,
                  barycentric: np.ndarray, depsgraph=None, paused=None) -> tuple[np.ndarray, list]:
    """(S, 3) albedo at points of ``mesh``'s loop triangles (``triangles`` (S,) into
    ``loops`` (F, 3), ``barycentric`` (S, 3)), in [0, 1], and notes: a texel bake's. An
    Image Texture is read at each point's own UV (``textures.point_albedo``, filtered to
    the lightmap's texel: ``lightmap_uv`` at ``resolution``); any other material's corner
    albedo is blended by the barycentrics."""
    corner_rgb, notes = corner_albedo(obj, mesh, depsgraph, paused)
    albedo = np.einsum("sk,skc->sc", barycentric, np.nan_to_num(corner_rgb, nan=DEFAULT_ALBEDO)[loops[triangles]])
    per_slot = [_slot_albedo(m) for m in own_materials(obj)]
    slot_of = _loop_triangle_slots(mesh, len(per_slot))[triangles]
    for index, source in enumerate(per_slot):
        pick = np.flatnonzero(slot_of == index)
        if source.texture is None or pick.size == 0:
            continue
        values, note = textures.point_albedo(mesh, source.texture, loops, lightmap_uv, resolution, triangles[pick],
                                             barycentric[pick])
        if values is not None:
            albedo[pick] = _layered(values, source)
    albedo, notes = clamped(albedo, notes)
    return albedo, [f"{obj.name}: {n}" for n in sorted(notes)]
