"""Live relighting: property updates, object motion and frame changes relight at once.

A relight is ``prt.relight.relit_colors`` (the world light turned into the object's
frame, one float32 product per channel) and one ``foreach_set``. To stay within a few
milliseconds for 100k vertices, each baked mesh's transfer is read from its attributes
once and kept here (``_cache``), packed for that product, with its vertex positions.
The depsgraph handler marks a mesh ``dirty`` when its geometry changes (our own colour
writes do that too); a dirty mesh's positions are compared with the cached ones (exact,
cheap) and, if they differ, the full stale check runs and the mesh is refused until it
is baked again.

Nothing here raises into Blender: an update callback or handler that fails reports to
the console and leaves the colours as they were.
"""

import contextlib
import time
import traceback

import bpy
import numpy as np
from bpy.app.handlers import persistent

from ...prt import frames, lamps, relight
from ..data import corners, lamp_light, lighting, mesh_io, shape_keys, texel_io, world_render
from ..data.baked import baked_objects, one_user_per_mesh, reshaped_problem, stale_problem, write_problem
from ..problems import Kind, Problem
from . import moves, shadows, shaped

_VISIBILITY_KEPT = 8  # light directions whose shadows an object keeps (several lights, a few turns)


class _Entry:
    """A baked mesh as the relight needs it: its transfer packed for the product, what
    directional lights need (``surface``, read on first need) and the shadows toward
    the light directions seen lately, keyed by the direction in the object's frame.
    Its rows are the vertices, or for a texel bake (``texels``) the pixels of its light
    image: each covered texel's transfer spread to the pixels that show it
    (``pixel_rows``: itself, and the gutter pixels whose nearest it is), so a relight
    writes the image with no gather after the product (at 1024 x 1024 that gather cost
    more than the product over the extra gutter rows, at any coverage above a third)."""

    def __init__(self, mesh):
        rec = mesh.prt
        self.order, self.channels = rec.order, rec.channels
        self.texels = rec.target == "TEXELS"
        if self.texels:
            self.pixel_rows = texel_io.read(mesh, "pixel_row", rec.resolution ** 2)
            if self.pixel_rows.min(initial=0) < 0 or self.pixel_rows.max(initial=0) >= rec.texel_count:
                raise KeyError(texel_io.PIXEL_ROWS)
            transfer = self._spread(texel_io.read(mesh, "transfer", rec.texel_count, rec.order, rec.channels))
            count = len(self.pixel_rows)
        else:
            transfer = mesh_io.read_transfer(mesh, rec.order, rec.channels)
            count = len(transfer)
        self.split = None if self.texels else corners.stored(mesh)  # light per corner where the shading splits
        self.transfer = relight.PackedTransfer(transfer)
        self.shaped = None if self.texels else shaped.load(mesh)  # a bake of every shape key
        self._shaped_group = None  # the lights' ray scene with the shape shown
        self._shadows_behind = False  # the shadows are those of an earlier shape (a first answer)
        self.positions = mesh_io.vertex_positions(mesh)
        self.rgba = np.ones((count, 4), dtype=np.float32)
        self.dirty = False
        self._surface = None
        self._visibility: dict = {}
        self._lamps: tuple = (b"", [], False)  # (the lamps as the object saw them, their light, a first answer)
        self._each_lamp: dict = {}  # what each lamp gave, by the lamp as seen (lamp_light.lamp_lights)

    def surface(self, mesh) -> relight.Surface:
        """Albedo, normals in the object's frame (as baked) and the bounced part of the
        transfer; KeyError if the bake stored no albedo (a bake from before lights)."""
        if self._surface is None and self.shaped is not None:
            self._surface = self.shaped.surface(mesh_io.read_vectors(mesh, mesh_io.ALBEDO_ATTRIBUTE), make_surface)
        if self._surface is None:
            rec = mesh.prt
            bounced = None
            if self.texels:
                count = rec.texel_count
                if rec.bounces:
                    bounced = self._spread(texel_io.read(mesh, "bounced", count, rec.order, rec.channels))
                self._surface = make_surface(self._spread(texel_io.read(mesh, "normal", count)),
                                             self._spread(texel_io.read(mesh, "albedo", count)), bounced)
                return self._surface
            if rec.bounces:
                bounced = mesh_io.read_transfer(mesh, rec.order, rec.channels, mesh_io.BOUNCE_PREFIX)
            self._surface = make_surface(mesh_io.read_vectors(mesh, mesh_io.NORMAL_ATTRIBUTE),
                                         mesh_io.read_vectors(mesh, mesh_io.ALBEDO_ATTRIBUTE), bounced)
        return self._surface

    def follow_shape(self, obj) -> None:
        """A bake of several shapes: make the transfer and the surface those of the
        shape shown, when the keys' values (or the frame) changed since the last; and its
        lights' shadows, traced on it. In a first answer (a UI session, the shape still
        moving) the shadows stay those of the last shape at rest, and are traced once it
        rests (``lamps_at_rest``): a new shape's ray scene costs more than the rest."""
        if self.shaped is None:
            return
        if self.shaped.update(obj):
            self.transfer = self.shaped.now.transfer
            self._surface = None
            self._shadows_behind = True
        if not self._shadows_behind:
            return
        if _quick[0] and (self._visibility or self._lamps[1]):
            _rough["since"] = time.monotonic()
            return
        self._shadows_behind = False
        self._visibility.clear()
        self._lamps = (b"", [], False)
        self._each_lamp.clear()
        if self._shaped_group is not None:
            self._shaped_group.close()
            self._shaped_group = None

    def _group(self, obj, lamps: bool = False):
        """``shadows.for_object``, with this mesh in the shape shown when its keys were
        each baked (None where its group cannot be had)."""
        found = shadows.for_object(obj, lamps=lamps)
        if found is None or self.shaped is None:
            return found
        group, rows, rotation = found
        if self._shaped_group is None:
            span = shadows.span_of(obj)
            surface = shaped.shown_surface(obj, self.split)
            if span is None or surface is None or span[1] != len(surface[0]):
                return None
            positions, normals = surface
            # A baked shape's own (not split) scene: its shadows are then a fresh bake's, to the bit.
            self._shaped_group = group.reshaped(span[0], positions, normals, split=self.shaped.now.pure < 0)
            if self.shaped.now.pure == 0:
                self._shaped_group.bounce = group.bounce  # the bake's own bounces, of the basis
        return self._shaped_group, rows, rotation

    def write(self, mesh) -> None:
        """The relit colours (``rgba``) into the mesh: its PRT colour attribute, or its
        light image (every pixel: a gutter pixel copies its nearest covered texel)."""
        if self.texels:
            texel_io.write_image(texel_io.light_image(mesh, mesh.prt.resolution), self.rgba)
        else:
            mesh_io.write_rgba(mesh, self.rgba, split=self.split)

    def _spread(self, per_texel: np.ndarray) -> np.ndarray:
        """Per-texel rows as per-pixel rows of the light image."""
        return per_texel[self.pixel_rows]

    def visible(self, obj, local_direction: np.ndarray):
        """Shadows toward a light at ``local_direction`` (object frame), traced once per
        direction; None where the bake has no shadows (a light then reaches every vertex
        that faces it)."""
        key = local_direction.tobytes()
        if key not in self._visibility:
            found = self._group(obj)
            if found is None:
                return None
            group, rows, bake_rotation = found
            if len(self._visibility) >= _VISIBILITY_KEPT:
                self._visibility.pop(next(iter(self._visibility)))
            visible = group.visible(bake_rotation @ local_direction, rows)
            self._visibility[key] = self._spread(visible) if self.texels else visible
        return self._visibility[key]


    def lamp_lights(self, obj, found, limit: int = lamp_light.MAX_LAMPS):
        """What the lamps ``found`` give each row, directions in the object's frame,
        traced on the group as baked, kept while the lamps as the object sees them stay
        the same: (lamp lights, Problem or None). Past ``limit`` lamps, the rest go through
        SH probes (``lamp_light.lamp_lights``)."""
        got = self._group(obj, lamps=True)
        if got is None:
            return [], Problem(Kind.NO_SHADOWS, obj.name, f"{obj.name}: an object baked with it was removed (or a "
                                                         "scene occluder renamed), so its lamps cannot light it; "
                                                         "re-bake")
        group, rows, bake_rotation = got
        bake, now = mesh_io.bake_matrix(obj.data.prt), np.array(obj.matrix_world, dtype=np.float64)
        # Unmoved since the bake: exactly the bake's lamps, so the colours are the bake's bits.
        to_bake = np.eye(4) if np.array_equal(bake, now) else bake @ np.linalg.inv(now)
        key = lamp_light.state(found, to_bake) + b"|%d" % limit
        if self._lamps[0] != key or (self._lamps[2] and not _quick[0]):
            spread = self._spread if self.texels else None
            # A first answer only where the full one costs more: a lamp with extent, or bounces to measure.
            quick = _quick[0] and (group.bounce is not None or any(lamp_light.has_extent(x) for x in found))
            lights = lamp_light.lamp_lights(group, rows, to_bake, bake_rotation, found, spread,
                                            order=self.transfer.order, limit=limit, quick=quick,
                                            kept=self._each_lamp)
            self._lamps = (key, lights, quick)
            lamp_words[obj.name] = lamp_light.counts(lights)
            if quick:
                _rough["since"] = time.monotonic()
        lights = self._lamps[1]
        if obj.data.prt.bounces and group.bounce is None and any(isinstance(x, lamps.LampLight) for x in lights):
            return lights, Problem(Kind.LAMP_BOUNCE, obj.name,
                                   f"{obj.name}: its lamps' bounced light is estimated from the SH, not measured "
                                   "(the bake's bounce paths are kept in memory only, until the file is closed); "
                                   "re-bake to measure it")
        return lights, None


