"""Meshes baked at every shape key in the browser viewer (viewer/, headless Chromium
through tests/gltf/viewer.mjs): setMorph's weights relight the page from the file's
baked shapes, and its colours equal Blender's relight at the same key values (a value
between baked samples, several keys at once, a grey and an RGB transfer); three.js's
own morphing of COLOR_0 is Blender's at weights 0 and 1; the file's animations play
and relight; the per-vertex SH turn and the key coefficients hold to their definitions
(tests/gltf/shapes.mjs)."""

import json
import math
import sys

import bpy
import numpy as np
import pygltflib
import pytest
from scipy.interpolate import LinearNDInterpolator

from prt import shapes as core_shapes

import scenes
import sh_reference as ref
from gltf_readers import VIEWER_DIR, browser_viewer, matched, node, not_blank, to_blender, validate
from installed import MODULE

EXPOSURE = 0.5  # the page's colours are before exposure: Blender's divided by 2^exposure
# Blender's key values for each state: a value between the fold's baked samples (1/3, 2/3),
# several keys at once, each key alone, the basis again.
STATES = ({"Fold": 0.5}, {"Fold": 0.8, "Left": 0.6}, {"Left": 1.0}, {"Fold": 1.0}, {"Fold": 0.25, "Left": 0.3},
          {})
TARGETS = ("Fold", "Left")


def fold_grid(name, size, fold_degrees, left_degrees, color, location=(0.0, 0.0, 0.0)):
    """A grid 2 m wide whose half x > 0 folds up by ``fold_degrees`` (key 'Fold') and whose
    half x < 0 folds up by ``left_degrees`` (key 'Left', limited to y > 0 by a vertex group)."""
    bpy.ops.mesh.primitive_grid_add(x_subdivisions=size - 1, y_subdivisions=size - 1, size=2.0, location=location)
    obj = bpy.context.object
    obj.name = name
    obj.data.shade_smooth()  # one normal per vertex at every shape (folded flat faces: test_hard_edges_shapes)
    scenes.white_diffuse(obj, color)
    obj.shape_key_add(name="Basis")
    flat = scenes.positions(obj.data)
    for key_name, degrees, side in (("Fold", fold_degrees, 1.0), ("Left", left_degrees, -1.0)):
        co, angle = flat.copy(), math.radians(degrees)
        half = co[:, 0] * side > 1e-6
        x = co[half, 0]
        co[half, 0], co[half, 2] = x * math.cos(angle), np.abs(x) * math.sin(angle)
        key = obj.shape_key_add(name=key_name)
        key.data.foreach_set("co", co.astype(np.float32).ravel())
        key.value = 0.0
    group = obj.vertex_groups.new(name="Back")
    group.add([v.index for v in obj.data.vertices if v.co.y > 0.0], 1.0, "REPLACE")
    obj.data.shape_keys.key_blocks["Left"].vertex_group = "Back"
    return obj


def _pose(objects, values):
    for obj in objects:
        for block in obj.data.shape_keys.key_blocks[1:]:
            block.value = values.get(block.name, 0.0)
    bpy.context.view_layer.update()


def blender_colors(scene, objects, values):
    """Blender's relight of ``objects`` with their keys at ``values``: radiance before exposure."""
    _pose(objects, values)
    done, problems = sys.modules[MODULE].operators.live.relight.relight_objects(scene, objects)
    assert sorted(done) == sorted(o.name for o in objects), problems
    return {o.name: scenes.colors(o.data) / 2.0 ** EXPOSURE for o in objects}


def _calls(indices, values):
    """setMorph calls for every mesh and target: the values of ``values``, others 0."""
    return [[index, t, values.get(name, 0.0)] for index in indices for t, name in enumerate(TARGETS)]


