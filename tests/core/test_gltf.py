"""prt.gltf without Blender: COLOR_0 clamping, the extras schema against scipy's basis,
reading a .glb's JSON chunk, what an export left out, the target path and the atomic
write; prt.gltf_shapes' block of a mesh baked at every shape key."""

import json
import math
import os
import struct

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from prt import gltf, gltf_shapes, lamps, sh

import sh_reference as ref


def _glb(document: dict, pad: bytes = b" ") -> bytes:
    """A minimal binary glTF: header and a JSON chunk (padded to 4 bytes), no BIN."""
    body = json.dumps(document).encode()
    body += pad * (-len(body) % 4)
    return struct.pack("<4sII", b"glTF", 2, 12 + 8 + len(body)) + struct.pack("<I4s", len(body), b"JSON") + body


# ----------------------------------------------------------------------- COLOR_0

def test_color_0_clamps_and_counts_each_side():
    rgb = np.array([[0.5, 1.5, -0.25], [2.0, 0.0, 1.0]])
    color = gltf.color_0(rgb)
    np.testing.assert_array_equal(color.rgb, [[0.5, 1.0, 0.0], [1.0, 0.0, 1.0]])
    assert (color.above, color.below) == (2, 1)  # 1.0 and 0.0 themselves are not clamped
    assert gltf.clamp_report([color, gltf.color_0(np.full((1, 3), 0.5))]) == (
        "COLOR_0: 3 of 9 colour components clamped to [0, 1] (2 above 1, 1 below 0); "
        "a lower exposure keeps more of the highlights")
    assert gltf.clamp_report([gltf.color_0(np.zeros((4, 3)))]) == ""
    with pytest.raises(gltf.GltfError, match=r"\(V, 3\)"):
        gltf.color_0(np.zeros((4, 4)))


# ------------------------------------------------------------------------ extras

def _extras(order=3, channels=1, matrix=None, rotation=(0.0, 0.0, 0.0), exposure=1.0, seed=0):
    rng = np.random.default_rng(seed)
    light = rng.standard_normal((order * order + 7, 3))  # longer light: truncated to the order
    names = [f"_PRT_{j:03d}" for j in range(order * order)]
    return light, gltf.extras(order=order, channels=channels, attributes=names, light_world=light,
                              rotation_euler_xyz=rotation, object_matrix=np.eye(4) if matrix is None else matrix,
                              strength=2.5, source="WORLD", exposure=exposure)


def test_extras_carry_the_schema_and_are_json():
    light, extras = _extras(order=3, channels=3)
    assert json.loads(json.dumps(extras)) == extras
    assert (extras["format"], extras["version"], extras["order"], extras["coefficients"], extras["channels"]) == (
        "prt-bake", 3, 3, 9, 3)
    assert extras["target"] == "vertices" and extras["texels"] is None
    assert extras["attributes"][0] == "_PRT_000" and extras["attributes"][-1] == "_PRT_008"
    assert extras["packing"].startswith("attribute _PRT_NNN") and "VEC3" in extras["packing"]
    assert extras["sh"]["first_nine"] == sh.CONVENTION["first_nine"] and "frame" in extras["sh"]
    assert extras["gain"] == 2.0 and extras["exposure"] == 1.0 and extras["light"]["strength"] == 2.5
    np.testing.assert_array_equal(extras["light"]["world"], light[:9])
    assert "SCALAR" in _extras(channels=1)[1]["packing"]


@pytest.mark.parametrize("seed", [0, 1])
def test_extras_light_rows_mean_what_they_say(seed):
    """local(w) = world(R w) for the node's rotation R, and world = M(E^T) environment for
    the Euler rotation E, checked with scipy's basis at random directions."""
    rng = np.random.default_rng(seed)
    order = 4
    r = Rotation.random(rng=rng).as_matrix()
    matrix = np.eye(4)
    matrix[:3, :3] = r * 3.0  # scale is not rotation
    matrix[:3, 3] = (1.0, -2.0, 0.5)
    angles = tuple(rng.uniform(-math.pi, math.pi, 3))
    light, extras = _extras(order=order, matrix=matrix, rotation=angles, seed=seed)
    w = ref.random_directions(rng, 40)
    basis = ref.basis(w, order)
    local = np.array(extras["light"]["local"])
    np.testing.assert_allclose(basis @ local, ref.basis(w @ r.T, order) @ light[:16], atol=1e-11)
    euler = Rotation.from_euler("xyz", angles).as_matrix()  # extrinsic x, y, z = Blender's XYZ
    environment = np.array(extras["light"]["environment"])
    # world = M(E^T) environment: world(w) = environment(E w).
    np.testing.assert_allclose(basis @ light[:16], ref.basis(w @ euler.T, order) @ environment, atol=1e-11)
    np.testing.assert_allclose(extras["light"]["object_rotation"], r, atol=1e-12)


