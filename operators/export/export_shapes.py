"""The glTF export of a mesh baked at every shape key: Blender's exporter
writes the keys as morph targets; this adds the baked light to them.

* The base COLOR_0 is the colours of the basis (every key at 0), each target's COLOR_0
  the colours of its key alone at value 1 less the basis's (``prt.gltf_shapes``; a plain
  morph is additive, so shapes of two keys baked together reach the transfer only), each
  relit by the live relight's own arithmetic with the keys posed (``shape_keys.posed``:
  drivers and action held, everything put back), the lights' shadows traced on the
  shape Blender shows for it.
* Blender's exporter writes a target's POSITION as the key's coordinates less the basis's
  (io_scene_gltf2, 4.2 to 5.0: ``primitive_extract``), which is not the shape Blender
  shows for a key limited by a vertex group or relative to another key: for those the
  export writes Blender's own displacement, read from Blender's evaluation of the key
  alone (``Object.shape_key_add(from_mix=True)`` into a key removed at once).
* Muted keys are no targets (the exporter skips them; Blender shows them as at 0); their
  baked shapes stay in the transfer attributes, with no target in ``extras.prt.shapes``.
* Keys animated by an action leave as the file's animation of the morph weights (the
  exporter samples them), and nothing else animated: the other exported objects' own
  actions are taken off for the export (a moving node would need its frame anew on
  every frame, which the extras do not hold).

Blender's vertex of each glTF vertex (where the shading splits, its corner's row:
``corners``) reaches the rewrite through a temporary float attribute the exporter writes
like any other custom attribute (``VERTEX_ATTRIBUTE``); the rewrite takes it off again.
"""

import contextlib
import dataclasses

import bpy
import numpy as np

from ...prt import gltf, gltf_shapes
from ..data import corners, mesh_io, shape_keys
from ..live import relight as live

VERTEX_ATTRIBUTE = gltf_shapes.VERTEX_ATTRIBUTE.lower()  # the exporter upper-cases custom attributes
_MIX_NAME = "PRT export mix"
_MAX_VERTICES = 2 ** 24  # float32 holds every vertex index exactly below this


@dataclasses.dataclass
class ShapeExport:
    """What the export adds to the .glb for one mesh baked at every shape key: its nodes
    ``names`` (the objects exported with that mesh, its user first); the key index of
    each morph target (``targets``); the colours of the basis (``base``) and of each
    target's key alone at 1 (``colors``); Blender's displacement of the targets whose
    exporter's POSITION is another (``positions``: target -> (V, 3)) and the basis's
    positions where the exporter's base is another key (``base_position``); the
    ``extras.prt.shapes`` block."""

    names: list
    targets: list
    base: gltf.Color0
    colors: list
    positions: dict
    base_position: np.ndarray | None
    block: dict


def exported_keys(mesh) -> list:
    """The key indices (in ``key_blocks``) Blender's exporter writes as morph targets, in
    its order: every key after the first that is neither muted nor relative to itself
    (io_scene_gltf2 ``com/data_path.get_sk_exported``, 4.2 to 5.0)."""
    blocks = mesh.shape_keys.key_blocks
    return [i for i, k in enumerate(blocks) if i > 0 and not k.mute and k.relative_key.name != k.name]


def _colors_posed(obj, pose: tuple, light, exposure: float, light_only: bool) -> gltf.Color0:
    """``obj``'s colours with one key alone at a value (``pose``: key index, value; 0
    the basis), as the live relight makes them, clamped."""
    with shape_keys.posed({obj: pose}):
        bpy.context.view_layer.update()  # the shape the lights' shadows are traced on
        rgb, problem = live.object_colors(obj, light, exposure, light_only)
    if rgb is None:
        raise gltf.GltfError(str(problem))
    return gltf.color_0(rgb)


