"""Members of a baked group that move: the shadows between them follow (``prt.moves``).

A vertex bake of two or more meshes with shadows (and bounces) keeps its
``prt.moves.Follow`` here, in memory, under the group's key (``Mesh.prt.group``), with
each member's rows in it and its world matrix at the layout its light shows. When
members move (the depsgraph handler, a frame change), their surfaces are read as the
bake reads them, at their matrices now; the Follow brings every row that can change up
to date (the bake of the layout shown, ray for ray); the changed members' transfer is
written into their attributes, in each object's frame as the bake writes it; a moved
member's bake matrix becomes the one shown; and the group's shadow scene for suns and
lamps is built again from the records.

Kept across undo and redo (an undo step's meshes hold the light of the layout they stand
in: the next update brings the Follow to it). Not kept across a file's reopening or a new
bake of a member: the light then stays that of the last layout followed, and is followed
again after the next bake.
"""

import json
import traceback

import bpy
import numpy as np

from ...prt import frames, moves, sh
from ..data import mesh_io, shape_keys, texel_io
from ..problems import Kind, Problem
from . import shadows


class _Group:
    """A followed group: the Follow, its members' names, each one's rows in it (its
    written vertices), and each one's world matrix at the layout its light shows; then
    its occluders' names and matrices (the scene's meshes that shadow it, not baked)."""

    def __init__(self, follow: moves.Follow, names: list, picks: list, matrices: list, occluders: list,
                 occluder_matrices: list) -> None:
        self.follow, self.names, self.picks, self.matrices = follow, names, picks, matrices
        self.occluders, self.occluder_matrices = occluders, occluder_matrices


_groups: dict = {}  # group key -> _Group


def keep(group_json: str, follow: moves.Follow, objects, picks, matrices) -> None:
    """Follow a bake's group from now on: ``objects`` in the group's order, ``picks``
    each one's rows of the Follow's transfer, ``matrices`` each one's world matrix as
    the bake read it (a move while it ran is followed at the next update); its
    occluders as the record names them, at the matrices it holds."""
    record = json.loads(group_json)
    key = record["key"]
    forget(key)
    _groups[key] = _Group(follow, [o.name for o in objects], [np.asarray(p) for p in picks],
                          [np.array(m, dtype=np.float64) for m in matrices], [n for n, _ in record["occluders"]],
                          [np.array(m, dtype=np.float64).reshape(4, 4) for _, m in record["occluders"]])


def forget(key=None) -> None:
    """Stop following one group (all of them if None)."""
    for k in list(_groups) if key is None else [key]:
        group = _groups.pop(k, None)
        if group is not None:
            group.follow.close()
            shadows.drop_bounce(k)  # its lamps' bounces, of a layout no longer followed


def followed(obj) -> bool:
    """Whether ``obj``'s own bake follows its group's moves (it is a member of a kept
    group)."""
    key = _key(obj)
    return key is not None and key in _groups and obj.name in _groups[key].names


def watched(obj) -> bool:
    """Whether a move of ``obj`` is followed: a member of a kept group, or an occluder of
    one."""
    return followed(obj) or any(obj.name in g.occluders for g in _groups.values())


def _key(obj):
    group = obj.data.prt.group if obj.type == "MESH" else ""
    return json.loads(group).get("key") if group else None


def follow(scene, depsgraph) -> list:
    """Bring every kept group whose members stand elsewhere than its light shows up to
    date; returns the objects whose light changed (their attributes written, their
    cached transfer to be read again)."""
    changed = []
    for key in list(_groups):
        group = _groups[key]
        objects = [bpy.data.objects.get(n) for n in group.names]
        occluders = [bpy.data.objects.get(n) for n in group.occluders]
        if any(o is None or _key(o) != key for o in objects) or any(o is None or o.type != "MESH" for o in occluders):
            forget(key)  # a member or occluder is gone, or a member baked again: nothing to follow
            continue
        now = [np.array(o.matrix_world, dtype=np.float64) for o in objects + occluders]
        then = group.matrices + group.occluder_matrices
        moved = [i for i, (a, b) in enumerate(zip(then, now, strict=True)) if not np.array_equal(a, b)]
        if not moved:
            continue
        try:
            changed += _follow(group, key, objects + occluders, now, moved, depsgraph)
        except Exception:  # noqa: BLE001 - one group's failure must not stop the others'
            forget(key)  # what it keeps may be half brought up to date: followed no more
            traceback.print_exc()
    return changed


