"""Transfer for a mesh that changes shape: a blend of its baked shapes, each turned
with the surface.

A mesh baked at several shapes (the basis and each shape key at value 1 alone, or
frames of an animation) holds one transfer per shape j, ``T_j``, in the object's frame.
A shape shown between them is a linear blend of the baked ones with coefficients
``c_j`` (``key_coefficients``, ``frame_coefficients``), and so is its light, but for one
thing: where the surface turns, each baked transfer's lobes point the way that baked
surface faced. So each is first taken into its vertex's local frame ``F_j`` (tangent
along its edge to a fixed neighbour, bitangent, normal: columns, object frame), blended
there, and the blend is turned into the shown surface's frame ``F``, made from the
blended normals and edges (the edges are linear in the positions, so theirs is exact;
the normals' blend, renormalised, is close where each baked shape spans a moderate turn):

    T = M(F) sum_j c_j M(F_j^T) T_j        (M: the SH rotation, ``prt.sh``)

A rigid turn of the surface near a vertex is then undone exactly, twist about the
normal included. A blend that is one baked shape exactly (its coefficient 1, the others
0) returns that shape's transfer bit for bit. The turn cannot know what the motion does
to the shadows and bounces themselves (an ear bending toward a cheek): that is what a
bake of the shape in between adds.

Layout: the turned transfers are kept coefficient-major, (n2, C * V) float32, every
channel's vertices after the previous channel's, so the per-vertex turn streams over
whole rows and each channel's block is a (V, n2) view for the product.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping, Sequence

import numpy as np
import numpy.typing as npt

from . import relight, sh

__all__ = ["local_frames", "frame_pairs", "neighbours", "edges_to", "zyz_pairs", "key_coefficients", "joint_grids",
           "frame_coefficients", "DIAGONALS", "ShapeTransfers", "BakedShapes", "Shown"]

Pairs = tuple[tuple[np.ndarray, np.ndarray], ...]  # (cos, sin) of alpha, beta, gamma, (V,) each
# Below this sin(beta) the ZYZ split is degenerate, alpha taken as 0: in float32 the
# entries that split alpha from gamma (about sin(beta) in size) round to nothing first.
_SIN_FLOOR = {np.dtype(np.float64): 1e-9, np.dtype(np.float32): 1e-4}


def neighbours(edges: npt.ArrayLike, count: int) -> np.ndarray:
    """(V,) int64: for each of ``count`` vertices the other end of its first edge in
    ``edges`` (E, 2), or the vertex itself when it has none: a fixed neighbour whose
    direction gives each shape's tangent."""
    e = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
    out = np.arange(count, dtype=np.int64)
    if len(e) == 0:
        return out
    ends = np.concatenate([e[:, 0], e[:, 1]])
    others = np.concatenate([e[:, 1], e[:, 0]])
    edge = np.tile(np.arange(len(e)), 2)
    order = np.lexsort((edge, ends))  # by vertex, each vertex's edges in their order
    first = np.ones(len(order), dtype=bool)
    first[1:] = ends[order][1:] != ends[order][:-1]
    out[ends[order][first]] = others[order][first]
    return out


def edges_to(positions: npt.ArrayLike, neighbour: npt.ArrayLike) -> np.ndarray:
    """(V, 3) each vertex's edge to its fixed ``neighbour`` (``neighbours``): where its
    tangent points. Linear in the positions, so a blend of shapes' edges is the blended
    shape's edge."""
    p = np.asarray(positions)
    return p[np.asarray(neighbour, dtype=np.int64)] - p


