"""Point, Spot and Area lamps in the exported .glb (issue 19): the Point and Spot lamps
as KHR_lights_punctual point and spot lights (used, not required), with Blender's
exporter's units (683 lm/W, intensity P / (4 pi)) checked against our own closed form,
the Area lamp with no glTF type, and every lamp in extras.prt.lamps. Read back with the
Khronos validator and pygltflib, never with the export's code. Where Blender's own
exporter and Cycles differ: docs/lamps_gltf.md."""

import math
import sys

import bpy
import numpy as np
import pytest

import scenes
from gltf_readers import Glb, matched, to_blender, validate
from installed import MODULE

LUMENS_PER_WATT = 683.0  # Blender's exporter's PBR_WATTS_TO_LUMENS, its Lighting Mode "Standard"
GLTF_FROM_BLENDER = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])  # Blender (x, y, z) -> (x, z, -y)
NEW_LIGHTS = bpy.app.version >= (4, 5, 0)  # Exposure, Temperature and Normalize (5.0) on Lights


def _grid(size=4.0, cuts=12):
    bpy.ops.mesh.primitive_grid_add(x_subdivisions=cuts, y_subdivisions=cuts, size=size)
    obj = bpy.context.active_object
    scenes.white_diffuse(obj, (0.8, 0.8, 0.8))
    return obj


def _lamps(scene):
    """A point lamp with a radius (and, where Blender has them, a temperature and an
    exposure), a spot with a blend and a custom distance, a spread rectangle."""
    point = scenes.lamp(scene, "POINT", (0.5, -0.4, 1.5), energy=60.0, color=(1.0, 0.8, 0.6), shadow_soft_size=0.1)
    if NEW_LIGHTS:
        point.data.use_temperature, point.data.temperature, point.data.exposure = True, 4000.0, 0.5
    spot = scenes.lamp(scene, "SPOT", (-1.0, 0.5, 2.0), target=(-0.8, 0.3, 0.0), energy=200.0, color=(0.6, 0.8, 1.0),
                       shadow_soft_size=0.0, spot_size=math.radians(50.0), spot_blend=0.3,
                       use_custom_distance=True, cutoff_distance=1.0)
    area = scenes.lamp(scene, "AREA", (1.0, 1.0, 1.2), target=(0.8, 0.8, 0.0), energy=80.0, shape="RECTANGLE",
                       size=0.6, size_y=0.3, spread=math.radians(100.0))
    return point, spot, area


def _power(data) -> np.ndarray:
    """P = colour (x the Temperature's colour) x energy x 2^exposure: Cycles' power, W."""
    color = np.array(data.color[:3], dtype=np.float64)
    if getattr(data, "use_temperature", False):
        color = color * np.array(data.temperature_color[:3])
    return color * data.energy * 2.0 ** getattr(data, "exposure", 0.0)


def _settings(data) -> dict:
    names = ("color", "use_temperature", "spot_blend", "use_custom_distance", "energy", "normalize")
    return {n: tuple(getattr(data, n)) if n == "color" else getattr(data, n) for n in names if hasattr(data, n)}


@pytest.fixture
def lit(scene):
    """A grid under a dim World and the three lamps, baked with shadows."""
    scenes.uniform_world(scene, (0.05, 0.05, 0.05))
    obj = _grid()
    lamps = _lamps(scene)
    scenes.select_only(obj)
    assert bpy.ops.prt.bake(order=3, effects="SHADOWED", rays=16) == {"FINISHED"}
    return obj, lamps


def _khr(glb) -> dict:
    """Node name -> (node, its KHR_lights_punctual light)."""
    lights = glb.gltf.extensions["KHR_lights_punctual"]["lights"]
    return {n.name: (n, lights[n.extensions["KHR_lights_punctual"]["light"]]) for n in glb.gltf.nodes
            if (n.extensions or {}).get("KHR_lights_punctual")}


def _shines(node) -> np.ndarray:
    x, y, z, w = node.rotation or (0.0, 0.0, 0.0, 1.0)
    return -np.array([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)])  # the quaternion's -Z


def _down(obj) -> np.ndarray:
    """The lamp's -Z in the world, unit: where it shines."""
    z = np.array(obj.matrix_world.to_3x3().col[2])
    return -z / np.linalg.norm(z)


