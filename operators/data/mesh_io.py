"""Blender mesh data <-> numpy arrays, with ``foreach_get``/``foreach_set`` only.

Transfer storage (docs/conventions.md, section 6: float32, POINT domain, names starting
``_prt_``): one attribute per SH coefficient j, ``_prt_000`` .. ``_prt_{n2-1:03d}``; FLOAT for grey
transfer, FLOAT_VECTOR (R, G, B) for per-channel transfer. The transfer is expressed in
the object's rotation frame (world rotation with scale taken out), so it never changes
when the object moves. Relit colours: FLOAT_COLOR POINT attribute (default ``PRT``).
Where the shading splits at a vertex (``corners``), the arrays hold one row per vertex
and normal: the vertices' rows in the POINT attributes, the rest beside them, and the
colours go on the CORNER domain.
"""

import hashlib

import numpy as np

from ...prt import frames
from . import corners, shown

PREFIX = "_prt_"
BOUNCE_PREFIX = "_prt_b"  # the part of the transfer bounces added (bakes with bounces)
ALBEDO_ATTRIBUTE = "_prt_albedo"  # per-vertex albedo, for directional lights
NORMAL_ATTRIBUTE = "_prt_normal"  # the normal baked (object frame: on the shown surface), for them too
COLOR_ATTRIBUTE = "PRT"


def coefficient_name(j: int, prefix: str = PREFIX) -> str:
    return f"{prefix}{j:03d}"


class Geometry:
    """The surface an object shows (its evaluated mesh: modifiers, shape keys, armature),
    world space, and where its base vertices lie on it.

    ``positions`` (S, 3) world coordinates of the S shown vertices; ``normals`` (S, 3)
    unit world normals (zero where a vertex has none); ``valid`` (S,) where normal and
    position are usable; ``triangles`` (F, 3) indices into them; ``albedo`` (S, 3);
    ``rows`` (V,) the shown vertex of each vertex the bake writes (the base mesh's, or
    every shown one when the modifiers are applied); ``split`` where the shading splits
    (``corners.Split``: then every array is over its rows, all written), else None;
    ``rotation`` the object's frame
    (world rotation, scale removed); ``geometry_hash`` identifies the base mesh as baked;
    ``notes`` what the user should know."""

    def __init__(self, positions, normals, valid, triangles, albedo, rotation, geometry_hash, notes, rows=None,
                 split=None):
        self.positions = positions
        self.split = split
        self.normals = normals
        self.valid = valid
        self.triangles = triangles
        self.albedo = albedo
        self.rotation = rotation
        self.geometry_hash = geometry_hash
        self.notes = notes
        self.pose = ""  # the pose the bake saw, in words (shown.pose), set by the bake
        self.signature = ""  # its modifiers' settings and shape keys (shown.signature), set by the bake
        self.rows_from = ""  # "shapes": the rows all its shapes keep; "unfit": per vertex, they differ; set by the bake
        self.rows = np.arange(len(positions)) if rows is None else rows

    @property
    def shown(self) -> int:
        return len(self.positions)

    @property
    def shown_vertices(self) -> int:
        """The vertices of the surface shown (its rows, but for a split's extra ones)."""
        return self.shown if self.split is None else self.split.vertices


def _vertex_array(mesh, prop: str) -> np.ndarray:
    """(V, 3) float32 vertex ``co`` (local) or ``normal``. Blender's own arrays (the
    ``position`` attribute, ``vertex_normals``) copy in one go; the vertex collection's
    properties go item by item, about a hundred times slower, so they are the fallback."""
    arr = np.empty(len(mesh.vertices) * 3, dtype=np.float32)
    position = mesh.attributes.get("position") if prop == "co" else None
    if position is not None and position.data_type == "FLOAT_VECTOR" and position.domain == "POINT":
        position.data.foreach_get("vector", arr)
    elif prop == "normal" and hasattr(mesh, "vertex_normals"):
        mesh.vertex_normals.foreach_get("vector", arr)
    else:
        mesh.vertices.foreach_get(prop, arr)
    return arr.reshape(-1, 3)


