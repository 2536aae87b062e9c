"""Baked frames (issue 20): ``frame_step=N`` bakes the surface shown every N frames and
the relight blends the two baked frames around the frame shown."""

import sys

import bpy
import numpy as np
import pytest

import scenes
from installed import MODULE


def _tube(rings=41, segments=32, height=2.0, radius=0.25, name="Column"):
    """A closed-sided tube along +Z from 0 to ``height`` (no caps), as a new mesh object."""
    z = np.linspace(0.0, height, rings)
    a = np.linspace(0.0, 2.0 * np.pi, segments, endpoint=False)
    zz, aa = np.meshgrid(z, a, indexing="ij")
    co = np.stack([radius * np.cos(aa), radius * np.sin(aa), zz], axis=-1).reshape(-1, 3)
    faces = []
    for r in range(rings - 1):
        for s in range(segments):
            t = (s + 1) % segments
            faces.append((r * segments + s, r * segments + t, (r + 1) * segments + t, (r + 1) * segments + s))
    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata(co.tolist(), [], faces)
    mesh.shade_smooth()
    obj = bpy.data.objects.new(name, mesh)
    bpy.context.scene.collection.objects.link(obj)
    scenes.white_diffuse(obj, (0.8, 0.8, 0.8))
    return obj


def _bending_column(scene, last_frame=21):
    """A tube bent by an armature's top bone through 90 degrees from frame 1 to
    ``last_frame`` (linear), its weights blending over the middle fifth."""
    column = _tube()
    rig = bpy.data.objects.new("Rig", bpy.data.armatures.new("Rig"))
    scene.collection.objects.link(rig)
    bpy.context.view_layer.objects.active = rig
    bpy.ops.object.mode_set(mode="EDIT")
    bottom = rig.data.edit_bones.new("Bottom")
    bottom.head, bottom.tail = (0.0, 0.0, 0.0), (0.0, 0.0, 1.0)
    top = rig.data.edit_bones.new("Top")
    top.head, top.tail = (0.0, 0.0, 1.0), (0.0, 0.0, 2.0)
    bpy.ops.object.mode_set(mode="OBJECT")
    z = scenes.positions(column.data)[:, 2]
    w = np.clip((z - 0.8) / 0.4, 0.0, 1.0)
    w = w * w * (3.0 - 2.0 * w)
    upper, lower = column.vertex_groups.new(name="Top"), column.vertex_groups.new(name="Bottom")
    for i, weight in enumerate(w):  # test set-up, 1,312 vertices
        upper.add([i], float(weight), "REPLACE")
        lower.add([i], float(1.0 - weight), "REPLACE")
    column.modifiers.new("Armature", "ARMATURE").object = rig
    bone = rig.pose.bones["Top"]
    bone.rotation_mode = "XYZ"
    for frame, angle in ((1, 0.0), (last_frame, np.pi / 2)):
        bone.rotation_euler = (angle, 0.0, 0.0)
        bone.keyframe_insert("rotation_euler", frame=frame)
    _linear(rig)
    scene.frame_start, scene.frame_end = 1, last_frame
    scene.frame_set(1)
    return column, rig


def _linear(obj):
    action = obj.animation_data.action
    curves = action.fcurves if hasattr(action, "fcurves") else [
        c for layer in action.layers for strip in layer.strips for bag in strip.channelbags for c in bag.fcurves]
    for curve in curves:
        for point in curve.keyframe_points:
            point.interpolation = "LINEAR"


def _operators():
    return sys.modules[MODULE].operators


def _fresh_at(obj, frame, bake):
    """The colours of a fresh bake of ``obj`` as shown at ``frame`` (a copy of it, baked
    alone), then the copy hidden."""
    scene = bpy.context.scene
    scene.frame_set(frame)
    twin = obj.copy()
    twin.data = obj.data.copy()
    twin.name = f"{obj.name} at {frame}"
    scene.collection.objects.link(twin)
    scenes.select_only(twin)
    assert bpy.ops.prt.bake(**bake) == {"FINISHED"}
    colours = scenes.colors(twin.data).copy()
    bpy.data.objects.remove(twin)
    return colours


def test_frame_step_bakes_every_nth_frame_and_the_relight_follows_the_animation(scene, capfd):
    scenes.world_with_hdri(scene, "forest")
    column, _ = _bending_column(scene)
    scene.frame_set(4)
    scenes.select_only(column)
    assert bpy.ops.prt.bake(order=3, rays=32, frame_step=5) == {"FINISHED"}
    assert scene.frame_current == 4  # put back
    assert "Column: baked 5 frames (1, 6, 11, 16, 21)" in capfd.readouterr().out
    assert _operators().data.shape_keys.words(column.data.prt) == ("Baked at 5 frames, 1 to 21: the light follows the "
                                                               "animation")
    fresh = _fresh_at(column, 11, {"order": 3, "rays": 32})
    scene.frame_set(11)
    colours, problems = scenes.relit(scene, column)
    assert np.array_equal(colours, fresh)
    assert not [p for p in problems if p.kind.name == "RESHAPED"]
    scene.frame_set(13)
    between, problems = scenes.relit(scene, column)
    assert not [p for p in problems if p.kind.name == "RESHAPED"]
    assert np.abs(between - colours).max() > 0.01
    scene.frame_end = 30
    scene.frame_set(25)
    _, problems = scenes.relit(scene, column)
    assert any("its frame (baked from 1 to 21) changed since the bake" in p.text for p in problems), problems


