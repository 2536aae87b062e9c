"""bpy.ops.prt.export_gltf, checked by readers that share no code with it: the Khronos
validator, pygltflib, a Node.js relight from the file alone, and Blender's importer."""

import math
import os
import sys

import bpy
import numpy as np
import pytest
from scipy.spatial import cKDTree

import gltf_readers
import scenes
from gltf_readers import Glb, matched, model, node_relight, to_blender, validate
from installed import MODULE

EXPOSURE = 1.0  # enough to push the forest's bright side above 1: clamping is exercised
TURN = 0.3  # Scene.prt.rotation about Z at export time


def _bake(*objects, **settings):
    scenes.select_only(*objects)
    assert bpy.ops.prt.bake(**settings) == {"FINISHED"}


def _lit_scene(scene):
    """forest.exr through a World Mapping (so the environment carries a turn of its own),
    then PRT's own turn and exposure on top."""
    scenes.world_with_hdri(scene, "forest", rotation=(0.0, 0.0, 0.5))
    scene.prt.light_extraction = "NONE"  # the SH path alone: test_bright_lights_* add the lights


def _light_after_bake(scene):
    scene.prt.exposure = EXPOSURE
    scene.prt.rotation = (0.0, 0.0, TURN)  # relights live


def build_suzanne(scene):
    _lit_scene(scene)
    obj = scenes.suzanne(levels=1, rotation=(0.0, 0.0, 0.4))
    _bake(obj, order=4, effects="SHADOWED", rays=32)
    return [obj]


def build_bunny(scene):
    _lit_scene(scene)
    bpy.ops.wm.obj_import(filepath=str(model("stanford-bunny")))
    obj = bpy.context.active_object  # the importer turns it 90 degrees about X
    obj.data.shade_smooth()
    _bake(obj, order=3, effects="SHADOWED", rays=16)
    return [obj]


def build_group(scene):
    """Two meshes baked together (they shadow each other); the sphere's coloured albedo
    makes the transfer RGB."""
    _lit_scene(scene)
    monkey = scenes.suzanne(levels=0)
    ball = scenes.smooth_sphere(segments=24, rings=12, location=(1.8, 0.4, 0.1), rotation=(0.0, 0.0, 1.1))
    scenes.white_diffuse(ball, (0.9, 0.5, 0.2))
    _bake(monkey, ball, order=4, effects="SHADOWED", rays=32)
    return [monkey, ball]


BUILDERS = {"suzanne": build_suzanne, "bunny": build_bunny, "group": build_group}


@pytest.fixture(params=sorted(BUILDERS))
def baked(request, scene):
    objects = BUILDERS[request.param](scene)
    _light_after_bake(scene)
    scenes.select_only(*objects)
    return objects


def export(path, **kwargs):
    assert bpy.ops.prt.export_gltf(filepath=str(path), **kwargs) == {"FINISHED"}
    return Glb(path)


positions = scenes.positions


def transfer(mesh) -> np.ndarray:
    """(V, n2, C) float32 from Blender's own ``_prt_`` attributes."""
    rec = mesh.prt
    width = 1 if rec.channels == 1 else 3
    cols = []
    for j in range(rec.order ** 2):
        buf = np.empty(len(mesh.vertices) * width, dtype=np.float32)
        mesh.attributes[f"_prt_{j:03d}"].data.foreach_get("value" if width == 1 else "vector", buf)
        cols.append(buf.reshape(-1, width))
    return np.stack(cols, axis=1)


def file_values(glb, name, attribute):
    return to_blender(glb.attribute(name, "POSITION")), glb.attribute(name, attribute)


# ---------------------------------------------------------------- validity

def test_validator_finds_no_errors_with_and_without_transfer(baked, tmp_path):
    export(tmp_path / "plain.glb")
    export(tmp_path / "transfer.glb", include_transfer=True)
    reports = validate(tmp_path / "plain.glb", tmp_path / "transfer.glb")
    for report in reports:
        assert report["errors"] == 0, report["messages"]


# ---------------------------------------------------------------- COLOR_0

