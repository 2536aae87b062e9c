"""A mesh baked at every shape key in a .glb (no bpy): its baked light as
COLOR_0 morph-target deltas, Blender's own shape as the POSITION deltas where Blender's
exporter writes another, and the ``shapes`` block of ``extras.prt`` that says how a
runtime blends the baked transfers.

* ``shapes_block(...)``: ``extras.prt.shapes``, the samples (which morph target and key
  each baked shape is, at which value, or which two keys baked together), every shape's
  attribute names, the frames, the coefficient rule and the blend, as data and text.
* ``add_shape_morphs(document, binary, node, ...)``: per primitive of the node's mesh,
  COLOR_0 as float VEC4 and the COLOR_0 delta of each target (float VEC4, alpha delta 0),
  so base + delta is the target's colour to float32 rounding, and POSITION replaced
  where the caller has Blender's own.
  Blender's vertex of each glTF vertex (its corner's row where the bake's shading
  splits, every array then per row) comes from a temporary float attribute the
  exporter wrote (``VERTEX_ATTRIBUTE``), removed here.
* ``strip_custom(document)``, ``compact(document, binary)``: custom attributes taken off
  (an export without the transfer), and what nothing references any more dropped, the
  BIN chunk repacked.

Why the transfer stays in the base primitive's custom attributes and not in targets:
in-betweens are no morph targets (a target is a key, linear in its weight), the blend
is not linear (each shape's transfer is turned with the surface), and absolute values
keep a baked shape's transfer bit for bit (a delta added back rounds).
"""

from __future__ import annotations

from typing import Mapping, Sequence

import numpy as np
import numpy.typing as npt

from . import gltf, shapes

__all__ = ["VERTEX_ATTRIBUTE", "DIAGONALS", "FRAMES", "COEFFICIENTS", "BLEND", "COLOR_0", "POSITIONS", "shapes_block",
           "read_accessor", "add_shape_morphs", "strip_custom", "compact", "morph_problem"]

VERTEX_ATTRIBUTE = "_PRT_VERTEX"  # Blender's vertex (or row) of each glTF vertex, float32 (the export's own, removed)

FRAMES = (
    "each baked shape j has, per vertex, a frame F_j with columns t, b, n (the node's rotation frame, Blender's "
    "axes: the frame of the transfer and light.local): n = normal_attribute normalised (a normal shorter than 0.5: "
    "no frame, the identity); t = e - (e . n) n normalised, e = edge_attribute (the vertex's edge to a fixed "
    "neighbour, the same neighbour in every shape); where |t| <= 1e-6 |e| (no edge, or one along n) "
    "t = a - (a . n) n normalised instead, a = (1, 0, 0) if |n_x| < 0.9 else (0, 1, 0); b = n x t")

COEFFICIENTS = (
    "the coefficients c_j of the baked shapes (j = 0 the basis) for the keys' values v_k (a morph target's weight "
    "is the value of its key, targets[t]; a key that is no target has value 0): c = [1, 0, ...]; for each key k "
    "with v_k != 0, its baked shapes sorted by value with the basis at value 0 first, (s_0 = 0, j_0 = 0) < "
    "(s_1, j_1) < ...; i the segment with s_i <= v_k < s_(i+1) (below 0 the first, past the last sample the last, "
    "carried on); u = (v_k - s_i) / (s_(i+1) - s_i); c[j_i] += 1 - u; c[j_(i+1)] += u; c[0] -= 1. The shape shown "
    "is Blender's basis plus each key's displacement times its value, so these are exact at every baked value "
    "and linear between. A key's baked shapes here are the samples with that key (the key alone). A sample with "
    "together [{key a, value}, {key b, value}] (a < b; no key or value of its own) is a shape of two keys baked at "
    "once, at values each was baked at alone, and two keys baked together have one at every pair of their values "
    "alone (0 aside); the block's together lists each such pair, {keys: [a, b], diagonal}. For each pair with "
    "v_a != 0 and v_b != 0, their sum is replaced by the blend over their grid: (A0, A1, u) key a's segment above "
    "(j_i, j_(i+1), its u), (B0, B1, w) key b's; S(x, y) the shape of a at x's value and b at y's (the basis if "
    "both are 0, the one alone if one is 0, else the together sample at those two values); the cell's triangle: "
    "for diagonal 'falling', if u + w <= 1, (A0, B0) 1 - u - w, (A1, B0) u, (A0, B1) w, else (A1, B1) u + w - 1, "
    "(A1, B0) 1 - w, (A0, B1) 1 - u; for 'rising', if u >= w, (A0, B0) 1 - u, (A1, B0) u - w, (A1, B1) w, else "
    "(A0, B0) 1 - w, (A0, B1) w - u, (A1, B1) u; c[S(x, y)] += each weight; then c[A0] -= 1 - u, c[A1] -= u, "
    "c[B0] -= 1 - w, c[B1] -= w, c[0] += 1 (the two keys' parts taken back). Exact at every shape baked, linear "
    "within each triangle, continuous")

