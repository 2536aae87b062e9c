"""Light per face corner where the shading splits (``operators/data/corners.py``):
flat faces, sharp edges, against Cycles baked to a CORNER colour attribute; a smooth
mesh keeps the POINT domain; the rows survive a save, relight live and leave in glTF
one per glTF vertex."""

import math

import bpy
import numpy as np
import pytest
from corner_scenes import bake, corner_colors, cycles_corners, cylinder, flat_box, turned_forest

import scenes
from gltf_readers import Glb, matched, to_blender, validate


def test_aflat_box_is_lit_per_face_as_cycles_lights_it(scene):
    """Per vertex (one normal, one colour) this box was 2.0 % median, 96 % p95 off
    Cycles' corners: every edge vertex blended its faces' light."""
    turned_forest(scene)
    obj = flat_box()
    bake(obj, order=6, rays=512, bounces=0, effects="SHADOWED")
    ours = corner_colors(obj.data)
    cycles = cycles_corners(scene, obj)
    err = scenes.relative_error(ours, cycles)
    print(f"flat box per corner: median {np.median(err):.2%}, p95 {np.percentile(err, 95):.2%}, max {err.max():.2%}")
    assert np.median(err) < 0.015 and np.percentile(err, 95) < 0.05
    # Each face's corners share its light: one row per vertex and normal, not per corner.
    rows = len(obj.data.vertices) + len(obj.data["_prt_rows"]["vertex"])
    assert rows == 6 * 9 * 9 and len(obj.data.loops) == 1536


def test_a_smooth_mesh_keeps_the_point_domain(scene):
    turned_forest(scene)
    obj = scenes.smooth_sphere(segments=24, rings=12)
    bake(obj, order=3, rays=64, bounces=0)
    assert obj.data.color_attributes["PRT"].domain == "POINT"
    assert obj.data.attributes.get("_prt_row") is None and "_prt_rows" not in obj.data


def test_only_the_split_vertices_get_more_rows(scene):
    """A cylinder with sharp rims: each rim vertex has a side and a cap normal."""
    turned_forest(scene)
    obj = cylinder(16)
    bake(obj, order=3, rays=64, bounces=0)
    mesh = obj.data
    assert len(mesh.vertices) == 32 and len(mesh["_prt_rows"]["vertex"]) == 32
    colors = corner_colors(mesh)
    rows = np.empty(len(mesh.loops), dtype=np.int32)
    mesh.attributes["_prt_row"].data.foreach_get("value", rows)
    # Corners of one row share one colour; a rim vertex's side and cap corners differ.
    for row in np.unique(rows):
        assert np.ptp(colors[rows == row], axis=0).max() == 0.0
    assert np.unique(rows).size == 64


def test_two_materials_meeting_at_an_edge_stay_apart(scene):
    turned_forest(scene)
    obj = flat_box(levels=1)
    dark = bpy.data.materials.new("Dark")
    scenes._use_nodes(dark)
    dark.node_tree.nodes["Principled BSDF"].inputs["Base Color"].default_value = (0.1, 0.1, 0.1, 1.0)
    obj.data.materials.append(dark)
    for face in obj.data.polygons:
        face.material_index = 1 if face.normal.z > 0.5 else 0
    bake(obj, order=3, rays=64, bounces=0, effects="UNSHADOWED")
    albedo = np.concatenate([_vectors(obj.data, "_prt_albedo"),
                             np.frombuffer(obj.data["_prt_rows"]["_prt_albedo"], np.float32).reshape(-1, 3)])
    assert albedo.min() < 0.2 and albedo.max() > 0.75  # no row averages the two


def _vectors(mesh, name):
    out = np.empty(len(mesh.vertices) * 3, dtype=np.float32)
    mesh.attributes[name].data.foreach_get("vector", out)
    return out.reshape(-1, 3)


def test_the_corners_survive_a_save_and_relight_live(scene, tmp_path):
    turned_forest(scene)
    obj = flat_box(levels=2)
    bake(obj, order=4, rays=64, bounces=1)
    baked = corner_colors(obj.data)
    path = tmp_path / "box.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    name = obj.name
    bpy.ops.wm.open_mainfile(filepath=str(path))
    obj = bpy.data.objects[name]
    assert bpy.ops.prt.relight() == {"FINISHED"}
    np.testing.assert_array_equal(corner_colors(obj.data), baked)  # the bake's bits, from the file
    bpy.context.scene.prt.rotation = (0.0, 0.0, 1.0)  # the live relight
    turned = corner_colors(obj.data)
    assert np.abs(turned - baked).max() > 0.05
    bpy.context.scene.prt.rotation = (0.0, 0.0, 0.0)
    np.testing.assert_allclose(corner_colors(obj.data), baked, atol=1e-6)


