"""Interreflections from the shadow rays' hits (Sloan et al. 2002, section 4.3).

Bounce b adds, at vertex v, the light of bounce b-1 leaving the points its blocked rays
hit: T_b(v) = albedo(v) (1/R) sum_k T_{b-1}(h_vk), with T at a hit interpolated from its
triangle's vertices by barycentrics (the cosine-weighted pdf cancels the cosine and the
1/pi). No new rays. Stored as a sparse operator: entries (row v, column u, weight), with
weights summed over repeated (v, u) pairs; rows in increasing order, columns increasing
within a row, so a row's sum is taken in one fixed order however the bake was chunked.

A ray that hits a triangle's back face, or an occluder-only triangle, blocks light and
returns none (the baked transfer describes front faces of receivers only).
"""

from __future__ import annotations

import numpy as np

__all__ = ["Transport", "entries_from_hits"]

_BLOCK = 1 << 19  # entries gathered at once: bounds the (entries x n2) temporary


def entries_from_hits(rows, triangles, u, v, dirs, receiver_triangles, triangle_normals, rays: int):
    """Transport entries of one chunk's blocked rays.

    ``rows`` (H,) receiver index of each ray's vertex, ``triangles`` (H,) index of the hit
    triangle in the ray scene (receivers' triangles first), ``u``, ``v`` barycentrics,
    ``dirs`` (H, 3) ray directions; ``receiver_triangles`` (Fr, 3) vertex indices,
    ``triangle_normals`` (Fr, 3) their geometric normals. Returns (row, col, weight)
    sorted by (row, col) with repeats summed."""
    front = triangles < len(receiver_triangles)
    idx = np.nonzero(front)[0]
    faces = triangles[idx]
    front_facing = np.einsum("ij,ij->i", triangle_normals[faces], dirs[idx].astype(np.float64)) < 0.0
    idx, faces = idx[front_facing], faces[front_facing]
    bu, bv = u[idx].astype(np.float64), v[idx].astype(np.float64)
    bary = np.stack([1.0 - bu - bv, bu, bv], axis=1).clip(0.0, 1.0) / rays
    row = np.repeat(rows[idx], 3)
    col = receiver_triangles[faces].ravel()
    weight = bary.ravel()
    width = int(receiver_triangles.max()) + 1 if len(receiver_triangles) else 1
    key = row.astype(np.int64) * width + col
    unique, inverse = np.unique(key, return_inverse=True)
    return unique // width, unique % width, np.bincount(inverse.ravel(), weights=weight)


class Transport:
    """The sparse bounce operator: ``apply(values)[v] = sum_e w_e values[col_e]``."""

    def __init__(self, count: int, parts):
        """``count`` receivers; ``parts``: (row, col, weight) triples of chunks, given in
        increasing row order (chunks are vertex ranges)."""
        parts = [p for p in parts if len(p[0])]
        self.count = count
        if parts:
            self.rows = np.concatenate([p[0] for p in parts])
            self.cols = np.concatenate([p[1] for p in parts])
            self.weights = np.concatenate([p[2] for p in parts])
        else:
            self.rows = self.cols = np.zeros(0, dtype=np.int64)
            self.weights = np.zeros(0)

    @property
    def entries(self) -> int:
        return len(self.rows)

    @property
    def nbytes(self) -> int:
        return self.rows.nbytes + self.cols.nbytes + self.weights.nbytes

    def apply(self, values: np.ndarray) -> np.ndarray:
        """(count, ...) -> (count, ...): each row's weighted sum of the values it hits."""
        out = np.zeros((self.count,) + values.shape[1:])
        if not self.entries:
            return out
        starts = np.flatnonzero(np.r_[True, self.rows[1:] != self.rows[:-1]])
        bounds = np.r_[starts, self.entries]
        # Blocks end on row boundaries so every row is summed whole, in entry order.
        cut = np.searchsorted(bounds, np.arange(_BLOCK, self.entries, _BLOCK))
        block_starts = np.unique(np.r_[0, cut])
        for i, first in enumerate(block_starts):
            last = block_starts[i + 1] if i + 1 < len(block_starts) else len(starts)
            lo, hi = bounds[first], bounds[last]
            w = self.weights[lo:hi].reshape((-1,) + (1,) * (values.ndim - 1))
            gathered = w * values[self.cols[lo:hi]]
            out[self.rows[bounds[first:last]]] = np.add.reduceat(gathered, bounds[first:last] - lo, axis=0)
        return out
