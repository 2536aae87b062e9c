"""Diffuse transfer vectors (Sloan, Kautz and Snyder 2002).

A transfer vector T of a vertex turns SH lighting L (radiance, in the same frame as T)
into the vertex's outgoing radiance: ``radiance = T . L``. T includes the albedo and the
1/pi of the Lambertian BRDF, so a white unoccluded vertex under a uniform environment of
radiance 1 returns exactly 1 (the white furnace).
"""

from __future__ import annotations

import math

import numpy as np

from . import sh

__all__ = ["unshadowed", "as_albedo"]


def as_albedo(albedo, count: int) -> np.ndarray:
    """Per-vertex grey albedo (V,) in float64 from a scalar or a (V,) array in [0, 1]."""
    a = np.asarray(albedo, dtype=np.float64)
    if a.ndim == 0:
        a = np.full(count, float(a))
    if a.shape != (count,):
        raise ValueError(f"albedo must be a number or one value per vertex, shape ({count},), got {a.shape}")
    if not np.all(np.isfinite(a)) or np.any(a < 0.0) or np.any(a > 1.0):
        raise ValueError("albedo must be finite and within [0, 1] (a diffuse surface reflects at most what it receives)")
    return a


def unshadowed(normals, order: int, albedo=1.0) -> np.ndarray:
    """Cosine-only transfer, no rays: T_lm = albedo / pi * A_l * y_lm(n), the clamped
    cosine around the normal n. ``normals`` (V, 3) in the frame the lighting will be
    given in (the object's local frame for a bake). Returns float64 (V, order**2)."""
    order = sh.check_order(order)
    # A normal shorter than 1e-12 comes from a degenerate face: its direction is noise.
    n = sh.unit_vectors(normals, "normals", allow_single=False, min_length=1e-12)
    a = as_albedo(albedo, n.shape[0])
    band = sh.per_coefficient(sh.clamped_cosine(order), order) / math.pi
    return sh.basis(n, order) * band[None, :] * a[:, None]
