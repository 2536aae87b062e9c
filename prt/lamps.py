"""Lamps near the object (issue 19): Point, Spot and Area lamps' direct light at each
receiver's own position, with Cycles' meaning of every setting (pure numpy).

Units as Cycles (``intern/cycles``, Blender 4.2 to 5.0): a lamp's ``power`` is its
colour x energy (W) x 2^exposure (x its temperature's colour). With ``normalize`` (always
on before 5.0):

* Point and Spot, radius 0: intensity I = P / (4 pi) (W/sr); a spot has the point's
  intensity inside its cone, times the mask smoothstep((z - cos(size/2)) / ((1 - cos(size/2))
  blend)), z the cosine to the lamp's -Z in its own (scaled) frame, so a non-uniformly
  scaled spot has an elliptic cone.
* Radius r > 0: radiance L = P / (4 pi^2 r^2). With ``soft_falloff`` (Blender's default)
  the lamp is a disk of radius r turned to face the shading point: E = P cos / (4 pi (d^2 +
  r^2)) when all of it is above the horizon, finite at d = 0; without, a sphere: E = P
  cos / (4 pi d^2) outside it, pi L inside. Object scale does not scale the radius.
* Area: radiance L = P / (pi A), one-sided toward its -Z, A = size x size_y (scaled by
  the object's X and Y axes; x pi/4 for a disk or ellipse); ``spread`` (radians, pi: none)
  masks it by max(0, (tan h - tan a) / (tan h - h)), h = spread / 2, a the angle off its
  normal (3 / h^3 for 1 / (tan h - h) when h <= 0.05).
* ``normalize`` off (5.0): point and spot eval 1 / pi instead of 1 / (4 pi) (radius 0)
  or 1 / (4 pi^2 r^2); area L = P / pi.

A receiver with normal n at x gets irradiance E = integral of L cos+ (and the masks) over
the lamp, each ray to it traced where the lamp casts shadows. A lamp of radius 0 is one
ray, exact. A lamp with extent is ``samples`` stratified points over it (jittered strata,
turned per receiver), each weighed by what it subtends; where all of it lies above the
receiver's horizon the sum is scaled so that, unshadowed, it is the lamp's closed form
(the sphere's, the disk's or Lambert's polygon formula): the samples then only say which
share of the lamp is hidden, and a lamp in full view has no noise at all.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import numpy as np
import numpy.typing as npt

__all__ = ["Lamp", "LampLight", "KINDS", "SHAPES", "irradiance", "spot_mask", "spread_mask", "Visible"]

KINDS = ("POINT", "SPOT", "AREA")
SHAPES = ("SQUARE", "RECTANGLE", "DISK", "ELLIPSE")
_ELLIPSE_EDGES = 64  # the polygon standing for a disk's or ellipse's closed form

Visible = Callable[[np.ndarray, np.ndarray], np.ndarray]
"""``visible(rows (R,), targets (R, N, 3) world)`` -> (R, N) bool: whether the segment from
each of those receivers to each of its targets is clear."""


@dataclasses.dataclass(frozen=True)
class Lamp:
    """One lamp, world space: ``matrix`` (4, 4) its world matrix (scale included),
    ``power`` (C,) W, and its settings in Cycles' meaning (see the module docstring)."""

    kind: str
    matrix: np.ndarray
    power: np.ndarray
    radius: float = 0.0
    soft_falloff: bool = True
    spot_size: float = math.pi
    spot_blend: float = 0.0
    shape: str = "SQUARE"
    size: float = 1.0
    size_y: float = 1.0
    spread: float = math.pi
    normalize: bool = True
    cast_shadow: bool = True
    name: str = ""

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"kind must be one of {', '.join(KINDS)}, got {self.kind!r}")
        if self.shape not in SHAPES:
            raise ValueError(f"shape must be one of {', '.join(SHAPES)}, got {self.shape!r}")
        m = np.asarray(self.matrix, dtype=np.float64)
        if m.shape != (4, 4) or not np.all(np.isfinite(m)):
            raise ValueError(f"matrix must be a finite 4 x 4 world matrix, got shape {m.shape}")
        p = np.asarray(self.power, dtype=np.float64).reshape(-1)
        if not np.all(np.isfinite(p)):
            raise ValueError("power must be finite")
        for name in ("radius", "spot_size", "spot_blend", "size", "size_y", "spread"):
            value = float(getattr(self, name))
            if not math.isfinite(value) or value < 0.0:
                raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
        object.__setattr__(self, "matrix", m)
        object.__setattr__(self, "power", p)

    @property
    def position(self) -> np.ndarray:
        return self.matrix[:3, 3]

    @property
    def axes(self) -> np.ndarray:
        """(3, 3) the lamp's X, Y, Z axes as columns, scale included."""
        return self.matrix[:3, :3]

    @property
    def area(self) -> float:
        """An area lamp's emitting area (m^2, the object's scale included)."""
        u = self.size * np.linalg.norm(self.axes[:, 0])
        v = (self.size_y if self.shape in ("RECTANGLE", "ELLIPSE") else self.size) * np.linalg.norm(self.axes[:, 1])
        return float(u * v * (math.pi / 4.0 if self.shape in ("DISK", "ELLIPSE") else 1.0))

    def radiance(self) -> np.ndarray:
        """(C,) the emitted radiance of a lamp with extent (radius > 0, or an area lamp)."""
        if self.kind == "AREA":
            return self.power / math.pi / (self.area if self.normalize else 1.0)
        return self.power / math.pi / (4.0 * math.pi * self.radius ** 2 if self.normalize else 1.0)

    def intensity(self) -> np.ndarray:
        """(C,) W/sr of a point or spot lamp of radius 0."""
        return self.power / math.pi / (4.0 if self.normalize else 1.0)


