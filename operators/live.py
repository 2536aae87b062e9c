"""Live relighting: property updates, object motion and frame changes relight at once.

A relight is: the world light turned into the object's frame (one SH rotation), one
float32 matrix product, one ``foreach_set``. To stay within a few milliseconds for 100k
vertices, each baked mesh's transfer is read from its attributes once and kept here
(``_cache``), with its vertex positions. The depsgraph handler marks a mesh ``dirty``
when its geometry changes (our own colour writes do that too); a dirty mesh's positions
are compared with the cached ones (exact, cheap) and, if they differ, the full stale
check runs and the mesh is refused until it is baked again.

Nothing here raises into Blender: an update callback or handler that fails reports to
the console and leaves the colours as they were.
"""

import contextlib
import traceback

import bpy
import numpy as np
from bpy.app.handlers import persistent

from ..prt import frames, relight
from . import lighting, mesh_io
from .relight import baked_objects, stale_reason, write_problem


class _Entry:
    def __init__(self, mesh):
        rec = mesh.prt
        self.order, self.channels = rec.order, rec.channels
        transfer = mesh_io.read_transfer(mesh, rec.order, rec.channels)
        # One contiguous (V, n2) block per channel: a relight is then one float32
        # matrix-vector product per channel, the fastest form BLAS has for it.
        self.channel_transfers = ([np.ascontiguousarray(transfer)] if rec.channels == 1 else
                                  [np.ascontiguousarray(transfer[:, :, c]) for c in range(3)])
        self.positions = mesh_io.vertex_positions(mesh)
        self.rgba = np.ones((len(mesh.vertices), 4), dtype=np.float32)
        self.dirty = False


_cache: dict = {}
_last_problems: dict = {}
_paused = [0]


@contextlib.contextmanager
def paused():
    """No live relight inside: for work whose changes are all undone before it ends
    (the glTF export's temporary colours; setting an active colour tags the object as
    moved). Flush the depsgraph (``view_layer.update()``) before leaving, so that the
    updates those changes queued are spent while paused."""
    _paused[0] += 1
    try:
        yield
    finally:
        _paused[0] -= 1


def forget(mesh=None):
    """Drop the cached transfer of ``mesh`` (all meshes if None): after a bake."""
    if mesh is None:
        _cache.clear()
    else:
        _cache.pop(mesh.as_pointer(), None)


def _entry(obj, verify=False):
    """The cached transfer of ``obj``'s mesh, or a reason it cannot be relit. ``verify``
    drops the cached copy and runs the full stale check (the Relight operator)."""
    mesh = obj.data
    key = mesh.as_pointer()
    if verify:
        _cache.pop(key, None)
    entry = _cache.get(key)
    if entry is not None and entry.dirty:
        entry.dirty = False
        if len(mesh.vertices) != len(entry.positions) or not np.array_equal(mesh_io.vertex_positions(mesh),
                                                                              entry.positions):
            entry = None
            del _cache[key]
    if entry is None:
        why = write_problem(obj) or stale_reason(obj)
        if why:
            return None, why
        try:
            entry = _Entry(mesh)
        except KeyError as missing:
            return None, f"{obj.name}: transfer attribute {missing} is missing; re-bake"
        _cache[key] = entry
    elif mesh.is_editmode:
        return None, f"{obj.name}: in Edit Mode; switch to Object Mode to relight it"
    return entry, ""


def one_user_per_mesh(objects):
    """First object of each mesh, and warnings where a mesh's users are turned
    differently (a mesh holds one set of colours)."""
    users, problems = {}, []
    for obj in objects:
        users.setdefault(obj.data.as_pointer(), []).append(obj)
    chosen = []
    for group in users.values():
        chosen.append(group[0])
        r0 = np.array(group[0].matrix_world.to_3x3())
        turned = [o.name for o in group[1:] if not np.allclose(np.array(o.matrix_world.to_3x3()), r0, atol=1e-6)]
        if turned:
            problems.append(f"{group[0].data.name}: shared with {', '.join(turned)}, which are turned differently; "
                            f"its colours are lit for {group[0].name} (make the mesh single-user for each its own)")
    return chosen, problems