def add_weights_animation(path, node_index, weights):
    """Give the .glb at ``path`` one animation holding node ``node_index``'s morph weights
    at ``weights`` from 0 s to 2 s (linear between equal keys, so the same throughout)."""
    glb = pygltflib.GLTF2().load(str(path))
    blob = bytearray(glb.binary_blob())
    times = np.array([0.0, 2.0], "<f4")
    values = np.array([weights, weights], "<f4").ravel()
    accessors = []
    for data, kind in ((times, "SCALAR"), (values, "SCALAR")):
        blob.extend(b"\x00" * (-len(blob) % 4))
        glb.bufferViews.append(pygltflib.BufferView(buffer=0, byteOffset=len(blob), byteLength=data.nbytes))
        blob.extend(data.tobytes())
        glb.accessors.append(pygltflib.Accessor(bufferView=len(glb.bufferViews) - 1, componentType=5126,
                                                count=len(data), type=kind,
                                                **({"min": [0.0], "max": [2.0]} if data is times else {})))
        accessors.append(len(glb.accessors) - 1)
    glb.animations.append(pygltflib.Animation(
        name="Hold", samplers=[pygltflib.AnimationSampler(input=accessors[0], output=accessors[1])],
        channels=[pygltflib.AnimationChannel(sampler=0, target=pygltflib.AnimationChannelTarget(
            node=node_index, path="weights"))]))
    glb.buffers[0].byteLength = len(blob)
    glb.set_binary_blob(bytes(blob))
    glb.save_binary(str(path))


def _viewer_scene():
    """An empty scene lit by forest.exr turned 0.7 about z, the transfer's light alone
    (no lights taken out: the page's colours are all of it), at ``EXPOSURE``."""
    bpy.ops.wm.read_homefile(use_empty=True)
    scene = bpy.context.scene
    scenes.world_with_hdri(scene, "forest", rotation=(0.0, 0.0, 0.7))
    scene.prt.light_extraction = "NONE"
    scene.prt.exposure = EXPOSURE
    return scene


@pytest.fixture(scope="module")
def viewed(addon, tmp_path_factory):
    folder = tmp_path_factory.mktemp("viewer-shapes")
    scene = _viewer_scene()
    grey = fold_grid("Grey", 21, 90.0, 40.0, (0.8, 0.8, 0.8))
    tint = fold_grid("Tint", 15, 60.0, 100.0, (0.9, 0.5, 0.2), location=(3.0, 0.0, 0.0))
    tint.rotation_euler = (0.2, -0.1, 0.9)  # the shapes turn in the node's own frame
    for obj in (grey, tint):
        scenes.select_only(obj)
        assert bpy.ops.prt.bake(order=4, rays=32) == {"FINISHED"}
    assert grey.data.prt.channels == 1 and tint.data.prt.channels == 3
    objects = [grey, tint]
    expected = [blender_colors(scene, objects, values) for values in STATES]
    plain_values = ({}, {"Fold": 1.0}, {"Left": 1.0})
    clamped = [{o.name: np.clip(c[o.name] * 2.0 ** EXPOSURE, 0.0, 1.0) for o in objects}
               for c in (blender_colors(scene, objects, v) for v in plain_values)]
    _pose(objects, {})
    scenes.select_only(*objects)
    path = folder / "shapes.glb"
    assert bpy.ops.prt.export_gltf(filepath=str(path), include_transfer=True) == {"FINISHED"}
    animated = folder / "animated.glb"
    animated.write_bytes(path.read_bytes())
    nodes = [n.name for n in pygltflib.GLTF2().load(str(path)).nodes]
    add_weights_animation(animated, nodes.index("Grey"), [0.5, 0.0])
    animation = blender_colors(scene, objects, {"Fold": 0.5})["Grey"]
    positions = {o.name: scenes.positions(o.data) for o in objects}
    first = {"file": path, "angles": [], "screenshot": folder / "shapes.png",
             "states": [_calls([0, 1], values) for values in STATES],
             "plain": [[values.get(n, 0.0) for n in TARGETS] for values in plain_values], "slider": [3, 0.4]}
    report = browser_viewer({"loads": [first, {"file": animated, "angles": [0.0], "wait": 1500}]}, folder)
    return {"report": report["loads"], "expected": expected, "clamped": clamped, "positions": positions,
            "animation": animation, "folder": folder}


