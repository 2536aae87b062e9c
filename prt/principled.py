"""The diffuse weight of Blender's Principled BSDF: what Cycles multiplies its Base Color
by before it is diffuse, as Cycles' DIFFUSE COLOR pass has it, seen along the normal.

Cycles builds the Principled BSDF as layers over a diffuse base
(``intern/cycles/kernel/svm/closure.h``, ``svm_node_closure_bsdf``, case
``CLOSURE_BSDF_PRINCIPLED_ID``; the shipped kernel source is in every Blender, under
``scripts/addons_core/cycles/source/kernel``). Each layer takes its share of the light
from those under it, and the DIFFUSE COLOR pass (``film/data_passes.h``,
``film_write_data_passes``, summing ``integrator/surface_shader.h``,
``surface_shader_diffuse``) is the diffuse closure's weight that is left, times the Base
Color:

* **Metallic** m and **Transmission** t: the base keeps ``(1 - m) (1 - t)`` (each
  clamped to [0, 1]; "Attenuate other components").
* **The specular layer** (``Specular IOR Level`` l, ``IOR`` n, ``Specular Tint`` c,
  ``Roughness`` r): ``F0 = ((n - 1) / (n + 1))^2``, times ``2 l`` when l is not 0.5,
  which also sets the layer's own IOR (``ior_from_F0``); its reflectance is Cycles'
  estimate ``mix(F0 c, 1, s)`` (``closure/bsdf_microfacet.h``,
  ``bsdf_microfacet_estimate_albedo``), ``s`` the mean over the GGX visible normals of
  how far the real Fresnel term lies from F0 towards 1 (a table Cycles precomputed,
  ``ggx_gen_schlick_ior_s``, over roughness, view angle and IOR). With Multiscatter GGX
  (the default distribution) the layer's weight is darkened by the energy it adds back
  (``microfacet_ggx_preserve_energy``: the GGX albedo ``E`` along the view and its
  cosine-weighted mean ``E_avg``, with the layer's mean Fresnel ``Fss``). The base keeps
  what the layer does not reflect (``closure_layering_weight``).
* **The coat** (``Coat Weight`` w, ``Coat IOR``, ``Coat Roughness``, ``Coat Tint``): a
  dielectric GGX layer over everything below, with the same table; its tint filters the
  light through it (``bsdf_coat_setup`` from Blender 5.3; inline with a Beer-law tint
  before it).
* **Subsurface** (``Subsurface Weight``): its BSSRDF counts as diffuse in the pass, with
  the Base Color clamped to 1 where the diffuse part takes it unclamped
  (``bssrdf_alloc``); radius, scale and anisotropy do not change the pass. **Diffuse
  Roughness** (Oren-Nayar) does not either: the closure's weight is the colour.
* **Sheen** is a diffuse-type closure of its own whose albedo comes from a fitted table
  of a volumetric model (``closure/bsdf_sheen.h``); it is not computed here: a material
  with sheen goes through Cycles' own bake (``operators/data/principled_inputs.py``).

Cycles evaluates all of it for the view direction; the bake's reference is Cycles' bake
looking along the normal (``view_from = 'ABOVE_SURFACE'``, its default), so every
estimate here is at normal incidence (cosine 1).

This module computes its own tables, once, by Gauss-Legendre quadrature of the GGX
visible-normal distribution (the substitution ``u = t / (alpha^2 + t)``, ``t = tan^2``
of the half vector's angle, which makes the distribution at normal incidence uniform in
``u``), at the nodes of Cycles' own grids (``roughness = i / (N - 1)``, IOR index
``z = sqrt((n - 1) / (n + 1))``, N = 16 before Blender 5.3 and 32 from it), and reads
them as Cycles does (linear interpolation, clamped). ``Fss``, where Cycles uses a fit,
is the exact cosine-weighted mean of the Fresnel term here (for IOR 1 to 3 the two
differ by under 0.007, which moves the diffuse weight by under 4e-4: only Multiscatter
GGX's darkening reads it).

``CYCLES_5_3`` and ``CYCLES_4_5`` name the two generations of the model (Blender 4.5 to
5.2, and 5.3 on), which differ in how a tinted layer takes its share (the largest
channel's reflectance per channel, or the largest ratio overall), in the coat and in
the tables' grid.
"""

