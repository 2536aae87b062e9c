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
``clear_counts`` counts, for each ray, the planes it clears. The light the planes hide
from an open sky needs no ray: ``below_sums`` adds, plane by plane, the wedge of the
hemisphere each hides, projected on the SH once per tilt (``wedge_table``) and turned to
the plane's azimuth, so the planes add no noise; the traced rays carry only what the
geometry blocks above the planes (``visibility``). A face tilted by t from the
receiver's normal hides only directions lower than sin t above its horizon (a ray of
height z = n . w > sin t clears it), so only the rays near the horizon are checked: on a
smooth mesh, faces a few degrees off, about 1 % of the cosine-weighted rays. The counts are whole numbers,
so the sums weighted by them stay exact (``visibility``), and the weight is divided out
once per receiver, at the end.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from . import geometry, sh

__all__ = ["FacePlanes", "PlaneSlice", "clear_counts", "below_sums", "wedge_table"]

_SAME = 1.0 - 1e-9  # a face whose normal is the receiver's: every ray above one is above the other
_MARGIN = 1e-5  # past the float32 rounding of a ray's direction: a ray this much higher clears for sure


class PlaneSlice:
    """The planes of a slice of receivers: ``offsets`` (n + 1,) into ``normals`` (C, 3)
    float32 unit; ``faces`` (n,) planes per receiver (1 where there are none, so that
    the weight counts = faces is 1); ``reach`` (n,) the height (n . w) below which a ray
    may miss one of its planes (-1: none can), ``tilts`` (C,) each plane's own."""

    def __init__(self, offsets: np.ndarray, normals: np.ndarray, faces: np.ndarray, reach: np.ndarray,
                 tilts: np.ndarray) -> None:
        self.offsets = offsets
        self.normals = normals
        self.faces = faces
        self.reach = reach
        self.tilts = tilts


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
        self._keep(face_normals, corner_row[keep], corner_face[keep], normals[rows])

    @classmethod
    def on_faces(cls, positions: np.ndarray, triangles: np.ndarray, offsets: np.ndarray, faces: np.ndarray,
                 normals: np.ndarray, rows: np.ndarray) -> FacePlanes:
        """The planes of receivers that sample a surface (``positions`` (P, 3),
        ``triangles`` (F, 3)): receiver r is shaded on the triangles ``faces[offsets[r]:
        offsets[r + 1]]``, with its unit normal ``normals[r]``; ``rows`` the receivers baked."""
        planes = cls.__new__(cls)
        face_normals = sh.lengths_and_units(geometry.triangle_normals(positions, triangles))[1]
        counts = np.diff(offsets)[rows]
        corner_row = np.repeat(np.arange(rows.size), counts)
        starts = np.repeat(offsets[:-1][rows] - np.concatenate([[0], np.cumsum(counts)[:-1]]), counts)
        corner_face = faces[np.arange(int(counts.sum())) + starts]
        usable = np.all(np.isfinite(face_normals[corner_face]), axis=1) & (
            np.abs(face_normals[corner_face]).sum(axis=1) > 0)
        planes._keep(face_normals, corner_row[usable], corner_face[usable], normals[rows])
        return planes

    def _keep(self, face_normals: np.ndarray, corner_row: np.ndarray, corner_face: np.ndarray,
              row_normals: np.ndarray) -> None:
        """Keep, per row, its corners' face normals where one differs from the row's."""
        rows = len(row_normals)
        order = np.argsort(corner_row, kind="stable")
        corner_row, corner_face = corner_row[order], corner_face[order]
        plane = face_normals[corner_face]
        cosine = np.einsum("ij,ij->i", plane, row_normals[corner_row])
        differs = cosine < _SAME
        creased = np.zeros(rows, dtype=bool)
        creased[corner_row[differs]] = True
        kept = creased[corner_row]
        self.faces = np.bincount(corner_row[kept], minlength=rows).astype(np.int64)
        self._offsets = np.concatenate([[0], np.cumsum(self.faces)])
        self._normals = plane[kept].astype(np.float32)
        tilt = np.where(cosine > 0.0, np.sqrt(np.maximum(1.0 - cosine * cosine, 0.0)), 1.0) + _MARGIN
        self._tilts = tilt[kept]
        self.reach = np.full(rows, -1.0)
        np.maximum.at(self.reach, corner_row[kept], self._tilts)
        self.creased = int(np.count_nonzero(self.faces))

    def take(self, rows: np.ndarray) -> PlaneSlice | None:
        """The planes of ``rows`` (indices into the baked rows), or None when none of
        them keeps any."""
        faces = self.faces[rows]
        if not faces.any():
            return None
        offsets = np.concatenate([[0], np.cumsum(faces)])
        starts = np.repeat(self._offsets[rows] - offsets[:-1], faces)
        index = np.arange(offsets[-1]) + starts
        return PlaneSlice(offsets, self._normals[index], np.maximum(faces, 1),
                          np.where(faces > 0, self.reach[rows], -1.0), self._tilts[index])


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