def _mesh(load, name):
    (mesh,) = [m for m in load["meshes"] if m["name"] == name]
    return mesh


def _page(load, state, name):
    mesh = _mesh(load, name)
    return np.array(load["states"][state]["colors"][mesh["index"]]).reshape(-1, 3), mesh


def test_the_file_loads_with_a_slider_per_target(viewed):
    load = viewed["report"][0]
    assert load["errors"] == [] and "error" not in load and load["message"] == "", (load.get("error"), load)
    morphs = {m["name"]: m for m in load["info"]["morphs"]}
    assert set(morphs) == {"Grey", "Tint"}
    for m in morphs.values():
        assert m["targets"] == list(TARGETS) and m["shapes"]
    assert load["info"]["animations"] == 0 and not load["info"]["playing"]
    assert not_blank(viewed["folder"] / "shapes.png")
    slid = {m["name"]: m["weights"] for m in load["slid"]}  # the fourth slider: the second node's 'Left'
    assert slid[load["info"]["morphs"][1]["name"]] == pytest.approx([0.0, 0.4])


def test_the_pages_colours_at_key_values_are_blenders_relight(viewed):
    """At every state (a value between baked samples, two keys at once, each key alone),
    each mesh's colours equal Blender's relight at those values within 1e-3, grey and RGB."""
    load = viewed["report"][0]
    for state, values in enumerate(STATES):
        for name, blender in viewed["expected"][state].items():
            page, mesh = _page(load, state, name)
            want = matched(to_blender(np.array(mesh["positions"]).reshape(-1, 3)), page, viewed["positions"][name],
                           blender)
            error = np.abs(page - want).max() / np.abs(blender).mean()
            ms = load["states"][state]["infos"][-1]["relightMs"]
            print(f"{values or 'basis'} {name}: max |page - Blender| = {error:.1e} of Blender's mean ({ms:.1f} ms)")
            np.testing.assert_allclose(page, want, rtol=1e-3, atol=1e-3 * np.abs(blender).mean())


def test_a_blend_is_not_a_baked_shape(viewed):
    """The states differ from one another: the weights reach the light."""
    load = viewed["report"][0]
    page = [_page(load, s, "Grey")[0] for s in range(len(STATES))]
    for a in range(len(page)):
        for b in range(a + 1, len(page)):
            assert np.abs(page[a] - page[b]).max() > 1e-3, (STATES[a], STATES[b])


def test_three_js_morphing_color_0_alone_is_blenders_relight_at_weights_0_and_1(viewed):
    """three.js's own GLTFLoader reads every target's COLOR_0 as a relative morph, and the
    colour it morphs to at all weights 0 and at one weight 1 is Blender's clamped relight."""
    load = viewed["report"][0]
    for mesh in load["plain"]:
        assert mesh["relative"] and mesh["targets"] == 2 and mesh["itemSize"] == 4
        assert mesh["dictionary"] == {"Fold": 0, "Left": 1}
        positions = to_blender(np.array(mesh["positions"]).reshape(-1, 3))
        for k, colors in enumerate(mesh["colors"]):
            shown = np.array(colors).reshape(-1, 4)
            blender = viewed["clamped"][k][mesh["name"]]
            want = matched(positions, shown[:, :3], viewed["positions"][mesh["name"]], blender)
            assert np.abs(shown[:, :3] - want).max() < 1e-6 and np.allclose(shown[:, 3], 1.0), (mesh["name"], k)


def test_the_files_animation_plays_and_relights(viewed):
    load = viewed["report"][1]
    assert load["errors"] == [] and "error" not in load, load.get("error")
    info = load["info"]
    assert info["animations"] == 1 and info["playing"]
    grey = next(m for m in info["morphs"] if m["name"] == "Grey")
    assert grey["weights"] == pytest.approx([0.5, 0.0])
    mesh = _mesh(load, "Grey")
    page = np.array(mesh["colors"][0]).reshape(-1, 3)
    blender = viewed["animation"]
    want = matched(to_blender(np.array(mesh["positions"]).reshape(-1, 3)), page, viewed["positions"]["Grey"], blender)
    np.testing.assert_allclose(page, want, rtol=1e-3, atol=1e-3 * np.abs(blender).mean())