def test_color_0_is_blenders_colours_clamped(baked, tmp_path, capfd):
    glb = export(tmp_path / "out.glb")
    capfd.readouterr()  # (the report is checked below, on a second export)
    clamped = total = 0
    for obj in baked:
        shown = scenes.colors(obj.data)  # what Blender shows: linear, exposure applied, not clamped
        clamped += int(np.count_nonzero((shown > 1.0) | (shown < 0.0)))
        total += shown.size
        pos, color0 = file_values(glb, obj.name, "COLOR_0")
        assert color0.shape[1] == 4 and np.all(color0[:, 3] == 1.0)
        expected = matched(pos, color0[:, :3], positions(obj.data), np.clip(shown, 0.0, 1.0))
        assert np.abs(color0[:, :3] - expected).max() <= 1.0 / 255.0
        assert 0.05 < np.mean(color0[:, :3] == 1.0) < 0.95, "the test needs both clamped and unclamped colours"
    assert bpy.ops.prt.export_gltf(filepath=str(tmp_path / "again.glb")) == {"FINISHED"}
    out = capfd.readouterr().out
    assert f"{clamped:,} of {total:,} colour components clamped" in out
    assert "Without the transfer a viewer shows these colours as baked and cannot relight them" in out
    assert bpy.ops.prt.export_gltf(filepath=str(tmp_path / "again.glb"), include_transfer=True) == {"FINISHED"}
    assert "cannot relight" not in capfd.readouterr().out


def test_exposure_argument_overrides_the_scenes(scene, tmp_path):
    (obj,) = build_suzanne(scene)
    _light_after_bake(scene)
    glb = export(tmp_path / "dark.glb", exposure=EXPOSURE - 2.5)
    pos, color0 = file_values(glb, obj.name, "COLOR_0")
    expected = np.clip(scenes.colors(obj.data) * 2.0 ** -2.5, 0.0, 1.0)
    np.testing.assert_allclose(color0[:, :3], matched(pos, color0[:, :3], positions(obj.data), expected), atol=1 / 255)
    assert color0[:, :3].max() < 1.0  # nothing clamped at this exposure: the scale itself is what is tested


# ---------------------------------------------------------------- transfer

def test_transfer_travels_in_prt_attributes_and_extras(baked, tmp_path):
    glb = export(tmp_path / "t.glb", include_transfer=True)
    for obj in baked:
        rec = obj.data.prt
        n2 = rec.order ** 2
        names = [f"_PRT_{j:03d}" for j in range(n2)]
        assert glb.custom_attributes(obj.name) == set(names) | {"_PRT_ALBEDO", "_PRT_NORMAL"}  # no bounced part
        prt = glb.extras(obj.name)["prt"]
        assert prt["format"] == "prt-bake" and prt["version"] == 3
        assert prt["lights"] == [] and prt["albedo_attribute"] == "_PRT_ALBEDO" and prt["bounce_attributes"] == []
        assert (prt["order"], prt["coefficients"], prt["channels"], prt["attributes"]) == (
            rec.order, n2, rec.channels, names)
        assert math.isclose(prt["exposure"], EXPOSURE) and math.isclose(prt["gain"], 2.0 ** EXPOSURE)
        assert prt["light"]["rotation_euler_xyz"] == pytest.approx([0.0, 0.0, TURN])
        mesh = glb.gltf.meshes[glb.nodes()[obj.name].mesh]
        for name in names:
            acc = glb.gltf.accessors[vars(mesh.primitives[0].attributes)[name]]
            assert acc.componentType == 5126 and acc.type == ("SCALAR" if rec.channels == 1 else "VEC3")
        pos = to_blender(glb.attribute(obj.name, "POSITION"))
        stored = np.stack([glb.attribute(obj.name, n) for n in names], axis=1)  # (G, n2, C)
        blender = transfer(obj.data)
        flat = matched(pos, stored.reshape(len(pos), -1), positions(obj.data), blender.reshape(len(blender), -1))
        np.testing.assert_array_equal(stored.reshape(len(pos), -1), flat)  # float32, bit for bit
        # The documented formula, from the file alone: COLOR_0 = clamp(gain * sum_j T_j L_j).
        local = np.array(prt["light"]["local"])  # (n2, 3)
        radiance = prt["gain"] * np.einsum("gjc,jc->gc", np.broadcast_to(stored, (len(pos), n2, 3)), local)
        np.testing.assert_allclose(glb.attribute(obj.name, "COLOR_0")[:, :3], np.clip(radiance, 0, 1), atol=1e-4)


def _first_nine(d):
    """The real SH of docs/conventions.md (Condon-Shortley, theta from +Z), written out."""
    x, y, z = d.T
    return np.stack([0.282095 + 0 * x, -0.488603 * y, 0.488603 * z, -0.488603 * x, 1.092548 * x * y,
                     -1.092548 * y * z, 0.315392 * (3 * z * z - 1), -1.092548 * x * z,
                     0.546274 * (x * x - y * y)], axis=1)


