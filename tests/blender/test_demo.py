"""The README's first command stays true: `make demo` (tests/scripts/demo.py, run here
in a subprocess as `make demo` runs it, small and fast) writes

- demo.blend, which reopens in a fresh Blender, with the built extension installed
  there, holding a fresh bake: the record matches the mesh, the Relight operator calls
  nothing stale and gives back the colours stored;
- demo.glb, which the Khronos validator passes and which relights from the file alone
  (tests/gltf/relight.mjs) to Blender's colours, at the exported turn and another;
- demo.png, a picture of Suzanne's baked colours: the size asked for, the object in
  frame, shadowed and lit parts.

The demo runs once per module, and the fresh Blender once; the tests read their outputs."""

import json
import os
import pathlib
import re
import subprocess
import sys
from typing import NamedTuple

import matplotlib.image
import numpy as np
import pytest
from scipy.spatial import cKDTree

from gltf_readers import Glb, browser_viewer, matched, node_relight, not_blank, to_blender, validate
from installed import MODULE, ROOT, zip_path

SUBDIVISIONS, SAMPLES, RESOLUTION = 1, 2, 96
ORDER = 5  # demo.py's default --order
TURN = 1.2  # radians about Z: a relight other than the exported one

# Run in a fresh Blender: install the built extension (as a user would), open demo.blend,
# write what the tests read. argv: blend, zip, output folder, samples, resolution, turn,
# the extension's module (demo.py is found through PYTHONPATH).
REOPEN = r"""
import json, os, pathlib, re, sys
import bpy
import numpy as np

blend, zip_file, out = sys.argv[1], sys.argv[2], pathlib.Path(sys.argv[3])
samples, resolution, turn = int(sys.argv[4]), int(sys.argv[5]), float(sys.argv[6])
module = sys.argv[7]
assert bpy.ops.extensions.package_install_files(filepath=zip_file, repo="user_default",
                                                enable_on_install=True) == {"FINISHED"}
package = sys.modules[module]
bpy.ops.wm.open_mainfile(filepath=blend)
scene = bpy.context.scene
obj = bpy.data.objects["Suzanne"]
mesh, rec = obj.data, obj.data.prt
count = len(mesh.vertices)

def relight():
    try:
        return sorted(bpy.ops.prt.relight())
    except RuntimeError as err:  # an operator that reports an error raises it
        return [str(err)]

def colours():
    c = np.empty(count * 4, np.float32)
    mesh.color_attributes["PRT"].data.foreach_get("color", c)
    return c.reshape(-1, 4)[:, :3].copy()

prt = {a.name: a for a in mesh.attributes if re.fullmatch(r"_prt_\d{3}", a.name)}
width = 1 if rec.channels == 1 else 3
transfer = np.full((count, len(prt), width), np.nan, np.float32)
for j, name in enumerate(sorted(prt)):
    buf = np.empty(count * width, np.float32)
    prt[name].data.foreach_get("value" if width == 1 else "vector", buf)
    transfer[:, j] = buf.reshape(-1, width)
positions = np.empty(count * 3, np.float32)
mesh.vertices.foreach_get("co", positions)
import scenes  # tests/blender, on PYTHONPATH: an independent BVH for the bright lights' shadows

def clear():
    lights = package.operators.data.lighting.scene_light(scene, rec.order).lights
    return scenes.unshadowed(obj, [light.direction for light in lights])

stored = colours()
relight_result = relight()
relit = colours()
clear_stored = clear()
scene.prt.rotation = (0.0, 0.0, turn)  # relights live; the operator again, to be sure
turned_result = relight()
turned = colours()
clear_turned = clear()
np.savez(out / "reopened.npz", positions=positions.reshape(-1, 3), stored=stored, relit=relit,
         turned=turned, transfer=transfer, clear_stored=clear_stored, clear_turned=clear_turned)
(out / "reopened.json").write_text(json.dumps({
    "is_baked": rec.is_baked, "order": rec.order, "channels": rec.channels, "bounces": rec.bounces,
    "vertex_count": rec.vertex_count, "vertices": count,
    "geometry_hash": rec.geometry_hash, "hash_now": package.operators.data.mesh_io.geometry_hash(mesh),
    "stale": str(package.operators.data.baked.stale_problem(obj) or ""),
    "attributes": {a.name: [a.domain, a.data_type] for a in mesh.attributes if a.name.startswith("_prt_")},
    "relight": relight_result, "turned": turned_result}))

# The background alone, through demo.py's own camera and settings: where demo.png differs
# from it is the object.
import demo  # tests/scripts, on PYTHONPATH
obj.hide_render = True
demo.render(scene, out / "background.png", samples, resolution)
"""


