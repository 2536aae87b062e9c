"""Light per face corner on meshes that change shape: a mesh baked at every key, or at
baked frames, keeps one set of rows in every shape (a row per vertex and normal it has
in any of them: a crease only a key or a bend makes gets its rows), relights per corner
at a baked shape and between two as Cycles lights that shape (a sun's shadows traced
live on it), and leaves in glTF with each morph target's COLOR_0 per corner, which the
browser viewer relights as Blender does; a mesh whose faces change with its key bakes
per vertex and says so."""

import bpy
import numpy as np
import pygltflib
import pytest
from corner_scenes import cycles_corners, flat_box, turned_forest
from test_viewer_shapes import EXPOSURE, _page, _viewer_scene

import scenes
from gltf_readers import Glb, browser_viewer, matched, to_blender, validate

LEAN = 0.4  # the key shears the box: x moves by LEAN (z + 1), its sides tilt 21.8 deg


def _leaning_box(levels=2):
    """``flat_box`` with a key 'Lean' that shears it (every face stays flat)."""
    obj = flat_box(levels)
    obj.shape_key_add(name="Basis")
    key = obj.shape_key_add(name="Lean")
    co = scenes.positions(obj.data)
    co[:, 0] += LEAN * (co[:, 2] + 1.0)
    key.data.foreach_set("co", co.astype(np.float32).ravel())
    return obj, key


def _rows(mesh) -> int:
    return len(mesh.vertices) + len(mesh["_prt_rows"]["vertex"])


@pytest.fixture
def lit_box(scene):
    """The leaning box on a floor (its occluder) under a turned forest and a sun, baked at
    every key."""
    turned_forest(scene)
    obj, key = _leaning_box()
    obj.location.z = 1.25  # off the floor: a face on it is a contact Cycles and rays settle apart
    bpy.ops.mesh.primitive_plane_add(size=8.0)
    scenes.white_diffuse(bpy.context.active_object, (0.8, 0.8, 0.8))
    scenes.sun_lamp(scene, (0.5, -0.4, 1.0), 2.0)
    scenes.select_only(obj)
    assert bpy.ops.prt.bake(order=6, rays=2048, bounces=0, effects="SHADOWED",
                            use_scene_occluders=True) == {"FINISHED"}
    return obj, key


def test_every_shape_keeps_one_set_of_rows(lit_box):
    obj, _ = lit_box
    mesh = obj.data
    assert mesh.color_attributes["PRT"].domain == "CORNER"
    assert _rows(mesh) == 6 * 5 * 5  # a row per face's grid point: 98 vertices, 150 rows (the shear keeps faces flat)
    assert len(np.frombuffer(mesh["_prt_rows"]["_prt_s01_000"], np.float32)) == _rows(mesh) - len(mesh.vertices)
    assert "every shape keeps these rows, one per normal a vertex has in any of them" in mesh.prt.summary


@pytest.mark.parametrize("value", [1.0, 0.5])
def test_the_corners_relight_at_any_key_value_as_cycles_lights_the_shape(lit_box, value):
    """At 1 (a baked shape) and 0.5 (a blend of two, each turned with the surface), per
    corner, the sun's shadow traced on the shape shown: as close to Cycles as the
    unkeyed flat box (1.5 % median, 5 % p95). Per vertex, the edges blended their faces'
    light: p95 near 100 %."""
    obj, key = lit_box
    scene = bpy.context.scene
    key.value = value
    ours = scenes.relit(scene, obj)[0]
    cycles = cycles_corners(scene, obj, samples=1024)
    err = scenes.relative_error(ours, cycles)
    print(f"leaning box at {value}: median {np.median(err):.2%}, p95 {np.percentile(err, 95):.2%}")
    assert np.median(err) < 0.015 and np.percentile(err, 95) < 0.05


def _target_colors(path, name) -> tuple:
    """(base COLOR_0, [each target's COLOR_0 delta]) of node ``name``'s primitives, stacked."""
    gltf = pygltflib.GLTF2().load(str(path))
    glb = Glb(path)
    mesh = gltf.meshes[next(n.mesh for n in gltf.nodes if n.name == name)]
    deltas = [np.concatenate([glb.accessor(p.targets[t]["COLOR_0"]) for p in mesh.primitives])
              for t in range(len(mesh.primitives[0].targets))]
    return glb.attribute(name, "COLOR_0"), deltas