def make_surface(normals: np.ndarray, albedo: np.ndarray, bounced: np.ndarray | None) -> relight.Surface:
    """What directional lights need of a mesh: its normals (V, 3) in the object's frame on
    the shown surface and its albedo (V, 3), both float32 as the bake stores them, and the
    bounced part (V, n2[, 3]) of its transfer. The bake and the live relight both build it
    here from the same float32 arrays, so their colours agree to the bit."""
    n = np.asarray(normals, np.float32).astype(np.float64)
    length = np.linalg.norm(n, axis=1)
    n = np.where(length[:, None] > 0.5, n / np.maximum(length, 1e-300)[:, None], 0.0)
    packed = relight.PackedTransfer(np.asarray(bounced, np.float32)) if bounced is not None else None
    return relight.Surface(np.asarray(albedo, np.float32).astype(np.float64), n, packed)


_cache: dict = {}
# Object pointer -> its last RESHAPED warning or None. A relight for a change of the
# light alone (the hot path: the rotation, strength, exposure, Sun lamps) reuses it;
# every other relight (a move, a frame, the Relight operator, a script) reads the
# modifier stack, pose and scale again. (The depsgraph cannot tell a modifier's change
# from the relight's own colour writes: both are geometry updates of the object.)
_reshaped: dict = {}
_last_problems: dict = {}
lamp_words: dict = {}  # object name -> how its lamps were last lit, in words (the panel shows it)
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


