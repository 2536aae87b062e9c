"""A lightmap UV layout by xatlas (the charting and packing Godot's LightmapGI and Bakery
use): charts cut by normal and area, packed tightly with a margin in texels at the
resolution the lightmap is for (pure numpy and the ``xatlas`` wheel, no Blender).

A Blender UV map holds one UV per face corner, so a polygon's triangles must share the
UVs of the corners they share; xatlas charts triangles, and may cut a quad along its
diagonal. ``layout`` glues such a polygon back into the chart that holds most of its
area (the other triangles unfolded onto it, as the surface lies), then packs the charts
once more, so the margins hold for the glued charts too. The charts keep half a margin
from the square's edges, so maps laid side by side in one atlas keep theirs apart.

Units: positions in any length unit (world space, so the charts follow the object's
scale), UVs in [0, 1] of the square lightmap, margins in texels of ``resolution``.
"""

from __future__ import annotations

import dataclasses
import importlib
from types import ModuleType
from typing import Any

import numpy as np
import numpy.typing as npt

from . import texels

__all__ = ["Layout", "layout", "missing"]

_PACK_TRIES = 10  # packs of the scale search (each a fraction of a second at 12k triangles)
_SLIVER = 0.05  # texels: the least height a glued triangle is unfolded with (never zero area)
_DETACH_ROUNDS = 4  # packs that may find folds and detach them; the last one's layout stands


@dataclasses.dataclass(frozen=True)
class Layout:
    """``uv`` (L, 2) float64 per corner (loop) in [0, 1]; ``charts`` how many; ``glued``
    polygons xatlas had cut and ``layout`` glued; ``detached`` polygons moved to charts
    of their own because their chart folded over them (a texel centre in two triangles);
    ``side`` texels a side the packed charts span (at most the resolution)."""

    uv: np.ndarray
    charts: int
    glued: int
    detached: int
    side: int


def missing() -> str | None:
    """Why xatlas cannot be imported (in words), or None when it can."""
    try:
        importlib.import_module("xatlas")
    except ImportError as err:
        return f"the xatlas wheel is not installed ({err})"
    return None


def layout(positions: npt.ArrayLike, triangles: npt.ArrayLike, corners: npt.ArrayLike, polygons: npt.ArrayLike,
           loops: int, resolution: int, margin: int) -> Layout:
    """Lay a mesh's lightmap out for ``resolution`` texels a side with ``margin`` empty
    texels (at least) between charts. ``positions`` (V, 3) vertex positions,
    ``triangles`` (T, 3) their vertex indices, ``corners`` (T, 3) the corner (loop) of
    each triangle's corners, ``polygons`` (T,) each triangle's polygon, ``loops`` the
    number of corners."""
    xatlas = importlib.import_module("xatlas")
    p = np.asarray(positions, dtype=np.float64)
    tri = np.asarray(triangles, dtype=np.int64).reshape(-1, 3)
    corner = np.asarray(corners, dtype=np.int64).reshape(-1, 3)
    polygon = np.asarray(polygons, dtype=np.int64)
    area = 0.5 * np.linalg.norm(np.cross(p[tri[:, 1]] - p[tri[:, 0]], p[tri[:, 2]] - p[tri[:, 0]]), axis=1)
    charted = _charted(xatlas, p, tri, resolution, margin)
    uv, glued = _glued(charted, p[tri], corner, polygon, area, loops)
    detached = 0
    for _ in range(_DETACH_ROUNDS):
        _spread(uv, corner)
        packed, charts, side = _packed(xatlas, uv, corner, resolution, margin)
        # At the lightmap's texels, and at twice as many: a fold found before a rescale moves it.
        folded = texels.overlapping(packed[corner], resolution) | texels.overlapping(packed[corner], 2 * resolution)
        if not folded.any():
            break
        detached += _detach(uv, corner, polygon, folded)
    return Layout(packed, charts, glued, detached, side)


def _charted(xatlas: ModuleType, positions: np.ndarray, triangles: np.ndarray, resolution: int,
             margin: int) -> np.ndarray:
    """(T, 3, 2) xatlas's charts of the triangles, per triangle corner, in its texels
    (a pack at about ``resolution``: only the charts' shapes are kept). Triangles xatlas
    leaves out (no area) come back with no UV area."""
    atlas = xatlas.Atlas()
    atlas.add_mesh(positions.astype(np.float32), triangles.astype(np.uint32))
    pack = xatlas.PackOptions()
    pack.resolution, pack.padding = resolution, margin
    atlas.generate(xatlas.ChartOptions(), pack)
    _, index, uv = atlas[0]
    return uv.astype(np.float64)[index.astype(np.int64)] * (atlas.width, atlas.height)


