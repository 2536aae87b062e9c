"""``bpy.ops.prt.bake``: bake SH transfer for the selected meshes.

Atomic: every mesh's transfer is computed, and the lighting checked, before anything is
written; a failure leaves every mesh as it was.
"""

import time

import bpy
import numpy as np
from bpy.props import EnumProperty, IntProperty

from ..prt import transfer
from . import lighting, mesh_io
from .relight import relight_scene

EFFECTS = [
    ("AUTO", "Auto", "Simulate only what the scene calls for, and say why"),
    ("UNSHADOWED", "Cosine only", "Diffuse cosine transfer, no shadows (no rays)"),
    ("SHADOWED", "Shadows", "Cosine transfer with self-shadowing"),
    ("INTERREFLECTED", "Shadows + bounces", "Self-shadowing and diffuse interreflections"),
]


MAX_BAKE_ORDER = 30  # 900 attributes per mesh; beyond this nothing diffuse changes


class BakeInputError(ValueError):
    """The selection cannot be baked; the message says why and what to do."""


def _targets(context):
    """Unique meshes of the selection to bake, with one object each, and notes on what
    was skipped."""
    notes, chosen, seen = [], [], set()
    selected = list(getattr(context, "selected_objects", None) or context.view_layer.objects.selected)
    if not selected:
        raise BakeInputError("Nothing is selected: select the mesh objects to bake")
    for obj in selected:
        if obj.type != "MESH":
            notes.append(f"{obj.name}: skipped, a {obj.type.lower()} is not a mesh")
        elif obj.mode == "EDIT":
            raise BakeInputError(f"{obj.name} is in Edit Mode: switch to Object Mode to bake")
        elif obj.data.library is not None or getattr(obj.data, "override_library", None):
            notes.append(f"{obj.name}: skipped, its mesh is linked from a library and cannot store a bake")
        elif len(obj.data.polygons) == 0:
            notes.append(f"{obj.name}: skipped, the mesh has no faces")
        elif obj.data.name not in seen:
            seen.add(obj.data.name)
            chosen.append(obj)
    if not chosen:
        raise BakeInputError("No bakeable mesh in the selection. " + "; ".join(notes))
    return chosen, notes


def _cosine_transfer(geom, order: int) -> np.ndarray:
    out = np.zeros((geom.normals.shape[0], order * order))
    if geom.valid.any():
        out[geom.valid] = transfer.unshadowed(geom.normals[geom.valid], order)
    return out


class PRT_OT_bake(bpy.types.Operator):
    """Bake precomputed radiance transfer for the selected meshes and relight them"""

    bl_idname = "prt.bake"
    bl_label = "Bake PRT"
    bl_options = {"REGISTER", "UNDO"}

    # Soft limits only: a script passing order=0 gets a clear error, not a silent clamp.
    order: IntProperty(name="Order", default=5, soft_min=1, soft_max=12,
                       description="SH bands: 3 captures diffuse lighting well, 5-8 sharper shadows (order^2 coefficients per vertex)")
    rays: IntProperty(name="Rays", default=256, soft_min=1, soft_max=4096,
                      description="Rays per vertex for shadows and bounces")
    bounces: IntProperty(name="Bounces", default=1, soft_min=0, soft_max=8,
                         description="Most interreflection bounces to simulate")
    effects: EnumProperty(name="Effects", items=EFFECTS, default="AUTO",
                          description="Which light transport to simulate")

    def _check_settings(self):
        if not 1 <= self.order <= MAX_BAKE_ORDER:
            raise BakeInputError(f"Order must be between 1 and {MAX_BAKE_ORDER} bands, got {self.order}")
        if self.rays < 1:
            raise BakeInputError(f"Rays must be at least 1 per vertex, got {self.rays}")
        if self.bounces < 0:
            raise BakeInputError(f"Bounces must be 0 or more, got {self.bounces}")

    def execute(self, context):
        start = time.perf_counter()
        try:
            self._check_settings()
            objects, notes = _targets(context)
            lighting.scene_light(context.scene, self.order)  # fail before writing anything
        except (BakeInputError, lighting.LightingError) as err:
            self.report({"ERROR"}, str(err))
            return {"CANCELLED"}
        depsgraph = context.evaluated_depsgraph_get()
        results = []
        for obj in objects:
            geom = mesh_io.read_geometry(obj, depsgraph)
            if geom.note:
                notes.append(geom.note)
            missing = int(np.count_nonzero(~geom.valid))
            if missing:
                notes.append(f"{obj.name}: {missing} vertices have no usable normal or position; left black")
            results.append((obj, geom, _cosine_transfer(geom, self.order)))
        seconds = time.perf_counter() - start
        chosen = "cosine only"
        why = ("shadows and interreflections are not simulated yet" if self.effects != "UNSHADOWED"
               else "requested")
        for obj, geom, t in results:
            self._write(obj, geom, t, chosen, why, seconds)
        done, problems = relight_scene(context.scene, [o for o, _, _ in results])
        for n in notes + problems:
            self.report({"WARNING"}, n)
        verts = sum(len(g.valid) for _, g, _ in results)
        self.report({"INFO"}, f"Baked {len(results)} mesh(es), {verts:,} vertices, order {self.order}: "
                              f"{chosen} ({why}) in {seconds:.2f} s; relit {len(done)}")
        return {"FINISHED"}

    def _write(self, obj, geom, t, chosen, why, seconds):
        mesh = obj.data
        mesh_io.write_transfer(mesh, t)
        rec = mesh.prt
        rec.order, rec.channels, rec.rays, rec.bounces = self.order, 1, 0, 0
        rec.effects, rec.reason, rec.seed = chosen, why, 0
        rec.seconds = seconds
        rec.vertex_count = len(mesh.vertices)
        rec.geometry_hash = geom.geometry_hash
        rec.baked_at = time.strftime("%Y-%m-%dT%H:%M:%S")
        rec.summary = f"{obj.name}: {chosen}; {len(mesh.vertices):,} vertices, order {self.order}, {seconds:.2f} s"
        rec.is_baked = True


CLASSES = (PRT_OT_bake,)
