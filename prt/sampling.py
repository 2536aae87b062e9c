"""Ray directions: one stratified, cosine-weighted hemisphere set shared by every vertex,
turned into each vertex's frame by a rotation drawn from a hash of (seed, vertex id).

* The shared set (local frame, +Z the normal) is Roberts' R2 low-discrepancy sequence
  mapped to the cosine-weighted hemisphere (r = sqrt(u), phi = 2 pi v). Every prefix of it
  is evenly spread, so a first batch of rays (the AUTO probe) is itself stratified.
* Vertex frame ``F_v = Rz(phi_n) Ry(theta_n) Rz(spin_v)``: (theta_n, phi_n) are the
  normal's polar angles, so ``F_v @ (0, 0, 1) = n``; ``spin_v`` in [0, 2 pi) comes from
  splitmix64 of (seed, vertex id). Neighbouring vertices get uncorrelated sets, and a
  vertex's directions depend on nothing but (seed, id, normal): not on threads, chunks
  or the other vertices in the batch.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

__all__ = ["hemisphere_set", "spin_angles", "normal_cos_sin", "frames", "world_directions"]

_PLASTIC = 1.32471795724474602596  # R2 sequence: x_k = frac(0.5 + k / g^(1, 2))
_MASK64 = np.uint64(0xFFFFFFFFFFFFFFFF)


def hemisphere_set(count: int) -> np.ndarray:
    """(count, 3) float64 unit directions, cosine-weighted about +Z (pdf cos(theta)/pi)."""
    if isinstance(count, bool) or int(count) != count or count < 1:
        raise ValueError(f"count must be a positive whole number of rays, got {count!r}")
    k = np.arange(int(count), dtype=np.float64)
    u = np.mod(0.5 + k / _PLASTIC, 1.0)
    v = np.mod(0.5 + k / (_PLASTIC * _PLASTIC), 1.0)
    r = np.sqrt(u)
    phi = 2.0 * math.pi * v
    return np.stack([r * np.cos(phi), r * np.sin(phi), np.sqrt(np.maximum(1.0 - u, 0.0))], axis=1)


def _splitmix64(x: np.ndarray) -> np.ndarray:
    with np.errstate(over="ignore"):
        x = (x + np.uint64(0x9E3779B97F4A7C15)) & _MASK64
        x = ((x ^ (x >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)) & _MASK64
        x = ((x ^ (x >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)) & _MASK64
        return x ^ (x >> np.uint64(31))


def spin_angles(seed: int, vertex_ids: npt.ArrayLike) -> np.ndarray:
    """Per-vertex spin about the normal, radians in [0, 2 pi), from (seed, vertex id)."""
    if isinstance(seed, bool) or int(seed) != seed:
        raise ValueError(f"seed must be an integer, got {seed!r}")
    ids = np.asarray(vertex_ids)
    if ids.ndim != 1 or (ids.size and (not np.issubdtype(ids.dtype, np.integer) or ids.min() < 0)):
        raise ValueError("vertex_ids must be a 1-D array of non-negative integers")
    key = _splitmix64(np.full(ids.shape, int(seed) & 0xFFFFFFFFFFFFFFFF, dtype=np.uint64))
    h = _splitmix64(key ^ ids.astype(np.uint64))
    return (h >> np.uint64(11)).astype(np.float64) * (2.0 * math.pi / 2.0**53)


def object_key(name: str) -> int:
    """A receiver's object as a 31-bit ray seed key, from its name alone (blake2b), so
    an object's rays never depend on what else is baked with it, or in which order."""
    import hashlib
    digest = hashlib.blake2b(str(name).encode("utf-8"), digest_size=8).digest()
    return int.from_bytes(digest, "little") & 0x7FFFFFFF