_TILTS = 721  # nodes of the hidden-wedge table over tilts [0, pi]: a quarter degree apart


@functools.lru_cache(maxsize=4)
def wedge_table(order: int) -> np.ndarray:
    """(_TILTS, n2) float64: W(t) = (1/pi) * integral of y(w) (n . w) over the directions of
    the hemisphere about n = +Z that a face tilted by t toward +X hides (its plane
    sin(t) x + cos(t) z <= 0), at tilts t = k pi / (_TILTS - 1).

    For each azimuth phi the hidden heights are one interval of z (up to the plane, or
    from it, or all of [0, 1]), so Gauss-Legendre in z on that interval, times
    Gauss-Legendre in phi on each half where the interval's end is smooth, integrates it
    to far below float32 (the integrand is smooth in each piece)."""
    nz, nphi = max(16, order + 8), max(32, 2 * order + 16)
    xz, wz = np.polynomial.legendre.leggauss(nz)
    xp, wp = np.polynomial.legendre.leggauss(nphi)
    halves = [(np.pi / 2.0, 3.0 * np.pi / 2.0), (-np.pi / 2.0, np.pi / 2.0)]
    phi = np.concatenate([0.5 * (b - a) * xp + 0.5 * (a + b) for a, b in halves])
    wphi = np.concatenate([0.5 * (b - a) * wp for a, b in halves])
    k = np.cos(phi)
    table = np.zeros((_TILTS, order * order))
    for i, t in enumerate(np.linspace(0.0, np.pi, _TILTS)):
        c, s = math.cos(t), math.sin(t)
        q = np.abs(s * k) / max(abs(c), 1e-300)
        edge = q / np.sqrt(1.0 + q * q)  # the plane's height at this azimuth
        if c > 1e-12:
            lo, hi = np.zeros_like(k), np.where(k < 0.0, edge, 0.0)
        elif c < -1e-12:
            lo, hi = np.where(k > 0.0, edge, 0.0), np.ones_like(k)
        else:
            lo, hi = np.zeros_like(k), np.where(k <= 0.0, 1.0, 0.0)
        z = lo[:, None] + (hi - lo)[:, None] * 0.5 * (xz[None, :] + 1.0)
        weight = wphi[:, None] * (hi - lo)[:, None] * 0.5 * wz[None, :] * z / math.pi
        r = np.sqrt(np.maximum(1.0 - z * z, 0.0))
        w = np.stack([r * np.cos(phi)[:, None], r * np.sin(phi)[:, None], z], axis=-1).reshape(-1, 3)
        table[i] = weight.ravel() @ sh.basis(w, order)
    table.setflags(write=False)
    return table


def below_sums(frames_v: np.ndarray, planes: PlaneSlice, order: int) -> tuple[np.ndarray, np.ndarray]:
    """For each receiver of a slice (frames ``frames_v`` (n, 3, 3)), in its local frame:
    (n, n2) the sum over its F face planes of what each hides of the cosine-weighted
    hemisphere, projected on the SH, and (n,) the sum of the shares they hide; not yet
    divided by F. Each plane's is the table's wedge at its tilt (interpolated), turned
    about the normal to the plane's azimuth: exact, no direction sampled."""
    n = len(frames_v)
    out = np.zeros((n, order * order))
    count = np.zeros(n)
    owner = np.repeat(np.arange(n), np.diff(planes.offsets))
    if owner.size == 0:
        return out, count
    local = np.einsum("cji,cj->ci", frames_v[owner].astype(np.float64), planes.normals.astype(np.float64))
    tilt = np.arccos(np.clip(local[:, 2], -1.0, 1.0))
    at = tilt / np.pi * (_TILTS - 1)
    low = np.minimum(at.astype(np.int64), _TILTS - 2)
    frac = (at - low)[:, None]
    table = wedge_table(order)
    wedge = table[low] * (1.0 - frac) + table[low + 1] * frac
    across = np.hypot(local[:, 0], local[:, 1])
    safe = np.where(across > 0.0, across, 1.0)
    azimuth = (np.where(across > 0.0, local[:, 0] / safe, 1.0), np.where(across > 0.0, local[:, 1] / safe, 0.0))
    still = (np.ones(len(owner)), np.zeros(len(owner)))
    turned = sh.rotate_zyz_cs(wedge, azimuth, still, still)
    starts = planes.offsets[:-1][np.diff(planes.offsets) > 0]
    has = np.diff(planes.offsets) > 0
    out[has] = np.add.reduceat(turned, starts, axis=0)
    count[has] = np.add.reduceat(wedge[:, 0], starts) * math.sqrt(4.0 * math.pi)
    return out, count
