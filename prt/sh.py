"""Real spherical harmonics: evaluation, rotation, convolution constants, windows.

The convention (basis, index, rotation semantics) is docs/conventions.md, section 1-2;
``CONVENTION`` below states it in the strings the glTF extras carry, and the tests check
both against scipy. In short: ``order`` bands, index ``j = l*(l+1) + m``, real SH with
the Condon-Shortley phase, theta from +Z, phi from +X toward +Y; ``rotation(R, order)``
maps the coefficients of f to those of f turned by R. Everything is evaluated in
float64 with normalised recurrences (no factorials), exact far past the orders a bake
uses (tested to order 60).
"""

from __future__ import annotations

import functools
import math

import numpy as np
import numpy.typing as npt

MAX_ORDER = 128  # far above any bake; keeps tables and recursions sane

CONVENTION = {
    "basis": "real spherical harmonics, orthonormal over the sphere, Condon-Shortley phase",
    "index": "j = l*(l+1) + m for band l = 0..order-1 and m = -l..l",
    "definition": "y_l^m = sqrt(2) K_l^m cos(m phi) P_l^m(cos theta) for m > 0; "
                  "sqrt(2) K_l^|m| sin(|m| phi) P_l^|m|(cos theta) for m < 0; K_l^0 P_l^0(cos theta) for m = 0; "
                  "P_l^m carries the Condon-Shortley phase (-1)^m; theta from +Z, phi from +X toward +Y",
    "first_nine": ["0.282095", "-0.488603 y", "0.488603 z", "-0.488603 x", "1.092548 x y", "-1.092548 y z",
                   "0.315392 (3 z^2 - 1)", "-1.092548 x z", "0.546274 (x^2 - y^2)"],
    "rotation": "M(R) maps the coefficients of f to those of the turned function g(w) = f(R^T w); about Z by "
                "angle a it mixes only m = +k and -k of a band: c'(l,+k) = c(l,+k) cos(k a) - c(l,-k) sin(k a), "
                "c'(l,-k) = c(l,+k) sin(k a) + c(l,-k) cos(k a); m = 0 is unchanged",
    "statement": "docs/conventions.md in the PRT Bake repository",
}
"""The SH convention in words, as the glTF extras carry it (docs/conventions.md)."""

__all__ = [
    "MAX_ORDER",
    "CONVENTION",
    "index",
    "check_order",
    "order_of",
    "unit_vectors",
    "lengths_and_units",
    "rotate_zyz",
    "rotate_zyz_cs",
    "rotate_zyz_major",
    "rotate_all",
    "rotate",
    "basis",
    "legendre",
    "azimuthal",
    "rotation",
    "rotation_z",
    "clamped_cosine",
    "window",
    "per_coefficient",
    "band_of_coefficient",
]


# ----------------------------------------------------------------------------- indices

def index(l: int, m: int) -> int:
    """Flat index of (l, m): ``l*(l+1) + m``."""
    if isinstance(l, (bool, np.bool_)) or isinstance(m, (bool, np.bool_)):
        raise ValueError(f"l and m must be integers, not booleans, got l={l!r}, m={m!r}")
    if int(l) != l or l < 0:
        raise ValueError(f"l must be a non-negative integer, got {l!r}")
    if int(m) != m or abs(m) > l:
        raise ValueError(f"m must be an integer in -l..l (l={l}), got {m!r}")
    return int(l * (l + 1) + m)


def order_of(count: int, name: str = "coeffs") -> int:
    """The order whose order**2 is ``count``, or ValueError naming ``name``."""
    order = int(round(math.sqrt(count))) if count > 0 else 0
    if order < 1 or order * order != count:
        raise ValueError(f"{name} must have order**2 coefficients (1, 4, 9, 16, 25, ...), got {count}")
    return check_order(order, name)


def check_order(order: object, name: str = "order") -> int:
    """Return ``order`` as an int, or raise ValueError if it is not in 1..MAX_ORDER."""
    if isinstance(order, (bool, np.bool_)) or not isinstance(order, (int, np.integer)):
        raise ValueError(f"{name} must be an integer number of bands (1..{MAX_ORDER}), got {order!r}")
    if not 1 <= order <= MAX_ORDER:
        raise ValueError(f"{name} must be between 1 and {MAX_ORDER} bands, got {order}")
    return int(order)