def forget(mesh=None, follows=True):
    """Drop the cached transfer of ``mesh`` (all meshes, and every group's ray scene, if
    None): after a bake, or a file opened; ``follows`` False keeps the followed groups
    (``moves``: an undo step, whose meshes hold the light of the layout they stand in)."""
    _reshaped.clear()
    if mesh is None:
        _cache.clear()
        lamp_words.clear()
        shadows.forget()
        if follows:
            moves.forget()
    else:
        _cache.pop(mesh.as_pointer(), None)


def _entry(obj, verify=False, writing=True):
    """The cached transfer of ``obj``'s mesh, or a reason it cannot be relit. ``verify``
    drops the cached copy and runs the full stale check (the Relight operator);
    ``writing`` False skips what only stops writing the colours back (the export)."""
    mesh = obj.data
    key = mesh.as_pointer()
    if verify:
        _cache.pop(key, None)
    entry = _cache.get(key)
    if entry is not None and entry.dirty:
        entry.dirty = False
        if len(mesh.vertices) != len(entry.positions) or not np.array_equal(
                mesh_io.vertex_positions(mesh), entry.positions) or (entry.shaped and entry.shaped.keys_edited(mesh)):
            entry = None
            del _cache[key]
    if entry is None:
        problem = (write_problem(obj) if writing else None) or stale_problem(obj)
        if problem:
            return None, problem
        try:
            entry = _Entry(mesh)
        except KeyError as missing:
            return None, Problem(Kind.MISSING_TRANSFER, obj.name,
                                 f"{obj.name}: transfer attribute {missing} is missing; re-bake")
        _cache[key] = entry
    elif mesh.is_editmode and writing:
        return None, write_problem(obj)
    return entry, None


