"""A mesh baked at every shape key, exported (issue 20): its keys are morph targets whose
COLOR_0 deltas make a plain viewer's morphing Blender's relight at weights 0 and 1, whose
POSITION deltas are Blender's shape (a vertex group and a key relative to another
included), and whose baked shapes' transfer and ``extras.prt.shapes`` are what a
runtime blends. Read back with pygltflib and the Khronos validator, held to Blender's own
relight and evaluated mesh."""

import json
import sys

import bpy
import numpy as np
import pygltflib
import pytest
from scipy.spatial import cKDTree

import scenes
from gltf_readers import to_blender, validate
from installed import MODULE

KEYS = ("Fold", "Left", "Lift", "Muted")


def fold_grid(size=21, name="Grid"):
    """A ``size`` x ``size`` grid 2 m wide, grey, with four relative keys: 'Fold' folds
    its half x > 0 up by 90 degrees (in-betweens), 'Left' folds the half x < 0 up by 40
    degrees limited by a vertex group of weights rising with y, 'Lift' is relative to
    'Fold' and lifts its outer strip, 'Muted' is muted."""
    bpy.ops.mesh.primitive_grid_add(x_subdivisions=size - 1, y_subdivisions=size - 1, size=2.0)
    obj = bpy.context.object
    obj.name = name
    obj.data.shade_smooth()  # one normal per vertex at every shape (folded flat faces: test_hard_edges_shapes)
    scenes.white_diffuse(obj, (0.8, 0.8, 0.8))
    basis = obj.shape_key_add(name="Basis")
    flat = scenes.positions(obj.data).astype(np.float64)

    def key(key_name, co):
        block = obj.shape_key_add(name=key_name)
        block.data.foreach_set("co", co.astype(np.float32).ravel())
        block.value = 0.0
        return block

    def folded(degrees, side):
        co, angle = flat.copy(), np.radians(degrees)
        half = co[:, 0] * side > 1e-6
        x = co[half, 0]
        co[half, 0], co[half, 2] = x * np.cos(angle), np.abs(x) * np.sin(angle)
        return co

    fold = key("Fold", folded(90, 1.0))
    fold.slider_min, fold.slider_max = -1.0, 2.0  # values past [0, 1] are as linear
    left = key("Left", folded(40, -1.0))
    group = obj.vertex_groups.new(name="Rising")
    for v in obj.data.vertices:
        group.add([v.index], float(np.clip(v.co.y + 0.5, 0.0, 1.0)), "REPLACE")
    left.vertex_group = "Rising"
    left.slider_min = -1.0
    lifted = folded(90, 1.0)
    lifted[flat[:, 0] > 0.5, 2] += 0.3
    lift = key("Lift", lifted)
    lift.relative_key = fold
    muted = key("Muted", flat + np.array([0.0, 0.0, 0.5]))
    muted.mute = True
    assert basis.name == obj.data.shape_keys.key_blocks[0].name
    # Two materials: two glTF primitives, each with its own vertices and targets.
    obj.data.materials.append(obj.data.materials[0].copy())
    centres = np.empty(len(obj.data.polygons) * 3, np.float32)
    obj.data.polygons.foreach_get("center", centres)
    obj.data.polygons.foreach_set("material_index", (centres.reshape(-1, 3)[:, 1] > 0.3).astype(np.int32))
    return obj


def _operators():
    return sys.modules[MODULE].operators


def _blocks(obj):
    return obj.data.shape_keys.key_blocks


def pose(obj, values: dict) -> None:
    for block in _blocks(obj)[1:]:
        block.value = values.get(block.name, 0.0)
    bpy.context.view_layer.update()


def blender_colors(scene, obj, values: dict, clamp: bool = True) -> np.ndarray:
    """Blender's relight with the keys at ``values`` (the rest 0), clamped as glTF's COLOR_0."""
    pose(obj, values)
    done, problems = _operators().live.relight.relight_objects(scene, [obj])
    assert done == [obj.name], problems
    return np.clip(scenes.colors(obj.data), 0.0, 1.0) if clamp else scenes.colors(obj.data)


