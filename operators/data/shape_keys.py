"""Shape keys and frames for a bake and for the live relight: which meshes bake a shape
per key, posing each key alone for the bake, the key values (or the frame) the relight
blends by, and the record of the shapes a mesh holds (``Mesh.prt.shapes``).

A mesh with relative shape keys is baked at its basis and at each key at value 1 with
the others at 0 (``posed``): Blender evaluates that shape as it evaluates any, with the
key's vertex group, its relative key and the modifiers on top. The shape shown at any
values is the basis plus each key's displacement times its value, so its transfer is
the same blend of the baked ones (``prt.shapes.key_coefficients``). Keys that shade
each other are also baked together (``shape_bake.together``), and the record says at
which values and how their grid blends.
"""

import contextlib
import hashlib
import json

import numpy as np

KIND = "keys"  # Mesh.prt.shapes["kind"] of a bake with a shape per shape key
FRAMES = "frames"  # ... and of a bake with a shape per baked frame


def key_blocks(mesh) -> list:
    """The mesh's relative shape keys, the basis first ([] when a bake has none to blend:
    no keys, only the basis, or absolute keys)."""
    keys = mesh.shape_keys
    if keys is None or not keys.use_relative or len(keys.key_blocks) < 2:
        return []
    return list(keys.key_blocks)


def absolute_note(obj) -> str:
    """Why ``obj``'s keys cannot be blended ('' when they can or there are none)."""
    keys = obj.data.shape_keys
    if keys is not None and not keys.use_relative and len(keys.key_blocks) > 1:
        return (f"{obj.name}: its shape keys are absolute (Evaluation Time), which a bake cannot blend; baked the "
                "shape shown (make them relative to relight every key)")
    return ""


def _points(block):
    return block.points if hasattr(block, "points") else block.data


def coordinates(block) -> np.ndarray:
    """(V, 3) float32 local positions one shape key holds."""
    points = _points(block)
    out = np.empty(len(points) * 3, dtype=np.float32)
    points.foreach_get("co", out)
    return out.reshape(-1, 3)


def fingerprint(block) -> str:
    """A hash of what one key contributes as Blender evaluates it: its positions, its
    vertex group and the key it is relative to."""
    h = hashlib.blake2b(digest_size=12)
    h.update(coordinates(block).tobytes())
    h.update(f"{block.vertex_group}|{block.relative_key.name}".encode())
    return h.hexdigest()


def record(mesh, samples, diagonals=None) -> str:
    """``Mesh.prt.shapes`` for a bake of ``mesh``'s basis and every key: the keys' names
    and fingerprints, in Blender's order, the shapes baked after the basis, each ((key
    index in ``key_blocks``, value), ...): one key, [k, v]; two keys together, [[k, v],
    [k, v]]; and per pair of keys baked together how its grid is split, [a, b,
    diagonal] (``prt.shapes.DIAGONALS``)."""
    blocks = key_blocks(mesh)
    rows = [[int(s[0][0]), float(s[0][1])] if len(s) == 1 else [[int(k), float(v)] for k, v in s] for s in samples]
    split = [[int(a), int(b), d] for (a, b), d in sorted((diagonals or {}).items())]
    return json.dumps({"kind": KIND, "names": [b.name for b in blocks],
                       "fingerprints": [fingerprint(b) for b in blocks], "samples": rows, "diagonals": split})


def together(sample) -> bool:
    """Whether one of a record's samples is of two keys baked together."""
    return isinstance(sample[0], list)


def samples(baked: dict) -> list:
    """The baked shapes after the basis as ``prt.shapes.key_coefficients`` takes them,
    keys counted from the first after the basis: (key, value), or ((key, value), (key,
    value)) for keys baked together."""
    return [tuple((k - 1, v) for k, v in s) if together(s) else (s[0] - 1, s[1]) for s in baked["samples"]]


def diagonals(baked: dict) -> dict:
    """How each pair of keys baked together splits its grid, as
    ``prt.shapes.key_coefficients`` takes it: {(key a, key b): diagonal}, keys counted
    as ``samples`` counts them."""
    return {(a - 1, b - 1): d for a, b, d in baked.get("diagonals", [])}


def frames_record(frames) -> str:
    """``Mesh.prt.shapes`` for a bake at ``frames`` (ascending)."""
    return json.dumps({"kind": FRAMES, "frames": [int(f) for f in frames]})


def read_record(rec) -> dict | None:
    """The shapes a bake record holds (``record``, ``frames_record``), or None (one
    shape baked)."""
    if not rec.shapes:
        return None
    try:
        found = json.loads(rec.shapes)
    except ValueError:
        return None
    return found if isinstance(found, dict) and found.get("kind") in (KIND, FRAMES) else None


