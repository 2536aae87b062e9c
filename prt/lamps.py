"""Lamps near the object: Point, Spot and Area lamps' direct light at each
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

__all__ = ["Lamp", "LampLight", "BouncedLight", "facing_light", "KINDS", "SHAPES", "irradiance", "spot_mask",
           "spread_mask", "Visible"]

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
    bounced light goes through the bake's bounce part at ``toward``, scaled by it; None
    where its bounces were measured instead, ``BouncedLight``)."""

    irradiance: np.ndarray
    toward: np.ndarray
    incident: np.ndarray | None
    name: str = ""


@dataclasses.dataclass(frozen=True)
class BouncedLight:
    """The radiance (V, C) the lamps' bounces add to each receiver, measured through the
    bake's transport (``prt.bounce.LightBounce``); the lamps' ``LampLight`` then carry no
    ``incident`` for the SH estimate of it."""

    radiance: np.ndarray
    name: str = "bounced"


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


def facing_light(lamp: Lamp, points: npt.ArrayLike, nearest: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """(P, C) the irradiance a surface at each of ``points`` (P, 3) facing the lamp gets,
    unshadowed, and (P, 3) the unit direction toward it, world space: Cycles' closed form
    for a point or spot lamp (a soft-falloff disk: I / (d^2 + r^2); a sphere: I / max(d, r)^2;
    the spot's mask toward the point), an area lamp as a small one (its radiance x area x
    the cosine and spread off its normal / d^2, nothing behind it). ``nearest``: distances
    below it count as it (a probe right at a lamp)."""
    x = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    t = lamp.position[None, :] - x
    d2 = np.maximum(np.einsum("ij,ij->i", t, t), max(nearest * nearest, 1e-300))
    toward = t / np.sqrt(np.maximum(np.einsum("ij,ij->i", t, t), 1e-300))[:, None]
    if lamp.kind == "AREA":
        normal = -lamp.axes[:, 2] / max(np.linalg.norm(lamp.axes[:, 2]), 1e-300)
        cos_lamp = np.maximum(-toward @ normal, 0.0)
        falloff = lamp.area * cos_lamp * spread_mask(lamp.spread, cos_lamp) / d2
        return falloff[:, None] * lamp.radiance()[None, :], toward
    r = lamp.radius
    falloff = 1.0 / (d2 + r * r) if lamp.soft_falloff else 1.0 / np.maximum(d2, r * r)
    if lamp.kind == "SPOT":
        falloff = falloff * spot_mask(lamp, -toward)
    return falloff[:, None] * lamp.intensity()[None, :], toward


def irradiance(lamp: Lamp, points: npt.ArrayLike, normals: npt.ArrayLike, visible: Visible | None = None,
               samples: int = 16, seed: int = 0, quick: bool = False) -> LampLight:
    """The lamp's light at ``points`` (V, 3) with unit ``normals`` (V, 3) (zero: never
    lit), world space; ``visible`` traces shadows (None, or the lamp casting none: no
    shadows); ``samples`` points over a lamp with extent. ``quick``: a first answer while
    the lamp moves, the lamp as a point at its centre (``facing_light``, one ray each:
    hard shadows), exact for a point lamp of radius 0."""
    x = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    n = np.asarray(normals, dtype=np.float64).reshape(-1, 3)
    if n.shape != x.shape:
        raise ValueError(f"points and normals must both be (V, 3), got {x.shape} and {n.shape}")
    if isinstance(samples, bool) or int(samples) != samples or samples < 1:
        raise ValueError(f"samples must be a whole number >= 1, got {samples!r}")
    shadowed = visible if lamp.cast_shadow else None
    if quick:
        return _quick(lamp, x, n, shadowed)
    if lamp.kind == "AREA":
        return _area(lamp, x, n, shadowed, int(samples), seed)
    if lamp.radius <= 0.0:
        return _point(lamp, x, n, shadowed)
    return _round(lamp, x, n, shadowed, int(samples), seed)


def _quick(lamp: Lamp, x: np.ndarray, n: np.ndarray, visible: Visible | None) -> LampLight:
    incident, toward = facing_light(lamp, x)
    return _toward_centre(lamp, x, n, visible, incident, toward)


def _point(lamp: Lamp, x: np.ndarray, n: np.ndarray, visible: Visible | None) -> LampLight:
    t = lamp.position[None, :] - x
    d2 = np.einsum("ij,ij->i", t, t)
    toward = t / np.sqrt(np.maximum(d2, 1e-300))[:, None]
    falloff = 1.0 / np.maximum(d2, 1e-300)
    if lamp.kind == "SPOT":
        falloff = falloff * spot_mask(lamp, -toward)
    return _toward_centre(lamp, x, n, visible, falloff[:, None] * lamp.intensity()[None, :], toward)


def _toward_centre(lamp: Lamp, x: np.ndarray, n: np.ndarray, visible: Visible | None, incident: np.ndarray,
                   toward: np.ndarray) -> LampLight:
    """The light of a lamp seen as a point at its centre: ``incident`` (V, C) from
    ``toward`` (V, 3) times the cosine, one shadow ray each."""
    cos = np.maximum(np.einsum("ij,ij->i", n, toward), 0.0)
    if visible is not None:
        lit = np.flatnonzero((cos > 0.0) & (incident.max(axis=1) > 0.0))
        clear = np.zeros(len(x), dtype=bool)
        if lit.size:
            clear[lit] = visible(lit, lamp.position[None, None, :].repeat(lit.size, axis=0))[:, 0]
        cos = cos * clear
    return LampLight(incident * cos[:, None], toward, incident, lamp.name)


def _strata(count: int, receivers: int, seed: int, rows: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(R, N) u, v in [0, 1): ``count`` jittered strata (a k x m grid), each receiver's
    set shifted by its own offsets (Cranley-Patterson), deterministic in (seed,
    receiver); for ``rows`` of the ``receivers`` (default all)."""
    k = int(math.ceil(math.sqrt(count)))
    m = int(math.ceil(count / k))
    cell = np.arange(count)
    rng = np.random.default_rng(np.random.SeedSequence([seed, 19, count]))
    jitter = rng.random((count, 2))
    base_u = (cell % k + jitter[:, 0]) / k
    base_v = (cell // k + jitter[:, 1]) / m
    ids = (np.arange(receivers) if rows is None else np.asarray(rows)).astype(np.uint64)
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


def _circle(centre: np.ndarray, axis: np.ndarray, radius: np.ndarray) -> np.ndarray:
    """(V, K, 3) a circle of ``radius`` (V,) about ``centre`` (V, 3) square to unit
    ``axis`` (V, 3), as the polygon of ``_ELLIPSE_EDGES`` standing for it."""
    e1, e2 = _basis_about(axis)
    angles = 2.0 * math.pi * np.arange(_ELLIPSE_EDGES) / _ELLIPSE_EDGES
    ring = np.cos(angles)[None, :, None] * e1[:, None, :] + np.sin(angles)[None, :, None] * e2[:, None, :]
    return centre[:, None, :] + radius[:, None, None] * ring


_POLYGON_AREA = 0.5 * _ELLIPSE_EDGES * math.sin(2.0 * math.pi / _ELLIPSE_EDGES) / math.pi  # of a unit circle's


def _round(lamp: Lamp, x: np.ndarray, n: np.ndarray, visible: Visible | None, count: int,
           seed: int) -> LampLight:
    """A point or spot lamp of radius r: a sphere, or (soft falloff) a disk facing each
    receiver. Either is, seen from the receiver, a disk of uniform radiance (a sphere's
    the circle where the cone of its tangents touches it), whose closed form, clipped to
    the receiver's horizon, is the unshadowed light; stratified points over it say what
    share the group hides."""
    r = lamp.radius
    L = lamp.radiance()
    t = lamp.position[None, :] - x
    d = np.linalg.norm(t, axis=1)
    toward = t / np.maximum(d, 1e-300)[:, None]
    e1, e2 = _basis_about(toward)
    if lamp.soft_falloff:
        inside = np.zeros(len(x), dtype=bool)  # a disk has no inside
        centre, radius = np.broadcast_to(lamp.position, x.shape), np.full(len(x), r)
    else:
        inside = d <= r
        far = np.maximum(d, r * (1.0 + 1e-9))
        centre = x + toward * ((far * far - r * r) / far)[:, None]
        radius = r * np.sqrt(far * far - r * r) / far
    outline = _circle(centre, toward, radius)

    def points(rows: np.ndarray, per: int) -> np.ndarray:
        du, dv = _disk(*_strata(per, len(x), seed, rows))
        offsets = du[..., None] * e1[rows, None, :] + dv[..., None] * e2[rows, None, :]
        return centre[rows, None, :] + radius[rows, None, None] * offsets

    def cone(rows: np.ndarray, targets: np.ndarray) -> np.ndarray:
        return spot_mask(lamp, -_units(targets - x[rows, None, :]))

    masks = cone if lamp.kind == "SPOT" else None
    vector = _clipped_vector(outline, x, n) / _POLYGON_AREA
    # In full view above the horizon the disk's closed form, exact (its polygon's is
    # within 1e-4): pi sin^2 of the cone's half-angle along the axis.
    closed = math.pi * radius * radius / np.maximum(np.einsum("vd,vd->v", centre - x, centre - x) + radius * radius,
                                                  1e-300)
    whole = np.all(np.einsum("vkd,vd->vk", outline - x[:, None, :], n) >= 0.0, axis=1)
    vector[whole] = closed[whole, None] * toward[whole]
    facing = np.einsum("vd,vd->v", n, vector)
    def rim(rows: np.ndarray) -> np.ndarray:
        return centre[rows, None, :] + _RIM * (outline[rows, ::_RIM_STEP] - centre[rows, None, :])

    share, mask_mean = _share(points, masks, x, n, visible, -toward, count, facing > 0.0, rim)
    total = facing * share
    if inside.any():  # inside a sphere every direction above the horizon sees it (no mask)
        within = np.flatnonzero(inside)
        total[within] = math.pi * _seen_inside(lamp, x, n, visible, within, seed)
    # What a surface facing the lamp gets, unshadowed: the disk's or the sphere's closed form.
    toward_it = math.pi * r * r / (d * d + r * r) if lamp.soft_falloff else math.pi * (r / np.maximum(d, r)) ** 2
    incident = np.where(inside, math.pi, toward_it * mask_mean)
    return LampLight(total[:, None] * L[None, :], toward, incident[:, None] * L[None, :], lamp.name)


def _seen_inside(lamp: Lamp, x: np.ndarray, n: np.ndarray, visible: Visible | None, rows: np.ndarray,
                 seed: int) -> np.ndarray:
    """(R,) the cosine-weighted share of the hemisphere above each receiver ``rows``
    inside a sphere lamp that sees the lamp: ``PENUMBRA_SAMPLES`` stratified directions
    (Malley's method over the concentric disk), each traced to where it leaves the
    sphere. A receiver with no normal sees nothing."""
    has_normal = np.linalg.norm(n[rows], axis=1) > 0.5
    if visible is None:
        return has_normal.astype(np.float64)
    a, b = _disk(*_strata(PENUMBRA_SAMPLES, len(x), seed, rows))
    up = np.sqrt(np.maximum(1.0 - a * a - b * b, 0.0))
    normal = np.where(has_normal[:, None], n[rows], [0.0, 0.0, 1.0])
    e1, e2 = _basis_about(normal)
    w = a[..., None] * e1[:, None, :] + b[..., None] * e2[:, None, :] + up[..., None] * normal[:, None, :]
    offset = x[rows] - lamp.position  # inside: |offset| <= r, so each ray leaves the sphere once
    along = np.einsum("rd,rkd->rk", offset, w)
    reach = -along + np.sqrt(np.maximum(along * along - (np.einsum("rd,rd->r", offset, offset)
                                                         - lamp.radius ** 2)[:, None], 0.0))
    clear = visible(rows, x[rows, None, :] + reach[..., None] * w)
    return clear.mean(axis=1) * has_normal


def _units(vectors: np.ndarray) -> np.ndarray:
    length = np.linalg.norm(vectors, axis=-1, keepdims=True)
    return vectors / np.maximum(length, 1e-300)


_RIM = 0.98  # how far out toward its outline a lamp's rim points lie
_RIM_STEP = _ELLIPSE_EDGES // 8  # every so many corners of a round outline: 8 rim points
PENUMBRA_SAMPLES = 256  # points over a lamp for a receiver its first samples find in a penumbra
MASK_SAMPLES = 1024  # points over a lamp for its mask (a spread, a spot's edge): no rays
_MASK_ROWS = 2048  # receivers whose mask points are made at once


def _share(points: Callable[[np.ndarray, int], np.ndarray],
           masks: Callable[[np.ndarray, np.ndarray], np.ndarray] | None, x: np.ndarray, n: np.ndarray,
           visible: Visible | None, lamp_normal: np.ndarray, count: int,
           lit: np.ndarray | None = None,
           rim: Callable[[np.ndarray], np.ndarray] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(V,) the share of a lamp's light above each receiver's horizon that reaches it,
    and (V,) the mean mask. ``points(rows, per)`` (R, per, 3) gives stratified points on
    the lamp for those receivers, each weighed by the cosines and the inverse square
    (``lamp_normal`` (V, 3) or (3,): the side it emits to); ``masks(rows, points)`` the
    lamp's mask there (``masks`` None: the lamp has none). The share is the mask's weighted mean over
    ``MASK_SAMPLES`` points (no rays: it is geometry alone) times the share of the
    masked light in view over ``count`` points; a receiver whose points are neither all
    in view nor all hidden (a penumbra) is asked again with ``PENUMBRA_SAMPLES``, so the
    rays go where the shadow's edge is. ``lit`` (V,) bool: the receivers the lamp lights
    at all (None: every one); no ray is traced from the others (their share is 0).
    ``rim(rows)`` (R, K, 3): points just inside the lamp's outline, asked of a receiver
    whose points are all hidden."""
    every = np.arange(len(x))
    masked, mask_mean = np.ones(len(x)), np.ones(len(x))
    if masks is not None:
        for lo in range(0, len(x), _MASK_ROWS):
            rows = every[lo:lo + _MASK_ROWS]
            targets = points(rows, MASK_SAMPLES)
            weight = _weights(targets, x[rows], n[rows], lamp_normal, rows)
            mask = masks(rows, targets)
            total = weight.sum(axis=1)
            masked[rows] = np.divide((weight * mask).sum(axis=1), total, out=np.zeros(len(rows)), where=total > 0)
            mask_mean[rows] = mask.mean(axis=1)
    if visible is None:
        return masked, mask_mean
    traced = every if lit is None else every[lit]
    seen = np.zeros(len(x))
    seen[traced], mixed, hidden = _in_view(points, masks, x, n, visible, lamp_normal, traced, count)
    if rim is not None and count < PENUMBRA_SAMPLES:
        # All points hidden may be an umbra's edge whose sliver of lamp fell between
        # them: a receiver that sees a point of the lamp's rim is in a penumbra too.
        dark = np.flatnonzero(hidden)
        if dark.size:
            mixed[dark] |= visible(traced[dark], rim(traced[dark])).any(axis=1)
    if count < PENUMBRA_SAMPLES and mixed.any():
        rows = traced[mixed]
        seen[rows] = _in_view(points, masks, x, n, visible, lamp_normal, rows, PENUMBRA_SAMPLES)[0]
    return masked * seen, mask_mean


def _weights(targets: np.ndarray, xr: np.ndarray, nr: np.ndarray, lamp_normal: np.ndarray,
             rows: np.ndarray) -> np.ndarray:
    """(R, N) each lamp point's share of the light: cos at the lamp x cos+ at the
    receiver / distance^2 (zero behind the lamp or below the horizon)."""
    ray = targets - xr[:, None, :]
    dist2 = np.maximum(np.einsum("vnk,vnk->vn", ray, ray), 1e-300)
    # The cosines from the unnormalised ray, over the distance once: no (R, N, 3) unit rays.
    if np.ndim(lamp_normal) == 2:
        toward_lamp = -np.einsum("vnk,vk->vn", ray, lamp_normal[rows])
    else:
        toward_lamp = -(ray @ np.asarray(lamp_normal, dtype=np.float64))
    np.maximum(toward_lamp, 0.0, out=toward_lamp)
    toward_lamp *= np.maximum(np.einsum("vnk,vk->vn", ray, nr), 0.0)
    return toward_lamp / (dist2 * dist2)


def _in_view(points: Callable[[np.ndarray, int], np.ndarray],
             masks: Callable[[np.ndarray, np.ndarray], np.ndarray] | None, x: np.ndarray, n: np.ndarray,
             visible: Visible, lamp_normal: np.ndarray, rows: np.ndarray,
             per: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(R,) the share of the masked light of ``rows`` in view over ``per`` points, (R,)
    which of them are in a penumbra (some points in view, some hidden), and (R,) which
    see none of the points that light them."""
    targets = points(rows, per)
    weight = _weights(targets, x[rows], n[rows], lamp_normal, rows)
    shown = weight if masks is None else weight * masks(rows, targets)
    lit = np.flatnonzero(shown.sum(axis=1) > 0.0)
    clear = np.zeros(shown.shape, dtype=bool)
    if lit.size:
        clear[lit] = visible(rows[lit], targets[lit])
    counted = shown > 0.0
    seen = np.count_nonzero(clear & counted, axis=1)
    mixed = (seen > 0) & (seen < np.count_nonzero(counted, axis=1))
    total = shown.sum(axis=1)
    hidden = (seen == 0) & counted.any(axis=1)
    return np.divide((shown * clear).sum(axis=1), total, out=np.zeros(len(rows)), where=total > 0.0), mixed, hidden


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


def _polygon_vector(outline: np.ndarray, x: np.ndarray, count: np.ndarray | None = None) -> np.ndarray:
    """(V, 3) Lambert's vector form factor times pi of a polygon (V, K, 3) seen from each
    point (V, 3): (1/2) sum over edges of the angle they subtend times the unit normal of
    the plane through the point and the edge, so that n . it is pi x the form factor for
    a normal n that sees all of it. ``count`` (V,): only the first so many corners of
    each polygon are its own. Signed by the winding."""
    k = outline.shape[1]
    a = outline - x[:, None, :]
    if count is None:
        b = np.roll(a, -1, axis=1)
    else:
        j = np.arange(k)[None, :]
        b = np.take_along_axis(a, np.where(j + 1 < count[:, None], j + 1, 0)[..., None], axis=1)
    # The cross product by components: np.cross moves axes about, several times slower here.
    cross = np.empty_like(a)
    cross[..., 0] = a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1]
    cross[..., 1] = a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2]
    cross[..., 2] = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    length = np.sqrt(np.einsum("vkd,vkd->vk", cross, cross))
    gamma = np.arctan2(length, np.einsum("vkd,vkd->vk", a, b))
    if count is not None:
        gamma *= np.arange(k)[None, :] < count[:, None]
    return 0.5 * np.einsum("vk,vkd->vd", gamma / np.maximum(length, 1e-300), cross)


def _clipped_vector(outline: np.ndarray, x: np.ndarray, n: np.ndarray,
                    unclipped: np.ndarray | None = None) -> np.ndarray:
    """(V, 3) the vector form factor (times pi) of each polygon ``outline`` ((K, 3) for
    all, or (V, K, 3)) clipped to the half-space above each receiver's horizon, signed
    so that n . it >= 0: the exact unshadowed irradiance over radiance. ``unclipped``
    (V, 3): the whole polygon's, when the caller has it already."""
    poly = np.broadcast_to(outline, (len(x),) + outline.shape[-2:])
    height = np.einsum("vkd,vd->vk", poly - x[:, None, :], n)
    above = height >= 0.0
    vector = np.zeros_like(x)
    whole = np.flatnonzero(above.all(axis=1))
    if whole.size:
        vector[whole] = unclipped[whole] if unclipped is not None else _polygon_vector(poly[whole], x[whole])
    cut = np.flatnonzero(above.any(axis=1) & ~above.all(axis=1))
    if cut.size:
        p, h = poly[cut], height[cut]
        p2, h2 = np.roll(p, -1, axis=1), np.roll(h, -1, axis=1)
        crosses = (h >= 0.0) != (h2 >= 0.0)
        t = np.divide(h, h - h2, out=np.zeros_like(h), where=crosses)
        meet = p + t[..., None] * (p2 - p)
        points = np.stack([p, meet], axis=2).reshape(len(cut), -1, 3)  # corner k, then edge k's crossing
        valid = np.stack([h >= 0.0, crosses], axis=2).reshape(len(cut), -1)
        order = np.argsort(~valid, axis=1, kind="stable")
        points = np.take_along_axis(points, order[..., None], axis=1)
        vector[cut] = _polygon_vector(points, x[cut], valid.sum(axis=1))
    flip = np.einsum("vd,vd->v", vector, n) < 0.0
    vector[flip] *= -1.0
    return vector


def _area(lamp: Lamp, x: np.ndarray, n: np.ndarray, visible: Visible | None, count: int,
          seed: int) -> LampLight:
    """An area lamp: its closed form clipped to each receiver's horizon (one-sided: a
    receiver behind it gets nothing), the hidden share and the spread's mask from
    stratified points over it."""
    if lamp.area <= 0.0:  # Cycles leaves a lamp of no size out
        zero = np.zeros((len(x), len(lamp.power)))
        return LampLight(zero, np.tile([0.0, 0.0, 1.0], (len(x), 1)), zero, lamp.name)
    L = lamp.radiance()
    normal = -lamp.axes[:, 2] / max(np.linalg.norm(lamp.axes[:, 2]), 1e-300)
    half_u = 0.5 * lamp.size * lamp.axes[:, 0]
    half_v = 0.5 * (lamp.size_y if lamp.shape in ("RECTANGLE", "ELLIPSE") else lamp.size) * lamp.axes[:, 1]

    def points(rows: np.ndarray, per: int) -> np.ndarray:
        u, v = _strata(per, len(x), seed, rows)
        a, b = _disk(u, v) if lamp.shape in ("DISK", "ELLIPSE") else (2.0 * u - 1.0, 2.0 * v - 1.0)
        out = a[..., None] * half_u
        out += b[..., None] * half_v
        out += lamp.position
        return out

    def spread(rows: np.ndarray, targets: np.ndarray) -> np.ndarray:
        off_normal = -np.einsum("vnk,k->vn", _units(targets - x[rows, None, :]), normal)
        return spread_mask(lamp.spread, np.maximum(off_normal, 0.0))

    front = np.einsum("vd,d->v", lamp.position[None, :] - x, normal) < 0.0  # the lit side
    outline = _area_outline(lamp)
    whole = _polygon_vector(np.broadcast_to(outline, (len(x),) + outline.shape), x)  # unclipped
    vector = _clipped_vector(outline, x, n, whole)
    if lamp.shape in ("DISK", "ELLIPSE"):  # the inscribed polygon's area stands for the ellipse's
        vector /= _POLYGON_AREA
    facing = np.where(front, np.einsum("vd,vd->v", n, vector), 0.0)
    edge = lamp.position + _RIM * (outline[::_RIM_STEP if len(outline) > 4 else 1] - lamp.position)

    def rim(rows: np.ndarray) -> np.ndarray:
        return np.broadcast_to(edge, (len(rows),) + edge.shape)

    share, mask_mean = _share(points, spread if lamp.spread < math.pi else None, x, n, visible, normal, count,
                              facing > 0.0, rim)
    total = facing * share
    length = np.linalg.norm(whole, axis=1)
    toward = np.divide(whole, length[:, None], out=np.tile(-normal, (len(x), 1)), where=length[:, None] > 0)
    toward *= np.where(np.einsum("vd,vd->v", toward, lamp.position[None, :] - x) < 0.0, -1.0, 1.0)[:, None]
    incident = np.where(front, length * mask_mean, 0.0)
    return LampLight(total[:, None] * L[None, :], toward, incident[:, None] * L[None, :], lamp.name)