def _places(group: _Group, objects, moved, depsgraph):
    """{part: (world positions, normals or None)} of the ``moved`` members and occluders
    as they stand, read as the bake reads them; None when one has other vertices now."""
    places = {}
    members, follow = len(group.names), group.follow
    for i in moved:
        if i >= members:
            positions, _ = mesh_io.read_occluder(objects[i], depsgraph)
            places[i] = (positions, None)
            fits = len(positions) == follow.occluders[i - members].vertices
        elif objects[i].data.prt.target == "TEXELS":
            try:
                positions, _, points, normals = texel_io.receivers_at(objects[i], depsgraph,
                                                                      np.array(objects[i].matrix_world))
            except KeyError:
                return None
            places[i] = (positions, points, normals)
            member = follow.members[i]
            fits = len(positions) == member.vertices and len(points) == member.rows
        else:
            geom = mesh_io.read_geometry(objects[i], depsgraph, shadows.no_albedo,
                                         every_shown=_every_shown(objects[i]), as_baked=True)
            fits = len(geom.positions) == follow.members[i].vertices
            places[i] = (geom.positions, geom.normals) if follow.members[i].rows < 0 else \
                (geom.positions, geom.positions, geom.normals)
        if not fits:
            return None
    return places


def _follow(group: _Group, key, objects, now, moved, depsgraph) -> list:
    places = _places(group, objects, moved, depsgraph)
    if places is None:
        forget(key)  # a surface has other rows now: no longer this bake
        return []
    done = group.follow.move(places)
    members = len(group.names)
    for i in moved:
        if i < members:
            group.matrices[i] = now[i]
            objects[i].data.prt.bake_matrix = [float(x) for row in now[i] for x in row]
        else:
            group.occluder_matrices[i - members] = now[i]
    if any(i >= members for i in moved):
        _record_occluders(group, objects[:members])
    follow = group.follow
    touched = [i for i, pick in enumerate(group.picks) if i in moved or np.isin(pick, done.rows).any()]
    objects = objects[:members]
    for i in touched:
        rotation = frames.rotation_part(now[i]).T  # world to the object's frame, as the bake writes
        bounced = None if follow.bounced is None else sh.rotate_all(follow.bounced[group.picks[i]], rotation)
        transfer = sh.rotate_all(follow.transfer[group.picks[i]], rotation)
        if objects[i].data.prt.target == "TEXELS":
            texel_io.update_transfer(objects[i].data, transfer, bounced)
        else:
            mesh_io.update_transfer(objects[i].data, transfer, bounced)
        objects[i].data.prt.bounces = follow.bounces
        if not objects[i].data.prt.shadowed:
            objects[i].data.prt.shadowed = True  # rays were traced: the suns' shadows are too
    # The suns' and lamps' ray scene: built again from the records, as they stand; the
    # lamps' bounces are the moved layout's.
    shadows.forget(key)
    shadows.keep_bounce(key, follow.light_bounce)
    return [objects[i] for i in touched]


def _record_occluders(group: _Group, members) -> None:
    """The occluders' matrices now into every member's bake record: the group's ray scene
    for suns and lamps is built from it, and MOVED is said against it."""
    for obj in members:
        record = json.loads(obj.data.prt.group)
        record["occluders"] = [[n, [float(x) for row in m for x in row]]
                               for n, m in zip(group.occluders, group.occluder_matrices, strict=True)]
        obj.data.prt.group = json.dumps(record)


def company_problems(scene, objects) -> list:
    """Warnings on what each baked object of ``objects`` was baked with, as it stands:
    a member or occluder moved against it while its bake does not follow moves (MOVED:
    the shadows between them are the bake's), one hidden since (HIDDEN: its shadow is
    still in the light), and a visible mesh not baked with them that now stands among
    them (AMONG: its shadow is not in the light; one that stood there at the bake was
    left out on purpose)."""
    problems, among = [], {}
    for obj in objects:
        rec = obj.data.prt
        if not rec.group:
            continue
        record = json.loads(rec.group)
        problems += [p for p in (_apart_problem(scene, obj, record), _hidden_problem(obj, record)) if p]
        if record["key"] not in among:
            among[record["key"]] = _outsiders(scene, record)
        if among[record["key"]]:
            problems.append(_among_problem(obj, among[record["key"]]))
    return problems


def company_state(objects) -> tuple:
    """What ``company_problems`` of ``objects`` depends on beyond where meshes stand
    (every move clears its answer): the objects, and whether each one named in their
    records is there and shown."""
    named = {n for obj in objects if obj.data.prt.group
             for n in _named(json.loads(obj.data.prt.group))}
    return tuple(o.name for o in objects), tuple((n, _hidden(bpy.data.objects.get(n)),
                                                  bpy.data.objects.get(n) is None) for n in sorted(named))


def _named(record) -> list:
    return record["members"] + [o[0] for o in record["occluders"]]


