"""Each corner shaded from its own face, as Cycles bakes a vertex.

Cycles bakes a vertex's light as the mean of its corners' (one corner per triangle at the
vertex), each shaded at the vertex with the vertex's (smooth) normal but on its own
triangle: a diffuse direction below that triangle's plane gives no light there
(``intern/cycles/kernel/closure/bsdf_diffuse.h``, ``bsdf_diffuse_sample``: a sampled
direction must lie above the geometric normal Ng). So where faces meet at an angle (a
crease, a coarse curve), a direction above the vertex normal's horizon but below one of
its faces' planes lights only the other corners: ray k of receiver v carries the weight

    m_vk = (the faces at v whose plane ray k clears) / (the faces at v).

Measured on a ridge of two faces sloping 30 degrees, under a uniform sky of 1: Cycles
gives 0.9324 at the ridge (4,096 samples), this weight (1 + cos 30 deg) / 2 = 0.9330, the
smooth normal alone 1.

``FacePlanes`` holds each receiver's face normals where one of them differs from the
receiver's normal (elsewhere every ray clears every plane, and the weight is 1);
``clear_counts`` counts, for each ray, the planes it clears. A face tilted by t from the
receiver's normal hides only directions lower than sin t above its horizon (a ray of
height z = n . w > sin t clears it), so only the rays near the horizon are checked: on a
smooth mesh, faces a few degrees off, about 1 % of the cosine-weighted rays. The counts are whole numbers,
so the sums weighted by them stay exact (``visibility``), and the weight is divided out
once per receiver, at the end.
"""

from __future__ import annotations

import numpy as np

from . import geometry, sh

__all__ = ["FacePlanes", "PlaneSlice", "clear_counts"]

_SAME = 1.0 - 1e-9  # a face whose normal is the receiver's: every ray above one is above the other
_MARGIN = 1e-5  # past the float32 rounding of a ray's direction: a ray this much higher clears for sure


class PlaneSlice:
    """The planes of a slice of receivers: ``offsets`` (n + 1,) into ``normals`` (C, 3)
    float32 unit; ``faces`` (n,) planes per receiver (1 where there are none, so that
    the weight counts = faces is 1); ``reach`` (n,) the height (n . w) below which a ray
    may miss one of its planes (-1: none can)."""

    def __init__(self, offsets: np.ndarray, normals: np.ndarray, faces: np.ndarray, reach: np.ndarray) -> None:
        self.offsets = offsets
        self.normals = normals
        self.faces = faces
        self.reach = reach


class FacePlanes:
    """Per receiver row: the unit normals (world space) of the triangles at it, kept only
    for rows where one of them differs from the row's own normal.

    ``faces`` (A,) how many planes each row has (0: none kept; its weight is 1);
    ``creased`` how many rows keep planes."""

    def __init__(self, positions: np.ndarray, normals: np.ndarray, triangles: np.ndarray, rows: np.ndarray) -> None:
        """``positions`` (V, 3) and unit ``normals`` (V, 3) of the receivers, ``triangles``
        (F, 3) indexing them, ``rows`` (A,) the receivers baked (the planes' rows)."""
        face_normals = sh.lengths_and_units(geometry.triangle_normals(positions, triangles))[1]
        usable = np.all(np.isfinite(face_normals), axis=1) & (np.abs(face_normals).sum(axis=1) > 0)
        row_of = np.full(len(positions), -1, dtype=np.int64)
        row_of[rows] = np.arange(rows.size)
        corner_row = row_of[triangles[usable]].ravel()
        corner_face = np.repeat(np.flatnonzero(usable), 3)
        keep = corner_row >= 0
        corner_row, corner_face = corner_row[keep], corner_face[keep]
        order = np.argsort(corner_row, kind="stable")
        corner_row, corner_face = corner_row[order], corner_face[order]
        plane = face_normals[corner_face]
        cosine = np.einsum("ij,ij->i", plane, normals[rows][corner_row])
        differs = cosine < _SAME
        creased = np.zeros(rows.size, dtype=bool)
        creased[corner_row[differs]] = True
        kept = creased[corner_row]
        self.faces = np.bincount(corner_row[kept], minlength=rows.size).astype(np.int64)
        self._offsets = np.concatenate([[0], np.cumsum(self.faces)])
        self._normals = plane[kept].astype(np.float32)
        tilt = np.where(cosine > 0.0, np.sqrt(np.maximum(1.0 - cosine * cosine, 0.0)), 1.0) + _MARGIN
        self.reach = np.full(rows.size, -1.0)
        np.maximum.at(self.reach, corner_row[kept], tilt[kept])
        self.creased = int(np.count_nonzero(self.faces))

    def take(self, rows: np.ndarray) -> PlaneSlice | None:
        """The planes of ``rows`` (indices into the baked rows), or None when none of
        them keeps any."""
        faces = self.faces[rows]
        if not faces.any():
            return None
        offsets = np.concatenate([[0], np.cumsum(faces)])
        starts = np.repeat(self._offsets[rows] - offsets[:-1], faces)
        normals = self._normals[np.arange(offsets[-1]) + starts]
        return PlaneSlice(offsets, normals, np.maximum(faces, 1), np.where(faces > 0, self.reach[rows], -1.0))


def clear_counts(dirs: np.ndarray, planes: PlaneSlice, heights: np.ndarray) -> np.ndarray:
    """(n, R) int64: for each receiver of a slice and each of its rays ``dirs`` (n, R, 3)
    float32, of heights ``heights`` (R,) (n . w, the shared set's local z), how many of
    its planes the ray clears (dot > 0); a ray above the receiver's ``reach``, and every
    ray of a receiver without planes, clears them all (its ``faces``: full weight). The
    dot products are taken in float64 from the float32 directions, elementwise: a ray's
    count never depends on the slice it is in."""
    n, rays = dirs.shape[:2]
    counts = np.repeat(planes.faces[:, None], rays, axis=1)
    row, ray = np.nonzero(heights[None, :] <= planes.reach[:, None])
    if row.size == 0:
        return counts
    each = np.diff(planes.offsets)[row]  # planes to check per (row, ray) pair
    starts = np.concatenate([[0], np.cumsum(each)[:-1]])
    plane = np.repeat(planes.offsets[:-1][row] - starts, each) + np.arange(int(each.sum()))
    d = dirs[np.repeat(row, each), np.repeat(ray, each)].astype(np.float64)
    p = planes.normals[plane].astype(np.float64)
    cleared = (d[:, 0] * p[:, 0] + d[:, 1] * p[:, 1] + d[:, 2] * p[:, 2]) > 0.0
    counts[row, ray] = np.add.reduceat(cleared.astype(np.int64), starts)
    return counts
