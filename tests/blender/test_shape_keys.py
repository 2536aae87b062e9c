"""Shape keys baked each (issue 20): the basis and every key alone (at 1, and at
in-betweens where a key turns the surface far), blended live by the keys' values with
each baked transfer turned with the surface."""

import json
import sys

import bpy
import numpy as np
import pytest

import scenes
from installed import MODULE


def _operators():
    return sys.modules[MODULE].operators


def _kinds(problems):
    return {p.kind.name for p in problems}


def test_a_key_at_one_is_its_fresh_bake_and_zero_the_basis_bit_for_bit(scene):
    """Relit at value 1 the colours are those of a fresh bake of the key's shape, at 0 of
    the basis, to the bit, a Sun lamp's shadows included (traced on the surface shown)."""
    scenes.world_with_hdri(scene, "forest")
    scenes.sun_lamp(scene, (0.3, -0.2, 1.0), 3.0)
    obj, key = scenes.fold_grid(90)
    key.value = 0.5
    scenes.select_only(obj)
    assert bpy.ops.prt.bake(order=4, rays=64) == {"FINISHED"}
    assert obj.data.prt.shapes and obj.data.attributes.get("_prt_s01_000") is not None
    flat, folded = scenes.baked_copy_at(obj, {"Fold": 0.0}), scenes.baked_copy_at(obj, {"Fold": 1.0})
    for value, fresh in ((1.0, folded), (0.0, flat)):
        key.value = value
        colours, problems = scenes.relit(scene, obj)
        assert "RESHAPED" not in _kinds(problems), problems
        assert np.array_equal(colours, scenes.colors(fresh.data)), value


def test_a_key_that_turns_the_surface_far_gets_in_betweens_and_the_report_says_so(scene, capfd):
    """90 degrees of fold: three shapes per key (a shape per 30 degrees), each exact at
    its own value; 30 degrees: the key at 1 alone. The report names every shape and its
    time, the panel what the mesh holds."""
    scenes.world_with_hdri(scene, "forest")
    far, far_key = scenes.fold_grid(90, "Far")
    near, _ = scenes.fold_grid(30, "Near")
    for obj in (far, near):
        scenes.select_only(obj)
        assert bpy.ops.prt.bake(order=3, rays=32) == {"FINISHED"}
    out = capfd.readouterr().out
    # Its straight-line fold has turned atan(t / (1 - t)) at value t: 30 and 60 deg at 0.366 and 0.634.
    assert "Far: baked 4 shapes, the basis (" in out and "'Fold' at 0.37 " in out and "'Fold' at 0.63 " in out
    assert ("'Fold' turns the surface by up to 90 deg: baked at 0.37, 0.63 too, where it has turned by equal parts "
            "(a shape per 30 deg of turn)") in out
    assert "Near: baked 2 shapes, the basis (" in out and "'Fold' at 1.00 " in out and "Near: 'Fold' at 0.50" not in out
    words = _operators().data.shape_keys.words(far.data.prt)
    assert words == "Baked at the basis and 1 shape key and 2 in-betweens: the light follows the keys' values"
    third = json.loads(far.data.prt.shapes)["samples"][0][1]
    assert third == pytest.approx(np.tan(np.radians(30)) / (1 + np.tan(np.radians(30))), abs=2e-3)
    fresh = scenes.baked_copy_at(far, {"Fold": third}, {"order": 3, "rays": 32})
    far_key.value = third
    colours, _ = scenes.relit(scene, far)
    assert np.array_equal(colours, scenes.colors(fresh.data))