def keys_record(rec) -> dict | None:
    """The record of a bake of every shape key, or None."""
    found = read_record(rec)
    return found if found is not None and found["kind"] == KIND else None


def frames_baked(rec) -> list | None:
    """The frames a frame-step bake baked, or None."""
    found = read_record(rec)
    return found["frames"] if found is not None and found["kind"] == FRAMES else None


def words(rec) -> str:
    """What a bake record holds of shape keys, for the panel ('' for one shape)."""
    baked = read_record(rec)
    if baked is None:
        return ""
    if baked["kind"] == FRAMES:
        frames = baked["frames"]
        return f"Baked at {len(frames)} frames, {frames[0]} to {frames[-1]}: the light follows the animation"
    keys = len(baked["names"]) - 1
    joint = sum(1 for s in baked["samples"] if together(s))
    between = len(baked["samples"]) - keys - joint
    extra = f" and {between} in-between{'s' if between > 1 else ''}" if between > 0 else ""
    extra += f", {joint} of keys together" if joint else ""
    return (f"Baked at the basis and {keys} shape key{'s' if keys > 1 else ''}{extra}: the light follows the "
            "keys' values")


def edited(mesh, baked: dict) -> str:
    """What changed in ``mesh``'s shape keys since the bake recorded ``baked`` ('' if nothing)."""
    blocks = key_blocks(mesh)
    names = [b.name for b in blocks]
    if names != baked["names"]:
        return (f"its shape keys are now {', '.join(names) or 'none'}, baked with {', '.join(baked['names'])}")
    changed = [b.name for b, f in zip(blocks, baked["fingerprints"], strict=True) if fingerprint(b) != f]
    return f"its shape key{'s' if len(changed) > 1 else ''} {', '.join(changed)} changed" if changed else ""


def values(obj) -> np.ndarray:
    """(K,) the value each key (after the basis) has in the shape shown: its value, 0
    when muted, and with Shape Key Lock (``show_only_shape_key``) the active key alone
    at 1."""
    blocks = key_blocks(obj.data)[1:]
    if obj.show_only_shape_key:
        return np.array([1.0 if i + 1 == obj.active_shape_key_index else 0.0 for i in range(len(blocks))])
    return np.array([0.0 if b.mute else b.value for b in blocks], dtype=np.float64)


@contextlib.contextmanager
def posed(poses: dict):
    """Each object of ``poses`` (object -> (key index, value), or a tuple of them) shows
    those keys at those values (index 0: the basis) and every other key at 0: its lock
    off, the keys' drivers and action held, and everything put back on the way out.
    Yields the values as Blender holds them (float32): by object, {key index: value}.
    Update the view layer inside to see it."""
    undo = contextlib.ExitStack()
    held: dict = {}
    try:
        for obj, pose in poses.items():
            wanted = dict([pose] if isinstance(pose[0], int) else pose)
            undo.enter_context(_held(obj))
            held[obj] = {}
            for i, block in enumerate(key_blocks(obj.data)[1:], start=1):
                block.mute = False
                value = wanted.get(i, 0.0)
                if i in wanted:
                    block.slider_max = max(block.slider_max, value)
                    block.slider_min = min(block.slider_min, value)
                block.value = value
                if i in wanted:
                    held[obj][i] = block.value
        yield held
    finally:
        undo.close()


@contextlib.contextmanager
def _held(obj):
    """``obj``'s keys free to pose: their values, mutes, slider ranges, the lock, the
    drivers' mutes and the Key's action saved, drivers muted and action off; all of it
    restored on the way out (slider ranges before values, so no value is clamped)."""
    key = obj.data.shape_keys
    blocks = key_blocks(obj.data)
    saved = [(b.value, b.mute, b.slider_min, b.slider_max) for b in blocks]
    lock = obj.show_only_shape_key
    anim = key.animation_data
    held = None
    if anim is not None:
        held = (anim.action, anim.use_nla, [(d, d.mute) for d in anim.drivers], getattr(anim, "action_slot", None))
        for d, _ in held[2]:
            d.mute = True
        anim.use_nla = False
        anim.action = None
    obj.show_only_shape_key = False
    try:
        yield
    finally:
        if held is not None:
            anim.action, anim.use_nla = held[0], held[1]
            if held[3] is not None and anim.action is not None:
                anim.action_slot = held[3]  # Blender 4.4 and later: the slot the keys were animated by
            for d, mute in held[2]:
                d.mute = mute
        for b, (value, mute, low, high) in zip(blocks, saved, strict=True):
            b.slider_max = high  # first: the range posing left holds both ends of the saved one
            b.slider_min = low
            b.value, b.mute = value, mute
        obj.show_only_shape_key = lock
