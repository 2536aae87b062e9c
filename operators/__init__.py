"""The Blender layer of PRT Bake: settings, operators, and the bpy <-> numpy glue.

Thin by design: read Blender data into arrays, call ``prt``, write arrays back. Grouped
by job, each floor importing only the floors below it: ``ops/`` (one operator a module,
``*_operator``), ``properties`` and ``shape_bake`` over ``export/`` over ``live/`` over
``data/`` over ``problems``; ``viewer/`` is imported by ``ops/`` alone
(docs/architecture.md draws who imports whom).
"""

import bpy

from . import properties
from .live import relight, viewport
from .ops import (
    bake_operator,
    export_operator,
    hdri_operator,
    lightmap_operator,
    material_operator,
    preview_operator,
    relight_operator,
    view_operator,
)

_CLASSES = (bake_operator.CLASSES + relight_operator.CLASSES + preview_operator.CLASSES + material_operator.CLASSES
            + export_operator.CLASSES + lightmap_operator.CLASSES + hdri_operator.CLASSES + view_operator.CLASSES)


def register():
    properties.register()
    for cls in _CLASSES:
        bpy.utils.register_class(cls)
    relight.register()
    export_operator.register()
    viewport.register()
    view_operator.register()


def unregister():
    view_operator.unregister()
    viewport.unregister()
    export_operator.unregister()
    relight.unregister()
    for cls in reversed(_CLASSES):
        bpy.utils.unregister_class(cls)
    properties.unregister()