BLEND = (
    "per vertex: T = M(F) sum_j c_j M(F_j^T) T_j over the shapes with c_j != 0, M(R) the SH rotation of sh.rotation "
    "(coefficients of f turned by R), T_j shape j's attributes (bounce_attributes the same way, with the same "
    "frames); F is made as F_j is (frames) from the blended normal sum_j c_j n_j and the blended edge sum_j c_j e_j "
    "(edges are linear in the positions, so the blended edge is the shape's own); the lights (lights_radiance) "
    "take the blended normal, normalised, as n. Where c is one baked shape exactly (c_j = 1, every other 0), T, "
    "the bounce part and n are that shape's attributes as stored, not turned: a baked shape is its own transfer, "
    "bit for bit. Then relight T as radiance says")

COLOR_0 = (
    "COLOR_0 of the primitive is the basis's colours (every key at 0) and each morph target's COLOR_0 (float VEC4, "
    "alpha 0) the colours of its key alone at value 1 less the basis's, each clamped to [0, 1] before the "
    "difference, so a viewer that only morphs (base + sum_t weight_t delta_t) shows Blender's relight exactly at "
    "every weight 0 and at one weight 1, and between them the straight line between those colours, not the "
    "relight (the blend above is not linear; an in-between's own light is in the transfer only); several "
    "weights at once can leave [0, 1]: clamp. A plain morph is additive: the shapes of two keys baked together "
    "(the samples with together) are in the transfer only, no COLOR_0 delta has them. mesh.weights are the keys' "
    "values at export (Blender's exporter)")

POSITIONS = (
    "POSITION deltas of target t are Blender's displacement of its key alone at value 1 (its vertex group and its "
    "relative key applied, as Blender evaluates them), so base + sum_t weight_t delta_t is Blender's shape at "
    "those values; Blender's exporter writes the key's coordinates less the basis's, which differ for a key with "
    "a vertex group or relative to another key: the export writes Blender's. NORMAL deltas are the exporter's "
    "(the key's own coordinates' normals); a muted key is no target (it shows as at 0)")

_COMPONENTS: dict[int, type] = {5120: np.int8, 5121: np.uint8, 5122: np.int16, 5123: np.uint16, 5125: np.uint32,
                                5126: np.float32}
_NORMALIZED = {5120: 127.0, 5121: 255.0, 5122: 32767.0, 5123: 65535.0}  # glTF: x / max (signed: clamped at -1)
_WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT4": 16}
_FLOAT = 5126
_ARRAY_BUFFER = 34962
# Extensions whose data reference accessors or buffer views from places ``compact`` does not rewrite.
_OPAQUE = ("EXT_mesh_gpu_instancing", "KHR_draco_mesh_compression", "EXT_meshopt_compression")


DIAGONALS = shapes.DIAGONALS  # how two keys baked together split their grid's cells