@functools.lru_cache(maxsize=None)
def _lm_table(order: int) -> tuple[np.ndarray, np.ndarray]:
    """(l, m) of every flat index below order**2."""
    l = np.repeat(np.arange(order), 2 * np.arange(order) + 1)
    m = np.arange(order * order) - l * (l + 1)
    l.flags.writeable = False
    m.flags.writeable = False
    return l, m


def band_of_coefficient(order: int) -> np.ndarray:
    """Band l of each of the order**2 coefficients."""
    return _lm_table(check_order(order))[0]


def per_coefficient(band_values: npt.ArrayLike, order: int) -> np.ndarray:
    """Expand one value per band (length order) to one per coefficient (order**2)."""
    order = check_order(order)
    band_values = np.asarray(band_values, dtype=np.float64)
    if band_values.shape != (order,):
        raise ValueError(f"band_values must have one entry per band, shape ({order},), got {band_values.shape}")
    return band_values[_lm_table(order)[0]]


# -------------------------------------------------------------------------- evaluation

def unit_vectors(vectors: npt.ArrayLike, name: str = "dirs", allow_single: bool = True,
                 min_length: float = 1e-300) -> np.ndarray:
    """(N, 3) float64 unit vectors from ``vectors``, or ValueError naming ``name``: the
    shape, NaN/Inf and vectors shorter than ``min_length`` are refused."""
    d = np.asarray(vectors, dtype=np.float64)
    if d.ndim == 1 and allow_single:
        d = d[None, :]
    if d.ndim != 2 or d.shape[1] != 3:
        raise ValueError(f"{name} must be an (N, 3) array of vectors, got shape {np.shape(vectors)}")
    if not np.all(np.isfinite(d)):
        raise ValueError(f"{name} contains NaN or Inf; every vector must be finite")
    length, unit = lengths_and_units(d)
    zero = length < min_length
    if np.any(zero):
        raise ValueError(f"{name} has {int(np.count_nonzero(zero))} zero-length vectors; every one must be non-zero")
    return unit