def test_keys_that_shade_each_other_are_baked_together_and_exact_there(scene, capfd):
    """Two halves folding up toward each other: their sum misses the sky each takes from
    the other, so they are baked together at every pair of their samples, each key's
    in-betweens closer (a shape per 22.5 deg: 4 x 4), blended by the sum of their values;
    a shape of that grid is a fresh bake of it, bit for bit. Two halves folding down,
    away from each other, are not: the report says which and why."""
    scenes.world_with_hdri(scene, "forest")
    v, _ = scenes.fold_grid(90, "V", keys=("Fold", "Left"))
    apart, _ = scenes.fold_grid(-30, "Apart", keys=("Fold", "Left"))
    for obj in (v, apart):
        scenes.select_only(obj)
        assert bpy.ops.prt.bake(order=3, rays=32) == {"FINISHED"}
    out = capfd.readouterr().out
    joint = [s for s in json.loads(v.data.prt.shapes)["samples"] if isinstance(s[0], list)]
    assert len(joint) == 16 and "V: 'Fold' and 'Left' shade each other (" in out, out
    assert "baked together at 16 shapes, blended by the sum of their values" in out
    assert "V: baked 25 shapes (16 of keys together)" in out
    assert ("V: 'Left' turns the surface by up to 90 deg: baked at 0.29, 0.50, 0.71 too, where it has turned by "
            "equal parts (a shape per 22.5 deg of turn: it is baked together with another key)") in out
    assert json.loads(v.data.prt.shapes)["diagonals"] == [[1, 2, "falling"]]
    assert not [s for s in json.loads(apart.data.prt.shapes)["samples"] if isinstance(s[0], list)]
    assert "Apart: baked 3 shapes, the basis" in out
    assert _operators().data.shape_keys.words(v.data.prt) == (
        "Baked at the basis and 2 shape keys and 6 in-betweens, 16 of keys together: the light follows the keys' "
        "values")
    (_, fold), (_, left) = joint[1]  # Fold at its first in-between, Left at its second
    at = {"Fold": fold, "Left": left}
    fresh = scenes.baked_copy_at(v, at, {"order": 3, "rays": 32})
    for name, value in at.items():
        v.data.shape_keys.key_blocks[name].value = value
    colours, problems = scenes.relit(scene, v)
    assert np.array_equal(colours, scenes.colors(fresh.data)), problems
    for nudge in ((1e-4, 0.0), (0.0, -1e-4), (-1e-4, 1e-4), (1e-4, 1e-4)):  # from each cell and triangle around it
        for (name, value), d in zip(at.items(), nudge, strict=True):
            v.data.shape_keys.key_blocks[name].value = value + d
        assert np.abs(scenes.relit(scene, v)[0] - colours).max() < 1e-3, nudge


def test_blending_is_continuous_in_the_value(scene):
    """Colours move little for a small change of value, across and between the baked
    values, and never jump."""
    scenes.world_with_hdri(scene, "forest")
    obj, key = scenes.fold_grid(90)
    scenes.select_only(obj)
    assert bpy.ops.prt.bake(order=4, rays=64) == {"FINISHED"}
    values = np.linspace(0.0, 1.0, 61)
    seen = []
    for value in values:
        key.value = value
        seen.append(scenes.relit(scene, obj)[0])
    steps = np.array([np.abs(b - a).max() for a, b in zip(seen[:-1], seen[1:], strict=True)])
    span = np.abs(seen[-1] - seen[0]).max()
    assert span > 0.3
    assert steps.max() < 0.25 * span, steps  # no jump at a baked value (1/3, 2/3) or between
    key.value = 1.0 - 1e-6
    assert np.abs(scenes.relit(scene, obj)[0] - seen[-1]).max() < 1e-3


def _edges(mesh, positions):
    """Each vertex's edge to the other end of its first edge (lowest edge index)."""
    pairs = np.empty(len(mesh.edges) * 2, np.int64)
    mesh.edges.foreach_get("vertices", pairs)
    pairs = pairs.reshape(-1, 2)
    neighbour = np.arange(len(mesh.vertices))
    for a, b in pairs[::-1]:  # the first edge of each vertex written last
        neighbour[a], neighbour[b] = b, a
    return positions[neighbour] - positions


def test_muted_keys_relative_keys_and_vertex_groups_are_baked_as_blender_evaluates_them(scene):
    """A key limited by a vertex group and a key relative to another are each baked on the
    shape Blender shows for it alone (its stored edges are those of Blender's evaluated
    positions); a muted key lights as if at 0, bit for bit."""
    scenes.world_with_hdri(scene, "forest")
    obj, fold = scenes.fold_grid(60, keys=("Fold", "Left"))
    left = obj.data.shape_keys.key_blocks["Left"]
    group = obj.vertex_groups.new(name="Front")
    front = [v.index for v in obj.data.vertices if v.co.y > 0.0]
    group.add(front, 1.0, "REPLACE")
    fold.vertex_group = "Front"
    left.relative_key = fold
    scenes.select_only(obj)
    assert bpy.ops.prt.bake(order=3, rays=32) == {"FINISHED"}
    baked = _operators().data.shape_keys.read_record(obj.data.prt)
    mesh_io = _operators().data.mesh_io
    for j, (k, value) in enumerate(baked["samples"], start=1):
        if value != 1.0:
            continue
        for other in obj.data.shape_keys.key_blocks[1:]:
            other.value = 0.0
        obj.data.shape_keys.key_blocks[k].value = 1.0
        bpy.context.view_layer.update()
        shown = obj.evaluated_get(bpy.context.evaluated_depsgraph_get()).data
        expected = _edges(obj.data, scenes.positions(shown))
        stored = mesh_io.read_vectors(obj.data, mesh_io.shape_names(j)[3])
        assert np.abs(stored - expected).max() < 1e-6, obj.data.shape_keys.key_blocks[k].name
    moved = scenes.positions(shown)[np.array(front)] - scenes.positions(obj.data)[np.array(front)]
    assert np.abs(moved).max() > 0.1  # 'Left' relative to 'Fold' moves the front back
    for key in obj.data.shape_keys.key_blocks[1:]:
        key.value = 0.0
    fold.value = 0.7
    at_zero = scenes.relit(scene, obj)[0]
    left.value, left.mute = 0.8, True
    assert np.array_equal(scenes.relit(scene, obj)[0], at_zero)
    left.mute = False
    assert not np.array_equal(scenes.relit(scene, obj)[0], at_zero)