from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np
import numpy.typing as npt

__all__ = ["Principled", "CYCLES_4_5", "CYCLES_5_3", "diffuse_weight", "diffuse_albedo", "fresnel_dielectric",
           "mean_fresnel", "fresnel_interpolation", "ggx_albedo", "ggx_mean_albedo", "specular_reflectance"]

CYCLES_4_5 = "4.5"  # Blender 4.5 to 5.2
CYCLES_5_3 = "5.3"  # Blender 5.3 on
_GRID = {CYCLES_4_5: 16, CYCLES_5_3: 32}  # nodes per axis of Cycles' Fresnel interpolation table
_E_GRID = 32  # nodes of Cycles' GGX albedo tables (both generations)
_CUTOFF = 1e-5  # Cycles' CLOSURE_WEIGHT_CUTOFF: a layer weaker than this is not made
_SPECULAR = 2e-10  # Cycles treats alpha_x * alpha_y at or below this as a perfect mirror
_NODES = 96  # Gauss-Legendre nodes over the visible normals


@dataclasses.dataclass(frozen=True)
class Principled:
    """The plain values of the Principled BSDF inputs that set its diffuse weight (the
    node's defaults). Colours are linear RGB; ``multiscatter``: the node's distribution is
    Multiscatter GGX (else GGX)."""

    metallic: float = 0.0
    roughness: float = 0.5
    ior: float = 1.5
    transmission: float = 0.0
    specular_ior_level: float = 0.5
    specular_tint: tuple = (1.0, 1.0, 1.0)
    coat_weight: float = 0.0
    coat_roughness: float = 0.03
    coat_ior: float = 1.5
    coat_tint: tuple = (1.0, 1.0, 1.0)
    subsurface_weight: float = 0.0
    multiscatter: bool = True


# ------------------------------------------------------------------ Fresnel

def fresnel_dielectric(cosine: npt.ArrayLike, eta: npt.ArrayLike) -> np.ndarray:
    """Unpolarised Fresnel reflectance of a dielectric of relative IOR ``eta`` at
    incidence cosine ``cosine`` (1 past total internal reflection)."""
    c = np.abs(np.asarray(cosine, dtype=np.float64))
    eta = np.asarray(eta, dtype=np.float64)
    g2 = eta * eta - 1.0 + c * c
    g = np.sqrt(np.maximum(g2, 0.0))
    a = (g - c) / (g + c)
    b = (c * (g + c) - 1.0) / (c * (g - c) + 1.0)
    return np.where(g2 > 0.0, 0.5 * a * a * (1.0 + b * b), 1.0)


def _f0(eta: npt.ArrayLike) -> np.ndarray:
    eta = np.asarray(eta, dtype=np.float64)
    return ((eta - 1.0) / (eta + 1.0)) ** 2


def _ior_from_f0(f0: npt.ArrayLike) -> np.ndarray:
    root = np.sqrt(np.clip(f0, 0.0, 0.99))
    return (1.0 + root) / (1.0 - root)


def mean_fresnel(eta: npt.ArrayLike) -> np.ndarray:
    """``2 int_0^1 F(mu, eta) mu dmu``: the Fresnel term's mean over cosine-weighted
    incidence (Cycles' ``Fss``), by Gauss-Legendre above the critical cosine ``c`` (0 for
    ``eta >= 1``) in ``t``, ``mu = c + (1 - c) t^2``, where F is smooth in t."""
    eta = np.asarray(eta, dtype=np.float64)
    x, w = np.polynomial.legendre.leggauss(128)
    critical = np.sqrt(np.clip(1.0 - eta * eta, 0.0, 1.0))[..., None]
    t = (x + 1.0) / 2.0
    mu = critical + (1.0 - critical) * t * t
    jacobian = (1.0 - critical) * 2.0 * t * w / 2.0
    above = np.sum(jacobian * 2.0 * mu * fresnel_dielectric(mu, eta[..., None]), axis=-1)
    return above + critical[..., 0] ** 2  # total reflection below the critical cosine


# ------------------------------------------------------- visible normals, tables

def _grid(size: int) -> np.ndarray:
    return np.clip(np.arange(size) / (size - 1), 1e-4, 1.0)