def test_the_export_gives_each_target_its_corners_light(lit_box, tmp_path):
    """Each file vertex's COLOR_0 is its corner's at the basis, plus its target's delta
    the corner's with the key at 1 (Blender's relight, clamped); validator-clean."""
    obj, key = lit_box
    scene, mesh = bpy.context.scene, obj.data
    scene.prt.exposure = -1.0
    key.value = 0.0
    basis = np.clip(scenes.relit(scene, obj)[0], 0.0, 1.0)
    key.value = 1.0
    leaned = np.clip(scenes.relit(scene, obj)[0], 0.0, 1.0)
    key.value = 0.0
    assert np.abs(leaned - basis).max() > 0.05
    path = tmp_path / "box.glb"
    scenes.select_only(obj)
    assert bpy.ops.prt.export_gltf(filepath=str(path), include_transfer=True, use_selection=True) == {"FINISHED"}
    report = validate(path)[0]
    assert report["errors"] == 0 and report["warnings"] == 0, report["messages"]
    base, (delta,) = _target_colors(path, obj.name)
    corner_vertex = np.empty(len(mesh.loops), dtype=np.int32)
    mesh.loops.foreach_get("vertex_index", corner_vertex)
    normals = np.empty(len(mesh.loops) * 3, dtype=np.float32)
    mesh.corner_normals.foreach_get("vector", normals)
    where = np.concatenate([scenes.positions(mesh)[corner_vertex], normals.reshape(-1, 3)], axis=1)
    glb = Glb(path)
    file_where = np.concatenate([to_blender(glb.attribute(obj.name, "POSITION")),
                                 to_blender(glb.attribute(obj.name, "NORMAL"))], axis=1)
    file_values = np.concatenate([base[:, :3], base[:, :3] + delta[:, :3]], axis=1)
    expected = matched(file_where, file_values, where, np.concatenate([basis, leaned], axis=1), tol=1e-4)
    np.testing.assert_allclose(file_values, expected, atol=1e-6)
    assert len(base) == _rows(mesh)  # one file vertex per row


def _flip_above(obj, height: float) -> None:
    """A geometry-nodes modifier on ``obj`` that flips the faces whose centre is above
    ``height``: every vertex kept, the corners' order changed where it flips."""
    tree = bpy.data.node_groups.new("Flip above", "GeometryNodeTree")
    tree.interface.new_socket("Geometry", in_out="INPUT", socket_type="NodeSocketGeometry")
    tree.interface.new_socket("Geometry", in_out="OUTPUT", socket_type="NodeSocketGeometry")
    nodes, links = tree.nodes, tree.links
    flip = nodes.new("GeometryNodeFlipFaces")
    height_of = nodes.new("ShaderNodeSeparateXYZ")
    above = nodes.new("FunctionNodeCompare")
    above.data_type, above.operation = "FLOAT", "GREATER_THAN"
    above.inputs[1].default_value = height
    links.new(nodes.new("NodeGroupInput").outputs[0], flip.inputs["Mesh"])
    links.new(nodes.new("GeometryNodeInputPosition").outputs[0], height_of.inputs[0])
    links.new(height_of.outputs["Z"], above.inputs[0])
    links.new(above.outputs[0], flip.inputs["Selection"])
    links.new(flip.outputs[0], nodes.new("NodeGroupOutput").inputs[0])
    obj.modifiers.new("Flip", "NODES").node_group = tree


def test_a_mesh_whose_faces_change_with_its_key_bakes_per_vertex(scene):
    """A modifier flips the top faces once the key lifts them: the shapes' corners
    differ, so no one set of rows fits them all; per vertex, with the reason."""
    turned_forest(scene)
    obj = flat_box(levels=1)
    obj.shape_key_add(name="Basis")
    key = obj.shape_key_add(name="Lift")
    co = scenes.positions(obj.data)
    co[co[:, 2] > 0.9, 2] = 2.0
    key.data.foreach_set("co", co.astype(np.float32).ravel())
    _flip_above(obj, 1.5)
    scenes.select_only(obj)
    assert bpy.ops.prt.bake(order=3, rays=32, bounces=0) == {"FINISHED"}
    mesh = obj.data
    assert mesh.color_attributes["PRT"].domain == "POINT" and "_prt_rows" not in mesh
    assert "no one set of rows per vertex and normal fits every shape's corners" in mesh.prt.summary
    assert len(scenes.colors(mesh)) == len(mesh.vertices)