def test_a_key_change_relights_live_and_only_a_modifier_change_is_reshaped(scene):
    """A slider change relights through the depsgraph, with no RESHAPED warning; an
    animated value and a driver relight at each frame; a modifier change still warns."""
    scenes.world_with_hdri(scene, "forest")
    obj, key = scenes.fold_grid(45)
    scenes.select_only(obj)
    assert bpy.ops.prt.bake(order=3, rays=32) == {"FINISHED"}
    before = scenes.colors(obj.data).copy()
    key.value = 0.6
    bpy.context.view_layer.update()  # the depsgraph handler relights
    after = scenes.colors(obj.data).copy()
    assert np.abs(after - before).max() > 0.05
    assert np.array_equal(after, scenes.relit(scene, obj)[0])
    assert "RESHAPED" not in _kinds(scenes.relit(scene, obj)[1])
    key.value = 0.0
    key.keyframe_insert("value", frame=1)
    key.value = 1.0
    key.keyframe_insert("value", frame=11)
    scene.frame_set(6)
    animated = scenes.colors(obj.data).copy()
    value = key.value
    assert 0.2 < value < 0.8
    scene.frame_set(1)
    obj.data.shape_keys.animation_data_clear()
    key.value = value
    assert np.array_equal(scenes.relit(scene, obj)[0], animated)
    obj.modifiers.new("Wave", "WAVE")
    assert "RESHAPED" in _kinds(scenes.relit(scene, obj)[1])


def test_a_driven_key_is_baked_at_its_own_shape_and_followed_live(scene):
    """A driver holds the key's value; the bake still poses the key alone (drivers held),
    puts the driver back, and the relight follows what the driver gives."""
    scenes.world_with_hdri(scene, "forest")
    obj, key = scenes.fold_grid(45)
    obj["amount"] = 0.25
    fcurve = key.driver_add("value")
    fcurve.driver.type = "AVERAGE"
    var = fcurve.driver.variables.new()
    var.targets[0].id = obj
    var.targets[0].data_path = '["amount"]'
    bpy.context.view_layer.update()
    assert key.value == pytest.approx(0.25)
    scenes.select_only(obj)
    assert bpy.ops.prt.bake(order=3, rays=32) == {"FINISHED"}
    assert not fcurve.mute and key.value == pytest.approx(0.25)
    mesh_io = _operators().data.mesh_io
    samples = _operators().data.shape_keys.read_record(obj.data.prt)["samples"]
    assert samples == [[1, pytest.approx(0.5, abs=1e-6)], [1, 1.0]]  # 45 degrees of turn: an in-between halfway
    stored = mesh_io.read_vectors(obj.data, mesh_io.shape_names(2)[3])
    assert np.abs(stored - _edges(obj.data, _key_co(key))).max() < 1e-6  # the key's own shape, not the driver's
    driven = scenes.relit(scene, obj)[0]
    obj["amount"] = 0.75
    bpy.context.view_layer.update()
    assert key.value == pytest.approx(0.75)
    assert not np.array_equal(scenes.colors(obj.data), driven)


def _key_co(key):
    co = np.empty(len(key.data) * 3, np.float32)
    key.data.foreach_get("co", co)
    return co.reshape(-1, 3)