def test_extras_refuse_what_does_not_fit():
    with pytest.raises(gltf.GltfError, match="name 9 transfer attributes"):
        gltf.extras(order=3, channels=1, attributes=["_PRT_000"], light_world=np.zeros((9, 3)),
                    rotation_euler_xyz=(0, 0, 0), object_matrix=np.eye(3), strength=1.0, source="WORLD",
                    exposure=0.0)
    with pytest.raises(gltf.GltfError, match="channels"):
        gltf.extras(order=1, channels=2, attributes=["_PRT_000"], light_world=np.zeros((1, 3)),
                    rotation_euler_xyz=(0, 0, 0), object_matrix=np.eye(3), strength=1.0, source="WORLD",
                    exposure=0.0)


# ----------------------------------------------------------------------- reading

def test_read_glb_json_reads_the_json_chunk(tmp_path):
    document = {"asset": {"version": "2.0"}, "nodes": [{"name": "Suzanne", "mesh": 0}]}
    path = tmp_path / "a.glb"
    path.write_bytes(_glb(document))
    assert gltf.read_glb_json(str(path)) == document


@pytest.mark.parametrize("data, message", [
    (b"not a glb at all, just text", "not a binary glTF"),
    (b"glTF", "not a binary glTF"),
    (struct.pack("<4sII", b"glTF", 2, 40) + struct.pack("<I4s", 4, b"BIN\0") + b"\0\0\0\0", "not a binary glTF"),
    (struct.pack("<4sII", b"glTF", 2, 28) + struct.pack("<I4s", 8, b"JSON") + b"{broken}", "unreadable"),
])
def test_read_glb_json_refuses_other_files(tmp_path, data, message):
    path = tmp_path / "bad.glb"
    path.write_bytes(data)
    with pytest.raises(gltf.GltfError, match=message):
        gltf.read_glb_json(str(path))


def test_missing_from_export_names_what_is_lacking():
    document = {
        "nodes": [{"name": "A", "mesh": 0, "extras": {"prt": {"format": "prt-bake"}}},
                  {"name": "B", "mesh": 1}, {"name": "Camera"}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0, "COLOR_0": 1, "_PRT_000": 2}}]},
                   {"primitives": [{"attributes": {"POSITION": 3, "COLOR_0": 4}},
                                   {"attributes": {"POSITION": 5}}]}],
    }
    assert gltf.missing_from_export(document, "A", ["COLOR_0", "_PRT_000"], want_extras=True) == ""
    assert gltf.missing_from_export(document, "A", ["COLOR_0", "_PRT_001"], want_extras=True) == "_PRT_001 for A"
    assert gltf.missing_from_export(document, "B", ["COLOR_0"], want_extras=True) == "the extras of B"
    assert gltf.missing_from_export(document, "B", ["COLOR_0"], want_extras=False) == "COLOR_0 for B"  # 2nd primitive
    assert gltf.missing_from_export(document, "Camera", ["COLOR_0"], want_extras=False) == "the mesh of Camera"
    assert gltf.missing_from_export(document, "Nobody", [], want_extras=False) == "the mesh of Nobody"


# ----------------------------------------------------------------------- writing

def test_target_path_appends_glb_and_refuses_what_cannot_be_one(tmp_path):
    assert gltf.target_path(str(tmp_path / "scene")) == str(tmp_path / "scene.glb")
    assert gltf.target_path(str(tmp_path / "scene.GLB")) == str(tmp_path / "scene.GLB")
    (tmp_path / "folder.glb").mkdir()
    for path, message in ((tmp_path / "scene.gltf", "writes .glb only"), (tmp_path / "folder.glb", "is a folder"),
                          (tmp_path / "missing" / "x.glb", "does not exist"), ("", "No file path")):
        with pytest.raises(gltf.GltfError, match=message):
            gltf.target_path(str(path) if path else "")