def test_a_frame_step_that_gives_one_frame_is_refused(scene):
    scenes.uniform_world(scene)
    column, _ = _bending_column(scene)
    scenes.select_only(column)
    with pytest.raises(RuntimeError, match="Baked frames need at least two frames"):
        bpy.ops.prt.bake(order=2, rays=8, frame_step=5, frame_start=3, frame_end=3)
    assert not column.data.prt.is_baked


@pytest.mark.skipif(bpy.app.version < (5, 0, 0), reason="the aims were measured with Blender 5.0")
def test_a_frame_between_baked_frames_against_cycles(scene):
    """Issue 20's aim: the column bending through 90 degrees over 20 frames,
    frame_step=5, at frame 8 (between 6 and 11): p95 <= 8 % against Cycles; beside it a
    fresh bake of frame 8 (the floor) and the bake of frame 1 alone (before this issue)."""
    scenes.world_with_hdri(scene, "forest")
    column, _ = _bending_column(scene)
    settings = {"order": 6, "rays": 512}
    scenes.select_only(column)
    assert bpy.ops.prt.bake(**settings, frame_step=5) == {"FINISHED"}
    scene.frame_set(8)
    blended, _ = scenes.relit(scene, column)
    cycles = scenes.cycles_diffuse_bake(scene, column, samples=1024)
    fresh = _fresh_at(column, 8, settings)
    scene.frame_set(1)
    first = _fresh_at(column, 1, settings)
    scene.frame_set(8)
    figures = {}
    for label, colours in (("frames blended", blended), ("fresh bake of frame 8", fresh),
                           ("frame 1 only", first)):
        err = scenes.relative_error(colours, cycles)
        figures[label] = (float(np.median(err)), float(np.percentile(err, 95)))
    print("column bent 90 deg over frames 1-21, frame_step=5, at frame 8, against Cycles 1024: " +
          "; ".join(f"{k} {m:.2%} / {p:.2%}" for k, (m, p) in figures.items()))
    assert figures["frames blended"][1] <= 0.08, figures


def test_ten_frames_of_a_30k_vertex_mesh_at_order_5_fit_the_blend_and_reopen(scene, tmp_path):
    """Storage per frame: a 173 x 173 grid (29,929 vertices) folding by an animated key
    over 10 frames, frame_step=1, order 5: the .blend saves, reopens and relights each
    frame as before; the file's size per frame is printed."""
    scenes.uniform_world(scene)
    bpy.ops.mesh.primitive_grid_add(x_subdivisions=172, y_subdivisions=172, size=2.0)
    grid = bpy.context.object
    grid.shape_key_add(name="Basis")
    key = grid.shape_key_add(name="Bend")
    co = scenes.positions(grid.data).astype(np.float64)
    co[:, 2] = 0.5 * np.maximum(co[:, 0], 0.0) ** 2
    key.data.foreach_set("co", co.astype(np.float32).ravel())
    for frame, value in ((1, 0.0), (10, 1.0)):
        key.value = value
        key.keyframe_insert("value", frame=frame)
    scene.frame_start, scene.frame_end = 1, 10
    scene.frame_set(1)
    scenes.select_only(grid)
    assert bpy.ops.prt.bake(order=5, rays=8, bounces=0, frame_step=1) == {"FINISHED"}
    scene.frame_set(7)
    before = scenes.relit(scene, grid)[0]
    empty = tmp_path / "empty.blend"
    path = tmp_path / "frames.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path), compress=False)
    bpy.ops.wm.open_mainfile(filepath=str(path))
    grid = bpy.data.objects["Grid"]
    assert bpy.context.scene.frame_current == 7
    assert np.array_equal(scenes.relit(bpy.context.scene, grid)[0], before)
    grid.data.prt.shapes = ""
    for name in [a.name for a in grid.data.attributes if a.name.startswith("_prt_")]:
        grid.data.attributes.remove(grid.data.attributes[name])
    bpy.ops.wm.save_as_mainfile(filepath=str(empty), compress=False)
    per_frame = (path.stat().st_size - empty.stat().st_size) / 10
    print(f"10 frames of {len(grid.data.vertices):,} vertices at order 5, grey: {path.stat().st_size / 2**20:.1f} MiB "
          f"file, {per_frame / 2**20:.2f} MiB per frame ({per_frame / len(grid.data.vertices):.0f} bytes per vertex)")
    assert 0.8 < per_frame / (len(grid.data.vertices) * (25 + 6) * 4) < 1.2  # transfer, normal, edge: float32


def test_undo_takes_a_frame_bake_away(scene):
    scenes.uniform_world(scene)
    column, _ = _bending_column(scene)
    scenes.select_only(column)
    bpy.ops.ed.undo_push(message="Before")
    assert bpy.ops.prt.bake("EXEC_DEFAULT", True, order=2, rays=8, frame_step=10) == {"FINISHED"}
    assert bpy.data.objects["Column"].data.attributes.get("_prt_s01_edge") is not None
    with bpy.context.temp_override(window=bpy.context.window_manager.windows[0]):
        assert bpy.ops.ed.undo() == {"FINISHED"}
    mesh = bpy.data.objects["Column"].data
    assert not mesh.prt.is_baked and not mesh.prt.shapes
    assert not [a.name for a in mesh.attributes if a.name.startswith("_prt_")]
    assert bpy.context.scene.frame_current == 1