def corner_vertices(mesh) -> np.ndarray:
    """(L,) int32: the vertex of each face corner (loop), from Blender's ``.corner_vert``
    array where it is exposed (one copy), else from the loops."""
    corners = np.empty(len(mesh.loops), dtype=np.int32)
    attr = mesh.attributes.get(".corner_vert")
    if attr is not None and attr.data_type == "INT" and attr.domain == "CORNER" and len(attr.data) == len(corners):
        attr.data.foreach_get("value", corners)
    else:
        mesh.loops.foreach_get("vertex_index", corners)
    return corners


def triangles(mesh) -> np.ndarray:
    mesh.calc_loop_triangles()
    tris = np.empty(len(mesh.loop_triangles) * 3, dtype=np.int64)
    mesh.loop_triangles.foreach_get("vertices", tris)
    return tris.reshape(-1, 3)


def bake_matrix(rec) -> np.ndarray:
    """The 4x4 world matrix a bake record (``Mesh.prt``) keeps of its object (rows)."""
    return np.array(rec.bake_matrix, dtype=np.float64).reshape(4, 4)


def geometry_hash(mesh) -> str:
    """Hash of the base mesh's vertex positions and face corners: changes when the mesh
    is edited, not when the object moves."""
    h = hashlib.blake2b(digest_size=12)
    h.update(_vertex_array(mesh, "co").tobytes())
    h.update(corner_vertices(mesh).tobytes())
    return h.hexdigest()


def _transformed(points, matrix):
    """(V, 3) float64 rows of ``points`` times ``matrix`` (3, 3): ``points @ matrix.T``
    without BLAS, whose threads would stay busy-waiting on the cores the rays need next."""
    return np.einsum("vj,ij->vi", points.astype(np.float64), matrix)


def world_surface(obj, mesh, matrix=None):
    """World positions, unit world normals and validity of ``mesh``'s vertices, at the
    object's world matrix (or ``matrix``, 4x4)."""
    world = np.array(obj.matrix_world if matrix is None else matrix, dtype=np.float64)
    positions = _transformed(_vertex_array(mesh, "co"), world[:3, :3]) + world[:3, 3]
    # Inverse transpose: right for normals under non-uniform scale.
    n = _transformed(_vertex_array(mesh, "normal"), frames.normal_matrix(world))
    length = np.linalg.norm(n, axis=1)
    valid = np.isfinite(length) & (length > 1e-8) & np.all(np.isfinite(positions), axis=1)
    n = np.where(valid[:, None], n / np.where(valid, length, 1.0)[:, None], 0.0)
    return positions, n, valid


FIND = "find"  # read_geometry's ``split``: the rows where the shading shown splits


class RowsUnfit(ValueError):
    """The shown surface of object ``name`` has other corners than the rows it was given
    (a modifier changes its faces with the keys or the frame)."""

    def __init__(self, name: str):
        super().__init__(f"{name}: its faces change with its shape, so its corners cannot keep one set of rows")
        self.name = name


