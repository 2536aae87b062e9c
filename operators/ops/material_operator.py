"""``bpy.ops.prt.material``: show the baked light in Material Preview, Rendered, Eevee
and Cycles, and back.

For each selected baked object (every baked one when none is), each material slot gets,
linked to the object (the mesh and its other users keep theirs), a PRT material made
from the slot's own: RADIANCE colours as an emission of the ``PRT`` attribute (a texel
bake: of its light image through its lightmap UV map); LIGHT
colours (``Scene.prt.color_output``) as ``PRT`` times the material's Base Color, texture
included (and the share of it a Principled BSDF's layers leave diffuse, as the bake
weighed it), so the texture shows at its own resolution under the baked light. Which
materials the slots had is kept on the object (``Object["prt_materials"]``), so running
the operator again, now or after the file is saved and opened, puts them back exactly
and removes the PRT materials it made.
"""

import json

import bpy
import numpy as np

from .. import versions
from ..data import materials
from ..data.baked import baked_objects, object_mode_poll

KEPT = materials.KEPT  # on the object: its slots' own links and materials, as JSON
COLOR = "PRT"


def _emission_tree(mat):
    """A material's tree emptied but for an Emission into the output: (tree, emission)."""
    versions.use_nodes(mat)
    tree = mat.node_tree
    out = next((n for n in tree.nodes if n.bl_idname == "ShaderNodeOutputMaterial" and n.is_active_output), None)
    if out is None:
        out = tree.nodes.new("ShaderNodeOutputMaterial")
    emission = tree.nodes.new("ShaderNodeEmission")
    emission.inputs["Strength"].default_value = 1.0
    tree.links.new(emission.outputs["Emission"], out.inputs["Surface"])
    return tree, emission


def _base_color_socket(mat):
    """The socket feeding the material's Base Color (Principled) or Color (Diffuse), or
    the unlinked socket itself (its value is the colour), or None."""
    shader = materials.surface_shader(mat) if mat is not None else None
    if shader is None:
        return None
    name = {"ShaderNodeBsdfPrincipled": "Base Color", "ShaderNodeBsdfDiffuse": "Color"}.get(shader.bl_idname)
    return shader.inputs[name] if name else None


def _light_socket(tree, mesh):
    """The node output that holds the baked light: the ``PRT`` colour attribute, or for a
    texel bake its light image read through its lightmap UV map (linear, edges extended,
    so a read at a chart's rim stays in its gutter)."""
    rec = mesh.prt if mesh is not None else None
    if rec is None or rec.target != "TEXELS" or rec.image is None:
        attribute = tree.nodes.new("ShaderNodeAttribute")
        attribute.attribute_name = COLOR
        return attribute.outputs["Color"]
    texture = tree.nodes.new("ShaderNodeTexImage")
    texture.image, texture.interpolation, texture.extension = rec.image, "Linear", "EXTEND"
    uv = tree.nodes.new("ShaderNodeUVMap")
    uv.uv_map = rec.uv_map
    tree.links.new(uv.outputs["UV"], texture.inputs["Vector"])
    tree.nodes.active = texture  # what Solid mode's Texture colour shows
    return texture.outputs["Color"]