def _columns(edges: npt.ArrayLike, normals: npt.ArrayLike, dtype: type) -> tuple:
    """The frames' columns tangent, bitangent, normal as (3, V) arrays in ``dtype``,
    component by component (no (V, 3, 3) temporaries: the live relight makes them on
    every change of shape); and where a vertex has a normal."""
    e: np.ndarray = np.ascontiguousarray(np.asarray(edges).reshape(-1, 3).T, dtype=dtype)  # rows: x, y, z
    n: np.ndarray = np.ascontiguousarray(np.asarray(normals).reshape(-1, 3).T, dtype=dtype)
    length = np.sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2])
    has_normal = length > 0.5
    n = np.where(has_normal, n / np.where(has_normal, length, 1.0), np.array([[0.0], [0.0], [1.0]], dtype))
    e_len = np.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2])
    t = e - (e[0] * n[0] + e[1] * n[1] + e[2] * n[2]) * n
    t_len = np.sqrt(t[0] * t[0] + t[1] * t[1] + t[2] * t[2])
    weak = t_len <= (1e-3 if dtype == np.float32 else 1e-6) * e_len  # no edge, or one along the normal
    if np.any(weak):
        nw = n[:, weak]
        axis = np.where(np.abs(nw[0]) < 0.9, np.array([[1.0], [0.0], [0.0]], dtype),
                        np.array([[0.0], [1.0], [0.0]], dtype))
        t[:, weak] = axis - (axis * nw).sum(axis=0) * nw
        t_len[weak] = np.sqrt((t[:, weak] ** 2).sum(axis=0))
    t /= t_len
    b = np.stack([n[1] * t[2] - n[2] * t[1], n[2] * t[0] - n[0] * t[2], n[0] * t[1] - n[1] * t[0]])
    return t, b, n, has_normal


def local_frames(edges: npt.ArrayLike, normals: npt.ArrayLike) -> np.ndarray:
    """(V, 3, 3) float64 rotations: per vertex the columns tangent, bitangent, normal
    (object frame). The tangent is the vertex's edge to its fixed neighbour
    (``edges_to``) made perpendicular to the unit ``normals`` (V, 3); where that fails
    (no edge, or one along the normal) a fixed axis stands in; a vertex without a
    normal (zero) gets the identity."""
    t, b, n, has_normal = _columns(edges, normals, np.float64)
    frames = np.stack([t.T, b.T, n.T], axis=2)
    frames[~has_normal] = np.eye(3)
    return frames


def frame_pairs(edges: npt.ArrayLike, normals: npt.ArrayLike, dtype: type = np.float32) -> Pairs:
    """``zyz_pairs(local_frames(edges, normals))``, read off the frames' columns without
    building the matrices: the shown surface's turn, made on every change of shape."""
    t, b, n, has_normal = _columns(edges, normals, dtype)
    t[:, ~has_normal] = np.array([[1.0], [0.0], [0.0]], dtype)  # the identity's columns
    b[:, ~has_normal] = np.array([[0.0], [1.0], [0.0]], dtype)
    return _pairs(n[0], n[1], n[2], t[2], b[2], t[1], b[1])


def _pairs(r02: np.ndarray, r12: np.ndarray, r22: np.ndarray, r20: np.ndarray, r21: np.ndarray,
           r10: np.ndarray, r11: np.ndarray) -> Pairs:
    """(cos, sin) of alpha, beta, gamma of R = Rz(alpha) Ry(beta) Rz(gamma) from the
    entries of R that decide them; where sin(beta) vanishes alpha is 0 and gamma
    carries the whole turn about Z."""
    sin_b = np.sqrt(r02 * r02 + r12 * r12)
    split = sin_b > _SIN_FLOOR.get(sin_b.dtype, 1e-9)
    safe = np.where(split, sin_b, 1.0)
    one, zero = np.ones_like(sin_b), np.zeros_like(sin_b)
    pairs = ((np.where(split, r02 / safe, one), np.where(split, r12 / safe, zero)),
             (np.clip(r22, -1.0, 1.0), sin_b),
             (np.where(split, -r20 / safe, r11), np.where(split, r21 / safe, r10)))
    # Renormalise each pair: entries rounded apart by a few ulps must still make a turn.
    out = []
    for c, s in pairs:
        h = np.sqrt(c * c + s * s)
        out.append((c / h, s / h))
    return tuple(out)


