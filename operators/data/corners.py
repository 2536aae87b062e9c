"""Light per face corner where the shading splits: flat faces, sharp edges, Smooth by
Angle, custom normals.

A vertex bake keeps one transfer per *row*: a vertex with one of the normals its corners
shade with. Where every corner of every vertex shades with one normal (smooth shading,
``Mesh.normals_domain`` POINT, or no vertex whose corners differ) the rows are the
vertices and nothing here applies: the bake is stored on the POINT domain as always.
Where the shading splits (``find``), the rows are

* rows 0 .. V-1: each vertex with the normal of its first face corner, stored in the
  POINT attributes as before (so a reader of the POINT domain still finds one transfer
  per vertex);
* rows V .. R-1: each further (vertex, normal) pair, by vertex then first corner, stored
  beside them as float32 ID property arrays on the mesh under ``EXTRA``, one per
  attribute and of the same name, and ``EXTRA["vertex"]`` the vertex of each;
* ``ROW_ATTRIBUTE`` (INT, CORNER): the row of each face corner. The relit colours then go
  on the CORNER domain.

One row per distinct normal at a vertex, not one per corner: a cube's corner vertex has
three corners and three rows, a vertex inside a flat quad grid four corners and one row,
so the relight's cost grows with the rows (R) alone, and the corners' colours are one
gather of the rows' (``expand``). No Blender domain has R elements, hence the ID
property arrays (as texel bakes store theirs, ``texel_io``: a buffer read, saved as
they are, undone with the mesh).
"""

import dataclasses

import numpy as np

ROW_ATTRIBUTE = "_prt_row"  # INT CORNER: each face corner's row (only on a bake whose shading splits)
EXTRA = "_prt_rows"  # ID property group on the mesh: the rows past the vertices, by attribute name


@dataclasses.dataclass
class Split:
    """Rows of a mesh whose shading splits: ``corner_row`` (L,) int32 the row of each face
    corner, ``row_vertex`` (R,) int32 the vertex of each row (rows < V: the vertex
    itself)."""

    corner_row: np.ndarray
    row_vertex: np.ndarray

    @property
    def rows(self) -> int:
        return len(self.row_vertex)

    @property
    def vertices(self) -> int:
        """V: the rows that are the vertices themselves (the first V)."""
        return int(np.count_nonzero(self.row_vertex == np.arange(self.rows)))

    @property
    def split_vertices(self) -> int:
        """The vertices with more than one row."""
        return int(np.unique(self.row_vertex[self.vertices:]).size)

    def expand(self, per_row: np.ndarray) -> np.ndarray:
        """(L, ...) the values of each corner's row."""
        return per_row[self.corner_row]


def corner_normals(mesh) -> np.ndarray:
    """(L, 3) float32 local normals Blender shades each face corner with."""
    out = np.empty(len(mesh.loops) * 3, dtype=np.float32)
    mesh.corner_normals.foreach_get("vector", out)
    return out.reshape(-1, 3)


def find(mesh, corner_vertex: np.ndarray) -> Split | None:
    """The rows of ``mesh`` (the shown surface; ``corner_vertex`` (L,) the vertex of each
    face corner) where its shading splits at some vertex, else None. Corners share a
    row when they have one vertex and a normal within ``SAME_NORMAL`` of the row's first
    corner's (coplanar flat faces' normals differ in their last bits)."""
    if getattr(mesh, "normals_domain", "CORNER") == "POINT" or not len(mesh.loops):
        return None
    normals = corner_normals(mesh).astype(np.float64)
    return _from_leaders(_leaders(corner_vertex.astype(np.int64), normals), corner_vertex, len(mesh.vertices))


def _from_leaders(leader: np.ndarray, corner_vertex: np.ndarray, count: int) -> Split | None:
    """The rows of corners grouped by ``leader`` (L,): each corner's group's lowest corner
    (``_leaders``), or None where every vertex has one group."""
    leaders, group_of = np.unique(leader, return_inverse=True)
    group_vertex = corner_vertex[leaders].astype(np.int64)
    if len(leaders) == np.unique(group_vertex).size:
        return None  # one normal at every vertex: nothing splits
    # Each vertex's first group (led by its lowest corner) is its own row; the rest follow V.
    lowest = np.full(count, len(corner_vertex), dtype=np.int64)
    np.minimum.at(lowest, group_vertex, leaders)
    primary = leaders == lowest[group_vertex]
    row = np.empty(len(leaders), dtype=np.int64)
    row[primary] = group_vertex[primary]
    extra = np.flatnonzero(~primary)
    extra = extra[np.lexsort((leaders[extra], group_vertex[extra]))]
    row[extra] = count + np.arange(extra.size)
    row_vertex = np.concatenate([np.arange(count), group_vertex[extra]]).astype(np.int32)
    return Split(row[group_of.ravel()].astype(np.int32), row_vertex)