def read_geometry(obj, depsgraph, albedo_of, every_shown: bool = False, matrix=None,
                  as_baked: bool = False, split=FIND) -> Geometry:
    """The surface ``obj`` shows and, per base vertex, its point on it (``shown``); with
    ``every_shown`` (the modifiers are to be applied) every shown vertex is written.
    Where no modifier keeps the base vertices (a geometry-nodes modifier that makes new
    geometry), the base mesh itself, with a note. Where the shading splits and the shown
    surface has the base mesh's corners (``split_of``), a row per vertex and normal.
    ``albedo_of(obj, mesh, depsgraph, split=None)`` -> ((S, 3) or (R, 3) for a split,
    notes); ``matrix`` (4x4) instead of the object's world matrix; ``as_baked``: the rows
    of the split its bake stored (``corners.stored``), not those of its shading now;
    ``split`` (a ``corners.Split``, or None for one row per vertex) those rows, given
    (every shape of a bake of several keeps one set): RowsUnfit if the shown
    surface's corners are not theirs. ValueError if the object's matrix is singular."""
    base = obj.data
    notes = []
    keyed = False
    with shown.keyed(base) as keys:
        if keys is not None:
            keyed = True
            depsgraph.update()  # evaluate the modifiers again, with the keys on the base mesh
        evaluated = obj.evaluated_get(depsgraph)
        mesh = evaluated.to_mesh()
        try:
            rows = None
            if every_shown:
                rows = np.arange(len(mesh.vertices))
            elif keys is not None:
                rows = shown.base_rows(keys, mesh)
            elif len(mesh.vertices) == len(base.vertices):
                rows = np.arange(len(base.vertices))  # a linked mesh keeps its count: the same vertices
            if rows is None:
                notes.append(f"{obj.name}: its modifiers keep none of the base mesh's vertices "
                             f"({len(base.vertices):,} -> {len(mesh.vertices):,}); baked the base mesh itself "
                             "(apply_modifiers=True bakes what is shown)")
                mesh = base
            elif not every_shown and len(mesh.vertices) > len(base.vertices):
                notes.append(f"{obj.name}: the modifiers show {len(mesh.vertices):,} vertices; baked at its "
                             f"{len(base.vertices):,} base vertices on that surface (about "
                             f"{len(mesh.vertices) / len(base.vertices):.0f} shown for each, which Blender "
                             "interpolates); apply_modifiers=True bakes every shown vertex")
            rotation = frames.rotation_part(np.array(obj.matrix_world if matrix is None else matrix))
            if as_baked:
                split = corners.stored(base)
            elif isinstance(split, str):
                split = split_of(base, mesh, every_shown)
            elif split is not None and not fits(mesh, split):
                raise RowsUnfit(obj.name)
            positions, normals, valid = world_surface(obj, mesh, matrix)
            if split is None:
                faces = triangles(mesh)
                albedo, albedo_notes = albedo_of(obj, mesh, depsgraph)
            else:
                positions, normals, valid, faces = split_surface(obj, mesh, split, matrix, positions, valid)
                albedo, albedo_notes = albedo_of(obj, mesh, depsgraph, split=split)
                rows = np.arange(split.rows)
        finally:
            evaluated.to_mesh_clear()
    if keyed:
        depsgraph.update()  # and without them: nothing of the bake's stays in what Blender shows
    return Geometry(positions, normals, valid, faces, albedo, rotation, geometry_hash(base), notes + albedo_notes,
                    rows, split)


def split_of(base, mesh, every_shown: bool = False):
    """``corners.find`` of the shown ``mesh`` where its corners are the base mesh's (its
    modifiers keep the topology, or are to be applied), else None."""
    if not (every_shown or (len(mesh.loops) == len(base.loops) and len(mesh.vertices) == len(base.vertices))):
        return None
    return corners.find(mesh, corner_vertices(mesh))


def fits(mesh, split) -> bool:
    """Whether the shown ``mesh`` has the corners of ``split``'s rows: as many vertices
    and corners, each corner on its row's vertex."""
    if len(mesh.loops) != len(split.corner_row) or len(mesh.vertices) != split.vertices:
        return False
    return bool(np.array_equal(corner_vertices(mesh), split.row_vertex[split.corner_row]))


def split_surface(obj, mesh, split, matrix=None, positions=None, valid=None):
    """(positions, unit world normals, valid, triangles) over ``split``'s rows of the
    shown ``mesh`` (at the object's world matrix or ``matrix``; ``positions`` and
    ``valid`` its vertices' from ``world_surface``, if read already)."""
    if positions is None:
        positions, _, valid = world_surface(obj, mesh, matrix)
    world = np.array(obj.matrix_world if matrix is None else matrix, dtype=np.float64)
    n = _transformed(corners.row_normals(mesh, split, vertex_normals(mesh)), frames.normal_matrix(world))
    length = np.linalg.norm(n, axis=1)
    row_valid = valid[split.row_vertex] & np.isfinite(length) & (length > 1e-8)
    n = np.where(row_valid[:, None], n / np.where(row_valid, length, 1.0)[:, None], 0.0)
    mesh.calc_loop_triangles()
    loops = np.empty(len(mesh.loop_triangles) * 3, dtype=np.int64)
    mesh.loop_triangles.foreach_get("loops", loops)
    return positions[split.row_vertex], n, row_valid, split.corner_row[loops.reshape(-1, 3)].astype(np.int64)