def test_the_per_vertex_turn_is_the_sh_rotation_of_the_stated_frame(tmp_path):
    """tests/gltf/shapes.mjs: each frame is the definition's (tangent from the edge made
    perpendicular to the normal, or the fixed axis; bitangent n x t; columns t, b, n;
    identity for a normal shorter than 0.5), and turning coefficients c by its pairs gives c' with
    y(F d) . c' = y(d) . c (scipy's harmonics), for F and F^T, orders 1 to 6, by the plain
    loops and by the unrolled kernel of the hot path."""
    out = tmp_path / "shapes.json"
    node("shapes.mjs", out)
    found = json.loads(out.read_text())
    for case in found["frames"]:
        n, e = np.array(case["normal"]), np.array(case["edge"])
        if np.linalg.norm(n) <= 0.5:  # no normal (the stated rule: shorter than 0.5)
            frame = np.eye(3)
        else:
            n = n / np.linalg.norm(n)
            t = e - (e @ n) * n
            if np.linalg.norm(t) <= 1e-6 * np.linalg.norm(e) or np.linalg.norm(e) == 0:
                axis = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
                t = axis - (axis @ n) * n
            t /= np.linalg.norm(t)
            frame = np.stack([t, np.cross(n, t), n], axis=1)
        want = frame.T if case["transpose"] else frame
        np.testing.assert_allclose(_zyz(case["pairs"]), want, atol=1e-12)
    rng = np.random.default_rng(3)
    for case in found["turns"]:
        order, channels = case["order"], case["channels"]
        c = np.array(case["coefficients"]).reshape(order * order, channels)
        d = ref.random_directions(rng, 40)
        rotated = d @ _zyz(case["pairs"]).T
        for key in ("turned", "unrolled"):
            turned = np.array(case[key]).reshape(order * order, channels)
            np.testing.assert_allclose(ref.basis(rotated, order) @ turned, ref.basis(d, order) @ c, atol=1e-12)


def _zyz(pairs):
    """Rz(a) Ry(b) Rz(g) from [cos a, sin a, cos b, sin b, cos g, sin g]."""
    ca, sa, cb, sb, cg, sg = pairs

    def rz(c, s):
        return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])

    ry = np.array([[cb, 0.0, sb], [0.0, 1.0, 0.0], [-sb, 0.0, cb]])
    return rz(ca, sa) @ ry @ rz(cg, sg)


def test_key_coefficients_follow_the_stated_rule(tmp_path):
    """Key 1 baked at 1/3, 2/3 and 1 (shapes 1 to 3), key 2 at 1 (shape 4), key 3 at 0.5
    and 1 (shapes 5, 6): the coefficients worked out by hand from the rule in the extras."""
    out = tmp_path / "shapes.json"
    node("shapes.mjs", out)
    found = {tuple(c["values"]): c["c"] for c in json.loads(out.read_text())["coefficients"]}
    by_hand = {(0, 0, 0, 0): [1, 0, 0, 0, 0, 0, 0],
               (0, 0.5, 0, 0): [0, 0.5, 0.5, 0, 0, 0, 0],  # between 1/3 and 2/3
               (0, 1 / 3, 0, 0): [0, 1, 0, 0, 0, 0, 0],  # a baked value: that shape alone
               (0, 1, 1, 0): [-1, 0, 0, 1, 1, 0, 0],  # two keys at 1: each key's part less the basis
               (0, 1.5, -0.5, 0.25): [0, 0, -1.5, 2.5, -0.5, 0.5, 0],  # past the ends: the end segments carried on
               (0, 0.2, 0, 0.75): [-0.6, 0.6, 0, 0, 0, 0.5, 0.5]}
    for values, c in by_hand.items():
        np.testing.assert_allclose(found[values], c, atol=1e-12)