def relight_objects(scene, objects=None, verify=False, light_changed=False):
    """Relight ``objects`` (default: every baked object) from the cache. Returns (names
    relit, ``Problem`` list); an object that cannot be relit is skipped with its
    problem, the others still relight. ``verify`` re-reads and fully re-checks every
    bake (the Relight operator); ``light_changed``: only the light changed since the last
    relight, so each object's RESHAPED answer is the last one. Raises
    lighting.LightingError if the lighting cannot be read."""
    objects = baked_objects(scene) if objects is None else objects
    if not objects:
        return [], []
    light = lighting.scene_light(scene, max(o.data.prt.order for o in objects), wait=False)
    objects, problems = one_user_per_mesh(objects)
    problems += [p for p in (light.problem(),) if p]
    done = []
    for obj in objects:
        entry, problem = _entry(obj, verify)
        if entry is None:
            problems.append(problem)
            continue
        problem = colors_into(entry, obj, light, scene.prt.exposure, entry.rgba[:, :3],
                              scene.prt.color_output == "LIGHT")
        if problem is not None:
            problems.append(problem)
            if problem.kind is Kind.BAD_MATRIX:
                continue
        entry.write(obj.data)
        done.append(obj.name)
        problems += [p for p in (_reshaped_warning(obj, reuse=light_changed),) if p]
    return done, problems + _company_of(scene, [o for o in objects if o.name in done], reuse=light_changed)


_COMPANY = (Kind.MOVED, Kind.HIDDEN, Kind.AMONG)
_company_last: dict = {}  # scene pointer -> (``moves.company_state`` of the objects asked, their company warnings)


def _company_of(scene, objects, reuse: bool) -> list:
    """``_company`` of ``objects``; when ``reuse`` (only the light changed: nothing moved,
    hid or came among them) the last answer for the same objects, so turning the light
    never scans the scene's meshes."""
    key, state = scene.as_pointer(), moves.company_state(objects)
    last = _company_last.get(key)
    if reuse and last is not None and last[0] == state:
        return last[1]
    found = _company(scene, objects)
    _company_last[key] = (state, found)
    return found


def _company(scene, objects) -> list:
    """``moves.company_problems``; a failure there is printed, never in the relight's way."""
    try:
        return moves.company_problems(scene, objects)
    except Exception:  # noqa: BLE001 - warnings only
        traceback.print_exc()
        return []


def _company_changed(scene) -> None:
    """A mesh not baked moved or was hidden: the warnings on what each bake was baked with,
    brought up to date without a relight."""
    key = scene.as_pointer()
    kept = [p for p in _last_problems.get(key, ()) if p.kind not in _COMPANY]
    objects = baked_objects(scene)
    found = _company(scene, objects)
    _company_last[key] = (moves.company_state(objects), found)
    problems = kept + found
    if problems != _last_problems.get(key, []):
        fresh = [p for p in problems if p not in _last_problems.get(key, [])]
        if fresh:
            print("PRT Bake: " + "; ".join(map(str, fresh)))
        _last_problems[key] = problems