def read_occluder(obj, depsgraph, matrix=None):
    """World positions (P, 3) and triangles (F, 3) of ``obj``'s evaluated mesh (the
    surface its modifiers show), at its world matrix or ``matrix`` (4x4)."""
    evaluated = obj.evaluated_get(depsgraph)
    mesh = evaluated.to_mesh()
    try:
        world = np.array(obj.matrix_world if matrix is None else matrix, dtype=np.float64)
        positions = _transformed(_vertex_array(mesh, "co"), world[:3, :3]) + world[:3, 3]
        return positions, triangles(mesh)
    finally:
        evaluated.to_mesh_clear()


# -------------------------------------------------------------------------- transfer

def write_transfer(mesh, transfer: np.ndarray, albedo: np.ndarray, bounced: np.ndarray | None = None,
                   normals: np.ndarray | None = None, split=None) -> None:
    """Store transfer (V, n2) or (V, n2, 3) as ``_prt_NNN`` attributes, the part bounces
    added (same shape) as ``_prt_bNNN``, the albedo (V, 3) as ``_prt_albedo`` and the
    unit normals baked (V, 3, object frame) as ``_prt_normal``, replacing any earlier
    bake's (including extra coefficients of a higher order). With ``split`` every array
    has its R rows, the V vertices' in the attributes and the rest beside them."""
    clear_transfer(mesh)
    corners.write(mesh, split)
    _write_coefficients(mesh, PREFIX, transfer)
    _write_coefficients(mesh, BOUNCE_PREFIX, bounced)
    _write_vectors(mesh, ALBEDO_ATTRIBUTE, albedo)
    _write_vectors(mesh, NORMAL_ATTRIBUTE, normals)


def update_transfer(mesh, transfer: np.ndarray, bounced: np.ndarray | None = None) -> None:
    """Overwrite the stored transfer's values (``_prt_NNN``, and the rows past the
    vertices where the shading splits) with ``transfer``, of the stored order, channels
    and rows (the light of a moved layout, ``live.moves``), and the part bounces added
    (``_prt_bNNN``) with ``bounced`` (None: none, zeros where the bake stored one); the
    rest of the bake stays."""
    data = np.ascontiguousarray(transfer, dtype=np.float32)
    _overwrite(mesh, PREFIX, data)
    if bounced is not None or mesh.attributes.get(coefficient_name(0, BOUNCE_PREFIX)) is not None:
        _overwrite(mesh, BOUNCE_PREFIX, np.zeros_like(data) if bounced is None else
                   np.ascontiguousarray(bounced, dtype=np.float32))


def _overwrite(mesh, prefix: str, data: np.ndarray) -> None:
    """``data`` (R, n2[, 3]) float32 into the coefficient attributes ``prefix`` + j,
    made where missing."""
    field = "value" if data.ndim == 2 else "vector"
    count = len(mesh.vertices)
    for j in range(data.shape[1]):
        name = coefficient_name(j, prefix)
        attr = mesh.attributes.get(name) or mesh.attributes.new(name, "FLOAT" if data.ndim == 2 else "FLOAT_VECTOR",
                                                                "POINT")
        attr.data.foreach_set(field, data[:count, j].ravel())
        if len(data) > count:
            corners.write_extra(mesh, attr.name, data[count:, j])