def shapes_block(*, keys: Sequence[str], samples: Sequence, targets: Sequence[int],
                 names: Sequence[Mapping[str, object]], diagonals: Mapping[tuple[int, int], str] | None = None) -> dict:
    """``extras.prt.shapes`` of a mesh baked at every shape key.

    ``keys``: Blender's key names, the basis first (the key indices below count from
    it); ``samples``: per baked shape j >= 1, one key alone, (its key's index, its
    value), or two keys baked together, ((key a, value a), (key b, value b)), each value
    one its key was baked at alone; ``targets``: the key index of each morph target, in
    the glTF mesh's order (``extras.targetNames``); ``names``: per baked shape j >= 0,
    its glTF attribute names (``attributes``, ``bounce_attributes``, ``normal_attribute``,
    ``edge_attribute``). A shape of two keys is a row with ``together`` (both keys' key,
    name, value and target, the lower key first) and no key, name, value or target of
    its own (None: null in the file, or absent where an exporter drops nulls);
    ``diagonals`` by (key a, key b), a < b, how each two keys baked together split their
    grid's cells (``DIAGONALS``), listed in the block's ``together``."""
    if len(names) != len(samples) + 1:
        raise gltf.GltfError(f"need attribute names for {len(samples) + 1} shapes, got {len(names)}")
    target_of = {int(k): t for t, k in enumerate(targets)}
    rows = [{"shape": 0, "key": 0, "name": keys[0], "value": 0.0, "target": None, **names[0]}]
    for j, sample in enumerate(samples, start=1):
        if isinstance(sample[0], (tuple, list)):
            both = sorted((_key_row(j, k, v, keys, target_of) for k, v in sample), key=lambda row: row["key"])
            rows.append({"shape": j, "key": None, "name": None, "value": None, "target": None, "together": both,
                         **names[j]})
        else:
            rows.append({"shape": j, **_key_row(j, sample[0], sample[1], keys, target_of), **names[j]})
    try:  # two keys baked together: a whole grid of their own values (the blend's rule)
        pairs = list(shapes.joint_grids(samples, keys))
    except ValueError as err:
        raise gltf.GltfError(str(err)) from None
    together = [{"keys": [a, b], "names": [keys[a], keys[b]], "diagonal": _diagonal(diagonals or {}, a, b, keys)}
                for a, b in pairs]
    return {"kind": "keys", "keys": list(keys), "targets": [int(k) for k in targets], "samples": rows,
            "together": together, "frames": FRAMES, "coefficients": COEFFICIENTS, "blend": BLEND, "color_0": COLOR_0,
            "positions": POSITIONS}


def _key_row(j: int, k: int, value: float, keys: Sequence[str], target_of: Mapping[int, int]) -> dict:
    """Key ``k`` at ``value`` in shape j's row: its index, name, value and target (None: no target)."""
    if not 0 < int(k) < len(keys):
        raise gltf.GltfError(f"shape {j} is of key {k}, which the mesh has not")
    return {"key": int(k), "name": keys[int(k)], "value": float(value), "target": target_of.get(int(k))}


def _diagonal(diagonals: Mapping[tuple[int, int], str], a: int, b: int, keys: Sequence[str]) -> str:
    found = diagonals.get((a, b))
    if found not in DIAGONALS:
        raise gltf.GltfError(f"keys {keys[a]} and {keys[b]} were baked together: their cells' split must be one "
                             f"of {', '.join(DIAGONALS)}, got {found!r}")
    return str(found)


# -------------------------------------------------------------------- accessors

def _read_view(document: dict, binary: bytes | bytearray, view_index: int, offset: int, component: int,
               width: int, count: int) -> np.ndarray:
    """(count, width) raw values of one component type from a buffer view, strides honoured."""
    view = document["bufferViews"][view_index]
    dtype: np.dtype = np.dtype(_COMPONENTS[component]).newbyteorder("<")
    stride = view.get("byteStride") or dtype.itemsize * width
    start = view.get("byteOffset", 0) + offset
    raw = np.frombuffer(bytes(binary[start:start + stride * max(count - 1, 0) + dtype.itemsize * width]), np.uint8)
    rows = np.lib.stride_tricks.as_strided(raw, shape=(count, dtype.itemsize * width), strides=(stride, 1))
    return np.ascontiguousarray(rows).view(dtype).reshape(count, width)


def read_accessor(document: dict, binary: bytes | bytearray, index: int) -> np.ndarray:
    """(count, width) float64 values of accessor ``index`` of buffer 0 (the BIN chunk):
    sparse ones (Blender's morph targets) over their zeros or base view, normalized
    integers decoded as glTF says (x / max)."""
    acc = document["accessors"][index]
    width, count, component = _WIDTH[acc["type"]], acc["count"], acc["componentType"]
    if "bufferView" in acc:
        values = _read_view(document, binary, acc["bufferView"], acc.get("byteOffset", 0), component, width, count)
        values = values.astype(np.float64)
    else:
        values = np.zeros((count, width))
    sparse = acc.get("sparse")
    if sparse:
        at, n = sparse["indices"], sparse["count"]
        rows = _read_view(document, binary, at["bufferView"], at.get("byteOffset", 0), at["componentType"], 1, n)
        got = sparse["values"]
        values[rows[:, 0].astype(np.int64)] = _read_view(document, binary, got["bufferView"], got.get("byteOffset", 0),
                                                         component, width, n)
    if acc.get("normalized"):
        values = np.maximum(values / _NORMALIZED[component], -1.0)
    return values