def test_write_atomically_replaces_only_after_the_check(tmp_path):
    target = tmp_path / "out.glb"
    target.write_bytes(b"old")
    target.chmod(0o640)

    def write(path):
        with open(path, "wb") as f:
            f.write(b"new")

    gltf.write_atomically(str(target), write, lambda path: None)
    assert target.read_bytes() == b"new" and (target.stat().st_mode & 0o777) == 0o640
    assert sorted(os.listdir(tmp_path)) == ["out.glb"]


@pytest.mark.parametrize("fails_in", ["write", "check"])
def test_write_atomically_leaves_the_old_file_and_no_temporary(tmp_path, fails_in):
    target = tmp_path / "out.glb"
    target.write_bytes(b"an earlier export")

    def write(path):
        with open(path, "wb") as f:
            f.write(b"half")
        if fails_in == "write":
            raise OSError("the disk filled up")

    def check(path):
        raise gltf.GltfError("the exporter left out COLOR_0")

    with pytest.raises((OSError, gltf.GltfError)):
        gltf.write_atomically(str(target), write, check)
    assert target.read_bytes() == b"an earlier export"
    assert sorted(os.listdir(tmp_path)) == ["out.glb"]


def test_write_atomically_in_a_folder_it_cannot_write(tmp_path):
    with pytest.raises(gltf.GltfError, match="Cannot write in"):
        gltf.write_atomically(str(tmp_path / "missing" / "x.glb"), lambda path: None, lambda path: None)


def test_extras_carry_the_bright_lights_in_every_frame():
    """A light's direction in the node's frame is R^T d, in the environment's E d (world =
    E^T environment for directions, as for the SH rows); a Sun lamp does not turn with
    the environment."""
    rng = np.random.default_rng(8)
    r = Rotation.random(rng=rng).as_matrix()
    angles = (0.2, -0.4, 1.1)
    d = np.array([0.6, 0.0, 0.8])
    sun = gltf.ExportedLight(d, np.array([3.0, 2.0, 1.0]), 0.01, "a light of 'sky.exr'", True, "PRT light 1")
    lamp = gltf.ExportedLight(np.array([0.0, 0.0, 1.0]), np.ones(3), 0.0, "Sun lamp 'Sun'", False, "Sun")
    extras = gltf.extras(order=2, channels=1, attributes=[f"_PRT_{j:03d}" for j in range(4)],
                         light_world=np.zeros((4, 3)), rotation_euler_xyz=angles, object_matrix=r, strength=1.0,
                         source="WORLD", exposure=0.0, lights=[sun, lamp], albedo_attribute="_PRT_ALBEDO",
                         bounce_attributes=[f"_PRT_B{j:03d}" for j in range(4)])
    first, second = extras["lights"]
    np.testing.assert_allclose(first["direction_local"], r.T @ d, atol=1e-12)
    euler = Rotation.from_euler("xyz", angles).as_matrix()
    np.testing.assert_allclose(first["direction_environment"], euler @ d, atol=1e-12)
    assert first["turns_with_environment"] and first["node"] == "PRT light 1" and first["irradiance"] == [3, 2, 1]
    assert second["direction_environment"] is None and not second["turns_with_environment"]
    assert extras["bounce_attributes"][0] == "_PRT_B000" and "version 1" in extras["changes"]
    with pytest.raises(gltf.GltfError, match="bounce_attributes"):
        gltf.extras(order=2, channels=1, attributes=[f"_PRT_{j:03d}" for j in range(4)], light_world=np.zeros((4, 3)),
                    rotation_euler_xyz=angles, object_matrix=r, strength=1.0, source="WORLD", exposure=0.0,
                    bounce_attributes=["_PRT_B000"])


def test_missing_lights_names_what_is_not_a_directional_light():
    document = {"extensions": {"KHR_lights_punctual": {"lights": [{"type": "directional"}, {"type": "point"}]}},
                "nodes": [{"name": "Sun", "extensions": {"KHR_lights_punctual": {"light": 0}}},
                          {"name": "Bulb", "extensions": {"KHR_lights_punctual": {"light": 1}}}, {"name": "Mesh"}]}
    assert gltf.missing_lights(document, ["Sun"]) == ""
    assert gltf.missing_lights(document, ["Sun", "Bulb", "Gone"]) == "Bulb, Gone"
    assert gltf.missing_lights(document, {"Sun": "directional", "Bulb": "point"}) == ""
    assert gltf.missing_lights(document, {"Sun": "spot", "Bulb": "point"}) == "Sun"


