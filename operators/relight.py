"""Relight baked meshes: turn the world light into each object's frame, one matrix
product, one ``foreach_set``."""

import bpy
import numpy as np

from ..prt import frames, relight
from . import lighting, mesh_io


def baked_objects(scene):
    """Objects of ``scene`` whose mesh holds a PRT bake."""
    return [o for o in scene.objects if o.type == "MESH" and o.data.prt.is_baked]


def write_problem(obj):
    """Why ``obj``'s mesh cannot take new colours now ('' if it can)."""
    mesh = obj.data
    if mesh.is_editmode:
        return f"{obj.name}: in Edit Mode; switch to Object Mode to relight it"
    if mesh.library is not None or getattr(mesh, "override_library", None):
        return f"{obj.name}: its mesh is linked from a library and cannot be written"
    return mesh_io.color_target_problem(mesh)


def stale_reason(obj):
    """Why ``obj``'s bake no longer fits its mesh, or '' if it still does."""
    rec = obj.data.prt
    if len(obj.data.vertices) != rec.vertex_count:
        return f"{obj.name}: the mesh has {len(obj.data.vertices)} vertices but was baked with {rec.vertex_count}; re-bake"
    if mesh_io.geometry_hash(obj.data) != rec.geometry_hash:
        return f"{obj.name}: the mesh was edited since its bake; re-bake"
    return ""


def colors_from_transfer(obj, transfer: np.ndarray, light_world: np.ndarray, exposure: float) -> np.ndarray:
    """Linear RGB (V, 3) float32 of ``obj`` with transfer (V, n2[, 3]) in its frame,
    under world-space light (n2 or more, 3). ValueError if the object's matrix is
    singular."""
    n2 = transfer.shape[1]
    local = relight.light_in_local_frame(light_world[:n2], frames.rotation_part(obj.matrix_world))
    rgb = relight.radiance(transfer, local.astype(np.float32))
    rgb *= np.float32(2.0 ** exposure)
    return rgb


def relight_scene(scene, objects=None) -> tuple[list, list]:
    """Relight ``objects`` (default: every baked object of the scene), re-checking each
    bake in full: the live path (``live.relight_objects``) with ``verify``. Returns
    (names relit, problems). Raises lighting.LightingError when the lighting itself
    cannot be read."""
    from . import live  # live imports this module's helpers

    return live.relight_objects(scene, objects, verify=True)


class PRT_OT_relight(bpy.types.Operator):
    """Relight every baked object of the scene with the current PRT lighting"""

    bl_idname = "prt.relight"
    bl_label = "Relight"
    bl_options = {"REGISTER", "UNDO"}

    def execute(self, context):
        try:
            done, problems = relight_scene(context.scene)
        except lighting.LightingError as err:
            self.report({"ERROR"}, str(err))
            return {"CANCELLED"}
        if not done:
            self.report({"ERROR"}, "; ".join(problems) or "Nothing to relight: bake PRT on a mesh first")
            return {"CANCELLED"}
        for p in problems:
            self.report({"WARNING"}, p)
        self.report({"INFO"}, f"Relit {len(done)} object(s): {', '.join(done)}")
        return {"FINISHED"}


CLASSES = (PRT_OT_relight,)