def test_editing_a_key_after_the_bake_makes_the_mesh_stale_with_a_message(scene):
    scenes.uniform_world(scene)
    obj, key = scenes.fold_grid(45, size=11)
    scenes.select_only(obj)
    assert bpy.ops.prt.bake(order=2, rays=16) == {"FINISHED"}
    key.value = 0.5
    scenes.relit(scene, obj)
    co = _key_co(key)
    co[:, 2] += 0.1
    key.data.foreach_set("co", co.ravel())
    bpy.context.view_layer.update()
    done, problems = _operators().live.relight.relight_objects(scene, [obj])
    assert done == [] and [p.kind.name for p in problems] == ["STALE"], problems
    assert "its shape key Fold changed since the bake, which baked each key; re-bake" in problems[0].text
    scenes.select_only(obj)
    assert bpy.ops.prt.bake(order=2, rays=16) == {"FINISHED"}
    assert "STALE" not in _kinds(scenes.relit(scene, obj)[1])


def test_save_reopen_and_undo_keep_the_shapes(scene, tmp_path):
    """The shapes persist in the .blend: reopened, a key change relights as before the
    save; undoing the bake takes every shape away."""
    scenes.world_with_hdri(scene, "forest")
    obj, key = scenes.fold_grid(90, size=21)
    scenes.select_only(obj)
    bpy.ops.ed.undo_push(message="Before")
    assert bpy.ops.prt.bake("EXEC_DEFAULT", True, order=3, rays=32) == {"FINISHED"}
    key.value = 0.4
    kept = scenes.relit(scene, obj)[0]
    path = tmp_path / "keys.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    bpy.ops.wm.open_mainfile(filepath=str(path))
    obj = bpy.data.objects["Grid"]
    key = obj.data.shape_keys.key_blocks["Fold"]
    assert np.array_equal(scenes.relit(bpy.context.scene, obj)[0], kept)
    key.value = 0.9
    assert not np.array_equal(scenes.relit(bpy.context.scene, obj)[0], kept)
    with bpy.context.temp_override(window=bpy.context.window_manager.windows[0]):
        bpy.ops.ed.undo_push(message="After reopen")
    scenes.select_only(obj)
    assert bpy.ops.prt.bake("EXEC_DEFAULT", True, order=2, rays=16, shape_keys="SHOWN") == {"FINISHED"}
    assert obj.data.attributes.get("_prt_s01_000") is None and not obj.data.prt.shapes
    with bpy.context.temp_override(window=bpy.context.window_manager.windows[0]):
        assert bpy.ops.ed.undo() == {"FINISHED"}
    obj = bpy.data.objects["Grid"]
    assert obj.data.attributes.get("_prt_s01_000") is not None and obj.data.prt.shapes


def test_a_bake_of_every_key_over_the_memory_budget_is_refused_with_the_figure(scene):
    scenes.uniform_world(scene)
    obj, _ = scenes.fold_grid(90)
    scenes.select_only(obj)
    with pytest.raises(RuntimeError, match=r"Baking each shape keeps 4 transfers \(0\.\d\d GiB") as err:
        bpy.ops.prt.bake(order=12, rays=16, memory_gib=0.01)
    assert "shape_keys='SHOWN'" in str(err.value)
    assert not obj.data.prt.is_baked and not [a for a in obj.data.attributes if a.name.startswith("_prt_")]


def test_in_a_ui_session_a_key_change_keeps_its_shadows_until_the_keys_rest(scene, monkeypatch):
    """While a slider moves, the sun's shadows stay those of the last shape at rest (a
    new shape's ray scene costs the most); once the keys rest the relight traces them
    on the shape shown, and then equals a relight from a fresh read."""
    live = _operators().live.relight
    monkeypatch.setattr(live, "_progressive", lambda: True)
    scenes.world_with_hdri(scene, "forest")
    scenes.sun_lamp(scene, (1.0, 0.0, 0.4), 5.0)
    obj, key = scenes.fold_grid(90)
    key.value = 0.3
    scenes.select_only(obj)
    assert bpy.ops.prt.bake(order=3, rays=32) == {"FINISHED"}
    key.value = 0.9
    bpy.context.view_layer.update()  # the handler: a first answer
    first = scenes.colors(obj.data).copy()
    assert bpy.app.timers.is_registered(live.lamps_at_rest)
    live._rough["since"] -= live.REST_SECONDS
    assert live.lamps_at_rest() is None
    rested = scenes.colors(obj.data).copy()
    monkeypatch.setattr(live, "_progressive", lambda: False)
    done, _ = live.relight_objects(scene, [obj], verify=True)
    assert done == [obj.name]
    assert np.array_equal(scenes.colors(obj.data), rested)
    assert np.abs(first - rested).max() > 0.05  # the fold's own shadow, traced once at rest
    if bpy.app.timers.is_registered(live.lamps_at_rest):
        bpy.app.timers.unregister(live.lamps_at_rest)
