"""``bpy.ops.prt.preview``: show the baked colours unlit in the 3D views, and back
(``viewport``: the shading kept and put back)."""

import bpy

from ..live import viewport


class PRT_OT_preview(bpy.types.Operator):
    """Show the baked PRT colours unlit in the 3D views (again: put the previous shading back)"""

    bl_idname = "prt.preview"
    bl_label = "Preview in Viewport"
    bl_options = {"REGISTER"}

    @classmethod
    def poll(cls, context):
        if not any(True for _ in viewport.views(context)):
            cls.poll_message_set("No 3D view to show the colours in")
            return False
        return True

    def execute(self, context):
        shown = list(viewport.views(context))
        restoring = viewport.showing(shown)
        if restoring:
            viewport.restore(shown)
        else:
            viewport.show(shown)
        self.report({"INFO"}, "Previous shading restored" if restoring else "Showing the PRT colours, unlit")
        return {"FINISHED"}


CLASSES = (PRT_OT_preview,)
