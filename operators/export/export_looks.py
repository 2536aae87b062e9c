"""How the exported meshes look in a glTF viewer: which colours COLOR_0 holds and which
base colour multiplies them, unlit (``prt.gltf.show_unlit``).

``Scene.prt.color_output`` RADIANCE: COLOR_0 is the radiance, the base colour white, no
material of the user's is written. LIGHT: COLOR_0 is the light arriving and each mesh
keeps its own materials' base colour (a Principled BSDF's Image Texture, written by
Blender's exporter, or a constant colour), so a viewer shows texture x light at the
texture's own resolution. A mesh whose albedo glTF cannot hold as a base colour (a
procedural texture, a colour attribute, a Diffuse BSDF's texture) is written as its
radiance on white instead, and the export says so. While ``bpy.ops.prt.material`` shows
the baked light, the slots' own materials are written (``temporary_own_materials``).
"""

import dataclasses
import json

import bpy

from ...prt import gltf
from ..data import materials


@dataclasses.dataclass
class Plan:
    """``light_only[mesh name]``: whether that mesh's COLOR_0 is the light arriving;
    ``looks`` for ``prt.gltf.show_unlit``; ``textured[object name]``: its materials
    whose texture the file must carry; ``export_materials`` for Blender's exporter."""

    light_only: dict
    looks: gltf.Looks
    textured: dict
    export_materials: str
    notes: list


def _why_not(obj) -> tuple[dict, set, str]:
    """(material name -> RGB factor, textured material names, why glTF cannot hold
    ``obj``'s albedo as its base colour, '' if it can)."""
    factors, textured = {}, set()
    for material in materials.own_materials(obj):
        rgb, is_texture, why = materials.gltf_base_color(material)
        if why:
            return {}, set(), why
        if material is not None:
            factors[material.name] = tuple(float(c) for c in rgb)
            textured |= {material.name} if is_texture else set()
    return factors, textured, ""


def plan(objects, mode: str) -> Plan:
    """What each of ``objects`` (baked meshes) is written as, for ``mode`` (RADIANCE or
    LIGHT)."""
    if mode != "LIGHT":
        return Plan({o.data.name: False for o in objects}, gltf.Looks(frozenset(o.name for o in objects)),
                    {}, "NONE", [])
    factors, textured, radiance_meshes, notes = {}, {}, set(), []
    for obj in objects:
        own, with_texture, why = _why_not(obj)
        if why:
            radiance_meshes.add(obj.data.name)
            notes.append(f"{obj.name}: {why}; its COLOR_0 is the radiance (light x albedo), on a white base colour")
        factors.update(own)
        textured[obj.name] = with_texture
    radiance = frozenset(o.name for o in objects if o.data.name in radiance_meshes)
    looks = gltf.Looks(radiance, factors, (materials.DEFAULT_ALBEDO,) * 3)
    return Plan({o.data.name: o.data.name not in radiance_meshes for o in objects}, looks,
                {name: names for name, names in textured.items() if name not in radiance}, "EXPORT", notes)


def _set_slots(obj, states) -> None:
    for slot, (link, material) in zip(obj.material_slots, states, strict=False):
        slot.link = "OBJECT"
        slot.material = None
        slot.link = link
        slot.material = material


def temporary_own_materials(obj, undo) -> None:
    """While the PRT material shows in ``obj``'s slots, put its own materials in them
    for the exporter; ``undo`` (an ExitStack) puts the PRT ones back."""
    if materials.KEPT not in obj.keys():
        return
    undo.callback(_set_slots, obj, [(s.link, s.material) for s in obj.material_slots])
    kept = json.loads(obj[materials.KEPT])["slots"] or [{"link": "DATA", "material": ""}]
    _set_slots(obj, [(k["link"], bpy.data.materials.get(k["material"]) if k["material"] else None) for k in kept])


def base_colors_problem(document: dict, the_plan: Plan, objects) -> str:
    """What the written ``document`` lacks to show ``objects`` as planned ('' if nothing)."""
    for obj in objects:
        lacking = gltf.unlit_problem(document, obj.name, the_plan.textured.get(obj.name, set()))
        if lacking:
            return lacking
    return ""


def looks_note(the_plan: Plan) -> str:
    """The report's words for what a glTF viewer shows."""
    if the_plan.export_materials == "NONE":
        return "unlit: viewers show COLOR_0, the radiance"
    return "unlit: viewers show COLOR_0, the light, times each material's base colour (texture)"