def _reshaped_warning(obj, reuse: bool):
    """``reshaped_problem`` of ``obj`` (the last one when ``reuse`` and there is one); a
    failure to read the stack is reported on the console, never in the way of the relight."""
    key = obj.as_pointer()
    if not reuse or key not in _reshaped:
        try:
            _reshaped[key] = reshaped_problem(obj)
        except Exception:  # noqa: BLE001 - a warning must not stop the relight
            traceback.print_exc()
            _reshaped[key] = None
    return _reshaped[key]


def colors_into(entry, obj, light, exposure: float, out: np.ndarray, light_only: bool = False):
    """``obj``'s relit colours into ``out`` (V, 3): the SH part and the bright lights
    (with their shadows where the bake has them); ``light_only``: the light arriving
    (``Scene.prt.color_output`` LIGHT). Returns a Problem when the colours could not be
    made (BAD_MATRIX, ``out`` untouched) or lack the bright lights or the albedo (a bake
    from before them: then the SH part alone, as radiance), else None."""
    try:
        rotation = object_rotation(obj)
    except ValueError as err:
        return Problem(Kind.BAD_MATRIX, obj.name, f"{obj.name}: {err}")
    entry.follow_shape(obj)
    directional, surface, problem, near = [], None, None, []
    if light.lights or light.lamps or light_only:
        try:
            surface = entry.surface(obj.data)
        except KeyError:
            problem = Problem(Kind.MISSING_TRANSFER, obj.name,
                              f"{obj.name}: baked before bright lights and light output; re-bake to light it with "
                              "its suns and Sun lamps")
        if surface is not None:
            directional, problem = _directional(entry, obj, light, rotation)
            if light.lamps:
                near, lamp_problem = entry.lamp_lights(obj, light.lamps, light.max_lamps)
                problem = problem or lamp_problem
    relight.relit_colors(entry.transfer, light.unturned, rotation, exposure, out=out, lights=directional,
                         surface=surface, light_only=light_only and surface is not None, light_frame=light.frame,
                         lamps=near)
    return problem


_rotations: dict = {}  # world matrix bytes -> its rotation part


def object_rotation(obj) -> np.ndarray:
    """``frames.rotation_part`` of ``obj``'s world matrix, kept by the matrix's bytes
    (a turn of the light leaves every object's matrix as it was)."""
    matrix = np.array(obj.matrix_world, dtype=np.float64)
    key = matrix.tobytes()
    rotation = _rotations.get(key)
    if rotation is None:
        rotation = frames.rotation_part(matrix)  # raises ValueError for a singular matrix: not kept
        rotation.setflags(write=False)
        if len(_rotations) >= 256:
            _rotations.clear()
        _rotations[key] = rotation
    return rotation


def _directional(entry, obj, light, rotation):
    """The scene's bright lights for ``obj``, each with its shadows: (lights, Problem or None)."""
    directional, problem = [], None
    for bright in light.lights:
        local = rotation.T @ bright.direction
        visible = entry.visible(obj, local) if obj.data.prt.shadowed else None
        if visible is None and obj.data.prt.shadowed:
            problem = Problem(Kind.NO_SHADOWS, obj.name, f"{obj.name}: an object baked with it was removed (or a "
                                                         "scene occluder renamed), so its bright lights cast no "
                                                         "shadow; re-bake")
        directional.append(relight.DirectionalLight(bright.direction, bright.irradiance, visible))
    return directional, problem


def object_colors(obj, light, exposure: float, light_only: bool = False):
    """(V, 3) float32 relit colours of ``obj`` as the live relight makes them, from a fresh
    read of its bake (the export); (None, Problem) if it cannot be relit. For a texel
    bake, (res * res, 3) at the pixels of its light image."""
    entry, problem = _entry(obj, verify=True, writing=False)
    if entry is None:
        return None, problem
    rgb = np.empty((len(entry.rgba), 3), dtype=np.float32)
    problem = colors_into(entry, obj, light, exposure, rgb, light_only)
    if problem is not None and problem.kind is Kind.BAD_MATRIX:
        return None, problem
    return rgb, problem