def prt_material(source, mode: str, mesh=None):
    """A new PRT material for the slot material ``source`` (None: none): the baked light
    of ``mesh`` (its ``PRT`` colours, or a texel bake's light image) as emitted light,
    times the source's base colour in LIGHT mode."""
    mat = source.copy() if (source is not None and mode == "LIGHT") else bpy.data.materials.new("PRT")
    mat.name = f"PRT {mode.title()}: {source.name if source is not None else 'no material'}"
    base = _base_color_socket(mat) if mode == "LIGHT" else None
    tree, emission = _emission_tree(mat)
    light = _light_socket(tree, mesh)
    if mode != "LIGHT":
        tree.links.new(light, emission.inputs["Color"])
        return mat
    multiply = tree.nodes.new("ShaderNodeMix")
    multiply.data_type, multiply.blend_type = "RGBA", "MULTIPLY"
    multiply.inputs["Factor"].default_value = 1.0
    tree.links.new(light, multiply.inputs[6])
    if base is None:
        multiply.inputs[7].default_value = (materials.DEFAULT_ALBEDO,) * 3 + (1.0,)
    elif base.is_linked:
        tree.links.new(base.links[0].from_socket, multiply.inputs[7])
    else:
        multiply.inputs[7].default_value = tuple(base.default_value)
    weight = materials.layers_weight(source)
    if not np.all(weight == 1.0):  # the share of the base colour a Principled BSDF's layers leave diffuse
        layered = tree.nodes.new("ShaderNodeMix")
        layered.data_type, layered.blend_type = "RGBA", "MULTIPLY"
        layered.inputs["Factor"].default_value = 1.0
        tree.links.new(multiply.outputs[2], layered.inputs[6])
        layered.inputs[7].default_value = (*weight, 1.0)
        multiply = layered
    tree.links.new(multiply.outputs[2], emission.inputs["Color"])
    return mat


def _apply(obj, mode: str) -> None:
    kept = [{"link": s.link, "material": s.material.name if s.material else ""} for s in obj.material_slots]
    added = not obj.material_slots
    if added:  # nothing to show it with: one slot, removed again on the way back
        obj.data.materials.append(None)
    obj[KEPT] = json.dumps({"slots": kept, "added": added, "mode": mode})
    for slot in obj.material_slots:
        own = slot.material
        slot.link = "OBJECT"
        slot.material = prt_material(own, mode, obj.data)


def _restore(obj) -> None:
    record = json.loads(obj[KEPT])
    made = [s.material for s in obj.material_slots if s.material is not None]
    kept_slots = record["slots"] or [{"link": "DATA", "material": ""}]  # the slot it added: emptied, then gone
    for slot, kept in zip(obj.material_slots, kept_slots, strict=False):
        slot.link = "OBJECT"
        slot.material = None
        slot.link = kept["link"]
        slot.material = bpy.data.materials.get(kept["material"]) if kept["material"] else None
    if record["added"] and len(obj.material_slots) == 1 and obj.material_slots[0].material is None:
        # Mesh.materials.pop leaves the object's slot: the operator removes both.
        with bpy.context.temp_override(object=obj, active_object=obj):
            obj.active_material_index = 0
            bpy.ops.object.material_slot_remove()
    del obj[KEPT]
    for mat in made:
        if mat.users == 0 and mat.name.startswith("PRT "):
            bpy.data.materials.remove(mat)


class PRT_OT_material(bpy.types.Operator):
    """Show the baked PRT light in Material Preview, Rendered, Eevee and Cycles (again: put the objects' own
    materials back)"""

    bl_idname = "prt.material"
    bl_label = "Show in Renders"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        return object_mode_poll(cls, context, "set up the PRT material")

    def execute(self, context):
        chosen = [o for o in context.selected_objects if o.type == "MESH" and o.data.prt.is_baked]
        objects = chosen or baked_objects(context.scene)
        if not objects:
            self.report({"ERROR"}, "Nothing baked: bake PRT on a mesh first")
            return {"CANCELLED"}
        linked = [o.name for o in objects if o.library is not None]
        if linked:
            self.report({"ERROR"}, f"{', '.join(linked)}: linked from a library; make them local first")
            return {"CANCELLED"}
        mode = context.scene.prt.color_output
        if all(KEPT in o.keys() for o in objects):
            for obj in objects:
                _restore(obj)
            self.report({"INFO"}, f"Put back the own materials of {len(objects)} object(s)")
        else:
            for obj in objects:
                if KEPT not in obj.keys():
                    _apply(obj, mode)
            self.report({"INFO"}, f"{len(objects)} object(s) show the baked {mode.lower()} in renders "
                                  "(run again to put their materials back)")
        return {"FINISHED"}


CLASSES = (PRT_OT_material,)