UNFIT = "unfit"  # Common.rows of shapes whose faces differ: no one set of rows fits them


class Common:
    """The rows one set of shapes of a mesh share (a bake of every key, baked frames): a
    row per vertex and normal it has in any of them, so at every shape each row's
    corners share one normal. ``add`` each shown surface; ``rows()`` the Split, None
    (one normal per vertex in all, or modifiers that give the first shape other corners
    than the base mesh's, as a one-shape bake then bakes per vertex), or ``UNFIT`` where a
    later shape's corners are not the first's (a modifier that rebuilds the faces as
    the mesh moves)."""

    def __init__(self, base):
        self.base = base
        self.corner_vertex: np.ndarray | None = None
        self.group: np.ndarray | None = None  # (L,) int64 each corner's group over the shapes so far
        self.modified = self.unfit = False

    def add(self, mesh, corner_vertex: np.ndarray) -> None:
        """The shown ``mesh`` of one shape, ``corner_vertex`` (L,) the vertex of each of
        its corners."""
        if self.modified or self.unfit:
            return
        if self.corner_vertex is None and (len(mesh.vertices) != len(self.base.vertices)
                                           or len(corner_vertex) != len(self.base.loops)):
            self.modified = True
            return
        if self.corner_vertex is not None and not np.array_equal(corner_vertex, self.corner_vertex):
            self.unfit = True
            return
        self.corner_vertex = corner_vertex
        if getattr(mesh, "normals_domain", "CORNER") == "POINT" or not len(corner_vertex):
            leader = corner_vertex.astype(np.int64)  # one group per vertex
        else:
            leader = _leaders(corner_vertex.astype(np.int64), corner_normals(mesh).astype(np.float64))
        if self.group is None:
            self.group = leader
        else:  # corners stay together only where every shape keeps them together
            self.group = np.unique(np.stack([self.group, leader], axis=1), axis=0, return_inverse=True)[1].ravel()

    def rows(self):
        if self.unfit:
            return UNFIT
        if self.group is None:  # no shape, or modified
            return None
        lowest = np.full(int(self.group.max(initial=-1)) + 1, len(self.group), dtype=np.int64)
        np.minimum.at(lowest, self.group, np.arange(len(self.group)))
        return _from_leaders(lowest[self.group], self.corner_vertex, len(self.base.vertices))


SAME_NORMAL = 1.0 - 1e-6  # cosine: corners within 0.08 degrees of their row's first share it


