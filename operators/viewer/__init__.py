"""The local server that shows an exported .glb in the system's browser, with the
viewer bundled in the extension (``viewer_server``).

Imported only by the operators (``ops/``); it imports nothing of the Blender layer.
"""