def test_transfer_frame_is_blender_local_as_documented(scene, tmp_path):
    """An unshadowed white sphere's transfer is (A_l / pi) y_j(n): with n the glTF NORMAL
    taken to Blender's local axes by the documented (x, y, z) -> (x, -z, y), on an object
    turned on all three axes (so the world frame would not do)."""
    scenes.uniform_world(scene)
    obj = scenes.smooth_sphere(segments=32, rings=16, rotation=(0.3, 0.5, 0.7))
    _bake(obj, order=3, effects="UNSHADOWED")
    glb = export(tmp_path / "frame.glb", include_transfer=True)
    normals = to_blender(glb.attribute(obj.name, "NORMAL"))
    normals /= np.linalg.norm(normals, axis=1)[:, None]
    stored = np.stack([glb.attribute(obj.name, f"_PRT_{j:03d}")[:, 0] for j in range(9)], axis=1)
    band_factor = np.array([1.0] + [2.0 / 3.0] * 3 + [1.0 / 4.0] * 5)  # A_l / pi
    np.testing.assert_allclose(stored, band_factor * _first_nine(normals), atol=2e-5)
    wrong = to_blender(to_blender(glb.attribute(obj.name, "NORMAL")))  # one conversion too many
    assert np.abs(stored - band_factor * _first_nine(wrong)).max() > 0.05


@pytest.mark.parametrize("build", [build_suzanne, build_group], ids=["suzanne", "group"])
@pytest.mark.parametrize("angle", [1.2, -2.0])
def test_node_runtime_relights_like_blender(scene, tmp_path, build, angle):
    """tests/gltf/relight.mjs turns the exported environment about Z by itself and takes
    each node's frame from the glTF node: its colours are Blender's for that turn."""
    objects = build(scene)
    _light_after_bake(scene)
    path = tmp_path / "runtime.glb"
    export(path, include_transfer=True)
    at_export = node_relight(path, TURN, tmp_path)
    turned = node_relight(path, angle, tmp_path)
    other_way = node_relight(path, -angle, tmp_path)
    scene.prt.rotation = (0.0, 0.0, angle)  # Blender's own relight for the same turn
    for obj in objects:
        pos, color0, relit = at_export[obj.name]
        np.testing.assert_allclose(np.clip(relit, 0, 1), color0, atol=1e-4)
        pos, _, relit = turned[obj.name]
        local = to_blender(pos)
        blender = scenes.colors(obj.data)
        expected = matched(local, relit, positions(obj.data), blender)
        np.testing.assert_allclose(relit, expected, rtol=1e-4, atol=1e-4 * np.abs(blender).mean())
        assert np.abs(other_way[obj.name][2] - expected).max() > 0.02  # the comparison can fail


# ---------------------------------------------------------------- bright lights

GLTF_FROM_BLENDER = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])  # Blender (x, y, z) -> (x, z, -y)


