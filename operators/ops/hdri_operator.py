"""``bpy.ops.prt.bundled_hdri``: light with one of the HDRIs Blender ships (its
``studiolights/world`` folder: forest, city, courtyard, interior, night, studio,
sunrise, sunset), by name, the path resolved for the user: a new scene's flat World
has nothing to turn, and these are on every machine Blender is.
"""

import os

import bpy

_items: list = []  # the enum's items, kept referenced while Blender shows them


def folder() -> str:
    """Blender's own folder of world HDRIs ('' when this Blender has none)."""
    found = bpy.utils.system_resource("DATAFILES", path=os.path.join("studiolights", "world"))
    return found if found and os.path.isdir(found) else ""


def bundled() -> dict:
    """{name: path} of the HDRIs Blender ships, by name ('forest'), sorted."""
    where = folder()
    names = sorted(f for f in os.listdir(where) if f.lower().endswith((".exr", ".hdr"))) if where else []
    return {os.path.splitext(f)[0]: os.path.join(where, f) for f in names}


def _hdri_items(self, context):
    _items[:] = [(name, name.capitalize(), path) for name, path in bundled().items()] or [
        ("NONE", "None", "This Blender ships no world HDRIs")]
    return _items


class PRT_OT_bundled_hdri(bpy.types.Operator):
    """Light with one of the HDRIs Blender ships (the PRT light source set to that image)"""

    bl_idname = "prt.bundled_hdri"
    bl_label = "Blender's HDRIs"
    bl_options = {"REGISTER", "UNDO"}
    bl_property = "hdri"

    hdri: bpy.props.EnumProperty(name="HDRI", items=_hdri_items, description="One of the HDRIs Blender ships")

    def execute(self, context):
        path = bundled().get(self.hdri)
        if path is None:
            self.report({"ERROR"}, f"Blender ships no HDRI '{self.hdri}' (looked in {folder() or 'no folder'}); "
                                   "open an image instead")
            return {"CANCELLED"}
        image = bpy.data.images.load(path, check_existing=True)
        settings = context.scene.prt
        settings.image = image
        settings.light_source = "IMAGE"
        self.report({"INFO"}, f"Lighting with Blender's {os.path.basename(path)} ({path})")
        return {"FINISHED"}


CLASSES = (PRT_OT_bundled_hdri,)
