"""Ray queries with Intel Embree (embreex), in large batches over all cores.

One ``RayScene`` holds every triangle taking part in a bake (receivers and occluders),
in world space. Coordinates are normalised first (centre of the bounding box at the
origin, its diagonal 1), so a 0.001-unit and a 1000-unit copy of a mesh trace the same
rays; ray origins are pushed off the surface by ``EPSILON`` of the scene's diagonal.
embreex releases the GIL inside ``run``, so a batch split over threads uses every core;
each ray's answer depends only on that ray, never on the batch or the thread.
"""

from __future__ import annotations

import concurrent.futures
import os
from collections.abc import Callable, Iterable
from typing import Any, TypeVar

import numpy as np
import numpy.typing as npt

__all__ = ["RayScene", "SplitScene", "RaytraceUnavailable", "EPSILON", "default_threads", "Tracer", "frame_of",
           "origins_in"]

EPSILON = 2e-5          # origin offset, in scene diagonals
RAYS_PER_TASK = 1 << 16  # embreex has a per-call cost; this amortises it

_T = TypeVar("_T")
_R = TypeVar("_R")


class RaytraceUnavailable(RuntimeError):
    """embreex could not be imported."""


def _embreex() -> tuple[Any, Any]:
    try:
        from embreex import rtcore_scene
        from embreex.mesh_construction import TriangleMesh
    except ImportError as err:  # the extension bundles embreex wheels; a checkout may not
        raise RaytraceUnavailable(
            "Shadows and bounces need embreex (Intel Embree), which is not installed: install "
            "PRT Bake from its extension zip, which bundles it, or `pip install embreex`"
            f" ({err})") from err
    return rtcore_scene, TriangleMesh  # (module, class); embreex has no type information


def default_threads() -> int:
    return max(1, min(os.cpu_count() or 1, 16))


def frame_of(positions: np.ndarray) -> tuple[np.ndarray, float]:
    """(centre (3,), scale) a ray scene of ``positions`` (P, 3) normalises by: the middle
    of the finite ones' bounds, and their diagonal (1 for a single point)."""
    finite = positions[np.all(np.isfinite(positions), axis=1)]
    lo, hi = finite.min(axis=0), finite.max(axis=0)
    return (lo + hi) / 2.0, float(np.linalg.norm(hi - lo)) or 1.0


