"""The surface Blender shows (the modifiers' result) and where the base mesh's vertices
lie on it.

Modifiers that keep the original vertices (Subdivision Surface, Mirror, Solidify, Array,
deforming ones, shape keys and armatures) copy each original vertex's attributes to the
vertex it becomes, and put it before the vertices they add. So a temporary attribute of
distinct random keys on the base mesh, read back from the evaluated mesh, gives the
correspondence exactly: base vertex i is the first shown vertex carrying key i. A
modifier that keeps no original vertex (one that makes new geometry, or removes some)
leaves keys unmatched: there is then no correspondence to bake through.
"""

import contextlib
import hashlib
import json

import numpy as np

from .. import versions

KEY = "_prt_key"  # on the base mesh only while a bake reads the shown surface


_MOST_KEYS = (1 << 23) - 2  # distinct float32 values in [1, 2)


def _keys(count: int) -> np.ndarray:
    """Distinct float32 keys in [1, 2) in a fixed shuffled order, so that neighbours'
    keys are not neighbours (a subdivided vertex carries a weighted mean of its
    neighbours' keys, and a mean of two neighbouring keys would be a third key)."""
    shuffled = np.random.default_rng(0x5EED).permutation(count)
    return (1.0 + (shuffled + 1) * 2.0 ** -23).astype(np.float32)


@contextlib.contextmanager
def keyed(mesh):
    """The base ``mesh`` with a temporary ``KEY`` attribute, removed again on the way
    out; yields the keys (V,) float32, or None if the mesh cannot take an attribute (a
    linked mesh)."""
    if mesh.library is not None or mesh.attributes.get(KEY) is not None or len(mesh.vertices) > _MOST_KEYS:
        yield None
        return
    keys = _keys(len(mesh.vertices))
    try:
        attr = mesh.attributes.new(KEY, "FLOAT", "POINT")
    except RuntimeError:
        yield None
        return
    try:
        attr.data.foreach_set("value", keys)
        yield keys
    finally:
        found = mesh.attributes.get(KEY)
        if found is not None:
            mesh.attributes.remove(found)


def base_rows(keys: np.ndarray, shown) -> np.ndarray | None:
    """(V,) the shown vertex each base vertex became (the first carrying its key), or
    None if some base vertex is not on the shown surface."""
    attr = shown.attributes.get(KEY)
    if attr is None or attr.domain != "POINT" or len(attr.data) != len(shown.vertices):
        return None
    values = np.empty(len(shown.vertices), dtype=np.float32)
    attr.data.foreach_get("value", values)
    order = np.argsort(keys, kind="stable")
    sorted_keys = keys[order]
    where = np.searchsorted(sorted_keys, values)
    hit = where < len(keys)
    hit[hit] &= sorted_keys[where[hit]] == values[hit]
    rows = np.full(len(keys), -1, dtype=np.int64)
    shown_index = np.flatnonzero(hit)[::-1]  # reversed: the first occurrence is written last
    rows[order[where[shown_index]]] = shown_index
    return rows if np.all(rows >= 0) else None


def pose(obj, frame: int, keys: bool = True) -> str:
    """The pose a bake of ``obj`` sees, in words ('' when nothing poses it): the shape
    keys that move it and the armatures bending it, at ``frame``. A later pose is caught
    by ``signature`` (a RESHAPED warning); the record keeps what was baked."""
    parts = []
    blocks = obj.data.shape_keys
    if keys and blocks is not None and len(blocks.key_blocks) > 1:
        if obj.show_only_shape_key:
            parts.append(f"shape key '{obj.active_shape_key.name}' alone")
        else:
            moving = [f"'{k.name}' {k.value:.2f}" for k in blocks.key_blocks[1:] if k.value != 0.0 and not k.mute]
            parts += [f"shape keys {', '.join(moving)}"] if moving else []
    rigs = [m.object.name for m in obj.modifiers if m.type == "ARMATURE" and m.show_viewport and m.object]
    parts += [f"armature '{name}'" for name in rigs]
    return f"the pose at frame {frame}: {'; '.join(parts)}" if parts else ""


# Modifier settings that change how it is drawn, listed or rendered, not the surface
# the viewport shows (with the prefixes below: show_*, but show_viewport, open_*, render_*).
_UI_ONLY = frozenset({"name", "is_active", "use_pin_to_last", "persistent_uid", "is_override_data_editable",
                      "use_apply_on_spline", "ui_type", "bake_target", "bake_directory"})
