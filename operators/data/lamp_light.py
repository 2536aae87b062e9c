"""Point, Spot and Area lamps: read from Blender once per relight into plain
``prt.lamps.Lamp`` (world space), and each baked object's light from them, traced on its
group's geometry as baked (``prt.sunlight.GroupShadows``, in the bake's world frame: a
lamp is carried there by the object's motion since the bake, so its shadows stay exact),
kept while the lamps as the object sees them stay the same.

Cycles' meaning of every setting (``prt.lamps``): power = colour (x temperature colour)
x energy x 2^exposure; the radius and soft falloff of point and spot lamps, the spot's
size, blend and scale, an area lamp's shape, size, scale and spread, Normalize (5.0),
Cast Shadow, and the lamp object's Diffuse ray visibility. Not read: a lamp's node tree
(its Emission strength), light linking.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ...prt import lamps, probes
from .. import versions

SAMPLES = 16  # points over a lamp with extent, per receiver
MAX_LAMPS = 8  # exact lamps per object by default; the rest go through SH probes
KINDS = ("POINT", "SPOT", "AREA")


def rendered(obj, scene) -> bool:
    """Shown in the viewport and enabled for render: what Cycles renders."""
    import bpy
    if obj.hide_render:
        return False
    layer = bpy.context.view_layer if bpy.context.scene == scene else scene.view_layers[0]
    try:
        return bool(obj.visible_get(view_layer=layer))
    except (RuntimeError, TypeError):
        return not obj.hide_get()


def scene_lamps(scene) -> tuple[lamps.Lamp, ...]:
    """The scene's Point, Spot and Area lamps that light diffuse surfaces in Cycles."""
    found = []
    for obj in scene.objects:
        if obj.type != "LIGHT" or obj.data.type not in KINDS or not rendered(obj, scene):
            continue
        if not getattr(obj, "visible_diffuse", True):
            continue  # Cycles gives diffuse surfaces none of its light
        axes = np.array(obj.matrix_world, dtype=np.float64)[:3, :3]
        if not abs(np.linalg.det(axes)) > 1e-12 or not np.all(np.isfinite(axes)):
            continue  # a lamp scaled to nothing (in some axis) has no cone or area to light with
        found.append(_lamp(obj))
    return tuple(found)


def emitted(light) -> np.ndarray:
    """(3,) a Light's colour x its temperature's colour (if used) x energy x 2^exposure:
    a lamp's power (W), a sun's strength (W/m^2)."""
    color = np.array(light.color[:3], dtype=np.float64)
    if getattr(light, "use_temperature", False):
        color = color * np.array(light.temperature_color[:3], dtype=np.float64)
    return color * float(light.energy) * 2.0 ** float(getattr(light, "exposure", 0.0))


def _lamp(obj) -> lamps.Lamp:
    light = obj.data
    power = emitted(light)
    settings = {"kind": light.type, "matrix": np.array(obj.matrix_world, dtype=np.float64), "power": power,
                "normalize": bool(getattr(light, "normalize", True)), "cast_shadow": bool(light.use_shadow),
                "name": obj.name}
    if light.type in ("POINT", "SPOT"):
        settings.update(radius=float(light.shadow_soft_size),
                        soft_falloff=bool(getattr(light, "use_soft_falloff", True)))
    if light.type == "SPOT":
        settings.update(spot_size=float(light.spot_size), spot_blend=float(light.spot_blend))
    if light.type == "AREA":
        settings.update(shape=light.shape, size=float(light.size), size_y=float(light.size_y),
                        spread=float(getattr(light, "spread", math.pi)))
    return lamps.Lamp(**settings)


def describe(found) -> str:
    """The lamps in words, e.g. "Point lamp 'Lamp': 100 W"."""
    return "; ".join(f"{lamp.kind.title()} lamp '{lamp.name}': {float(np.max(lamp.power)):.3g} W" for lamp in found)


