"""Relight baked meshes: turn the world light into each object's frame, one matrix
product, one ``foreach_set``."""

import bpy
import numpy as np

from ..prt import frames, relight, sh
from . import lighting, mesh_io


def baked_objects(scene):
    """Objects of ``scene`` whose mesh holds a PRT bake."""
    return [o for o in scene.objects if o.type == "MESH" and o.data.prt.is_baked]


def stale_reason(obj):
    """Why ``obj``'s bake no longer fits its mesh, or '' if it still does."""
    rec = obj.data.prt
    if len(obj.data.vertices) != rec.vertex_count:
        return f"{obj.name}: the mesh has {len(obj.data.vertices)} vertices but was baked with {rec.vertex_count}; re-bake"
    if mesh_io.geometry_hash(obj.data) != rec.geometry_hash:
        return f"{obj.name}: the mesh was edited since its bake; re-bake"
    return ""


def relit_colors(obj, light_world: np.ndarray, exposure: float) -> np.ndarray:
    """Linear RGB (V, 3) float32 of a baked object under world-space light (n2+, 3)."""
    rec = obj.data.prt
    transfer = mesh_io.read_transfer(obj.data, rec.order, rec.channels)
    n2 = rec.order * rec.order
    local = relight.light_in_local_frame(light_world[:n2], frames.rotation_part(obj.matrix_world))
    rgb = relight.radiance(transfer, local.astype(np.float32))
    rgb *= np.float32(2.0 ** exposure)
    return rgb


def relight_scene(scene, objects=None) -> tuple[list, list]:
    """Relight ``objects`` (default: every baked object of the scene). Returns (names
    relit, problems); a stale or damaged bake is skipped, the others still relight.
    Raises lighting.LightingError when the lighting itself cannot be read."""
    objects = baked_objects(scene) if objects is None else objects
    if not objects:
        return [], []
    order = max(o.data.prt.order for o in objects)
    light, _ = lighting.scene_light(scene, order)
    done, problems = [], []
    for obj in objects:
        why = stale_reason(obj)
        if why:
            problems.append(why)
            continue
        try:
            rgb = relit_colors(obj, light, scene.prt.exposure)
        except KeyError as missing:
            problems.append(f"{obj.name}: transfer attribute {missing} is missing; re-bake")
            continue
        mesh_io.write_colors(obj.data, rgb)
        done.append(obj.name)
    return done, problems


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