def _half_cosines(alpha2: np.ndarray, nodes: int = _NODES) -> tuple[np.ndarray, np.ndarray]:
    """Cosines of the half vectors (..., nodes) whose reflections of the normal stay
    above the surface, and their weights, for GGX of squared width ``alpha2`` (...,)
    seen along the normal: the weights sum to the share of such visible normals."""
    x, w = np.polynomial.legendre.leggauss(nodes)
    top = (1.0 / (1.0 + alpha2))[..., None]  # u at 45 degrees: reflections below it stay up
    u = top * (x + 1.0) / 2.0
    tan2 = alpha2[..., None] * u / (1.0 - u)
    return 1.0 / np.sqrt(1.0 + tan2), top * w / 2.0


@functools.lru_cache(maxsize=4)
def _interpolation_table(size: int) -> np.ndarray:
    """(size, size) Cycles' ``s`` at normal incidence at its grid's nodes: [IOR index,
    roughness]."""
    rough = _grid(size)
    z = np.clip(np.arange(size) / (size - 1), 1e-4, 0.99)
    eta = _ior_from_f0(z ** 4)[:, None, None]  # Cycles' IOR parametrisation: F0 = z^4
    alpha2 = rough ** 4
    cos_h, weight = _half_cosines(alpha2)
    f0 = _f0(eta)
    share = np.clip((fresnel_dielectric(cos_h[None], eta) - f0) / (1.0 - f0), 0.0, 1.0)
    table = np.sum(weight[None] * share, axis=-1)
    table[:, alpha2 <= _SPECULAR] = 0.0  # a mirror's only half vector is the normal: F = F0
    return np.clip(table, 0.0, 1.0)


def _lambda(alpha2: np.ndarray, cos_theta: np.ndarray) -> np.ndarray:
    tan2 = np.maximum(1.0 - cos_theta ** 2, 0.0) / np.maximum(cos_theta ** 2, 1e-300)
    return 0.5 * (np.sqrt(1.0 + alpha2 * tan2) - 1.0)


@functools.lru_cache(maxsize=1)
def _albedo_table() -> np.ndarray:
    """(32,) GGX albedo without Fresnel along the normal at the roughness grid's nodes
    (the shadowing of the reflected ray alone: the view's is 1)."""
    alpha2 = _grid(_E_GRID) ** 4
    cos_h, weight = _half_cosines(alpha2)
    cos_o = 2.0 * cos_h ** 2 - 1.0
    table = np.sum(weight / (1.0 + _lambda(alpha2[:, None], cos_o)), axis=-1)
    return np.where(alpha2 <= _SPECULAR, 1.0, np.clip(table, 0.0, 1.0))


@functools.lru_cache(maxsize=1)
def _mean_albedo_table(views: int = 16, nodes: int = 24, turns: int = 32) -> np.ndarray:
    """(32,) GGX albedo without Fresnel, cosine-weighted over the view: ``2 int mu E(mu)``.
    Visible normals of each view ``mu`` by the same substitution, over the whole
    distribution (D cos); each weighted by its visible share (wi . h)+ / (mu cos_h) and
    the two-way shadowing, where the reflection stays above the surface. This grid is
    within 2e-5 of one four times as fine in each axis (in 30 ms rather than 5 s)."""
    alpha2 = _grid(_E_GRID)[:, None, None, None] ** 4
    xm, wm = np.polynomial.legendre.leggauss(views)
    mu = ((xm + 1.0) / 2.0)[None, :, None, None]
    xu, wu = np.polynomial.legendre.leggauss(nodes)
    u = ((xu + 1.0) / 2.0)[None, None, :, None]
    phi = (np.arange(turns) + 0.5) * 2.0 * math.pi / turns
    cos_h = 1.0 / np.sqrt(1.0 + alpha2 * u / (1.0 - u))
    sin_h = np.sqrt(1.0 - cos_h ** 2)
    sin_i = np.sqrt(1.0 - mu ** 2)
    dot_ih = sin_i * sin_h * np.cos(phi) + mu * cos_h  # wi = (sin_i, 0, mu)
    cos_o = 2.0 * dot_ih * cos_h - mu
    visible = np.clip(dot_ih, 0.0, None) / (mu * cos_h)
    shadowing = 1.0 / (1.0 + _lambda(alpha2, mu) + _lambda(alpha2, np.maximum(cos_o, 1e-12)))
    per_view = np.mean(np.where(cos_o > 0.0, visible * shadowing, 0.0), axis=-1)
    e = np.sum(per_view * wu / 2.0, axis=-1)  # (32, views)
    table = np.sum(e * 2.0 * mu[..., 0, 0] * wm / 2.0, axis=-1)
    return np.where(alpha2[:, 0, 0, 0] <= _SPECULAR, 1.0, np.clip(table, 0.0, 1.0))


