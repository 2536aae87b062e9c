"""Mesh facts a bake decides on: exact convexity (nothing can occlude), triangle normals.

A closed, connected, edge-manifold surface whose every edge is convex (each face's
neighbour across an edge lies on or behind the face's plane) bounds a convex body
(Hadamard). A vertex normal inside the normal cone of such a surface has the whole body
below its tangent plane, so no ray leaving the surface can hit it: the cosine transfer
is then exact and a bake needs no rays.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

__all__ = ["triangle_normals", "vertex_normals", "is_convex", "locally_convex", "component_labels"]


def triangle_normals(positions: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Unnormalised right-handed normals (F, 3): (v1 - v0) x (v2 - v0); NaN where a
    corner is not finite (quietly: such vertices are reported where they are read)."""
    p = positions[triangles]
    with np.errstate(invalid="ignore", over="ignore"):
        return np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])


def vertex_normals(positions: npt.ArrayLike, triangles: npt.ArrayLike) -> np.ndarray:
    """(P, 3) unit area-weighted vertex normals of a triangle surface; zero where a
    vertex has none (no triangle, or only degenerate ones)."""
    p = np.asarray(positions, dtype=np.float64)
    t = np.asarray(triangles, dtype=np.int64).reshape(-1, 3)
    face = np.nan_to_num(triangle_normals(p, t))
    corners = np.repeat(face, 3, axis=0)
    n = np.stack([np.bincount(t.ravel(), weights=corners[:, i], minlength=len(p)) for i in range(3)], axis=1)
    length = np.linalg.norm(n, axis=1)
    return np.where(length[:, None] > 0.0, n / np.where(length > 0.0, length, 1.0)[:, None], 0.0)


def component_labels(count: int, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(count,) label of each of the nodes 0..count-1 joined by edges (a, b): the
    smallest node index of its connected component (an isolated node is its own).

    Union by hooking: every edge joining two trees hangs the larger root under the
    smaller (any one of them where several compete: a root only ever points to a smaller
    index, so no cycle forms, and a component's smallest node stays its root), then every
    node jumps to its root; a few rounds, each a handful of gathers and one scatter,
    whatever the graph's diameter."""
    label = np.arange(count)
    a, b = np.asarray(a, dtype=np.int64), np.asarray(b, dtype=np.int64)
    while True:
        ra, rb = label[a], label[b]
        split = ra != rb
        if not split.any():
            return label
        label[np.maximum(ra[split], rb[split])] = np.minimum(ra[split], rb[split])
        while True:  # every node to its root
            up = label[label]
            if np.array_equal(up, label):
                break
            label = up


def _one_body(face_of_twin: np.ndarray) -> bool:
    """Whether the faces of a closed manifold are all one connected surface, given for
    each directed edge (3 per face, in face order) the face across it."""
    count = len(face_of_twin) // 3
    return bool(np.all(component_labels(count, np.repeat(np.arange(count), 3), face_of_twin) == 0))


def is_convex(positions: npt.ArrayLike, triangles: npt.ArrayLike, tolerance: float = 1e-6) -> tuple[bool, str]:
    """Whether the surface is a closed convex body, exactly (within ``tolerance`` of its
    size), and a short reason when it is not."""
    p = np.asarray(positions, dtype=np.float64)
    t = np.asarray(triangles, dtype=np.int64).reshape(-1, 3)
    if len(t) < 4:
        return False, "fewer than 4 triangles"
    used = np.zeros(p.shape[0], dtype=bool)
    used[t.ravel()] = True
    corners = p[used]
    if not np.all(np.isfinite(corners)):
        return False, "non-finite vertices"
    size = float(np.linalg.norm(corners.max(axis=0) - corners.min(axis=0))) or 1.0
    # Directed edges a->b of every face; a closed manifold has each once, with its twin
    # b->a: each undirected edge then appears exactly twice, once each way.
    a = t.ravel()
    b = t[:, [1, 2, 0]].ravel()
    opposite = t[:, [2, 0, 1]].ravel()
    n = p.shape[0]
    undirected = np.minimum(a, b) * n + np.maximum(a, b)
    order = np.argsort(undirected, kind="stable")
    sorted_keys = undirected[order]
    starts = np.flatnonzero(np.r_[True, sorted_keys[1:] != sorted_keys[:-1]])
    counts = np.diff(np.r_[starts, len(sorted_keys)])
    pairs = starts[counts == 2]
    if np.any(counts > 2) or np.any(a[order[pairs]] == a[order[pairs + 1]]):
        return False, "not manifold (an edge is used twice in one direction)"
    if np.any(counts == 1):
        return False, "not closed (it has open edges)"
    twin = np.empty_like(order)
    twin[order[0::2]] = order[1::2]
    twin[order[1::2]] = order[0::2]
    normals = triangle_normals(p, t)
    length = np.linalg.norm(normals, axis=1)
    good = length > 1e-12 * size * size
    unit = np.where(good[:, None], normals / np.where(good, length, 1.0)[:, None], 0.0)
    # The twin face's far corner must not rise above this face's plane.
    height = np.einsum("ij,ij->i", np.repeat(unit, 3, axis=0), p[opposite[twin]] - p[a])
    if np.any(height > tolerance * size):
        return False, "not convex (it has a concave edge)"
    if not _one_body(twin // 3):
        return False, "several separate parts"
    return True, "convex"


def locally_convex(positions: npt.ArrayLike, normals: npt.ArrayLike, triangles: npt.ArrayLike,
                   tolerance: float = 1e-6) -> np.ndarray:
    """(V,) bool: every neighbour of the vertex (along a triangle edge) lies on or below
    its tangent plane (within ``tolerance`` of the edge's length). Only such a vertex
    can trust a clear probe: nearby geometry rising above the horizon, which a sparse
    probe can slip past, is exactly what this rules out."""
    p = np.asarray(positions, dtype=np.float64)
    n = np.asarray(normals, dtype=np.float64)
    t = np.asarray(triangles, dtype=np.int64).reshape(-1, 3)
    ok = np.ones(len(p), dtype=bool)
    if len(t) == 0:
        return ok
    a = t.ravel()
    b = np.roll(t, -1, axis=1).ravel()
    for start, end in ((a, b), (b, a)):
        edge = p[end] - p[start]
        rise = np.einsum("ij,ij->i", n[start], edge)
        length = np.linalg.norm(edge, axis=1)
        above = ~(rise <= tolerance * length)  # NaN counts as above: not trusted
        ok[start[above]] = False
    return ok
