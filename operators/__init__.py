"""The Blender layer of PRT Bake: settings, operators, and the bpy <-> numpy glue.

Thin by design: read Blender data into arrays, call ``prt``, write arrays back.
"""

import bpy

from . import bake, export_gltf, live, preview, properties, relight

_CLASSES = bake.CLASSES + relight.CLASSES + preview.CLASSES + export_gltf.CLASSES


def register():
    properties.register()
    for cls in _CLASSES:
        bpy.utils.register_class(cls)
    live.register()
    export_gltf.register()


def unregister():
    export_gltf.unregister()
    live.unregister()
    for cls in reversed(_CLASSES):
        bpy.utils.unregister_class(cls)
    properties.unregister()