# Keys baked together (viewer form: Blender's key indices, the basis 0): key 1 alone at
# 1/3, 2/3, 1, key 2 at 0.5, 1, key 3 at 1; keys 1 and 2 together on the grid of those
# values (listed in mixed order, key 2 first in some), cells split 'falling'; keys 2 and
# 3 together at (0.5, 1), (1, 1), split 'rising'.
GRID_1, GRID_2 = (1 / 3, 2 / 3, 1.0), (0.5, 1.0)
JOINT_SAMPLES = ([[1, v] for v in GRID_1] + [[2, v] for v in GRID_2] + [[3, 1.0]]
                 + [[[2, b], [1, a]] if i % 2 else [[1, a], [2, b]] for i, (a, b) in
                    enumerate((a, b) for a in GRID_1 for b in GRID_2)]
                 + [[[2, b], [3, 1.0]] for b in GRID_2])
JOINT_DIAGONALS = {(1, 2): "falling", (2, 3): "rising"}
JOINT_VALUES = ([0, 0.5, 0.75, 0], [0, 2 / 3, 1.0, 0], [0, 0.2, 0.3, 0.6], [0, 0.9, 0.8, 0], [0, 0.9, 0, 1],
                [0, 0, 0.7, 0.4], [0, 0.4, 0.8, 0], [0, 0.6, 0.1, 0.3], [0, 0, 0, 0], [0, 1.3, -0.2, 0],
                [0, 0.1, 1.2, 1.0], [0, -0.5, 0.3, 0.2])


def _viewer_key_coefficients(samples, diagonals, cases, tmp_path):
    """viewer/src/shapes.js's keyCoefficients in Node for each of ``cases`` (values by key
    index) over ``samples`` and ``diagonals`` ({(a, b): diagonal})."""
    script = tmp_path / "coefficients.mjs"
    script.write_text(f"import {{ keyCoefficients }} from {json.dumps((VIEWER_DIR / 'src' / 'shapes.js').as_uri())};\n"
                      "const { samples, diagonals, cases } = JSON.parse(process.argv[2]);\n"
                      "console.log(JSON.stringify(cases.map((v) => Array.from(keyCoefficients(v, samples, "
                      "diagonals)))));\n")
    job = {"samples": samples, "diagonals": {f"{a},{b}": d for (a, b), d in diagonals.items()}, "cases": cases}
    # node() runs tests/gltf/<script>; an absolute path joined to a folder is that path.
    return np.array(json.loads(node(str(script), json.dumps(job))))


def test_key_coefficients_of_keys_baked_together_are_the_cores_and_linear_over_triangles(tmp_path):
    """The viewer's coefficients (JavaScript) for samples of keys alone and of two keys
    together are prt.shapes.key_coefficients' (Python, keys counted after the basis), past
    the grids too; blending a quantity baked per shape by them is, inside the grid, scipy's
    linear interpolation over the pair's grid split along its diagonal (Delaunay on the
    grid sheared so that diagonal is the shorter) plus key 3's linear part (its pair with
    key 2 adds nothing to a sum); a grid shape exactly."""
    viewer = _viewer_key_coefficients(JOINT_SAMPLES, JOINT_DIAGONALS, JOINT_VALUES, tmp_path)
    core_samples = [tuple((k - 1, v) for k, v in s) if isinstance(s[0], list) else (s[0] - 1, s[1])
                    for s in JOINT_SAMPLES]
    core_diagonals = {(a - 1, b - 1): d for (a, b), d in JOINT_DIAGONALS.items()}
    for values, c in zip(JOINT_VALUES, viewer, strict=True):
        np.testing.assert_allclose(c, core_shapes.key_coefficients(values[1:], core_samples, core_diagonals),
                                   atol=1e-12)
    rng = np.random.default_rng(11)
    axes = ((0.0, *GRID_1), (0.0, *GRID_2))
    table = rng.normal(size=(len(axes[0]), len(axes[1])))  # at (key 1, key 2), key 3 at 0
    lift = 0.41  # key 3 alone at 1 adds this; it meets neither other key

    def quantity(v):
        return table[axes[0].index(v.get(1, 0.0)), axes[1].index(v.get(2, 0.0))] + lift * v.get(3, 0.0)

    baked = np.array([quantity({})] + [quantity(dict(map(tuple, s)) if isinstance(s[0], list) else {s[0]: s[1]})
                                       for s in JOINT_SAMPLES])
    shear = 0.1  # 'falling' the shorter diagonal of every cell
    points = [(a + shear * b, b) for a in axes[0] for b in axes[1]]
    triangles = LinearNDInterpolator(points, table.ravel())
    inside = 0
    for values, c in zip(JOINT_VALUES, viewer, strict=True):
        assert c.sum() == pytest.approx(1.0)
        reference = triangles(values[1] + shear * values[2], values[2])[()]
        if np.isfinite(reference):  # inside the grid
            inside += 1
            assert c @ baked == pytest.approx(reference + lift * values[3], abs=1e-12), values
    assert inside >= 8
    grid_shape = 1 + next(j for j, s in enumerate(JOINT_SAMPLES)
                          if isinstance(s[0], list) and sorted(map(tuple, s)) == [(1, 2 / 3), (2, 1.0)])
    np.testing.assert_array_equal(viewer[1], np.eye(len(baked))[grid_shape])  # (2/3, 1): that shape alone


