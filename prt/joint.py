"""Whether two shape keys shade each other: what the sum of their parts misses.

``prt.shapes.key_coefficients`` makes the shape shown as the basis plus each key's part,
and its light the same way: exact where keys do not meet. Where both keys' motions
cover or uncover the same sky (two halves folding toward each other), the light of
both together is not the sum. This measures that from positions alone, before a ray of
the bake is traced. Per vertex, O is the occluded fraction of its cosine-weighted sky
(the same directions in every shape's local frame, so only the motion differs), at the
basis, each key alone and both together; the joint part

    J = O(a, b) - O(a, 0) - O(0, b) + O(0, 0)

is zero where the keys do not meet. ``joint_shading`` is J's 95th percentile of size
over the vertices whose sky any of the three shapes changes. ``measure_pair`` takes it
over the grid of two keys' samples, and says which way to split the grid's cells for
``prt.shapes.key_coefficients``: the diagonal whose ends predict the sky at each cell's
centre better.

The shapes are made from each key's shape alone: both together is the basis plus both
displacements (Blender's own sum, for keys under no modifier), halfway between two
samples the mean of their positions. Only the decision rests on these; every shape the
bake then bakes is Blender's own.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Hashable, Sequence

import numpy as np
import numpy.typing as npt

from . import geometry, raytrace, sampling

__all__ = ["RAYS", "sky_occluded", "Skies", "joint_shading", "measure_pair", "PairMeasure", "probe_vertices"]

RAYS = 32  # directions per vertex: J's percentile, not each vertex's O, is what decides
_SEED = 0x5EED


def sky_occluded(positions: npt.ArrayLike, triangles: npt.ArrayLike, vertices: npt.ArrayLike,
                 rays: int = RAYS) -> np.ndarray:
    """(len(vertices),) the fraction of each listed vertex's cosine-weighted hemisphere
    that the surface itself occludes (world space positions (P, 3), triangles (F, 3));
    a vertex without a normal: 0. Directions depend on the vertex index and its normal
    only, so two shapes of one mesh compare vertex by vertex."""
    p = np.asarray(positions, dtype=np.float64)
    ids = np.asarray(vertices, dtype=np.int64)
    normals = geometry.vertex_normals(p, triangles)[ids]
    scene = raytrace.RayScene(p, triangles)
    frames = sampling.frames(normals, sampling.spin_angles(_SEED, ids))
    dirs = sampling.world_directions(frames, sampling.hemisphere_set(rays)).reshape(-1, 3)
    origins = np.repeat(scene.origins(p[ids], normals), rays, axis=0)
    chunks = [slice(lo, lo + raytrace.RAYS_PER_TASK) for lo in range(0, len(dirs), raytrace.RAYS_PER_TASK)]
    hit = np.concatenate(scene.map(lambda c: scene.occluded(origins[c], dirs[c]), chunks) or [np.zeros(0, bool)])
    scene.close()
    return np.where(np.any(normals != 0.0, axis=1), hit.reshape(len(ids), rays).mean(axis=1), 0.0)


class Skies:
    """``sky_occluded`` of one mesh's shapes at fixed ``vertices``, each named shape
    measured once (the basis and each key alone serve every pair they are in)."""

    def __init__(self, triangles: npt.ArrayLike, vertices: npt.ArrayLike, rays: int = RAYS) -> None:
        self.triangles, self.vertices, self.rays = triangles, vertices, rays
        self._known: dict = {}

    def of(self, positions: np.ndarray, name: Hashable | None = None) -> np.ndarray:
        """The sky of the shape at ``positions``; kept under ``name`` (None: not kept)."""
        if name is not None and name in self._known:
            return self._known[name]
        found = sky_occluded(positions, self.triangles, self.vertices, self.rays)
        if name is not None:
            self._known[name] = found
        return found


def joint_shading(basis: npt.ArrayLike, key_a: npt.ArrayLike, key_b: npt.ArrayLike, both: npt.ArrayLike,
                  triangles: npt.ArrayLike, vertices: npt.ArrayLike, rays: int = RAYS) -> float:
    """J's 95th percentile of |J| (fraction of the sky) over the listed ``vertices``
    whose occluded sky any key changes, for one mesh's positions (P, 3) at its basis,
    each key alone and both together (same triangles); 0 when no sky changes."""
    o = [sky_occluded(p, triangles, vertices, rays) for p in (basis, key_a, key_b, both)]
    return _joint_p95(o[3], o[1], o[2], o[0])


@dataclasses.dataclass(frozen=True)
class PairMeasure:
    """What two keys do to each other's sky: ``shading``, the largest ``joint_shading``
    over their grid; ``diagonal``, the cell split that predicts better (``errors``: per
    split, the 95th percentile of |its prediction - the sky at the cells' centres|)."""

    shading: float
    diagonal: str
    errors: dict


def measure_pair(basis: npt.ArrayLike, alone_a: Sequence, alone_b: Sequence, triangles: npt.ArrayLike,
                 vertices: npt.ArrayLike, skies: Skies | None = None) -> PairMeasure:
    """``PairMeasure`` of keys a and b of one mesh: positions (P, 3) at the ``basis`` and
    of each key alone at each of its samples, ascending (``alone_a``, ``alone_b``: each
    a list of positions, or of (name, positions) to keep their skies in ``skies`` for
    other pairs); the sky measured at the listed ``vertices``."""
    p0 = np.asarray(basis, dtype=np.float64)
    skies = skies or Skies(triangles, vertices)
    pa, pb = [("basis", p0)] + _named(alone_a), [("basis", p0)] + _named(alone_b)
    o = {(i, j): skies.of(pa[i][1] + pb[j][1] - p0, pa[i][0] if j == 0 else pb[j][0] if i == 0 else None)
         for i in range(len(pa)) for j in range(len(pb))}
    shading = max((_joint_p95(o[i, j], o[i, 0], o[0, j], o[0, 0]) for i in range(1, len(pa))
                   for j in range(1, len(pb))), default=0.0)
    misses: dict = {"falling": [], "rising": []}
    for i in range(len(pa) - 1):
        for j in range(len(pb) - 1):
            centre = skies.of((pa[i][1] + pa[i + 1][1]) / 2.0 + (pb[j][1] + pb[j + 1][1]) / 2.0 - p0)
            misses["falling"].append(np.abs((o[i + 1, j] + o[i, j + 1]) / 2.0 - centre))
            misses["rising"].append(np.abs((o[i, j] + o[i + 1, j + 1]) / 2.0 - centre))
    errors = {d: float(np.percentile(np.concatenate(m), 95)) if m else 0.0 for d, m in misses.items()}
    return PairMeasure(shading, "rising" if errors["rising"] < errors["falling"] else "falling", errors)


def _named(shapes: Sequence) -> list:
    """[(name or None, positions float64)] of ``measure_pair``'s shapes."""
    out = []
    for shape in shapes:
        name, positions = shape if isinstance(shape, tuple) else (None, shape)
        out.append((name, np.asarray(positions, dtype=np.float64)))
    return out


def _joint_p95(both: np.ndarray, a: np.ndarray, b: np.ndarray, basis: np.ndarray) -> float:
    changed = (a != basis) | (b != basis) | (both != basis)
    if not changed.any():
        return 0.0
    return float(np.percentile(np.abs(both - a - b + basis)[changed], 95))


def probe_vertices(moved: npt.ArrayLike, most: int = 4096) -> np.ndarray:
    """Indices of the vertices to measure: all of them up to ``most``; beyond, half
    drawn from the ``moved`` (bool (P,)) and half from the rest, evenly spaced, so a
    small moving part of a large mesh is not missed."""
    m = np.asarray(moved, dtype=bool)
    if len(m) <= most:
        return np.arange(len(m))
    picked = [_spaced(np.flatnonzero(part), most // 2) for part in (m, ~m)]
    return np.sort(np.concatenate(picked))


def _spaced(indices: np.ndarray, count: int) -> np.ndarray:
    if len(indices) <= count:
        return indices
    return indices[np.linspace(0, len(indices) - 1, count).astype(np.int64)]
