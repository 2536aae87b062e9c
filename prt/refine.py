"""Texels traced sparsely where their light is smooth (for speed; pure numpy).

A lightmap samples the surface far more densely than its light varies, away from
contacts and edges. So a texel bake traces a coarse lattice first (texels whose x and y
are multiples of 2^levels), then goes finer a level at a time: each texel of the next
lattice lies halfway between two known texels along an axis, or at the centre of four;
it is interpolated from them (equal weights: bilinear at a midpoint) when they agree,
else traced. They agree when

* each is a covered texel with a usable normal, on the same smooth piece of surface:
  the texel's point lies within ``_FLAT`` of their spacing of where they put it, and its
  normal within ``_BEND`` of each of theirs (so nothing interpolates across a chart's
  edge, a fold or a gap between charts); and
* their blocked fractions (the share of each one's rays the group blocked) differ by no
  more than their Monte Carlo noise allows: ``_SIGMAS`` standard deviations of the
  difference of two R-ray estimates, plus ``_SLACK``.

An interpolated texel's transfer, direct and every bounce, is the same mean of its
sources' (which may be interpolated themselves, from a coarser level); its blocked
fraction too, for the next level's test. ``Bake`` asks ``first()`` for what to trace,
then, level by level, ``candidates(...)`` to probe and ``decide(...)`` which of them to
interpolate (a ``Fill``) and which to trace in full, until ``candidates`` returns None;
``Interpolation`` then resolves the fills into one operator from the traced rows.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from . import bounce

__all__ = ["Fill", "TexelRefine", "PartsRefine", "Interpolation", "LEVELS"]

LEVELS = 3        # the coarsest lattice: every 8th texel along each axis
_FLAT = 0.1       # a texel's point within this share of its sources' spacing of their mean
_BEND = np.cos(np.radians(20.0))
_SIGMAS = 2.0
_SLACK = 0.01


@dataclasses.dataclass(frozen=True)
class Fill:
    """Rows whose transfer is interpolated, not traced: row ``rows[i]`` is the sum of
    ``weights[i]`` (k, m) times the rows ``sources[i]`` (k, m) (known before it:
    traced, or filled by an earlier ``Fill``); padding has weight 0."""

    rows: np.ndarray
    sources: np.ndarray
    weights: np.ndarray

    def apply(self, values: np.ndarray) -> np.ndarray:
        """Fill these rows of ``values`` (N, ...) in place; returns ``values``."""
        if not len(self.rows):
            return values
        shape = (-1,) + (1,) * (values.ndim - 1)
        total = values[self.sources[:, 0]] * self.weights[:, 0].reshape(shape)
        for m in range(1, self.sources.shape[1]):
            used = np.flatnonzero(self.weights[:, m])  # a midpoint's padding is skipped
            if len(used) == len(self.rows):
                total += values[self.sources[:, m]] * self.weights[:, m].reshape(shape)
            elif len(used):
                total[used] += values[self.sources[used, m]] * self.weights[used, m].reshape(shape)
        values[self.rows] = total
        return values

    def shifted(self, offset: int) -> Fill:
        return Fill(self.rows + offset, self.sources + offset, self.weights)

    @staticmethod
    def merged(fills: list[Fill]) -> Fill:
        """One fill doing ``fills`` at once: none may read a row another fills (the parts
        of one level)."""
        fills = [f for f in fills if len(f.rows)]
        if not fills:
            return Fill(np.zeros(0, np.int64), np.zeros((0, 1), np.int64), np.zeros((0, 1)))
        if len(fills) == 1:
            return fills[0]
        width = max(f.sources.shape[1] for f in fills)
        sources = [np.pad(f.sources, ((0, 0), (0, width - f.sources.shape[1])), mode="edge") for f in fills]
        weights = [np.pad(f.weights, ((0, 0), (0, width - f.weights.shape[1]))) for f in fills]
        return Fill(np.concatenate([f.rows for f in fills]), np.concatenate(sources), np.concatenate(weights))


class TexelRefine:
    """The levels of one texel part, in its own rows (its samples' order): ``texels``
    (S,) flat indices of a ``resolution`` square, the samples' world ``points`` and unit
    ``normals`` (S, 3), ``valid`` (S,)."""

    def __init__(self, texels: np.ndarray, resolution: int, points: np.ndarray, normals: np.ndarray,
                 valid: np.ndarray, levels: int = LEVELS) -> None:
        self.resolution = resolution
        self.x, self.y = texels % resolution, texels // resolution
        self.points, self.normals, self.valid = points, normals, valid
        self.row_of = np.full(resolution * resolution, -1, dtype=np.int64)
        self.row_of[texels] = np.arange(len(texels))
        self.level = np.minimum(_trailing_zeros(self.x, levels), _trailing_zeros(self.y, levels))
        self.levels = levels
        self.fraction = np.zeros(len(texels))  # blocked fraction, traced or interpolated
        self.filled = np.zeros(0, np.int64)
        self.next_level = levels - 1

    def first(self) -> np.ndarray:
        return np.flatnonzero(self.level == self.levels)

    def candidates(self, fraction: np.ndarray) -> np.ndarray | None:
        """The next level's rows, to be probed, or None when every row is known;
        ``fraction`` (S,): the blocked share of each row's rays traced so far (the rows
        the last level traced in full are recorded)."""
        if self.next_level < 0:
            return None
        done = np.flatnonzero(self.level > self.next_level)
        own = np.setdiff1d(done, self.filled, assume_unique=True)
        self.fraction[own] = fraction[own]
        return np.flatnonzero(self.level == self.next_level)

    def decide(self, fraction: np.ndarray, probe: int, rays: int) -> tuple[Fill, np.ndarray]:
        """After the candidates' probes (``fraction`` of their ``probe`` rays; the
        known rows' of ``rays``): the candidates interpolated, and those to trace in full."""
        rows = np.flatnonzero(self.level == self.next_level)
        sources, weights = self._sources(rows, 1 << self.next_level)
        ok = self._agree(rows, sources, weights, fraction[rows], probe, rays)
        fill = Fill(rows[ok], sources[ok], weights[ok])
        fill.apply(self.fraction)
        self.filled = np.concatenate([self.filled, fill.rows])
        self.next_level -= 1
        return fill, rows[~ok]

    def _sources(self, rows: np.ndarray, step: int) -> tuple[np.ndarray, np.ndarray]:
        """(k, 4) rows of the coarser lattice around each row (-1: not covered or off
        the image) and their weights (k, 4): two at a midpoint, four at a centre."""
        x, y, res = self.x[rows], self.y[rows], self.resolution
        off_x, off_y = (x // step) % 2 == 1, (y // step) % 2 == 1
        sx = np.stack([x - step, x + step, x - step, x + step], axis=1)
        sy = np.stack([y - step, y - step, y + step, y + step], axis=1)
        # An axis the row lies on keeps its coordinate: a midpoint along x reads sources
        # 0 and 1, along y sources 0 and 2, a centre all four.
        sx = np.where(off_x[:, None], sx, x[:, None])
        sy = np.where(off_y[:, None], sy, y[:, None])
        weights = np.select([(off_x & off_y)[:, None], off_x[:, None]],
                            [np.full(4, 0.25), np.array([0.5, 0.5, 0.0, 0.0])], np.array([0.5, 0.0, 0.5, 0.0]))
        inside = (sx >= 0) & (sx < res) & (sy >= 0) & (sy < res)
        sources = np.where(inside, self.row_of[np.clip(sy, 0, res - 1) * res + np.clip(sx, 0, res - 1)], -1)
        sources = np.where(weights > 0, sources, sources[:, :1])
        return sources, weights

    def _agree(self, rows: np.ndarray, sources: np.ndarray, weights: np.ndarray, probed: np.ndarray, probe: int,
               rays: int) -> np.ndarray:
        """(k,) bool: the rows that may be interpolated from their sources (see the
        module's docstring)."""
        used = weights > 0
        s = np.where(sources >= 0, sources, 0)
        ok = self.valid[rows] & np.all(((sources >= 0) & self.valid[s]) | ~used, axis=1)
        p = self.points[s]
        mean = np.einsum("km,kmd->kd", weights, p)
        spacing = np.max(np.where(used, np.linalg.norm(p - mean[:, None], axis=2), 0.0), axis=1) * 2.0
        ok &= np.linalg.norm(self.points[rows] - mean, axis=1) <= _FLAT * spacing
        bend = np.einsum("kd,kmd->km", self.normals[rows], self.normals[s])
        ok &= np.all((bend >= _BEND) | ~used, axis=1)
        f = self.fraction[s]
        expected = np.einsum("km,km->k", weights, f)
        spread = np.max(np.where(used, f, -np.inf), axis=1) - np.min(np.where(used, f, np.inf), axis=1)
        variance = np.clip(expected, 0.0, 1.0) * (1.0 - np.clip(expected, 0.0, 1.0))
        ok &= spread <= _SIGMAS * np.sqrt(2.0 * variance / max(rays, 1)) + _SLACK
        probe_noise = np.sqrt(variance * (1.0 / max(probe, 1) + 1.0 / max(rays, 1)))
        return ok & (np.abs(probed - expected) <= _SIGMAS * probe_noise + _SLACK)


def _trailing_zeros(values: np.ndarray, cap: int) -> np.ndarray:
    """How many times 2 divides each value, at most ``cap`` (0 divides any number of times)."""
    out = np.zeros(len(values), dtype=np.int64)
    for k in range(1, cap + 1):
        out += (values % (1 << k)) == 0
    return out


class PartsRefine:
    """The refinement of a group of parts laid out one after another (``first_rows``
    (parts + 1,)): a part with a ``TexelRefine`` goes level by level, any other part
    (``None``: a vertex part) is traced whole at the first level."""

    def __init__(self, first_rows: np.ndarray, parts: list[TexelRefine | None]) -> None:
        self.first_rows = first_rows
        self.parts = parts

    def first(self) -> np.ndarray:
        rows = [np.arange(a, b) if p is None else p.first() + a
                for p, a, b in zip(self.parts, self.first_rows[:-1], self.first_rows[1:], strict=True)]
        return np.concatenate(rows)

    def candidates(self, fraction: np.ndarray) -> np.ndarray | None:
        rows = []
        for part, a, b in self._spans():
            found = part.candidates(fraction[a:b])
            if found is not None:
                rows.append(found + a)
        return np.concatenate(rows) if rows else None

    def decide(self, fraction: np.ndarray, probe: int, rays: int) -> tuple[Fill, np.ndarray]:
        fills, rest = [], []
        for part, a, b in self._spans():
            fill, traced = part.decide(fraction[a:b], probe, rays)
            fills.append(fill.shifted(a))
            rest.append(traced + a)
        return Fill.merged(fills), np.concatenate(rest) if rest else np.zeros(0, np.int64)

    def _spans(self) -> list[tuple[TexelRefine, int, int]]:
        """(texel part, its first row, its end row) of the parts still refining."""
        spans = zip(self.parts, self.first_rows[:-1], self.first_rows[1:], strict=True)
        return [(p, int(a), int(b)) for p, a, b in spans if p is not None and p.next_level >= 0]


class Interpolation:
    """All ``count`` rows as sums of the traced ones (the ``basis``, rows no ``Fill``
    names), the fills resolved level by level: a sparse (count x basis) operator, so
    that what follows the rays (the turn to world space, every bounce) runs on the
    basis alone and is spread to every row once, at the end."""

    def __init__(self, count: int, fills: list[Fill]) -> None:
        filled = np.zeros(count, dtype=bool)
        for fill in fills:
            filled[fill.rows] = True
        self.basis = np.flatnonzero(~filled)
        self.index = np.full(count, -1, dtype=np.int64)  # row -> its place in the basis (-1: interpolated)
        self.index[self.basis] = np.arange(len(self.basis))
        # Each row's support in the basis: a run of (basis column, weight) in the pools.
        start, length = np.full(count, -1, np.int64), np.zeros(count, np.int64)
        start[self.basis], length[self.basis] = np.arange(len(self.basis)), 1
        pool_cols, pool_weights = [np.arange(len(self.basis))], [np.ones(len(self.basis))]
        used = len(self.basis)
        for fill in (f for f in fills if len(f.rows)):
            rows, cols, weights = _resolved(fill, start, length, np.concatenate(pool_cols),
                                            np.concatenate(pool_weights))
            first = np.flatnonzero(np.r_[True, rows[1:] != rows[:-1]])
            start[rows[first]] = used + first
            length[rows[first]] = np.diff(np.r_[first, len(rows)])
            pool_cols, pool_weights = [np.concatenate(pool_cols), cols], [np.concatenate(pool_weights), weights]
            used += len(rows)
        cols_all, weights_all = np.concatenate(pool_cols), np.concatenate(pool_weights)
        at = np.repeat(start, length) + _ramps(length)
        self.rows = np.repeat(np.arange(count), length)
        self.cols, self.weights = cols_all[at], weights_all[at]
        self.count = count
        self._operator = bounce.Transport(count, [(self.rows, self.cols, self.weights)])
        self.share = np.bincount(self.cols, weights=self.weights, minlength=len(self.basis))  # rows each stands for

    def expand(self, values: np.ndarray, map_fn: bounce.MapFn | None = None) -> np.ndarray:
        """Basis values (T, ...) -> every row's (count, ...)."""
        return self._operator.apply(values, map_fn, np.float64)

    def compose(self, entries: bounce.Entries) -> bounce.Entries:
        """Transport entries of the basis rows (``entries`` rows and columns in all rows)
        with each column resolved onto the basis: what a bounce reads from an
        interpolated row, it reads from that row's sources. Sorted by (row, column)."""
        rows, cols, weights = entries
        starts = np.searchsorted(self.rows, cols)
        lengths = np.searchsorted(self.rows, cols, side="right") - starts
        at = np.repeat(starts, lengths) + _ramps(lengths)
        row = np.repeat(self.index[rows], lengths)
        col = self.cols[at]
        weight = np.repeat(weights.astype(np.float64), lengths) * self.weights[at]
        key = row << 32 | col
        unique, inverse = np.unique(key, return_inverse=True)
        merged = np.bincount(inverse.ravel(), weights=weight).astype(np.float32)
        return unique >> 32, (unique & 0xFFFFFFFF).astype(np.int32), merged


def _resolved(fill: Fill, start: np.ndarray, length: np.ndarray, pool_cols: np.ndarray,
              pool_weights: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A fill's rows as (row, basis column, weight), sorted by row then column, repeats
    summed: each source's support times its weight."""
    k, m = fill.sources.shape
    row = np.repeat(fill.rows, m)
    source = fill.sources.ravel()
    w = fill.weights.ravel()
    keep = w > 0
    row, source, w = row[keep], source[keep], w[keep]
    lengths = length[source]
    at = np.repeat(start[source], lengths) + _ramps(lengths)
    row = np.repeat(row, lengths)
    col = pool_cols[at]
    weight = np.repeat(w, lengths) * pool_weights[at]
    key = row << 32 | col
    unique, inverse = np.unique(key, return_inverse=True)
    return unique >> 32, unique & 0xFFFFFFFF, np.bincount(inverse.ravel(), weights=weight)


def _ramps(lengths: np.ndarray) -> np.ndarray:
    """0, 1, .., n - 1 for each n in ``lengths``, one after another."""
    total = int(lengths.sum())
    return np.arange(total) - np.repeat(np.cumsum(lengths) - lengths, lengths)
