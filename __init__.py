"""PRT Bake: precomputed radiance transfer (Sloan, Kautz and Snyder 2002) for Blender.

Bakes per-vertex SH transfer into mesh attributes and relights vertex colours from an
HDRI. Importing this package is cheap: embreex is imported only when a bake needs rays.
"""

import atexit

import bpy

from . import operators, panels

_registered = False


def register():
    global _registered
    operators.register()
    panels.register()
    _registered = True
    if not bpy.app.binary_path:
        # Blender as a Python module (4.2): registered UI classes held by a SpaceType are
        # freed by a C++ destructor after Python has shut down, which crashes the process
        # at exit. Unregistering at exit, while Python is alive, avoids it.
        atexit.register(_unregister_at_exit)


def unregister():
    global _registered
    if not _registered:
        return
    _registered = False
    panels.unregister()
    operators.unregister()


def _unregister_at_exit():
    try:
        unregister()
    except RuntimeError:  # Blender already tore the classes down
        pass
