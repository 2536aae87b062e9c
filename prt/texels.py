"""Texels of a lightmap UV map: where each covered texel samples the surface, whether a
UV map can hold a texel bake at all, and gutters that keep filtered reads off empty
texels (pure numpy, no Blender).

Texel (i, j) of a ``resolution`` x ``resolution`` image covers UV [i, i + 1] x [j, j + 1]
divided by ``resolution``: column i along u, row j along v from the bottom (Blender's
image rows); its centre is ((i + 0.5), (j + 0.5)) / resolution. Flat index j * res + i.

* ``sample(uv, resolution)``: every texel whose footprint a triangle touches gets one
  sample on the surface: the texel's centre where a triangle holds it, else the nearest
  point of a triangle that touches the texel (so a chart's rim is sampled, never black),
  as the triangle and barycentric weights of its corners.
* ``overlapping(uv, resolution)``: the triangles holding a texel centre another holds.
* ``check_uv(uv, resolution)``: what makes a UV map unfit (not finite, outside [0, 1],
  triangles of no area, charts overlapping, or with no empty texel between them for a
  gutter), in words, with what to do; None when it fits.
* ``gutter_sources(covered)``: for every texel, the covered texel it copies (itself if
  covered, else a nearest one by jump flooding), so any per-texel array is dilated by
  one gather and no bilinear or mipmapped read at a chart's edge meets an empty texel.
* ``TexelGather``: where a bounce that hits a triangle reads the texels' transfer (the
  texel at the hit's lightmap UV); ``prt.targets.group`` lays texel receivers out as a
  bake group with it.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Iterator

import numpy as np
import numpy.typing as npt

from . import geometry

__all__ = ["TexelSamples", "sample", "check_uv", "make_lightmap_fix", "overlapping", "chart_labels",
           "gutter_sources", "TexelGather", "MAX_CANDIDATES"]

MAX_CANDIDATES = 1 << 22  # (triangle, texel) pairs looked at in one pass: bounds the memory
_INSIDE = 1e-9  # texels: a centre this far inside an edge (or further) is inside


@dataclasses.dataclass(frozen=True)
class TexelSamples:
    """One sample per covered texel, in ascending flat texel order: ``texels`` (S,) flat
    indices, ``triangles`` (S,) the triangle sampled, ``barycentric`` (S, 3) float64
    weights of its corners, ``inside`` (S,) whether the texel's centre lies in that
    triangle (else the sample is the triangle's point nearest to the centre)."""

    resolution: int
    texels: np.ndarray
    triangles: np.ndarray
    barycentric: np.ndarray
    inside: np.ndarray

    def covered(self) -> np.ndarray:
        """(res, res) bool image, rows from the bottom: the texels with a sample."""
        mask = np.zeros(self.resolution * self.resolution, dtype=bool)
        mask[self.texels] = True
        return mask.reshape(self.resolution, self.resolution)

    @functools.cached_property
    def pixel_rows(self) -> np.ndarray:
        """(res * res,) int64: the sample (its row in ``texels`` order) each texel of the
        image copies: itself where covered, else a nearest covered one (``gutter_sources``;
        made once, for the bounce's gather and the light image alike)."""
        row_of_texel = np.full(self.resolution * self.resolution, -1, dtype=np.int64)
        row_of_texel[self.texels] = np.arange(len(self.texels))
        return row_of_texel[gutter_sources(self.covered()).ravel()]

    def interpolate(self, corner_values: npt.ArrayLike) -> np.ndarray:
        """Per-corner values (F, 3, ...) (positions, normals, UVs) at the samples: (S, ...)."""
        v = np.asarray(corner_values, dtype=np.float64)[self.triangles]
        w = self.barycentric.reshape(self.barycentric.shape + (1,) * (v.ndim - 2))
        return np.sum(v * w, axis=1)


def _checked_uv(uv: npt.ArrayLike, resolution: int) -> np.ndarray:
    u = np.asarray(uv, dtype=np.float64)
    if u.ndim != 3 or u.shape[1:] != (3, 2):
        raise ValueError(f"uv must be (F, 3, 2) per-corner UV coordinates, got shape {u.shape}")
    if isinstance(resolution, bool) or not isinstance(resolution, (int, np.integer)) or not 1 <= resolution <= 16384:
        raise ValueError(f"resolution must be a whole number of texels from 1 to 16384, got {resolution!r}")
    return u


def _candidates(texel_uv: np.ndarray, resolution: int, first: int,
                last: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(triangle, texel x, texel y) of every texel in the bounding boxes of triangles
    ``first`` .. ``last - 1`` (texel units), a triangle's texels in one run, and the
    runs' lengths."""
    lo, hi = _bbox(texel_uv[first:last], resolution)
    width = hi[:, 0] - lo[:, 0] + 1
    counts = width * (hi[:, 1] - lo[:, 1] + 1)
    owner = np.repeat(np.arange(first, last), counts)
    k = np.arange(int(counts.sum())) - np.repeat(np.cumsum(counts) - counts, counts)
    w = np.repeat(width, counts)
    return owner, np.repeat(lo[:, 0], counts) + k % w, np.repeat(lo[:, 1], counts) + k // w, counts


def _bbox(texel_uv: np.ndarray, resolution: int) -> tuple[np.ndarray, np.ndarray]:
    """Per triangle (texel units), the first and last texel (x, y) its bounding box meets."""
    lo = np.clip(np.floor(texel_uv.min(axis=1)).astype(np.int64), 0, resolution - 1)
    hi = np.maximum(np.clip(np.ceil(texel_uv.max(axis=1)).astype(np.int64) - 1, 0, resolution - 1), lo)
    return lo, hi


def _bbox_counts(texel_uv: np.ndarray, resolution: int) -> np.ndarray:
    lo, hi = _bbox(texel_uv, resolution)
    return (hi[:, 0] - lo[:, 0] + 1) * (hi[:, 1] - lo[:, 1] + 1)


def _batches(texel_uv: np.ndarray, resolution: int) -> Iterator[tuple[int, int]]:
    """Triangle ranges whose bounding boxes hold at most MAX_CANDIDATES texels in all
    (one triangle alone may hold more: it is its own batch)."""
    ends = np.cumsum(_bbox_counts(texel_uv, resolution))
    first = 0
    while first < len(texel_uv):
        base = ends[first - 1] if first else 0
        last = max(first + 1, int(np.searchsorted(ends, base + MAX_CANDIDATES, side="right")))
        yield first, min(last, len(texel_uv))
        first = last


def _edge_terms(corners: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per triangle (texel units, (N, 3, 2)): outward edge normals (N, 3, 2) (edge k runs
    from corner k to k + 1), their offsets n . a_k, and twice the signed area."""
    a, b = corners, np.roll(corners, -1, axis=1)
    edge = b - a
    area2 = edge[:, 0, 0] * (-edge[:, 2, 1]) - edge[:, 0, 1] * (-edge[:, 2, 0])
    normal = np.stack([edge[..., 1], -edge[..., 0]], axis=-1) * np.sign(area2)[:, None, None]
    return normal, np.einsum("nkd,nkd->nk", normal, a), area2


def _closest_point(corners: np.ndarray, point: np.ndarray) -> np.ndarray:
    """The triangle's point nearest to ``point`` (N, 2), for points outside it: the
    nearest of its three edges' nearest points."""
    a, b = corners, np.roll(corners, -1, axis=1)
    edge = b - a
    length2 = np.maximum(np.einsum("nkd,nkd->nk", edge, edge), 1e-300)
    t = np.clip(np.einsum("nkd,nkd->nk", point[:, None, :] - a, edge) / length2, 0.0, 1.0)
    nearest = a + t[..., None] * edge
    pick = np.argmin(np.sum((nearest - point[:, None, :]) ** 2, axis=-1), axis=1)
    return nearest[np.arange(len(point)), pick]


def _barycentric(corners: np.ndarray, point: np.ndarray) -> np.ndarray:
    a, b, c = corners[:, 0], corners[:, 1], corners[:, 2]
    v0, v1, v2 = b - a, c - a, point - a
    det = v0[:, 0] * v1[:, 1] - v0[:, 1] * v1[:, 0]
    wb = (v2[:, 0] * v1[:, 1] - v2[:, 1] * v1[:, 0]) / det
    wc = (v0[:, 0] * v2[:, 1] - v0[:, 1] * v2[:, 0]) / det
    w = np.clip(np.stack([1.0 - wb - wc, wb, wc], axis=1), 0.0, 1.0)
    return w / w.sum(axis=1, keepdims=True)


def _touching(texel_uv: np.ndarray, resolution: int, first: int, last: int) -> tuple[np.ndarray, ...]:
    """The (triangle, flat texel, centre inside, centre strictly inside) of one batch's
    pairs whose texel footprint the triangle covers some of (separating axes: the box's
    two and the three edge normals, unit, so heights are in texels; triangles of no area
    cover nothing). Each triangle's terms are made once and repeated along its run."""
    owner, x, y, counts = _candidates(texel_uv, resolution, first, last)
    normal, offset, area2 = _edge_terms(texel_uv[first:last])
    length = np.sqrt(np.einsum("fkd,fkd->fk", normal, normal))
    unit = normal / np.maximum(length, 1e-300)[..., None]
    offset = offset / np.maximum(length, 1e-300)
    reach = 0.5 * np.abs(unit).sum(axis=-1)
    cx, cy = x + 0.5, y + 0.5
    keep = np.repeat(np.abs(area2) > 0.0, counts)
    inside = np.ones(len(owner), dtype=bool)
    strictly = np.ones(len(owner), dtype=bool)
    for k in range(3):
        height = np.repeat(unit[:, k, 0], counts) * cx  # > 0: outside edge k
        height += np.repeat(unit[:, k, 1], counts) * cy
        height -= np.repeat(offset[:, k], counts)
        # Strictly: a triangle that meets a texel only along its border covers none of it.
        keep &= height < np.repeat(reach[:, k], counts) - _INSIDE
        inside &= height <= _INSIDE  # on an edge counts: either side may take it
        strictly &= height <= -_INSIDE
    return owner[keep], (y * resolution + x)[keep], inside[keep], strictly[keep]


def sample(uv: npt.ArrayLike, resolution: int) -> TexelSamples:
    """The texel samples of triangles with per-corner ``uv`` (F, 3, 2) at ``resolution``.
    Where several triangles hold a texel's centre (overlapping charts, which
    ``check_uv`` refuses) the lowest-numbered wins; among triangles that only touch it,
    the nearest."""
    texel_uv = _checked_uv(uv, resolution) * resolution
    keys, tris, points, flags = [], [], [], []
    for first, last in _batches(texel_uv, resolution):
        owner, texel, inside, _ = _touching(texel_uv, resolution, first, last)
        point = np.stack([texel % resolution + 0.5, texel // resolution + 0.5], axis=1)
        distance = np.zeros(len(texel))
        out = np.flatnonzero(~inside)  # the rim: only there is a nearest point sought
        if out.size:
            centre = point[out]
            point[out] = _closest_point(texel_uv[owner[out]], centre)
            distance[out] = np.sqrt(np.sum((point[out] - centre) ** 2, axis=1))
        keys.append((texel, distance, owner))
        tris.append(owner)
        points.append(point)
        flags.append(inside)
    if not keys:
        empty = np.zeros(0, dtype=np.int64)
        return TexelSamples(resolution, empty, empty, np.zeros((0, 3)), np.zeros(0, dtype=bool))
    texel = np.concatenate([k[0] for k in keys])
    distance = np.concatenate([k[1] for k in keys])
    owner = np.concatenate(tris)
    order = np.lexsort((owner, distance, texel))
    first_of = order[np.r_[True, texel[order][1:] != texel[order][:-1]]]
    point = np.concatenate(points)[first_of]
    chosen = owner[first_of]
    weights = _barycentric(texel_uv[chosen], point)
    return TexelSamples(resolution, texel[first_of], chosen, weights, np.concatenate(flags)[first_of])


def chart_labels(uv: npt.ArrayLike) -> np.ndarray:
    """(F,) chart of each triangle: triangles sharing an edge in UV (both corners at the
    same UV coordinates) are one chart; the label is the chart's lowest triangle."""
    u = np.asarray(uv, dtype=np.float64)
    count = len(u)
    if count == 0:
        return np.zeros(0, dtype=np.int64)
    corner = np.round(u * 2.0 ** 24).astype(np.int64).reshape(-1, 2)  # UV points equal to float32's step at 1
    _, point = np.unique(corner, axis=0, return_inverse=True)
    point = point.reshape(count, 3)
    a, b = point.ravel(), np.roll(point, -1, axis=1).ravel()
    edge = np.minimum(a, b) * (int(point.max()) + 1) + np.maximum(a, b)
    face = np.repeat(np.arange(count), 3)
    order = np.argsort(edge, kind="stable")
    same = edge[order][1:] == edge[order][:-1]
    return geometry.component_labels(count, face[order][:-1][same], face[order][1:][same])


def overlapping(uv: npt.ArrayLike, resolution: int) -> np.ndarray:
    """(F,) bool: the triangles of ``uv`` (F, 3, 2) holding a texel centre (strictly
    inside) that another triangle holds too, at ``resolution``: the overlaps
    ``check_uv`` refuses."""
    t = _checked_uv(uv, resolution) * resolution
    owners, centres = [np.zeros(0, np.int64)], [np.zeros(0, np.int64)]
    for first, last in _batches(t, resolution):
        owner, texel, _, strictly = _touching(t, resolution, first, last)
        owners.append(owner[strictly])
        centres.append(texel[strictly])
    owner, centre = np.concatenate(owners), np.concatenate(centres)
    shared = np.bincount(centre, minlength=resolution * resolution) > 1
    folded = np.zeros(len(t), dtype=bool)
    folded[owner[shared[centre]]] = True
    return folded


def make_lightmap_fix(resolution: int) -> str:
    """What a UV map unfit at ``resolution`` needs, in words: a lightmap laid out for it."""
    return (f"lay one out for it with PRT > Make Lightmap UV at Resolution {resolution} "
            f"(bpy.ops.prt.lightmap_uv(resolution={resolution})), or pick another UV map")


def check_uv(uv: npt.ArrayLike, resolution: int, name: str = "the UV map", fix: str | None = None) -> str | None:
    """Why ``uv`` (F, 3, 2) cannot hold a texel bake at ``resolution`` (a sentence that
    ends with ``fix``, what to do: by default ``make_lightmap_fix``), or None when every
    surface point has texels of its own: finite, inside [0, 1], no triangle of zero area,
    no texel centre in two triangles, and no covered texel of one chart beside (of its
    8 neighbours) one of another, so at least one empty texel lies between charts for a
    gutter."""
    u = _checked_uv(uv, resolution)
    fix = fix or make_lightmap_fix(resolution)
    if len(u) == 0:
        return f"{name} has no triangles; {fix}"
    if not np.all(np.isfinite(u)):
        return f"{name} has NaN or infinite coordinates; {fix}"
    outside = int(np.count_nonzero(np.any((u < 0.0) | (u > 1.0), axis=(1, 2))))
    if outside:
        return f"{name} reaches outside [0, 1] in {outside} triangle(s) (a lightmap's charts lie inside it); {fix}"
    t = u * resolution
    _, _, area2 = _edge_terms(t)
    flat = int(np.count_nonzero(np.abs(area2) <= 1e-12 * resolution * resolution))
    if flat:
        return f"{name} gives {flat} triangle(s) no area (zero-area charts: they would get no texels); {fix}"
    labels = chart_labels(u)
    held, chart = [], np.full(resolution * resolution, -1, dtype=np.int64)
    for first, last in _batches(t, resolution):
        owner, texel, _, strictly = _touching(t, resolution, first, last)
        held.append(texel[strictly])
        pairs = np.unique(texel * len(labels) + labels[owner])  # (texel, chart), sorted by texel
        texel_of, chart_of = pairs // len(labels), pairs % len(labels)
        first_pair = np.flatnonzero(np.r_[True, texel_of[1:] != texel_of[:-1]])
        where, count = texel_of[first_pair], np.diff(np.r_[first_pair, len(pairs)])
        found = np.where(count > 1, -2, chart_of[first_pair])  # -2: covered by two charts
        seen = chart[where]
        chart[where] = np.where((seen == -1) | (seen == found), found, -2)
    centres = np.concatenate(held)
    overlaps = int(np.count_nonzero(np.bincount(centres, minlength=1) > 1))
    if overlaps:
        return (f"{name} overlaps itself: {overlaps} texel centre(s) lie in two triangles, so two surface points "
                f"would share a texel; {fix}")
    close = _charts_touching(chart.reshape(resolution, resolution))
    if close:
        return (f"{name} puts charts closer than one texel at {resolution} x {resolution} ({close} texel(s) beside "
                f"another chart's, with no empty texel between them for a gutter); {fix}")
    return None


def _charts_touching(chart: np.ndarray) -> int:
    """How many covered texels of ``chart`` (chart label per texel, -1 empty, -2 covered
    by two charts) are covered by two charts or have a neighbour (of 8) of another."""
    h, w = chart.shape
    bad = chart == -2
    for dy, dx in ((0, 1), (1, -1), (1, 0), (1, 1)):  # each neighbour relation once
        ys, xs = slice(max(0, -dy), h - max(0, dy)), slice(max(0, -dx), w - max(0, dx))
        ys2, xs2 = slice(max(0, dy), h - max(0, -dy)), slice(max(0, dx), w - max(0, -dx))
        here, there = chart[ys, xs], chart[ys2, xs2]
        clash = (here >= 0) & (there >= 0) & (here != there)
        bad[ys, xs] |= clash
        bad[ys2, xs2] |= clash
    return int(np.count_nonzero(bad))


def gutter_sources(covered: npt.ArrayLike) -> np.ndarray:
    """(H, W) flat index of the covered texel each texel copies: itself where covered,
    else a nearest covered texel (jump flooding: log2 passes of 9 candidates, exact for
    the first rings, within a texel or two beyond). -1 everywhere if nothing is covered."""
    mask = np.asarray(covered, dtype=bool)
    if mask.ndim != 2:
        raise ValueError(f"covered must be a 2-D mask, got shape {mask.shape}")
    h, w = mask.shape
    if not mask.any():
        return np.full((h, w), -1, dtype=np.int64)
    yy, xx = np.mgrid[0:h, 0:w].astype(np.int64)
    far = 4 * (h + w)  # a seed this far off loses to any real one
    sx, sy = np.where(mask, xx, far), np.where(mask, yy, far)
    best_d = (sx - xx) ** 2 + (sy - yy) ** 2
    step = 1 << max(0, int(max(h, w) - 1).bit_length() - 1)
    steps = []
    while step >= 1:
        steps.append(step)
        step //= 2
    for step in steps + [1]:  # one more pass of 1 mends the flood's rare misses
        nx, ny = sx.copy(), sy.copy()
        for dy in (-step, 0, step):
            for dx in (-step, 0, step):
                if dx == 0 and dy == 0:
                    continue
                cx, cy = _shifted(sx, dx, dy, far), _shifted(sy, dx, dy, far)
                d = (cx - xx) ** 2 + (cy - yy) ** 2
                better = d < best_d
                np.copyto(nx, cx, where=better)
                np.copyto(ny, cy, where=better)
                np.copyto(best_d, d, where=better)
        sx, sy = nx, ny
    return sy * w + sx


def _shifted(seed: np.ndarray, dx: int, dy: int, fill: int) -> np.ndarray:
    """seed[y + dy, x + dx] at (y, x), ``fill`` where that falls outside."""
    h, w = seed.shape
    out = np.full_like(seed, fill)
    ys, yd = (slice(dy, h), slice(0, h - dy)) if dy >= 0 else (slice(0, h + dy), slice(-dy, h))
    xs, xd = (slice(dx, w), slice(0, w - dx)) if dx >= 0 else (slice(0, w + dx), slice(-dx, w))
    out[yd, xd] = seed[ys, xs]
    return out


class TexelGather:
    """``bounce.Gather`` for texel receivers: a hit reads the texel its lightmap UV (its
    triangle's corner UVs by barycentrics) falls in, through its gutter source, so the
    weight lands on a covered texel's receiver row. One entry per hit, not a bilinear
    four: a receiver's bounce averages hundreds of hits already, and against Cycles the
    two agree to 0.01 % (the cube on a 4-vertex floor: p95 4.84 % against 4.83 %), while
    the transport operator has a quarter of the entries (the bake at 256 x 256: 16.5 s
    against 9.1 s)."""

    width = 1  # receivers one hit reads

    def __init__(self, uv: npt.ArrayLike, samples: TexelSamples) -> None:
        self.uv = np.asarray(uv, dtype=np.float32)
        self.resolution = samples.resolution
        self.rows = samples.pixel_rows

    def __call__(self, faces: np.ndarray, bary: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        res = self.resolution
        at = np.einsum("hk,hkd->hd", bary, self.uv[faces]) * np.float32(res)
        x = np.clip(at[:, 0].astype(np.int64), 0, res - 1)
        y = np.clip(at[:, 1].astype(np.int64), 0, res - 1)
        return self.rows[y * res + x][:, None], np.ones((len(faces), 1), np.float32)