def zyz_pairs(rotations: npt.ArrayLike, dtype: type = np.float64) -> Pairs:
    """(cos, sin) pairs of (alpha, beta, gamma) with R_v = Rz(alpha) Ry(beta) Rz(gamma)
    for each rotation (V, 3, 3), as ``sh.rotate_zyz_cs`` takes them, in ``dtype``.
    Built from the matrix entries (no trigonometric calls)."""
    r: np.ndarray = np.asarray(rotations, dtype=np.float64).reshape(-1, 3, 3).astype(dtype)
    return _pairs(r[:, 0, 2], r[:, 1, 2], r[:, 2, 2], r[:, 2, 0], r[:, 2, 1], r[:, 1, 0], r[:, 1, 1])


DIAGONALS = ("falling", "rising")  # how two keys baked together split each cell of their grid


def key_coefficients(values: npt.ArrayLike, samples: Sequence, diagonals: Mapping | None = None) -> np.ndarray:
    """Coefficients of the baked shapes for relative shape keys at ``values`` (K,).

    Shape 0 is the basis; shape j >= 1 is ``samples[j - 1]``: one key alone at a value,
    (key, value) (value 1, and in-betweens where a key turns the surface far), or two
    keys together, ((key, value), (key, value)). A key's vertex group and relative key
    are as Blender evaluates them. The shape shown is the basis plus each key's
    displacement, so its transfer is too: each key's part is the linear blend of its two
    samples around its value (the basis its sample at 0; past its first or last sample,
    the nearest segment carried on), less the basis.

    Two keys baked together at every pair of their own samples (the basis aside) are
    blended over that grid instead of summed: their part is the linear blend over the
    triangle of the grid holding their values, each cell split by its diagonal
    ``diagonals[(a, b)]`` (a < b): "falling" joins (a's lower sample, b's upper) to (a's
    upper, b's lower), for keys whose joint effect follows the sum of their values (two
    parts folding toward each other), "rising" joins the lower corner to the upper one
    (effects that follow their difference). A grid shape is exact; the blend is
    continuous and linear within each triangle."""
    v = np.asarray(values, dtype=np.float64).ravel()
    if not np.all(np.isfinite(v)):
        raise ValueError("shape key values must be finite")
    singles, pairs = _checked_samples(samples)
    c = np.zeros(len(samples) + 1)
    c[0] = 1.0
    segments = {}
    for k in np.flatnonzero(v):
        segments[k] = _segment(v[k], [(0.0, 0)] + sorted(singles.get(k, [])), k)
        lo, hi, t = segments[k]
        c[lo] += 1.0 - t
        c[hi] += t
        c[0] -= 1.0
    for (a, b), grid in pairs.items():
        if a in segments and b in segments:
            diagonal = (diagonals or {}).get((a, b))
            if diagonal not in DIAGONALS:
                raise ValueError(f"keys {a} and {b} were baked together: say how their cells are split, one of "
                                 f"{DIAGONALS}, got {diagonal!r}")
            _add_joint(c, segments[a], segments[b], _corners(grid, singles, (a, b)), diagonal)
    return c


def joint_grids(samples: Sequence, names: Sequence[str] | None = None) -> dict:
    """{(key a, key b): {(value a, value b): shape}} of the keys baked together in
    ``key_coefficients``' samples (a < b, in their first shape's order), checked to be
    what the blend reads: each shape of both at values each key was baked at alone, and
    one at every pair of those values. ``names``: the keys' names for the messages
    (default: their indices). Raises ValueError naming the shape or pair at fault."""
    return _checked_samples(samples, names)[1]


