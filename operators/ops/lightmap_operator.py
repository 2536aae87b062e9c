"""``bpy.ops.prt.lightmap_uv``: give each selected mesh a UV map fit for a texel bake.

A UV map named ``Lightmap`` (made if missing, replaced if there) laid out by Blender's
own Lightmap Pack, every face in a chart of its own with a margin, checked with
``prt.texels.check_uv`` at ``resolution``. The UV map that renders (and is active) stays
what it was. One undo step.
"""

import bpy

from ..data import lightmap


class PRT_OT_lightmap_uv(bpy.types.Operator):
    """Make a UV map named Lightmap, fit for a texel bake, on each selected mesh (Lightmap Pack)"""

    bl_idname = "prt.lightmap_uv"
    bl_label = "Make Lightmap UV"
    bl_options = {"REGISTER", "UNDO"}

    resolution: bpy.props.IntProperty(
        name="Resolution", description="Texels per side the lightmap is laid out for: the margin between charts "
                                       "is sized to leave empty texels between them at this resolution",
        default=512, min=16, max=8192)
    margin: bpy.props.FloatProperty(
        name="Margin", description="Space between charts, in texels at Resolution (at least 2: a gutter texel "
                                   "for each side)", default=3.0, min=2.0, max=64.0)

    @classmethod
    def poll(cls, context):
        if context.mode != "OBJECT":
            cls.poll_message_set("Switch to Object Mode")
            return False
        if not any(o.type == "MESH" for o in context.selected_objects):
            cls.poll_message_set("Select a mesh")
            return False
        return True

    def execute(self, context):
        meshes = {o.data for o in context.selected_objects if o.type == "MESH"}
        made, problems = [], []
        for mesh in meshes:
            if len(mesh.polygons) == 0:
                problems.append(f"{mesh.name} has no faces to lay out")
                continue
            self._pack(context, mesh)
            why = lightmap.problem(mesh, mesh.uv_layers[lightmap.LIGHTMAP_UV], self.resolution)
            (problems.append(why) if why else made.append(mesh.name))
        for p in problems:
            self.report({"WARNING"}, p)
        if not made:
            self.report({"ERROR"}, "No lightmap UV map made: " + ("; ".join(problems) or "nothing selected"))
            return {"CANCELLED"}
        self.report({"INFO"}, f"UV map '{lightmap.LIGHTMAP_UV}' ({self.resolution} texels a side) on: "
                              f"{', '.join(sorted(made))}")
        return {"FINISHED"}

    def _pack(self, context, mesh):
        """Lightmap Pack into a fresh 'Lightmap' UV map, then the previous active one back."""
        layers = mesh.uv_layers
        active = layers.active.name if layers.active else None
        old = layers.get(lightmap.LIGHTMAP_UV)
        if old is not None:
            layers.remove(old)
        layer = layers.new(name=lightmap.LIGHTMAP_UV, do_init=False)
        layers.active = layer
        owner = next(o for o in context.selected_objects if o.type == "MESH" and o.data == mesh)
        with context.temp_override(active_object=owner, object=owner, selected_editable_objects=[owner],
                                   selected_objects=[owner]):
            # Lightmap Pack's Margin is 100 / (the pack's width over the margin): margin
            # texels of resolution is 100 * margin / resolution (at most 1, its limit).
            bpy.ops.uv.lightmap_pack(PREF_CONTEXT="ALL_FACES", PREF_PACK_IN_ONE=False, PREF_NEW_UVLAYER=False,
                                     PREF_BOX_DIV=12,
                                     PREF_MARGIN_DIV=min(1.0, max(0.001, 100.0 * self.margin / self.resolution)))
        if active is not None and active in layers:
            layers.active = layers[active]


CLASSES = (PRT_OT_lightmap_uv,)