class Demo(NamedTuple):
    folder: pathlib.Path  # demo.blend, demo.glb, demo.png
    stdout: str


class Reopened(NamedTuple):
    record: dict  # demo.blend's bake record and what the fresh Blender made of it
    arrays: dict  # positions, colours (stored, relit, turned), transfer (V, n2, C)
    stdout: str  # the fresh Blender's, reports included
    folder: pathlib.Path  # background.png


@pytest.fixture(scope="module")
def demo(tmp_path_factory) -> Demo:
    out = tmp_path_factory.mktemp("demo")
    cmd = [sys.executable, str(ROOT / "tests/scripts/demo.py"), "--output", str(out),
           "--subdivisions", str(SUBDIVISIONS), "--samples", str(SAMPLES), "--resolution", str(RESOLUTION)]
    run = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    if run.returncode != 0:
        pytest.fail(f"the demo failed ({run.returncode}):\n{run.stdout[-2000:]}\n{run.stderr[-2000:]}")
    return Demo(out, run.stdout)


@pytest.fixture(scope="module")
def reopened(demo, tmp_path_factory) -> Reopened:
    try:
        zip_file = zip_path()
    except RuntimeError as err:
        pytest.fail(str(err))
    home = tmp_path_factory.mktemp("home")  # its own user folder: the install touches no other
    here = tmp_path_factory.mktemp("reopened")
    cmd = [sys.executable, "-c", REOPEN, str(demo.folder / "demo.blend"), str(zip_file), str(here),
           str(SAMPLES), str(RESOLUTION), str(TURN), MODULE]
    helpers = os.pathsep.join(str(ROOT / "tests" / d) for d in ("scripts", "blender"))  # demo.py, scenes.py
    env = dict(os.environ, HOME=str(home), PYTHONPATH=helpers)
    run = subprocess.run(cmd, capture_output=True, text=True, timeout=600, env=env)
    if run.returncode != 0:
        pytest.fail(f"reopening demo.blend failed ({run.returncode}):\n{run.stdout[-2000:]}\n{run.stderr[-2000:]}")
    return Reopened(json.loads((here / "reopened.json").read_text()), dict(np.load(here / "reopened.npz")), run.stdout,
                    here)


# ---------------------------------------------------------------- the run

def test_demo_says_what_it_did_and_writes_three_files(demo):
    assert "bake PRT" in demo.stdout and "done in" in demo.stdout
    for name in ("demo.blend", "demo.glb", "demo.png"):
        assert (demo.folder / name).stat().st_size > 0, name


# ---------------------------------------------------------------- demo.blend

def test_blend_reopens_with_a_fresh_bake(demo, reopened):
    record, arrays = reopened.record, reopened.arrays
    printed = int(re.search(r"bake PRT \(([\d,]+) vertices\)", demo.stdout).group(1).replace(",", ""))
    assert record["is_baked"] and record["order"] == ORDER
    assert record["vertex_count"] == record["vertices"] == printed
    assert record["geometry_hash"] and record["hash_now"] == record["geometry_hash"]
    assert record["stale"] == ""
    assert record["relight"] == record["turned"] == ["FINISHED"]
    assert "re-bake" not in reopened.stdout, reopened.stdout[-2000:]  # every stale report says it
    assert "Relit 1 object(s): Suzanne" in reopened.stdout
    # The Relight operator recomputes the colours from the stored transfer: those stored.
    np.testing.assert_allclose(arrays["relit"], arrays["stored"], rtol=1e-6, atol=1e-6 * np.abs(arrays["stored"]).max())
    assert np.abs(arrays["turned"] - arrays["stored"]).max() > 0.05  # ... and would show a change