def lamp_lights(group, rows: np.ndarray, to_bake: np.ndarray, bake_rotation: np.ndarray, found, spread=None,
                samples: int = SAMPLES, order: int = 0, limit: int | None = None, quick: bool = False,
                kept: dict | None = None) -> list:
    """What each lamp gives the receivers ``rows`` of ``group`` (a GroupShadows in the
    bake's frame): the lamps carried into that frame by ``to_bake`` (4 x 4: the bake
    matrix times the inverse of the object's matrix now), directions turned into the
    object's frame, each array spread (``spread``: a texel bake's rows to its pixels).
    Past ``limit`` exact lamps (None: no limit), those giving the receivers least light
    go through SH probes of ``order`` (``prt.probes``): one ``ProbeLight`` at the end.
    ``quick``: a first answer while a lamp moves (each lamp as a point at its centre, its
    bounces from the SH). ``kept``: the caller's dict of what each lamp gave last time,
    by the lamp as seen, so that of many lamps only the one that changed is traced again."""
    points = group.at(rows)[0]
    moved = [dataclasses.replace(lamp, matrix=to_bake @ lamp.matrix) for lamp in found]
    exact, probed = probes.choose(moved, points, len(moved) if limit is None else limit)
    keep = spread or (lambda a: a)
    # With the bake's bounces at hand, each lamp's light on every receiver of the group,
    # bounced through them; the object's own rows are some of those.
    at = group.bounce.index_of(rows) if group.bounce is not None and exact and not quick else None
    measured = at is not None and bool(np.all(at >= 0))
    lit = group.bounce.rows if measured else rows
    pick = (lambda a: a[at]) if measured else (lambda a: a)  # the object's rows of those lit
    last = {} if kept is None else dict(kept)
    used: dict = {}
    out: list = []
    for lamp in exact:
        key = (id(group), state([lamp], np.eye(4)), quick, measured)  # a group rebuilt is traced again
        if key not in last:
            got = lamps.irradiance(lamp, *group.at(lit), lambda r, t: group.segments_clear(lit[r], t), samples,
                                   quick=quick)
            toward = pick(got.toward) @ bake_rotation  # each row turned by bake_rotation^T: the object's frame
            incident = None if measured else keep(got.incident)
            last[key] = (lamps.LampLight(keep(pick(got.irradiance)), keep(toward), incident, lamp.name),
                         got.irradiance)
        used[key] = last[key]
        out.append(last[key][0])
    if measured:
        key = ("bounced", tuple(k for k in used))
        if key not in last:
            leaving = sum(light[1] for light in used.values())
            bounced = group.bounce(leaving * group.bounce.albedo / np.pi)
            last[key] = (lamps.BouncedLight(keep(pick(bounced).astype(np.float32))),)
        used[key] = last[key]
        out.append(last[key][0])
    if probed:
        key = ("probes", id(group), state(probed, np.eye(4)), order)
        if key not in last:
            light = probes.probe_light(probed, points, bake_rotation, order)
            last[key] = (dataclasses.replace(light, coefficients=keep(light.coefficients)),)
        used[key] = last[key]
        out.append(last[key][0])
    if kept is not None:
        kept.clear()
        kept.update(used)
    return out


def has_extent(lamp: lamps.Lamp) -> bool:
    """Whether a lamp's full light costs more than its first answer: an area lamp, or a
    point or spot lamp with a radius."""
    return lamp.kind == "AREA" or lamp.radius > 0.0


def counts(lights) -> str:
    """How the lamps were lit, in words: "8 lamps exact, 16 through 2,197 probes"."""
    probed = [light for light in lights if isinstance(light, probes.ProbeLight)]
    exact = sum(isinstance(light, lamps.LampLight) for light in lights)
    if not probed:
        return f"{exact} lamp{'s' * (exact != 1)} exact"
    return (f"{exact} lamp{'s' * (exact != 1)} exact, {probed[0].lamps} through {probed[0].probes:,} probes "
            f"({' x '.join(map(str, probed[0].shape))})")


def state(found, to_bake: np.ndarray) -> bytes:
    """What the object's lamp light depends on: each lamp as it sees it."""
    names = [f.name for f in dataclasses.fields(lamps.Lamp) if f.name not in ("matrix", "power")]
    parts = [repr([getattr(lamp, name) for name in names]).encode() + (to_bake @ lamp.matrix).tobytes()
             + lamp.power.tobytes() for lamp in found]
    return b"|".join(parts)


def emitting_objects(scene) -> list[str]:
    """Rendered meshes whose materials emit light (an Emission shader, or a Principled
    BSDF's emission), by name: their light is no lamp's, so PRT Bake does not include it."""
    names = []
    for obj in scene.objects:
        if obj.type != "MESH" or not rendered(obj, scene):
            continue
        if any(slot.material is not None and _emits(slot.material) for slot in obj.material_slots):
            names.append(obj.name)
    return names


def _emits(material) -> bool:
    tree = material.node_tree
    if tree is None or not versions.uses_nodes(material):
        return False
    for node in tree.nodes:
        if node.bl_idname == "ShaderNodeEmission":
            strength, color = node.inputs.get("Strength"), node.inputs.get("Color")
        elif node.bl_idname == "ShaderNodeBsdfPrincipled":
            strength, color = node.inputs.get("Emission Strength"), node.inputs.get("Emission Color")
        else:
            continue
        if strength is None or color is None:
            continue
        lit = strength.is_linked or float(strength.default_value) > 0.0
        coloured = color.is_linked or max(color.default_value[:3]) > 0.0
        if lit and coloured:
            return True
    return False