# Two halves folding 90 degrees toward each other shade each other: the bake adds shapes
# of both keys together. States: between the grid's values, both keys at once, a grid
# shape (both at 1), each key alone, the basis.
JOINT_STATES = ({"Fold": 0.5, "Left": 0.5}, {"Fold": 0.4, "Left": 0.8}, {"Fold": 1.0, "Left": 1.0}, {"Fold": 0.5},
                {"Left": 1.0}, {})


@pytest.fixture(scope="module")
def joint(addon, tmp_path_factory):
    """A grid whose two halves fold 90 degrees toward each other (scenes.fold_grid, keys
    'Fold' and 'Left'), baked at every key (the default), exported with its transfer and
    opened in the viewer at ``JOINT_STATES``; Blender's relight at each."""
    folder = tmp_path_factory.mktemp("viewer-joint")
    scene = _viewer_scene()
    obj, _ = scenes.fold_grid(90, name="Joint", size=21, keys=TARGETS)
    scenes.select_only(obj)
    assert bpy.ops.prt.bake(order=4, rays=32) == {"FINISHED"}
    record = json.loads(obj.data.prt.shapes)
    expected = [blender_colors(scene, [obj], values)[obj.name] for values in JOINT_STATES]
    _pose([obj], {})
    scenes.select_only(obj)
    path = folder / "joint.glb"
    assert bpy.ops.prt.export_gltf(filepath=str(path), include_transfer=True) == {"FINISHED"}
    load = {"file": path, "angles": [], "states": [_calls([0], values) for values in JOINT_STATES]}
    (found,) = browser_viewer({"loads": [load]}, folder)["loads"]
    return {"obj": obj, "record": record, "path": path, "expected": expected, "load": found,
            "positions": scenes.positions(obj.data)}


def test_keys_that_shade_each_other_are_baked_together_and_leave_as_rows_together(joint):
    """The bake holds shapes of 'Fold' and 'Left' together ([[1, v], [2, w]] in its record)
    on the grid of their own values; the file, valid, has a row for each, with
    ``together`` and no key, name, value or target of its own, in the record's order, and
    names the pair and its cells' diagonal in ``together``."""
    samples = joint["record"]["samples"]
    together = [s for s in samples if isinstance(s[0], list)]
    assert together, f"the bake made no shapes of two keys together: {samples}"
    alone = {k: sorted(s[1] for s in samples if not isinstance(s[0], list) and s[0] == k) for k in (1, 2)}
    assert sorted(tuple(map(tuple, s)) for s in together) == [((1, a), (2, b)) for a in alone[1] for b in alone[2]]
    report = validate(joint["path"])[0]
    assert report["errors"] == 0, report["messages"]
    glb = pygltflib.GLTF2().load(str(joint["path"]))
    block = next(n for n in glb.nodes if n.name == joint["obj"].name).extras["prt"]["shapes"]
    assert block["together"] == [{"keys": [1, 2], "names": list(TARGETS), "diagonal": d}
                                 for d in (d for a, b, d in joint["record"]["diagonals"] if (a, b) == (1, 2))]
    assert len(block["together"]) == 1
    rows = block["samples"]
    assert len(rows) == len(samples) + 1
    for row, sample in zip(rows[1:], samples, strict=True):
        if isinstance(sample[0], list):
            assert all(row.get(k) is None for k in ("key", "name", "value", "target")), row  # null or absent
            assert [[k["key"], k["value"]] for k in row["together"]] == sample
            assert [k["name"] for k in row["together"]] == list(TARGETS)
            assert [k["target"] for k in row["together"]] == [0, 1]
        else:
            assert [row["key"], row["value"]] == sample and "together" not in row