@pytest.mark.parametrize("bounces", [0, 1])
def test_bright_lights_leave_as_directional_lights_and_relight_from_the_file(scene, tmp_path, bounces):
    """Under sunrise.exr the sun is taken out of the SH: it leaves as a KHR_lights_punctual
    directional light (shining where the light shines, Blender's sun convention) and in
    extras.prt.lights; the Node relight adds it (cosine term, bounced light) and matches
    Blender's colours wherever Blender's own BVH says nothing hides the sun."""
    scenes.world_with_hdri(scene, "sunrise", rotation=(0.0, 0.0, 0.5))
    obj = scenes.suzanne(levels=1, rotation=(0.0, 0.0, 0.4))
    _bake(obj, order=4, effects="INTERREFLECTED" if bounces else "SHADOWED", rays=64, bounces=bounces)
    _light_after_bake(scene)
    light = sys.modules[MODULE].operators.data.lighting.scene_light(scene, 4)
    (sun,) = light.lights  # sunrise: one sun, most of the light
    assert sun.share > 0.5 and not sun.lamp
    path = tmp_path / "sun.glb"
    glb = export(path, include_transfer=True)
    assert validate(path)[0]["errors"] == 0
    # COLOR_0 holds the sun's light already: a viewer without lights shows the bake
    assert "KHR_lights_punctual" in glb.gltf.extensionsUsed
    assert "KHR_lights_punctual" not in (glb.gltf.extensionsRequired or [])
    prt = glb.extras(obj.name)["prt"]
    (entry,) = prt["lights"]
    np.testing.assert_allclose(entry["direction_world"], sun.direction, atol=1e-12)
    np.testing.assert_allclose(entry["irradiance"], sun.irradiance, rtol=1e-12)
    assert entry["turns_with_environment"] and prt["version"] == 3
    assert (prt["bounce_attributes"] != []) is bool(bounces) and prt["albedo_attribute"] == "_PRT_ALBEDO"
    # KHR_lights_punctual: a directional light shines along its node's -Z.
    khr = glb.gltf.extensions["KHR_lights_punctual"]["lights"]
    (lamp_node,) = [n for n in glb.gltf.nodes if (n.extensions or {}).get("KHR_lights_punctual")]
    assert lamp_node.name == entry["node"]
    khr_light = khr[lamp_node.extensions["KHR_lights_punctual"]["light"]]
    assert khr_light["type"] == "directional"
    peak = float(np.max(sun.irradiance))
    np.testing.assert_allclose(khr_light["intensity"], peak * 683.0, rtol=1e-5)  # W/m^2 -> lux, as Blender's exporter
    np.testing.assert_allclose(khr_light["color"], sun.irradiance / peak, rtol=1e-5)
    x, y, z, w = lamp_node.rotation
    shines = -np.array([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)])  # -Z of the quaternion
    np.testing.assert_allclose(shines, -GLTF_FROM_BLENDER @ sun.direction, atol=1e-5)
    # The relight from the file alone, where nothing hides the sun, at the export's turn and another.
    for angle in (TURN, TURN + 1.0):
        scene.prt.rotation = (0.0, 0.0, angle)
        lit = sys.modules[MODULE].operators.data.lighting.scene_light(scene, 4).lights[0]
        clear = scenes.unshadowed(obj, [lit.direction])
        assert 0.3 < clear.mean() < 0.95  # both kinds of vertex are there
        pos, _, relit = node_relight(path, angle, tmp_path)[obj.name]
        blender = scenes.colors(obj.data)
        expected = matched(to_blender(pos), relit, positions(obj.data), blender)
        # every Blender vertex at the file vertex's position must be clear (Suzanne has twins)
        near = cKDTree(positions(obj.data)).query_ball_point(to_blender(pos), 1e-6 * np.abs(pos).max())
        clear_here = np.array([bool(clear[list(i)].all()) for i in near])
        agree = np.all(np.abs(relit - expected) <= 1e-4 * np.abs(expected) + 1e-4 * np.abs(blender).mean(), axis=1)
        # Facing away from the sun no ray decides: all agree. Facing it and clear by the BVH,
        # all but a few grazing rays on which two ray tracers may differ.
        facing = to_blender(glb.attribute(obj.name, "NORMAL")) @ (np.array(obj.matrix_world.to_3x3().normalized()).T
                                                                  @ lit.direction) > 0.0
        assert agree[~facing].all()
        assert agree[clear_here & facing].mean() > 0.99, agree[clear_here & facing].mean()
        # Where the sun is hidden, Blender is darker than the shadowless file says.
        assert (relit[~clear_here] - expected[~clear_here]).mean() > 0.05 * np.abs(blender).mean()


# ---------------------------------------------------------------- round trip

def test_round_trip_through_blenders_importer(scene, tmp_path):
    objects = build_group(scene)
    _light_after_bake(scene)
    path = tmp_path / "round.glb"
    export(path, include_transfer=True)
    expected = {o.name: (positions(o.data), np.clip(scenes.colors(o.data), 0, 1)) for o in objects}
    bpy.ops.wm.read_homefile(use_empty=True)
    assert bpy.ops.import_scene.gltf(filepath=str(path)) == {"FINISHED"}
    for name, (blender_positions, colours) in expected.items():
        mesh = bpy.data.objects[name].data
        attr = mesh.color_attributes[0]
        values = np.empty(len(attr.data) * 4, dtype=np.float32)
        attr.data.foreach_get("color", values)
        values = values.reshape(-1, 4)[:, :3]
        pos = positions(mesh)
        if attr.domain == "CORNER":
            corners = np.empty(len(mesh.loops), dtype=np.int64)
            mesh.loops.foreach_get("vertex_index", corners)
            pos = pos[corners]
        expected = matched(pos, values, blender_positions, colours)
        if attr.data_type == "BYTE_COLOR":  # 8 bits of sRGB: 1/255 holds in that encoding
            values, expected = _srgb(values), _srgb(expected)
        np.testing.assert_allclose(values, expected, atol=1 / 255 + 1e-6)


