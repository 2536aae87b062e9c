"""The browser viewer (viewer/) in headless Chromium (tests/gltf/viewer.mjs): files that
bpy.ops.prt.export_gltf wrote load, and each mesh's relit colours at a turn of the
environment are Blender's own relight at that turn (matched by position, as the Node
test does); bright lights arrive as three.js lights where Blender has them; bad files
get a message on the page. One browser run serves the whole module."""

import json
import math
import shutil
import subprocess
import sys

import bpy
import numpy as np
import pytest
from matplotlib import image as mpimg

import scenes
from gltf_readers import VIEWER_DIR, browser_viewer, matched, node, not_blank, to_blender
from installed import MODULE

EXPOSURE = 1.0  # the viewer's colours are before exposure: Blender's divided by 2^exposure
TURN = 0.3  # Scene.prt.rotation's Z at export time
ANGLES = (1.2, -2.0)
OPPOSITE = -ANGLES[0]  # compared with Blender at +ANGLES[0]: must not agree


def _bake(objects, **settings):
    scenes.select_only(*objects)
    assert bpy.ops.prt.bake(**settings) == {"FINISHED"}


def _forest(scene):
    scenes.world_with_hdri(scene, "forest", rotation=(0.0, 0.0, 0.5))
    scene.prt.light_extraction = "NONE"  # the SH path alone: the lights case has its own


def build_suzanne(scene):
    """Grey transfer, the object turned about Z."""
    _forest(scene)
    obj = scenes.suzanne(levels=1, rotation=(0.0, 0.0, 0.4))
    _bake([obj], order=4, effects="SHADOWED", rays=32)
    return [obj], (0.0, 0.0)


def build_group(scene):
    """Two objects baked together; the sphere's coloured albedo makes its transfer RGB."""
    _forest(scene)
    monkey = scenes.suzanne(levels=0)
    ball = scenes.smooth_sphere(segments=24, rings=12, location=(1.8, 0.4, 0.1), rotation=(0.0, 0.0, 1.1))
    scenes.white_diffuse(ball, (0.9, 0.5, 0.2))
    _bake([monkey, ball], order=4, effects="SHADOWED", rays=32)
    return [monkey, ball], (0.0, 0.0)


def build_tilted(scene):
    """Order 5, an object turned about all three axes and an environment tilted in X and Y
    as well as turned: the frames a turntable reader would get wrong."""
    _forest(scene)
    obj = scenes.suzanne(levels=0, rotation=(0.3, 0.5, 0.7))
    _bake([obj], order=5, effects="SHADOWED", rays=32)
    return [obj], (0.2, -0.1)


def build_orders(scene):
    """Two objects baked apart, at orders 3 and 5, in one file: each relights at its own."""
    _forest(scene)
    monkey = scenes.suzanne(levels=0)
    _bake([monkey], order=3, effects="SHADOWED", rays=32)
    ball = scenes.smooth_sphere(segments=24, rings=12, location=(2.0, 0.0, 0.0))
    _bake([ball], order=5, effects="UNSHADOWED")
    return [monkey, ball], (0.0, 0.0)


def build_linked(scene):
    """A linked duplicate, turned another way: two glTF nodes share one mesh, and each
    relights in its own frame. Blender lights a shared mesh for one user, so after the
    export the twin gets a copy of the mesh and Blender's relight of it is the reference."""
    _forest(scene)
    first = scenes.suzanne(levels=0, rotation=(0.0, 0.0, 0.4))
    _bake([first], order=4, effects="SHADOWED", rays=32)
    twin = first.copy()
    twin.name = "Twin"
    scene.collection.objects.link(twin)
    twin.location, twin.rotation_euler = (2.5, 0.0, 0.0), (0.0, 0.3, 1.4)
    return [first, twin], (0.0, 0.0), lambda: setattr(twin, "data", first.data.copy())


BUILDERS = {"suzanne": build_suzanne, "group": build_group, "tilted": build_tilted, "orders": build_orders,
            "linked": build_linked}


def _blender_colors(scene, objects, tilt, angle):
    """Blender's relight at the turn ``angle``: per object, radiance before exposure."""
    scene.prt.rotation = (*tilt, angle)
    return {o.name: scenes.colors(o.data) / 2.0 ** EXPOSURE for o in objects}


def _export(path, include_transfer=True):
    assert bpy.ops.prt.export_gltf(filepath=str(path), include_transfer=include_transfer) == {"FINISHED"}
    return path


