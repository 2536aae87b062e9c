"""Frames and rotations shared by the bake and the relight (pure numpy).

* ``euler_xyz(angles)``: Blender's Euler XYZ convention, R = Rz(c) @ Ry(b) @ Rx(a), the
  matrix of ``mathutils.Euler((a, b, c), 'XYZ').to_matrix()``.
* ``rotation_part(matrix)``: the rotation of an object's 3x3 (or 4x4) world matrix with
  scale and shear taken out (polar decomposition); mirroring is folded into a proper
  rotation, since SH lighting can only be turned, not mirrored.
"""

from __future__ import annotations

import numpy as np

__all__ = ["euler_xyz", "rotation_part", "normal_matrix"]


def euler_xyz(angles) -> np.ndarray:
    """3x3 rotation of Euler angles (radians) about X, then Y, then Z (Blender's XYZ)."""
    a = np.asarray(angles, dtype=np.float64)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ValueError(f"angles must be three finite radians (X, Y, Z), got {angles!r}")
    cx, cy, cz = np.cos(a)
    sx, sy, sz = np.sin(a)
    rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return rz @ ry @ rx


def _linear_part(matrix) -> np.ndarray:
    m = np.asarray(matrix, dtype=np.float64)
    if m.shape == (4, 4):
        m = m[:3, :3]
    if m.shape != (3, 3) or not np.all(np.isfinite(m)):
        raise ValueError(f"matrix must be a finite 3x3 or 4x4 transform, got shape {np.shape(matrix)}")
    return m


def rotation_part(matrix) -> np.ndarray:
    """Nearest proper rotation to the linear part of ``matrix`` (polar decomposition)."""
    m = _linear_part(matrix)
    u, s, vt = np.linalg.svd(m)
    if s[-1] <= 1e-12 * max(s[0], 1e-300):
        raise ValueError("matrix is singular (an object scaled to zero on some axis); give it a non-zero scale")
    d = np.ones(3)
    d[2] = np.sign(np.linalg.det(u @ vt))
    return (u * d) @ vt


def normal_matrix(matrix) -> np.ndarray:
    """Inverse transpose of the linear part: turns local normals into world normals."""
    return np.linalg.inv(_linear_part(matrix)).T