def _checked_samples(samples: Sequence, names: Sequence[str] | None = None) -> tuple[dict, dict]:
    """``_split_samples`` of ``samples``, every grid of keys baked together checked (``joint_grids``)."""
    singles, pairs = _split_samples(samples, names)
    name = (lambda k: names[k]) if names is not None else str
    for (a, b), grid in pairs.items():
        alone = {k: {v for v, _ in singles.get(k, [])} for k in (a, b)}
        for (va, vb), j in grid.items():
            for k, v in ((a, va), (b, vb)):
                if v not in alone[k]:
                    raise ValueError(f"shape {j} holds key {name(k)} at {v:g}, at which it was not baked alone")
        missing = [(va, vb) for va in sorted(alone[a]) for vb in sorted(alone[b]) if (va, vb) not in grid]
        if missing:
            raise ValueError(f"keys {name(a)} and {name(b)} were baked together, but not at {missing[0][0]:g} and "
                             f"{missing[0][1]:g}")
    return singles, pairs


def _split_samples(samples: Sequence, names: Sequence[str] | None = None) -> tuple[dict, dict]:
    """({key: [(value, shape)]}, {(key a, key b): {(value a, value b): shape}}) of
    ``key_coefficients``' samples, a < b."""
    singles: dict = {}
    pairs: dict = {}
    for j, sample in enumerate(samples, start=1):
        if isinstance(sample[0], (tuple, list)):
            if len(sample) != 2:
                raise ValueError(f"shape {j} holds {len(sample)} keys together, not two")
            (a, va), (b, vb) = sorted((int(k), float(x)) for k, x in sample)
            if a == b:
                raise ValueError(f"shape {j} pairs key {names[a] if names is not None else a} with itself")
            pairs.setdefault((a, b), {})[(va, vb)] = j
        else:
            singles.setdefault(int(sample[0]), []).append((float(sample[1]), j))
    return singles, pairs


def _segment(value: float, own: list, key: int) -> tuple[int, int, float]:
    """(lower shape, upper shape, t) of the two samples ``own`` ((value, shape),
    ascending, the basis first) around ``value``, t its place between them (the end
    segments carried on: t outside [0, 1])."""
    if len(own) < 2:
        raise ValueError(f"key {key} has a value but no baked shape")
    at = [s for s, _ in own]
    i = int(np.clip(np.searchsorted(at, value, side="right") - 1, 0, len(own) - 2))
    (lo, j_lo), (hi, j_hi) = own[i], own[i + 1]
    return j_lo, j_hi, (value - lo) / (hi - lo)


def _corners(grid: dict, singles: dict, keys: tuple) -> Callable[[int, int], int]:
    """The shape of two keys at (shape of a alone, shape of b alone): the basis, one
    alone, or both together from ``grid``."""
    value_a = {j: s for s, j in singles[keys[0]]}
    value_b = {j: s for s, j in singles[keys[1]]}

    def shape(ja: int, jb: int) -> int:
        return ja + jb if ja == 0 or jb == 0 else grid[(value_a[ja], value_b[jb])]  # whole: _checked_samples
    return shape


def _add_joint(c: np.ndarray, seg_a: tuple, seg_b: tuple, shape: Callable[[int, int], int], diagonal: str) -> None:
    """Replace two keys' parts in ``c`` (each its segment's blend, less the basis) by
    the blend over the triangle of their grid cell holding (u, v)."""
    (a0, a1, u), (b0, b1, v) = seg_a, seg_b
    if diagonal == "falling":
        corners = ([(a0, b0, 1.0 - u - v), (a1, b0, u), (a0, b1, v)] if u + v <= 1.0 else
                   [(a1, b1, u + v - 1.0), (a1, b0, 1.0 - v), (a0, b1, 1.0 - u)])
    else:
        corners = ([(a0, b0, 1.0 - u), (a1, b0, u - v), (a1, b1, v)] if u >= v else
                   [(a0, b0, 1.0 - v), (a0, b1, v - u), (a1, b1, u)])
    for ja, jb, w in corners:
        c[shape(ja, jb)] += w
    for j, w in ((a0, 1.0 - u), (a1, u), (b0, 1.0 - v), (b1, v), (0, -1.0)):
        c[j] -= w


