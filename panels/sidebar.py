"""The "PRT" tab of the 3D View sidebar: Lighting, Bake, Display.

Drawing only reads settings and cached figures: no projection, no file access (the
negative-light readout comes from the lighting module's cache).
"""

import bpy

from ..operators.data import lighting, shape_keys
from ..operators.live import moves as live_moves
from ..operators.live import relight as live
from ..operators.problems import Kind

# What the panel says of what a bake was baked with (``live.moves.company_problems``)
_COMPANY_WORDS = {
    Kind.MOVED: "what it was baked with moved, and this bake does not follow moves; re-bake them together",
    Kind.HIDDEN: "baked with a mesh hidden now, whose shadow stays; bake again without it",
    Kind.AMONG: "a mesh not baked with it stands among them, with no shadow; bake them together",
}


class _PRTPanel:
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "PRT"

    @staticmethod
    def _split(layout):
        layout.use_property_split = True
        layout.use_property_decorate = False
        return layout


class PRT_PT_main(_PRTPanel, bpy.types.Panel):
    bl_label = "PRT Bake"
    bl_idname = "PRT_PT_main"

    def draw(self, context):
        self.layout.label(text="Precomputed radiance transfer", icon="LIGHT_HEMI")


class PRT_PT_lighting(_PRTPanel, bpy.types.Panel):
    bl_label = "Lighting"
    bl_idname = "PRT_PT_lighting"
    bl_parent_id = "PRT_PT_main"

    def draw(self, context):
        layout = self._split(self.layout)
        settings = context.scene.prt
        layout.row().prop(settings, "light_source", expand=True)
        col = layout.column()
        col.active = settings.light_source == "IMAGE"
        col.template_ID(settings, "image", open="image.open")
        layout.operator_menu_enum("prt.bundled_hdri", "hdri", text="Blender's HDRIs", icon="WORLD")
        flat = lighting.flat_world_note(context.scene)
        if flat:
            layout.label(text=f"{flat}: pick an HDRI above", icon="INFO")
        layout.prop(settings, "strength")
        layout.prop(settings, "rotation")
        layout.prop(settings, "window")
        row = layout.row()
        row.active = settings.window != "NONE"
        row.prop(settings, "window_strength", slider=True)
        layout.prop(settings, "light_extraction")
        row = layout.row()
        row.active = settings.light_extraction == "AUTO"
        row.prop(settings, "max_lights")
        layout.prop(settings, "use_lamps")
        row = layout.row()
        row.active = settings.use_lamps
        row.prop(settings, "max_lamps")
        obj = context.active_object
        words = live.lamp_words.get(obj.name) if obj is not None and settings.use_lamps else None
        if words:
            layout.label(text=f"Lamps: {words}", icon="LIGHT_POINT")
        if obj is not None and live.known_problem(obj, (Kind.LAMP_BOUNCE,)):
            layout.label(text="Lamps' bounces estimated: re-bake to measure them", icon="INFO")
        found = lighting.cached_lights_text(context.scene)
        if found is not None:
            layout.label(text=f"Bright lights: {found or 'none'}", icon="LIGHT_SUN")
        share = lighting.cached_negative_share(context.scene)
        if share is not None:
            layout.label(text=f"Negative light: {100 * share[0]:.1f}% of the sky (min {share[1]:+.2f} x mean)",
                         icon="ERROR" if share[0] > 0.01 else "CHECKMARK")