@dataclasses.dataclass(frozen=True)
class LampLight:
    """What one lamp gives each receiver, world space: ``irradiance`` (V, C) on its
    surface (the cosine, masks and shadows in it); ``toward`` (V, 3) unit, where the
    lamp lies; ``incident`` (V, C) what a surface facing it unshadowed would get (its
    bounced light goes through the bake's bounce part at ``toward``, scaled by it)."""

    irradiance: np.ndarray
    toward: np.ndarray
    incident: np.ndarray
    name: str = ""


def spot_mask(lamp: Lamp, from_lamp: np.ndarray) -> np.ndarray:
    """(...,) the spot's cone mask for unit directions ``from_lamp`` (..., 3) from the lamp
    toward the shading points: the direction in the lamp's own frame (its scale
    undone, so a non-uniform scale makes an elliptic cone), its cosine to -Z, smoothstep
    over the blend. A blend of 0 is a hard edge (no 0 / 0)."""
    local = np.linalg.solve(lamp.axes, from_lamp.reshape(-1, 3).T).T
    length = np.linalg.norm(local, axis=1)
    z = np.divide(-local[:, 2], length, out=np.zeros(len(local)), where=length > 0)
    cos_half = math.cos(min(lamp.spot_size, math.pi) / 2.0)
    width = (1.0 - cos_half) * lamp.spot_blend
    if width <= 0.0:
        mask = (z > cos_half).astype(np.float64)
    else:
        x = np.clip((z - cos_half) / width, 0.0, 1.0)
        mask = x * x * (3.0 - 2.0 * x)
    return mask.reshape(from_lamp.shape[:-1])


def spread_mask(spread: float, cos_off_normal: np.ndarray) -> np.ndarray:
    """An area lamp's spread mask at the angle a (cosine given) off its normal."""
    if spread >= math.pi:
        return np.ones_like(cos_off_normal)
    half = 0.5 * spread
    c = np.clip(cos_off_normal, 1e-12, 1.0)
    tan_a = np.sqrt(1.0 - c * c) / c
    if half <= 0.0:
        return np.where(tan_a <= 1e-5, math.pi, 0.0)
    norm = 3.0 / half ** 3 if half <= 0.05 else 1.0 / (math.tan(half) - half)
    return np.maximum((math.tan(half) - tan_a) * norm, 0.0)


def irradiance(lamp: Lamp, points: npt.ArrayLike, normals: npt.ArrayLike, visible: Visible | None = None,
               samples: int = 16, seed: int = 0) -> LampLight:
    """The lamp's light at ``points`` (V, 3) with unit ``normals`` (V, 3) (zero: never
    lit), world space; ``visible`` traces shadows (None, or the lamp casting none: no
    shadows); ``samples`` points over a lamp with extent."""
    x = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    n = np.asarray(normals, dtype=np.float64).reshape(-1, 3)
    if n.shape != x.shape:
        raise ValueError(f"points and normals must both be (V, 3), got {x.shape} and {n.shape}")
    if isinstance(samples, bool) or int(samples) != samples or samples < 1:
        raise ValueError(f"samples must be a whole number >= 1, got {samples!r}")
    shadowed = visible if lamp.cast_shadow else None
    if lamp.kind == "AREA":
        return _area(lamp, x, n, shadowed, int(samples), seed)
    if lamp.radius <= 0.0:
        return _point(lamp, x, n, shadowed)
    return _round(lamp, x, n, shadowed, int(samples), seed)


