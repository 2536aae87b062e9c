"""Which objects hold a bake, and why one cannot be written, relit or exported now.

The leaf of the Blender layer: every operator and the live relight ask here, and it
imports no other operator module (only ``mesh_io``, ``shape_keys`` and ``shown``, and
``problems`` for the words), so nothing in the layer imports in a circle. A problem is
data: a ``Problem`` with a ``Kind`` (``operators/problems.py``), the object's name and a
sentence for the user. Code decides on the kind; only people read the text.
"""

import numpy as np

from ...prt import frames
from ..problems import Kind, Problem
from . import mesh_io, shape_keys, shown


def object_mode_poll(cls, context, action: str) -> bool:
    """An operator's poll: Object Mode only, and the status bar says so otherwise."""
    if context.mode != "OBJECT":
        cls.poll_message_set(f"Switch to Object Mode to {action}")
        return False
    return True


def baked_objects(scene) -> list:
    """Objects of ``scene`` whose mesh holds a PRT bake."""
    return [o for o in scene.objects if o.type == "MESH" and o.data.prt.is_baked]


def write_problem(obj):
    """Why ``obj``'s mesh cannot take new colours now (None if it can)."""
    mesh = obj.data
    if mesh.is_editmode:
        return Problem(Kind.EDIT_MODE, obj.name, f"{obj.name}: in Edit Mode; switch to Object Mode to relight it")
    if mesh.library is not None or getattr(mesh, "override_library", None):
        return Problem(Kind.LINKED, obj.name, f"{obj.name}: its mesh is linked from a library and cannot be written")
    clash = mesh_io.color_target_problem(mesh)
    return Problem(Kind.COLOR_TARGET, obj.name, clash) if clash else None


def stale_problem(obj):
    """Why ``obj``'s bake no longer fits its mesh (None if it still does)."""
    rec = obj.data.prt
    if len(obj.data.vertices) != rec.vertex_count:
        return Problem(Kind.STALE, obj.name, f"{obj.name}: the mesh has {len(obj.data.vertices)} vertices but was "
                                             f"baked with {rec.vertex_count}; re-bake")
    if mesh_io.geometry_hash(obj.data) != rec.geometry_hash:
        return Problem(Kind.STALE, obj.name, f"{obj.name}: the mesh was edited since its bake; re-bake")
    baked = shape_keys.keys_record(rec)
    changed = shape_keys.edited(obj.data, baked) if baked is not None else ""
    if changed:
        return Problem(Kind.STALE, obj.name, f"{obj.name}: {changed} since the bake, which baked each key; re-bake")
    return None


def reshaped_problem(obj):
    """A RESHAPED warning when the surface ``obj`` shows is no longer the one baked
    though its base mesh is: its modifiers' settings, an armature's pose or shape keys
    (``shown.signature``),
    or its non-uniform scale or shear (``frames.stretch`` of its matrix against the
    bake's). The colours still relight, lit for the surface as baked. None for bakes
    made before the signature was recorded. Renaming what a modifier points to reads as
    a change (settings hold pointers by name)."""
    rec = obj.data.prt
    if not rec.shown_signature:
        return None
    changed = []
    keys_baked = shape_keys.keys_record(rec) is not None
    baked_frames = shape_keys.frames_baked(rec)
    if baked_frames is not None:
        if not baked_frames[0] <= shown.frame_of(obj) <= baked_frames[-1]:
            changed.append(f"its frame (baked from {baked_frames[0]} to {baked_frames[-1]})")
    elif shown.same_surface(rec.shown_signature, shown.signature(obj, keys_baked)) is False:
        changed.append("its modifiers" if keys_baked else "its modifiers or shape keys")
    try:
        baked_at = frames.stretch(mesh_io.bake_matrix(rec))
        if np.abs(frames.stretch(np.array(obj.matrix_world)) - baked_at).max() > 1e-5:
            changed.append("its non-uniform scale")
    except ValueError:
        pass  # a singular matrix: BAD_MATRIX says so
    if not changed:
        return None
    return Problem(Kind.RESHAPED, obj.name,
                   f"{obj.name}: {' and '.join(changed)} changed since the bake, so the colours are lit for the "
                   "surface as baked; re-bake to light what is shown")


def one_user_per_mesh(objects) -> tuple[list, list]:
    """First object of each mesh, and a SHARED_MESH problem where a mesh's users are
    turned differently (a mesh holds one set of colours)."""
    users, problems = {}, []
    for obj in objects:
        users.setdefault(obj.data.as_pointer(), []).append(obj)
    chosen = []
    for group in users.values():
        chosen.append(group[0])
        r0 = np.array(group[0].matrix_world.to_3x3())
        turned = [o.name for o in group[1:] if not np.allclose(np.array(o.matrix_world.to_3x3()), r0, atol=1e-6)]
        if turned:
            problems.append(Problem(
                Kind.SHARED_MESH, group[0].name,
                f"{group[0].data.name}: shared with {', '.join(turned)}, which are turned differently; its colours "
                f"are lit for {group[0].name} (make the mesh single-user for each its own)"))
    return chosen, problems