# ----------------------------------------------------------------------- lamps

def _matrix(location, rotation=(0.0, 0.0, 0.0), scale=(1.0, 1.0, 1.0)):
    m = np.eye(4)
    m[:3, :3] = Rotation.from_euler("xyz", rotation).as_matrix() * np.array(scale)
    m[:3, 3] = location
    return m


def _lamp_extras(*exported):
    return gltf.extras(order=2, channels=1, attributes=[f"_PRT_{j:03d}" for j in range(4)],
                       light_world=np.zeros((4, 3)), rotation_euler_xyz=(0.0, 0.0, 0.0), object_matrix=np.eye(4),
                       strength=1.0, source="WORLD", exposure=0.0, lamps=exported)


def test_extras_list_every_lamp_with_what_its_light_depends_on():
    """A point, a scaled spot and a spread ellipse: kind, name, node (none for the area
    lamp), world position, unit -Z, axes with scale, power, the punctual intensity
    P / (4 pi), the radiance P / (pi A) of a lamp with extent, and each setting."""
    point = lamps.Lamp("POINT", _matrix((1.0, 2.0, 3.0)), np.array([100.0, 50.0, 25.0]), radius=0.0, name="Bulb")
    spot = lamps.Lamp("SPOT", _matrix((0.0, 0.0, 2.0), (0.3, 0.0, 0.0), (1.0, 2.0, 1.0)), np.full(3, 40.0),
                      radius=0.1, soft_falloff=False, spot_size=0.8, spot_blend=0.25, cast_shadow=False, name="Cone")
    area = lamps.Lamp("AREA", _matrix((0.0, -1.0, 1.0), (1.0, 0.0, 0.0), (2.0, 1.0, 1.0)), np.ones(3) * 60.0,
                      shape="ELLIPSE", size=0.5, size_y=0.25, spread=1.0, normalize=False, name="Softbox")
    extras = _lamp_extras(gltf.ExportedLamp(point, "Bulb"), gltf.ExportedLamp(spot, "Cone"),
                          gltf.ExportedLamp(area))
    assert json.loads(json.dumps(extras)) == extras
    bulb, cone, box = extras["lamps"]
    assert (bulb["kind"], bulb["name"], bulb["node"], cone["node"], box["node"]) == ("POINT", "Bulb", "Bulb", "Cone",
                                                                                   None)
    assert bulb["position_world"] == [1.0, 2.0, 3.0] and bulb["direction_world"] == [0.0, 0.0, -1.0]
    np.testing.assert_allclose(bulb["intensity"], np.array([100.0, 50.0, 25.0]) / (4 * math.pi), rtol=1e-12)
    assert bulb["radiance"] is None and bulb["radius"] == 0.0 and bulb["spot_size"] is None
    tilted = Rotation.from_euler("x", 0.3).as_matrix()
    np.testing.assert_allclose(cone["direction_world"], -tilted[:, 2], atol=1e-12)
    np.testing.assert_allclose(cone["axes_world"][1], 2.0 * tilted[:, 1], atol=1e-12)  # Y scaled by 2
    np.testing.assert_allclose(cone["radiance"], 40.0 / (4 * math.pi ** 2 * 0.01), rtol=1e-12)
    np.testing.assert_allclose(cone["intensity"], 40.0 / (4 * math.pi), rtol=1e-12)  # far off, as radius 0
    assert (cone["spot_size"], cone["spot_blend"], cone["soft_falloff"], cone["cast_shadow"]) == (0.8, 0.25, False,
                                                                                                False)
    assert (box["shape"], box["size"], box["size_y"], box["spread"], box["normalize"]) == ("ELLIPSE", 0.5, 0.25, 1.0,
                                                                                         False)
    assert box["area"] == pytest.approx(2.0 * 0.5 * 0.25 * math.pi / 4) and box["intensity"] is None
    np.testing.assert_allclose(box["radiance"], 60.0 / math.pi, rtol=1e-12)  # Normalize off: P / pi
    assert box["radius"] is None and "lamps" in extras["changes"] and "lamps_radiance" in extras["radiance"]
    assert _lamp_extras()["lamps"] == []


