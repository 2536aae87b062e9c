"""The glTF export's parts beyond Blender's exporter: shape keys' morph colours
(``export_shapes``), a texel bake's light texture and layers (``export_texels``), the
HDRI backdrop (``export_backdrop``) and how the exported meshes look in a viewer
(``export_looks``).

Above ``live/`` (the colours come from the live relight) and ``data/``, below the
operators: nothing here imports from ``ops/`` or ``viewer/``.
"""