def lamp_bounce(obj):
    """(V, 3) float32 the lamps' bounced light in ``obj``'s last relight as the bake
    measured it (before exposure), or None (no lamps, no bounces, or their bounces
    estimated from the SH)."""
    entry = _cache.get(obj.data.as_pointer())
    found = [x for x in (entry._lamps[1] if entry is not None else ()) if isinstance(x, lamps.BouncedLight)]
    if not found:
        return None
    radiance = np.asarray(found[0].radiance, dtype=np.float32)
    return np.repeat(radiance, 3, axis=1) if radiance.shape[1] == 1 else radiance


def safe_relight(scene, objects=None, why="update", light_changed=False):
    """relight_objects for callbacks: never raises; prints new problems once."""
    try:
        _, problems = relight_objects(scene, objects, light_changed=light_changed)
    except lighting.LightingError as err:
        problems = [Problem(Kind.LIGHTING, "", str(err))]
    except Exception:  # noqa: BLE001 - a callback must not raise into Blender
        problems = [Problem(Kind.FAILED, "", f"PRT relight failed ({why}):\n{traceback.format_exc()}")]
    key = scene.as_pointer()
    if problems and problems != _last_problems.get(key):
        print("PRT Bake: " + "; ".join(map(str, problems)))
    _last_problems[key] = problems
    return problems


def known_problem(obj, kinds=None):
    """The last live relight's ``Problem`` with ``obj`` (of one of ``kinds``, if given;
    None if none) in the scenes ``obj`` is in: lets the panel say "stale" without hashing
    the mesh while it draws. Another scene's findings (one since closed among them: its
    address may be reused) are not ``obj``'s, whatever the names."""
    for scene in obj.users_scene:
        for p in _last_problems.get(scene.as_pointer(), ()):
            if p.name == obj.name and (kinds is None or p.kind in kinds):
                return p
    return None


# ---------------------------------------------------------------------- triggers

def on_light_change(settings, context):
    """Update callback of the lighting properties."""
    scene = settings.id_data
    if isinstance(scene, bpy.types.Scene):
        safe_relight(scene, why="lighting changed", light_changed=True)


@persistent
def on_depsgraph_update(scene, depsgraph):
    if _paused[0]:
        return
    # Paused inside: a relight that reads a surface anew (a group's ray scene rebuilt)
    # updates the depsgraph, which must not call this handler again from within.
    with paused():
        _on_updates(scene, depsgraph)


def _on_updates(scene, depsgraph):
    moved, lamps, world, others, occluding = [], False, False, False, []
    for update in depsgraph.updates:
        data = update.id.original if hasattr(update.id, "original") else update.id
        if isinstance(data, bpy.types.Light) or (isinstance(data, bpy.types.Object) and data.type == "LIGHT"):
            lamps = True  # a lamp moved, or its power, colour, size or visibility changed
        elif isinstance(data, (bpy.types.World, bpy.types.Image)):
            world = world or _lights_scene(scene, data)
        elif isinstance(data, bpy.types.Mesh) and update.is_updated_geometry:
            _mark_dirty(data)
        elif isinstance(data, bpy.types.Object) and data.type == "MESH":
            other = _mesh_update(data, update, moved)
            others |= other
            if other and moves.watched(data):
                occluding.append(data)  # an occluder of a followed group
    if moved or others:
        _company_last.pop(scene.as_pointer(), None)  # what stands among the bakes changed
    if others and not moved:
        _company_changed(scene)
    # The light between followed groups' members first: every relight below reads it.
    followed = _follow_moves(scene, depsgraph, moved + occluding) if moved or occluding else []
    if world:
        safe_relight(scene, why="the World changed", light_changed=True)
    elif lamps and scene.prt.use_sun_lamps:
        _relight_progressive(scene, None, "lamps changed")
    elif moved or followed:
        _relight_progressive(scene, moved + followed, "objects moved or changed shape")