@pytest.mark.parametrize("radius, normalize, want", [(0.0, True, 1 / (4 * math.pi)), (0.3, True, 1 / (4 * math.pi)),
                                                     (0.0, False, 1 / math.pi), (0.3, False, 0.09)])
def test_a_punctual_lights_intensity_is_what_the_lamp_shows_from_afar(radius, normalize, want):
    """Soft falloff's E = P cos / (4 pi (d^2 + r^2)) tends to P / (4 pi) / d^2: a point
    light of P / (4 pi); unnormalized, radiance P / pi over pi r^2, P r^2."""
    lamp = lamps.Lamp("POINT", np.eye(4), np.ones(3), radius=radius, normalize=normalize)
    np.testing.assert_allclose(gltf.punctual_intensity(lamp), want, rtol=1e-12)
    far = lamps.irradiance(lamp, [[0.0, 0.0, -1e3]], [[0.0, 0.0, 1.0]]).irradiance[0]
    np.testing.assert_allclose(far * 1e6, want, rtol=1e-6)
    with pytest.raises(gltf.GltfError, match="no punctual intensity"):
        gltf.punctual_intensity(lamps.Lamp("AREA", np.eye(4), np.ones(3)))


@pytest.mark.parametrize("size, blend", [(0.8, 0.25), (math.radians(45), 0.15), (math.pi, 1.0), (1.2, 0.0)])
def test_the_exporters_inner_cone_falls_where_cycles_blend_ends(size, blend):
    """Blender's exporter writes inner = (size / 2) (1 - blend); with gltf_spot_blend's
    blend its cosine is where Cycles' smoothstep reaches 1."""
    half = size / 2
    inner = half * (1.0 - gltf.gltf_spot_blend(size, blend))
    lamp = lamps.Lamp("SPOT", np.eye(4), np.ones(3), spot_size=size, spot_blend=blend)
    assert math.cos(inner) == pytest.approx(math.cos(half) + (1 - math.cos(half)) * blend, abs=1e-12)
    angles = np.array([inner - 1e-7, half + 1e-7])  # just inside the inner cone, just outside the outer
    along = np.stack([np.zeros(2), np.sin(angles), -np.cos(angles)], axis=1)
    np.testing.assert_allclose(lamps.spot_mask(lamp, along), [1.0, 0.0], atol=1e-6)
    assert gltf.gltf_spot_blend(0.0, 0.5) == 0.0


# ----------------------------------------------------------------- unlit looks

def _exported() -> dict:
    """What Blender's exporter writes for three meshes: textured, coloured, no material."""
    return {
        "nodes": [{"name": "Crate", "mesh": 0}, {"name": "Wall", "mesh": 1}, {"name": "Bare", "mesh": 2},
                  {"name": "Twin", "mesh": 1}],
        "meshes": [{"primitives": [{"attributes": {}, "material": 0}]},
                   {"primitives": [{"attributes": {}, "material": 1}, {"attributes": {}, "material": 0}]},
                   {"primitives": [{"attributes": {}}]}],
        "materials": [
            {"name": "Wood", "doubleSided": True, "alphaMode": "MASK", "normalTexture": {"index": 1},
             "emissiveFactor": [1, 1, 1], "pbrMetallicRoughness": {"baseColorTexture": {"index": 0, "texCoord": 1},
                                                                   "metallicFactor": 1.0}},
            {"name": "Paint", "pbrMetallicRoughness": {"baseColorFactor": [0.8, 0.8, 0.8, 1]}},
        ],
        "extensionsUsed": ["KHR_texture_transform"],
    }