def test_point_and_spot_lamps_leave_as_punctual_lights_in_cycles_units(scene, lit, tmp_path):
    """The file is valid; KHR_lights_punctual is used, not required; a point and a spot
    light at the lamps' places, shining along their -Z, with colour x intensity = 683 x
    P / (4 pi) (the point lamp's Temperature and Exposure in it), the spot's outer cone
    at half its size and its inner cone at the cosine where Cycles' blend ends, no range
    (Cycles ignores the custom distance); the Area lamp has no glTF light; the user's
    Light settings are as they were."""
    obj, (point, spot, area) = lit
    before = [_settings(lamp.data) for lamp in (point, spot)]
    path = tmp_path / "lamps.glb"
    assert bpy.ops.prt.export_gltf(filepath=str(path), include_transfer=True) == {"FINISHED"}
    (report,) = validate(path)
    assert report["errors"] == 0, report["messages"]
    glb = Glb(path)
    assert "KHR_lights_punctual" in glb.gltf.extensionsUsed
    assert "KHR_lights_punctual" not in (glb.gltf.extensionsRequired or [])
    khr = _khr(glb)
    assert set(khr) == {point.name, spot.name}  # an Area lamp has no glTF type
    for lamp, kind in ((point, "point"), (spot, "spot")):
        node, light = khr[lamp.name]
        assert light["type"] == kind and "range" not in light
        want = LUMENS_PER_WATT * _power(lamp.data) / (4.0 * math.pi)  # cd per channel
        np.testing.assert_allclose(np.array(light["color"]) * light["intensity"], want, rtol=1e-5)
        np.testing.assert_allclose(node.translation, GLTF_FROM_BLENDER @ np.array(lamp.location), atol=1e-6)
        np.testing.assert_allclose(_shines(node), GLTF_FROM_BLENDER @ _down(lamp), atol=1e-5)
    half, blend = spot.data.spot_size / 2.0, spot.data.spot_blend
    cone = khr[spot.name][1]["spot"]
    assert cone["outerConeAngle"] == pytest.approx(half, rel=1e-6)
    assert math.cos(cone["innerConeAngle"]) == pytest.approx(math.cos(half) + (1 - math.cos(half)) * blend, rel=1e-6)
    assert [_settings(lamp.data) for lamp in (point, spot)] == before
    assert not bpy.data.lights.get("PRT light 1") and len(bpy.data.lights) == 3
    # COLOR_0 holds every lamp's light: it is Blender's colours, clamped
    color_0 = glb.attribute(obj.name, "COLOR_0")[:, :3]
    blender = np.clip(scenes.colors(obj.data), 0.0, 1.0)
    want = matched(to_blender(glb.attribute(obj.name, "POSITION")), color_0, scenes.positions(obj.data), blender)
    assert np.abs(color_0 - want).max() <= 1.0 / 255.0 + 1e-6 and color_0.max() > 0.2


def test_extras_list_all_three_lamps_with_their_settings(scene, lit, tmp_path):
    obj, (point, spot, area) = lit
    path = tmp_path / "lamps.glb"
    assert bpy.ops.prt.export_gltf(filepath=str(path), include_transfer=True) == {"FINISHED"}
    prt = Glb(path).extras(obj.name)["prt"]
    assert prt["version"] == 3 and prt["lights"] == [] and "lamps_radiance" in prt
    lamps = {entry["name"]: entry for entry in prt["lamps"]}
    assert set(lamps) == {point.name, spot.name, area.name}
    for lamp in (point, spot, area):
        entry = lamps[lamp.name]
        assert entry["kind"] == lamp.data.type
        assert entry["node"] == (None if lamp.data.type == "AREA" else lamp.name)
        np.testing.assert_allclose(entry["position_world"], lamp.location, atol=1e-6)
        np.testing.assert_allclose(entry["direction_world"], _down(lamp), atol=1e-6)
        np.testing.assert_allclose(entry["power"], _power(lamp.data), rtol=1e-6)
        assert entry["cast_shadow"] is True and entry["normalize"] is True
    p, s, a = lamps[point.name], lamps[spot.name], lamps[area.name]
    assert (p["radius"], p["soft_falloff"]) == (pytest.approx(0.1), True)
    np.testing.assert_allclose(p["intensity"], _power(point.data) / (4 * math.pi), rtol=1e-6)
    np.testing.assert_allclose(p["radiance"], _power(point.data) / (4 * math.pi ** 2 * 0.01), rtol=1e-5)
    assert s["spot_size"] == pytest.approx(math.radians(50.0)) and s["spot_blend"] == pytest.approx(0.3)
    assert s["radiance"] is None  # radius 0: a point
    assert (a["shape"], a["size"], a["size_y"]) == ("RECTANGLE", pytest.approx(0.6), pytest.approx(0.3))
    assert a["spread"] == pytest.approx(math.radians(100.0)) and a["area"] == pytest.approx(0.18)
    np.testing.assert_allclose(a["radiance"], _power(area.data) / (math.pi * 0.18), rtol=1e-5)
    assert a["intensity"] is None and a["radius"] is None


