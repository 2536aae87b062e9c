"""A vertex bake with a shape per shape key, as the live relight holds it.

It keeps every baked shape's transfer (``prt.shapes.ShapeTransfers``, the bounced part
too), normals and edges. On each relight it reads the key values; when they differ from
the last, it makes the shape shown from the baked ones alone: the coefficients
(``prt.shapes.key_coefficients``), the blended normals and edges (the frames the
transfer is turned into, the normals the lights see) and the blended transfer. Only
the lights' shadows need Blender's own surface: their ray scene is built from the
evaluated mesh, when a light asks. At a baked shape exactly (the basis, or one key at a
baked value) the transfer and normals are that shape's own, bit for bit.
"""

import bpy
import numpy as np

from ...prt import relight, shapes
from ..data import mesh_io, shape_keys, shown


class Shaped:
    """What a mesh baked at several shapes needs to relight the one shown."""

    def __init__(self, mesh, order: int, channels: int, baked: dict):
        rec = mesh.prt
        self.frames = baked.get("frames")  # a frame-step bake's frames, or None (shape keys)
        self.samples = shape_keys.samples(baked) if self.frames is None else []
        self.diagonals = shape_keys.diagonals(baked) if self.frames is None else {}
        self.names = baked.get("names", [])
        transfers, bounced, normals, edges = [], [], [], []
        for j in range(len(self.frames) if self.frames is not None else len(self.samples) + 1):
            transfer_prefix, bounced_prefix, normal_name, edge_name = mesh_io.shape_names(j)
            transfers.append(mesh_io.read_transfer(mesh, order, channels, transfer_prefix))
            if rec.bounces:
                bounced.append(mesh_io.read_transfer(mesh, order, channels, bounced_prefix))
            normals.append(mesh_io.read_vectors(mesh, normal_name))
            edges.append(mesh_io.read_vectors(mesh, edge_name))
        self.baked = shapes.BakedShapes(transfers, normals, edges, bounced or None)
        self.key_positions = [] if self.frames is not None else [
            shape_keys.coordinates(b) for b in shape_keys.key_blocks(mesh)]
        self.coefficients: np.ndarray | None = None
        self._last: tuple | None = None  # (values or (frame,), coefficients) last asked for
        self.now: shapes.Shown | None = None  # the shape shown, as last made

    def keys_edited(self, mesh) -> bool:
        """Whether a key's positions differ from those this was made with (a bake of
        frames holds no keys)."""
        if self.frames is not None:
            return False
        now = [shape_keys.coordinates(b) for b in shape_keys.key_blocks(mesh)]
        return len(now) != len(self.key_positions) or any(
            not np.array_equal(a, b) for a, b in zip(now, self.key_positions, strict=True))

    def coefficients_now(self, obj) -> np.ndarray:
        """The baked shapes' coefficients for the keys' values shown (the basis alone when
        the keys are no longer those baked: the stale check says so), or for the frame
        shown (the nearest baked frame outside their range: RESHAPED says so)."""
        if self.frames is not None:
            shown_at: tuple = (min(max(shown.frame_of(obj), self.frames[0]), self.frames[-1]),)
        else:
            shown_at = tuple(shape_keys.values(obj))
        if self._last is not None and self._last[0] == shown_at:  # asked twice per change: the handler, the relight
            return self._last[1]
        if self.frames is not None:
            c = shapes.frame_coefficients(self.frames, shown_at[0])
        elif len(shown_at) != len(self.names) - 1:
            c = np.eye(self.baked.count)[0]
        else:
            c = shapes.key_coefficients(shown_at, self.samples, self.diagonals)
        self._last = (shown_at, c)
        return c

    def update(self, obj) -> bool:
        """Make the shape shown current; True when it changed since the last call."""
        c = self.coefficients_now(obj)
        if self.coefficients is not None and np.array_equal(c, self.coefficients):
            return False
        self.coefficients = c
        self.now = self.baked.shown(c)
        return True

    def surface(self, albedo, make_surface) -> relight.Surface:
        """The shape shown's ``relight.Surface``, through the live relight's own
        ``make_surface`` (so a baked shape's normals are the bake's bits)."""
        assert self.now is not None
        surface = make_surface(self.now.normals, albedo, None)
        if self.now.bounced is None:
            return surface
        return relight.Surface(surface.albedo, surface.normals, self.now.bounced)


def shown_surface(obj, split=None):
    """(positions, normals) float64 of every vertex of the surface Blender shows for
    ``obj`` (with ``split``, the bake's ``corners.Split``: of every row, each with its
    corners' normal), in the bake's world frame (the object at its bake matrix, as the
    bake read it), normals zero where unusable: the shape the lights' shadows are traced
    on. None where the shown surface's corners are not the split's."""
    evaluated = obj.evaluated_get(bpy.context.evaluated_depsgraph_get()).data
    matrix = mesh_io.bake_matrix(obj.data.prt)
    if split is not None:
        if not mesh_io.fits(evaluated, split):
            return None
        positions, normals, valid, _ = mesh_io.split_surface(obj, evaluated, split, matrix)
        return positions, np.where(valid[:, None], normals, 0.0)
    positions, normals, valid = mesh_io.world_surface(obj, evaluated, matrix)
    return positions, np.where(valid[:, None], normals, 0.0)


def load(mesh):
    """A ``Shaped`` for ``mesh``'s bake, or None (one shape baked, or a texel bake)."""
    rec = mesh.prt
    baked = shape_keys.read_record(rec)
    if baked is None or rec.target == "TEXELS":
        return None
    return Shaped(mesh, rec.order, rec.channels, baked)
