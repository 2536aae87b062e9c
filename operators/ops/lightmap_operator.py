"""``bpy.ops.prt.lightmap_uv``: give each selected mesh a UV map fit for a texel bake.

Laid out by xatlas (``prt.atlas``: charts by normal and area, packed with a margin in
texels at the resolution each object gets, its texel density following its size as the
bake's does: ``texel_density``), checked with ``prt.texels.check_uv``. The map is
``Lightmap``; a ``Lightmap`` the operator made before (its record on the mesh,
unchanged since) is replaced, one the user made or edited is kept and the new map takes
another name. The UV map that renders (and is active) stays what it was. One undo step.
"""

import bpy

from ...prt import atlas
from ..data import lightmap, lightmap_layout, texel_density


class PRT_OT_lightmap_uv(bpy.types.Operator):
    """Make a UV map named Lightmap, fit for a texel bake, on each selected mesh (xatlas charts, packed tightly)"""

    bl_idname = "prt.lightmap_uv"
    bl_label = "Make Lightmap UV"
    bl_options = {"REGISTER", "UNDO"}

    resolution: bpy.props.IntProperty(
        name="Resolution", description="Texels a side the lightmap is laid out for (the largest selected "
                                       "object's; smaller ones get fewer, as the bake gives them): the margin between "
                                       "charts is in texels at this resolution",
        default=512, min=16, max=8192)
    margin: bpy.props.IntProperty(
        name="Margin", description="Empty texels between charts at Resolution (2: a gutter texel for each side, "
                                   "so filtered reads never mix two charts)", default=2, min=2, max=64)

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
        missing = atlas.missing()
        if missing:
            self.report({"ERROR"}, f"Make Lightmap UV lays maps out with xatlas, which PRT Bake bundles, but "
                                   f"{missing}: install PRT Bake's zip for this platform again (or lay out a UV map "
                                   "named Lightmap yourself: Smart UV Project, then Pack Islands with a margin)")
            return {"CANCELLED"}
        owners = {}
        for obj in context.selected_objects:
            if obj.type == "MESH":
                owners.setdefault(obj.data, obj)  # a shared mesh is laid out in its first user's shape
        sizes = texel_density.resolutions(list(owners.values()), self.resolution, context.evaluated_depsgraph_get())
        made, problems = [], []
        for mesh, owner in owners.items():
            if len(mesh.polygons) == 0:
                problems.append(f"{mesh.name} has no faces to lay out")
                continue
            side = sizes[owner.name]
            layer, kept = self._layer(mesh)
            if layer is None:
                problems.append(f"{mesh.name} has as many UV maps as Blender allows; remove one")
                continue
            lightmap_layout.lay_out(mesh, owner.matrix_world, layer, side, self.margin)
            why = lightmap.problem(mesh, layer, side)
            if why:  # never seen on the test meshes; the map stays for the user to look at
                problems.append(f"xatlas's layout of {mesh.name} does not hold a texel bake: {why}")
                continue
            lightmap.remember(mesh, layer, side, self.margin)
            made.append(f"{mesh.name} ('{layer.name}', {side} texels{kept})")
        for p in problems:
            self.report({"WARNING"}, p)
        if not made:
            self.report({"ERROR"}, "No lightmap UV map made: " + ("; ".join(problems) or "nothing selected"))
            return {"CANCELLED"}
        self.report({"INFO"}, f"Lightmap UV maps, {self.margin} texels between charts: {', '.join(sorted(made))}")
        return {"FINISHED"}

    def _layer(self, mesh):
        """(the UV map to lay out, words on a map of the user's kept): the operator's own
        earlier map emptied, else a new ``Lightmap`` (``Lightmap.001`` beside the user's);
        the active UV map stays active."""
        layers = mesh.uv_layers
        active = layers.active.name if layers.active else None
        made = lightmap.record(mesh)
        kept = ""
        if made is not None and lightmap.made_here(mesh, made["uv_map"]):
            name = made["uv_map"]
            layers.remove(layers[name])
        else:
            name = lightmap.LIGHTMAP_UV
            if name in layers:
                kept = f"; your UV map '{name}' is kept"
        layer = layers.new(name=name, do_init=False)
        if layer is None:
            return None, ""
        name = layer.name
        if active is not None and active in layers:
            layers.active = layers[active]
        return layers[name], kept  # looked up again: a new layer may move the others in memory


CLASSES = (PRT_OT_lightmap_uv,)
