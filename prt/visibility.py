"""The shadow pass: trace each vertex's rays and project the blocked ones onto the SH.

With cosine-weighted directions d_k (pdf cos/pi) the Monte Carlo estimate of a white
vertex's shadowed transfer in its local frame is (1/R) sum_k V_k y(d_k). We compute it as
the analytic cosine transfer minus the blocked part, u - (1/R) sum_k O_k y(d_k) (O = 1 -
V): a control variate that is exact where nothing blocks the sky, so noise comes only
from the blocked rays. The blocked sum is one matrix product of the blocked mask with
the shared table y(d_k). Where a receiver's faces meet at an angle (``faceplanes``), a
blocked ray k only blocks the share c_k / F of it that its faces' planes let through (c_k
of its F planes cleared): the blocked sum becomes sum_k O_k c_k y(d_k), divided by F
once per receiver; what the planes themselves hide is ``faceplanes.below_sums``'. The
table is rounded to multiples of 2^-32 (far below float32 storage), so every partial sum
is exact in float64: the product's bits do not depend on BLAS blocking, threads or which
vertices share a batch.
"""

from __future__ import annotations

import math

import numpy as np

from . import bounce, faceplanes, raytrace, sampling, sh

__all__ = ["SharedSet", "SliceResult", "trace_slice"]

_GRID = 2.0 ** -32


class SharedSet:
    """The R directions every vertex shares (local frame) and their SH table."""

    def __init__(self, rays: int, order: int) -> None:
        if rays > 1 << 16:
            raise ValueError(f"rays must be at most {1 << 16} per vertex, got {rays}")
        self.rays = rays
        self.order = order
        self.local = sampling.hemisphere_set(rays)
        self.local32 = self.local.astype(np.float32)
        self.table = np.round(sh.basis(self.local, order) / _GRID) * _GRID  # (R, n2), exact sums
        band = sh.per_coefficient(sh.clamped_cosine(order), order) / math.pi
        zenith = sh.basis(np.array([[0.0, 0.0, 1.0]]), order)[0]
        self.cosine = band * zenith  # analytic local transfer of a white, open vertex


class SliceResult:
    """What tracing rays [start, stop) of a slice of vertices found.

    ``blocked`` (V, n2): sum over blocked rays of y(d_k) (not yet divided by R; with
    face planes, the weighted sum of the module docstring, not yet divided by F either);
    ``blocked_count`` (V,): how many rays were blocked; ``entries``: for bounces, the
    transport entries (row in the slice, col, weight) of the blocked rays, else None;
    ``cleared`` (V,) with face planes, the planes the rays cleared, summed (else None)."""

    def __init__(self, blocked: np.ndarray | None, blocked_count: np.ndarray, entries: bounce.Entries | None,
                 cleared: np.ndarray | None = None) -> None:
        self.blocked = blocked
        self.blocked_count = blocked_count
        self.entries = entries
        self.cleared = cleared


def trace_slice(scene: raytrace.Tracer, origins: np.ndarray, frames_v: np.ndarray, shared: SharedSet, start: int,
                stop: int, receivers: bounce.Receivers | None = None, counts_only: bool = False,
                planes: faceplanes.PlaneSlice | None = None) -> SliceResult:
    """Trace rays ``start:stop`` of the shared set from each vertex of a slice, on the
    calling thread (callers run slices on ``scene``'s threads).

    ``origins`` (V, 3) normalised ray origins (``scene.origins``), ``frames_v`` (V, 3, 3)
    vertex frames (float32 is enough: directions are built in float32);
    ``receivers`` (a ``bounce.Receivers``) asks for closest hits and transport entries
    (rows relative to the slice); ``counts_only`` for the blocked counts alone (any hit,
    no sums: ``blocked`` is None), a probe's cheapest answer; ``planes`` the slice's
    face planes (None: every ray keeps its full weight)."""
    local = shared.local32[start:stop]
    rays_each = local.shape[0]
    dirs = sampling.world_directions(frames_v, local).reshape(-1, 3)
    ray_origins = np.repeat(origins, rays_each, axis=0)
    entries: bounce.Entries | None = None
    cleared = None if planes is None else faceplanes.clear_counts(dirs.reshape(-1, rays_each, 3), planes,
                                                                   shared.local[start:stop, 2])
    if counts_only:
        occluded = scene.occluded(ray_origins, dirs).reshape(-1, rays_each)
        return SliceResult(None, np.count_nonzero(occluded, axis=1), None)
    if receivers is not None:
        tri, u, v = scene.closest_hits(ray_origins, dirs)
        hit = tri >= 0
        flat = np.nonzero(hit)[0]
        blocked = hit.reshape(-1, rays_each)
        rows = flat // rays_each
        share = None
        if cleared is not None and planes is not None:  # a hit's light reaches the corners whose plane it clears
            share = (cleared.ravel()[flat] / np.repeat(planes.faces, rays_each)[flat]).astype(np.float32)
        entries = bounce.entries_from_hits(rows, tri[flat], u[flat], v[flat], dirs[flat], receivers, share)
    else:
        blocked = scene.occluded(ray_origins, dirs).reshape(-1, rays_each)
    weights = blocked.astype(np.float64)
    if cleared is not None:
        weights *= cleared
    # einsum, not BLAS: slices run on every core already, and a threaded BLAS called from
    # them would busy-wait on the cores the rays need. Exact either way (see SharedSet).
    sums = np.einsum("vr,rc->vc", weights, shared.table[start:stop])
    return SliceResult(sums, np.count_nonzero(blocked, axis=1), entries,
                       None if cleared is None else cleared.sum(axis=1))