def _among_problem(obj, names):
    one = len(names) == 1
    return Problem(Kind.AMONG, obj.name, f"{obj.name}: {_names(names)} now stand{'s' if one else ''} among what it "
                   f"was baked with, but {'was' if one else 'were'} not baked with it: no shadow of "
                   f"{'it' if one else 'theirs'} is in its light (select them all and bake)")


def _names(names) -> str:
    return f"{', '.join(names[:3])}{' and more' if len(names) > 3 else ''}"


def _apart_problem(scene, obj, record):
    """MOVED, when what ``obj`` was baked with stands otherwise against it and the moves
    are not followed (the whole group moved or turned together is no change). A bake of
    frames shows, within them, the layout of the frames baked (blended between)."""
    frames = shape_keys.frames_baked(obj.data.prt)
    if followed(obj) or (frames is not None and frames[0] <= scene.frame_current <= frames[-1]):
        return None
    others = [(n, _baked_matrix(n)) for n in record["members"] if n != obj.name]
    others += [(n, np.array(m, dtype=np.float64).reshape(4, 4)) for n, m in record["occluders"]]
    if not others:
        return None
    mine_then = np.linalg.inv(mesh_io.bake_matrix(obj.data.prt))
    mine_now = np.linalg.inv(np.array(obj.matrix_world, dtype=np.float64))
    moved = []
    for name, then in others:
        other = bpy.data.objects.get(name)
        if other is None or then is None:
            continue
        now = np.array(other.matrix_world, dtype=np.float64)
        if not np.allclose(mine_now @ now, mine_then @ then, rtol=1e-5, atol=1e-5 * max(1.0, np.abs(then).max())):
            moved.append(name)
    if not moved:
        return None
    return Problem(Kind.MOVED, obj.name,
                   f"{obj.name}: {_names(moved)} moved against it since they were baked together, and this bake "
                   "does not follow moves: the shadows between them are still the bake's (re-bake them together)")


def _hidden_problem(obj, record):
    """HIDDEN, when a member or occluder baked with ``obj`` is hidden now."""
    hidden = [n for n in record["members"] + [o[0] for o in record["occluders"]]
              if n != obj.name and _hidden(bpy.data.objects.get(n))]
    if not hidden:
        return None
    return Problem(Kind.HIDDEN, obj.name, f"{obj.name}: {_names(hidden)} {'is' if len(hidden) == 1 else 'are'} "
                   "hidden, but was baked with it: its shadow is still in the light (bake again without it)")


def _hidden(obj) -> bool:
    return obj is not None and (obj.hide_render or not obj.visible_get())


def _outsiders(scene, record) -> list:
    """Names of the visible meshes of ``scene`` neither baked with the group nor standing
    among it at its bake (``record["beside"]``) whose bounds now meet the members'."""
    members = [bpy.data.objects.get(n) for n in record["members"]]
    members = [m for m in members if m is not None]
    if not members:
        return []
    lo, hi = _bounds(members)
    known = set(record["members"]) | {o[0] for o in record["occluders"]} | set(record.get("beside", ()))
    return [o.name for o in scene.objects if o.type == "MESH" and o.name not in known and not _hidden(o)
            and not _holds(o, record.get("key")) and _meets(_bounds([o]), (lo, hi))]


def _holds(obj, key) -> bool:
    """Whether ``obj`` holds the bake of group ``key`` (a member renamed, or its copy)."""
    return key is not None and _key(obj) == key


def _bounds(objects) -> tuple[np.ndarray, np.ndarray]:
    """The world bounds (low, high corners) of ``objects``' bounding boxes."""
    corners = np.concatenate([np.array(o.bound_box, dtype=np.float64) @ np.array(o.matrix_world)[:3, :3].T
                              + np.array(o.matrix_world)[:3, 3] for o in objects])
    return corners.min(axis=0), corners.max(axis=0)


def _meets(a, b) -> bool:
    return bool(np.all(a[0] <= b[1]) and np.all(b[0] <= a[1]))


def beside(scene, objects, occluders) -> list:
    """Names of the visible meshes standing among ``objects`` at their bake but left out
    of it (not warned of later: left out on purpose)."""
    record = {"members": [o.name for o in objects], "occluders": [[o.name, None] for o in occluders]}
    return _outsiders(scene, record)


def _baked_matrix(name):
    """A member's world matrix at its bake (None if it is gone or holds no bake)."""
    other = bpy.data.objects.get(name)
    if other is None or other.type != "MESH" or not other.data.prt.is_baked:
        return None
    return mesh_io.bake_matrix(other.data.prt)


def _every_shown(obj) -> bool:
    return obj.data.prt.shown_vertices == len(obj.data.vertices)