def test_the_pages_colours_with_keys_baked_together_are_blenders_relight(joint):
    """At both keys 0.5, at 0.4 and 0.8 (between the grid's values: the bilinear blend), at
    a shape baked together, each key alone and the basis, the page's colours equal
    Blender's relight within 1e-3."""
    load = joint["load"]
    assert load["errors"] == [] and "error" not in load, load.get("error")
    for state, values in enumerate(JOINT_STATES):
        blender = joint["expected"][state]
        page, mesh = _page(load, state, joint["obj"].name)
        want = matched(to_blender(np.array(mesh["positions"]).reshape(-1, 3)), page, joint["positions"], blender)
        error = np.abs(page - want).max() / np.abs(blender).mean()
        print(f"{values or 'basis'}: max |page - Blender| = {error:.1e} of Blender's mean")
        np.testing.assert_allclose(page, want, rtol=1e-3, atol=1e-3 * np.abs(blender).mean())


@pytest.mark.slow
def test_the_time_of_one_weight_change_at_30k_vertices_order_5(addon, tmp_path):
    """Printed, not held to a figure: a 174 x 174 grid (30,276 vertices) whose fold turns
    90 degrees (in-betweens), RGB transfer at order 5; the page's time for one weight
    change between baked samples (the blend and per-vertex turn, then the product),
    nothing drawn between (prtViewer.benchmarkMorphs, after the first frames are drawn)."""
    bpy.ops.wm.read_homefile(use_empty=True)
    scene = bpy.context.scene
    scenes.world_with_hdri(scene, "forest")
    scene.prt.light_extraction = "NONE"
    obj = fold_grid("Big", 174, 90.0, 20.0, (0.9, 0.5, 0.2))
    scenes.select_only(obj)
    assert bpy.ops.prt.bake(order=5, effects="UNSHADOWED") == {"FINISHED"}
    assert obj.data.prt.channels == 3 and len(obj.data.vertices) == 30276
    path = tmp_path / "big.glb"
    assert bpy.ops.prt.export_gltf(filepath=str(path), include_transfer=True) == {"FINISHED"}
    (bench,) = browser_viewer({"benches": [{"file": path, "updates": 30, "morphs": True}]}, tmp_path)["benches"]
    assert bench["errors"] == [], bench["errors"]
    assert (bench["order"], bench["channels"]) == (5, 3) and bench["vertices"] >= 30276 and bench["baked"] >= 4
    changes, blends = np.array(bench["relight"]), np.array(bench["shapes"])
    print(f"{len(obj.data.vertices):,} vertices ({bench['vertices']:,} in glTF), order 5, RGB, "
          f"{bench['baked']} baked shapes, "
          f"{path.stat().st_size / 1e6:.1f} MB: one weight change {np.median(changes):.1f} ms (median of "
          f"{len(changes)}, p95 {np.percentile(changes, 95):.1f}), of which the blend and turn "
          f"{np.median(blends):.1f} ms")