def frame_coefficients(baked: npt.ArrayLike, frame: float) -> np.ndarray | None:
    """Coefficients of shapes baked at the ascending frames ``baked`` for ``frame``:
    linear between the two around it, exactly one at a baked frame; None outside the
    baked range (no blend is known there)."""
    f = np.asarray(baked, dtype=np.float64).ravel()
    if len(f) == 0 or np.any(np.diff(f) <= 0.0):
        raise ValueError("baked frames must be given in ascending order, without repeats")
    c = np.zeros(len(f))
    if not f[0] <= frame <= f[-1]:
        return None
    hi = int(np.searchsorted(f, frame, side="left"))
    if f[hi] == frame:
        c[hi] = 1.0
        return c
    t = (frame - f[hi - 1]) / (f[hi] - f[hi - 1])
    c[hi - 1], c[hi] = 1.0 - t, t
    return c


def _major(transfer: np.ndarray) -> np.ndarray:
    """(V, n2[, C]) -> (n2, C, V) coefficient-major, each channel's vertices in a run."""
    t = transfer if transfer.ndim == 3 else transfer[:, :, None]
    return np.ascontiguousarray(np.transpose(t, (1, 2, 0)))


def _turned(major: np.ndarray, pairs: Pairs) -> np.ndarray:
    """``major`` (n2, C, V) C-contiguous with vertex v's rows turned by its ``pairs``
    ((V,) each); overwritten."""
    n2, channels, count = major.shape
    a, b, c = (tuple(np.tile(x, channels) for x in pair) for pair in pairs)
    flat = sh.rotate_zyz_major(major.reshape(n2, channels * count), a, b, c, by_band=True)  # type: ignore[arg-type]
    return flat.reshape(n2, channels, count)


class ShapeTransfers:
    """The transfers of a mesh's baked shapes, ``transfers[j]`` (V, n2) or (V, n2, C) in
    the object's frame, with each shape's ``frames[j]`` (V, 3, 3, ``local_frames``),
    kept turned into the local frames for ``blend``."""

    def __init__(self, transfers: Sequence[npt.ArrayLike], frames: Sequence[npt.ArrayLike]) -> None:
        if not transfers or len(transfers) != len(frames):
            raise ValueError(f"need one frame array per transfer, got {len(transfers)} transfers and "
                             f"{len(frames)} frame arrays")
        raw = [np.asarray(t, dtype=np.float32) for t in transfers]
        shape = raw[0].shape
        if raw[0].ndim not in (2, 3) or any(t.shape != shape for t in raw):
            raise ValueError(f"every shape's transfer must be (V, n2[, C]) alike, got {[t.shape for t in raw]}")
        sh.order_of(shape[1], "transfer")
        self.raw = raw
        self.count = shape[0]
        self.channels = 1 if len(shape) == 2 else shape[2]
        # Every shape in its local frames, (S, n2, C, V) float32 in one block: a blend is
        # one matrix-vector product over it (BLAS, on every core).
        self.local = np.empty((len(raw), shape[1], self.channels, self.count), dtype=np.float32)
        for j, (t, f) in enumerate(zip(raw, frames, strict=True)):
            f = np.asarray(f, dtype=np.float64)
            if f.shape != (self.count, 3, 3):
                raise ValueError(f"frames must be ({self.count}, 3, 3), got {f.shape}")
            self.local[j] = _turned(_major(t.astype(np.float64)), zyz_pairs(np.transpose(f, (0, 2, 1))))

    def pure(self, coefficients: np.ndarray) -> int:
        """The baked shape the coefficients are exactly (one 1, the rest 0), or -1."""
        used = np.flatnonzero(coefficients)
        return int(used[0]) if len(used) == 1 and coefficients[used[0]] == 1.0 else -1

    def blend(self, coefficients: npt.ArrayLike, shown_pairs: Pairs | None = None) -> relight.PackedTransfer:
        """The transfer for the shape shown: coefficients (S,) over the baked shapes, and
        the shown surface's turn ``shown_pairs`` (``frame_pairs`` of its local frames);
        one baked shape exactly gives its own transfer (``shown_pairs`` may then be None)."""
        c = self._checked(coefficients)
        pure = self.pure(c)
        if pure >= 0:
            return relight.PackedTransfer(self.raw[pure])
        if shown_pairs is None:
            raise ValueError("a blend of several shapes needs the shown surface's frames")
        blended = (c.astype(np.float32) @ self.local.reshape(len(c), -1)).reshape(self.local.shape[1:])
        turned = _turned(blended, shown_pairs)
        return relight.PackedTransfer.from_major(turned.reshape(turned.shape[0], -1), self.channels)

    def _checked(self, coefficients: npt.ArrayLike) -> np.ndarray:
        c = np.asarray(coefficients, dtype=np.float64).ravel()
        if len(c) != len(self.raw) or not np.all(np.isfinite(c)):
            raise ValueError(f"need {len(self.raw)} finite coefficients, got {c}")
        return c