def _read(table: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``table`` (..., N) read at ``x`` in [0, 1] along its last axis as Cycles'
    ``lookup_table_read``: clamped, linear between nodes."""
    n = table.shape[-1]
    at = np.clip(x, 0.0, 1.0) * (n - 1)
    low = np.minimum(at.astype(np.int64), n - 1)
    high = np.minimum(low + 1, n - 1)
    t = at - low
    return (1.0 - t) * np.take(table, low, axis=-1) + t * np.take(table, high, axis=-1)


def _z_index(eta: np.ndarray) -> np.ndarray:
    return np.sqrt(np.abs((eta - 1.0) / (eta + 1.0)))


def fresnel_interpolation(roughness: npt.ArrayLike, eta: npt.ArrayLike, generation: str = CYCLES_5_3) -> np.ndarray:
    """Cycles' ``s`` at normal incidence: the reflectance of a GGX layer of
    ``roughness`` and relative IOR ``eta`` is ``mix(F0, 1, s)``. Read bilinearly from this
    module's table at the ``generation``'s grid."""
    table = _interpolation_table(_GRID[generation])
    r = np.asarray(roughness, dtype=np.float64)
    z = np.clip(_z_index(np.asarray(eta, dtype=np.float64)), 0.0, 1.0) * (table.shape[0] - 1)
    low = np.minimum(z.astype(np.int64), table.shape[0] - 1)
    high = np.minimum(low + 1, table.shape[0] - 1)
    t = z - low
    return (1.0 - t) * _read(table[low], r) + t * _read(table[high], r)


def ggx_albedo(roughness: npt.ArrayLike) -> np.ndarray:
    """GGX albedo without Fresnel seen along the normal (Cycles' ``ggx_E`` there)."""
    return _read(_albedo_table(), np.asarray(roughness, dtype=np.float64))


def ggx_mean_albedo(roughness: npt.ArrayLike) -> np.ndarray:
    """GGX albedo without Fresnel, cosine-weighted over the view (Cycles' ``ggx_Eavg``)."""
    return _read(_mean_albedo_table(), np.asarray(roughness, dtype=np.float64))


# ------------------------------------------------------------------- layers

def _darkening(roughness: float, eta: float, f0_rgb: np.ndarray) -> np.ndarray:
    """(..., 3) Multiscatter GGX's factor on a reflective layer's weight: the energy
    put back, less what its repeated Fresnel takes (Kulla and Conty's ``Fms``)."""
    e = ggx_albedo(roughness)[..., None]
    e_avg = ggx_mean_albedo(roughness)[..., None]
    f0_real = _f0(eta)
    s_avg = np.clip((mean_fresnel(eta) - f0_real) / np.maximum(1.0 - f0_real, 1e-12), 0.0, 1.0)[..., None]
    fss = f0_rgb + (1.0 - f0_rgb) * s_avg
    fms = fss * e_avg / (1.0 - fss * (1.0 - e_avg))
    missing = (1.0 - e) / e
    return np.where(fss == 1.0, 1.0, (1.0 + fms * missing) / (1.0 + missing))


def _specular_f0(bsdf: Principled) -> tuple[float, np.ndarray]:
    """(the layer's IOR, its F0 per channel): Specular IOR Level scales F0 and so sets
    the IOR the layer uses."""
    ior = max(float(bsdf.ior), 1e-5)
    eta, f0 = ior, float(_f0(ior))
    level = max(float(bsdf.specular_ior_level), 0.0)
    if level != 0.5:
        f0 *= 2.0 * level
        eta = float(_ior_from_f0(f0))
        eta = 1.0 / eta if ior < 1.0 else eta
    tint = np.maximum(np.asarray(bsdf.specular_tint, dtype=np.float64), 0.0)
    return eta, np.clip(f0 * tint, 0.0, 1.0)


def specular_reflectance(bsdf: Principled, generation: str = CYCLES_5_3) -> np.ndarray:
    """(3,) the specular layer's reflectance along the normal, Cycles' estimate
    ``mix(F0 tint, 1, s)`` (0 where the layer's IOR is 1: Cycles makes no layer)."""
    eta, f0 = _specular_f0(bsdf)
    if eta == 1.0:
        return np.zeros(3)
    s = fresnel_interpolation(min(max(bsdf.roughness, 0.0), 1.0), eta, generation)
    return f0 + (1.0 - f0) * s


def _specular_keeps(bsdf: Principled, generation: str) -> np.ndarray:
    """(3,) the share of the light below the specular layer."""
    eta, f0 = _specular_f0(bsdf)
    if eta == 1.0:
        return np.ones(3)
    roughness = min(max(float(bsdf.roughness), 0.0), 1.0)
    reflected = specular_reflectance(bsdf, generation)
    dark = _darkening(roughness, eta, f0) if bsdf.multiscatter else np.ones(3)
    if generation == CYCLES_5_3:  # the layer's weight (darkened per channel) times its largest reflectance
        return np.clip(1.0 - dark * reflected.max(), 0.0, 1.0)
    return np.full(3, np.clip(1.0 - (dark * reflected).max(), 0.0, 1.0))  # the largest ratio, for every channel


def _coat_keeps(bsdf: Principled, generation: str) -> np.ndarray:
    """(3,) the share of the light below the coat."""
    weight = max(float(bsdf.coat_weight), 0.0)
    if weight <= _CUTOFF:
        return np.ones(3)
    ior = max(float(bsdf.coat_ior), 1.0)
    roughness = min(max(float(bsdf.coat_roughness), 0.0), 1.0)
    tint = np.maximum(np.asarray(bsdf.coat_tint, dtype=np.float64), 0.0)
    f0 = float(_f0(ior))
    reflected = f0 + (1.0 - f0) * float(fresnel_interpolation(roughness, ior, generation)) if ior > 1.0 else 0.0
    if generation == CYCLES_5_3:  # the tint filters what the coat lets through
        return np.clip(1.0 - weight * (1.0 - tint * (1.0 - reflected)), 0.0, 1.0)
    dark = float(_darkening(roughness, ior, np.full(3, f0))[0])
    keeps = np.full(3, np.clip(1.0 - weight * dark * reflected, 0.0, 1.0))
    return keeps * ((1.0 - weight) + weight * tint)  # along the normal the path through the coat is its thickness


def diffuse_weight(bsdf: Principled, generation: str = CYCLES_5_3) -> np.ndarray:
    """(3,) what Cycles' DIFFUSE COLOR pass multiplies the Base Color by, along the
    normal: the coat's, the metal's, the transmission's and the specular layer's shares
    (the sheen is not computed here)."""
    if generation not in _GRID:
        raise ValueError(f"generation must be one of {sorted(_GRID)}, got {generation!r}")
    metallic = min(max(float(bsdf.metallic), 0.0), 1.0)
    transmission = min(max(float(bsdf.transmission), 0.0), 1.0)
    weight = _coat_keeps(bsdf, generation) * (1.0 - metallic) * (1.0 - transmission)
    return weight * _specular_keeps(bsdf, generation)


def diffuse_albedo(base_color: npt.ArrayLike, bsdf: Principled, generation: str = CYCLES_5_3) -> np.ndarray:
    """(..., 3) Cycles' DIFFUSE COLOR of ``base_color`` (..., 3) linear RGB: the weight
    times the colour, the subsurface share's colour clamped to 1 as its BSSRDF takes it."""
    base = np.maximum(np.asarray(base_color, dtype=np.float64), 0.0)
    subsurface = min(max(float(bsdf.subsurface_weight), 0.0), 1.0)
    mixed = subsurface * np.minimum(base, 1.0) + (1.0 - subsurface) * base if subsurface > _CUTOFF else base
    return mixed * diffuse_weight(bsdf, generation)
