"""Shadows of directional lights on a baked group: exact per-vertex visibility toward
any direction, traced with Embree.

The group's geometry is kept as it was baked (receivers and occluders, in the bake's
world frame) in one ray scene built once; ``visible(direction)`` traces one ray per
vertex that faces the light (a vertex facing away gets no light whatever blocks it), so
the answer is exact for every direction a light can take, at the cost of one ray per
facing vertex per light. The caller keeps the answer while the light's direction in the
object's frame stays the same (``prt.relight`` then needs no rays at all).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import numpy.typing as npt

from . import raytrace, sh

__all__ = ["GroupShadows"]


class GroupShadows:
    """Visibility toward directional lights from ``positions`` (V, 3) with unit
    ``normals`` (V, 3) (zero where a vertex has none: never lit), among ``triangles``
    (F, 3) indexing them plus optional occluder-only triangles; all in one frame, the
    bake's world space."""

    def __init__(self, positions: npt.ArrayLike, normals: npt.ArrayLike, triangles: npt.ArrayLike,
                 occluder_positions: npt.ArrayLike | None = None, occluder_triangles: npt.ArrayLike | None = None,
                 threads: int | None = None, scene: raytrace.RayScene | raytrace.SplitScene | None = None) -> None:
        p = np.asarray(positions, dtype=np.float64)
        n = np.asarray(normals, dtype=np.float64)
        t = np.asarray(triangles, dtype=np.int64).reshape(-1, 3)
        if p.ndim != 2 or p.shape[1] != 3 or n.shape != p.shape:
            raise ValueError(f"positions and normals must both be (V, 3), got {p.shape} and {n.shape}")
        self.positions = p
        self.normals = n
        self.count = len(p)
        self.triangles = t
        self._stills: dict = {}  # still parts of split scenes, by which triangles moved (``reshaped``)
        self._occluders = (occluder_positions, occluder_triangles)
        self.scene = scene if scene is not None else raytrace.RayScene(*self._everything(p), threads=threads)
        usable = np.all(np.isfinite(p), axis=1) & (np.linalg.norm(n, axis=1) > 0.5)
        self.usable = usable
        self.origins = self.scene.origins(np.where(usable[:, None], p, 0.0), n)
        self._gathered: dict = {}
        # The bake's bounces (prt.bounce.LightBounce), for the lamps' bounced light; None
        # when the bake made none, or the group was rebuilt from the file (not saved).
        self.bounce = None

    def visible(self, direction: npt.ArrayLike, rows: npt.ArrayLike | None = None) -> np.ndarray:
        """(R,) bool for the vertices ``rows`` (indices; default all): whether each faces
        ``direction`` (unit, toward the light) and its ray toward it hits nothing. The
        rays go out in equal slices, as many as the scene has threads (more for a very
        large batch), so every core traces an equal share."""
        d = sh.unit_vectors(direction, "direction")[0]
        normal_rows, usable, origins = self._receivers(rows)
        # Not normals @ d: a BLAS call leaves its threads spinning on the cores the rays
        # are about to need (a tenth of the rays' time here).
        facing = normal_rows[0] * d[0]
        facing += normal_rows[1] * d[1]
        facing += normal_rows[2] * d[2]
        facing = facing > 0.0
        facing &= usable
        out = np.zeros(len(facing), dtype=bool)
        lit = np.flatnonzero(facing)
        if lit.size == 0:
            return out
        ray_origins = np.take(origins, lit, axis=0)  # a quarter of fancy indexing's time for (N, 3) rows
        ray_dirs = np.empty_like(ray_origins)
        ray_dirs[:] = d.astype(np.float32)
        pieces = self.scene.threads * max(1, -(-lit.size // (self.scene.threads * raytrace.RAYS_PER_TASK)))
        bounds = np.linspace(0, lit.size, min(pieces, lit.size) + 1).astype(np.int64)
        slices = [slice(lo, hi) for lo, hi in zip(bounds[:-1], bounds[1:], strict=True)]

        def trace(part: slice) -> np.ndarray:
            return self.scene.occluded(ray_origins[part], ray_dirs[part])

        blocked = np.concatenate(self.scene.map(trace, slices))
        out[lit] = ~blocked
        return out

    def segments_clear(self, rows: npt.ArrayLike, targets: npt.ArrayLike) -> np.ndarray:
        """(R, N) bool: whether the segment from each receiver of ``rows`` (R,) to each of
        its ``targets`` (R, N, 3, this frame: points on a lamp) hits nothing. A
        receiver with no usable normal sees nothing."""
        picked = np.asarray(rows, dtype=np.int64).ravel()
        t = np.asarray(targets, dtype=np.float64).reshape(len(picked), -1, 3)
        per = t.shape[1]
        origins = np.repeat(self.origins[picked], per, axis=0)
        ends = self.scene.normalise(t.reshape(-1, 3)).astype(np.float32)
        dirs = ends - origins
        length = np.linalg.norm(dirs, axis=1)
        unit = dirs / np.maximum(length, 1e-30)[:, None]
        # Stop short of the lamp: a lamp on a surface must not be hidden by it.
        reach = np.maximum(length - 2.0 * raytrace.EPSILON, 0.0).astype(np.float32)
        step = raytrace.RAYS_PER_TASK
        slices = [slice(lo, lo + step) for lo in range(0, len(unit), step)]

        def trace(part: slice) -> np.ndarray:
            return self.scene.occluded(origins[part], unit[part], reach[part])

        blocked = np.concatenate(self.scene.map(trace, slices)) if slices else np.zeros(0, bool)
        return (~blocked & (reach > 0.0)).reshape(len(picked), per) & self.usable[picked][:, None]

    def _receivers(self, rows: npt.ArrayLike | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Normals as (3, R) rows, usable flags and ray origins of ``rows``, gathered
        once per rows array (the relight asks with the same array on every turn)."""
        def gather(picked: np.ndarray) -> tuple:
            return (np.ascontiguousarray(self.normals[picked].T), self.usable[picked],
                    np.ascontiguousarray(self.origins[picked]))
        return self._once("receivers", rows, gather)

    def at(self, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(positions (R, 3), normals (R, 3)) of the receivers ``rows``, gathered once per
        rows array, as ``_receivers`` is."""
        return self._once("at", rows, lambda picked: (self.positions[picked], self.normals[picked]))

    def _once(self, what: str, rows: npt.ArrayLike | None, gather: Callable[[np.ndarray], tuple]) -> tuple:
        """``gather(picked rows)``, kept per ``what`` and rows array (None: all rows)."""
        key = (what, None if rows is None else id(rows))
        hit = self._gathered.get(key)
        if hit is not None and hit[0] is rows:
            return hit[1]
        picked = np.arange(self.count) if rows is None else np.asarray(rows, dtype=np.int64).ravel()
        gathered = gather(picked)
        if len(self._gathered) >= 16:
            self._gathered.clear()
        self._gathered[key] = (rows, gathered)  # the array kept, so its id is not reused
        return gathered

    def _everything(self, positions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(positions, triangles) of the whole ray scene: receivers then occluders."""
        occ_p, occ_t = self._occluders
        if occ_t is None or not len(np.asarray(occ_t)):
            return positions, self.triangles
        occ_p = np.asarray(occ_p, dtype=np.float64).reshape(-1, 3)
        return (np.concatenate([positions, occ_p]),
                np.concatenate([self.triangles, np.asarray(occ_t, dtype=np.int64).reshape(-1, 3) + len(positions)]))

    def reshaped(self, start: int, positions: npt.ArrayLike, normals: npt.ArrayLike,
                 split: bool = True) -> GroupShadows:
        """The same group with receivers ``start`` .. ``start + len(positions)`` moved to
        ``positions`` with ``normals`` (one member's surface in another shape, the same
        triangles). Where under half the triangles moved, its ray scene is split: the
        triangles that kept their corners in a still part, built once for each set of
        moved triangles and kept, and the moved ones built anew (``raytrace.SplitScene``).
        ``split`` False builds one scene of it all, as a bake of that shape does (so its
        shadows are the bake's to the bit: a split scene's frame is the group's as it
        was, and a ray grazing an edge may round the other way). The bake's bounces are
        not carried over (they were traced for the shape baked)."""
        p, n = self.positions.copy(), self.normals.copy()
        moved = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
        if start < 0 or start + len(moved) > self.count:
            raise ValueError(f"receivers {start} .. {start + len(moved)} are not all in the group of {self.count}")
        p[start:start + len(moved)] = moved
        n[start:start + len(moved)] = np.asarray(normals, dtype=np.float64).reshape(-1, 3)
        changed = np.zeros(self.count, dtype=bool)
        changed[start:start + len(moved)] = np.any(self.positions[start:start + len(moved)] != moved, axis=1)
        moving = np.asarray(changed[self.triangles].any(axis=1))
        if not split or moving.mean() > 0.5 or self.scene.empty:
            return GroupShadows(p, n, self.triangles, *self._occluders, threads=self.scene.threads)
        frame = (self.scene.center, self.scene.scale)
        key = np.packbits(moving).tobytes()
        still = self._stills.get(key)
        if still is None:
            everything, triangles = self._everything(self.positions)
            keep = np.concatenate([~moving, np.ones(len(triangles) - len(moving), dtype=np.bool_)])
            still = raytrace.RayScene(everything, triangles[keep], threads=self.scene.threads, frame=frame)
            for old in list(self._stills)[:-1]:  # keep two: a slider's drag and the last other
                self._stills.pop(old).close()
            self._stills[key] = still
        part = None  # nothing moved: the still part is all of it
        if moving.any():
            corners = self.triangles[moving]
            used = np.zeros(self.count, dtype=bool)
            used[corners.ravel()] = True  # only the moving triangles' corners: embreex takes in every vertex given
            part = raytrace.RayScene(p[used], (np.cumsum(used) - 1)[corners], threads=self.scene.threads,
                                     frame=frame)
        return GroupShadows(p, n, self.triangles, *self._occluders, scene=raytrace.SplitScene(still, part))

    def close(self) -> None:
        self.scene.close()
        for still in self._stills.values():
            still.close()
        self._stills.clear()
