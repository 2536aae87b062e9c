"""What PRT Bake's glTF export needs that no Blender does (no bpy here).

* ``extras(...)``: the node's ``extras.prt``, everything a runtime needs to relight a
  mesh from its ``_PRT_NNN`` attributes (schema version ``FORMAT_VERSION``; the SH
  convention comes from ``sh.CONVENTION``, stated in docs/conventions.md).
* ``color_0(rgb)``: COLOR_0 from linear colours (clamped to [0, 1], as glTF requires),
  counting what was clamped; ``clamp_report`` says it in numbers.
* ``read_glb_json(path)``, ``missing_from_export(...)``: read back what an exporter
  wrote and say what it left out.
* ``Looks``, ``show_unlit(gltf, looks)``, ``rewrite_glb_json(path, edit)``,
  ``unlit_problem(...)``: every exported mesh shown unlit (``KHR_materials_unlit``) as
  COLOR_0 times its base colour: white where COLOR_0 is the radiance, the material's
  texture or colour where it is the light arriving.
* ``lights_optional(gltf)``: KHR_lights_punctual used but not required (COLOR_0 holds
  the lights' light already).
* ``ExportedLamp``, ``punctual_intensity(lamp)``, ``gltf_spot_blend(size, blend)``: the
  Point, Spot and Area lamps the colours hold, as ``extras.prt.lamps`` lists them, and
  what their KHR_lights_punctual lights need to mean what Cycles does (docs/lamps_gltf.md).
* ``backdrop_block(...)``, ``BACKDROP_NOTE``: ``extras.prt.backdrop``, the HDRI the light was
  read from as a Radiance RGBE file in a buffer view (``prt.rgbe``), for a viewer's backdrop.
* ``target_path(path)``, ``write_atomically(path, write, check)``: a .glb is written to a
  temporary file beside the target, checked, then renamed over it, so a failure never
  leaves a half-written file or touches an existing one.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import os
import struct
import tempfile
from typing import Callable, Collection, Iterable, Mapping, Sequence

import numpy as np
import numpy.typing as npt

from . import frames, relight, sh
from .lamps import Lamp

__all__ = ["FORMAT", "FORMAT_VERSION", "EXTRAS_KEY", "GltfError", "Color0", "ExportedLight", "ExportedLamp",
           "punctual_intensity", "gltf_spot_blend", "color_0",
           "clamp_report", "extras", "backdrop_block", "BACKDROP_NOTE",
           "read_glb_json", "missing_from_export", "missing_lights", "Looks", "UNLIT",
           "show_unlit", "lights_optional", "rewrite_glb_json", "write_glb", "glb_chunks", "unlit_problem",
           "target_path", "write_atomically"]

FORMAT = "prt-bake"
FORMAT_VERSION = 3
EXTRAS_KEY = "prt"

CHANGES = ("version 3: target says where the transfer is: 'vertices' (the attributes, as before) or 'texels' "
           "(texels: the lightmap's TEXCOORD, the light image, and the transfer as float16 layers in buffer views; "
           "attributes is then empty); lamps lists the Point, Spot and Area lamps whose light COLOR_0 holds (as "
           "the suns', it is in no light.* row: a reader that ignores lamps and relights from the transfer shows "
           "the object without them; lamps_radiance says how to add them); Point and Spot lamps are also "
           "KHR_lights_punctual point and spot lights (node), Area lamps have no glTF type; shapes (null for a mesh "
           "baked at one shape) holds a mesh baked at every shape key: its baked shapes' attributes and how to "
           "blend them by the morph targets' weights (a reader that ignores it relights the basis, which the base "
           "COLOR_0 and the plain attributes are); backdrop (null unless exported with Include HDRI Backdrop) "
           "names the buffer view holding the HDRI as a Radiance RGBE file, for a viewer to show behind the mesh. "
           "version 2: light.local, light.world and light.environment hold the environment without its bright "
           "lights (suns taken out of the HDRI) and Sun lamps; each of those is an entry of lights and a "
           "KHR_lights_punctual directional light. A version 1 reader, which knows only light.*, shows the "
           "environment without them: add lights_radiance. Version 1 had no lights, albedo_attribute, "
           "normal_attribute or bounce_attributes.")

LIGHTS_RADIANCE = (
    "for each light: radiance[c] += gain * albedo[c] / pi * irradiance[c] * max(n . direction_local, 0) * "
    "visibility (the runtime's shadow toward the light), with albedo the albedo_attribute (VEC3) and n the "
    "normal_attribute (VEC3, unit, already in the frame of light.local: the normal the bake used, on the surface "
    "the modifiers showed); where bounce_attributes is not empty, once for all lights: radiance[c] += "
    "gain * max(sum_j B_j[c] * sum_i irradiance_i[c] * y_j(direction_local_i), 0), B_j the bounce attributes "
    "(the light they bounce, evaluated at the lights' directions). A turned environment turns the lights whose "
    "turns_with_environment is true: their direction_environment as light.environment turns; Sun lamps stay")

LAMPS_RADIANCE = (
    "for each lamp: radiance[c] += gain * albedo[c] / pi * E[c] * visibility, E the lamp's irradiance at the "
    "vertex as Cycles makes it (world space, Blender's axes: the vertex at its world position, its normal the "
    "normal_attribute turned into the world by light.object_rotation): kind POINT or SPOT of radius 0, E = "
    "intensity[c] * max(n . w, 0) / d^2 with w the unit vector from the vertex to position_world and d the "
    "distance, a SPOT times smoothstep((z - cos(spot_size / 2)) / ((1 - cos(spot_size / 2)) * spot_blend)) with "
    "z the cosine between -w and direction_world (in the lamp's own frame, axes_world, where it is scaled "
    "unequally), 0 or 1 for spot_blend 0; radius r > 0: a disk of radiance[c] facing the vertex (soft_falloff: "
    "E = intensity * cos / (d^2 + r^2) in full view) or a sphere (E = intensity * cos / d^2 outside it); AREA: "
    "radiance[c] over the rectangle or ellipse size x size_y along axes_world's X and Y (scale included), "
    "one-sided toward direction_world, times the spread mask; cast_shadow false: no visibility. Where "
    "bounce_attributes is not empty, per lamp: radiance[c] += gain * max(incident[c] * sum_j B_j[c] * "
    "y_j(w_local), 0), w_local = object_rotation^T w and incident what a surface facing the lamp gets "
    "unshadowed (radius 0: intensity[c] * spot mask / d^2); where lamp_bounce_attribute is named instead (a "
    "VEC3 attribute: the lamps' bounced light as the bake measured it, through its own bounce paths, before "
    "gain), radiance[c] += gain * that attribute[c], in place of that estimate. The formulas and figures: "
    "docs/lamps.md")

FRAME = ("transfer and light.local are functions of directions in the node's rotation frame, in Blender's axes "
         "(Z up): a direction (x, y, z) in this node's mesh (the frame of POSITION and NORMAL) is (x, -z, y) there, "
         "or (-x, z, -y) for a mirrored node (world matrix determinant < 0; its frame is minus its orthogonal part); "
         "normals keep their direction only under uniform scale; light.world and light.environment use Blender's "
         "world axes: glTF world (x, y, z) is Blender (x, -z, y)")

LIGHT_ABOUT = (
    "SH radiance coefficients, one row [R, G, B] per index j, Blender's scene-linear units, exposure not included. "
    "environment: the scene's environment in Blender's world axes before PRT's own rotation (World Mapping, "
    "Background strength, PRT strength and ringing window included); world = M(R^T) environment, R = Rz(c) Ry(b) "
    "Rx(a) for rotation_euler_xyz = [a, b, c] radians (Scene.prt.rotation, the meaning of a World Mapping node's "
    "Rotation: [0, 0, t] turns the lookup by t about Blender's Z, so the environment's features move by -t); "
    "local = M(object_rotation^T) world, in this node's frame (object_rotation: the node's world rotation in "
    "Blender's axes, rows; a mirrored node's is minus its orthogonal part); strength: the PRT strength")


BACKDROP_NOTE = (
    "bufferView holds a Radiance RGBE file (mimeType image/vnd.radiance: the bytes of a .hdr, flat scanlines, "
    "the top row first), width x height pixels of the HDRI the light was read from, equirectangular in Blender's "
    "mapping (a direction (x, y, z) of Blender's axes at u = 0.5 - atan2(y, x) / (2 pi), v = 0.5 + asin(z) / pi; "
    "in glTF axes three.js's own equirect mapping), area-averaged from the original; its values linear radiance "
    "in the units of light.* (the World's and PRT strengths included; no ringing window, no exposure: times gain "
    "to match the relit radiance), a pixel (R, G, B, E) m 2^(E - 136), E = 0 black. A world direction w "
    "(Blender's axes) shows the pixel at d = mapping_rotation R w, R = Rz(c) Ry(b) Rx(a) for rotation [a, b, c] "
    "(light.rotation_euler_xyz: a turn of the light turns it alike); mapping_rotation (rows) is the World "
    "Mapping's, already in light.environment")


def backdrop_block(buffer_view: int, width: int, height: int, rotation: Iterable[float],
                   mapping_rotation: npt.ArrayLike) -> dict:
    """The node's ``extras.prt.backdrop`` (JSON-ready): the HDRI as Radiance RGBE in
    buffer view ``buffer_view`` (``prt.rgbe.encode``), ``width`` x ``height``, shown
    turned by the light's Euler ``rotation`` and the World Mapping's ``mapping_rotation``
    (3x3); the fields' meaning is ``BACKDROP_NOTE``."""
    return {"bufferView": int(buffer_view), "mimeType": "image/vnd.radiance", "width": int(width),
            "height": int(height), "rotation": [float(a) for a in rotation],
            "mapping_rotation": _rows(mapping_rotation), "note": BACKDROP_NOTE}


