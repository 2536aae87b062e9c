"""Relighting: one dot product per vertex and channel, the only place colours are made.

``radiance(transfer, light)``: transfer (V, n2) (grey: one vector per vertex, for every
channel) or (V, n2, C) (one per colour channel); light (n2', C) or (n2',) SH radiance
coefficients in the transfer's frame, n2' >= n2 (higher bands of the light are dropped:
the basis is orthonormal, so truncation is exact projection). Returns (V, C) outgoing
radiance.

``relit_colors(transfer, light_world, object_rotation, exposure)``: what Blender shows
and the glTF export writes: the world light turned into the object's frame, times
2^exposure, through ``radiance``. The bake, the live relight, the Relight operator, the
export and the benchmarks all call it.

``PackedTransfer`` keeps a transfer laid out for that product (one contiguous float32
(V, n2) block per channel), so a mesh relit many times is laid out once.

Directional lights (suns taken out of an HDRI, Sun lamps: ``prt.lights``) add, per
vertex, albedo / pi x irradiance x max(n . l, 0) x visibility, exactly; where the bake
has bounces, their bounced light goes through the SH part of the transfer that bounces
added (``Surface.bounced``), evaluated at the light's direction: the bounce averages
many hit points' light, a smooth function of the light's direction that the SH holds
well, so a sunlit floor lights what stands on it. Clamped at zero (light is never
negative).

Lamps near the object (Point, Spot, Area: ``prt.lamps``) add albedo / pi x the
irradiance each gives each vertex (its own direction and distance, its shadows), and
their bounced light the same way at each vertex's own direction to the lamp. Lamps past
the exact ones come as SH radiance per vertex (``prt.probes.ProbeLight``), lit through
the whole transfer (``probes_radiance``).
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from . import lamps as lamps_module
from . import probes, sh

__all__ = ["PackedTransfer", "DirectionalLight", "Surface", "radiance", "relit_colors", "lights_radiance",
           "lamps_radiance", "probes_radiance", "light_in_local_frame", "directional_radiance"]


@dataclasses.dataclass(frozen=True)
class DirectionalLight:
    """Light from one direction, world space: ``direction`` (3,) unit toward it,
    ``irradiance`` (C,) what a surface facing it receives; ``visible`` (V,) of the mesh
    it lights (bool, None: nothing blocks it, as for a bake without shadows)."""

    direction: np.ndarray
    irradiance: np.ndarray
    visible: np.ndarray | None = None


@dataclasses.dataclass(frozen=True)
class Surface:
    """What directional lights need of a mesh besides its transfer, in the object's
    frame: ``albedo`` (V, C) or (V, 1), ``normals`` (V, 3) unit (zero: never lit), and
    ``bounced`` the part of the transfer that bounces added (None without bounces)."""

    albedo: np.ndarray
    normals: np.ndarray
    bounced: PackedTransfer | None = None

    @functools.cached_property
    def normals_t(self) -> np.ndarray:
        """The normals as (3, V) float32 rows, made once."""
        return np.ascontiguousarray(np.asarray(self.normals, dtype=np.float64).T.astype(np.float32))

    @functools.cached_property
    def albedo_over_pi_t(self) -> np.ndarray:
        """albedo / pi as (C, V) or (1, V) float32 rows: the direct light's factor, made once."""
        a = np.asarray(self.albedo, dtype=np.float64)
        return np.ascontiguousarray(((a.reshape(-1, 1) if a.ndim == 1 else a) / np.pi).T.astype(np.float32))