def _append_accessor(document: dict, binary: bytearray, values: np.ndarray, bounds: bool = False) -> int:
    """A float32 accessor over ``values`` (N, 3 or 4) appended to ``binary``; ``bounds``
    gives it min and max (POSITION must have them)."""
    data = np.ascontiguousarray(values, dtype="<f4")
    binary.extend(b"\x00" * (-len(binary) % 4))
    views = document.setdefault("bufferViews", [])
    views.append({"buffer": 0, "byteOffset": len(binary), "byteLength": data.nbytes, "target": _ARRAY_BUFFER})
    binary.extend(data.tobytes())
    accessor = {"bufferView": len(views) - 1, "componentType": _FLOAT, "count": int(len(data)),
                "type": {3: "VEC3", 4: "VEC4"}[data.shape[1]]}
    if bounds:
        accessor["min"] = [float(x) for x in data.min(axis=0)]
        accessor["max"] = [float(x) for x in data.max(axis=0)]
    document.setdefault("accessors", []).append(accessor)
    return len(document["accessors"]) - 1


def _to_gltf(vectors: np.ndarray) -> np.ndarray:
    """Blender (x, y, z) -> glTF (x, z, -y): the exporter's Y up."""
    v = np.asarray(vectors, dtype=np.float32)
    return np.stack([v[:, 0], v[:, 2], -v[:, 1]], axis=1)


def _meshes_of(document: dict, node_names: Sequence[str]) -> list:
    """The glTF meshes of the nodes named (each once: nodes may share one)."""
    found = sorted({n["mesh"] for n in document.get("nodes", []) if n.get("name") in node_names and "mesh" in n})
    if not found:
        raise gltf.GltfError(f"the exported file has no mesh node {', '.join(node_names)}")
    return [document["meshes"][i] for i in found]


def add_shape_morphs(document: dict, binary: bytearray, node_names: Sequence[str], base: npt.ArrayLike,
                     colors: Sequence[npt.ArrayLike], base_position: npt.ArrayLike | None = None,
                     positions: Mapping[int, npt.ArrayLike] | None = None) -> None:
    """Per primitive of the meshes of the nodes ``node_names`` (one Blender mesh's users:
    the exporter may write them one glTF mesh or several): COLOR_0 = ``base`` (V, 3) in [0, 1] per
    Blender vertex, alpha 1, as float32 (the exporter's 16 bits would leave the base 1e-5
    off), and target t's COLOR_0 = ``colors[t]`` (V, 3) less it, alpha 0; POSITION =
    ``base_position`` (V, 3, Blender's axes) if given, and target t's POSITION =
    ``positions[t]`` (V, 3 displacements, Blender's axes) for each t given. The vertex
    map attribute (``VERTEX_ATTRIBUTE``) is taken off. In place."""
    for primitive in [p for mesh in _meshes_of(document, node_names) for p in mesh.get("primitives", [])]:
        attributes, targets = primitive.get("attributes", {}), primitive.get("targets", [])
        if VERTEX_ATTRIBUTE not in attributes or "COLOR_0" not in attributes:
            raise gltf.GltfError(f"{node_names[0]}: the exporter wrote no {VERTEX_ATTRIBUTE} or COLOR_0")
        if len(targets) != len(colors):
            raise gltf.GltfError(f"{node_names[0]}: the exporter wrote {len(targets)} morph targets, not "
                                 f"{len(colors)}")
        vertex = np.rint(read_accessor(document, binary, attributes.pop(VERTEX_ATTRIBUTE))[:, 0]).astype(np.int64)
        shown = np.ones((len(vertex), 4), dtype=np.float32)
        shown[:, :3] = np.asarray(base, dtype=np.float32)[vertex]
        attributes["COLOR_0"] = _append_accessor(document, binary, shown)
        for t, target in enumerate(targets):
            delta = np.zeros((len(vertex), 4))  # float64: the float32 colours' difference exactly, then rounded
            delta[:, :3] = np.asarray(colors[t], dtype=np.float32)[vertex].astype(np.float64) - shown[:, :3]
            target["COLOR_0"] = _append_accessor(document, binary, delta)
        if base_position is not None:
            attributes["POSITION"] = _append_accessor(document, binary, _to_gltf(np.asarray(base_position)[vertex]),
                                                      bounds=True)
        for t, moved in (positions or {}).items():
            targets[t]["POSITION"] = _append_accessor(document, binary, _to_gltf(np.asarray(moved)[vertex]),
                                                      bounds=True)