def _packing(names: Sequence[str], channels: int, texels: bool) -> str:
    kind = ("one transfer for R, G and B alike" if channels == 1 else "the transfer of the R, G and B channels")
    if texels:
        return f"texels.transfer: float16 layers (texels.layout), {kind}"
    return (f"attribute {names[0][:-3]}NNN (NNN = j, 3 digits) holds coefficient j of the vertex's transfer, float32; "
            + ("SCALAR: " if channels == 1 else "VEC3: ") + kind)


class GltfError(ValueError):
    """A glTF file cannot be written or read as asked; the message says why."""


# --------------------------------------------------------------------- COLOR_0

@dataclasses.dataclass(frozen=True)
class Color0:
    """One mesh's COLOR_0: ``rgb`` (V, 3) in [0, 1], and how many components of the
    colours it came from were above 1 and below 0."""

    rgb: np.ndarray
    above: int
    below: int


def color_0(rgb: npt.ArrayLike) -> Color0:
    """COLOR_0 of linear, scene-referred colours (V, 3): clamped to [0, 1]."""
    values = np.asarray(rgb)
    if values.ndim != 2 or values.shape[1] != 3:
        raise GltfError(f"colours must be (V, 3), got shape {values.shape}")
    return Color0(np.clip(values, 0.0, 1.0), int(np.count_nonzero(values > 1.0)),
                  int(np.count_nonzero(values < 0.0)))