def _srgb(linear):
    return np.where(linear <= 0.0031308, 12.92 * linear, 1.055 * np.abs(linear) ** (1 / 2.4) - 0.055)


# ---------------------------------------------------------------- user data

def _byte_colours(mesh, name):
    attr = mesh.color_attributes[name]
    out = np.empty(len(attr.data) * 4, dtype=np.float32)
    attr.data.foreach_get("color", out)
    return out


@pytest.mark.parametrize("include_transfer", [False, True])
def test_users_colours_properties_and_selection_stay_as_they_were(scene, tmp_path, include_transfer):
    objects = build_group(scene)
    monkey = objects[0]
    mesh = monkey.data
    rng = np.random.default_rng(1)
    paint = mesh.color_attributes.new("Paint", "FLOAT_COLOR", "POINT")
    paint.data.foreach_set("color", rng.random(len(paint.data) * 4, dtype=np.float32))
    col = mesh.color_attributes.new("Col", "BYTE_COLOR", "CORNER")
    col.data.foreach_set("color", rng.random(len(col.data) * 4, dtype=np.float32))
    mesh.color_attributes.active_color = mesh.color_attributes["Paint"]
    mesh.color_attributes.render_color_index = mesh.color_attributes.find("Col")
    monkey["note"] = "mine"
    scenes.select_only(*objects)
    bpy.context.view_layer.objects.active = objects[1]
    before = (scenes.attribute_snapshot(mesh), _byte_colours(mesh, "Col"), [a.name for a in mesh.color_attributes],
              mesh.color_attributes.active_color_name, mesh.color_attributes.render_color_index, list(monkey.keys()))
    glb = export(tmp_path / "u.glb", include_transfer=include_transfer)
    after = (scenes.attribute_snapshot(mesh), _byte_colours(mesh, "Col"), [a.name for a in mesh.color_attributes],
             mesh.color_attributes.active_color_name, mesh.color_attributes.render_color_index, list(monkey.keys()))
    assert after[0] == before[0] and np.array_equal(after[1], before[1]) and after[2:] == before[2:]
    assert [o.name for o in bpy.context.selected_objects] == [o.name for o in objects]
    assert bpy.context.view_layer.objects.active == objects[1]
    prim = glb.gltf.meshes[glb.nodes()[monkey.name].mesh].primitives[0]
    assert vars(prim.attributes).get("COLOR_1") is None  # only the relit colours, not Paint or Col
    pos, color0 = file_values(glb, monkey.name, "COLOR_0")
    expected = matched(pos, color0[:, :3], positions(mesh), np.clip(scenes.colors(mesh), 0, 1))
    assert np.abs(color0[:, :3] - expected).max() <= 1 / 255


# ---------------------------------------------------------------- which objects

def test_exports_the_selected_baked_meshes_or_every_one(scene, tmp_path, capfd):
    scenes.uniform_world(scene)
    a = scenes.smooth_sphere(segments=12, rings=6)
    b = scenes.smooth_sphere(segments=12, rings=6, location=(3.0, 0.0, 0.0))
    for obj in (a, b):
        _bake(obj, order=2, effects="UNSHADOWED")
    c = scenes.smooth_sphere(segments=12, rings=6, location=(-3.0, 0.0, 0.0))  # never baked
    camera = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    scene.collection.objects.link(camera)

    scenes.select_only(a, camera)
    assert set(export(tmp_path / "one.glb").nodes()) == {a.name}
    assert "Camera: left out" in capfd.readouterr().out
    scenes.select_only()
    assert set(export(tmp_path / "all.glb").nodes()) == {a.name, b.name}
    scenes.select_only(a)
    assert set(export(tmp_path / "every.glb", use_selection=False).nodes()) == {a.name, b.name}
    scenes.select_only(a, c)
    with pytest.raises(RuntimeError, match=f"{c.name}: has no PRT bake"):
        bpy.ops.prt.export_gltf(filepath=str(tmp_path / "no.glb"))
    assert not (tmp_path / "no.glb").exists()


# ---------------------------------------------------------------- bad input

def _only(tmp_path, *names):
    assert sorted(os.listdir(tmp_path)) == sorted(names), "a failed export left a file behind"


def test_nothing_baked_is_refused(scene, tmp_path):
    scenes.uniform_world(scene)
    scenes.smooth_sphere(segments=12, rings=6)
    scenes.select_only()
    with pytest.raises(RuntimeError, match="Nothing baked to export: bake PRT"):
        bpy.ops.prt.export_gltf(filepath=str(tmp_path / "x.glb"))
    _only(tmp_path)


