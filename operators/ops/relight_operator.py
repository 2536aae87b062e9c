"""``bpy.ops.prt.relight``: relight every baked object with the current lighting.

The live relight itself (``live.relight_objects``) with ``verify``: every bake is read
again and fully re-checked, so a stale mesh is found even where the live path's cheap
check would not look.
"""

import bpy

from ..data import lighting
from ..live import relight as live


class PRT_OT_relight(bpy.types.Operator):
    """Relight every baked object of the scene with the current PRT lighting"""

    bl_idname = "prt.relight"
    bl_label = "Relight"
    bl_options = {"REGISTER", "UNDO"}

    def execute(self, context):
        try:
            done, problems = live.relight_objects(context.scene, verify=True)
        except lighting.LightingError as err:
            self.report({"ERROR"}, str(err))
            return {"CANCELLED"}
        if not done:
            self.report({"ERROR"}, "; ".join(map(str, problems)) or "Nothing to relight: bake PRT on a mesh first")
            return {"CANCELLED"}
        for p in problems:
            self.report({"WARNING"}, str(p))
        self.report({"INFO"}, f"Relit {len(done)} object(s): {', '.join(done)}")
        return {"FINISHED"}


CLASSES = (PRT_OT_relight,)