def clamp_report(colors: Sequence[Color0]) -> str:
    """'' if nothing was clamped, else what was, in numbers."""
    above = sum(c.above for c in colors)
    below = sum(c.below for c in colors)
    if not above + below:
        return ""
    total = sum(c.rgb.size for c in colors)
    hint = "; a lower exposure keeps more of the highlights" if above else ""
    return (f"COLOR_0: {above + below:,} of {total:,} colour components clamped to [0, 1] ({above:,} above 1, "
            f"{below:,} below 0){hint}")


# ---------------------------------------------------------------------- extras

def _rows(array: npt.ArrayLike) -> list:
    return np.asarray(array, dtype=np.float64).tolist()


@dataclasses.dataclass(frozen=True)
class ExportedLight:
    """A bright light as the extras carry it: ``direction`` (3,) unit toward it and
    ``irradiance`` (3,) RGB in Blender's world axes at export (after PRT's rotation);
    ``angle`` (radians across); ``source`` in words; ``environment`` whether it was
    taken out of the HDRI (it turns with it) or is a Sun lamp; ``node`` the name of its
    KHR_lights_punctual node."""

    direction: np.ndarray
    irradiance: np.ndarray
    angle: float
    source: str
    environment: bool
    node: str


@dataclasses.dataclass(frozen=True)
class ExportedLamp:
    """A Point, Spot or Area lamp whose light the colours hold: ``lamp`` as it lit them
    (world space, Cycles' meaning); ``node`` the name of its KHR_lights_punctual node
    ('' for an Area lamp, which glTF has no type for)."""

    lamp: Lamp
    node: str = ""