def origins_in(frame: tuple[np.ndarray, float], positions: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """Ray origins (V, 3) float32 in ``frame`` (``frame_of``), as every scene in it makes
    them: positions normalised, pushed EPSILON along the normal."""
    return ((positions - frame[0]) / frame[1] + EPSILON * normals).astype(np.float32)


class RayScene:
    """Triangles (F, 3) indexing positions (P, 3), world space; non-finite vertices and
    out-of-range or repeated-corner triangles are left out. ``frame`` (centre (3,),
    scale): normalise by it instead of the triangles' own bounds (scenes queried
    together must share one)."""

    def __init__(self, positions: npt.ArrayLike, triangles: npt.ArrayLike, threads: int | None = None,
                 frame: tuple[np.ndarray, float] | None = None) -> None:
        rtcore_scene, triangle_mesh = _embreex()
        p = np.asarray(positions, dtype=np.float64)
        t = np.asarray(triangles, dtype=np.int64).reshape(-1, 3)
        if p.ndim != 2 or p.shape[1] != 3:
            raise ValueError(f"positions must be (P, 3), got shape {p.shape}")
        finite = np.all(np.isfinite(p), axis=1)
        if not finite.any():
            raise ValueError("positions has no finite vertex")
        if frame is None:
            self.center, self.scale = frame_of(p)
        else:
            self.center, self.scale = np.asarray(frame[0], dtype=np.float64), float(frame[1])
        keep = np.all((t >= 0) & (t < len(p)), axis=1)
        keep[keep] &= np.all(finite[t[keep]], axis=1)
        keep &= (t[:, 0] != t[:, 1]) & (t[:, 1] != t[:, 2]) & (t[:, 0] != t[:, 2])
        self.triangle_ids = np.nonzero(keep)[0]  # embree prim id -> input triangle
        self.triangles = t[keep]
        self.threads = threads or default_threads()
        self._pool: concurrent.futures.ThreadPoolExecutor | None = None  # made by the first map or submit
        self._scene: Any | None = None  # an embreex EmbreeScene, unless no triangle is left
        if len(self.triangles):
            # Embree's default (not "robust") traversal: about a quarter faster here, and
            # it gave the same hits on every test mesh; robust mode only guards rays that
            # pass exactly through an edge, and our origins sit off the surface.
            self._scene = rtcore_scene.EmbreeScene(robust=False)
            vertices = self.normalise(np.where(finite[:, None], p, 0.0)).astype(np.float32)
            triangle_mesh(self._scene, vertices, self.triangles.astype(np.int32))
            # embreex builds the BVH on the first query: do it here, on one thread, so
            # worker threads never race to commit the scene.
            self._scene.run(np.zeros((1, 3), np.float32), np.ones((1, 3), np.float32), query="OCCLUDED")

    @property
    def empty(self) -> bool:
        return self._scene is None

    def normalise(self, points: np.ndarray) -> np.ndarray:
        return (points - self.center) / self.scale

    def origins(self, positions: np.ndarray, normals: np.ndarray) -> np.ndarray:
        """Normalised ray origins (V, 3) float32: positions pushed EPSILON along the normal."""
        return origins_in((self.center, self.scale), positions, normals)

    # --------------------------------------------------------------------- queries

    def map(self, fn: Callable[[_T], _R], items: Iterable[_T]) -> list[_R]:
        """``[fn(item) for item in items]`` on this scene's threads (one pool per scene)."""
        items = list(items)
        if self.threads == 1 or len(items) == 1:
            return [fn(item) for item in items]
        if self._pool is None:
            self._pool = concurrent.futures.ThreadPoolExecutor(self.threads)
        return list(self._pool.map(fn, items))

    def submit(self, fn: Callable[..., _R], *args: Any) -> concurrent.futures.Future[_R]:
        """Run ``fn(*args)`` on this scene's threads; returns a future."""
        if self._pool is None:
            self._pool = concurrent.futures.ThreadPoolExecutor(self.threads)
        return self._pool.submit(fn, *args)

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown()
            self._pool = None

    def occluded(self, origins: np.ndarray, dirs: np.ndarray, reach: np.ndarray | None = None) -> np.ndarray:
        """(N,) bool: whether each ray (normalised origin, unit direction) hits anything,
        within ``reach`` (N,) (normalised units; None: any distance). Runs on the calling
        thread: callers split work across ``map``."""
        if self._scene is None or origins.shape[0] == 0:  # i.e. self.empty
            return np.zeros(origins.shape[0], dtype=bool)
        o, d = _rays(origins, dirs)
        if reach is None:
            return self._scene.run(o, d, query="OCCLUDED") >= 0
        return self._scene.run(o, d, dists=np.ascontiguousarray(reach, dtype=np.float32), query="OCCLUDED") >= 0

    def closest_hits(self, origins: np.ndarray, dirs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Closest hit of each ray: (triangle index into the input triangles or -1,
        barycentric u, barycentric v), with P = (1 - u - v) V0 + u V1 + v V2. Runs on
        the calling thread."""
        n = origins.shape[0]
        if self._scene is None or n == 0:  # i.e. self.empty
            return np.full(n, -1, dtype=np.int64), np.zeros(n, np.float32), np.zeros(n, np.float32)
        tri, u, v, _ = self.closest_hits_at(origins, dirs)
        return tri, u, v

    def closest_hits_at(self, origins: np.ndarray,
                        dirs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``closest_hits`` and each hit's distance (normalised units; inf: none)."""
        n = origins.shape[0]
        if self._scene is None or n == 0:  # i.e. self.empty
            return (np.full(n, -1, dtype=np.int64), np.zeros(n, np.float32), np.zeros(n, np.float32),
                    np.full(n, np.inf, np.float32))
        o, d = _rays(origins, dirs)
        found = self._scene.run(o, d, query="INTERSECT", output=1)
        prim = found["primID"].astype(np.int64)
        hit = prim >= 0
        tri = np.full(n, -1, dtype=np.int64)
        tri[hit] = self.triangle_ids[prim[hit]]
        return tri, found["u"], found["v"], np.where(hit, found["tfar"], np.float32(np.inf))


class SplitScene:
    """Occlusion by two ray scenes in one frame, as if one: a ``still`` part (kept, and
    not closed here) and a ``moving`` part (a mesh's triangles that changed shape). A
    new shape then builds only its moving triangles: embreex takes about 0.75 us per
    triangle to take a mesh in and 0.4 us to build its tree, so a whole 200,000-triangle
    group costs a quarter of a second."""

    def __init__(self, still: RayScene, moving: RayScene | None, moving_offset: int = 0) -> None:
        if moving is not None and not (np.array_equal(still.center, moving.center) and still.scale == moving.scale):
            raise ValueError("the two parts of a split scene must share one frame")
        self.still, self.moving, self.moving_offset = still, moving, moving_offset
        self.center, self.scale, self.threads = still.center, still.scale, still.threads

    @property
    def empty(self) -> bool:
        return self.still.empty and (self.moving is None or self.moving.empty)

    def normalise(self, points: np.ndarray) -> np.ndarray:
        return self.still.normalise(points)

    def origins(self, positions: np.ndarray, normals: np.ndarray) -> np.ndarray:
        return self.still.origins(positions, normals)

    def map(self, fn: Callable[[_T], _R], items: Iterable[_T]) -> list[_R]:
        return (self.moving or self.still).map(fn, items)

    def submit(self, fn: Callable[..., _R], *args: Any) -> concurrent.futures.Future[_R]:
        return (self.moving or self.still).submit(fn, *args)

    def closest_hits(self, origins: np.ndarray, dirs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The nearer of the two parts' closest hits; the moving part's triangles are
        numbered after the still part's (``moving_offset``)."""
        tri, u, v, far = self.still.closest_hits_at(origins, dirs)
        if self.moving is None:
            return tri, u, v
        m_tri, m_u, m_v, m_far = self.moving.closest_hits_at(origins, dirs)
        nearer = m_far < far
        tri[nearer] = m_tri[nearer] + self.moving_offset
        u[nearer], v[nearer] = m_u[nearer], m_v[nearer]
        return tri, u, v

    def occluded(self, origins: np.ndarray, dirs: np.ndarray, reach: np.ndarray | None = None) -> np.ndarray:
        """(N,) bool: whether each ray hits either part (the moving part asked only for
        the rays the still part lets through)."""
        blocked = self.still.occluded(origins, dirs, reach)
        through = np.flatnonzero(~blocked)
        if through.size and self.moving is not None:
            blocked[through] = self.moving.occluded(origins[through], dirs[through],
                                                    None if reach is None else np.asarray(reach)[through])
        return blocked

    def close(self) -> None:
        if self.moving is not None:
            self.moving.close()


Tracer = RayScene | SplitScene  # what a bake traces


def _rays(origins: np.ndarray, dirs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    o = np.ascontiguousarray(origins, dtype=np.float32).reshape(-1, 3)
    d = np.ascontiguousarray(dirs, dtype=np.float32).reshape(-1, 3)
    if o.shape != d.shape:
        raise ValueError(f"origins and dirs must have the same shape, got {o.shape} and {d.shape}")
    return o, d