def test_show_unlit_keeps_textures_and_gives_the_bakes_colours():
    document = _exported()
    gltf.show_unlit(document, gltf.Looks(base_colors={"Paint": (0.2, 0.4, 0.6)}, plain_color=(0.8, 0.8, 0.8)))
    wood, paint, plain = document["materials"]
    for material in (wood, paint, plain):
        assert material["extensions"] == {gltf.UNLIT: {}}
        assert material["pbrMetallicRoughness"]["metallicFactor"] == 0.0
    assert wood["pbrMetallicRoughness"]["baseColorTexture"] == {"index": 0, "texCoord": 1}
    assert wood["pbrMetallicRoughness"]["baseColorFactor"] == [1.0, 1.0, 1.0, 1.0]
    assert (wood["doubleSided"], wood["alphaMode"]) == (True, "MASK")
    assert "normalTexture" not in wood and "emissiveFactor" not in wood  # unlit ignores them; a fallback would not
    assert paint["pbrMetallicRoughness"]["baseColorFactor"] == pytest.approx([0.2, 0.4, 0.6, 1.0])
    assert "baseColorTexture" not in paint["pbrMetallicRoughness"]
    assert plain["pbrMetallicRoughness"]["baseColorFactor"] == pytest.approx([0.8, 0.8, 0.8, 1.0])
    assert document["meshes"][2]["primitives"][0]["material"] == 2
    assert [p["material"] for p in document["meshes"][1]["primitives"]] == [1, 0]
    assert document["extensionsUsed"] == ["KHR_texture_transform", gltf.UNLIT]


def test_show_unlit_whitens_the_meshes_whose_colours_are_radiance():
    document = _exported()
    gltf.show_unlit(document, gltf.Looks(radiance_nodes=frozenset({"Twin", "Bare"})))
    white = document["materials"][-1]
    assert white["pbrMetallicRoughness"] == {"baseColorFactor": [1.0, 1.0, 1.0, 1.0], "metallicFactor": 0.0,
                                             "roughnessFactor": 0.9}
    white_index = len(document["materials"]) - 1
    assert [p["material"] for p in document["meshes"][1]["primitives"]] == [white_index] * 2  # Twin shares Wall's
    assert document["meshes"][2]["primitives"][0]["material"] == white_index
    assert document["meshes"][0]["primitives"][0]["material"] == 0
    assert len(document["materials"]) == 3  # one white material, shared
    gltf.show_unlit(document, gltf.Looks(radiance_nodes=frozenset({"Bare"})))
    assert document["extensionsUsed"].count(gltf.UNLIT) == 1


@pytest.mark.parametrize("required, left", [(["KHR_lights_punctual"], None),
                                            (["KHR_draco_mesh_compression", "KHR_lights_punctual"],
                                             ["KHR_draco_mesh_compression"]), (None, None)])
def test_lights_are_made_optional_and_nothing_else_changes(required, left):
    document = {"extensionsUsed": ["KHR_lights_punctual"]}
    if required is not None:
        document["extensionsRequired"] = list(required)
    gltf.lights_optional(document)
    assert document.get("extensionsRequired") == left
    assert document["extensionsUsed"] == ["KHR_lights_punctual"]


def test_unlit_problem_names_what_a_node_lacks():
    document = _exported()
    assert gltf.unlit_problem(document, "Crate", {"Wood"}) == "an unlit material for Crate"
    gltf.show_unlit(document, gltf.Looks())
    assert gltf.unlit_problem(document, "Crate", {"Wood"}) == ""
    assert gltf.unlit_problem(document, "Bare") == ""
    assert gltf.unlit_problem(document, "Wall", {"Wood"}) == ""
    assert gltf.unlit_problem(document, "Wall", {"Paint"}) == "the base colour texture of Wall's material 'Paint'"
    assert gltf.unlit_problem(document, "Nobody") == "the mesh of Nobody"


def test_rewrite_glb_json_keeps_the_binary_chunk(tmp_path):
    import pygltflib

    blob = np.arange(6, dtype=np.float32).tobytes()  # 24 bytes: two VEC3
    document = {"asset": {"version": "2.0"}, "buffers": [{"byteLength": len(blob)}],
                "bufferViews": [{"buffer": 0, "byteLength": len(blob)}],
                "accessors": [{"bufferView": 0, "componentType": 5126, "count": 2, "type": "VEC3"}]}
    body = json.dumps(document).encode()
    body += b" " * (-len(body) % 4)
    path = tmp_path / "a.glb"
    path.write_bytes(struct.pack("<4sII", b"glTF", 2, 12 + 8 + len(body) + 8 + len(blob))
                     + struct.pack("<I4s", len(body), b"JSON") + body + struct.pack("<I4s", len(blob), b"BIN\0")
                     + blob)
    gltf.rewrite_glb_json(str(path), lambda d: d.setdefault("extensionsUsed", []).append("KHR_materials_unlit_x"))
    read = pygltflib.GLTF2().load(str(path))
    assert read.extensionsUsed == ["KHR_materials_unlit_x"]
    assert read.binary_blob() == blob
    assert os.path.getsize(path) % 4 == 0
    assert struct.unpack_from("<I", path.read_bytes(), 8)[0] == os.path.getsize(path)
    with pytest.raises(gltf.GltfError, match="not a binary glTF"):
        (tmp_path / "b.glb").write_bytes(b"text")
        gltf.rewrite_glb_json(str(tmp_path / "b.glb"), lambda d: None)