def _sunrise_sphere(scene, folder):
    """A grey sphere under sunrise.exr, its sun taken out as a light; Blender's light
    direction at a turn that puts the sun to the camera's right and one to its left."""
    scenes.world_with_hdri(scene, "sunrise")
    scene.prt.light_extraction = "AUTO"
    obj = scenes.smooth_sphere(segments=48, rings=24, albedo=0.8)
    _bake([obj], order=3, effects="UNSHADOWED")
    scene.prt.exposure = EXPOSURE
    lighting = sys.modules[MODULE].operators.data.lighting
    turns = np.linspace(-math.pi, math.pi, 73)
    x = []
    for a in turns:
        scene.prt.rotation = (0.0, 0.0, a)
        x.append(lighting.scene_light(scene, 3).lights[0].direction[0])
    angles = [float(turns[int(np.argmax(x))]), float(turns[int(np.argmin(x))])]  # sun at +X, then at -X
    expected = []
    for a in angles:
        scene.prt.rotation = (0.0, 0.0, a)
        (light,) = lighting.scene_light(scene, 3).lights
        expected.append({"direction": np.array(light.direction), "irradiance": np.array(light.irradiance),
                         "colors": scenes.colors(obj.data) / 2.0 ** EXPOSURE})
    normals = np.array([v.normal for v in obj.data.vertices], dtype=np.float64)
    path = _export(folder / "sunrise.glb")
    return {"path": path, "angles": angles, "expected": expected, "positions": scenes.positions(obj.data),
            "normals": normals, "albedo": 0.8, "name": obj.name}


