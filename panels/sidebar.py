"""The "PRT" tab of the 3D View sidebar: lighting, bake, relight."""

import bpy


class PRT_PT_main(bpy.types.Panel):
    bl_label = "PRT Bake"
    bl_idname = "PRT_PT_main"
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "PRT"

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        layout.use_property_decorate = False
        settings = context.scene.prt
        col = layout.column()
        col.prop(settings, "light_source")
        row = col.row()
        row.enabled = settings.light_source == "IMAGE"
        row.prop(settings, "image")
        col.prop(settings, "strength")
        col.prop(settings, "rotation")
        col.prop(settings, "exposure")
        layout.separator()
        layout.operator("prt.bake", icon="RENDER_STILL")
        layout.operator("prt.relight", icon="LIGHT_SUN")
        obj = context.active_object
        if obj is not None and obj.type == "MESH":
            rec = obj.data.prt
            layout.label(text=rec.summary if rec.is_baked else "Needs a bake", icon="INFO")


CLASSES = (PRT_PT_main,)