def lengths_and_units(vectors: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """((N,) lengths, (N, 3) unit rows) of (N, 3) float64 vectors, right for any length
    a float64 holds (zero rows stay zero; NaN stays NaN). ``np.linalg.norm`` squares
    first, so it overflows past about 1e154 and underflows below 1e-154: such rows are
    measured scaled by their largest component instead (the others keep its bits)."""
    with np.errstate(invalid="ignore"):
        length = np.linalg.norm(vectors, axis=1)
        unit = vectors / np.where(length > 0, length, 1.0)[:, None]
        odd = (length < 1e-150) | (length > 1e150)
        if np.any(odd):
            rows = vectors[odd]
            big = np.max(np.abs(rows), axis=1)
            scaled = rows / np.where(big > 0, big, 1.0)[:, None]
            short = np.linalg.norm(scaled, axis=1)
            with np.errstate(over="ignore"):
                length[odd] = big * short
            unit[odd] = scaled / np.where(short > 0, short, 1.0)[:, None]
    return length, unit


def _legendre_rows(z: np.ndarray, s: np.ndarray, order: int) -> np.ndarray:
    """(order**2, N): row j holds K_l^|m| P_l^|m|(z) of j's (l, m). Rows, not columns,
    so every write is contiguous."""
    out = np.empty((order * order, z.size))
    p_mm = np.full(z.size, 1.0 / math.sqrt(4.0 * math.pi))  # P_m^m, updated per m
    for m in range(order):
        if m > 0:
            p_mm = -math.sqrt((2.0 * m + 1.0) / (2.0 * m)) * s * p_mm
        _put(out, m, m, p_mm)
        if m + 1 >= order:
            break
        p_prev, p_cur = p_mm, math.sqrt(2.0 * m + 3.0) * z * p_mm
        _put(out, m + 1, m, p_cur)
        for l in range(m + 2, order):
            a = math.sqrt((4.0 * l * l - 1.0) / (l * l - m * m))
            b = math.sqrt(((l - 1.0) ** 2 - m * m) / (4.0 * (l - 1.0) ** 2 - 1.0))
            p_prev, p_cur = p_cur, a * (z * p_cur - b * p_prev)
            _put(out, l, m, p_cur)
    return out


def _put(rows: np.ndarray, l: int, m: int, values: np.ndarray) -> None:
    rows[l * (l + 1) + m] = values
    if m:
        rows[l * (l + 1) - m] = values


def _apply_azimuthal(rows: np.ndarray, cos_phi: np.ndarray, sin_phi: np.ndarray, order: int) -> None:
    """Multiply each row of ``_legendre_rows`` by its azimuthal factor, in place.

    cos(m phi), sin(m phi) come from the angle-addition recurrence, which keeps unit
    modulus to rounding for every m."""
    cm, sm = np.ones_like(cos_phi), np.zeros_like(cos_phi)
    for m in range(1, order):
        cm, sm = cm * cos_phi - sm * sin_phi, sm * cos_phi + cm * sin_phi
        c2, s2 = math.sqrt(2.0) * cm, math.sqrt(2.0) * sm
        for l in range(m, order):
            rows[l * (l + 1) + m] *= c2
            rows[l * (l + 1) - m] *= s2


def legendre(z: npt.ArrayLike, s: npt.ArrayLike, order: int) -> np.ndarray:
    """Normalised associated Legendre values ``K_l^|m| P_l^|m|(z)`` (with the
    Condon-Shortley phase), one column per flat index (both signs of m share a value).

    ``z`` = cos(theta) and ``s`` = sin(theta) >= 0 are given separately so that callers
    with Cartesian directions keep full precision near the poles. Shape (N, order**2)
    (a transposed view of a row-major table)."""
    order = check_order(order)
    z = np.asarray(z, dtype=np.float64).ravel()
    s = np.asarray(s, dtype=np.float64).ravel()
    if z.shape != s.shape:
        raise ValueError(f"z and s must have the same length, got {z.size} and {s.size}")
    return _legendre_rows(z, s, order).T


def azimuthal(cos_phi: npt.ArrayLike, sin_phi: npt.ArrayLike, order: int) -> np.ndarray:
    """The azimuthal factor of every basis function: sqrt(2) cos(m phi) for m > 0,
    sqrt(2) sin(|m| phi) for m < 0, 1 for m = 0. Shape (N, order**2)."""
    order = check_order(order)
    c1 = np.asarray(cos_phi, dtype=np.float64).ravel()
    s1 = np.asarray(sin_phi, dtype=np.float64).ravel()
    rows = np.ones((order * order, c1.size))
    _apply_azimuthal(rows, c1, s1, order)
    return rows.T


def basis(dirs: npt.ArrayLike, order: int) -> np.ndarray:
    """All order**2 real SH of each direction; ``dirs`` (N, 3) need not be unit length.
    Returns float64 (N, order**2) (a transposed view of a row-major table: index it or
    multiply it as usual; ``np.ascontiguousarray`` if C order is needed)."""
    order = check_order(order)
    d = unit_vectors(dirs, "dirs")
    x, y, z = d[:, 0], d[:, 1], d[:, 2]
    s = np.hypot(x, y)
    pole = s == 0.0
    safe = np.where(pole, 1.0, s)
    cos_phi = np.where(pole, 1.0, x / safe)  # phi is arbitrary at the poles, where
    sin_phi = np.where(pole, 0.0, y / safe)  # every m != 0 function is 0 anyway
    rows = _legendre_rows(z, s, order)
    _apply_azimuthal(rows, cos_phi, sin_phi, order)
    return rows.T


# ---------------------------------------------------------------------------- rotation

def _as_rotations(R: npt.ArrayLike) -> tuple[np.ndarray, bool]:
    r = np.asarray(R, dtype=np.float64)
    single = r.ndim == 2
    if single:
        r = r[None]
    if r.ndim != 3 or r.shape[1:] != (3, 3):
        raise ValueError(f"R must be a 3x3 rotation matrix (or a stack (K, 3, 3)), got shape {np.shape(R)}")
    if not np.all(np.isfinite(r)):
        raise ValueError("R contains NaN or Inf; it must be a finite rotation matrix")
    err = np.abs(np.einsum("kji,kjl->kil", r, r) - np.eye(3)).max(axis=(1, 2))
    det = np.linalg.det(r)
    if np.any(err > 1e-4) or np.any(det < 0.0):
        bad = int(np.argmax(err + (det < 0)))
        why = "a reflection (determinant < 0)" if det[bad] < 0 else f"not orthogonal (|R^T R - I| = {err[bad]:.2g})"
        raise ValueError(f"R must be a proper rotation matrix, but it is {why}; remove scale and mirroring first")
    # Snap to the nearest rotation so float32 input (Blender matrices) stays orthogonal.
    u, _, vt = np.linalg.svd(r)
    return u @ vt, single


def _band1(r: np.ndarray) -> np.ndarray:
    """Band-1 blocks in the phase-free (y, z, x) ordering the recursion works in."""
    perm = [1, 2, 0]
    return r[:, perm][:, :, perm]


_Term = tuple[int, int | None, float]  # one term of V or W, as in _recursion_plan
_Picks = tuple[np.ndarray, np.ndarray]  # (rows, factors), each (2, 2l+1)


@functools.lru_cache(maxsize=None)
def _recursion_plan(l: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, _Picks, _Picks, np.ndarray]:
    """Coefficients u, v, w and the row picks of Ivanic & Ruedenberg's recursion
    (1996, with the 1998 errata) for band l, as arrays over (m, n) in -l..l."""
    size = 2 * l + 1
    ms = range(-l, l + 1)  # Python ints: the factors below are scalar arithmetic
    u = np.zeros((size, size))
    v = np.zeros((size, size))
    w = np.zeros((size, size))
    for a, m in enumerate(ms):
        d = 1.0 if m == 0 else 0.0
        for b, n in enumerate(ms):
            denom = (2.0 * l) * (2.0 * l - 1.0) if abs(n) == l else float((l + n) * (l - n))
            u[a, b] = math.sqrt((l + m) * (l - m) / denom)
            v[a, b] = 0.5 * math.sqrt((1 + d) * (l + abs(m) - 1) * (l + abs(m)) / denom) * (1 - 2 * d)
            w[a, b] = -0.5 * math.sqrt(max(l - abs(m) - 1, 0) * (l - abs(m)) / denom) * (1 - d)
    # V and W combine P_{+1} and P_{-1} evaluated at shifted rows; each term is
    # (which P: 0 for +1, 1 for -1, row m' in -(l-1)..l-1 or None, factor).
    v_terms: list[tuple[_Term, _Term]] = []
    w_terms: list[tuple[_Term, _Term]] = []
    for m in ms:
        if m == 0:
            v_terms.append(((0, 1, 1.0), (1, -1, 1.0)))
            w_terms.append(((0, None, 0.0), (1, None, 0.0)))
        elif m > 0:
            v_terms.append(((0, m - 1, math.sqrt(2.0) if m == 1 else 1.0), (1, -m + 1, 0.0 if m == 1 else -1.0)))
            w_terms.append(((0, m + 1, 1.0), (1, -m - 1, 1.0)))
        else:
            v_terms.append(((0, m + 1, 0.0 if m == -1 else 1.0), (1, -m - 1, math.sqrt(2.0) if m == -1 else 1.0)))
            w_terms.append(((0, m - 1, 1.0), (1, -m + 1, -1.0)))

    def picks(terms: list[tuple[_Term, _Term]]) -> _Picks:
        rows = np.empty((2, size), dtype=np.intp)
        fac = np.zeros((2, size))
        for a, pair in enumerate(terms):
            for k, (_, row, f) in enumerate(pair):
                if row is not None and abs(row) <= l - 1 and f != 0.0:
                    rows[k, a], fac[k, a] = row + (l - 1), f
                else:
                    rows[k, a], fac[k, a] = 2 * l - 1, 0.0  # index of a zero row
        return rows, fac

    plan = (u, v, w, picks(v_terms), picks(w_terms), np.clip(np.arange(size) - 1, 0, 2 * l - 2))
    for arr in (u, v, w):
        arr.flags.writeable = False
    return plan


def _p_matrices(r1: np.ndarray, prev: np.ndarray, l: int) -> np.ndarray:
    """P_i(a, b) of the recursion for i = -1, 0, 1 and all a in -(l-1)..l-1, b in -l..l,
    as prev @ E_i; returns (3, K, 2l-1, 2l+1) ordered i = -1, 0, 1."""
    k = prev.shape[0]
    size_prev = 2 * l - 1
    out = np.zeros((3, k, size_prev, 2 * l + 1))
    for i in range(3):  # i = 0, 1, 2 means -1, 0, 1
        row = r1[:, i]  # (K, 3): entries for -1, 0, 1 of band-1 row i
        out[i, :, :, 1:-1] = row[:, 1, None, None] * prev
        out[i, :, :, -1] = row[:, 2, None] * prev[:, :, -1] - row[:, 0, None] * prev[:, :, 0]
        out[i, :, :, 0] = row[:, 2, None] * prev[:, :, 0] + row[:, 0, None] * prev[:, :, -1]
    return out


def _next_band(r1: np.ndarray, prev: np.ndarray, l: int) -> np.ndarray:
    u, v, w, (v_rows, v_fac), (w_rows, w_fac), u_rows = _recursion_plan(l)
    p = _p_matrices(r1, prev, l)
    zero = np.zeros((p.shape[1], 1, p.shape[3]))
    p_plus = np.concatenate([p[2], zero], axis=1)   # P_{+1}, zero row appended
    p_minus = np.concatenate([p[0], zero], axis=1)  # P_{-1}
    big_u = p[1][:, u_rows, :]  # rows with |m| = l get u = 0, any row will do
    big_v = v_fac[0][:, None] * p_plus[:, v_rows[0], :] + v_fac[1][:, None] * p_minus[:, v_rows[1], :]
    big_w = w_fac[0][:, None] * p_plus[:, w_rows[0], :] + w_fac[1][:, None] * p_minus[:, w_rows[1], :]
    return u * big_u + v * big_v + w * big_w


@functools.lru_cache(maxsize=None)
def _phase_signs(l: int) -> np.ndarray:
    """(-1)^m for m != 0: our Condon-Shortley basis against the phase-free one."""
    m = np.arange(-l, l + 1)
    return np.where(m % 2 == 0, 1.0, -1.0)


def rotation(R: npt.ArrayLike, order: int) -> np.ndarray:
    """SH rotation matrix for a 3x3 rotation R (or a stack (K, 3, 3)), any order.

    The result M satisfies ``basis(R @ d) @ (M @ c) == basis(d) @ c``: it maps the
    coefficients of f to those of f turned by R. Block diagonal, orthogonal; built by
    the Ivanic-Ruedenberg recursion, which has no gimbal lock. Shape (n2, n2) or
    (K, n2, n2) with n2 = order**2. Orthogonal to 1e-14 at order 20 and 1e-11 at order 60;
    the recursion's rounding grows past that (about 1e-8 at order 100)."""
    order = check_order(order)
    r, single = _as_rotations(R)
    k = r.shape[0]
    n2 = order * order
    out = np.zeros((k, n2, n2))
    out[:, 0, 0] = 1.0
    if order > 1:
        r1 = _band1(r)
        band = r1
        for l in range(1, order):
            if l > 1:
                band = _next_band(r1, band, l)
            sign = _phase_signs(l)
            lo = l * l
            out[:, lo:lo + 2 * l + 1, lo:lo + 2 * l + 1] = band * sign[:, None] * sign[None, :]
    return out[0] if single else out


def rotate(coeffs: npt.ArrayLike, R: npt.ArrayLike) -> np.ndarray:
    """``rotation(R, order) @ coeffs`` for one coefficient block (n2,) or (n2, C), without
    building the matrix: the live relight turns one light per object and change, and at
    order 5 the matrix costs ten times the turn.

    R = Rz(a) Ry(b) Rz(c) makes M(R) = Z(a) X Z(b) X^T Z(c) with X = M(Rx(-90 deg)) (one
    constant matrix per order) and Z turns that mix only each band's (m, -m) pairs. The
    angles come from atan2, which is exact only while sin(b) is not small, so a rotation
    with |R[2, 2]| > 1/2 is turned as (R A^T) A with A = Rx(-90 deg), whose b lies in
    [30, 150] degrees. float64; agrees with ``rotation`` to rounding (about 1e-15)."""
    c = np.asarray(coeffs, dtype=np.float64)
    if c.ndim not in (1, 2) or not np.all(np.isfinite(c)):
        raise ValueError(f"coeffs must be finite (n2,) or (n2, C), got shape {c.shape}")
    order = order_of(c.shape[0], "coeffs")
    r = _one_rotation(R)
    block = c.reshape(c.shape[0], -1)
    if order > 1:
        x = _x90_matrix(order)
        if abs(r[2, 2]) > 0.5:
            block = x @ block
            r = r @ _RX_MINUS_90.T
        alpha, beta, gamma = _zyz_angles(r)
        block = _turned_z(x @ _turned_z(x.T @ _turned_z(block, gamma), beta), alpha)
    return block.reshape(c.shape)


def _one_rotation(R: npt.ArrayLike) -> np.ndarray:
    """R as a float64 3x3 proper rotation (checked as ``rotation`` checks it, without
    its SVD snap: the angles ``rotate`` takes from R always make an exact SH rotation)."""
    r = np.asarray(R, dtype=np.float64)
    if r.shape != (3, 3):
        raise ValueError(f"R must be one 3x3 rotation matrix, got shape {np.shape(R)}")
    if not np.all(np.isfinite(r)):
        raise ValueError("R contains NaN or Inf; it must be a finite rotation matrix")
    err = float(np.abs(r.T @ r - np.eye(3)).max())
    det = (r[0, 0] * (r[1, 1] * r[2, 2] - r[1, 2] * r[2, 1]) - r[0, 1] * (r[1, 0] * r[2, 2] - r[1, 2] * r[2, 0])
           + r[0, 2] * (r[1, 0] * r[2, 1] - r[1, 1] * r[2, 0]))
    if err > 1e-4 or det < 0.0:
        why = "a reflection (determinant < 0)" if det < 0 else f"not orthogonal (|R^T R - I| = {err:.2g})"
        raise ValueError(f"R must be a proper rotation matrix, but it is {why}; remove scale and mirroring first")
    return r


_RX_MINUS_90 = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])