@dataclasses.dataclass(frozen=True)
class Shown:
    """The shape shown, made from the baked ones: its ``transfer`` and ``bounced`` part
    (``relight.PackedTransfer``, bounced None without bounces), its unit ``normals``
    (V, 3) float32 (object frame: the lights' cosine), and the baked shape it is exactly
    (``pure``, -1 for a blend)."""

    transfer: relight.PackedTransfer
    bounced: relight.PackedTransfer | None
    normals: np.ndarray
    pure: int


class BakedShapes:
    """Everything a mesh baked at several shapes holds per shape j, object frame: its
    ``transfers[j]`` (V, n2[, C]), ``bounced[j]`` part (or None), unit ``normals[j]``
    (V, 3) and ``edges[j]`` (V, 3, ``edges_to``). ``shown(c)`` makes the shape for
    coefficients c: normals and edges blended, their frames, the transfers blended and
    turned."""

    def __init__(self, transfers: Sequence[npt.ArrayLike], normals: Sequence[npt.ArrayLike],
                 edges: Sequence[npt.ArrayLike], bounced: Sequence[npt.ArrayLike] | None = None) -> None:
        self.normals = [np.asarray(n, dtype=np.float32) for n in normals]
        edges32 = [np.asarray(e, dtype=np.float32) for e in edges]
        frames = [local_frames(e, n) for e, n in zip(edges32, self.normals, strict=True)]
        self.transfers = ShapeTransfers(transfers, frames)
        self.bounced = ShapeTransfers(bounced, frames) if bounced else None
        self._vectors = np.stack([np.stack(self.normals), np.stack(edges32)], axis=1)  # (S, 2, V, 3)

    @property
    def count(self) -> int:
        return len(self.normals)

    def shown(self, coefficients: npt.ArrayLike) -> Shown:
        c = self.transfers._checked(coefficients)
        pure = self.transfers.pure(c)
        if pure >= 0:
            bounced = None if self.bounced is None else relight.PackedTransfer(self.bounced.raw[pure])
            return Shown(relight.PackedTransfer(self.transfers.raw[pure]), bounced, self.normals[pure], pure)
        s = len(c)
        normals, edges = (c.astype(np.float32) @ self._vectors.reshape(s, -1)).reshape(self._vectors.shape[1:])
        length = np.sqrt(np.einsum("vi,vi->v", normals, normals))
        normals /= np.where(length > 0.0, length, 1.0)[:, None]  # a zero blend stays zero: no light
        pairs = frame_pairs(edges, normals)
        transfer = self.transfers.blend(c, pairs)
        bounced = self.bounced.blend(c, pairs) if self.bounced is not None else None
        return Shown(transfer, bounced, normals, -1)