class PackedTransfer:
    """A transfer (V, n2) or (V, n2, C) as one C-contiguous (V, n2) block per channel,
    its dtype kept (float32 stays float32). A matrix-vector product per channel on such
    blocks is the fastest form BLAS has for a relight (about twice as fast as one
    product over interleaved channels); a grey transfer is one block for every channel."""

    def __init__(self, transfer: npt.ArrayLike) -> None:
        t = np.asarray(transfer)
        if not (np.issubdtype(t.dtype, np.floating) or np.issubdtype(t.dtype, np.integer)):
            raise ValueError(f"transfer must hold real numbers, got dtype {t.dtype}")
        if t.ndim not in (2, 3):
            raise ValueError(f"transfer must be (V, n2) or (V, n2, C), got shape {t.shape}")
        self.order = sh.order_of(t.shape[1], "transfer")
        if not np.issubdtype(t.dtype, np.floating):
            t = t.astype(np.float64)
        self.grey = t.ndim == 2
        self.channels = 1 if self.grey else t.shape[2]
        self.count = t.shape[0]
        self.dtype = t.dtype
        self.blocks = ([np.ascontiguousarray(t)] if self.grey else
                       [np.ascontiguousarray(t[:, :, c]) for c in range(self.channels)])

    @classmethod
    def from_major(cls, major: np.ndarray, channels: int) -> PackedTransfer:
        """A transfer held coefficient-major, (n2, C * V) with each channel's vertices in
        a run (``prt.shapes``): each channel's block is a (V, n2) view of it, no copy."""
        n2, width = major.shape
        if width % channels:
            raise ValueError(f"{width} columns do not split into {channels} channels")
        count = width // channels
        packed = cls.__new__(cls)
        packed.order = sh.order_of(n2, "transfer")
        packed.grey, packed.channels, packed.count, packed.dtype = channels == 1, channels, count, major.dtype
        packed.blocks = [major[:, c * count:(c + 1) * count].T for c in range(channels)]
        return packed

    @property
    def coefficients(self) -> int:
        return self.order * self.order


def _checked_light(light: npt.ArrayLike, packed: PackedTransfer) -> np.ndarray:
    l = np.asarray(light)
    if not (np.issubdtype(l.dtype, np.floating) or np.issubdtype(l.dtype, np.integer)):
        raise ValueError(f"light must hold real numbers, got dtype {l.dtype}")
    if l.ndim == 1:
        l = l[:, None]
    if l.ndim != 2:
        raise ValueError(f"light must be (n2,) or (n2, C), got shape {np.shape(light)}")
    if not np.all(np.isfinite(l)):
        raise ValueError("light contains NaN or Inf; project the environment again")
    sh.order_of(l.shape[0], "light")
    n2 = packed.coefficients
    if l.shape[0] < n2:
        raise ValueError(f"light has {l.shape[0]} coefficients but transfer needs {n2}; "
                         "project the light at a higher order")
    if not packed.grey and l.shape[1] != packed.channels:
        raise ValueError(f"transfer has {packed.channels} channels but light has {l.shape[1]}")
    return l[:n2].astype(np.result_type(packed.dtype, np.float32), copy=False)


def radiance(transfer: npt.ArrayLike | PackedTransfer, light: npt.ArrayLike,
             out: np.ndarray | None = None) -> np.ndarray:
    """Outgoing radiance (V, C) of every vertex; see the module docstring. ``transfer``
    is an array or a ``PackedTransfer``.

    float32 transfer gives float32 (the live relight path), float64 gives float64;
    ``out`` may be a preallocated (V, C) array (a strided view such as ``rgba[:, :3]``
    is fine) to write into."""
    packed = transfer if isinstance(transfer, PackedTransfer) else PackedTransfer(transfer)
    if out is not None and not isinstance(out, np.ndarray):
        raise ValueError(f"out must be a numpy array or None, got {type(out).__name__}")
    l = _checked_light(light, packed)
    shape = (packed.count, l.shape[1])
    if out is None:
        out = np.empty(shape, dtype=l.dtype)
    elif out.shape != shape:
        raise ValueError(f"out must have shape {shape}, got {out.shape}")
    if packed.grey:
        return np.matmul(packed.blocks[0], l, out=out)
    for c, block in enumerate(packed.blocks):
        np.matmul(block, l[:, c], out=out[:, c])
    return out