def test_blend_holds_every_transfer_coefficient(reopened):
    record, arrays = reopened.record, reopened.arrays
    kind = "FLOAT" if record["channels"] == 1 else "FLOAT_VECTOR"
    want = {f"_prt_{j:03d}": ["POINT", kind] for j in range(ORDER ** 2)} | {
        "_prt_albedo": ["POINT", "FLOAT_VECTOR"], "_prt_normal": ["POINT", "FLOAT_VECTOR"]}
    if record["bounces"]:  # the part of the transfer bounces added: the bright lights' bounced light
        want |= {f"_prt_b{j:03d}": ["POINT", kind] for j in range(ORDER ** 2)}
    assert record["attributes"] == want
    transfer = arrays["transfer"]
    assert transfer.shape[:2] == (record["vertices"], ORDER ** 2)
    assert np.isfinite(transfer).all() and np.isfinite(arrays["stored"]).all()


# ---------------------------------------------------------------- demo.glb

def test_glb_is_valid_and_carries_the_transfer(demo):
    (report,) = validate(demo.folder / "demo.glb")
    assert report["errors"] == 0, report["messages"]
    glb = Glb(demo.folder / "demo.glb")
    prt = glb.extras("Suzanne")["prt"]
    bounced = {f"_PRT_B{j:03d}" for j in range(ORDER ** 2)} if prt["bounce_attributes"] else set()
    transfer = {f"_PRT_{j:03d}" for j in range(ORDER ** 2)}
    assert glb.custom_attributes("Suzanne") == transfer | {"_PRT_ALBEDO", "_PRT_NORMAL"} | bounced
    assert prt["format"] == "prt-bake" and prt["version"] == 3 and prt["order"] == ORDER
    assert len(prt["light"]["local"]) == ORDER ** 2
    assert prt["lights"], "forest.exr's sun is taken out of the SH"
    assert glb.gltf.extensions["KHR_lights_punctual"]["lights"][0]["type"] == "directional"


def test_glb_relights_from_the_file_alone_as_blender_does(demo, reopened, tmp_path):
    """COLOR_0 is Blender's colours clamped; the Node relight of the file at the exported
    turn gives COLOR_0 back, and at another turn Blender's own relight at that turn."""
    arrays = reopened.arrays
    path = demo.folder / "demo.glb"
    glb = Glb(path)
    blender_positions = arrays["positions"].astype(np.float64)
    pos, color0 = to_blender(glb.attribute("Suzanne", "POSITION")), glb.attribute("Suzanne", "COLOR_0")
    expected = matched(pos, color0[:, :3], blender_positions, np.clip(arrays["stored"], 0.0, 1.0))
    assert np.abs(color0[:, :3] - expected).max() <= 1.0 / 255.0
    # demo.py's exposure puts the brightest 1 % of the colours at 0.9: the file keeps its highlights.
    assert np.mean(arrays["stored"] > 1.0) < 0.01 and 0.8 < np.percentile(arrays["stored"].max(axis=1), 99) < 1.0

    rotation = glb.extras("Suzanne")["prt"]["light"]["rotation_euler_xyz"]
    assert rotation[:2] == [0.0, 0.0]  # the Node reader turns about Z only
    # The file's relight has no shadows of its own (a runtime's shadow maps add them):
    # compare where Blender's own BVH says nothing hides the bright lights.
    turns = ((rotation[2], "stored", arrays["clear_stored"]), (TURN, "turned", arrays["clear_turned"]))
    for angle, key, clear in turns:
        node_pos, _, relit = node_relight(path, angle, tmp_path)["Suzanne"]
        blender = arrays[key].astype(np.float64)
        expected = matched(to_blender(node_pos), relit, blender_positions, blender)
        near = cKDTree(blender_positions).query_ball_point(to_blender(node_pos), 1e-6)
        clear_here = np.array([bool(clear[list(i)].all()) for i in near])
        agree = np.all(np.abs(relit - expected) <= 1e-4 * np.abs(expected) + 1e-4 * np.abs(blender).mean(), axis=1)
        assert 0.3 < clear_here.mean() and agree[clear_here].mean() > 0.99, (angle, agree[clear_here].mean())
        assert agree[~clear_here].mean() < 0.9  # where a light is hidden, the shadowless file is brighter
    other_way = node_relight(path, -TURN, tmp_path)["Suzanne"][2]
    assert np.abs(other_way - expected).max() > 0.02  # the comparison can fail