def test_without_the_transfer_the_lamps_still_leave_as_lights(scene, lit, tmp_path):
    _, (point, spot, _) = lit
    path = tmp_path / "plain.glb"
    assert bpy.ops.prt.export_gltf(filepath=str(path)) == {"FINISHED"}
    assert set(_khr(Glb(path))) == {point.name, spot.name}


def test_lamps_off_export_no_lights_and_no_lamps(scene, lit, tmp_path):
    obj, _ = lit
    scene.prt.use_lamps = False
    path = tmp_path / "off.glb"
    assert bpy.ops.prt.export_gltf(filepath=str(path), include_transfer=True) == {"FINISHED"}
    glb = Glb(path)
    assert not (glb.gltf.extensions or {}).get("KHR_lights_punctual")
    assert glb.extras(obj.name)["prt"]["lamps"] == []


def _two_lamps(scene, radius, normalize=True):
    point = scenes.lamp(scene, "POINT", (0.0, 0.0, 1.0), energy=50.0, shadow_soft_size=radius)
    spot = scenes.lamp(scene, "SPOT", (2.0, 0.0, 1.0), energy=50.0, shadow_soft_size=radius,
                       spot_size=math.radians(60.0), spot_blend=0.4)
    for lamp in (point, spot):
        if not normalize:
            lamp.data.normalize = False
    return point, spot


def _intensities_are_ours(scene, khr, lamps):
    """Each KHR light's colour x intensity is 683 x our punctual intensity of its lamp."""
    addon = sys.modules[MODULE]
    ours = {lamp.name: lamp for lamp in addon.operators.data.lamp_light.scene_lamps(scene)}
    for obj in lamps:
        _, light = khr[obj.name]
        intensity = addon.prt.gltf.punctual_intensity(ours[obj.name])
        np.testing.assert_allclose(np.array(light["color"]) * light["intensity"], LUMENS_PER_WATT * intensity,
                                   rtol=1e-5)


@pytest.mark.parametrize("radius", [0.0, 0.5])
def test_blenders_exporter_converts_a_lamps_watts_as_we_do(scene, tmp_path, radius):
    """Blender's own exporter, no PRT: a point or spot lamp's intensity is 683 x our
    punctual intensity P / (4 pi), what the lamp shows from afar, whatever its radius; a
    spot's inner cone is (size / 2)(1 - blend), an angle, where Cycles' blend is in the
    cosine: 5.13 degrees apart at 60 degrees and blend 0.4 (PRT's export moves it)."""
    point, spot = _two_lamps(scene, radius)
    scenes.select_only(point, spot)
    path = tmp_path / "raw.glb"
    assert bpy.ops.export_scene.gltf(filepath=str(path), export_format="GLB", use_selection=True,
                                     export_lights=True) == {"FINISHED"}
    khr = _khr(Glb(path))
    _intensities_are_ours(scene, khr, (point, spot))
    half = math.radians(30.0)
    inner = khr[spot.name][1]["spot"]["innerConeAngle"]
    assert inner == pytest.approx(half * (1 - 0.4), rel=1e-6)  # the blend taken in the angle
    cycles_inner = math.acos(math.cos(half) + (1 - math.cos(half)) * 0.4)  # where Cycles' smoothstep reaches 1
    assert math.degrees(cycles_inner - inner) == pytest.approx(5.13, abs=0.01)