def _coefficients(values, samples):
    """The baked shapes' coefficients by the rule extras.prt.shapes states (written out
    here again: ``values`` by key index, ``samples`` [(key, value)] of shapes 1..S)."""
    c = np.zeros(len(samples) + 1)
    c[0] = 1.0
    for key, v in values.items():
        if v == 0.0:
            continue
        own = sorted([(0.0, 0)] + [(s, j + 1) for j, (k, s) in enumerate(samples) if k == key])
        below = [i for i, (s, _) in enumerate(own) if s <= v]  # the segment holding v, the end ones carried on
        i = min(len(own) - 2, below[-1] if below else 0)
        (lo, j_lo), (hi, j_hi) = own[i], own[i + 1]
        u = (v - lo) / (hi - lo)
        c[j_lo] += 1.0 - u
        c[j_hi] += u
        c[0] -= 1.0
    return c


def test_a_sun_lamps_bounced_light_follows_the_shape(addon, tmp_path):
    """A Sun lamp and one bounce: the page's colours (the transfer relit and the sun's
    bounced light, blended by the weights like the transfer) plus the sun's direct light
    at the blended baked normals (albedo / pi E max(n . l, 0): nothing shadows this fold
    from this sun) are Blender's relight at the same key values, within 1e-3."""
    bpy.ops.wm.read_homefile(use_empty=True)
    scene = bpy.context.scene
    scenes.uniform_world(scene, (0.05, 0.05, 0.05))
    scene.prt.exposure = EXPOSURE
    toward = np.array([-0.5, 0.0, 1.0]) / np.linalg.norm([-0.5, 0.0, 1.0])
    strength, albedo = 3.0, 0.8
    scenes.sun_lamp(scene, toward, strength)
    obj = fold_grid("Sunny", 21, 90.0, 0.0, (albedo,) * 3)
    scenes.select_only(obj)
    assert bpy.ops.prt.bake(order=3, effects="INTERREFLECTED", bounces=1, rays=64) == {"FINISHED"}
    states = ({"Fold": 0.5}, {"Fold": 0.8}, {"Fold": 1.0}, {})
    expected = [blender_colors(scene, [obj], values)[obj.name] for values in states]
    record = json.loads(obj.data.prt.shapes)
    samples = [tuple(s) for s in record["samples"]]
    mesh_io = sys.modules[MODULE].operators.data.mesh_io
    normals = []
    for j in range(len(samples) + 1):
        values = np.empty(len(obj.data.vertices) * 3, np.float32)
        obj.data.attributes[mesh_io.shape_names(j)[2]].data.foreach_get("vector", values)
        normals.append(values.reshape(-1, 3).astype(np.float64))
    _pose([obj], {})
    scenes.select_only(obj)
    path = tmp_path / "sunny.glb"
    assert bpy.ops.prt.export_gltf(filepath=str(path), include_transfer=True) == {"FINISHED"}
    load = {"file": path, "angles": [], "states": [_calls([0], values) for values in states]}
    (found,) = browser_viewer({"loads": [load]}, tmp_path)["loads"]
    assert found["errors"] == [] and "error" not in found, found.get("error")
    positions = to_blender(np.array(found["meshes"][0]["positions"]).reshape(-1, 3))
    for state, values in enumerate(states):
        c = _coefficients({1: values.get("Fold", 0.0)}, samples)
        n = sum(w * normals[j] for j, w in enumerate(c) if w)
        n /= np.linalg.norm(n, axis=1)[:, None]
        direct = albedo / np.pi * strength * np.maximum(n @ toward, 0.0)[:, None] * np.ones(3)
        page = np.array(found["states"][state]["colors"][0]).reshape(-1, 3)
        blender = expected[state]
        want = matched(positions, page, scenes.positions(obj.data), blender - direct)
        error = np.abs(page - want).max() / np.abs(blender).mean()
        print(f"{values or 'basis'}: max |page + direct - Blender| = {error:.1e} of Blender's mean")
        np.testing.assert_allclose(page, want, rtol=1e-3, atol=1e-3 * np.abs(blender).mean())
        if values:  # the sun's bounced light is much of the page's: far above what the dim world gives
            assert page.max() > 2.0 * 0.05 * albedo
