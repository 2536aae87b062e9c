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

import numpy as np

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


def pose(obj, frame: int) -> str:
    """The pose a bake of ``obj`` sees, in words ('' when nothing poses it): the shape
    keys that move it and the armatures bending it, at ``frame``. A later pose is caught
    by ``signature`` (a RESHAPED warning); the record keeps what was baked."""
    parts = []
    keys = obj.data.shape_keys
    if keys is not None and len(keys.key_blocks) > 1:
        if obj.show_only_shape_key:
            parts.append(f"shape key '{obj.active_shape_key.name}' alone")
        else:
            moving = [f"'{k.name}' {k.value:.2f}" for k in keys.key_blocks[1:] if k.value != 0.0 and not k.mute]
            parts += [f"shape keys {', '.join(moving)}"] if moving else []
    rigs = [m.object.name for m in obj.modifiers if m.type == "ARMATURE" and m.show_viewport and m.object]
    parts += [f"armature '{name}'" for name in rigs]
    return f"the pose at frame {frame}: {'; '.join(parts)}" if parts else ""


# Modifier settings that change how it is drawn or listed, not the surface it makes.
_UI_ONLY = frozenset({"name", "show_expanded", "show_in_editmode", "show_on_cage", "show_render", "is_active",
                      "use_pin_to_last", "persistent_uid", "is_override_data_editable", "use_apply_on_spline",
                      "show_group_selector", "show_manage_panel"})


def _plain(value):
    """A setting's value as something repr() writes the same way each time."""
    if isinstance(value, float):
        return round(value, 6)
    if isinstance(value, (str, int, bool)) or value is None:
        return value
    if hasattr(value, "bl_rna"):  # a pointer to another datablock or struct: its name
        return getattr(value, "name", type(value).__name__)
    if isinstance(value, (set, frozenset)):
        return tuple(sorted(value))
    try:
        return tuple(_plain(v) for v in value)  # vectors, colours, arrays
    except TypeError:
        return repr(value)


def _pose(obj, rig) -> tuple:
    """Where an armature modifier's rig holds each bone (armature space, constraints
    included), and the rig's place relative to ``obj``: what bends the surface."""
    if rig is None or rig.type != "ARMATURE" or rig.pose is None:
        return ()
    relative = np.array(obj.matrix_world.inverted_safe() @ rig.matrix_world, dtype=np.float64)
    bones = [(b.name, np.round(np.array(b.matrix, dtype=np.float64), 6).tobytes()) for b in rig.pose.bones]
    return np.round(relative, 6).tobytes(), bones


def _modifier(obj, mod) -> tuple:
    settings = [(p.identifier, _plain(getattr(mod, p.identifier))) for p in mod.bl_rna.properties
                if not p.is_readonly and p.type != "COLLECTION" and p.identifier not in _UI_ONLY]
    if mod.type == "NODES":  # a node group's inputs live in the modifier's custom properties
        settings += sorted((k, repr(mod[k])) for k in mod.keys())
    if mod.type == "ARMATURE":
        settings.append(("pose", _pose(obj, mod.object)))
    return mod.type, settings


def signature(obj) -> str:
    """A hash of what decides the surface ``obj`` shows beyond its base mesh: the settings
    of every modifier shown in the viewport, in order (an armature's with its rig's pose
    and place), and the shape keys' values."""
    parts: list = [_modifier(obj, m) for m in obj.modifiers if m.show_viewport]
    keys = obj.data.shape_keys
    if keys is not None:
        parts.append(("shape keys", obj.show_only_shape_key, obj.active_shape_key_index if obj.show_only_shape_key
                      else -1, [(k.name, round(k.value, 6), k.mute, k.relative_key.name, k.vertex_group)
                                for k in keys.key_blocks]))
    return hashlib.blake2b(repr(parts).encode(), digest_size=12).hexdigest()
