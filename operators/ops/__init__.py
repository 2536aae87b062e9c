"""The classes Blender calls: one operator a module (``bpy.ops.prt.*``), each checking
what it is given, calling the floors below and reporting in ``problems``' words.

The top floor with ``operators/__init__.py``, ``properties`` and ``shape_bake``: it
imports from ``export/``, ``live/``, ``data/`` and ``viewer/``, and nothing imports it
but ``operators/__init__.py`` (which registers its classes).
"""