@pytest.mark.skipif(not NEW_LIGHTS, reason="Blender 4.2 has no Normalize: its lamps are always normalized")
@pytest.mark.parametrize("radius", [0.0, 0.5])
def test_an_unnormalized_lamp_leaves_with_cycles_light(scene, tmp_path, radius):
    """Normalize off: Blender 5.0's exporter fails on it (Light.area's keyword); PRT's
    export writes the normalized lamp of the same light from afar, 683 x P / pi at
    radius 0, 683 x P r^2 at radius r."""
    scenes.uniform_world(scene, (0.05, 0.05, 0.05))
    obj = _grid(cuts=2)
    point, spot = _two_lamps(scene, radius, normalize=False)
    scenes.select_only(obj)
    assert bpy.ops.prt.bake(order=2, effects="UNSHADOWED") == {"FINISHED"}
    path = tmp_path / "unnormalized.glb"
    assert bpy.ops.prt.export_gltf(filepath=str(path)) == {"FINISHED"}
    _intensities_are_ours(scene, _khr(Glb(path)), (point, spot))
    assert not point.data.normalize and not spot.data.normalize


@pytest.mark.skipif(not NEW_LIGHTS, reason="Blender 4.2 has no lamp Temperature")
def test_a_sun_lamp_with_a_temperature_leaves_with_cycles_light(scene, tmp_path):
    """A Sun lamp with Temperature on: Blender 5.0's exporter fails on it, so the export
    writes its Temperature in its colour (and the rest in the energy) for the exporter,
    then puts the Light back: the KHR directional light's colour x intensity is 683 x
    colour x temperature colour x strength, as Cycles lights with it."""
    scenes.uniform_world(scene, (0.05, 0.05, 0.05))
    obj = _grid(cuts=2)
    sun = scenes.sun_lamp(scene, (0.3, -0.2, 1.0), 4.0, color=(1.0, 0.9, 0.8))
    sun.data.use_temperature, sun.data.temperature = True, 3500.0
    before = _settings(sun.data)
    scenes.select_only(obj)
    assert bpy.ops.prt.bake(order=2, effects="UNSHADOWED") == {"FINISHED"}
    path = tmp_path / "warm_sun.glb"
    assert bpy.ops.prt.export_gltf(filepath=str(path)) == {"FINISHED"}
    node, light = _khr(Glb(path))[sun.name]
    want = LUMENS_PER_WATT * _power(sun.data)
    np.testing.assert_allclose(np.array(light["color"]) * light["intensity"], want, rtol=1e-5)
    assert _settings(sun.data) == before
    (report,) = validate(path)
    assert report["errors"] == 0, report["messages"]


def test_the_lamps_measured_bounce_leaves_in_an_attribute_and_the_mesh_keeps_none(scene, tmp_path):
    """Baked with a bounce, the lamps' bounced light is what the bake measured through its
    own bounce paths: the export writes it per vertex (lamp_bounce_attribute, VEC3, before
    the gain) and takes its temporary attribute away again; the viewer adds it
    (tests/blender/test_viewer_lamps.py holds its colours to Blender's)."""
    scenes.uniform_world(scene, (0.0, 0.0, 0.0))
    obj = _grid(cuts=8)
    bpy.ops.mesh.primitive_cube_add(size=1.0, location=(0.0, 0.0, 0.5))
    cube = bpy.context.active_object
    scenes.white_diffuse(cube, (0.8, 0.8, 0.8))
    scenes.lamp(scene, "POINT", (1.2, -0.8, 1.5), energy=80.0, shadow_soft_size=0.0)
    scenes.select_only(obj, cube)
    assert bpy.ops.prt.bake(order=3, effects="INTERREFLECTED", bounces=1, rays=64) == {"FINISHED"}
    path = tmp_path / "bounce.glb"
    assert bpy.ops.prt.export_gltf(filepath=str(path), include_transfer=True) == {"FINISHED"}
    prt = Glb(path).extras(obj.name)["prt"]
    assert prt["lamp_bounce_attribute"] == "_PRT_LAMP_BOUNCE"
    assert obj.data.attributes.get("_prt_lamp_bounce") is None
    glb = Glb(path)
    bounced = glb.attribute(obj.name, "_PRT_LAMP_BOUNCE")
    assert bounced.shape[1] == 3 and bounced.min() >= 0.0 and bounced.max() > 0.0  # the cube lights the floor
    (report,) = validate(path)
    assert report["errors"] == 0, report["messages"]
