"""PRT Bake's user interface: the 3D View sidebar tab "PRT"."""

import bpy

from . import sidebar

_CLASSES = sidebar.CLASSES


def register():
    for cls in _CLASSES:
        bpy.utils.register_class(cls)


def unregister():
    for cls in reversed(_CLASSES):
        bpy.utils.unregister_class(cls)
