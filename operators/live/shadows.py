"""Shadows of directional lights on baked objects: the bake's group, kept to trace.

A bake with shadows records its group on every member's bake record (``Mesh.prt.group``:
the objects baked together, the occluders with their world matrices, all as they were at
bake time; ``Mesh.prt.bake_matrix``: the member's own). From that, one ray scene per
group is built once (``prt.sunlight.GroupShadows``, in the bake's world frame) and kept
here while the geometry stays the same; a light's direction in an object's frame is
turned back into the bake's frame, so the shadows stay exact however the light or the
object turns since the bake. The bake hands over the scene it built (``keep``); after a
file is opened the first relight rebuilds it from the records.
"""

import json
import uuid

import bpy
import numpy as np

from ...prt import frames, sunlight
from ..data import mesh_io, texel_io

_groups: dict = {}  # group key -> (GroupShadows, {object name: (first row, vertex count)})
_outsiders: set = set()  # (group key, object name): holds the group's bake but is not in it (a copy)
_bounces: dict = {}  # group key -> prt.bounce.LightBounce of its layout now (memory only; ``keep_bounce``)


def new_record(objects, occluders, beside=()) -> str:
    """The group JSON for a bake of ``objects`` (in order: their rows) with the scene's
    ``occluders``, each with its world matrix now, and the meshes standing ``beside``
    them, left out (``moves.company_problems``)."""
    return json.dumps({"key": uuid.uuid4().hex, "members": [o.name for o in objects],
                       "occluders": [[o.name, _rows(o.matrix_world)] for o in occluders], "beside": list(beside)})


def _rows(matrix) -> list:
    return [float(x) for row in matrix for x in row]


def keep(group_json: str, shadows: sunlight.GroupShadows, objects, rows, spans=None) -> None:
    """Keep the ray scene a bake built for its group: ``objects`` and, for each, the
    scene's rows of the vertices it was written at, and (``spans``) the (first row,
    count) of its shown surface, where a vertex bake knows them."""
    key = json.loads(group_json)["key"]
    forget(key)
    _groups[key] = (shadows, {o.name: r for o, r in zip(objects, rows, strict=True)},
                    {o.name: s for o, s in zip(objects, spans or (), strict=False)})


def keep_bounce(key, light_bounce) -> None:
    """The bounces for lamps of group ``key``'s layout now (``live.moves``), given to its
    ray scene whenever it is built again (None: none)."""
    _bounces[key] = light_bounce
    entry = _groups.get(key)
    if entry is not None:
        entry[0].bounce = light_bounce


def drop_bounce(key) -> None:
    """Keep no bounces for group ``key``'s rebuilt ray scenes (its moves no longer
    followed); a scene built already keeps its own."""
    _bounces.pop(key, None)


def forget(key=None) -> None:
    """Drop one group's ray scene (all of them if None, and the bounces kept for them),
    and what is known of outsiders."""
    _outsiders.clear()
    if key is None:
        _bounces.clear()
    for k in list(_groups) if key is None else [key]:
        entry = _groups.pop(k, None)
        if entry is not None:
            entry[0].close()


def no_albedo(obj, mesh, depsgraph, split=None):
    """Shadows need no albedo: zeros, one per vertex or row."""
    return np.zeros((len(mesh.vertices) if split is None else split.rows, 3)), []


def _member_geometry(obj, depsgraph):
    """A member's shown surface at its bake matrix (world positions, unit normals,
    triangles) and the rows of its written vertices on it, as the bake read them. A
    texel bake's written rows are its texels' points, after the surface's vertices
    (which have no normal: no ray starts there)."""
    if obj.data.prt.target == "TEXELS":
        positions, triangles, points, normals = texel_io.receivers_at(obj, depsgraph,
                                                                      mesh_io.bake_matrix(obj.data.prt))
        return (np.concatenate([positions, points]), np.concatenate([np.zeros_like(positions), normals]),
                triangles, len(positions) + np.arange(len(points)))
    geom = mesh_io.read_geometry(obj, depsgraph, no_albedo,
                                 every_shown=obj.data.prt.shown_vertices == len(obj.data.vertices), as_baked=True,
                                 matrix=mesh_io.bake_matrix(obj.data.prt))
    return geom.positions, np.where(geom.valid[:, None], geom.normals, 0.0), geom.triangles, geom.rows


