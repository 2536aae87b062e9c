"""Where Blender's own tools live inside the installed ``bpy`` module (found without
importing bpy, which is slow and starts Blender)."""

import importlib.util
import pathlib


def bpy_root() -> pathlib.Path:
    spec = importlib.util.find_spec("bpy")
    if spec is None or spec.origin is None:
        raise SystemExit("bpy is not installed in this Python; run `make venv` first")
    return pathlib.Path(spec.origin).parent


def extension_cli() -> pathlib.Path:
    """Blender's extension builder/validator, ``blender_ext.py``."""
    hits = sorted(bpy_root().glob("*/scripts/addons_core/bl_pkg/cli/blender_ext.py"))
    if not hits:
        raise SystemExit(f"Blender's extension tool (blender_ext.py) was not found under {bpy_root()}")
    return hits[-1]