def punctual_intensity(lamp: Lamp) -> np.ndarray:
    """(C,) W/sr: the intensity a point or spot lamp shows from afar, what a punctual
    light stands for (its radius, which glTF has not, left out): P / (4 pi)
    (Normalize off: P / pi at radius 0, radiance x pi r^2 = P r^2 at radius r)."""
    if lamp.kind == "AREA":
        raise GltfError(f"an Area lamp ('{lamp.name}') has no punctual intensity")
    return lamp.intensity() if lamp.radius <= 0.0 else lamp.radiance() * math.pi * lamp.radius ** 2


def gltf_spot_blend(spot_size: float, spot_blend: float) -> float:
    """The spot blend for which Blender's exporter writes the inner cone angle where
    Cycles' blend ends: it writes inner = (size / 2) (1 - blend), an angle, where Cycles
    ramps over cos(size / 2) .. cos(size / 2) + (1 - cos(size / 2)) blend, cosines."""
    half = min(float(spot_size), math.pi) / 2.0
    if half <= 0.0:
        return 0.0
    inner = math.acos(min(math.cos(half) + (1.0 - math.cos(half)) * min(float(spot_blend), 1.0), 1.0))
    return 1.0 - inner / half


def _optional(value: float | None) -> float | None:
    return None if value is None else float(value)


def _lamp_entry(exported: ExportedLamp) -> dict:
    """One entry of ``lamps``: the lamp's kind, place and every setting its light depends on."""
    lamp = exported.lamp
    axes = lamp.axes
    direction = -axes[:, 2] / max(float(np.linalg.norm(axes[:, 2])), 1e-300)
    round_lamp, spot, area = lamp.kind != "AREA", lamp.kind == "SPOT", lamp.kind == "AREA"
    extent = area or lamp.radius > 0.0
    return {
        "kind": lamp.kind, "name": lamp.name, "node": exported.node or None,
        "position_world": _rows(lamp.position), "direction_world": _rows(direction),
        "axes_world": _rows(axes.T),  # X, Y, Z, scale included
        "power": _rows(np.broadcast_to(lamp.power, 3)),
        "intensity": _rows(np.broadcast_to(punctual_intensity(lamp), 3)) if round_lamp else None,
        "radiance": _rows(np.broadcast_to(lamp.radiance(), 3)) if extent else None,
        "radius": _optional(lamp.radius if round_lamp else None),
        "soft_falloff": bool(lamp.soft_falloff) if round_lamp else None,
        "spot_size": _optional(lamp.spot_size if spot else None),
        "spot_blend": _optional(lamp.spot_blend if spot else None),
        "shape": lamp.shape if area else None, "size": _optional(lamp.size if area else None),
        "size_y": _optional(lamp.size_y if area else None), "area": _optional(lamp.area if area else None),
        "spread": _optional(lamp.spread if area else None),
        "normalize": bool(lamp.normalize), "cast_shadow": bool(lamp.cast_shadow),
    }