def _blender_shape(obj, index: int) -> np.ndarray:
    """(V, 3) float32 the local positions Blender evaluates with key ``index`` alone at 1
    (its vertex group and relative key applied), from a key made from the mix and
    removed at once."""
    active = obj.active_shape_key_index
    with shape_keys.posed({obj: (index, 1.0)}):
        mix = obj.shape_key_add(name=_MIX_NAME, from_mix=True)
        try:
            return shape_keys.coordinates(mix)
        finally:
            obj.shape_key_remove(mix)
            obj.active_shape_key_index = active


def _shape_names(j: int, order: int, bounces: bool) -> dict:
    """Shape j's glTF attribute names (Blender's exporter upper-cases the stored ones)."""
    transfer, bounced, normal, edge = mesh_io.shape_names(j)
    n2 = order * order
    return {"attributes": [mesh_io.coefficient_name(i, transfer).upper() for i in range(n2)],
            "bounce_attributes": [mesh_io.coefficient_name(i, bounced).upper() for i in range(n2)] if bounces else [],
            "normal_attribute": normal.upper(), "edge_attribute": edge.upper()}


def _sample(recorded: list) -> tuple:
    """One baked shape of the bake record (``Mesh.prt.shapes``) as ``shapes_block`` takes
    it, Blender's key indices: [k, v] one key alone, (k, v); [[ka, va], [kb, vb]] two keys
    baked together, ((ka, va), (kb, vb))."""
    if isinstance(recorded[0], (list, tuple)):
        return tuple((int(k), float(v)) for k, v in recorded)
    return int(recorded[0]), float(recorded[1])


def exports_shapes(obj) -> bool:
    """Whether ``obj``'s mesh, baked at every shape key, exports its shapes (morph
    colours, and their transfer): not a texel bake, nor one baked at a single shape."""
    mesh = obj.data
    return shape_keys.read_record(mesh.prt) is not None and mesh.prt.target != "TEXELS" and mesh.shape_keys is not None


def prepare(obj, light, exposure: float, light_only: bool) -> ShapeExport | None:
    """``obj``'s ShapeExport under ``light`` (a SceneLight) and ``exposure``, or None when
    its bake holds one shape. Call inside ``live.paused()``: posing the keys updates the
    view layer."""
    if not exports_shapes(obj):
        return None
    mesh = obj.data
    baked = shape_keys.read_record(mesh.prt)
    split = corners.stored(mesh)
    rows = len(mesh.vertices) if split is None else split.rows
    if rows >= _MAX_VERTICES:
        raise gltf.GltfError(f"{obj.name}: {rows:,} rows (vertices, and their further normals where the shading "
                             f"splits); a mesh baked at every shape key exports up to {_MAX_VERTICES - 1:,}")
    blocks = mesh.shape_keys.key_blocks
    targets = exported_keys(mesh)
    colors = [_colors_posed(obj, (k, 1.0), light, exposure, light_only) for k in targets]
    reference = shape_keys.coordinates(blocks[0])
    wrong_base = bool(targets) and blocks[targets[0]].relative_key.name != blocks[0].name
    positions = {t: _blender_shape(obj, k) - reference for t, k in enumerate(targets)
                 if wrong_base or blocks[k].vertex_group or blocks[k].relative_key.name != blocks[0].name}
    if split is not None:  # the file's vertices map to rows: each row's vertex's
        positions = {t: p[split.row_vertex] for t, p in positions.items()}
        reference = reference[split.row_vertex]
    base = _colors_posed(obj, (0, 0.0), light, exposure, light_only)  # last: the live cache then holds the basis
    rec = mesh.prt
    bounces = bool(rec.bounces and mesh.attributes.get(mesh_io.coefficient_name(0, mesh_io.BOUNCE_PREFIX)))
    samples = [_sample(s) for s in baked["samples"]]
    diagonals = {(int(a), int(b)): str(d) for a, b, d in baked.get("diagonals", [])}  # Blender's key indices
    block = gltf_shapes.shapes_block(keys=baked["names"], samples=samples, targets=targets,
                                     names=[_shape_names(j, rec.order, bounces) for j in range(len(samples) + 1)],
                                     diagonals=diagonals)
    return ShapeExport([obj.name], targets, base, colors, positions, reference if wrong_base else None, block)