def blender_positions(obj, values: dict) -> np.ndarray:
    """The local positions Blender evaluates with the keys at ``values`` (no modifiers)."""
    pose(obj, values)
    shown = obj.evaluated_get(bpy.context.evaluated_depsgraph_get()).data
    return scenes.positions(shown).astype(np.float64)


class Morphs:
    """One node's primitives read with pygltflib: base attributes and targets, stacked,
    and Blender's vertex of each glTF vertex (by the base POSITION, the grid's unique)."""

    def __init__(self, path, name, blender_positions):
        self.gltf = pygltflib.GLTF2().load(str(path))
        self.blob = self.gltf.binary_blob()
        node = next(n for n in self.gltf.nodes if n.name == name)
        self.mesh = self.gltf.meshes[node.mesh]
        self.node = node
        self.base = {k: self._stack([vars(p.attributes)[k] for p in self.mesh.primitives])
                     for k, v in vars(self.mesh.primitives[0].attributes).items() if v is not None}
        count = len(self.mesh.primitives[0].targets or [])
        self.targets = [{k: self._stack([p.targets[t][k] for p in self.mesh.primitives])
                         for k in self.mesh.primitives[0].targets[t]} for t in range(count)]
        dist, self.vertex = cKDTree(blender_positions).query(to_blender(self.base["POSITION"]))
        assert dist.max() < 1e-6

    def _view(self, view_index, offset, component, width, count) -> np.ndarray:
        view = self.gltf.bufferViews[view_index]
        dtype = {5126: np.float32, 5123: np.uint16, 5121: np.uint8, 5125: np.uint32}[component]
        assert not view.byteStride or view.byteStride == np.dtype(dtype).itemsize * width
        start = (view.byteOffset or 0) + (offset or 0)
        return np.frombuffer(self.blob, dtype=dtype, count=count * width, offset=start).reshape(-1, width)

    def accessor(self, index) -> np.ndarray:
        """An accessor's values, dense or sparse (Blender writes its morph targets sparse)."""
        acc = self.gltf.accessors[index]
        width = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4}[acc.type]
        values = np.zeros((acc.count, width))
        if acc.bufferView is not None:
            values = self._view(acc.bufferView, acc.byteOffset, acc.componentType, width, acc.count).astype(float)
        if acc.sparse is not None:
            s = acc.sparse
            rows = self._view(s.indices.bufferView, s.indices.byteOffset, s.indices.componentType, 1, s.count)
            values[rows[:, 0]] = self._view(s.values.bufferView, s.values.byteOffset, acc.componentType, width,
                                            s.count)
        dtype = {5123: np.uint16, 5121: np.uint8}.get(acc.componentType)
        return values / np.iinfo(dtype).max if acc.normalized else values

    def _stack(self, indices) -> np.ndarray:
        return np.concatenate([self.accessor(i) for i in indices])

    def morphed(self, attribute: str, weights) -> np.ndarray:
        """base + sum_t weight_t delta_t: what a plain viewer shows (three.js: relative morphs)."""
        out = self.base[attribute].copy()
        for w, target in zip(weights, self.targets, strict=True):
            out += w * target[attribute]
        return out