def _mesh_update(obj, update, moved) -> bool:
    """A mesh object's update: a baked one marked dirty or ``moved``; returns whether a
    mesh not baked moved (it may stand among a bake's group now)."""
    if not obj.data.prt.is_baked:
        return update.is_updated_transform
    if update.is_updated_geometry:
        _mark_dirty(obj.data)
    if update.is_updated_transform or (update.is_updated_geometry and _keys_moved(obj)):
        moved.append(obj)
    return False


REST_SECONDS = 0.25  # a lamp or a shape unchanged this long is at rest: its light is refined to full quality
_quick = [False]  # True inside a relight that may give lamps a first answer
_rough: dict = {"since": 0.0, "scenes": set()}  # when a first answer was last given, and the scenes shown one


def _follow_moves(scene, depsgraph, moved=()) -> list:
    """The objects whose light the followed groups' moves changed (``moves``), their
    cached transfer dropped; none when none of ``moved`` (empty: any) is followed."""
    if moved and not any(moves.watched(o) for o in moved):
        return []
    try:
        changed = moves.follow(scene, depsgraph)
    except Exception:  # noqa: BLE001 - the light stays that of the last layout followed
        traceback.print_exc()
        return []
    for obj in changed:
        forget(obj.data)
    return [o for o in changed if o not in moved]


def catch_up(scene) -> list:
    """Follow the kept groups' moves made meanwhile (a move while a bake ran: the bake
    kept the layout it read) and relight what changed; returns those objects."""
    changed = _follow_moves(scene, bpy.context.evaluated_depsgraph_get())
    if changed:
        safe_relight(scene, changed, why="objects moved while baking")
    return changed


def _progressive() -> bool:
    """Whether a lamp's change gets a first answer at once and full quality once it rests:
    in a UI session, where Blender's timers run (never headless: a script's relight is
    full quality at once)."""
    return not bpy.app.background


def _relight_progressive(scene, objects, why) -> None:
    """A lamp changed (``objects`` None), or objects moved or changed shape: relight,
    with a first answer where the full light takes longer (lamps with extent, the
    shadows on a new shape), refined by ``lamps_at_rest`` once nothing has changed for
    ``REST_SECONDS``."""
    light_changed = objects is None
    if not _progressive():
        safe_relight(scene, objects, why=why, light_changed=light_changed)
        return
    since = _rough["since"]
    _quick[0] = True
    try:
        safe_relight(scene, objects, why=why, light_changed=light_changed)
    finally:
        _quick[0] = False
    if _rough["since"] != since:  # some object was given a first answer
        _rough["scenes"].add(scene.name)
        if not bpy.app.timers.is_registered(lamps_at_rest):
            bpy.app.timers.register(lamps_at_rest, first_interval=REST_SECONDS)


def lamps_at_rest():
    """Timer: once no lamp and no shape has changed for ``REST_SECONDS``, relight the
    scenes shown a first answer at full quality. Returns when to look again (None: done)."""
    waited = time.monotonic() - _rough["since"]
    if waited < REST_SECONDS:
        return REST_SECONDS - waited
    names, _rough["scenes"] = _rough["scenes"], set()
    for scene in bpy.data.scenes:
        if scene.name in names:
            safe_relight(scene, why="lamps at rest", light_changed=True)
    return None


def _keys_moved(obj) -> bool:
    """Whether ``obj``, baked at every shape key, shows other key values than it was
    last relit for (a slider, a driver, an animation): not its own colour writes."""
    if not obj.data.prt.shapes:
        return False
    entry = _cache.get(obj.data.as_pointer())
    if entry is None or entry.shaped is None or entry.shaped.coefficients is None:
        return True
    return not np.array_equal(entry.shaped.coefficients_now(obj), entry.shaped.coefficients)


def _mark_dirty(mesh) -> None:
    entry = _cache.get(mesh.as_pointer())
    if entry is not None:
        entry.dirty = True


def _lights_scene(scene, data) -> bool:
    """Whether ``data`` (a World or an Image) is what the scene's PRT light is read from:
    its World's nodes (image, strength, Mapping) or the image lit by (reloaded, edited)."""
    if isinstance(data, bpy.types.World):
        return scene.prt.light_source == "WORLD" and data == scene.world
    return _lit_by_image(scene, data)


