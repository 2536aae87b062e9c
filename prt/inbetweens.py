"""Where to bake a shape key's in-betweens: evenly in how far its normals have turned.

A relative key moves every vertex in a straight line, basis to key, with its value, so
its surface turns unevenly: a flap folding 90 degrees turns 18 degrees over the first
quarter of the value and 27 over the second. The turn between two baked shapes is what
the blend must bridge (``prt.shapes``), so in-betweens are spaced by it: the path's
turn ``path_turn`` sums, over fine steps of the value, the 99th percentile of the
vertices' turn in each step, and ``spaced`` places the in-betweens where it reaches
equal parts. A path that turns and turns back counts both ways.

Positions between the basis and the key are the straight line's: exact for a key under
no modifier or a linear one (Subdivision Surface), an estimate under others. Only where
to bake rests on it; each in-between is then baked on the surface Blender shows.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from . import geometry

__all__ = ["FINE_STEPS", "path_turn", "spaced"]

FINE_STEPS = 32  # steps of the value the path's turn is summed over


def path_turn(basis: npt.ArrayLike, key: npt.ArrayLike, triangles: npt.ArrayLike,
              fine: int = FINE_STEPS) -> tuple[np.ndarray, np.ndarray]:
    """(values (fine + 1,) from 0 to 1, the path's turn up to each, degrees) of the key
    moving positions (P, 3) from ``basis`` to ``key`` over ``triangles`` (F, 3). Only
    the key's part counts: the vertices of the triangles it moves (a key that moves a
    lip is not diluted by the rest of the head); a vertex without a normal at either end
    of a step does not count in it."""
    p0 = np.asarray(basis, dtype=np.float64)
    move = np.asarray(key, dtype=np.float64) - p0
    t = np.asarray(triangles, dtype=np.int64).reshape(-1, 3)
    values = np.linspace(0.0, 1.0, fine + 1)
    part = np.zeros(len(p0), dtype=bool)
    part[t[np.any(np.any(move[t] != 0.0, axis=2), axis=1)].ravel()] = True
    if not part.any():
        return values, np.zeros_like(values)
    around = t[np.any(part[t], axis=1)]  # every triangle a vertex of the part is in
    normals = [geometry.vertex_normals(p0 + v * move, around)[part] for v in values]
    steps = []
    for a, b in zip(normals[:-1], normals[1:], strict=True):
        usable = np.any(a != 0.0, axis=1) & np.any(b != 0.0, axis=1)
        cosine = np.clip(np.einsum("vi,vi->v", a[usable], b[usable]), -1.0, 1.0)
        steps.append(float(np.degrees(np.percentile(np.arccos(cosine), 99))) if cosine.size else 0.0)
    return values, np.concatenate([[0.0], np.cumsum(steps)])


def spaced(values: npt.ArrayLike, turn: npt.ArrayLike, count: int) -> np.ndarray:
    """The ``count`` - 1 values between 0 and 1 that split the path's ``turn`` (as
    ``path_turn`` gives it, ascending) into ``count`` equal parts, linear between its
    steps; evenly spaced values where it does not turn."""
    v, t = np.asarray(values, dtype=np.float64), np.asarray(turn, dtype=np.float64)
    parts = np.arange(1, count) / count
    if t[-1] <= 0.0:
        return parts
    rising = np.concatenate([[True], np.diff(t) > 0.0])  # flat stretches: their first value
    return np.interp(parts * t[-1], t[rising], v[rising])