class PRT_PT_bake(_PRTPanel, bpy.types.Panel):
    bl_label = "Bake"
    bl_idname = "PRT_PT_bake"
    bl_parent_id = "PRT_PT_main"

    def draw(self, context):
        layout = self._split(self.layout)
        settings = context.scene.prt
        layout.prop(settings, "bake_effects")
        layout.prop(settings, "bake_order")
        col = layout.column()
        col.active = settings.bake_effects != "UNSHADOWED"
        col.prop(settings, "bake_rays")
        sub = col.column()
        sub.active = settings.bake_effects in ("AUTO", "INTERREFLECTED")
        sub.prop(settings, "bake_bounces")
        col.prop(settings, "bake_occluders")
        layout.prop(settings, "bake_target")
        texels = settings.bake_target != "VERTICES"
        obj = context.active_object
        if settings.bake_target == "MESH" and obj is not None and obj.type == "MESH":
            layout.prop(obj.data.prt, "own_target", text=f"{obj.name}'s Target")
        if texels:
            col = layout.column()
            col.prop(settings, "bake_resolution")
            col.prop(settings, "bake_uv_map")
            col.prop(settings, "bake_adaptive")
            col.operator("prt.lightmap_uv", icon="UV").resolution = settings.bake_resolution
        else:
            layout.prop(settings, "bake_apply_modifiers")
            if obj is not None and obj.type == "MESH" and obj.data.shape_keys is not None:
                row = layout.row()
                row.active = settings.bake_frame_step == 0
                row.prop(settings, "bake_shape_keys")
            layout.prop(settings, "bake_frame_step")
        op = layout.operator("prt.bake", icon="RENDER_STILL")
        op.order, op.rays, op.bounces = settings.bake_order, settings.bake_rays, settings.bake_bounces
        op.effects, op.use_scene_occluders = settings.bake_effects, settings.bake_occluders
        op.apply_modifiers = settings.bake_apply_modifiers and not texels
        op.target, op.resolution, op.uv_map = settings.bake_target, settings.bake_resolution, settings.bake_uv_map
        op.adaptive, op.shape_keys = settings.bake_adaptive, settings.bake_shape_keys
        op.frame_step = settings.bake_frame_step if not texels else 0
        op.show_colours = True  # the first bake shows what it baked
        self._record(layout, context.active_object)
        self._shared(layout, context.scene, context.active_object)

    @staticmethod
    def _shared(layout, scene, obj):
        """Which objects share the active mesh (one set of colours, lit in the first one's
        frame, as the relight does) and the one click that gives each its own bake."""
        if obj is None or obj.type != "MESH":
            return
        users = [o.name for o in scene.objects if o.type == "MESH" and o.data == obj.data]
        if len(users) < 2:
            return
        box = layout.box()
        box.label(text=f"Mesh '{obj.data.name}' is shared by {len(users)} objects: one set of colours, "
                       f"lit for {users[0]}", icon="LINKED")
        settings = scene.prt
        op = box.operator("prt.bake", text="Make Single User and Bake Each", icon="DUPLICATE")
        op.order, op.rays, op.bounces = settings.bake_order, settings.bake_rays, settings.bake_bounces
        op.effects, op.use_scene_occluders = settings.bake_effects, settings.bake_occluders
        op.single_user = True

    @staticmethod
    def _record(layout, obj):
        box = layout.box()
        if obj is None or obj.type != "MESH":
            box.label(text="Select a mesh to see its bake", icon="INFO")
            return
        rec = obj.data.prt
        if not rec.is_baked:
            box.label(text=f"{obj.name}: needs a bake", icon="ERROR")
            return
        # the full hash is too slow to compute in draw(): the last relight's findings
        if len(obj.data.vertices) != rec.vertex_count or live.known_problem(obj, (Kind.STALE, Kind.MISSING_TRANSFER)):
            box.label(text=f"{obj.name}: stale, re-bake (the mesh changed)", icon="ERROR")
        elif live.known_problem(obj, (Kind.RESHAPED,)):
            box.label(text=f"{obj.name}: shows another surface than baked (modifiers, shape keys or scale); "
                           "re-bake", icon="MODIFIER")
        company = live.known_problem(obj, (Kind.MOVED, Kind.HIDDEN, Kind.AMONG))
        if company is not None:
            box.label(text=f"{obj.name}: {_COMPANY_WORDS[company.kind]}", icon="ORIENTATION_GLOBAL")
        col = box.column(align=True)
        col.label(text=f"{rec.effects}, order {rec.order}, {rec.channels} channel(s)", icon="CHECKMARK")
        for part in rec.reason.split("; "):
            col.label(text=part)
        if rec.target == "TEXELS":
            col.label(text=f"{rec.texel_count:,} texels of {rec.resolution} x {rec.resolution} in UV map "
                           f"'{rec.uv_map}', {rec.rays} rays, {rec.seconds:.2f} s, {rec.baked_at}")
            col.label(text=f"Light image: {rec.image.name if rec.image else 'missing (re-bake)'}", icon="IMAGE_DATA")
        else:
            col.label(text=f"{rec.vertex_count:,} vertices, {rec.rays} rays, {rec.seconds:.2f} s, {rec.baked_at}")
        if live_moves.followed(obj):
            col.label(text="Moves followed: the shadows between it and what it was baked with move with them",
                      icon="CON_FOLLOWPATH")
        if rec.pose:
            col.label(text=f"Baked in {rec.pose}", icon="ARMATURE_DATA")
        words = shape_keys.words(rec)
        if words:
            col.label(text=words, icon="SHAPEKEY_DATA")
        if rec.shown_vertices > rec.vertex_count:
            col.label(text=f"Baked at {rec.vertex_count:,} of {rec.shown_vertices:,} shown vertices "
                           "(Apply Modifiers bakes them all)", icon="MODIFIER")


class PRT_PT_display(_PRTPanel, bpy.types.Panel):
    bl_label = "Display"
    bl_idname = "PRT_PT_display"
    bl_parent_id = "PRT_PT_main"

    def draw(self, context):
        layout = self._split(self.layout)
        layout.prop(context.scene.prt, "exposure")
        layout.prop(context.scene.prt, "color_output")
        layout.label(text="Colours: attribute 'PRT' (linear)", icon="GROUP_VCOL")
        layout.operator("prt.preview", icon="SHADING_SOLID")
        layout.operator("prt.material", icon="MATERIAL")
        layout.operator("prt.relight", icon="FILE_REFRESH")
        export = layout.operator("prt.export_gltf", text="Export glTF (.glb)", icon="EXPORT")
        export.include_transfer = True  # from the panel, a file the viewer (and a runtime) can relight
        layout.operator("prt.view", text="View in Browser", icon="URL")


CLASSES = (PRT_PT_main, PRT_PT_lighting, PRT_PT_bake, PRT_PT_display)