def _point(lamp: Lamp, x: np.ndarray, n: np.ndarray, visible: Visible | None) -> LampLight:
    t = lamp.position[None, :] - x
    d2 = np.einsum("ij,ij->i", t, t)
    toward = t / np.sqrt(np.maximum(d2, 1e-300))[:, None]
    falloff = 1.0 / np.maximum(d2, 1e-300)
    if lamp.kind == "SPOT":
        falloff = falloff * spot_mask(lamp, -toward)
    incident = falloff[:, None] * lamp.intensity()[None, :]
    cos = np.maximum(np.einsum("ij,ij->i", n, toward), 0.0)
    if visible is not None:
        lit = np.flatnonzero((cos > 0.0) & (falloff > 0.0))
        clear = np.zeros(len(x), dtype=bool)
        if lit.size:
            clear[lit] = visible(lit, lamp.position[None, None, :].repeat(lit.size, axis=0))[:, 0]
        cos = cos * clear
    return LampLight(incident * cos[:, None], toward, incident, lamp.name)


def _strata(count: int, receivers: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """(V, N) u, v in [0, 1): ``count`` jittered strata (a k x m grid), each receiver's
    set shifted by its own offsets (Cranley-Patterson), deterministic in (seed, receiver)."""
    k = int(math.ceil(math.sqrt(count)))
    m = int(math.ceil(count / k))
    cell = np.arange(count)
    rng = np.random.default_rng(np.random.SeedSequence([seed, 19, count]))
    jitter = rng.random((count, 2))
    base_u = (cell % k + jitter[:, 0]) / k
    base_v = (cell // k + jitter[:, 1]) / m
    ids = np.arange(receivers, dtype=np.uint64)
    shift_u = ((ids * np.uint64(0x9E3779B97F4A7C15) + np.uint64(seed)) >> np.uint64(11)).astype(np.float64) / 2.0**53
    shift_v = ((ids * np.uint64(0xC2B2AE3D27D4EB4F) + np.uint64(seed)) >> np.uint64(11)).astype(np.float64) / 2.0**53
    return np.mod(base_u[None, :] + shift_u[:, None], 1.0), np.mod(base_v[None, :] + shift_v[:, None], 1.0)


def _disk(u: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Shirley's concentric map of the unit square onto the unit disk (keeps strata)."""
    a, b = 2.0 * u - 1.0, 2.0 * v - 1.0
    first = np.abs(a) > np.abs(b)
    r = np.where(first, a, b)
    safe = np.where(first, np.where(a == 0, 1.0, a), np.where(b == 0, 1.0, b))
    phi = np.where(first, (math.pi / 4.0) * (b / safe), (math.pi / 2.0) - (math.pi / 4.0) * (a / safe))
    return r * np.cos(phi), r * np.sin(phi)


def _basis_about(w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors (V, 3) completing unit ``w`` (V, 3) to a frame (Duff et al. 2017)."""
    sign = np.where(w[:, 2] >= 0.0, 1.0, -1.0)
    a = -1.0 / (sign + w[:, 2])
    b = w[:, 0] * w[:, 1] * a
    e1 = np.stack([1.0 + sign * w[:, 0] ** 2 * a, sign * b, -sign * w[:, 0]], axis=1)
    e2 = np.stack([b, sign + w[:, 1] ** 2 * a, -w[:, 1]], axis=1)
    return e1, e2


def _round(lamp: Lamp, x: np.ndarray, n: np.ndarray, visible: Visible | None, count: int,
           seed: int) -> LampLight:
    """A point or spot lamp of radius r: a sphere, or (soft falloff) a disk facing each
    receiver; stratified points over the part each receiver sees."""
    r = lamp.radius
    L = lamp.radiance()
    t = lamp.position[None, :] - x
    d = np.linalg.norm(t, axis=1)
    toward = t / np.maximum(d, 1e-300)[:, None]
    inside = d <= r
    e1, e2 = _basis_about(toward)
    u, v = _strata(count, len(x), seed)
    if lamp.soft_falloff:
        du, dv = _disk(u, v)
        targets = lamp.position[None, None, :] + r * (du[..., None] * e1[:, None, :] + dv[..., None] * e2[:, None, :])
        ray = targets - x[:, None, :]
        dist2 = np.einsum("vnk,vnk->vn", ray, ray)
        unit = ray / np.sqrt(np.maximum(dist2, 1e-300))[..., None]
        cos_lamp = np.abs(np.einsum("vnk,vk->vn", unit, toward))
        weight = (math.pi * r * r / count) * cos_lamp / np.maximum(dist2, 1e-300)  # solid angle of each
        closed = math.pi * r * r / (d * d + r * r)  # unshadowed E / (L cos) on the disk's axis
        inside = np.zeros(len(x), dtype=bool)  # a disk has no inside
    else:
        # The cone of directions the sphere subtends, sampled uniformly in solid angle.
        sin2 = np.minimum((r / np.maximum(d, 1e-300)) ** 2, 1.0)
        one_minus_cos = sin2 / (1.0 + np.sqrt(np.maximum(1.0 - sin2, 0.0)))
        cos_t = 1.0 - u * one_minus_cos[:, None]
        sin_t = np.sqrt(np.maximum(1.0 - cos_t * cos_t, 0.0))
        phi = 2.0 * math.pi * v
        unit = (cos_t[..., None] * toward[:, None, :] + (sin_t * np.cos(phi))[..., None] * e1[:, None, :]
                + (sin_t * np.sin(phi))[..., None] * e2[:, None, :])
        # Where each direction meets the sphere (its near side).
        along = np.einsum("vnk,vk->vn", unit, t)
        hit = along - np.sqrt(np.maximum(along * along - (d * d - r * r)[:, None], 0.0))
        targets = x[:, None, :] + unit * np.maximum(hit, 0.0)[..., None]
        weight = np.broadcast_to((2.0 * math.pi * one_minus_cos / count)[:, None], u.shape)
        closed = math.pi * sin2
    mask = spot_mask(lamp, -unit) if lamp.kind == "SPOT" else np.ones_like(weight)
    cos_r = np.einsum("vnk,vk->vn", unit, n)
    shown = weight * np.maximum(cos_r, 0.0) * mask
    if visible is not None:
        lit = np.flatnonzero(shown.sum(axis=1) > 0.0)
        clear = np.zeros(shown.shape, dtype=bool)
        if lit.size:
            clear[lit] = visible(lit, targets[lit])
        shown = shown * clear
    estimate = shown.sum(axis=1)
    # In full view above the horizon: scale to the closed form (exact when unshadowed).
    above = np.all(cos_r > 0.0, axis=1)
    sampled = np.sum(weight * cos_r, axis=1)
    exact = closed * np.einsum("ij,ij->i", n, toward)
    scale = np.divide(exact, sampled, out=np.ones(len(x)), where=above & (sampled > 0.0))
    total = estimate * scale
    total = np.where(inside, math.pi, total)  # inside a sphere every direction sees it (no mask)
    incident_fac = np.where(inside, math.pi, closed * (mask.mean(axis=1) if lamp.kind == "SPOT" else 1.0))
    return LampLight(total[:, None] * L[None, :], toward, incident_fac[:, None] * L[None, :], lamp.name)


def _area_outline(lamp: Lamp) -> np.ndarray:
    """(K, 3) the lamp's outline, world space: a rectangle's corners, or a polygon of
    ``_ELLIPSE_EDGES`` for a disk or ellipse."""
    c = lamp.position
    half_u = 0.5 * lamp.size * lamp.axes[:, 0]
    half_v = 0.5 * (lamp.size_y if lamp.shape in ("RECTANGLE", "ELLIPSE") else lamp.size) * lamp.axes[:, 1]
    if lamp.shape in ("SQUARE", "RECTANGLE"):
        corners = [(-1, -1), (1, -1), (1, 1), (-1, 1)]
    else:
        angles = 2.0 * math.pi * np.arange(_ELLIPSE_EDGES) / _ELLIPSE_EDGES
        corners = list(zip(np.cos(angles), np.sin(angles), strict=True))
    return np.array([c + a * half_u + b * half_v for a, b in corners])


def _polygon_vector(outline: np.ndarray, x: np.ndarray) -> np.ndarray:
    """(V, 3) Lambert's vector form factor times pi of a polygon seen from each point:
    (1/2) sum over edges of the angle they subtend times the unit normal of the plane
    through the point and the edge; n . it is pi x the form factor for any normal n
    that sees all of the polygon. Signed toward the polygon."""
    a = outline[None, :, :] - x[:, None, :]
    b = np.roll(a, -1, axis=1)
    cross = np.cross(a, b)
    length = np.linalg.norm(cross, axis=2)
    gamma = np.arctan2(length, np.einsum("vkd,vkd->vk", a, b))
    unit = cross / np.maximum(length, 1e-300)[..., None]
    vector = 0.5 * np.einsum("vk,vkd->vd", gamma, unit)
    centre = outline.mean(axis=0)[None, :] - x
    flip = np.einsum("vd,vd->v", vector, centre) < 0.0
    vector[flip] *= -1.0
    return vector


def _area(lamp: Lamp, x: np.ndarray, n: np.ndarray, visible: Visible | None, count: int,
          seed: int) -> LampLight:
    """An area lamp: stratified points over it, one-sided, spread-masked."""
    L = lamp.radiance()
    area = lamp.area
    if area <= 0.0:
        zero = np.zeros((len(x), len(L)))
        return LampLight(zero, np.tile([0.0, 0.0, 1.0], (len(x), 1)), zero, lamp.name)
    normal = -lamp.axes[:, 2] / max(np.linalg.norm(lamp.axes[:, 2]), 1e-300)
    half_u = 0.5 * lamp.size * lamp.axes[:, 0]
    half_v = 0.5 * (lamp.size_y if lamp.shape in ("RECTANGLE", "ELLIPSE") else lamp.size) * lamp.axes[:, 1]
    u, v = _strata(count, len(x), seed)
    if lamp.shape in ("DISK", "ELLIPSE"):
        a, b = _disk(u, v)
    else:
        a, b = 2.0 * u - 1.0, 2.0 * v - 1.0
    targets = lamp.position[None, None, :] + a[..., None] * half_u + b[..., None] * half_v
    ray = targets - x[:, None, :]
    dist2 = np.einsum("vnk,vnk->vn", ray, ray)
    unit = ray / np.sqrt(np.maximum(dist2, 1e-300))[..., None]
    cos_lamp = -np.einsum("vnk,k->vn", unit, normal)  # > 0: the point is on the lit side
    front = np.maximum(cos_lamp, 0.0)
    weight = (area / count) * front / np.maximum(dist2, 1e-300)
    mask = spread_mask(lamp.spread, front)
    cos_r = np.einsum("vnk,vk->vn", unit, n)
    shown = weight * np.maximum(cos_r, 0.0) * mask
    if visible is not None:
        lit = np.flatnonzero(shown.sum(axis=1) > 0.0)
        clear = np.zeros(shown.shape, dtype=bool)
        if lit.size:
            clear[lit] = visible(lit, targets[lit])
        shown = shown * clear
    estimate = shown.sum(axis=1)
    outline = _area_outline(lamp)
    vector = _polygon_vector(outline, x)
    if lamp.shape in ("DISK", "ELLIPSE"):  # the inscribed polygon's area stands for the ellipse's
        vector *= math.pi / (0.5 * _ELLIPSE_EDGES * math.sin(2.0 * math.pi / _ELLIPSE_EDGES))
    side = np.einsum("vd,d->v", lamp.position[None, :] - x, normal) < 0.0  # the point is in front
    above = np.all(cos_r > 0.0, axis=1) & side
    sampled = np.sum(weight * cos_r, axis=1)
    exact = np.einsum("vd,vd->v", n, vector)
    scale = np.divide(exact, sampled, out=np.ones(len(x)), where=above & (sampled > 0.0))
    total = np.where(side, estimate * scale, 0.0)
    length = np.linalg.norm(vector, axis=1)
    toward = np.divide(vector, length[:, None], out=np.tile(-normal, (len(x), 1)), where=length[:, None] > 0)
    incident = np.where(side, length * np.mean(mask, axis=1), 0.0)
    return LampLight(total[:, None] * L[None, :], toward, incident[:, None] * L[None, :], lamp.name)