def test_the_export_carries_each_corner_rows(scene, tmp_path):
    """glTF splits vertices where the corners differ: each file vertex's COLOR_0 and
    transfer are its corner's row's, and the file is validator-clean."""
    turned_forest(scene)
    scene.prt.exposure = -1.0
    obj = flat_box(levels=2)
    bake(obj, order=3, rays=64, bounces=0)
    mesh = obj.data
    assert bpy.ops.prt.export_gltf(filepath=str(tmp_path / "box.glb"), include_transfer=True) == {"FINISHED"}
    report = validate(tmp_path / "box.glb")[0]
    assert report["errors"] == 0 and report["warnings"] == 0, report["messages"]
    glb = Glb(tmp_path / "box.glb")
    rows = np.empty(len(mesh.loops), dtype=np.int32)
    mesh.attributes["_prt_row"].data.foreach_get("value", rows)
    corner_vertex = np.empty(len(mesh.loops), dtype=np.int32)
    mesh.loops.foreach_get("vertex_index", corner_vertex)
    normals = np.empty(len(mesh.loops) * 3, dtype=np.float32)
    mesh.corner_normals.foreach_get("vector", normals)
    where = np.concatenate([scenes.positions(mesh)[corner_vertex], normals.reshape(-1, 3)], axis=1)
    t0 = np.concatenate([_scalars(mesh, "_prt_000"), np.frombuffer(mesh["_prt_rows"]["_prt_000"], np.float32)])
    values = np.concatenate([np.clip(corner_colors(mesh), 0.0, 1.0), t0[rows, None]], axis=1)
    file_where = np.concatenate([to_blender(glb.attribute(obj.name, "POSITION")),
                                 to_blender(glb.attribute(obj.name, "NORMAL"))], axis=1)
    file_values = np.concatenate([glb.attribute(obj.name, "COLOR_0")[:, :3], glb.attribute(obj.name, "_PRT_000")],
                                 axis=1)
    np.testing.assert_allclose(matched(file_where, file_values, where, values, tol=1e-4), file_values,
                               atol=0.5 / 65535)  # COLOR_0 leaves as 16-bit
    assert "_PRT_ROW" not in glb.custom_attributes(obj.name)
    # Nothing of the export stays on the mesh.
    assert mesh.attributes["_prt_000"].domain == "POINT" and "_prt_rows" in mesh
    assert not [a.name for a in mesh.attributes if a.name.startswith("prt_aside")]


def _scalars(mesh, name):
    out = np.empty(len(mesh.vertices), dtype=np.float32)
    mesh.attributes[name].data.foreach_get("value", out)
    return out


@pytest.mark.parametrize("degrees", [30.0])
def test_a_ridge_is_as_dark_as_cycles_makes_it(scene, degrees):
    """A smooth ridge: Cycles lights each corner from its own face, so under a uniform
    sky of 1 the ridge gives (1 + cos 30 deg) / 2 = 0.933, not 1 (4,096 samples: 0.9324)."""
    scenes.uniform_world(scene)
    t = math.radians(degrees)
    verts = [(x, y, -abs(x) * math.tan(t)) for x in (-1, 0, 1) for y in (-1, 0, 1)]
    faces = [(0, 3, 4, 1), (1, 4, 5, 2), (3, 6, 7, 4), (4, 7, 8, 5)]
    mesh = bpy.data.meshes.new("Ridge")
    mesh.from_pydata(verts, [], faces)
    obj = bpy.data.objects.new("Ridge", mesh)
    scene.collection.objects.link(obj)
    mesh.shade_smooth()
    scenes.white_diffuse(obj)
    bake(obj, order=3, rays=4096, bounces=0, effects="SHADOWED")
    ridge = scenes.colors(mesh)[3:6].mean(axis=1)
    np.testing.assert_allclose(ridge, (1.0 + math.cos(t)) / 2.0, atol=0.01)


@pytest.mark.parametrize("kind", ["SUN", "POINT"])
def test_a_moved_lamp_relights_the_corners_as_a_fresh_bake(scene, kind):
    """A flat box on a floor, lit by a lamp: its shadows and light per corner follow the
    lamp at once, as a fresh bake of the new light would give them."""
    scenes.uniform_world(scene, strength=0.0)
    box = flat_box(levels=2)
    box.location.z = 1.0
    bpy.ops.mesh.primitive_plane_add(size=6.0)
    floor = bpy.context.active_object
    scenes.white_diffuse(floor, (0.8, 0.8, 0.8))
    if kind == "SUN":
        lamp = scenes.sun_lamp(scene, (0.4, -0.3, 1.0), 3.0)
    else:
        lamp = scenes.lamp(scene, "POINT", (2.0, -1.5, 3.0), energy=300.0, shadow_soft_size=0.1)
    scenes.select_only(box, floor)
    assert bpy.ops.prt.bake(order=3, effects="SHADOWED", rays=32) == {"FINISHED"}
    before = corner_colors(box.data)
    if kind == "SUN":
        from mathutils import Vector
        lamp.rotation_quaternion = Vector((-0.6, 0.2, 0.8)).normalized().to_track_quat("Z", "Y")
    else:
        lamp.location.x -= 2.0
    bpy.context.view_layer.update()  # the depsgraph handler relights
    moved = corner_colors(box.data)
    assert np.abs(moved - before).max() > 0.05
    scenes.select_only(box, floor)
    assert bpy.ops.prt.bake(order=3, effects="SHADOWED", rays=32) == {"FINISHED"}
    np.testing.assert_allclose(moved, corner_colors(box.data), rtol=0, atol=1e-5)