def _write_coefficients(mesh, prefix: str, part: np.ndarray | None) -> None:
    """One POINT attribute per SH coefficient of ``part`` (V, n2) or (V, n2, 3), named
    ``prefix`` + its index."""
    if part is None:
        return
    kind = "FLOAT" if part.ndim == 2 else "FLOAT_VECTOR"
    field = "value" if kind == "FLOAT" else "vector"
    data = np.ascontiguousarray(part, dtype=np.float32)
    count = len(mesh.vertices)
    for j in range(data.shape[1]):
        attr = mesh.attributes.new(coefficient_name(j, prefix), kind, "POINT")
        attr.data.foreach_set(field, data[:count, j].ravel())
        if len(data) > count:
            corners.write_extra(mesh, attr.name, data[count:, j])


def _write_vectors(mesh, name: str, values: np.ndarray | None) -> None:
    if values is not None:
        count = len(mesh.vertices)
        attr = mesh.attributes.new(name, "FLOAT_VECTOR", "POINT")
        attr.data.foreach_set("vector", np.ascontiguousarray(values[:count], dtype=np.float32).ravel())
        if len(values) > count:
            corners.write_extra(mesh, name, values[count:])


# Bakes with a shape per shape key: shape j >= 1 beside the basis (the plain ``_prt_``
# attributes), and every shape's edges, from which the live relight makes its frames.

def shape_prefix(j: int) -> str:
    """The attribute prefix of baked shape ``j`` >= 1's transfer (``_prt_s01_``)."""
    return f"{PREFIX}s{j:02d}_"


def shape_names(j: int) -> tuple[str, str, str, str]:
    """(transfer prefix, bounced prefix, normals, edges) attribute names of shape ``j``
    (0: the basis, whose transfer, bounced part and normals are the plain ones). The
    edges: each vertex's edge to its fixed neighbour (``prt.shapes.edges_to``)."""
    edge = f"{PREFIX}s{j:02d}_edge"
    if j == 0:
        return PREFIX, BOUNCE_PREFIX, NORMAL_ATTRIBUTE, edge
    prefix = shape_prefix(j)
    return prefix, prefix + "b", prefix + "normal", edge


def write_shape(mesh, j: int, transfer, bounced, normals, edges) -> None:
    """Shape ``j``'s arrays (object frame: transfer (V, n2[, 3]), its bounced part or
    None, unit normals (V, 3), edges (V, 3)); shape 0's transfer, bounced part and
    normals are written by ``write_transfer``, only its edges here."""
    transfer_prefix, bounced_prefix, normal_name, edge_name = shape_names(j)
    if j:
        _write_coefficients(mesh, transfer_prefix, transfer)
        _write_coefficients(mesh, bounced_prefix, bounced)
        _write_vectors(mesh, normal_name, normals)
    _write_vectors(mesh, edge_name, edges)


def edge_vertices(mesh) -> np.ndarray:
    """(E, 2) int64: the two vertices of each edge."""
    edges = np.empty(len(mesh.edges) * 2, dtype=np.int64)
    mesh.edges.foreach_get("vertices", edges)
    return edges.reshape(-1, 2)


def clear_transfer(mesh) -> None:
    corners.clear(mesh)
    for name in [a.name for a in mesh.attributes if a.name.startswith(PREFIX)]:
        mesh.attributes.remove(mesh.attributes[name])


def read_transfer(mesh, order: int, channels: int, prefix: str = PREFIX) -> np.ndarray:
    """float32 (R, n2) or (R, n2, 3) from the ``_prt_NNN`` attributes (``prefix``
    BOUNCE_PREFIX: the part bounces added), one row per vertex and, where the shading
    splits, the extra rows after them (``corners``); KeyError if one is missing."""
    count = len(mesh.vertices)
    extra = corners.extra_rows(mesh)
    n2 = order * order
    width = 1 if channels == 1 else 3
    out = np.empty((count + extra, n2, width), dtype=np.float32)
    field = "value" if channels == 1 else "vector"
    for j in range(n2):
        name = coefficient_name(j, prefix)
        attr = mesh.attributes.get(name)
        if attr is None or attr.domain != "POINT":
            raise KeyError(name)
        column = np.empty(count * width, dtype=np.float32)
        attr.data.foreach_get(field, column)
        out[:count, j] = column.reshape(count, width)
        out[count:, j] = corners.read_extra(mesh, name, width)
    return out[:, :, 0] if channels == 1 else out


