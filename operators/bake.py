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
from .relight import colors_from_transfer, write_problem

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
    was skipped. Raises BakeInputError when nothing can be baked."""
    notes, chosen, seen = [], [], {}
    selected = list(getattr(context, "selected_objects", None) or context.view_layer.objects.selected)
    if not selected:
        raise BakeInputError("Nothing is selected: select the mesh objects to bake")
    for obj in selected:
        if obj.type != "MESH":
            notes.append(f"{obj.name}: skipped, a {obj.type.lower()} is not a mesh")
            continue
        if obj.data.is_editmode:
            raise BakeInputError(f"{obj.name}'s mesh is in Edit Mode: switch to Object Mode to bake")
        key = obj.data.as_pointer()
        if key in seen:
            notes.append(f"{obj.name}: shares its mesh with {seen[key]}, baked once in {seen[key]}'s frame")
            continue
        why = write_problem(obj)
        if why:
            notes.append(f"{why}; skipped")
        elif len(obj.data.polygons) == 0:
            notes.append(f"{obj.name}: skipped, the mesh has no faces")
        else:
            seen[key] = obj.name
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
        try:
            self._check_settings()
            objects, notes = _targets(context)
            light, light_note = lighting.scene_light(context.scene, self.order)
            planned = self._compute(context, objects, light, notes)
        except (BakeInputError, lighting.LightingError) as err:
            self.report({"ERROR"}, str(err))
            return {"CANCELLED"}
        if "mended" in light_note:
            notes.append(f"Lighting {light_note}")
        # Everything is computed and checked: only now is any mesh written.
        for obj, geom, transfer, rgb, seconds in planned:
            self._write(obj, geom, transfer, rgb, seconds)
        if self.effects in ("SHADOWED", "INTERREFLECTED"):
            notes.append(f"Effects '{self.effects}' asked for, but this version bakes cosine transfer only")
        for n in notes:
            self.report({"WARNING"}, n)
        verts = sum(len(g.valid) for _, g, _, _, _ in planned)
        total = sum(p[4] for p in planned)
        self.report({"INFO"}, f"Baked {len(planned)} mesh(es), {verts:,} vertices, order {self.order}: "
                              f"{self._chosen} ({self._why}) in {total:.2f} s")
        return {"FINISHED"}

    @property
    def _chosen(self):
        return "cosine only"

    @property
    def _why(self):
        return "requested" if self.effects == "UNSHADOWED" else "shadows and interreflections are not simulated yet"

    def _compute(self, context, objects, light, notes):
        """Transfer and relit colours of every target, in memory."""
        depsgraph = context.evaluated_depsgraph_get()
        planned = []
        for obj in objects:
            start = time.perf_counter()
            try:
                geom = mesh_io.read_geometry(obj, depsgraph)
                transfer = _cosine_transfer(geom, self.order)
                rgb = colors_from_transfer(obj, transfer, light, context.scene.prt.exposure)
            except ValueError as err:  # e.g. an object scaled to zero
                raise BakeInputError(f"{obj.name}: {err}") from err
            if geom.note:
                notes.append(geom.note)
            missing = int(np.count_nonzero(~geom.valid))
            if missing:
                notes.append(f"{obj.name}: {missing} vertices have no usable normal or position; left black")
            planned.append((obj, geom, transfer, rgb, time.perf_counter() - start))
        return planned

    def _write(self, obj, geom, transfer, rgb, seconds):
        mesh = obj.data
        mesh_io.write_transfer(mesh, transfer)
        mesh_io.write_colors(mesh, rgb)
        rec = mesh.prt
        rec.order, rec.channels, rec.rays, rec.bounces = self.order, 1, 0, 0
        rec.effects, rec.reason, rec.seed = self._chosen, self._why, 0
        rec.seconds = seconds
        rec.vertex_count = len(mesh.vertices)
        rec.geometry_hash = geom.geometry_hash
        rec.baked_at = time.strftime("%Y-%m-%dT%H:%M:%S")
        rec.summary = f"{obj.name}: {self._chosen}; {len(mesh.vertices):,} vertices, order {self.order}, {seconds:.2f} s"
        rec.is_baked = True

    @classmethod
    def poll(cls, context):
        if context.mode != "OBJECT":
            cls.poll_message_set("Switch to Object Mode to bake PRT")
            return False
        return True


CLASSES = (PRT_OT_bake,)