def prepare_all(users, objects, light, exposure: float, light_only: dict) -> dict:
    """ShapeExport by object name for those of ``users`` (one object per mesh) baked at
    every shape key, naming every one of ``objects`` that shares its mesh; ``light_only``
    by mesh name (``export_looks.plan``). The keys are posed while the live relight is
    paused, and the view layer updated before it resumes."""
    found = {}
    with live.paused():
        try:
            for obj in users:
                export = prepare(obj, light, exposure, light_only[obj.data.name])
                if export is not None:
                    export.names += [o.name for o in objects if o.data == obj.data and o.name != obj.name]
                    found[obj.name] = export
        finally:
            bpy.context.view_layer.update()  # spends the restores' updates while paused
    return found


def clamp_notes(exports) -> list:
    """A note per mesh whose targets' colours were clamped (the base's are in the report)."""
    notes = []
    for export in exports:
        above, below = sum(c.above for c in export.colors), sum(c.below for c in export.colors)
        if above + below:
            total = sum(c.rgb.size for c in export.colors)
            notes.append(f"{export.names[0]}: its morph targets' COLOR_0 (each key alone at 1): {above + below:,} of "
                         f"{total:,} colour components clamped to [0, 1] ({above:,} above 1, {below:,} below 0)")
    return notes


ANIMATION_OPTIONS = {"export_animations": True, "export_animation_mode": "ACTIVE_ACTIONS",
                     "export_morph_animation": True, "export_anim_slide_to_zero": False}


def animated(obj) -> bool:
    """Whether ``obj``'s shape keys are animated by an action (drivers are not exported)."""
    anim = obj.data.shape_keys.animation_data if obj.data.shape_keys is not None else None
    return anim is not None and anim.action is not None


def temporary_without_actions(objects, undo: contextlib.ExitStack) -> None:
    """The objects' own actions (not their keys') taken off for the exporter, which would
    write them too; ``undo`` puts them back, with their slot (Blender 4.4 and later)."""
    for obj in objects:
        anim = obj.animation_data
        if anim is None or anim.action is None:
            continue
        undo.callback(_put_action, anim, anim.action, getattr(anim, "action_slot", None))
        anim.action = None


def _put_action(anim, action, slot) -> None:
    anim.action = action
    if slot is not None:
        anim.action_slot = slot


def temporary_vertex_map(mesh, undo: contextlib.ExitStack) -> None:
    """Each vertex's index in a temporary float POINT attribute (where the shading splits,
    each corner's row in a CORNER one), which the exporter writes per glTF vertex as
    ``_PRT_VERTEX``; ``undo`` removes it."""
    split = corners.stored(mesh)
    domain = "POINT" if split is None else "CORNER"
    attr = mesh.attributes.new(VERTEX_ATTRIBUTE, "FLOAT", domain)
    undo.callback(_remove_attribute, mesh, VERTEX_ATTRIBUTE)
    index = np.arange(len(mesh.vertices)) if split is None else split.corner_row
    attr.data.foreach_set("value", index.astype(np.float32))


def _remove_attribute(mesh, name: str) -> None:
    attr = mesh.attributes.get(name)
    if attr is not None:
        mesh.attributes.remove(attr)


def add_to(document: dict, binary: bytearray, exports, include_transfer: bool) -> None:
    """Every ShapeExport's morph colours and positions into the exported glTF's JSON and
    BIN chunk; without the transfer, the custom attributes the exporter wrote taken off;
    then what nothing references dropped. In place."""
    for export in exports:
        gltf_shapes.add_shape_morphs(document, binary, export.names, export.base.rgb, [c.rgb for c in export.colors],
                                     export.base_position, export.positions)
    if not include_transfer:
        gltf_shapes.strip_custom(document)
    gltf_shapes.compact(document, binary)


def missing(document: dict, exports) -> str:
    """What the written ``document`` lacks of ``exports`` ('' if nothing)."""
    return next((p for p in (gltf_shapes.morph_problem(document, e.names, len(e.targets)) for e in exports) if p),
                "")
