"""Interreflections from the shadow rays' hits (Sloan et al. 2002, section 4.3).

Bounce b adds, at vertex v, the light of bounce b-1 leaving the points its blocked rays
hit: T_b(v) = albedo(v) (1/R) sum_k T_{b-1}(h_vk), with T at a hit interpolated from its
triangle's vertices by barycentrics (the cosine-weighted pdf cancels the cosine and the
1/pi). No new rays. Stored as a sparse operator: entries (row v, column u, weight), three
per hit (the triangle's corners; for texel receivers, the texel at the hit's lightmap
UV), rows in increasing order and each row's entries in ray
order, so a row's sum is taken in one fixed order however the bake was chunked. The
gather runs in float32 (the transfer is stored in float32; the sum order is fixed).

A ray that hits a triangle's back face, or an occluder-only triangle, blocks light and
returns none (the baked transfer describes front faces of receivers only).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from typing import Protocol, TypeVar

import numpy as np

__all__ = ["Gather", "Receivers", "Transport", "entries_from_hits"]

_ENTRIES_PER_BLOCK = 1 << 15  # a block's indices, weights and scratch: about 0.5 MB

Entries = tuple[np.ndarray, np.ndarray, np.ndarray]  # transport entries: (row, col, weight), each (E,)
_Block = tuple[int, int, np.ndarray, np.ndarray]  # see Transport._row_blocks
_T = TypeVar("_T")
_R = TypeVar("_R")


class MapFn(Protocol):
    """``map_fn(fn, items)``: ``[fn(item) for item in items]``, perhaps on several threads
    (``raytrace.RayScene.map``)."""

    def __call__(self, fn: Callable[[_T], _R], items: Iterable[_T], /) -> list[_R]: ...


Gather = Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]
"""``gather(faces (H,), barycentric (H, 3) float32)`` -> (receiver columns (H, k), weights
(H, k) float32 summing to 1 per hit): whose transfer a hit on a receiver triangle reads."""


class Receivers:
    """What turning hits into entries needs: receiver triangles (Fr, 3), their
    geometric normals, the rays per receiver, and where a hit reads the transfer: the
    triangle's corners by barycentrics (receivers are the triangles' vertices), or
    ``gather`` (receivers that sample the surface, such as texels). The scene's
    triangles past these are occluders; ``occluding`` (Fr,) bool marks occluders among
    them too (a scene numbered otherwise, ``prt.moves``)."""

    def __init__(self, triangles: np.ndarray, normals: np.ndarray, rays: int, gather: Gather | None = None,
                 occluding: np.ndarray | None = None) -> None:
        self.triangles = triangles.astype(np.int32)
        self.normals = normals.astype(np.float32)
        self.rays = rays
        self.gather = gather
        self.occluding = occluding

    def columns(self, faces: np.ndarray, bary: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(columns (H, k), weights (H, k)) of hits on ``faces`` at ``bary``."""
        if self.gather is None:
            return self.triangles[faces], bary
        cols, weights = self.gather(faces, bary)
        return np.asarray(cols), np.asarray(weights, dtype=np.float32)


def entries_from_hits(rows: np.ndarray, triangles: np.ndarray, u: np.ndarray, v: np.ndarray, dirs: np.ndarray,
                      receivers: Receivers, share: np.ndarray | None = None) -> Entries:
    """Transport entries of one slice's blocked rays.

    ``rows`` (H,) the receiver row of each ray's vertex, in increasing order; ``triangles``
    (H,) the hit triangle in the ray scene (receivers' triangles first); ``u``, ``v``
    barycentrics; ``dirs`` (H, 3); ``share`` (H,) float32 the part of each ray's light
    its receiver keeps (its face planes', ``faceplanes``; None: all). Returns (row, col,
    float32 weight) sorted by (row, col), repeats summed: each row's entries in one fixed
    order."""
    front = triangles < len(receivers.triangles)
    if receivers.occluding is not None:
        front[front] = ~receivers.occluding[triangles[front]]
    idx = np.nonzero(front)[0]
    faces = triangles[idx]
    facing = np.einsum("ij,ij->i", receivers.normals[faces], dirs[idx]) < 0.0
    idx, faces = idx[facing], faces[facing]
    bu, bv = u[idx], v[idx]
    cols, weights = receivers.columns(faces, np.stack([1.0 - bu - bv, bu, bv], axis=1).clip(0.0, 1.0))
    weights = weights * (np.float32(1.0 / receivers.rays)
                         / np.maximum(weights.sum(axis=1, keepdims=True), np.float32(1e-30)))
    if share is not None:
        weights = weights * share[idx, None]
    row = np.repeat(rows[idx].astype(np.int64), cols.shape[1])
    col = cols.ravel().astype(np.int64)
    key = row << 32 | col
    unique, inverse = np.unique(key, return_inverse=True)
    weight = np.bincount(inverse.ravel(), weights=weights.ravel()).astype(np.float32)
    return unique >> 32, (unique & 0xFFFFFFFF).astype(np.int32), weight


