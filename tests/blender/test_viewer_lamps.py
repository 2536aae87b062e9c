"""Point and Spot lamps in the browser viewer (viewer/, headless Chromium through
tests/gltf/viewer.mjs): each is a three.js light with a shadow map, and the page's colours
(the transfer relit, the lamps' bounced light) plus three.js's direct light from that
light (albedo / pi * intensity * cos / d^2, a spot's smoothstep between its cone's
cosines: three.js's own formulas, with the page's own light settings) equal Blender's
colours where nothing hides the lamp. An Area lamp, which the page cannot draw, is named
on the page."""

import math

import bpy
import numpy as np
import pytest

import scenes
from gltf_readers import browser_viewer, matched, not_blank, to_blender

ALBEDO = 0.8


def _grid(location, rotation=(0.0, 0.0, 0.0), size=4.0, cuts=16, name="Floor"):
    bpy.ops.mesh.primitive_grid_add(x_subdivisions=cuts, y_subdivisions=cuts, size=size, location=location,
                                    rotation=rotation)
    obj = bpy.context.active_object
    obj.name = name
    scenes.white_diffuse(obj, (ALBEDO,) * 3)
    return obj


def build_point(scene):
    """A floor and a wall facing a point lamp in the corner's open side, baked together
    with a bounce: the wall lights the floor (the lamp's bounced light), nothing hides
    the lamp from either."""
    floor = _grid((0.0, -0.5, 0.0))
    wall = _grid((0.0, 1.5, 2.0), rotation=(math.pi / 2, 0.0, 0.0), name="Wall")  # facing -Y, toward the lamp
    scenes.lamp(scene, "POINT", (0.3, 0.5, 1.2), energy=150.0, color=(1.0, 0.85, 0.7), shadow_soft_size=0.0)
    scenes.select_only(floor, wall)
    assert bpy.ops.prt.bake(order=3, effects="INTERREFLECTED", bounces=1, rays=64) == {"FINISHED"}
    return [floor, wall]


def build_spot(scene):
    """A floor under a tilted spot whose cone's edge, blended, falls on it."""
    floor = _grid((0.0, 0.0, 0.0), cuts=24)
    scenes.lamp(scene, "SPOT", (0.2, -0.3, 2.0), target=(0.4, 0.0, 0.0), energy=300.0, color=(0.7, 0.85, 1.0),
                shadow_soft_size=0.0, spot_size=math.radians(60.0), spot_blend=0.3)
    scenes.select_only(floor)
    assert bpy.ops.prt.bake(order=3, effects="SHADOWED", rays=16) == {"FINISHED"}
    return [floor]


def build_area(scene):
    floor = _grid((0.0, 0.0, 0.0), cuts=2)
    scenes.lamp(scene, "AREA", (0.0, 0.0, 1.0), energy=50.0, size=0.5)
    scenes.select_only(floor)
    assert bpy.ops.prt.bake(order=2, effects="UNSHADOWED") == {"FINISHED"}
    return [floor]


BUILDERS = {"point": build_point, "spot": build_spot, "area": build_area}


def _world(obj):
    """(V, 3) world positions and (V, 3) unit world normals of ``obj``'s vertices."""
    m = np.array(obj.matrix_world, dtype=np.float64)
    normals = np.array([v.normal for v in obj.data.vertices], dtype=np.float64) @ np.linalg.inv(m[:3, :3])
    return scenes.positions(obj.data) @ m[:3, :3].T + m[:3, 3], normals / np.linalg.norm(normals, axis=1)[:, None]