@pytest.mark.parametrize("where, message", [
    ("missing/x.glb", "does not exist"),
    ("afile/x.glb", "does not exist"),
    ("adir", "is a folder"),
    ("x.gltf", "writes .glb only"),
    ("", "No file path"),
])
def test_unwritable_paths_are_refused(scene, tmp_path, where, message):
    (obj,) = build_suzanne(scene)
    (tmp_path / "afile").write_text("not a folder")
    (tmp_path / "adir.glb").mkdir()
    before = scenes.attribute_snapshot(obj.data)
    with pytest.raises(RuntimeError, match=message):
        bpy.ops.prt.export_gltf(filepath=str(tmp_path / where) if where else "")
    _only(tmp_path, "afile", "adir.glb")
    assert scenes.attribute_snapshot(obj.data) == before


def test_read_only_folder_is_refused(scene, tmp_path):
    (obj,) = build_suzanne(scene)
    folder = tmp_path / "locked"
    folder.mkdir()
    folder.chmod(0o500)
    try:
        if os.access(folder, os.W_OK):  # root writes anywhere: use a folder nobody can write in
            folder = "/proc"
        with pytest.raises(RuntimeError, match="not writable|Cannot write"):
            bpy.ops.prt.export_gltf(filepath=os.path.join(folder, "x.glb"))
    finally:
        (tmp_path / "locked").chmod(0o700)
    assert not os.path.exists(os.path.join(folder, "x.glb"))


def test_stale_bake_is_refused_and_an_existing_file_survives(scene, tmp_path):
    (obj,) = build_suzanne(scene)
    target = tmp_path / "keep.glb"
    target.write_bytes(b"an earlier export")
    obj.data.vertices[0].co.z += 0.1
    obj.data.update()
    with pytest.raises(RuntimeError, match=f"{obj.name}: the mesh was edited since its bake; re-bake"):
        bpy.ops.prt.export_gltf(filepath=str(target))
    assert target.read_bytes() == b"an earlier export"
    _only(tmp_path, "keep.glb")


def test_failure_while_writing_leaves_the_old_file_and_no_temporary(scene, tmp_path, monkeypatch):
    objects = build_group(scene)
    _light_after_bake(scene)
    target = tmp_path / "keep.glb"
    target.write_bytes(b"an earlier export")
    exporter = sys.modules[f"{MODULE}.operators.ops.export_operator"]

    def half_written(path, options):
        with open(path, "wb") as f:
            f.write(b"glTF half")
        raise exporter.ExportError("the disk filled up")

    monkeypatch.setattr(exporter, "run_exporter", half_written)
    before = [(scenes.attribute_snapshot(o.data), o.data.color_attributes.active_color_name, list(o.keys()))
              for o in objects]
    with pytest.raises(RuntimeError, match="the disk filled up"):
        bpy.ops.prt.export_gltf(filepath=str(target), include_transfer=True)
    assert target.read_bytes() == b"an earlier export"
    _only(tmp_path, "keep.glb")
    assert [(scenes.attribute_snapshot(o.data), o.data.color_attributes.active_color_name, list(o.keys()))
            for o in objects] == before
    assert [o.name for o in bpy.context.selected_objects] == [o.name for o in objects]


def test_success_replaces_an_existing_file(scene, tmp_path):
    (obj,) = build_suzanne(scene)
    target = tmp_path / "out.glb"
    target.write_bytes(b"an earlier export")
    assert obj.name in export(target).nodes()
    _only(tmp_path, "out.glb")


# ---------------------------------------------------------------- UI

def test_in_file_export_menu_and_on_the_panel(addon):
    exporter = sys.modules[f"{MODULE}.operators.ops.export_operator"]
    assert exporter.menu_export in bpy.types.TOPBAR_MT_file_export._dyn_ui_initialize()
    props = bpy.ops.prt.export_gltf.get_rna_type().properties
    assert props["include_transfer"].default is False and props["use_selection"].default is True
    assert props["exposure"].default == 0.0


@pytest.mark.parametrize("folder", ["NODE_DIR", "VIEWER_DIR"])
def test_missing_node_packages_fail_and_say_to_run_make(monkeypatch, tmp_path, folder):
    monkeypatch.setattr(gltf_readers, folder, tmp_path)  # a checkout without npm ci there
    with pytest.raises(pytest.fail.Exception, match="run `make test`"):
        validate(tmp_path / "any.glb")