def _signed_area2(uv: np.ndarray) -> np.ndarray:
    """Twice the signed area of (N, 3, 2) triangles."""
    e1, e2 = uv[:, 1] - uv[:, 0], uv[:, 2] - uv[:, 0]
    return e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]


def _kept(charted: np.ndarray, polygon: np.ndarray, area: np.ndarray) -> np.ndarray:
    """(T,) whether each triangle lies in the chart holding most of its polygon's area
    (a triangle of no UV area is in no chart)."""
    flat = np.abs(_signed_area2(charted)) <= 1e-12
    chart = np.where(flat, -1, texels.chart_labels(charted))
    key = polygon * (len(chart) + 1) + chart + 1
    pairs, pair_of = np.unique(key, return_inverse=True)
    share = np.bincount(pair_of, weights=np.where(flat, -1.0, area))
    order = np.lexsort((-share, pairs // (len(chart) + 1)))  # per polygon, its largest share first
    first = order[np.r_[True, np.diff(pairs[order] // (len(chart) + 1)) != 0]]
    best = np.zeros(len(pairs), dtype=bool)
    best[first] = True
    return best[pair_of] & ~flat


def _glued(charted: np.ndarray, corner_positions: np.ndarray, corner: np.ndarray, polygon: np.ndarray,
           area: np.ndarray, loops: int) -> tuple[np.ndarray, int]:
    """(L, 2) one UV per corner (xatlas's texels) and how many polygons were glued: each
    polygon's triangles in its main chart keep xatlas's UVs, the others are unfolded,
    one shared edge at a time, from the corners already placed; a corner no unfolding
    reaches (a polygon of no area) gets a small triangle of its own, apart."""
    kept = _kept(charted, polygon, area)
    uv = np.zeros((loops, 2))
    known = np.zeros(loops, dtype=bool)
    uv[corner[kept]] = charted[kept]
    known[corner[kept]] = True
    glued = int(np.unique(polygon[~kept & np.isin(polygon, polygon[kept])]).size)
    # Each chart winds its own way (xatlas mirrors some): a polygon's glued triangles wind as its kept ones.
    winding = np.sign(np.bincount(polygon[kept], weights=_signed_area2(charted[kept]), minlength=len(area)))
    while True:
        placed = known[corner]
        todo = np.flatnonzero(placed.sum(axis=1) == 2)
        if not todo.size:
            break
        _unfold(uv, known, corner[todo], corner_positions[todo], np.argmin(placed[todo], axis=1),
                np.where(winding[polygon[todo]] < 0, -1.0, 1.0))
    _apart(uv, known, corner)
    return uv, glued


def _unfold(uv: np.ndarray, known: np.ndarray, corner: np.ndarray, positions: np.ndarray, free: np.ndarray,
            winding: np.ndarray) -> None:
    """Place each triangle's one free corner (index ``free``) from its two placed ones:
    the 3D triangle laid flat on the placed edge at that edge's UV scale, on the side
    that keeps the chart's ``winding``, at least ``_SLIVER`` texels high. A corner two
    triangles place at once takes the first."""
    rows = np.arange(len(corner))
    a, b = (free + 1) % 3, (free + 2) % 3
    pa, pb = uv[corner[rows, a]], uv[corner[rows, b]]
    edge3 = positions[rows, b] - positions[rows, a]
    to_c = positions[rows, free] - positions[rows, a]
    length3 = np.maximum(np.linalg.norm(edge3, axis=1), 1e-300)
    along = np.einsum("nd,nd->n", to_c, edge3) / length3
    height = np.linalg.norm(np.cross(to_c, edge3), axis=1) / length3
    edge2 = pb - pa
    length2 = np.linalg.norm(edge2, axis=1)
    unit = edge2 / np.maximum(length2, 1e-300)[:, None]
    scale = length2 / length3
    # (a, b, c) in cyclic order winds with the chart when c lies to the left of a -> b.
    left = np.stack([-unit[:, 1], unit[:, 0]], axis=1) * winding[:, None]
    pc = pa + (along * scale)[:, None] * unit + np.maximum(height * scale, _SLIVER)[:, None] * left
    target = corner[rows, free]
    _, first = np.unique(target, return_index=True)
    uv[target[first]] = pc[first]
    known[target[first]] = True


def _apart(uv: np.ndarray, known: np.ndarray, corner: np.ndarray) -> None:
    """Give each triangle with a corner still unplaced a small right triangle of its
    own (one texel a leg), each far from the charts and the others, for the packer."""
    lone = np.flatnonzero(~known[corner].all(axis=1))
    if not lone.size:
        return
    far = (uv[known].max(axis=0) if known.any() else np.zeros(2)) + 4.0
    offsets = far + np.stack([3.0 * np.arange(len(lone)), np.zeros(len(lone))], axis=1)
    shape = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    uv[corner[lone]] = offsets[:, None, :] + shape
    known[corner[lone]] = True


def _detach(uv: np.ndarray, corner: np.ndarray, polygon: np.ndarray, folded: np.ndarray) -> int:
    """Move each polygon holding a ``folded`` triangle out of its chart, each to a place
    of its own in a row past the charts (xatlas's texels), for the packer to lay apart;
    how many were moved."""
    moved = np.unique(polygon[folded])
    rows = np.flatnonzero(np.isin(polygon, moved))
    rank = np.searchsorted(moved, polygon[rows])
    low = np.full((len(moved), 2), np.inf)
    high = np.full((len(moved), 2), -np.inf)
    np.minimum.at(low, rank, uv[corner[rows]].min(axis=1))
    np.maximum.at(high, rank, uv[corner[rows]].max(axis=1))
    spacing = float((high - low).max()) + 4.0
    start = uv.max(axis=0) + 4.0
    shift = start + np.stack([spacing * np.arange(len(moved)), np.zeros(len(moved))], axis=1) - low
    loops, first = np.unique(corner[rows].ravel(), return_index=True)
    uv[loops] += shift[np.repeat(rank, 3)[first]]
    return len(moved)


def _spread(uv: np.ndarray, corner: np.ndarray) -> None:
    """Lay the charts (triangles joined by an edge in UV: ``texels.chart_labels``) apart
    on shelves, two texels between any two, so the packer sees each as an island of its
    own: charts that touched at a corner only would otherwise be packed as one, with no
    margin between them."""
    chart = texels.chart_labels(uv[corner])
    names, rank = np.unique(chart, return_inverse=True)
    points = uv[corner]
    low = np.full((len(names), 2), np.inf)
    high = np.full((len(names), 2), -np.inf)
    np.minimum.at(low, rank, points.min(axis=1))
    np.maximum.at(high, rank, points.max(axis=1))
    size = high - low + 2.0
    shelf = max(float(np.sqrt(np.sum(size[:, 0] * size[:, 1]))) * 2.0, float(size[:, 0].max()))
    start = np.cumsum(size[:, 0]) - size[:, 0]
    row = np.floor(start / shelf)
    at = np.stack([start - row * shelf, row * float(size[:, 1].max())], axis=1)
    loops, first = np.unique(corner.ravel(), return_index=True)
    uv[loops] += (at - low)[np.repeat(rank, 3)[first]]


def _pack_once(xatlas: ModuleType, uv: np.ndarray, corner: np.ndarray, margin: int, scale: float) -> Any:
    atlas = xatlas.Atlas()
    atlas.add_uv_mesh(uv.astype(np.float32), corner.astype(np.uint32))
    pack = xatlas.PackOptions()
    pack.resolution, pack.padding, pack.texels_per_unit = 0, margin, scale  # one atlas, as large as it needs
    atlas.generate(xatlas.ChartOptions(), pack)
    return atlas


def _packed(xatlas: ModuleType, uv: np.ndarray, corner: np.ndarray, resolution: int,
            margin: int) -> tuple[np.ndarray, int, int]:
    """The charts of ``uv`` (L, 2, texels) packed into ``resolution`` with ``margin``:
    ((L, 2) in [0, 1], charts, side). The scale is searched (geometrically, bisecting
    once bracketed) for the largest that xatlas packs into the square less a border of
    half the margin on each side, so that two maps laid side by side in an atlas still
    keep a margin between their charts."""
    inner = resolution - margin
    low, high, best, scale = 0.0, np.inf, None, 1.0
    for _ in range(_PACK_TRIES):
        atlas = _pack_once(xatlas, uv, corner, margin, scale)
        side = max(atlas.width, atlas.height)
        if side <= inner and scale > low:
            low, best = scale, atlas
        elif side > inner:
            high = min(high, scale)
        if high / max(low, 1e-300) < 1.005:
            break
        scale = np.sqrt(low * high) if 0.0 < low and high < np.inf else scale * inner / side * 0.998
    if best is None:
        raise ValueError(f"xatlas could not pack the charts into {resolution} x {resolution} texels")
    mapping, index, packed_uv = best[0]
    out = np.zeros_like(uv)
    border = 0.5 * margin
    out[mapping.astype(np.int64)] = (packed_uv.astype(np.float64) * (best.width, best.height) + border) / resolution
    if not np.allclose(out[corner], ((packed_uv[index.astype(np.int64)] * (best.width, best.height) + border)
                                     / resolution).reshape(corner.shape + (2,)), atol=1e-6):
        raise ValueError("xatlas split a corner between charts")  # never seen: a UV mesh's charts are its islands
    return np.clip(out, 0.0, 1.0), int(best.chart_count), int(max(best.width, best.height))