@pytest.fixture(scope="module")
def exported(addon, tmp_path_factory):
    folder = tmp_path_factory.mktemp("gltf-shapes")
    bpy.ops.wm.read_homefile(use_empty=True)
    scene = bpy.context.scene
    scenes.world_with_hdri(scene, "forest", rotation=(0.0, 0.0, 0.4))
    scene.prt.color_output = "LIGHT"  # its materials kept, so two primitives (the viewer's tests export RADIANCE)
    obj = fold_grid()
    scenes.select_only(obj)
    assert bpy.ops.prt.bake(order=3, rays=32) == {"FINISHED"}
    # The basis's median colour at 1: some components are clamped (the clamp before the
    # difference is tested too), some not (the bundled forest.exr differs between versions).
    scene.prt.exposure = float(-np.log2(np.median(blender_colors(scene, obj, {}, clamp=False))))
    pose(obj, {"Fold": 0.25})  # exported at some values: the mesh's weights
    before = {"values": [(b.value, b.mute) for b in _blocks(obj)], "active": obj.active_shape_key_index,
              "attributes": scenes.attribute_snapshot(obj.data), "keys": [b.name for b in _blocks(obj)]}
    paths = {}
    for transfer in (True, False):
        paths[transfer] = folder / f"grid-{'transfer' if transfer else 'plain'}.glb"
        scenes.select_only(obj)
        assert bpy.ops.prt.export_gltf(filepath=str(paths[transfer]), include_transfer=transfer) == {"FINISHED"}
    after = {"values": [(b.value, b.mute) for b in _blocks(obj)], "active": obj.active_shape_key_index,
             "attributes": scenes.attribute_snapshot(obj.data), "keys": [b.name for b in _blocks(obj)]}
    basis = scenes.positions(obj.data).astype(np.float64)
    return {"scene": scene, "obj": obj, "paths": paths, "before": before, "after": after, "basis": basis,
            "morphs": {t: Morphs(p, obj.name, basis) for t, p in paths.items()}}


def test_the_validator_finds_no_errors_and_no_warnings(exported):
    for report in validate(*exported["paths"].values()):
        assert report["errors"] == 0 and report["warnings"] == 0, report["messages"]


def test_the_unmuted_keys_are_the_morph_targets_with_their_values_as_weights(exported):
    morphs = exported["morphs"][True]
    assert len(morphs.mesh.primitives) == 2
    assert morphs.mesh.extras["targetNames"] == ["Fold", "Left", "Lift"]  # 'Muted' is no target
    assert morphs.mesh.weights == pytest.approx([0.25, 0.0, 0.0])
    for target in morphs.targets:
        assert set(target) == {"POSITION", "NORMAL", "COLOR_0"}
        assert target["COLOR_0"].shape[1] == 4 and np.all(target["COLOR_0"][:, 3] == 0.0)
    for primitive in morphs.mesh.primitives:
        for target in primitive.targets:
            acc = morphs.gltf.accessors[target["COLOR_0"]]
            assert (acc.componentType, acc.type, bool(acc.normalized)) == (5126, "VEC4", False)


def test_morphing_color_0_alone_is_blenders_relight_at_weights_0_and_1(exported):
    """base + delta_t at one weight 1 is Blender's relight of that key alone at 1 (the
    clamped colours, exactly), the base at all weights 0 is the basis's; between them the
    straight line is not the relight (printed)."""
    scene, obj, names = exported["scene"], exported["obj"], ["Fold", "Left", "Lift"]
    for transfer, morphs in exported["morphs"].items():
        basis = blender_colors(scene, obj, {})
        assert 0.02 < np.mean(basis == 1.0) < 0.98, "the test needs both clamped and unclamped colours"
        shown = morphs.morphed("COLOR_0", [0.0, 0.0, 0.0])
        assert np.abs(shown[:, :3] - basis[morphs.vertex]).max() < 1e-6
        assert np.all(shown[:, 3] == 1.0)
        for t, name in enumerate(names):
            weights = np.eye(3)[t]
            expected = blender_colors(scene, obj, {name: 1.0})
            shown = morphs.morphed("COLOR_0", weights)
            assert np.abs(shown[:, :3] - expected[morphs.vertex]).max() < 1e-6, name
            assert np.abs(expected - basis).max() > 0.05, name  # the key moves the light
        half = np.abs(morphs.morphed("COLOR_0", [0.5, 0.0, 0.0])[:, :3]
                      - blender_colors(scene, obj, {"Fold": 0.5})[morphs.vertex]).max()
        print(f"transfer={transfer}: plain morphing at Fold 0.5 is {half:.3f} from Blender's relight (max)")


