"""Blender data to and from the plain description and arrays: meshes, the shown surface,
materials and textures, the scene's light and lamps, shape keys, texels and their
lightmap, and which objects hold a bake.

The lowest floor of the Blender layer above ``problems``: nothing here imports from
``ops/``, ``live/``, ``export/`` or ``viewer/``, and nothing here talks to Blender's event
machinery (no operator, no handler).
"""