@functools.lru_cache(maxsize=None)
def _x90_matrix(order: int) -> np.ndarray:
    m = rotation(_RX_MINUS_90, order)
    m.setflags(write=False)
    return m


def _zyz_angles(r: np.ndarray) -> tuple[float, float, float]:
    """(a, b, c) with r = Rz(a) Ry(b) Rz(c); well conditioned for sin(b) >= 1/2."""
    beta = math.atan2(math.hypot(r[0, 2], r[1, 2]), r[2, 2])
    return math.atan2(r[1, 2], r[0, 2]), beta, math.atan2(r[2, 1], -r[2, 0])


@functools.lru_cache(maxsize=None)
def _z_pairs(order: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per coefficient j = l(l+1) + m: |m|, the index of its partner l(l+1) - m, and the
    sign its partner's sine term takes (- for m > 0, + for m < 0, 0 for m = 0)."""
    l, m = _lm_table(order)
    base = l * (l + 1)
    return np.abs(m).astype(np.float64), base - m, -np.sign(m).astype(np.float64)


def _turned_z(block: np.ndarray, angle: float) -> np.ndarray:
    """``rotation_z(angle) @ block`` for (n2, C) ``block``, elementwise."""
    m, partner, sign = _z_pairs(order_of(block.shape[0], "coeffs"))
    angles = m * angle
    return np.cos(angles)[:, None] * block + (sign * np.sin(angles))[:, None] * block[partner]


def rotation_z(angle: float, order: int) -> np.ndarray:
    """SH rotation about +Z by ``angle`` radians (counter-clockwise seen from +Z), the
    fast path of ``rotation(Rz(angle), order)``: the (m, -m) pairs turn by m*angle."""
    order = check_order(order)
    if isinstance(angle, (bool, np.bool_)) or not isinstance(angle, (int, float, np.integer, np.floating)):
        raise ValueError(f"angle must be a finite number of radians, got {angle!r}")
    angle = float(angle)
    if not math.isfinite(angle):
        raise ValueError(f"angle must be a finite number of radians, got {angle!r}")
    n2 = order * order
    out = np.zeros((n2, n2))
    for l in range(order):
        c = l * (l + 1)
        out[c, c] = 1.0
        for m in range(1, l + 1):
            cos_m, sin_m = math.cos(m * angle), math.sin(m * angle)
            out[c + m, c + m] = cos_m
            out[c + m, c - m] = -sin_m
            out[c - m, c + m] = sin_m
            out[c - m, c - m] = cos_m
    return out


# ----------------------------------------------------------------- convolution, windows

def clamped_cosine(order: int) -> np.ndarray:
    """Band constants A_l of the clamped cosine max(cos theta, 0) (Ramamoorthi and
    Hanrahan 2001): irradiance E_lm = A_l L_lm. Closed form for every l: pi, 2 pi / 3,
    0 for odd l > 1, and for even l

        A_l = 2 pi (-1)^(l/2 - 1) / ((l + 2)(l - 1)) * binom(l, l/2) / 2^l,

    with binom(l, l/2) / 2^l built as a product, so no factorial overflows."""
    order = check_order(order)
    a = np.zeros(order)
    a[0] = math.pi
    if order > 1:
        a[1] = 2.0 * math.pi / 3.0
    central = 1.0  # binom(l, l/2) / 2^l, advanced two bands at a time
    for l in range(2, order, 2):
        central *= (l - 1.0) / l
        a[l] = 2.0 * math.pi * (-1.0) ** (l // 2 - 1) / ((l + 2.0) * (l - 1.0)) * central
    return a


WINDOW_KINDS = ("none", "hanning", "lanczos", "sloan")


def window(order: int, kind: str = "none", width: float | None = None, lam: float | None = None) -> np.ndarray:
    """Per-band factors (length ``order``) that damp ringing; multiply band l by w_l.

    * ``none``: all ones.
    * ``hanning``: (1 + cos(pi l / width)) / 2 for l < width, else 0 (width defaults to
      ``order``; Sloan 2008).
    * ``lanczos``: sinc(l / width) = sin(pi l / width) / (pi l / width) (width defaults to
      ``order``).
    * ``sloan``: 1 / (1 + lam l^2 (l + 1)^2), the minimiser of the squared Laplacian plus
      the fit error (Sloan 2008, pbrt's SHReduceRinging); ``lam`` defaults to 0.005.
    """
    order = check_order(order)
    if kind not in WINDOW_KINDS:
        raise ValueError(f"kind must be one of {', '.join(WINDOW_KINDS)}, got {kind!r}")
    l = np.arange(order, dtype=np.float64)
    if kind == "none":
        return np.ones(order)
    if kind == "sloan":
        lam = 0.005 if lam is None else float(lam)
        if not (math.isfinite(lam) and lam >= 0.0):
            raise ValueError(f"lam must be a finite number >= 0, got {lam!r}")
        return 1.0 / (1.0 + lam * l * l * (l + 1.0) ** 2)
    width = float(order) if width is None else float(width)
    if not (math.isfinite(width) and width > 0.0):
        raise ValueError(f"width must be a finite number > 0, got {width!r}")
    x = l / width
    if kind == "hanning":
        return np.where(x < 1.0, 0.5 * (1.0 + np.cos(np.pi * x)), 0.0)
    return np.sinc(x)  # numpy's sinc is sin(pi x) / (pi x)


# ----------------------------------------------------------- per-vertex ZYZ rotations
#
# A bake turns every vertex's local transfer into world space by that vertex's own frame.
# Building one matrix per vertex is too slow; instead the frame is Rz(a) Ry(b) Rz(c) and
# Ry(b) = A Rz(b) A^T with A = Rx(-90 deg), so the SH rotation is
# Z(a) M_A Z(b) M_A^T Z(c): Z turns are elementwise per (m, -m) pair and M_A is one
# constant matrix per order. Everything is elementwise or a fixed sequence of axpys over
# the vertex axis, so each vertex's result is bit-identical whatever else is in the batch.

_CosSin = tuple[np.ndarray, np.ndarray]  # (cos, sin) of one angle per vertex, (V,) each
_Terms = tuple[tuple[tuple[int, float], ...], ...]  # per output row i: its (j, M[i, j]) terms


def _turn_z(rows: np.ndarray, cos1: np.ndarray, sin1: np.ndarray, order: int) -> np.ndarray:
    """In place on coefficient-major ``rows`` (n2, V[, C]): turn each vertex's
    coefficients about +Z by its own angle, given as its cosine and sine. cos(m a),
    sin(m a) come from the angle-addition recurrence: elementwise products and sums,
    bit-identical wherever the arrays sit in memory (numpy's SIMD and scalar
    transcendental routines can round differently)."""
    scratch = np.empty_like(rows[0])
    c, s = np.ones_like(cos1), np.zeros_like(sin1)
    for m in range(1, order):
        c, s = c * cos1 - s * sin1, s * cos1 + c * sin1
        cm, sm = (c[:, None], s[:, None]) if rows.ndim == 3 else (c, s)
        for l in range(m, order):
            pos, neg = rows[l * (l + 1) + m], rows[l * (l + 1) - m]
            np.copyto(scratch, pos)
            pos *= cm
            pos -= sm * neg
            neg *= cm
            neg += sm * scratch
    return rows


@functools.lru_cache(maxsize=None)
def _x90_terms(order: int, transpose: bool) -> _Terms:
    """Nonzero entries of M(Rx(-90 deg)) (or its transpose), grouped by output row."""
    m = _x90_matrix(order)
    return _nonzero_rows(m.T if transpose else m)


def _apply_x90(coeffs: np.ndarray, order: int, transpose: bool) -> np.ndarray:
    return _apply_terms(coeffs, _x90_terms(order, transpose))


def _apply_terms(coeffs: np.ndarray, rows: _Terms) -> np.ndarray:
    """Coefficient-major (n2, V[, C]) in and out: out[i] = sum_j M[i, j] coeffs[j] over
    the nonzero terms, in a fixed order (contiguous rows, so every axpy streams)."""
    out = np.zeros_like(coeffs)
    for i, terms in enumerate(rows):
        acc = out[i]
        for j, w in terms:
            acc += w * coeffs[j]
    return out


def _nonzero_rows(m: np.ndarray) -> _Terms:
    return tuple(tuple((int(j), float(m[i, j])) for j in np.nonzero(np.abs(m[i]) > 1e-15)[0])
                 for i in range(m.shape[0]))


def rotate_all(coeffs: npt.ArrayLike, R: npt.ArrayLike) -> np.ndarray:
    """Turn every row of ``coeffs`` (V, n2) or (V, n2, C) by the same rotation R:
    ``rotation(R, order) @ coeffs[v]``, as a fixed sequence of axpys over the rows, so a
    row's bits never depend on the other rows (a BLAS product's could)."""
    c = np.asarray(coeffs, dtype=np.float64)
    if c.ndim not in (2, 3):
        raise ValueError(f"coeffs must be (V, n2) or (V, n2, C), got shape {c.shape}")
    order = order_of(c.shape[1], "coeffs")
    major = np.ascontiguousarray(np.moveaxis(c, 1, 0))
    return np.moveaxis(_apply_terms(major, _nonzero_rows(rotation(R, order))), 0, 1)


def rotate_zyz(coeffs: npt.ArrayLike, alpha: npt.ArrayLike, beta: npt.ArrayLike, gamma: npt.ArrayLike) -> np.ndarray:
    """Turn each row of ``coeffs`` (V, n2) or (V, n2, C) by its own rotation
    Rz(alpha) @ Ry(beta) @ Rz(gamma) (angles (V,) radians): row v becomes
    ``rotation(Rz(alpha_v) Ry(beta_v) Rz(gamma_v)) @ coeffs[v]``. float64 result."""
    c = np.asarray(coeffs, dtype=np.float64)
    if c.ndim not in (2, 3):
        raise ValueError(f"coeffs must be (V, n2) or (V, n2, C), got shape {c.shape}")
    order_of(c.shape[1], "coeffs")
    pairs: list[_CosSin] = []
    for name, a in (("alpha", alpha), ("beta", beta), ("gamma", gamma)):
        a = np.broadcast_to(np.asarray(a, dtype=np.float64), (c.shape[0],))
        if not np.all(np.isfinite(a)):
            raise ValueError(f"{name} must be finite angles in radians")
        pairs.append((np.cos(a), np.sin(a)))
    return rotate_zyz_cs(c, *pairs)


def rotate_zyz_cs(coeffs: npt.ArrayLike, alpha: _CosSin, beta: _CosSin, gamma: _CosSin) -> np.ndarray:
    """``rotate_zyz`` with each angle given as a (cos, sin) pair of (V,) arrays."""
    c = np.asarray(coeffs, dtype=np.float64)
    major = np.ascontiguousarray(np.moveaxis(c, 1, 0))  # (n2, V[, C]): rows stream
    return np.ascontiguousarray(np.moveaxis(rotate_zyz_major(major, alpha, beta, gamma), 0, 1))


def rotate_zyz_major(major: np.ndarray, alpha: _CosSin, beta: _CosSin, gamma: _CosSin,
                     by_band: bool = False) -> np.ndarray:
    """``rotate_zyz_cs`` on coefficient-major rows ``major`` (n2, V[, C]), C-contiguous,
    in their own dtype (float32 rows with float32 pairs stay float32: the live relight's
    per-vertex turn, at half the time of float64); ``major`` is overwritten, the result
    is a new array of its shape. ``by_band``: the two fixed 90-degree turns as one
    matrix product per band (several times faster; a row's bits may then depend on how
    many rows there are, as a BLAS product's do)."""
    order = order_of(major.shape[0], "coeffs")
    x90 = _apply_x90_by_band if by_band else _apply_x90
    _turn_z(major, *gamma, order)
    major = x90(major, order, transpose=True)
    _turn_z(major, *beta, order)
    major = x90(major, order, transpose=False)
    _turn_z(major, *alpha, order)
    return major


def _apply_x90_by_band(coeffs: np.ndarray, order: int, transpose: bool) -> np.ndarray:
    """``_apply_x90`` as one product per band: M(Rx(-90 deg)) is block diagonal."""
    m = _x90_matrix(order).astype(coeffs.dtype)
    flat = coeffs.reshape(coeffs.shape[0], -1)
    out = np.empty_like(flat)
    for l in range(order):
        rows = slice(l * l, (l + 1) * (l + 1))
        block = m[rows, rows]
        np.matmul(block.T if transpose else block, flat[rows], out=out[rows])
    return out.reshape(coeffs.shape)