def _occluder_geometry(name, matrix_rows, depsgraph):
    """A scene occluder as the bake read it: the surface its modifiers show, at its
    bake-time matrix (None if it is gone)."""
    obj = bpy.data.objects.get(name)
    if obj is None or obj.type != "MESH":
        return None
    return mesh_io.read_occluder(obj, depsgraph, np.array(matrix_rows, dtype=np.float64).reshape(4, 4))


def _members(record: dict) -> list | None:
    """The group's members now, or None when one is gone. Those named as at the bake,
    when all still hold this group's bake (its key); else the objects holding it, so a
    member renamed since is still found, provided they are as many as the group had and
    no two hold the same geometry (a copy of a member, or a twin sharing its mesh, also
    holds the key: it cannot stand in for a member that is gone)."""
    holders = [o for o in bpy.data.objects if o.type == "MESH" and o.data.prt.is_baked and o.data.prt.group
               and json.loads(o.data.prt.group).get("key") == record["key"]]
    named = [o for o in holders if o.name in record["members"]]
    if len(named) == len(record["members"]):
        return sorted(named, key=lambda o: record["members"].index(o.name))  # the bake's rows, in its order
    distinct = len({o.data.prt.geometry_hash for o in holders}) == len(holders)
    return holders if len(holders) == len(record["members"]) and distinct else None


def _build(record: dict):
    """The group's scene from its record, or None when a member no longer holds this
    bake or an occluder is gone (renamed or removed): its shadows could not be the
    bake's."""
    members = _members(record)
    if members is None:
        return None
    depsgraph = bpy.context.evaluated_depsgraph_get()
    parts = [_member_geometry(o, depsgraph) for o in members]
    offsets = np.cumsum([0] + [len(p[0]) for p in parts])
    triangles = np.concatenate([p[2] + o for p, o in zip(parts, offsets, strict=False)])
    occluders = [g for g in (_occluder_geometry(n, m, depsgraph) for n, m in record["occluders"]) if g is not None]
    if len(occluders) != len(record["occluders"]):
        return None
    occ_p = occ_t = None
    if occluders:
        occ_offsets = np.cumsum([0] + [len(g[0]) for g in occluders])
        occ_p = np.concatenate([g[0] for g in occluders])
        occ_t = np.concatenate([g[1] + o for g, o in zip(occluders, occ_offsets, strict=False)])
    shadows = sunlight.GroupShadows(np.concatenate([p[0] for p in parts]), np.concatenate([p[1] for p in parts]),
                                    triangles, occ_p, occ_t)
    if [o.name for o in members] == record["members"] and all(o.data.prt.target != "TEXELS" for o in members):
        shadows.bounce = _bounces.get(record["key"])  # the bake's rows: its bounces' rows (texels lay out otherwise)
    spans = {o.name: (int(offset), len(p[0])) for o, p, offset in zip(members, parts, offsets[:-1], strict=True)
             if o.data.prt.target != "TEXELS"}
    return (shadows, {o.name: p[3] + offset for o, p, offset in zip(members, parts, offsets[:-1], strict=True)},
            spans)


def for_object(obj, lamps: bool = False):
    """(GroupShadows, its rows of ``obj``'s written vertices, bake rotation) for a shadowed bake, or
    None (no shadows baked, or the group can no longer be rebuilt). ``lamps``: for any bake
    (lamps need the receivers' positions, and their shadows, whatever the bake traced)."""
    rec = obj.data.prt
    if (not rec.shadowed and not lamps) or not rec.group:
        return None
    record = json.loads(rec.group)
    if (record["key"], obj.name) in _outsiders:
        return None
    entry = _groups.get(record["key"])
    if entry is None or obj.name not in entry[1]:
        entry = _build(record)
        if entry is None or obj.name not in entry[1]:
            _outsiders.add((record["key"], obj.name))  # not rebuilt again on every relight
            return None
        forget(record["key"])
        _groups[record["key"]] = entry
    return entry[0], entry[1][obj.name], frames.rotation_part(mesh_io.bake_matrix(rec))


def span_of(obj):
    """(first row, count) of ``obj``'s shown surface in its group's ray scene, or None
    (not built yet, or a texel bake): where a change of its shape goes."""
    rec = obj.data.prt
    if not rec.group:
        return None
    entry = _groups.get(json.loads(rec.group)["key"])
    return None if entry is None else entry[2].get(obj.name)
