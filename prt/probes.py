"""Lamps past the exact ones: SH light probes around the receivers (pure numpy).

The PRT survey's answer to light near the object: "find the lighting at several points
around the object and interpolate by the vertex's position". The lamps past a limit
(those giving the receivers least light, ``choose``) are each projected into SH at the
points of a grid over the receivers' bounds, as a delta toward the lamp carrying what a
surface facing it would get (``prt.lamps.facing_light``), and each receiver takes the grid's
trilinear blend at its position. The relight then lights it through the whole transfer,
so these lamps get PRT's soft shadows and bounces at one product per receiver, no rays.

The grid follows the lamps' distances (``grid_over``): light from a lamp at distance D falls
as 1 / D^2, whose trilinear blend over a spacing h errs by about (3/4) (h / D)^2, so the
spacing is ``SPACING`` (1/4: under 5 %) of the nearest probed lamp's distance to the
bounds, at most ``MAX_CELLS`` per axis, and the lamps x probes evaluated stay within
``BUDGET`` (10,000 lamps get a coarser grid, never unbounded memory).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from . import sh
from .lamps import Lamp, facing_light

__all__ = ["ProbeLight", "Grid", "choose", "grid_over", "project", "probe_light", "taylor_light", "SPACING",
           "MAX_CELLS", "BUDGET"]

SPACING = 0.25  # grid spacing over the nearest probed lamp's distance to the receivers' bounds
MAX_CELLS = 12  # per axis: 13^3 = 2,197 probes at most
BUDGET = 4_000_000  # lamp x probe evaluations of one projection
_FAINT = 0.01  # a probed lamp giving less than this share of the probed light does not set the spacing
_RANKED_POINTS = 64  # receivers the light a lamp gives is estimated at


@dataclasses.dataclass(frozen=True)
class ProbeLight:
    """SH radiance ``coefficients`` (R, n2, C) float32 arriving at each receiver from the
    probed lamps, in the object's frame; ``lamps`` how many went through the probes,
    ``probes`` how many probes (the grid's ``shape``)."""

    coefficients: np.ndarray
    lamps: int
    probes: int
    shape: tuple[int, int, int]


@dataclasses.dataclass(frozen=True)
class Grid:
    """Probe points over a box: ``lo`` (3,) its corner, ``spacing`` (3,) between probes
    (0 along an axis the box is flat in), ``shape`` (3,) probes per axis."""

    lo: np.ndarray
    spacing: np.ndarray
    shape: tuple[int, int, int]

    @property
    def points(self) -> np.ndarray:
        """(P, 3) the probes, x slowest (C order over ``shape``)."""
        axes = [self.lo[k] + self.spacing[k] * np.arange(self.shape[k]) for k in range(3)]
        return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)

    def blend(self, values: np.ndarray, points: np.ndarray, dtype: type[np.floating] = np.float64) -> np.ndarray:
        """(R, ...) ``values`` (P, ...) at the probes blended trilinearly at ``points`` (R, 3)
        (clamped to the box), summed in ``dtype``."""
        shape = np.array(self.shape)
        cells = np.maximum(shape - 1, 1)
        scaled = np.divide(points - self.lo, self.spacing, out=np.zeros_like(points), where=self.spacing > 0)
        scaled = np.clip(scaled, 0.0, shape - 1)
        first = np.minimum(np.floor(scaled).astype(np.int64), cells - 1) * (shape > 1)
        t: np.ndarray = scaled - first
        flat = np.ascontiguousarray(values.reshape(len(values), -1), dtype=dtype)
        out = np.zeros((len(points), flat.shape[1]), dtype=dtype)
        part = np.empty_like(out)
        for corner in range(8):
            step = np.array([(corner >> 2) & 1, (corner >> 1) & 1, corner & 1])
            if np.any(step & (shape == 1)):
                continue  # a flat axis has one probe: its far corners weigh nothing
            index = np.minimum(first + step, shape - 1)
            np.take(flat, (index[:, 0] * shape[1] + index[:, 1]) * shape[2] + index[:, 2], axis=0, out=part)
            part *= np.prod(np.where(step, t, 1.0 - t), axis=1).astype(dtype)[:, None]
            out += part
        return out.reshape((len(points),) + values.shape[1:])


def choose(found: Sequence[Lamp], points: npt.ArrayLike, limit: int) -> tuple[list[Lamp], list[Lamp]]:
    """The ``limit`` lamps giving the receivers at ``points`` (R, 3) most light (lit
    exactly), and the rest (through the probes), each list in the scene's order. The light
    a lamp gives is its ``facing_light`` summed over up to 64 receivers spread evenly."""
    if limit < 0:
        raise ValueError(f"the number of exact lamps must be >= 0, got {limit}")
    if len(found) <= limit:
        return list(found), []
    x = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    sample = x[np.linspace(0, len(x) - 1, min(len(x), _RANKED_POINTS)).astype(np.int64)] if len(x) else x
    given = np.array([facing_light(lamp, sample)[0].mean(axis=1).sum() for lamp in found])
    ranked = np.argsort(-given, kind="stable")
    exact = set(ranked[:limit].tolist())
    return ([lamp for k, lamp in enumerate(found) if k in exact],
            [lamp for k, lamp in enumerate(found) if k not in exact])


