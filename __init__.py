"""PRT Bake: precomputed radiance transfer (Sloan, Kautz and Snyder 2002) for Blender.

Bakes per-vertex SH transfer into mesh attributes and relights vertex colours from an
HDRI. Importing this package is cheap: embreex is imported only when a bake needs rays.
"""

from . import operators, panels


def register():
    operators.register()
    panels.register()


def unregister():
    panels.unregister()
    operators.unregister()