def _leaders(corner_vertex: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """(L,) the corner leading each corner's row: in rounds, each vertex's lowest corner
    not yet placed leads, and takes every unplaced corner of its vertex whose normal is
    within ``SAME_NORMAL`` of its own (a round per distinct normal at a vertex)."""
    leader = np.full(len(corner_vertex), -1, dtype=np.int64)
    lead_of_vertex = np.zeros(int(corner_vertex.max(initial=0)) + 1, dtype=np.int64)
    while (open_ := np.flatnonzero(leader < 0)).size:
        _, first = np.unique(corner_vertex[open_], return_index=True)
        heads = open_[first]  # ``open_`` is in corner order: the lowest open corner of each vertex
        lead_of_vertex[corner_vertex[heads]] = heads
        lead = lead_of_vertex[corner_vertex[open_]]
        close = np.einsum("ij,ij->i", normals[open_], normals[lead]) >= SAME_NORMAL
        close |= open_ == lead  # a corner leads itself, whatever its normal (zero, not finite)
        leader[open_[close]] = lead[close]
    return leader


def row_normals(mesh, split: Split, vertex_normals: np.ndarray) -> np.ndarray:
    """(R, 3) float32 local normals of the rows: each row's corners' (the first corner's;
    a vertex no face uses keeps its ``vertex_normals`` (V, 3) one)."""
    out = vertex_normals.astype(np.float32)
    out = np.concatenate([out, np.zeros((split.rows - len(out), 3), dtype=np.float32)])
    normals = corner_normals(mesh)
    order = np.arange(len(split.corner_row))[::-1]  # the lowest corner written last, so it wins
    out[split.corner_row[order]] = normals[order]
    return out


# --------------------------------------------------------------------------- storage

def write(mesh, split: Split | None) -> None:
    """Record ``split`` on ``mesh`` (the corners' rows, the extra rows' vertices), or
    remove any earlier one (None)."""
    clear(mesh)
    if split is None:
        return
    attr = mesh.attributes.new(ROW_ATTRIBUTE, "INT", "CORNER")
    attr.data.foreach_set("value", split.corner_row.astype(np.int32))
    mesh[EXTRA] = {"vertex": np.ascontiguousarray(split.row_vertex[len(mesh.vertices):], dtype=np.int32)}


def clear(mesh) -> None:
    attr = mesh.attributes.get(ROW_ATTRIBUTE)
    if attr is not None:
        mesh.attributes.remove(attr)
    if EXTRA in mesh:
        del mesh[EXTRA]


def stored(mesh) -> Split | None:
    """The split a bake recorded on ``mesh``, or None (a bake per vertex); KeyError when
    the record is incomplete or does not fit the mesh."""
    attr = mesh.attributes.get(ROW_ATTRIBUTE)
    if attr is None:
        return None
    if attr.domain != "CORNER" or attr.data_type != "INT" or EXTRA not in mesh or "vertex" not in mesh[EXTRA]:
        raise KeyError(ROW_ATTRIBUTE)
    corner_row = np.empty(len(mesh.loops), dtype=np.int32)
    attr.data.foreach_get("value", corner_row)
    extra_vertex = np.frombuffer(mesh[EXTRA]["vertex"], dtype=np.int32)
    count = len(mesh.vertices)
    row_vertex = np.concatenate([np.arange(count, dtype=np.int32), extra_vertex])
    if (corner_row.size and (corner_row.min() < 0 or corner_row.max() >= len(row_vertex))) or (
            extra_vertex.size and (extra_vertex.min() < 0 or extra_vertex.max() >= count)):
        raise KeyError(ROW_ATTRIBUTE)
    return Split(corner_row, row_vertex)


def write_extra(mesh, name: str, values: np.ndarray) -> None:
    """The extra rows' (E, ...) values of attribute ``name`` (float32)."""
    mesh[EXTRA][name] = np.ascontiguousarray(values, dtype=np.float32).ravel()


def extra_rows(mesh) -> int:
    """E: the rows past the vertices (0 on a bake per vertex)."""
    return len(mesh[EXTRA]["vertex"]) if EXTRA in mesh and "vertex" in mesh[EXTRA] else 0


def read_extra(mesh, name: str, columns: int) -> np.ndarray:
    """(E, columns) float32 of attribute ``name``'s extra rows; KeyError if missing."""
    rows = extra_rows(mesh)
    if not rows:
        return np.zeros((0, columns), dtype=np.float32)
    stored_values = mesh[EXTRA].get(name)
    if stored_values is None:
        raise KeyError(name)
    flat = np.frombuffer(stored_values, dtype=np.float32)
    if flat.size != rows * columns:
        raise KeyError(name)
    return flat.reshape(rows, columns)


def extra_names(mesh) -> list:
    """The attributes with extra rows stored beside them."""
    return sorted(k for k in mesh[EXTRA].keys() if k != "vertex") if EXTRA in mesh else []


def full_rows(mesh, name: str) -> np.ndarray:
    """(R,) or (R, 3) float32 of the stored FLOAT or FLOAT_VECTOR POINT attribute ``name``
    and its extra rows."""
    attr = mesh.attributes[name]
    width = 1 if attr.data_type == "FLOAT" else 3
    values = np.empty(len(mesh.vertices) * width, dtype=np.float32)
    attr.data.foreach_get("value" if width == 1 else "vector", values)
    rows = np.concatenate([values.reshape(-1, width), read_extra(mesh, name, width)])
    return rows[:, 0] if width == 1 else rows


def take_all(mesh) -> dict:
    """Remove the extra rows from ``mesh`` and return them (name -> copy) for ``put_all``:
    Blender's glTF exporter writes a mesh's custom properties as JSON extras."""
    if EXTRA not in mesh:
        return {}
    group = mesh[EXTRA]
    dtypes = {"vertex": np.int32}
    taken = {k: np.array(np.frombuffer(group[k], dtype=dtypes.get(k, np.float32))) for k in group.keys()}
    del mesh[EXTRA]
    return taken


def put_all(mesh, taken: dict) -> None:
    """Put back what ``take_all`` took."""
    if taken:
        mesh[EXTRA] = dict(taken)