def _lit_by_image(scene, image) -> bool:
    """Whether the scene's PRT light is read from ``image``."""
    if scene.prt.light_source == "IMAGE":
        return scene.prt.image == image
    try:
        return lighting.read_world(scene.world).image == image
    except lighting.LightingError:
        return False


@persistent
def on_frame_change(scene, depsgraph=None):
    """Keyframed lighting (rotation, strength, exposure) relights on every frame."""
    if _paused[0]:
        return
    settings = scene.prt
    keys = tuple((o.name, tuple(shape_keys.values(o)) if shape_keys.keys_record(o.data.prt) else scene.frame_current)
                 for o in baked_objects(scene) if o.data.prt.shapes)
    state = (tuple(settings.rotation), settings.strength, settings.exposure, _lamp_state(scene), keys)
    key = scene.as_pointer()
    if _follow_moves(scene, depsgraph or bpy.context.evaluated_depsgraph_get()) or _frame_state.get(key) != state:
        _frame_state[key] = state
        safe_relight(scene, why="frame changed")


_frame_state: dict = {}


def _lamp_state(scene) -> tuple:
    """What of the scene's lamps a keyframe can change."""
    if not scene.prt.use_sun_lamps:
        return ()
    return tuple((o.name, tuple(map(tuple, o.matrix_world)), o.data.energy, tuple(o.data.color), o.hide_render,
                  getattr(o.data, "shadow_soft_size", 0.0), getattr(o.data, "size", 0.0),
                  getattr(o.data, "spot_size", 0.0), getattr(o.data, "spot_blend", 0.0))
                 for o in scene.objects if o.type == "LIGHT")


@persistent
def on_load(*_):
    """A file opened, or an undo or redo step restored one: Blender may give the restored
    meshes the addresses the caches know them by, so nothing cached is kept."""
    forget()
    _company_last.clear()
    _frame_state.clear()
    _last_problems.clear()  # the scenes they were found in are gone
    lighting.forget_scenes()


@persistent
def on_undo(*_):
    """An undo or redo step: as a file opened, but the followed groups are kept (they
    know their members by name and bake key). The step's meshes hold the light of the
    layout they stand in; the next update brings each kept group to it, exactly (a move
    back gives the bits it had there), so moves after an undo are still followed."""
    forget(follows=False)
    _company_last.clear()
    _frame_state.clear()
    _last_problems.clear()
    lighting.forget_scenes()


@persistent
def on_save(*_):
    """Before a save: the light images the relight changed are packed again, so the file
    holds what the viewport shows."""
    try:
        texel_io.pack_light_images()
    except Exception:  # noqa: BLE001 - a save must not fail for it
        traceback.print_exc()


_HANDLERS = (
    (bpy.app.handlers.depsgraph_update_post, on_depsgraph_update),
    (bpy.app.handlers.frame_change_post, on_frame_change),
    (bpy.app.handlers.load_post, on_load),
    (bpy.app.handlers.save_pre, on_save),
    (bpy.app.handlers.undo_post, on_undo),
    (bpy.app.handlers.redo_post, on_undo),
)


def world_rendered() -> None:
    """A World's render that ran beside a UI session is in: relight by it."""
    scene = bpy.context.scene
    if scene is not None:
        safe_relight(scene, why="world rendered", light_changed=True)


def register():
    for handlers, fn in _HANDLERS:
        if fn not in handlers:
            handlers.append(fn)
    if world_rendered not in world_render.listeners:
        world_render.listeners.append(world_rendered)


def unregister():
    for handlers, fn in _HANDLERS:
        if fn in handlers:
            handlers.remove(fn)
    if bpy.app.timers.is_registered(lamps_at_rest):
        bpy.app.timers.unregister(lamps_at_rest)
    if world_rendered in world_render.listeners:
        world_render.listeners.remove(world_rendered)
    if bpy.app.timers.is_registered(world_render.poll):
        bpy.app.timers.unregister(world_render.poll)
    forget()