def read_vectors(mesh, name: str) -> np.ndarray:
    """(R, 3) float32 of a FLOAT_VECTOR POINT attribute the bake stored (``_prt_albedo``,
    ``_prt_normal``) and its extra rows; KeyError if it is missing (a bake from before
    directional lights)."""
    attr = mesh.attributes.get(name)
    if attr is None or attr.domain != "POINT" or attr.data_type != "FLOAT_VECTOR":
        raise KeyError(name)
    out = np.empty(len(mesh.vertices) * 3, dtype=np.float32)
    attr.data.foreach_get("vector", out)
    return np.concatenate([out.reshape(-1, 3), corners.read_extra(mesh, name, 3)])


def vertex_normals(mesh) -> np.ndarray:
    """(V, 3) float32 local vertex normals of the base mesh."""
    return _vertex_array(mesh, "normal")


# ---------------------------------------------------------------------------- colours

def color_target_problem(mesh, name: str = COLOR_ATTRIBUTE) -> str:
    """Why relit colours cannot go into attribute ``name`` of ``mesh`` ('' if they can):
    a user's attribute of that name but another type or domain is never replaced."""
    existing = mesh.attributes.get(name)
    if existing is None or (existing.data_type == "FLOAT_COLOR" and existing.domain in ("POINT", "CORNER")):
        return ""
    return (f"{mesh.name}: it already has an attribute '{name}' ({existing.data_type}, {existing.domain}); "
            "rename that attribute so PRT Bake can write its colours")


def write_colors(mesh, rgb: np.ndarray, name: str = COLOR_ATTRIBUTE, split=None) -> None:
    """Write linear RGB (V, 3) into a FLOAT_COLOR POINT attribute (alpha 1), made the
    active and the render colour attribute; with ``split``, RGB (R, 3) of its rows into
    a CORNER one. Check ``color_target_problem`` first."""
    domain = "POINT" if split is None else "CORNER"
    attr = mesh.color_attributes.get(name)
    if attr is not None and attr.domain != domain:  # ours, of a bake the other way
        mesh.color_attributes.remove(attr)
        attr = None
    if attr is None:
        attr = mesh.color_attributes.new(name, "FLOAT_COLOR", domain)
    rgba = np.ones((rgb.shape[0], 4), dtype=np.float32)
    rgba[:, :3] = rgb
    attr.data.foreach_set("color", (rgba if split is None else split.expand(rgba)).ravel())
    mesh.color_attributes.active_color = attr
    mesh.color_attributes.render_color_index = mesh.color_attributes.active_color_index
    mesh.update()


def vertex_positions(mesh) -> np.ndarray:
    """(V, 3) float32 local vertex positions (for the live relight's edit check)."""
    return _vertex_array(mesh, "co")


def write_rgba(mesh, rgba: np.ndarray, name: str = COLOR_ATTRIBUTE, split=None) -> None:
    """The live path: write (V, 4) float32 RGBA into the colour attribute (with ``split``,
    (R, 4) of its rows, to the corners), then tag the mesh for redraw without
    re-evaluating it. Which attribute is active is left alone: the bake made ``PRT``
    active, and whatever the user (or a Cycles bake) chose since stays chosen."""
    attrs = mesh.color_attributes
    domain = "POINT" if split is None else "CORNER"
    attr = attrs.get(name)
    if attr is not None and attr.domain != domain:
        attrs.remove(attr)
        attr = None
    if attr is None:
        attr = attrs.new(name, "FLOAT_COLOR", domain)
    attr.data.foreach_set("color", (rgba if split is None else split.expand(rgba)).ravel())
    mesh.update_tag()