def extras(*, order: int, channels: int, attributes: Sequence[str], light_world: npt.ArrayLike,
           rotation_euler_xyz: Iterable[float], object_matrix: npt.ArrayLike, strength: float, source: str,
           exposure: float, lights: Sequence[ExportedLight] = (), albedo_attribute: str = "",
           normal_attribute: str = "", bounce_attributes: Sequence[str] = (), texels: dict | None = None,
           lamps: Sequence[ExportedLamp] = (), lamp_bounce_attribute: str = "", shapes: dict | None = None) -> dict:
    """The node's ``extras.prt`` (JSON-ready).

    ``attributes``: the glTF names of the transfer attributes, coefficient j first;
    ``light_world`` (n2 or more, 3) SH radiance in Blender's world axes after PRT's own
    rotation ``rotation_euler_xyz`` (radians, Euler XYZ), without the bright ``lights``;
    ``object_matrix`` the node's world matrix (3x3 or 4x4, Blender's axes); ``strength``
    the PRT strength (already in the light); ``exposure`` in stops (in none of the light
    rows); ``albedo_attribute`` and ``bounce_attributes`` the glTF names of the albedo
    (VEC3) and of the part of the transfer bounces added (coefficient j first; none
    without bounces); ``texels`` a texel bake's block (``prt.gltf_texels.add_texel_bake``),
    its transfer then in buffer views and ``attributes`` empty; ``lamps`` the Point, Spot
    and Area lamps whose light the colours hold; ``lamp_bounce_attribute`` the glTF name
    of their measured bounced light (VEC3), if the bake measured it; ``shapes`` a mesh
    baked at every shape key's block (``prt.gltf_shapes.shapes_block``), the attributes
    then the basis's."""
    order = sh.check_order(order)
    n2 = order * order
    names = list(attributes)
    if texels is not None:
        if names or bounce_attributes or albedo_attribute or normal_attribute:
            raise GltfError("a texel bake's transfer is in its texels block, not in attributes")
    elif len(names) != n2:
        raise GltfError(f"attributes must name {n2} transfer attributes (order {order}), got {len(names)}")
    if channels not in (1, 3):
        raise GltfError(f"channels must be 1 (grey) or 3 (RGB), got {channels!r}")
    world = np.asarray(light_world, dtype=np.float64)[:n2]
    rotation = [float(a) for a in rotation_euler_xyz]
    object_rotation = frames.rotation_part(object_matrix)
    euler = frames.euler_xyz(rotation)
    if bounce_attributes and len(bounce_attributes) != n2:
        raise GltfError(f"bounce_attributes must name {n2} attributes or none, got {len(bounce_attributes)}")
    return {
        "format": FORMAT,
        "version": FORMAT_VERSION,
        "order": order,
        "coefficients": n2,
        "channels": channels,
        "attributes": names,
        "target": "texels" if texels is not None else "vertices",
        "texels": texels,
        "packing": _packing(names, channels, texels is not None),
        "sh": {**sh.CONVENTION, "frame": FRAME},
        "light": {
            "local": _rows(relight.light_in_local_frame(world, object_rotation)),
            "world": _rows(world),
            "environment": _rows(sh.rotation(frames.euler_xyz(rotation), order) @ world),
            "rotation_euler_xyz": rotation,
            "object_rotation": _rows(object_rotation),
            "strength": float(strength),
            "source": source,
            "about": LIGHT_ABOUT,
        },
        "lights": [{
            "direction_local": _rows(object_rotation.T @ light.direction),
            "direction_world": _rows(light.direction),
            # world = E^T environment for directions, as world = M(E^T) environment for the SH
            "direction_environment": _rows(euler @ light.direction) if light.environment else None,
            "turns_with_environment": light.environment,
            "irradiance": _rows(light.irradiance),
            "angle": float(light.angle),
            "source": light.source,
            "node": light.node,
        } for light in lights],
        "lamps": [_lamp_entry(lamp) for lamp in lamps],
        "albedo_attribute": albedo_attribute,
        "normal_attribute": normal_attribute,
        "bounce_attributes": list(bounce_attributes),
        "lamp_bounce_attribute": lamp_bounce_attribute,
        "shapes": shapes,
        "backdrop": None,  # the export's Include HDRI Backdrop sets it after Blender's exporter: backdrop_block
        "exposure": float(exposure),
        "gain": float(2.0 ** exposure),
        "radiance": "radiance[c] = gain * sum_j T_j[c] * light.local[j][c] (grey transfer: T_j[c] = T_j), "
                    "linear, scene-referred; then lights_radiance and lamps_radiance",
        "lights_radiance": LIGHTS_RADIANCE,
        "lamps_radiance": LAMPS_RADIANCE,
        "color_0": "COLOR_0 = (clamp(radiance, 0, 1), alpha 1), as exported (with every light and lamp and their "
                   "shadows); "
                   "exported in LIGHT mode (color_output), radiance over the albedo instead, the material's "
                   "base colour (texture) multiplying it",
        "changes": CHANGES,
    }