def relit_colors(transfer: npt.ArrayLike | PackedTransfer, light_world: npt.ArrayLike, object_rotation: npt.ArrayLike,
                 exposure: float = 0.0, out: np.ndarray | None = None, lights: Sequence[DirectionalLight] = (),
                 surface: Surface | None = None, light_only: bool = False,
                 light_frame: npt.ArrayLike | None = None,
                 lamps: Sequence[lamps_module.LampLight | probes.ProbeLight | lamps_module.BouncedLight] = ()
                 ) -> np.ndarray:
    """Linear RGB (V, C) float32 of a mesh whose ``transfer`` (array or
    ``PackedTransfer``, in the object's frame) is lit by world-space SH radiance
    ``light_world`` (n2 or more, C) and directional ``lights`` (world space; they need
    the mesh's ``surface``), for the object's world rotation ``object_rotation`` (3x3,
    local to world), times 2^``exposure`` (stops). ``light_frame`` (3x3, default
    identity): ``light_world`` is given in another frame, the world light being it
    turned by ``light_frame`` (an environment's image with its Mapping and the panel's
    rotation); the two turns are composed, so the light is turned once. The gain goes
    into the light, in float64, before the float32 product; the lights' radiance is
    float32 too (``lights_radiance``). ``lamps``: what Point, Spot and Area lamps give
    each vertex (``prt.lamps.LampLight``, directions in the object's frame; they need the
    surface too, ``lamps_radiance``), and the lamps through probes (``prt.probes.ProbeLight``:
    SH radiance per vertex, through the transfer) and the lamps' bounces as measured
    (``prt.lamps.BouncedLight``)."""
    packed = transfer if isinstance(transfer, PackedTransfer) else PackedTransfer(np.asarray(transfer, np.float32))
    n2 = packed.coefficients
    world = np.asarray(light_world, dtype=np.float64)
    if world.ndim not in (1, 2) or world.shape[0] < n2:
        raise ValueError(f"light_world must be (n2,) or (n2, C) with at least {n2} coefficients, "
                         f"got shape {world.shape}")
    exposure = float(exposure)
    if not np.isfinite(exposure):
        raise ValueError(f"exposure must be a finite number of stops, got {exposure!r}")
    sh.order_of(world.shape[0], "light_world")
    if (lights or lamps or light_only) and surface is None:
        raise ValueError("directional lights, lamps and light_only need the mesh's surface (albedo, normals)")
    rotation = np.asarray(object_rotation, dtype=np.float64)
    if rotation.shape != (3, 3):
        raise ValueError(f"object_rotation must be 3x3, got shape {rotation.shape}")
    turn = rotation.T if light_frame is None else rotation.T @ np.asarray(light_frame, dtype=np.float64)
    local = light_in_local_frame(world[:n2], turn.T)
    gain = 2.0 ** exposure
    colors = radiance(packed, (local * gain).astype(np.float32), out=out)
    _add_lights(colors, packed, surface, lights, lamps, rotation, gain)
    if light_only:
        assert surface is not None
        albedo = np.broadcast_to(surface.albedo, colors.shape)
        for c in range(colors.shape[1]):
            colors[:, c] = np.divide(colors[:, c], albedo[:, c], out=np.zeros(len(colors)), where=albedo[:, c] > 0.0)
    return colors