def test_the_browser_viewer_relights_the_demo_as_blender_does(demo, reopened, tmp_path):
    """demo.glb in the browser viewer at TURN: its bright lights become three.js lights;
    the page's colours plus each light's direct light (albedo / pi * E * max(n . l, 0),
    which three.js draws with its shadow maps) are Blender's relight at TURN wherever
    Blender's own BVH says nothing hides the lights."""
    path = demo.folder / "demo.glb"
    job = {"loads": [{"file": path, "angles": [TURN], "screenshot": tmp_path / "viewer.png"}]}
    (load,) = browser_viewer(job, tmp_path)["loads"]
    assert load["errors"] == [] and "error" not in load and load["message"] == "", load
    glb = Glb(path)
    prt = glb.extras("Suzanne")["prt"]
    (lights,) = load["lights"]
    assert load["info"]["version"] == 3 and len(lights) == len(prt["lights"]) >= 1
    (mesh,) = load["meshes"]
    page = np.array(mesh["colors"][0]).reshape(-1, 3)
    # Suzanne is not turned: its frame is the world's, in which the lights' directions are.
    normals = glb.attribute("Suzanne", prt["normal_attribute"].upper())
    albedo = glb.attribute("Suzanne", prt["albedo_attribute"].upper())
    direct = sum(albedo / np.pi * np.maximum(normals @ np.array(light["direction"]), 0.0)[:, None]
                 * np.array(light["irradiance"]) for light in lights)
    blender = reopened.arrays["turned"].astype(np.float64) / 2.0 ** prt["exposure"]
    blender_positions = reopened.arrays["positions"].astype(np.float64)
    local = to_blender(np.array(mesh["positions"]).reshape(-1, 3))
    expected = matched(local, page + direct, blender_positions, blender)
    near = cKDTree(blender_positions).query_ball_point(local, 1e-6)
    clear = reopened.arrays["clear_turned"]
    clear_here = np.array([bool(clear[list(i)].all()) for i in near])
    agree = np.all(np.abs(page + direct - expected) <= 1e-4 * np.abs(expected) + 1e-4 * np.abs(blender).mean(),
                   axis=1)
    assert 0.3 < clear_here.mean() and agree[clear_here].mean() > 0.99, agree[clear_here].mean()
    assert agree[~clear_here].mean() < 0.9  # where Blender's BVH hides a light, the page's sum is brighter
    assert not_blank(tmp_path / "viewer.png")


# ---------------------------------------------------------------- demo.png

def _interior(mask):
    """Pixels of ``mask`` whose four neighbours are in it too: no edge blends with the sky."""
    inner = mask.copy()
    inner[1:] &= mask[:-1]
    inner[:-1] &= mask[1:]
    inner[:, 1:] &= mask[:, :-1]
    inner[:, :-1] &= mask[:, 1:]
    inner[[0, -1]] = False
    inner[:, [0, -1]] = False
    return inner


def test_picture_shows_the_object_shaded(demo, reopened):
    """Where demo.png differs from the background alone (rendered by the fresh Blender
    through demo.py's own camera) is the object: a fair part of the frame, with a real
    spread of brightness over it and many colours."""
    path = demo.folder / "demo.png"
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    picture = matplotlib.image.imread(path)[:, :, :3]  # float in [0, 1], display-encoded
    background = matplotlib.image.imread(reopened.folder / "background.png")[:, :, :3]
    assert picture.shape == (RESOLUTION * 3 // 4, RESOLUTION, 3)
    assert background.shape == picture.shape
    obj = np.abs(picture - background).max(axis=2) > 2.0 / 255.0
    assert 0.05 < obj.mean() < 0.6, f"the object covers {obj.mean():.1%} of the frame"
    inner = _interior(obj)
    assert inner.sum() > 100
    luminance = picture[inner] @ np.array([0.2126, 0.7152, 0.0722])
    low, high = np.percentile(luminance, [5, 95])
    assert high - low > 0.25, f"the object's luminance spans only {low:.3f} to {high:.3f}: its shading hardly shows"
    assert high < 0.97 and np.mean(luminance > 0.99) < 0.01, f"the object is washed out: 95th percentile {high:.3f}"
    colours = np.unique(np.round(picture[inner] * 255).astype(np.uint8), axis=0)
    assert len(colours) > 50, f"the object shows only {len(colours)} colours"