def _distance_to_box(point: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> float:
    return float(np.linalg.norm(point - np.clip(point, lo, hi)))


def grid_over(probed: Sequence[Lamp], points: npt.ArrayLike) -> Grid:
    """The probe grid over the bounds of ``points`` (R, 3) for the lamps ``probed``: its
    spacing ``SPACING`` x the distance to the bounds of the nearest lamp that gives at
    least 1 % of their light, at most ``MAX_CELLS`` cells per axis and ``BUDGET`` lamp x
    probe evaluations."""
    x = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    lo, hi = x.min(axis=0), x.max(axis=0)
    extent = hi - lo
    centre = 0.5 * (lo + hi)
    given = np.array([facing_light(lamp, centre[None, :])[0].mean() for lamp in probed])
    counted = [lamp for lamp, g in zip(probed, given, strict=True) if g >= _FAINT * max(given.sum(), 1e-300)]
    nearest = min((_distance_to_box(lamp.position, lo, hi) for lamp in counted or probed), default=math.inf)
    spacing = SPACING * nearest
    cells = np.ones(3, dtype=np.int64)
    if spacing > 0.0 and math.isfinite(spacing):
        cells = np.ceil(extent / spacing).astype(np.int64)
    else:
        cells = np.full(3, MAX_CELLS)
    cells = np.where(extent > 0.0, np.clip(cells, 1, MAX_CELLS), 0)
    while np.prod(cells + 1) * max(len(probed), 1) > BUDGET and cells.max() > 1:
        cells = np.maximum(cells - (cells == cells.max()), np.minimum(cells, 1))
    shape = tuple(int(c) + 1 for c in cells)
    step = np.divide(extent, cells, out=np.zeros(3), where=cells > 0)
    return Grid(lo, step, (shape[0], shape[1], shape[2]))


def project(found: Sequence[Lamp], points: npt.ArrayLike, turn: npt.ArrayLike, order: int,
            nearest: float = 0.0) -> np.ndarray:
    """(P, n2, C) the SH radiance (order ``order``) the lamps ``found`` give each of
    ``points`` (P, 3) world space: each a delta toward the lamp carrying what a surface
    facing it gets (``facing_light``, distances below ``nearest`` counted as it), its
    directions turned into the object's frame by ``turn`` (a world row d becomes d @ turn)."""
    rotation = np.asarray(turn, dtype=np.float64)
    x = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    values = np.zeros((len(x), order * order, max(len(lamp.power) for lamp in found)))
    for lamp in found:
        light, toward = facing_light(lamp, x, nearest)
        values += sh.basis(toward @ rotation, order)[:, :, None] * light[:, None, :]
    return values


def probe_light(probed: Sequence[Lamp], points: npt.ArrayLike, turn: npt.ArrayLike, order: int) -> ProbeLight:
    """The probed lamps' SH radiance (order ``order``) at each receiver at ``points``
    (R, 3) world space: projected at the probes of ``grid_over`` (each lamp a delta
    toward it, x what a surface facing it gets), blended at each receiver, its directions
    turned into the object's frame by ``turn`` (3, 3): a world row d becomes d @ turn."""
    order = sh.check_order(order)
    x = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    grid = grid_over(probed, x)
    probes = grid.points
    spacing = grid.spacing[grid.spacing > 0]
    nearest = 0.5 * float(spacing.min()) if spacing.size else 0.0
    values = project(probed, probes, turn, order, nearest)
    blended = grid.blend(values, x, np.float32)
    return ProbeLight(blended, len(probed), len(probes), grid.shape)


def taylor_light(probed: Sequence[Lamp], points: npt.ArrayLike, turn: npt.ArrayLike, order: int,
                 gradient: bool = True) -> ProbeLight:
    """The anchor the grid is measured against: the probed lamps' SH radiance at the
    centre of the receivers' bounds and, with ``gradient``, its first-order Taylor
    expansion to each receiver (Annen, Kautz, Durand and Seidel 2004, "Spherical harmonic
    gradients for mid-range illumination"; the gradient by central differences over 1 %
    of the bounds); without, the one probe every receiver shares (light from far away).
    Arguments as ``probe_light``."""
    order = sh.check_order(order)
    x = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    lo, hi = x.min(axis=0), x.max(axis=0)
    centre = 0.5 * (lo + hi)
    step = 0.01 * max(float(np.max(hi - lo)), 1e-6)
    offsets = np.vstack([np.zeros(3), np.eye(3) * step, -np.eye(3) * step])
    values = project(probed, centre[None, :] + offsets, turn, order)
    at = np.broadcast_to(values[0], (len(x),) + values.shape[1:])
    if gradient:
        slope = (values[1:4] - values[4:7]) / (2.0 * step)  # (3, n2, C): d/dx, d/dy, d/dz
        at = at + np.einsum("rk,kmc->rmc", x - centre, slope)
    return ProbeLight(np.ascontiguousarray(at, dtype=np.float32), len(probed), 1, (1, 1, 1))