def _add_lights(colors: np.ndarray, packed: PackedTransfer, surface: Surface | None,
                lights: Sequence[DirectionalLight], lamps: Sequence, rotation: np.ndarray, gain: float) -> None:
    """Add the directional lights', the lamps' and the probed lamps' radiance to ``colors``."""
    # Channel by channel: an (V, 3) view of (V, 4) RGBA is 3 floats a row, which numpy
    # walks ten times slower than one channel's column.
    extras = []
    if lights:
        assert surface is not None
        extras.append(lights_radiance(surface, lights, rotation, gain).T)  # (C, V), contiguous rows
    exact = [lamp for lamp in lamps if isinstance(lamp, lamps_module.LampLight)]
    if exact:
        assert surface is not None
        extras.append(lamps_radiance(surface, exact, gain).T)
    for term in lamps:
        if isinstance(term, probes.ProbeLight):
            extras.append(probes_radiance(packed, term, gain).T)
        elif isinstance(term, lamps_module.BouncedLight):
            extras.append((np.asarray(term.radiance, dtype=np.float32) * np.float32(gain)).T)
    for extra in extras:
        for c in range(colors.shape[1]):
            colors[:, c] += extra[c if extra.shape[0] > 1 else 0]


def lights_radiance(surface: Surface, lights: Sequence[DirectionalLight], object_rotation: np.ndarray,
                    gain: float = 1.0) -> np.ndarray:
    """(V, C) float32 radiance the directional ``lights`` add to a mesh, times ``gain``:
    each one's exact direct light, and, where the bake has bounces, their bounced light
    through ``surface.bounced`` evaluated at their directions (clamped at zero).

    All lights in one pass: the cosines of every light (K, V) from one product with the
    normals, clamped and shadowed, then one (C, K) x (K, V) product with the
    irradiances, so a light adds a row, not a pass over the vertices. float32, as the
    SH product is (the colours are float32): half the memory traffic of float64, which
    the two passes share the cache with; each term is within 1e-7 of float64's."""
    rotation = np.asarray(object_rotation, dtype=np.float64)
    local = np.array([rotation.T @ np.asarray(light.direction, dtype=np.float64) for light in lights])  # (K, 3)
    irradiance = np.array([np.asarray(light.irradiance, dtype=np.float64) for light in lights]) * gain  # (K, C)
    if not (np.all(np.isfinite(local)) and np.all(np.isfinite(irradiance))):
        raise ValueError("light directions and irradiances must be finite")
    # Light-major (K, V) and channel-major (C, V): every row is a contiguous stream.
    cos = local.astype(np.float32) @ surface.normals_t
    np.maximum(cos, 0.0, out=cos)
    for k, light in enumerate(lights):
        if light.visible is not None:
            cos[k] *= light.visible
    total = (irradiance.T.astype(np.float32) @ cos) * surface.albedo_over_pi_t  # grey light, RGB albedo: RGB
    if surface.bounced is not None:
        # A light of irradiance E from direction d has SH coefficients E y(d).
        bounced = radiance(surface.bounced, sh.basis(local, surface.bounced.order).T @ irradiance)
        for c in range(total.shape[0]):
            total[c] += np.maximum(bounced[:, c], 0.0)
    return total.T


def lamps_radiance(surface: Surface, lamps: Sequence[lamps_module.LampLight], gain: float = 1.0) -> np.ndarray:
    """(V, C) float32 radiance the lamps add to a mesh, times ``gain``: albedo / pi x the
    irradiance each gives each vertex, and, where the bake has bounces, their bounced
    light: the bounce part of the transfer at each vertex's own direction to the lamp
    (object frame), scaled by what a surface facing the lamp would get (clamped at 0)."""
    albedo = surface.albedo_over_pi_t.astype(np.float64)  # (C or 1, V)
    channels = max(albedo.shape[0], max(np.shape(lamp.irradiance)[1] for lamp in lamps))
    total = np.zeros((channels, albedo.shape[1]))
    for lamp in lamps:
        e = np.asarray(lamp.irradiance, dtype=np.float64)
        total += (e.T if e.shape[1] == channels else np.repeat(e.T, channels, axis=0)) * albedo
        if surface.bounced is not None and lamp.incident is not None:
            toward = np.asarray(lamp.toward, dtype=np.float64)
            basis = sh.basis(toward, surface.bounced.order)  # (V, n2)
            incident = np.asarray(lamp.incident, dtype=np.float64)
            for c in range(channels):
                block = surface.bounced.blocks[0 if surface.bounced.grey else c]
                bounced = np.einsum("vm,vm->v", block, basis) * incident[:, c if incident.shape[1] > 1 else 0]
                total[c] += np.maximum(bounced, 0.0)
    return (total * gain).T.astype(np.float32)