# --------------------------------------------------------------------- reading

def read_glb_json(path: str) -> dict:
    """The JSON chunk of a binary glTF file; GltfError if it is not one."""
    with open(path, "rb") as f:
        head = f.read(20)
        body = f.read(struct.unpack_from("<I", head, 12)[0]) if len(head) == 20 else b""
    if head[:4] != b"glTF" or head[16:20] != b"JSON":
        raise GltfError(f"{path} is not a binary glTF (.glb) file")
    try:
        return json.loads(body)
    except ValueError as err:
        raise GltfError(f"{path}: the .glb's JSON is unreadable ({err})") from err


def missing_from_export(gltf: dict, node_name: str, attributes: Sequence[str], want_extras: bool) -> str:
    """What the exported ``gltf`` (its JSON) lacks for node ``node_name``: the node, its
    mesh, the ``extras.prt`` of this format (if ``want_extras``), or any of
    ``attributes`` on one of its primitives; '' if nothing."""
    nodes = {n.get("name"): n for n in gltf.get("nodes", [])}
    node = nodes.get(node_name)
    if node is None or "mesh" not in node:
        return f"the mesh of {node_name}"
    if want_extras and node.get("extras", {}).get(EXTRAS_KEY, {}).get("format") != FORMAT:
        return f"the extras of {node_name}"
    meshes = gltf.get("meshes", [])
    if not 0 <= node["mesh"] < len(meshes):
        return f"the mesh of {node_name}"
    for primitive in meshes[node["mesh"]].get("primitives", []):
        lacking = set(attributes) - set(primitive.get("attributes", {}))
        if lacking:
            return f"{', '.join(sorted(lacking))} for {node_name}"
    return ""


def missing_lights(gltf: dict, names: Sequence[str] | Mapping[str, str]) -> str:
    """Which of the nodes ``names`` the exported ``gltf`` (its JSON) lacks as
    KHR_lights_punctual lights ('' if none): directional lights, or, for a mapping, of
    the type it gives each name ("directional", "point", "spot")."""
    wanted = dict(names) if isinstance(names, Mapping) else dict.fromkeys(names, "directional")
    lights = gltf.get("extensions", {}).get("KHR_lights_punctual", {}).get("lights", [])
    found = set()
    for node in gltf.get("nodes", []):
        index = node.get("extensions", {}).get("KHR_lights_punctual", {}).get("light")
        if isinstance(index, int) and 0 <= index < len(lights) and lights[index].get("type") == wanted.get(
                node.get("name")):
            found.add(node.get("name"))
    return ", ".join(n for n in wanted if n not in found)


# ----------------------------------------------------------------- unlit looks

UNLIT = "KHR_materials_unlit"
_WHITE = "PRT radiance"
_PLAIN = "PRT light: no material"


@dataclasses.dataclass(frozen=True)
class Looks:
    """How the exported meshes look in any glTF viewer: COLOR_0 times the base colour,
    unlit (the light is in COLOR_0: a lit material would light it twice).

    ``radiance_nodes``: nodes whose COLOR_0 is the radiance itself, shown with a white
    base colour; ``base_colors``: glTF material name -> linear RGB base colour factor of
    the materials the other nodes keep (for a texture, what multiplies it: 1 but for the
    share a Principled BSDF's layers take);
    ``plain_color``: linear RGB for their primitives without a material (the albedo the
    bake gave them)."""

    radiance_nodes: frozenset = frozenset()
    base_colors: dict = dataclasses.field(default_factory=dict)
    plain_color: tuple = (1.0, 1.0, 1.0)