# ------------------------------------------------------------------ shape keys

def _names(j: int) -> dict:
    return {"attributes": [f"_PRT_S{j:02d}_000"], "bounce_attributes": [], "normal_attribute": f"_PRT_S{j:02d}_NORMAL",
            "edge_attribute": f"_PRT_S{j:02d}_EDGE"}


def _block(samples, diagonals=None):
    return gltf_shapes.shapes_block(keys=["Basis", "Fold", "Left", "Muted"], samples=samples, targets=[1, 2],
                                    names=[_names(j) for j in range(len(samples) + 1)],
                                    diagonals={(1, 2): "falling"} if diagonals is None else diagonals)


GRID = [(1, 0.5), (1, 1.0), (2, 1.0), (3, 1.0), ((2, 1.0), (1, 0.5)), ((1, 1.0), (2, 1.0))]


def test_shapes_block_rows_keys_alone_and_two_keys_together():
    """A key alone keeps its row (key, name, value, target); two keys baked together are a
    row with ``together``, the lower key first, and no key, name, value or target of its
    own; the block's ``together`` names each pair and its cells' diagonal."""
    block = _block(GRID)
    assert block["together"] == [{"keys": [1, 2], "names": ["Fold", "Left"], "diagonal": "falling"}]
    assert _block(GRID[:4])["together"] == []
    rows = block["samples"]
    assert [r["shape"] for r in rows] == list(range(7))
    assert rows[0] == {"shape": 0, "key": 0, "name": "Basis", "value": 0.0, "target": None, **_names(0)}
    assert rows[2] == {"shape": 2, "key": 1, "name": "Fold", "value": 1.0, "target": 0, **_names(2)}
    assert rows[4]["target"] is None  # 'Muted': no morph target
    assert rows[5] == {"shape": 5, "key": None, "name": None, "value": None, "target": None,
                       "together": [{"key": 1, "name": "Fold", "value": 0.5, "target": 0},
                                    {"key": 2, "name": "Left", "value": 1.0, "target": 1}], **_names(5)}
    assert [(t["key"], t["value"]) for t in rows[6]["together"]] == [(1, 1.0), (2, 1.0)]
    assert "together" not in rows[1]
    assert "for diagonal 'falling', if u + w <= 1" in block["coefficients"]


@pytest.mark.parametrize("samples, message", [
    ([(1, 1.0), (4, 1.0)], "shape 2 is of key 4, which the mesh has not"),
    ([(1, 1.0), (2, 1.0), ((1, 1.0), (5, 1.0))], "shape 3 is of key 5, which the mesh has not"),
    ([(1, 1.0), ((1, 1.0), (1, 1.0))], "shape 2 pairs key Fold with itself"),
    ([(1, 1.0), (2, 1.0), ((1, 1.0), (2, 0.5))], "shape 3 holds key Left at 0.5, at which it was not baked alone"),
    (GRID[:4] + GRID[5:], "keys Fold and Left were baked together, but not at 0.5 and 1"),
])
def test_shapes_block_refuses_shapes_the_mesh_cannot_have(samples, message):
    with pytest.raises(gltf.GltfError, match=message):
        _block(samples)


@pytest.mark.parametrize("diagonals", [{}, {(1, 2): "diagonal"}, {(2, 1): "falling"}])
def test_shapes_block_needs_the_diagonal_of_every_two_keys_baked_together(diagonals):
    with pytest.raises(gltf.GltfError, match="keys Fold and Left were baked together: their cells' split must be"):
        _block(GRID, diagonals)
