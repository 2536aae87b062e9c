"""Relighting: one dot product per vertex and channel.

``radiance(transfer, light)``: transfer (V, n2) (grey: one vector per vertex) or
(V, n2, C) (one per colour channel); light (n2', C) or (n2',) SH radiance coefficients in
the transfer's frame, n2' >= n2 (higher bands of the light are dropped: the basis is
orthonormal, so truncation is exact projection). Returns (V, C) outgoing radiance.
"""

from __future__ import annotations

import numpy as np

from . import sh

__all__ = ["radiance", "light_in_local_frame"]


def radiance(transfer, light, out=None) -> np.ndarray:
    """Outgoing radiance (V, C) of every vertex; see the module docstring.

    float32 inputs stay float32 (the live relight path); ``out`` may be a preallocated
    (V, C) array to write into."""
    t = np.asarray(transfer)
    l = np.asarray(light)
    for name, arr in (("transfer", t), ("light", l)):
        if not np.issubdtype(arr.dtype, np.floating) and not np.issubdtype(arr.dtype, np.integer):
            raise ValueError(f"{name} must hold real numbers, got dtype {arr.dtype}")
    if out is not None and not isinstance(out, np.ndarray):
        raise ValueError(f"out must be a numpy array or None, got {type(out).__name__}")
    if t.ndim not in (2, 3):
        raise ValueError(f"transfer must be (V, n2) or (V, n2, C), got shape {t.shape}")
    sh.order_of(t.shape[1], "transfer")
    if l.ndim == 1:
        l = l[:, None]
    if l.ndim != 2:
        raise ValueError(f"light must be (n2,) or (n2, C), got shape {np.shape(light)}")
    if not np.all(np.isfinite(l)):
        raise ValueError("light contains NaN or Inf; project the environment again")
    sh.order_of(l.shape[0], "light")
    if l.shape[0] < t.shape[1]:
        raise ValueError(f"light has {l.shape[0]} coefficients but transfer needs {t.shape[1]}; project the light at a higher order")
    l = l[: t.shape[1]].astype(np.result_type(t.dtype, np.float32), copy=False)
    if out is not None and (out.shape != (t.shape[0], l.shape[1])):
        raise ValueError(f"out must have shape ({t.shape[0]}, {l.shape[1]}), got {out.shape}")
    if t.ndim == 3:
        if t.shape[2] != l.shape[1]:
            raise ValueError(f"transfer has {t.shape[2]} channels but light has {l.shape[1]}")
        # One BLAS product: (V, n2 C) against a block matrix holding light[j, c] at row
        # j C + c, column c (an einsum over the same arrays is ~15x slower).
        n2, channels = t.shape[1], t.shape[2]
        block = np.zeros((n2 * channels, channels), dtype=l.dtype)
        for c in range(channels):
            block[c::channels, c] = l[:, c]
        return np.matmul(np.ascontiguousarray(t).reshape(t.shape[0], n2 * channels), block, out=out)
    return np.matmul(t, l, out=out)


def light_in_local_frame(light_world, object_rotation) -> np.ndarray:
    """Turn world-space SH lighting into an object's local frame.

    ``object_rotation`` is the 3x3 rotation part of the object's world matrix (local to
    world). The object sees L_local(w) = L_world(R w), the world light turned by R^T."""
    l = np.asarray(light_world, dtype=np.float64)
    if l.ndim not in (1, 2) or not np.all(np.isfinite(l)):
        raise ValueError(f"light_world must be finite (n2,) or (n2, C) coefficients, got shape {l.shape}")
    order = sh.order_of(l.shape[0], "light_world")
    r = np.asarray(object_rotation, dtype=np.float64)
    if r.shape != (3, 3):
        raise ValueError(f"object_rotation must be 3x3, got shape {r.shape}")
    return sh.rotation(r.T, order) @ l