def receiver_ids(key: int, local: npt.ArrayLike) -> np.ndarray:
    """int64 ray seed ids of an object's receivers: its ``key`` (``object_key``) in the
    high 32 bits, each receiver's own index (a vertex row, a flat texel) in the low 32."""
    local = np.asarray(local, dtype=np.int64)
    if local.size and (local.min() < 0 or local.max() >= 2 ** 32):
        raise ValueError("receiver indices must be in 0 .. 2**32 - 1")
    if not 0 <= int(key) < 2 ** 31:
        raise ValueError(f"a seed key is a 31-bit non-negative integer, got {key!r}")
    return (np.int64(key) << np.int64(32)) | local


def normal_cos_sin(normals: np.ndarray) -> tuple[tuple[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]:
    """((cos theta, sin theta), (cos phi, sin phi)) of unit normals, straight from the
    components: no inverse trigonometry, whose SIMD and scalar paths in numpy round
    differently depending on where arrays sit in memory. phi = 0 at the poles."""
    s = np.hypot(normals[:, 0], normals[:, 1])
    pole = s == 0.0
    safe = np.where(pole, 1.0, s)
    cos_phi = np.where(pole, 1.0, normals[:, 0] / safe)
    sin_phi = np.where(pole, 0.0, normals[:, 1] / safe)
    return (normals[:, 2], s), (cos_phi, sin_phi)


def frames(normals: np.ndarray, spins: np.ndarray) -> np.ndarray:
    """(V, 3, 3) vertex frames F_v = Rz(phi_n) Ry(theta_n) Rz(spin_v); column 2 is n."""
    (cb, sb), (ca, sa) = normal_cos_sin(normals)
    cc, sc = np.cos(spins), np.sin(spins)
    f = np.empty((normals.shape[0], 3, 3))
    f[:, 0, 0] = ca * cb * cc - sa * sc
    f[:, 0, 1] = -ca * cb * sc - sa * cc
    f[:, 0, 2] = ca * sb
    f[:, 1, 0] = sa * cb * cc + ca * sc
    f[:, 1, 1] = -sa * cb * sc + ca * cc
    f[:, 1, 2] = sa * sb
    f[:, 2, 0] = -sb * cc
    f[:, 2, 1] = sb * sc
    f[:, 2, 2] = cb
    return f


def paired_directions(frames_v: np.ndarray, local: np.ndarray) -> np.ndarray:
    """(N, 3) float32: frame ``frames_v[i]`` (N, 3, 3) applied to direction ``local[i]``
    (N, 3), each to the bit as ``world_directions`` makes it (the same float32 products
    and sums, in the same order): a few rays picked from many vertices."""
    f = frames_v.astype(np.float32, copy=False)
    l32 = local.astype(np.float32, copy=False)
    out = np.empty((len(f), 3), dtype=np.float32)
    for i in range(3):
        component = f[:, i, 0] * l32[:, 0]
        component += f[:, i, 1] * l32[:, 1]
        component += f[:, i, 2] * l32[:, 2]
        out[:, i] = component
    return out


def world_directions(frames_v: np.ndarray, local: np.ndarray) -> np.ndarray:
    """(V, R, 3) float32 ray directions: every vertex's frame applied to the shared set.
    Elementwise (no BLAS), so a direction's bits never depend on the batch it is in;
    each component is built contiguously, then interleaved once."""
    count, rays = frames_v.shape[0], local.shape[0]
    f = frames_v.astype(np.float32, copy=False)
    l32 = local.astype(np.float32, copy=False)
    axes = [l32[None, :, j] for j in range(3)]
    component = np.empty((count, rays), dtype=np.float32)
    term = np.empty((count, rays), dtype=np.float32)
    out = np.empty((count, rays, 3), dtype=np.float32)
    for i in range(3):
        np.multiply(f[:, i, 0, None], axes[0], out=component)
        np.multiply(f[:, i, 1, None], axes[1], out=term)
        component += term
        np.multiply(f[:, i, 2, None], axes[2], out=term)
        component += term
        out[:, :, i] = component
    return out
