"""Frames and rotations shared by the bake and the relight (pure numpy).

* ``euler_xyz(angles)``: Blender's Euler XYZ convention, R = Rz(c) @ Ry(b) @ Rx(a), the
  matrix of ``mathutils.Euler((a, b, c), 'XYZ').to_matrix()``.
* ``rotation_part(matrix)``: the rotation of an object's 3x3 (or 4x4) world matrix with
  scale and shear taken out (polar decomposition). A mirrored object's orthogonal part q
  (det -1) becomes -q, a proper rotation, since SH lighting can only be turned.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

__all__ = ["euler_xyz", "rotation_part", "normal_matrix"]


def euler_xyz(angles: npt.ArrayLike) -> np.ndarray:
    """3x3 rotation of Euler angles (radians) about X, then Y, then Z (Blender's XYZ)."""
    a = np.asarray(angles, dtype=np.float64)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ValueError(f"angles must be three finite radians (X, Y, Z), got {angles!r}")
    cx, cy, cz = (math.cos(float(x)) for x in a)
    sx, sy, sz = (math.sin(float(x)) for x in a)
    # Rz @ Ry @ Rx written out: the live relight makes one per turn of the light.
    return np.array([[cz * cy, cz * sy * sx - sz * cx, cz * sy * cx + sz * sx],
                     [sz * cy, sz * sy * sx + cz * cx, sz * sy * cx - cz * sx],
                     [-sy, cy * sx, cy * cx]])


def _linear_part(matrix: npt.ArrayLike) -> np.ndarray:
    m = np.asarray(matrix, dtype=np.float64)
    if m.shape == (4, 4):
        m = m[:3, :3]
    if m.shape != (3, 3) or not np.all(np.isfinite(m)):
        raise ValueError(f"matrix must be a finite 3x3 or 4x4 transform, got shape {np.shape(matrix)}")
    return m


def _svd_of_invertible(matrix: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    m = _linear_part(matrix)
    u, s, vt = np.linalg.svd(m)
    if s[-1] <= 1e-12 * max(s[0], 1e-300):
        raise ValueError("matrix is singular (an object scaled to zero on some axis); give it a non-zero scale")
    return u, s, vt


def rotation_part(matrix: npt.ArrayLike) -> np.ndarray:
    """Nearest proper rotation to the linear part of ``matrix`` (polar decomposition)."""
    u, _, vt = _svd_of_invertible(matrix)
    q = u @ vt
    # A mirrored object has det(q) = -1; -q is a proper rotation that stays attached to
    # the object as it turns (flipping one axis instead would depend on rounding when
    # the scales tie).
    return q * np.sign(np.linalg.det(q))


def stretch(matrix: npt.ArrayLike) -> np.ndarray:
    """The shape the linear part of ``matrix`` gives an object, without its rotation,
    mirror or overall size: S / det(S)^(1/3), where matrix = Q S (polar decomposition, S
    symmetric positive definite, in the object's axes). Two matrices have the same
    stretch exactly when one is the other turned, mirrored and scaled uniformly, which
    leave a bake's shadows as they are; a non-uniform scale or a shear does not."""
    _, s, vt = _svd_of_invertible(matrix)
    return (vt.T * s) @ vt / np.cbrt(np.prod(s))


def normal_matrix(matrix: npt.ArrayLike) -> np.ndarray:
    """Inverse transpose of the linear part: turns local normals into world normals."""
    u, s, vt = _svd_of_invertible(matrix)
    return (u / s) @ vt  # (U S V^T)^-T = U S^-1 V^T