def _bad_files(folder, good):
    """Files that must get a message: cut short, a newer format version, not a glTF at all,
    and a glTF without PRT data (shown as three.js shows it)."""
    gltf = sys.modules[MODULE].prt.gltf
    data = good.read_bytes()
    (folder / "truncated.glb").write_bytes(data[: len(data) // 2])
    newer = folder / "newer.glb"
    shutil.copy(good, newer)

    def bump(document):
        for entry in document["nodes"]:
            if "prt" in entry.get("extras", {}):
                entry["extras"]["prt"]["version"] = 99

    gltf.rewrite_glb_json(str(newer), bump)
    (folder / "text.glb").write_text("this is not a glTF file\n")
    return {"truncated": folder / "truncated.glb", "newer": newer, "text": folder / "text.glb"}


@pytest.fixture(scope="module")
def viewed(addon, tmp_path_factory):
    """Every case built, baked and exported, Blender's colours at each turn, and the one
    browser run over all the files."""
    folder = tmp_path_factory.mktemp("viewer")
    cases = {}
    for name, build in BUILDERS.items():
        bpy.ops.wm.read_homefile(use_empty=True)
        scene = bpy.context.scene
        objects, tilt, *after_export = build(scene)
        scene.prt.exposure = EXPOSURE
        scene.prt.rotation = (*tilt, TURN)
        scenes.select_only(*objects)
        path = _export(folder / f"{name}.glb")
        for fix in after_export:
            fix()
        cases[name] = {"path": path, "positions": {o.name: scenes.positions(o.data) for o in objects},
                       "blender": [_blender_colors(scene, objects, tilt, a) for a in ANGLES]}
        if name == "suzanne":
            scene.prt.rotation = (*tilt, TURN)
            scenes.select_only(*objects)
            plain = _export(folder / "plain.glb", include_transfer=False)
    bpy.ops.wm.read_homefile(use_empty=True)
    sunrise = _sunrise_sphere(bpy.context.scene, folder)
    bad = _bad_files(folder, cases["suzanne"]["path"])
    loads = [{"file": c["path"], "angles": [*ANGLES, OPPOSITE], "screenshot": folder / f"{n}.png"}
             for n, c in cases.items()]
    loads.append({"file": sunrise["path"], "angles": sunrise["angles"],
                  "screenshots": [folder / "sun-right.png", folder / "sun-left.png"]})
    loads += [{"file": p, "angles": [], "screenshot": folder / f"{n}.png"} for n, p in bad.items()]
    loads.append({"file": plain, "angles": [], "screenshot": folder / "plain.png"})
    given = cases["suzanne"]["path"]
    loads += [{"file": given, "angles": [ANGLES[0]], "via": "pick", "ui": True},
              {"file": given, "angles": [ANGLES[0]], "via": "drop", "overtaken": True}]
    report = browser_viewer({"loads": loads}, folder)
    names = [*cases, "sunrise", *bad, "plain", "picked", "dropped"]
    return {"cases": cases, "sunrise": sunrise, "report": dict(zip(names, report["loads"], strict=True)),
            "folder": folder, "browser": report["browser"]}


def _mesh(load, name):
    (mesh,) = [m for m in load["meshes"] if m["name"] == name]
    return mesh


# ---------------------------------------------------------------- relit like Blender

@pytest.mark.parametrize("case", sorted(BUILDERS))
def test_the_page_relights_as_blender_does(viewed, case):
    """At each turn, every mesh's vertexColors are Blender's relight at that turn within
    1e-4 relative; the opposite turn does not agree (the comparison can fail)."""
    load, expected = viewed["report"][case], viewed["cases"][case]
    assert load["errors"] == [] and "error" not in load, (load.get("error"), load["errors"])
    assert load["info"]["kernel"] == "wasm-simd"  # Chromium has WebAssembly SIMD
    for name, blender_positions in expected["positions"].items():
        mesh = _mesh(load, name)
        assert mesh["prt"] and mesh["vertices"] >= len(blender_positions)
        local = to_blender(np.array(mesh["positions"]).reshape(-1, 3))
        for k, _angle in enumerate(ANGLES):
            page = np.array(mesh["colors"][k]).reshape(-1, 3)
            blender = expected["blender"][k][name]
            want = matched(local, page, blender_positions, blender)
            np.testing.assert_allclose(page, want, rtol=1e-4, atol=1e-4 * np.abs(blender).mean())
        other_way = np.array(mesh["colors"][len(ANGLES)]).reshape(-1, 3)
        want = matched(local, other_way, blender_positions, expected["blender"][0][name])
        assert np.abs(other_way - want).max() > 0.02


def test_several_objects_and_both_transfer_widths_arrive(viewed):
    """A group bakes one channel count for all its members: RGB with the coloured ball."""
    meshes = {m["name"]: m for m in viewed["report"]["group"]["meshes"]}
    assert set(meshes) == set(viewed["cases"]["group"]["positions"])
    assert {(m["channels"], m["order"]) for m in meshes.values()} == {(3, 4)}
    (grey,) = viewed["report"]["suzanne"]["meshes"]
    assert (grey["channels"], grey["order"]) == (1, 4)
    assert viewed["report"]["tilted"]["meshes"][0]["order"] == 5


@pytest.mark.parametrize("case", sorted(BUILDERS))
def test_each_file_is_pictured(viewed, case):
    assert not_blank(viewed["folder"] / f"{case}.png")


def test_the_relight_is_timed_in_the_page(viewed):
    """info().relightMs is the page's own performance.now() around the relight (the
    speed aim is in tests/bench/viewer_bench.py)."""
    for case in BUILDERS:
        times = [t for m in viewed["report"][case]["meshes"] for t in m["relightMs"]]
        assert all(0.0 <= t < 1000.0 for t in times)
        print(f"{case}: relight {np.median(times):.2f} ms in {viewed['browser']}")


def test_a_picked_or_dropped_file_relights_as_one_opened_by_url(viewed):
    by_url = viewed["report"]["suzanne"]["meshes"][0]["colors"][0]
    for how in ("picked", "dropped"):
        load = viewed["report"][how]
        assert load["errors"] == [] and "error" not in load and load["message"] == "", load
        assert load["meshes"][0]["colors"][0] == by_url


def test_of_two_loads_at_once_the_later_is_shown(viewed):
    first, second = viewed["report"]["dropped"]["overtaken"]
    assert first.startswith("rejected: another file was opened") and second == "fulfilled: "


def test_the_controls_turn_the_environment_and_set_the_exposure(viewed):
    """A left-button drag over a quarter of the canvas turns the environment a quarter
    turn; the Turn slider at 90 degrees is pi / 2 (and says so); Exposure at -1.5 is -1.5."""
    ui = viewed["report"]["picked"]["ui"]
    assert ui["dragged"] - ui["before"] == pytest.approx(math.pi / 2, abs=0.02)
    assert ui["slid"] == pytest.approx(math.pi / 2) and ui["shown"] == "90.0°"
    assert ui["exposure"] == -1.5


# ---------------------------------------------------------------- bright lights

def test_an_extracted_sun_is_a_three_js_light_that_turns_with_the_environment(viewed):
    """sunrise.exr's sun: the page's light points where Blender's does at each turn; the
    vertex colours are Blender's without the sun's direct light (three.js draws that,
    with its shadow map): equal facing away from the sun, and short of Blender by
    albedo / pi * E * (n . l) facing it."""
    load, sun = viewed["report"]["sunrise"], viewed["sunrise"]
    assert load["errors"] == [] and "error" not in load, (load.get("error"), load["errors"])
    assert load["info"]["version"] == 3
    mesh = _mesh(load, sun["name"])
    local = to_blender(np.array(mesh["positions"]).reshape(-1, 3))
    for k, expected in enumerate(sun["expected"]):
        (light,) = load["lights"][k]
        np.testing.assert_allclose(light["direction"], expected["direction"], atol=1e-6)
        np.testing.assert_allclose(light["irradiance"], expected["irradiance"], rtol=1e-6)
        page = np.array(mesh["colors"][k]).reshape(-1, 3)
        cosine = sun["normals"] @ expected["direction"]  # the sphere is not turned: local = world
        # radiance, before exposure like the colours
        direct = sun["albedo"] / math.pi * np.maximum(cosine, 0.0)[:, None] * expected["irradiance"]
        sky = matched(local, page, sun["positions"], expected["colors"] - direct)
        np.testing.assert_allclose(page, sky, rtol=1e-3, atol=1e-3 * np.abs(expected["colors"]).mean())
        assert direct.max() > expected["colors"].mean()  # the sun matters here


def test_the_sun_lights_the_side_it_is_on(viewed):
    """In the pictures, the sphere is brighter on the side of the sun: right (+X, the
    front camera's right) at the first turn, left at the second."""
    sides = []
    for png in ("sun-right.png", "sun-left.png"):
        rgb = mpimg.imread(str(viewed["folder"] / png))[:, :, :3].astype(np.float64)
        h, w = rgb.shape[:2]
        band = rgb[h // 2 - 40: h // 2 + 40].mean(axis=(0, 2))  # mean over rows and channels, per column
        sides.append(band[w // 2 + 30: w // 2 + 90].mean() - band[w // 2 - 90: w // 2 - 30].mean())
    assert sides[0] > 0.05 and sides[1] < -0.05, sides


# ---------------------------------------------------------------- bad files

@pytest.mark.parametrize("case, words", [("truncated", "not a glTF file"), ("text", "not a glTF file"),
                                         ("newer", "newer PRT Bake (format version 99)")])
def test_a_bad_file_gets_a_message_on_the_page(viewed, case, words):
    load = viewed["report"][case]
    assert words in load["message"], load["message"]
    assert "error" in load or "newer" in case, load  # the load itself fails, except a readable file
    assert load["errors"] == [], load["errors"]


def test_a_file_without_prt_data_shows_as_three_js_shows_it(viewed):
    load = viewed["report"]["plain"]
    assert "No PRT data" in load["message"] and load["errors"] == []
    assert load["meshes"] and not any(m["prt"] for m in load["meshes"])
    assert not_blank(viewed["folder"] / "plain.png")


# ---------------------------------------------------------------- the relight kernel

def test_the_relight_kernel_sums_as_float64_does(tmp_path):
    """tests/gltf/kernel.mjs: the WebAssembly kernel and the JavaScript loop against a
    float64 sum, grey and RGB, orders 1, 2 and 5, counts around its four-vertex passes."""
    node("kernel.mjs", tmp_path / "kernel.json")
    report = json.loads((tmp_path / "kernel.json").read_text())
    assert report["simd"] and len(report["cases"]) == 54
    for case in report["cases"]:
        assert case["simd"] and case["wasmError"] < 1e-6 and case["jsError"] < 1e-6, case


def test_relight_wasm_is_what_relight_wat_assembles_to():
    run = subprocess.run(["node", str(VIEWER_DIR / "build-wasm.mjs"), "--check"], capture_output=True, text=True,
                         timeout=120)
    assert run.returncode == 0, run.stderr


def test_the_viewers_polar_factor_is_scipys(tmp_path):
    """tests/gltf/frames.mjs: the frame the viewer gives a mesh under shear or unequal
    scale (its node matrix's orthogonal polar factor) is scipy.linalg.polar's."""
    from scipy.linalg import polar
    node("frames.mjs", tmp_path / "frames.json")
    cases = json.loads((tmp_path / "frames.json").read_text())
    assert len(cases) == 50
    for case in cases:
        u, _ = polar(np.array(case["matrix"]))
        np.testing.assert_allclose(case["polar"], u, atol=1e-12)
