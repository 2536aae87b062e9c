"""A vertex bake with a shape per shape key, as the live relight holds it.

It keeps every baked shape's transfer (``prt.shapes.ShapeTransfers``, the bounced part
too) and the keys' positions as baked. On each relight it reads the key values; when
they differ from the last, it reads the surface Blender shows (positions and normals of
the evaluated mesh, in the bake's frame, as the bake read them) and makes the transfer,
the normals and the lights' ray scene of that shape. At a baked shape exactly (the
basis, or one key at 1) the transfer and normals are that shape's own, bit for bit.
"""

import bpy
import numpy as np

from ..prt import frames, relight, shapes
from . import mesh_io, shape_keys


def _edges(mesh) -> np.ndarray:
    edges = np.empty(len(mesh.edges) * 2, dtype=np.int64)
    mesh.edges.foreach_get("vertices", edges)
    return edges.reshape(-1, 2)


class Shaped:
    """What a mesh baked at several shapes needs to relight the one shown."""

    def __init__(self, mesh, order: int, channels: int, baked: dict):
        rec = mesh.prt
        self.samples = shape_keys.samples(baked)
        self.neighbour = shapes.neighbours(_edges(mesh), len(mesh.vertices))
        self.rows = mesh_io.read_shown_rows(mesh)
        transfers, bounced, self.normals, baked_frames = [], [], [], []
        for j in range(len(self.samples) + 1):
            transfer_prefix, bounced_prefix, normal_name, position_name = mesh_io.shape_names(j)
            transfers.append(mesh_io.read_transfer(mesh, order, channels, transfer_prefix))
            if rec.bounces:
                bounced.append(mesh_io.read_transfer(mesh, order, channels, bounced_prefix))
            self.normals.append(mesh_io.read_vectors(mesh, normal_name))
            baked_frames.append(shapes.local_frames(mesh_io.read_vectors(mesh, position_name), self.normals[-1],
                                                    self.neighbour))
        self.transfers = shapes.ShapeTransfers(transfers, baked_frames)
        self.bounced = shapes.ShapeTransfers(bounced, baked_frames) if bounced else None
        self.key_positions = [shape_keys.coordinates(b) for b in shape_keys.key_blocks(mesh)]
        self.coefficients: np.ndarray | None = None
        self.transfer = self.bounced_now = None  # PackedTransfer of the shape shown
        self.normals_now = self.normals[0]
        self.shown_world = None  # (positions, normals) of every shown vertex, bake frame, for the ray scene
        self.pure = 0  # the baked shape shown exactly, or -1

    def keys_edited(self, mesh) -> bool:
        """Whether a key's positions differ from those this was made with."""
        now = [shape_keys.coordinates(b) for b in shape_keys.key_blocks(mesh)]
        return len(now) != len(self.key_positions) or any(
            not np.array_equal(a, b) for a, b in zip(now, self.key_positions, strict=True))

    def coefficients_now(self, obj) -> np.ndarray:
        """The baked shapes' coefficients for the keys' values shown (the basis alone when
        the keys are no longer those baked: the stale check says so)."""
        values = shape_keys.values(obj)
        if len(values) != len(shape_keys.read_record(obj.data.prt)["names"]) - 1:
            return np.eye(len(self.transfers.raw))[0]
        return shapes.key_coefficients(values, self.samples)

    def update(self, obj) -> bool:
        """Make the shape shown current; True when it changed since the last call."""
        c = self.coefficients_now(obj)
        if self.coefficients is not None and np.array_equal(c, self.coefficients):
            return False
        self.coefficients = c
        used = np.flatnonzero(c)
        self.pure = int(used[0]) if len(used) == 1 and c[used[0]] == 1.0 else -1
        self.shown_world = self._shown_world(obj)
        pairs = None
        if self.pure >= 0:
            self.normals_now = self.normals[self.pure]
        else:
            positions, normals = self._in_object_frame(obj, *self.shown_world)
            self.normals_now = normals
            pairs = shapes.frame_pairs(positions, normals, self.neighbour)
        self.transfer = self.transfers.blend(c, pairs)
        self.bounced_now = self.bounced.blend(c, pairs) if self.bounced is not None else None
        return True

    def _shown_world(self, obj):
        """(positions, normals) float64 of every vertex of the surface shown, in the bake's
        world frame (the object at its bake matrix), normals zero where unusable."""
        evaluated = obj.evaluated_get(bpy.context.evaluated_depsgraph_get()).data
        positions, normals, valid = mesh_io.world_surface(obj, evaluated, mesh_io.bake_matrix(obj.data.prt))
        return positions, np.where(valid[:, None], normals, 0.0)

    def _in_object_frame(self, obj, positions, normals):
        """The base vertices' shown positions and normals, float32, in the object's frame
        as the bake stored its own."""
        bake = mesh_io.bake_matrix(obj.data.prt)
        rotation = frames.rotation_part(bake)
        rows = self.rows if self.rows is not None else slice(None)
        p = ((positions[rows] - bake[:3, 3]) @ rotation).astype(np.float32)
        n = (normals[rows] @ rotation).astype(np.float32)
        return p, n

    def surface(self, albedo, make_surface) -> relight.Surface:
        """The shape shown's ``relight.Surface``, through the live relight's own
        ``make_surface`` (so a baked shape's normals are the bake's bits)."""
        surface = make_surface(self.normals_now, albedo, None)
        if self.bounced_now is None:
            return surface
        return relight.Surface(surface.albedo, surface.normals, self.bounced_now)


def load(mesh):
    """A ``Shaped`` for ``mesh``'s bake, or None (one shape baked, or a texel bake)."""
    rec = mesh.prt
    baked = shape_keys.read_record(rec)
    if baked is None or rec.target == "TEXELS":
        return None
    return Shaped(mesh, rec.order, rec.channels, baked)