class Transport:
    """The sparse bounce operator: ``apply(values)[v] = sum_e w_e values[col_e]``."""

    def __init__(self, count: int, parts: Iterable[Entries]) -> None:
        """``count`` receivers; ``parts``: (row, col, weight) triples of chunks, given in
        increasing row order (chunks are vertex ranges). A single part is used as is."""
        parts = [p for p in parts if len(p[0])]
        self.count = count
        if len(parts) == 1:
            self.rows, self.cols, self.weights = parts[0]
        elif parts:
            self.rows, self.cols, self.weights = (np.concatenate([p[i] for p in parts]) for i in range(3))
        else:
            self.rows = self.cols = np.zeros(0, dtype=np.int64)
            self.weights = np.zeros(0, dtype=np.float32)
        self.cols = self.cols.astype(np.int64, copy=False)  # int64 indices gather fastest
        self.weights = self.weights.astype(np.float32, copy=False)
        if np.any(self.rows[1:] < self.rows[:-1]):
            raise ValueError("transport entries must come in increasing row order")
        self._blocks: list[_Block] | None = None  # made by the first apply

    @property
    def entries(self) -> int:
        return len(self.rows)

    def apply(self, values: np.ndarray, map_fn: MapFn | None = None,
              dtype: type[np.floating] = np.float32) -> np.ndarray:
        """(N, ...) -> (count, ...): each row's weighted sum of the values it hits (N
        values, ``count`` of them unless the columns index another set), summed in
        ``dtype``.

        Entries go in blocks of whole rows, small enough that a block's columns, weights
        and scratch stay in cache while every value column (coefficient, channel) passes
        through them: a 1-D gather, a multiply and a 1-D ``reduceat`` each. Streaming all
        entries once per column instead is bound by memory, and a 2-D reduceat runs
        millions of tiny inner loops. ``map_fn(fn, items)`` may run blocks on several
        threads (they write disjoint rows); each row's sum is taken in entry order
        either way."""
        out = np.zeros((self.count,) + values.shape[1:])
        if not self.entries:
            return out
        columns: np.ndarray = np.ascontiguousarray(values.reshape(len(values), -1).T, dtype=dtype)
        flat = out.reshape(self.count, -1)

        def one(block: _Block) -> None:
            lo, hi, starts, targets = block
            cols, weights = self.cols[lo:hi], self.weights[lo:hi]
            scratch: np.ndarray = np.empty(hi - lo, dtype=dtype)
            sums: np.ndarray = np.empty(len(starts), dtype=dtype)
            for j in range(columns.shape[0]):
                np.take(columns[j], cols, out=scratch)
                np.multiply(scratch, weights, out=scratch)
                np.add.reduceat(scratch, starts, out=sums)
                flat[targets, j] = sums

        (map_fn or (lambda fn, items: [fn(i) for i in items]))(one, self._row_blocks())
        return out

    def _row_blocks(self) -> list[_Block]:
        """(first entry, end entry, row starts relative to the block, target rows) of
        blocks of about ``_ENTRIES_PER_BLOCK`` entries, cut only where a row begins."""
        if self._blocks is None:
            starts = np.flatnonzero(np.r_[True, self.rows[1:] != self.rows[:-1]])
            # The first row starting at or after each multiple of the block size; past the
            # last row's start there is none (that row is longer than what is left).
            cuts = np.unique(np.searchsorted(starts, np.arange(0, self.entries, _ENTRIES_PER_BLOCK)))
            bounds = np.r_[cuts[cuts < len(starts)], len(starts)]
            self._blocks = []
            for a, b in zip(bounds[:-1], bounds[1:], strict=True):
                lo = int(starts[a])
                hi = int(starts[b]) if b < len(starts) else self.entries
                self._blocks.append((lo, hi, starts[a:b] - lo, self.rows[starts[a:b]]))
        return self._blocks


class LightBounce:
    """Bounces any light leaving the group's receivers through a bake's transport: what
    the bake measured for the SH, applied to another light (a lamp's, which lights each
    receiver from its own direction and distance, so no SH at one point holds it).

    ``rows`` (A,) the group rows the transport's receivers are, in its order;
    ``albedo`` (A, 1 or 3); ``bounces`` how many the bake made; ``basis`` (T,) the rows
    the transport joins when the bake interpolated the others, and ``expand`` (T, ...) ->
    (A, ...) spreading basis values to every row (both None when every row was traced)."""

    def __init__(self, transport: Transport, rows: np.ndarray, albedo: np.ndarray, bounces: int,
                 basis: np.ndarray | None = None, expand: Callable[[np.ndarray], np.ndarray] | None = None) -> None:
        self.transport = transport
        self.rows = np.asarray(rows, dtype=np.int64)
        self.albedo = np.asarray(albedo, dtype=np.float64)
        self.bounces = int(bounces)
        self.basis = basis
        self.expand = expand
        self._index: np.ndarray | None = None

    def index_of(self, group_rows: np.ndarray) -> np.ndarray:
        """(R,) each group row's place among ``rows`` (-1: not a receiver of the transport)."""
        if self._index is None:
            self._index = np.full(int(self.rows.max(initial=-1)) + 1, -1, dtype=np.int64)
            self._index[self.rows] = np.arange(len(self.rows))
        group_rows = np.asarray(group_rows, dtype=np.int64)
        inside = group_rows < len(self._index)
        return np.where(inside, self._index[np.where(inside, group_rows, 0)], -1)

    def __call__(self, outgoing: np.ndarray) -> np.ndarray:
        """(A, C) the radiance the bounces add to each row, from the radiance ``outgoing``
        (A, C) its own light leaves every row with: bounce b gathers what bounce b - 1
        left the hit points with, times the row's albedo."""
        values = np.asarray(outgoing, dtype=np.float64)
        albedo = self.albedo
        if self.basis is not None:
            values, albedo = values[self.basis], albedo[self.basis]
        arrived = np.zeros_like(values)
        for _ in range(self.bounces):
            arriving = self.transport.apply(values, dtype=np.float64)
            arrived += arriving
            values = arriving * albedo
        if self.expand is not None:
            arrived = self.expand(arrived)
        return arrived * self.albedo