def _unlit_material(name: str, rgb: Sequence[float], old: dict | None = None) -> dict:
    """An unlit material: base colour ``rgb`` (times the old material's base colour
    texture, if it had one), its name, sides and alpha kept; what unlit ignores (normal,
    occlusion, emission, metal) left out, so viewers without the extension show nearly
    the same (the extension's recommended fallback: not metal, rough)."""
    old = old or {}
    pbr = {"baseColorFactor": [float(c) for c in rgb] + [1.0], "metallicFactor": 0.0, "roughnessFactor": 0.9}
    if "baseColorTexture" in old.get("pbrMetallicRoughness", {}):
        pbr["baseColorTexture"] = old["pbrMetallicRoughness"]["baseColorTexture"]
    kept = {k: old[k] for k in ("doubleSided", "alphaMode", "alphaCutoff") if k in old}
    return {"name": name, **kept, "pbrMetallicRoughness": pbr, "extensions": {UNLIT: {}}}


def _material_index(document: dict, name: str, rgb: Sequence[float]) -> int:
    materials = document.setdefault("materials", [])
    for i, material in enumerate(materials):
        if material.get("name") == name:
            return i
    materials.append(_unlit_material(name, rgb))
    return len(materials) - 1


def show_unlit(document: dict, looks: Looks) -> None:
    """Make every material of ``document`` (an exported glTF's JSON) unlit with the
    base colour ``looks`` gives it; the primitives of ``looks.radiance_nodes`` take a
    white one, those without a material one of ``looks.plain_color``. In place."""
    materials = document.setdefault("materials", [])
    for i, material in enumerate(materials):
        name = material.get("name", "")
        textured = "baseColorTexture" in material.get("pbrMetallicRoughness", {})
        rgb = looks.base_colors.get(name, (1.0, 1.0, 1.0) if textured else
                                    material.get("pbrMetallicRoughness", {}).get("baseColorFactor", [1.0] * 3)[:3])
        materials[i] = _unlit_material(name, rgb, material)
    radiance_meshes = {n["mesh"] for n in document.get("nodes", []) if n.get("name") in looks.radiance_nodes
                       and "mesh" in n}
    for index, mesh in enumerate(document.get("meshes", [])):
        for primitive in mesh.get("primitives", []):
            if index in radiance_meshes:
                primitive["material"] = _material_index(document, _WHITE, (1.0, 1.0, 1.0))
            elif "material" not in primitive:
                primitive["material"] = _material_index(document, _PLAIN, looks.plain_color)
    used = document.setdefault("extensionsUsed", [])
    if UNLIT not in used:
        used.append(UNLIT)


LIGHTS = "KHR_lights_punctual"


def lights_optional(document: dict) -> None:
    """Take KHR_lights_punctual out of ``extensionsRequired`` (Blender's exporter puts it
    there): COLOR_0 already holds every light's light, so a viewer without the extension
    shows the file as baked, and should not refuse it. It stays in ``extensionsUsed``. In
    place."""
    required = [name for name in document.get("extensionsRequired", []) if name != LIGHTS]
    if required:
        document["extensionsRequired"] = required
    else:
        document.pop("extensionsRequired", None)


def unlit_problem(document: dict, node_name: str, textured: Collection[str] = ()) -> str:
    """What node ``node_name`` of ``document`` lacks to show unlit: an unlit material on
    every primitive, with a base colour texture where the material is one of
    ``textured`` (names); '' if nothing."""
    nodes = {n.get("name"): n for n in document.get("nodes", [])}
    materials = document.get("materials", [])
    node = nodes.get(node_name, {})
    meshes = document.get("meshes", [])
    if not 0 <= node.get("mesh", -1) < len(meshes):
        return f"the mesh of {node_name}"
    for primitive in meshes[node["mesh"]].get("primitives", []):
        index = primitive.get("material", -1)
        material = materials[index] if 0 <= index < len(materials) else {}
        if UNLIT not in material.get("extensions", {}):
            return f"an unlit material for {node_name}"
        if material.get("name") in textured and "baseColorTexture" not in material.get("pbrMetallicRoughness", {}):
            return f"the base colour texture of {node_name}'s material '{material.get('name', '')}'"
    return ""