def test_morph_positions_are_blenders_shape_with_vertex_groups_and_relative_keys(exported):
    """base + sum weight * delta of POSITION equals Blender's evaluated shape at each key
    alone and at several at once, though 'Left' is limited by a vertex group and 'Lift'
    relative to 'Fold', where Blender's exporter's own delta (the key less the basis) is not."""
    obj, morphs = exported["obj"], exported["morphs"][True]
    blocks = _blocks(obj)
    for values in ({"Fold": 1.0}, {"Left": 1.0}, {"Lift": 1.0}, {"Fold": 0.5, "Left": 0.7, "Lift": 0.3},
                   {"Fold": 1.2, "Left": -0.3}):
        weights = [values.get(n, 0.0) for n in ("Fold", "Left", "Lift")]
        shown = to_blender(morphs.morphed("POSITION", weights))
        assert np.abs(shown - blender_positions(obj, values)[morphs.vertex]).max() < 1e-5, values
    for name in ("Left", "Lift"):
        co = np.empty(len(blocks[name].data) * 3, np.float32)
        blocks[name].data.foreach_get("co", co)
        naive = co.reshape(-1, 3) - exported["basis"]  # Blender's exporter's own delta
        blender = blender_positions(obj, {name: 1.0}) - exported["basis"]
        assert np.abs(naive - blender).max() > 0.1, name


def recorded(row: dict) -> tuple:
    """A row of ``extras.prt.shapes.samples`` as the bake record holds its shape: (key,
    value), or ((key a, value a), (key b, value b)) for two keys baked together (the row's
    ``together``, which has no key or value of its own)."""
    if "together" in row:
        assert all(row.get(k) is None for k in ("key", "name", "value", "target")), row  # null or absent
        return tuple((k["key"], k["value"]) for k in row["together"])
    return row["key"], row["value"]


def test_every_baked_shape_leaves_with_its_transfer_bit_for_bit_and_the_extras_say_how_to_blend(exported):
    obj, morphs = exported["obj"], exported["morphs"][True]
    record = json.loads(obj.data.prt.shapes)
    prt = morphs.node.extras["prt"]
    assert prt["version"] == 3
    shapes = prt["shapes"]
    assert shapes["kind"] == "keys" and shapes["keys"] == ["Basis", *KEYS]
    assert shapes["targets"] == [1, 2, 3]
    assert [recorded(s) for s in shapes["samples"][1:]] == [tuple(map(tuple, s)) if isinstance(s[0], list)
                                                              else tuple(s) for s in record["samples"]]
    assert shapes["samples"][0]["key"] == 0 and shapes["samples"][0]["value"] == 0.0
    fold = [s["value"] for s in shapes["samples"] if s.get("key") == 1]
    assert len(fold) >= 3 and fold[-1] == 1.0, fold  # 'Fold' alone: in-betweens (it turns the surface 90 deg) and 1
    target_of = {1: 0, 2: 1, 3: 2}  # muted: none
    for sample in shapes["samples"]:
        for key in sample.get("together", [sample]):
            assert key.get("target") == target_of.get(key["key"]), sample
            assert key["name"] == shapes["keys"][key["key"]], sample
        names = sample["attributes"] + sample.get("bounce_attributes", []) + [sample["normal_attribute"],
                                                                               sample["edge_attribute"]]
        for name in names:
            stored = obj.data.attributes[name.lower()]
            width = 3 if stored.data_type == "FLOAT_VECTOR" else 1
            values = np.empty(len(obj.data.vertices) * width, np.float32)
            stored.data.foreach_get("vector" if width == 3 else "value", values)
            assert np.array_equal(morphs.base[name], values.reshape(-1, width)[morphs.vertex]), name
    assert shapes["samples"][0]["attributes"] == prt["attributes"]
    for key in ("frames", "coefficients", "blend", "color_0", "positions"):
        assert isinstance(shapes[key], str) and len(shapes[key]) > 100


def test_without_the_transfer_the_file_has_the_morph_colours_and_no_custom_attribute(exported):
    plain, full = exported["morphs"][False], exported["morphs"][True]
    assert not [k for k in plain.base if k.startswith("_")]
    assert "_PRT_VERTEX" not in full.base
    for a, b in zip(plain.targets, full.targets, strict=True):
        assert np.array_equal(a["COLOR_0"], b["COLOR_0"]) and np.array_equal(a["POSITION"], b["POSITION"])
    sizes = {t: p.stat().st_size for t, p in exported["paths"].items()}
    shapes = len(full.node.extras["prt"]["shapes"]["samples"])
    print(f"file sizes: {sizes[True]:,} bytes with the transfer ({shapes} shapes), {sizes[False]:,} without")
    assert sizes[False] < sizes[True] / 5