def test_the_viewer_relights_the_corners_at_key_values_as_blender(addon, tmp_path):
    """The browser viewer's colours per file vertex, at a value between the baked shapes,
    at 1 and at the basis, equal Blender's relight of each corner (within 1e-3)."""
    scene = _viewer_scene()
    obj, _ = _leaning_box()
    scenes.select_only(obj)
    assert bpy.ops.prt.bake(order=4, rays=64, bounces=0) == {"FINISHED"}
    states = ({"Lean": 0.5}, {"Lean": 1.0}, {})
    expected = []
    for values in states:
        obj.data.shape_keys.key_blocks["Lean"].value = values.get("Lean", 0.0)
        expected.append(scenes.relit(scene, obj)[0] / 2.0 ** EXPOSURE)
    obj.data.shape_keys.key_blocks["Lean"].value = 0.0
    path = tmp_path / "box.glb"
    assert bpy.ops.prt.export_gltf(filepath=str(path), include_transfer=True) == {"FINISHED"}
    load = browser_viewer({"loads": [{"file": path, "angles": [],
                                      "states": [[[0, 0, v.get("Lean", 0.0)]] for v in states]}]}, tmp_path)["loads"][0]
    assert load["errors"] == [] and "error" not in load, load
    corner_vertex = np.empty(len(obj.data.loops), dtype=np.int32)
    obj.data.loops.foreach_get("vertex_index", corner_vertex)
    where = scenes.positions(obj.data)[corner_vertex]
    for state, blender in enumerate(expected):
        page, mesh = _page(load, state, obj.name)
        assert len(page) == _rows(obj.data)
        want = matched(to_blender(np.array(mesh["positions"]).reshape(-1, 3)), page, where, blender)
        np.testing.assert_allclose(page, want, rtol=1e-3, atol=1e-3 * np.abs(blender).mean())


@pytest.mark.parametrize("frame", [5, 4])
def test_baked_frames_keep_the_rows_of_every_frame(scene, frame):
    """A flat box bent by an animated Simple Deform: the bend parts faces that were one
    plane, so every baked frame keeps a row per normal a vertex has in any frame; at a
    baked frame and between two, each corner is lit as Cycles lights that frame."""
    turned_forest(scene)
    obj = flat_box(levels=2)
    bend = obj.modifiers.new("Bend", "SIMPLE_DEFORM")
    bend.deform_method, bend.deform_axis = "BEND", "Z"
    for key_frame, degrees in ((1, 0.0), (5, 60.0)):
        bend.angle = np.radians(degrees)
        obj.keyframe_insert('modifiers["Bend"].angle', frame=key_frame)
    scene.frame_set(1)
    scenes.select_only(obj)
    assert bpy.ops.prt.bake(order=6, rays=1024, bounces=0, effects="SHADOWED", frame_step=2, frame_start=1,
                            frame_end=5) == {"FINISHED"}
    mesh = obj.data
    assert mesh.color_attributes["PRT"].domain == "CORNER" and _rows(mesh) > 150  # 150 unbent
    assert "every shape keeps these rows" in mesh.prt.summary
    scene.frame_set(frame)  # 5 baked, 4 between the baked 3 and 5
    ours = scenes.relit(scene, obj)[0]
    err = scenes.relative_error(ours, cycles_corners(scene, obj, samples=1024))
    print(f"bent box at frame {frame}, {_rows(mesh)} rows: median {np.median(err):.2%}, "
          f"p95 {np.percentile(err, 95):.2%}")
    assert np.median(err) < 0.015 and np.percentile(err, 95) < 0.05


def test_a_crease_only_a_key_makes_gets_its_rows(scene):
    """A flat-shaded grid, one plane at its basis, folded 60 degrees by its key: the fold
    line's 41 vertices get a row per side (they have two normals at 1), no other; at 1
    its corners are lit as Cycles lights them, and at the basis both rows of a vertex
    alike (one normal there)."""
    turned_forest(scene)
    obj, key = scenes.fold_grid(60.0)
    obj.data.shade_flat()
    scenes.select_only(obj)
    assert bpy.ops.prt.bake(order=6, rays=1024, bounces=0, effects="SHADOWED") == {"FINISHED"}
    mesh = obj.data
    assert _rows(mesh) == 41 * 41 + 41
    key.value = 1.0
    ours = scenes.relit(scene, obj)[0]
    err = scenes.relative_error(ours, cycles_corners(scene, obj, samples=1024))
    print(f"flat grid folded 60 deg: median {np.median(err):.2%}, p95 {np.percentile(err, 95):.2%}")
    assert np.median(err) < 0.015 and np.percentile(err, 95) < 0.05
    key.value = 0.0
    flat = scenes.relit(scene, obj)[0]
    rows = np.empty(len(mesh.loops), dtype=np.int32)
    mesh.attributes["_prt_row"].data.foreach_get("value", rows)
    corner_vertex = np.empty(len(mesh.loops), dtype=np.int32)
    mesh.loops.foreach_get("vertex_index", corner_vertex)
    fold = rows >= len(mesh.vertices)  # the corners on the fold line's second rows
    first = {v: i for i, v in enumerate(corner_vertex) if not fold[i]}
    pairs = np.array([(i, first[v]) for i, v in enumerate(corner_vertex) if fold[i]])
    np.testing.assert_allclose(flat[pairs[:, 0]], flat[pairs[:, 1]], rtol=0.02)