_UI_PREFIXES = ("show_", "open_", "render_")


def _shapes_surface(identifier: str) -> bool:
    return identifier == "show_viewport" or not (identifier in _UI_ONLY or identifier.startswith(_UI_PREFIXES))


def _plain(value):
    """A setting's value as JSON holds it, the same way each time: floats rounded,
    pointers by name, arrays (ID property arrays too) as lists."""
    if isinstance(value, float):
        return round(value, 6)
    if isinstance(value, (str, int, bool)) or value is None:
        return value
    if hasattr(value, "bl_rna"):  # a pointer to another datablock or struct: its name
        return getattr(value, "name", type(value).__name__)
    if isinstance(value, (set, frozenset)):
        return sorted(value)
    if hasattr(value, "to_dict"):  # an ID property group
        return _plain(value.to_dict())
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    try:
        return [_plain(v) for v in value]  # vectors, colours, arrays
    except TypeError:
        return repr(value)


def _pose(obj, rig) -> str:
    """A hash of where an armature modifier's rig holds each deforming bone (armature
    space, constraints included) and of the rig's place relative to ``obj``: what bends
    the surface."""
    if rig is None or rig.type != "ARMATURE" or rig.pose is None:
        return ""
    h = hashlib.blake2b(digest_size=12)
    h.update(np.round(np.array(obj.matrix_world.inverted_safe() @ rig.matrix_world, dtype=np.float64), 6).tobytes())
    for bone in rig.pose.bones:
        if bone.bone.use_deform:
            h.update(bone.name.encode())
            h.update(np.round(np.array(bone.matrix, dtype=np.float64), 6).tobytes())
    return h.hexdigest()


def _modifier(obj, mod) -> dict:
    settings = {p.identifier: _plain(getattr(mod, p.identifier)) for p in mod.bl_rna.properties
                if not p.is_readonly and p.type != "COLLECTION" and _shapes_surface(p.identifier)}
    if mod.type == "NODES":  # a node group's inputs live in the modifier's custom properties
        settings.update({f"input {k}": _plain(v) for k, v in versions.node_group_inputs(mod).items()})
    if mod.type == "ARMATURE":
        settings["pose"] = _pose(obj, mod.object)
    return {"type": mod.type, "settings": settings}


def signature(obj, keys_baked: bool = False) -> str:
    """What decides the surface ``obj`` shows beyond its base mesh, as JSON: the settings
    of every modifier shown in the viewport, in order (an armature's with its rig's pose
    and place), and the shape keys' values; with ``keys_baked`` (a bake of every key,
    which the relight follows) only which keys there are. Compare two with
    ``same_surface``."""
    keys = obj.data.shape_keys
    shape_keys = None
    if keys is not None and keys_baked:
        shape_keys = ["each key baked", [k.name for k in keys.key_blocks]]
    elif keys is not None:
        shape_keys = [obj.show_only_shape_key, obj.active_shape_key_index if obj.show_only_shape_key else -1,
                      [[k.name, round(k.value, 6), k.mute, k.relative_key.name, k.vertex_group]
                       for k in keys.key_blocks]]
    return json.dumps({"modifiers": [_modifier(obj, m) for m in obj.modifiers if m.show_viewport],
                       "shape_keys": shape_keys}, sort_keys=True)


def frame_of(obj) -> float:
    """The frame ``obj`` is shown at (the first scene it is in, subframe included)."""
    scene = obj.users_scene[0] if obj.users_scene else None
    return 0.0 if scene is None else scene.frame_current + scene.frame_subframe


def same_surface(baked: str, now: str) -> bool | None:
    """Whether two signatures describe the same surface: the same modifiers in the same
    order, equal in every setting both name (another Blender version may list settings
    the other does not), and the same shape keys. None when ``baked`` is not one (a bake
    from before signatures were recorded)."""
    try:
        a, b = json.loads(baked), json.loads(now)
    except ValueError:
        return None
    if not isinstance(a, dict) or "modifiers" not in a:
        return None
    if a.get("shape_keys") != b.get("shape_keys") or len(a["modifiers"]) != len(b["modifiers"]):
        return False
    for x, y in zip(a["modifiers"], b["modifiers"], strict=True):
        common = x["settings"].keys() & y["settings"].keys()
        if x["type"] != y["type"] or any(x["settings"][k] != y["settings"][k] for k in common):
            return False
    return True