def probes_radiance(transfer: PackedTransfer, probed: probes.ProbeLight, gain: float = 1.0) -> np.ndarray:
    """(V, C) float32 radiance of the lamps through probes: each vertex's transfer dotted
    with its own SH radiance (``probed.coefficients`` (V, n2, C'), n2 at least the
    transfer's; grey light C' = 1 serves every channel), times ``gain``."""
    light = np.asarray(probed.coefficients, dtype=np.float32)
    n2 = transfer.coefficients
    if light.ndim != 3 or light.shape[0] != transfer.count or light.shape[1] < n2:
        raise ValueError(f"probe light must be ({transfer.count}, >= {n2}, C), got shape {light.shape}")
    channels = max(transfer.channels, light.shape[2])
    out = np.empty((transfer.count, channels), dtype=np.float32)
    for c in range(channels):
        block = transfer.blocks[0 if transfer.grey else c]
        out[:, c] = np.einsum("vk,vk->v", block, light[:, :n2, c if light.shape[2] > 1 else 0])
    return out * np.float32(gain)


def light_in_local_frame(light_world: npt.ArrayLike, object_rotation: npt.ArrayLike) -> np.ndarray:
    """Turn world-space SH lighting into an object's local frame.

    ``object_rotation`` is the 3x3 rotation part of the object's world matrix (local to
    world). The object sees L_local(w) = L_world(R w), the world light turned by R^T."""
    l = np.asarray(light_world, dtype=np.float64)
    if l.ndim not in (1, 2) or not np.all(np.isfinite(l)):
        raise ValueError(f"light_world must be finite (n2,) or (n2, C) coefficients, got shape {l.shape}")
    sh.order_of(l.shape[0], "light_world")
    r = np.asarray(object_rotation, dtype=np.float64)
    if r.shape != (3, 3):
        raise ValueError(f"object_rotation must be 3x3, got shape {r.shape}")
    return sh.rotate(l, r.T)


def directional_radiance(normals: npt.ArrayLike, albedo: npt.ArrayLike, direction: npt.ArrayLike,
                         irradiance: npt.ArrayLike, visible: npt.ArrayLike | None = None) -> np.ndarray:
    """Outgoing radiance (V, C) of diffuse vertices lit by one directional light:
    albedo / pi x irradiance x max(n . l, 0) x visibility.

    ``normals`` (V, 3) unit and ``direction`` (3,) unit toward the light, in one frame;
    ``albedo`` a number, (V,) or (V, C); ``irradiance`` (C,) what a surface facing the
    light receives; ``visible`` (V,) bool or in [0, 1] (None: nothing blocks it)."""
    n = np.asarray(normals, dtype=np.float64)
    d = np.asarray(direction, dtype=np.float64)
    e = np.asarray(irradiance, dtype=np.float64)
    if n.ndim != 2 or n.shape[1] != 3 or d.shape != (3,) or e.ndim != 1:
        raise ValueError(f"normals must be (V, 3), direction (3,) and irradiance (C,), got {n.shape}, {d.shape}, "
                         f"{e.shape}")
    if not (np.all(np.isfinite(d)) and np.all(np.isfinite(e))):
        raise ValueError("direction and irradiance must be finite")
    a = np.asarray(albedo, dtype=np.float64)
    a = a.reshape(-1, 1) if a.ndim == 1 else a
    cos = np.maximum(n @ d, 0.0)
    if visible is not None:
        cos = cos * np.asarray(visible, dtype=np.float64)
    return (a / np.pi) * cos[:, None] * e[None, :]