def test_the_export_leaves_the_keys_and_attributes_as_they_were(exported):
    assert exported["after"] == exported["before"]


def test_an_animated_key_leaves_as_the_files_weights_animation_and_nothing_else(addon, tmp_path):
    """A key animated by an action leaves as a glTF animation of the node's weights
    (Blender's exporter samples it: each time's weights are the keys' values then); the
    object's own animation, which the extras' frame could not follow, is left out, and
    put back after the export."""
    bpy.ops.wm.read_homefile(use_empty=True)
    scene = bpy.context.scene
    scenes.world_with_hdri(scene, "forest")
    obj = fold_grid(size=11)
    scenes.select_only(obj)
    assert bpy.ops.prt.bake(order=2, rays=16) == {"FINISHED"}
    fold = _blocks(obj)["Fold"]
    for frame, value in ((1, 0.0), (11, 0.8), (21, 0.3)):
        fold.value = value
        fold.keyframe_insert("value", frame=frame)
    for frame, x in ((1, 0.0), (21, 2.0)):
        obj.location.x = x
        obj.keyframe_insert("location", frame=frame)
    scene.frame_set(1)
    action = obj.animation_data.action
    path = tmp_path / "animated.glb"
    assert bpy.ops.prt.export_gltf(filepath=str(path), include_transfer=True) == {"FINISHED"}
    assert obj.animation_data.action == action and obj.data.shape_keys.animation_data.action is not None
    assert validate(path)[0]["errors"] == 0
    glb = pygltflib.GLTF2().load(str(path))
    morphs = Morphs(path, obj.name, scenes.positions(obj.data))
    node = glb.nodes.index(morphs.node)
    channels = [(a, c) for a in glb.animations for c in a.channels]
    assert [(c.target.node, c.target.path) for _, c in channels] == [(node, "weights")]
    animation, channel = channels[0]
    sampler = animation.samplers[channel.sampler]
    times = morphs.accessor(sampler.input)[:, 0]
    weights = morphs.accessor(sampler.output).reshape(len(times), -1)
    fps = scene.render.fps / scene.render.fps_base
    expected = []
    for t in times:
        scene.frame_set(int(round(t * fps)))
        expected.append([_blocks(obj)[n].value for n in ("Fold", "Left", "Lift")])
    scene.frame_set(1)
    assert len(times) >= 20  # sampled at every frame
    np.testing.assert_allclose(weights, expected, atol=1e-6)


def test_a_linked_duplicate_shares_the_morph_colours_and_the_extras(addon, tmp_path):
    """Two objects of one mesh: each node's mesh has a COLOR_0 in every target and no vertex
    map, and both nodes' extras hold the shapes."""
    bpy.ops.wm.read_homefile(use_empty=True)
    scenes.world_with_hdri(bpy.context.scene, "forest")
    obj = fold_grid(size=9)
    scenes.select_only(obj)
    assert bpy.ops.prt.bake(order=2, rays=16) == {"FINISHED"}
    twin = obj.copy()
    twin.name = "Twin"
    bpy.context.scene.collection.objects.link(twin)
    twin.location = (3.0, 0.0, 0.0)
    scenes.select_only(obj, twin)
    path = tmp_path / "linked.glb"
    assert bpy.ops.prt.export_gltf(filepath=str(path), include_transfer=True) == {"FINISHED"}
    assert validate(path)[0]["errors"] == 0
    for name in (obj.name, twin.name):
        morphs = Morphs(path, name, scenes.positions(obj.data))
        assert len(morphs.targets) == 3 and all("COLOR_0" in t for t in morphs.targets)
        assert "_PRT_VERTEX" not in morphs.base
        assert morphs.node.extras["prt"]["shapes"]["targets"] == [1, 2, 3]