def relight_objects(scene, objects=None, verify=False):
    """Relight ``objects`` (default: every baked object) from the cache. Returns (names
    relit, problems); an object that cannot be relit is skipped with its reason, the
    others still relight. ``verify`` re-reads and fully re-checks every bake. Raises
    lighting.LightingError if the lighting cannot be read."""
    objects = baked_objects(scene) if objects is None else objects
    if not objects:
        return [], []
    order = max(o.data.prt.order for o in objects)
    light, note = lighting.scene_light(scene, order)
    gain = np.float32(2.0 ** scene.prt.exposure)
    objects, problems = one_user_per_mesh(objects)
    if "mended" in note:
        problems.append(f"Lighting {note}")
    done = []
    for obj in objects:
        entry, why = _entry(obj, verify)
        if entry is None:
            problems.append(why)
            continue
        n2 = entry.order * entry.order
        try:
            local = relight.light_in_local_frame(light[:n2], frames.rotation_part(obj.matrix_world))
        except ValueError as err:
            problems.append(f"{obj.name}: {err}")
            continue
        light32 = (local * gain).astype(np.float32)
        if entry.channels == 1:
            entry.rgba[:, :3] = entry.channel_transfers[0] @ light32
        else:
            for c, block in enumerate(entry.channel_transfers):
                entry.rgba[:, c] = block @ light32[:, c]
        mesh_io.write_rgba(obj.data, entry.rgba)
        done.append(obj.name)
    return done, problems


def safe_relight(scene, objects=None, why="update"):
    """relight_objects for callbacks: never raises; prints new problems once."""
    try:
        _, problems = relight_objects(scene, objects)
    except lighting.LightingError as err:
        problems = [str(err)]
    except Exception:  # noqa: BLE001 - a callback must not raise into Blender
        problems = [f"PRT relight failed ({why}):\n{traceback.format_exc()}"]
    key = scene.as_pointer()
    if problems and problems != _last_problems.get(key):
        print("PRT Bake: " + "; ".join(problems))
    _last_problems[key] = problems
    return problems


def known_problem(obj) -> str:
    """The last live relight's reason for refusing ``obj`` ('' if none): lets the panel
    say "stale" without hashing the mesh while it draws."""
    for problems in _last_problems.values():
        for p in problems:
            if p.startswith(f"{obj.name}:"):
                return p
    return ""


# ---------------------------------------------------------------------- triggers

def on_light_change(settings, context):
    """Update callback of the lighting properties."""
    scene = settings.id_data
    if isinstance(scene, bpy.types.Scene):
        safe_relight(scene, why="lighting changed")


@persistent
def on_depsgraph_update(scene, depsgraph):
    if _paused[0]:
        return
    moved = []
    for update in depsgraph.updates:
        data = update.id.original if hasattr(update.id, "original") else update.id
        if isinstance(data, bpy.types.Mesh) and update.is_updated_geometry:
            entry = _cache.get(data.as_pointer())
            if entry is not None:
                entry.dirty = True
        elif isinstance(data, bpy.types.Object) and data.type == "MESH" and data.data.prt.is_baked:
            if update.is_updated_geometry:
                entry = _cache.get(data.data.as_pointer())
                if entry is not None:
                    entry.dirty = True
            if update.is_updated_transform:
                moved.append(data)
    if moved:
        safe_relight(scene, moved, why="objects moved")


@persistent
def on_frame_change(scene, depsgraph=None):
    """Keyframed lighting (rotation, strength, exposure) relights on every frame."""
    if _paused[0]:
        return
    settings = scene.prt
    state = (tuple(settings.rotation), settings.strength, settings.exposure)
    key = scene.as_pointer()
    if _frame_state.get(key) != state:
        _frame_state[key] = state
        safe_relight(scene, why="frame changed")


_frame_state: dict = {}


@persistent
def on_load(_):
    forget()
    _frame_state.clear()


_HANDLERS = (
    (bpy.app.handlers.depsgraph_update_post, on_depsgraph_update),
    (bpy.app.handlers.frame_change_post, on_frame_change),
    (bpy.app.handlers.load_post, on_load),
)


def register():
    for handlers, fn in _HANDLERS:
        if fn not in handlers:
            handlers.append(fn)


def unregister():
    for handlers, fn in _HANDLERS:
        if fn in handlers:
            handlers.remove(fn)
    forget()