def morph_problem(document: dict, node_names: Sequence[str], count: int) -> str:
    """What the primitives of the nodes ``node_names`` lack of ``count`` morph targets
    each with a COLOR_0, or hold of the vertex map ('' if nothing)."""
    try:
        meshes = _meshes_of(document, node_names)
    except gltf.GltfError:
        return f"the mesh of {node_names[0]}"
    for primitive in [p for mesh in meshes for p in mesh.get("primitives", [])]:
        targets = primitive.get("targets", [])
        if len(targets) != count or any("COLOR_0" not in t for t in targets):
            return f"the COLOR_0 of {count} morph target(s) of {node_names[0]}"
        if VERTEX_ATTRIBUTE in primitive.get("attributes", {}):
            return f"{node_names[0]} without its vertex map"
    return ""


def strip_custom(document: dict) -> None:
    """Every custom attribute (name starting with '_') taken off every primitive: an
    export without the transfer, for which the exporter wrote them all. In place."""
    for mesh in document.get("meshes", []):
        for primitive in mesh.get("primitives", []):
            attributes = primitive.get("attributes", {})
            for name in [n for n in attributes if n.startswith("_")]:
                del attributes[name]


# ------------------------------------------------------------------- compaction

def _accessor_slots(document: dict) -> list:
    """(container, key) of every accessor reference the core schema has."""
    slots = []
    for mesh in document.get("meshes", []):
        for primitive in mesh.get("primitives", []):
            slots += [(primitive["attributes"], k) for k in primitive.get("attributes", {})]
            if "indices" in primitive:
                slots.append((primitive, "indices"))
            slots += [(target, k) for target in primitive.get("targets", []) for k in target]
    slots += [(skin, "inverseBindMatrices") for skin in document.get("skins", []) if "inverseBindMatrices" in skin]
    for animation in document.get("animations", []):
        slots += [(sampler, k) for sampler in animation.get("samplers", []) for k in ("input", "output")
                  if k in sampler]
    return slots


def _view_slots(document: dict) -> list:
    slots = [(acc, "bufferView") for acc in document.get("accessors", []) if "bufferView" in acc]
    for acc in document.get("accessors", []):
        sparse = acc.get("sparse", {})
        slots += [(sparse[k], "bufferView") for k in ("indices", "values") if k in sparse]
    slots += [(image, "bufferView") for image in document.get("images", []) if "bufferView" in image]
    return slots


def _renumber(items: list, slots: list) -> list:
    """The items some slot references, in their order, and every slot renumbered."""
    used = sorted({slot[key] for slot, key in slots})
    new = {old: i for i, old in enumerate(used)}
    for slot, key in slots:
        slot[key] = new[slot[key]]
    return [items[i] for i in used]


def compact(document: dict, binary: bytearray) -> None:
    """Drop the accessors and buffer views nothing references any more and repack the
    BIN chunk (buffer 0) with the views left, each 4-byte aligned. A file whose
    extensions could reference them unseen, or with other buffers, is left as it is.
    In place."""
    views = document.get("bufferViews", [])
    if any(e in document.get("extensionsUsed", []) for e in _OPAQUE) or any(v.get("buffer", 0) for v in views):
        return
    if "accessors" in document:
        document["accessors"] = _renumber(document["accessors"], _accessor_slots(document))
    kept = _renumber(views, _view_slots(document))
    packed = bytearray()
    for view in kept:
        packed.extend(b"\x00" * (-len(packed) % 4))
        start = view.get("byteOffset", 0)
        chunk = binary[start:start + view["byteLength"]]
        view["byteOffset"] = len(packed)
        packed.extend(chunk)
    document["bufferViews"] = kept
    binary[:] = packed