def _smoothstep(low, high, x):
    t = np.clip((x - low) / (high - low), 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def three_direct(lamp, points, normals):
    """(V, 3) three.js's direct light from the page's ``lamp`` (its info: glTF axes) at
    Blender world ``points`` with ``normals``, as its MeshLambertMaterial makes it:
    albedo / pi * color * intensity * cos * 1 / max(d^2, 0.01) (decay 2, no cut-off) * the
    spot's smoothstep(cos(angle), cos(angle (1 - penumbra)), cos)."""
    assert lamp["decay"] == 2 and lamp["distance"] == 0
    w = to_blender(np.array(lamp["position"]))[None, :] - points
    d2 = np.einsum("vk,vk->v", w, w)
    w /= np.sqrt(d2)[:, None]
    scale = np.maximum(np.einsum("vk,vk->v", normals, w), 0.0) / np.maximum(d2, 0.01)
    if lamp["type"] == "SpotLight":
        toward = to_blender(np.array(lamp["toward"]))
        scale *= _smoothstep(math.cos(lamp["angle"]), math.cos(lamp["angle"] * (1 - lamp["penumbra"])), -w @ toward)
    return ALBEDO / math.pi * scale[:, None] * np.array(lamp["color"]) * lamp["intensity"]


@pytest.fixture(scope="module")
def viewed(addon, tmp_path_factory):
    folder = tmp_path_factory.mktemp("viewer-lamps")
    cases = {}
    for name, build in BUILDERS.items():
        bpy.ops.wm.read_homefile(use_empty=True)
        scene = bpy.context.scene
        scenes.uniform_world(scene, (0.05, 0.05, 0.05))
        objects = build(scene)
        scenes.select_only(*objects)
        path = folder / f"{name}.glb"
        assert bpy.ops.prt.export_gltf(filepath=str(path), include_transfer=True) == {"FINISHED"}
        cases[name] = {"path": path, "objects": {o.name: {"positions": scenes.positions(o.data),
                                                          "world": _world(o), "colors": scenes.colors(o.data)}
                                                for o in objects}}
    loads = [{"file": c["path"], "angles": [0.0], "screenshot": folder / f"{n}.png"} for n, c in cases.items()]
    report = browser_viewer({"loads": loads}, folder)
    return {"cases": cases, "report": dict(zip(cases, report["loads"], strict=True)), "folder": folder}


@pytest.mark.parametrize("case, kind", [("point", "PointLight"), ("spot", "SpotLight")])
def test_the_lamp_is_a_three_js_light_with_a_shadow_map(viewed, case, kind):
    load = viewed["report"][case]
    assert load["errors"] == [] and "error" not in load and load["message"] == "", (load.get("error"), load)
    (lamp,) = load["info"]["lamps"]
    assert lamp["type"] == kind and lamp["castShadow"] and min(lamp["shadowMap"]) >= 512
    assert load["info"]["unshown"] == []
    assert not_blank(viewed["folder"] / f"{case}.png")


@pytest.mark.parametrize("case", ["point", "spot"])
def test_the_pages_colours_and_its_lamps_light_are_blenders(viewed, case):
    """Per vertex, the page's colours (before exposure: the scene's is 0) plus three.js's
    direct light from the page's lamp equal Blender's colours within the sun test's
    1e-3 (relative, and of the mean); the lamp's light is most of it."""
    load, expected = viewed["report"][case], viewed["cases"][case]
    (lamp,) = load["info"]["lamps"]
    for name, blender in expected["objects"].items():
        (mesh,) = [m for m in load["meshes"] if m["name"] == name]
        direct = three_direct(lamp, *blender["world"])
        page = np.array(mesh["colors"][0]).reshape(-1, 3)
        want = matched(to_blender(np.array(mesh["positions"]).reshape(-1, 3)), page, blender["positions"],
                       blender["colors"] - direct)
        error = np.abs(page - want).max() / np.abs(blender["colors"]).mean()
        print(f"{case} {name}: max |page + three.js's lamp - Blender| = {error:.2e} of Blender's mean")
        np.testing.assert_allclose(page, want, rtol=1e-3, atol=1e-3 * np.abs(blender["colors"]).mean())
        assert direct.max() > 2.0 * page.max() and direct.mean() > 0.5 * blender["colors"].mean()


def test_the_wall_lights_the_floor_through_the_bounce(viewed):
    """The point case's bounced light is the page's own: the floor near the wall gets
    more than the World through the transfer gives it (the uniform 0.05 x albedo)."""
    load = viewed["report"]["point"]
    (floor,) = [m for m in load["meshes"] if m["name"] == "Floor"]
    page = np.array(floor["colors"][0]).reshape(-1, 3)
    assert page.max() > 3.0 * 0.05 * ALBEDO


def test_an_area_lamp_is_named_as_not_shown(viewed):
    load = viewed["report"]["area"]
    assert load["errors"] == [] and "error" not in load
    assert load["info"]["unshown"] == ["Area"] and load["info"]["lamps"] == []
    assert "Area lamp(s) Area: their light is in the file's COLOR_0" in load["message"]