def glb_chunks(data: bytes) -> list:
    """[(type, payload)] of a .glb's chunks; GltfError if it is not one."""
    if len(data) < 20 or data[:4] != b"glTF":
        raise GltfError("not a binary glTF (.glb) file")
    chunks, at = [], 12
    while at + 8 <= len(data):
        length, kind = struct.unpack_from("<I4s", data, at)
        chunks.append((kind, data[at + 8:at + 8 + length]))
        at += 8 + length
    if not chunks or chunks[0][0] != b"JSON":
        raise GltfError("a .glb's first chunk must be its JSON")
    return chunks


def rewrite_glb_json(path: str, edit: Callable[[dict], None]) -> None:
    """Apply ``edit`` to the JSON of the .glb at ``path`` and write it back in place,
    the binary chunk as it was (call it on a temporary file: see write_atomically)."""
    with open(path, "rb") as f:
        chunks = glb_chunks(f.read())
    document = json.loads(chunks[0][1])
    edit(document)
    write_glb(path, document, chunks[1:])


def write_glb(path: str, document: dict, chunks: Sequence[tuple[bytes, bytes]]) -> None:
    """Write ``document`` as a .glb's JSON chunk followed by ``chunks`` ((type, payload),
    each payload already 4-byte aligned)."""
    body = json.dumps(document, separators=(",", ":")).encode()
    body += b" " * (-len(body) % 4)  # the JSON chunk is padded with spaces to 4 bytes
    parts = [(b"JSON", body)] + list(chunks)
    total = 12 + sum(8 + len(payload) for _, payload in parts)
    with open(path, "wb") as f:
        f.write(struct.pack("<4sII", b"glTF", 2, total))
        for kind, payload in parts:
            f.write(struct.pack("<I4s", len(payload), kind))
            f.write(payload)


# --------------------------------------------------------------------- writing

def target_path(path: str) -> str:
    """The absolute .glb path to write for ``path`` (".glb" appended when the name has no
    such suffix). GltfError if it names a .gltf, a folder, or a folder that is missing
    or read-only."""
    if not path:
        raise GltfError("No file path: give the .glb file to write")
    path = os.path.abspath(path)
    if path.lower().endswith(".gltf"):
        raise GltfError(f"{path}: PRT Bake writes .glb only (a .gltf and its separate .bin are two files, "
                        "which cannot be replaced atomically); choose a name ending in .glb")
    if not path.lower().endswith(".glb"):
        path += ".glb"
    folder = os.path.dirname(path)
    if os.path.isdir(path):
        raise GltfError(f"{path} is a folder; give a file name ending in .glb")
    if not os.path.isdir(folder):
        raise GltfError(f"The folder {folder} does not exist (or is not a folder); create it or choose another")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise GltfError(f"The folder {folder} is not writable; choose another folder")
    return path


def _new_file_mode(path: str) -> int:
    """Permissions for the new file: the existing file's, else the umask's default."""
    try:
        return os.stat(path).st_mode & 0o7777
    except FileNotFoundError:
        mask = os.umask(0)
        os.umask(mask)
        return 0o666 & ~mask


def write_atomically(path: str, write: Callable[[str], None], check: Callable[[str], None]) -> None:
    """``write(temporary path)``, ``check(temporary path)``, then rename over ``path``.
    On any failure the temporary file goes and ``path`` is untouched."""
    folder, name = os.path.split(path)
    try:
        fd, temporary = tempfile.mkstemp(prefix=f".{name}.", suffix=".part.glb", dir=folder)
    except OSError as err:
        raise GltfError(f"Cannot write in {folder} ({err.strerror}); choose another folder") from err
    os.close(fd)
    try:
        write(temporary)
        check(temporary)
        os.chmod(temporary, _new_file_mode(path))
        os.replace(temporary, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.remove(temporary)
        raise
