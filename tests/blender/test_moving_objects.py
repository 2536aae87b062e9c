"""Members of a baked group that move (issue 33, ``operators/live/moves.py``): the
shadows between them follow, live, per vertex; what is not followed is said.

The references are fresh bakes through the operator, never the follow itself: a copy of
the floor (keeping its ray key) baked alone, and the group baked again where it stands."""

import json

import bpy
import numpy as np
import pytest

import scenes

SETTINGS = {"order": 4, "rays": 32, "effects": "SHADOWED", "bounces": 0}


def _transfer(mesh, order=SETTINGS["order"], prefix="_prt_"):
    """The stored transfer of a vertex bake without split rows (or its part ``prefix``
    names), (V, n2) float32."""
    out = np.empty((len(mesh.vertices), order * order), dtype=np.float32)
    for j in range(order * order):
        mesh.attributes[f"{prefix}{j:03d}"].data.foreach_get("value", out[:, j])
    return out


def _as_fresh(followed, objects):
    """The transfer ``followed`` (one per object) is the fresh bake's the objects now
    hold, but for rows a ray grazing an edge changed (the tracer's frame, ``prt.moves``)."""
    for got, o in zip(followed, objects, strict=True):
        fresh = _transfer(o.data)
        assert np.all(got == fresh, axis=1).mean() >= 0.98, o.name
        assert np.abs(got - fresh).max() <= 0.05, o.name


def _keyframed_floor_and_box(scene):
    """The floor and box, the box keyframed from where it stands at frame 1 to (1.3,
    -0.6) at frame 11; at frame 1, both selected."""
    floor, box = _floor_and_box(scene)
    box.keyframe_insert("location", frame=1)
    box.location = (1.3, -0.6, 0.3)
    box.keyframe_insert("location", frame=11)
    scene.frame_set(1)
    scenes.select_only(floor, box)
    return floor, box


def _lightmapped(resolution, *objects):
    """Each of ``objects`` given a lightmap UV map for ``resolution`` (the primitives' own
    UV maps differ between Blenders, and a grid's reaches outside [0, 1] under 4.5)."""
    for o in objects:
        scenes.select_only(o)
        assert bpy.ops.prt.lightmap_uv(resolution=resolution) == {"FINISHED"}
    scenes.select_only(*objects)


def _floor_and_box(scene, floor_kind="GRID"):
    """A 4 m floor (a flat grid, or Suzanne's bumps: ``floor_kind``) and a 0.6 m box on it."""
    scenes.world_with_hdri(scene, "forest")
    if floor_kind == "GRID":
        bpy.ops.mesh.primitive_grid_add(x_subdivisions=30, y_subdivisions=30, size=4.0)
    else:
        bpy.ops.mesh.primitive_monkey_add(size=3.0, rotation=(-1.2, 0.0, 0.0))
    floor = bpy.context.active_object
    floor.name = "Floor"
    scenes.white_diffuse(floor, (0.8, 0.8, 0.8))
    bpy.ops.mesh.primitive_cube_add(size=0.6, location=(0.3, 0.2, 0.3 if floor_kind == "GRID" else 1.6))
    box = bpy.context.active_object
    box.name = "Box"
    scenes.white_diffuse(box, (0.8, 0.8, 0.8))
    return floor, box


def test_a_box_moved_off_the_floor_leaves_the_floor_as_the_floor_baked_alone(scene, capfd):
    """The same rays, the same seed: a flat floor's rays meet nothing once the box has
    gone, so its light is, to the bit, a bake of the floor alone."""
    floor, box = _floor_and_box(scene)
    scenes.select_only(floor, box)
    assert bpy.ops.prt.bake(**SETTINGS) == {"FINISHED"}
    assert "Moves followed: when one of these 2 meshes moves, the shadows between them move with it" in \
        capfd.readouterr().out
    alone = floor.copy()  # keeps the floor's ray key: the same rays
    alone.data = floor.data.copy()
    alone.name = "Floor alone"
    scene.collection.objects.link(alone)
    scenes.select_only(alone)
    assert bpy.ops.prt.bake(**SETTINGS) == {"FINISHED"}
    colours = scenes.colors(floor.data).copy()
    assert not np.array_equal(_transfer(floor.data), _transfer(alone.data))  # the box's shadow is there
    start = box.location.copy()
    box.location.x += 1000.0
    bpy.context.view_layer.update()  # the depsgraph handler follows the move
    np.testing.assert_array_equal(_transfer(floor.data), _transfer(alone.data))
    assert not np.array_equal(scenes.colors(floor.data), colours)  # relit: the shadow left with the box
    np.testing.assert_array_equal(scenes.colors(floor.data), scenes.colors(alone.data))
    box.location = start  # back (exactly: 0.3 + 1000 - 1000 is not 0.3 in float32): the first bake's light
    bpy.context.view_layer.update()
    np.testing.assert_array_equal(scenes.colors(floor.data), colours)


def test_a_moved_and_turned_box_lights_as_a_fresh_bake_of_the_layout(scene):
    """Suzanne's bumps shadow each other and the box; the box slid and turned: every
    member's light is the bake of the new layout but for rays grazing an edge (the
    tracer's frame follows the layout's bounds in a fresh bake, ``prt.moves``)."""
    monkey, box = _floor_and_box(scene, "SUZANNE")
    scenes.select_only(monkey, box)
    assert bpy.ops.prt.bake(**SETTINGS) == {"FINISHED"}
    before = [_transfer(o.data).copy() for o in (monkey, box)]
    box.location = (-0.4, -0.9, 1.2)
    box.rotation_euler = (0.3, 0.0, 0.8)
    bpy.context.view_layer.update()
    followed = [_transfer(o.data).copy() for o in (monkey, box)]
    shown = [scenes.colors(o.data).copy() for o in (monkey, box)]
    assert not np.array_equal(followed[0], before[0])
    scenes.select_only(monkey, box)
    assert bpy.ops.prt.bake(**SETTINGS) == {"FINISHED"}  # fresh, where they stand
    _as_fresh(followed, (monkey, box))
    for got, o in zip(shown, (monkey, box), strict=True):
        np.testing.assert_allclose(got, scenes.colors(o.data), rtol=0, atol=0.02)


def test_a_keyframed_box_lights_the_floor_as_it_stands_at_every_frame(scene):
    floor, box = _keyframed_floor_and_box(scene)
    assert bpy.ops.prt.bake(**SETTINGS) == {"FINISHED"}
    first = _transfer(floor.data).copy()
    scene.frame_set(6)  # half way: followed on the frame change, no frame_step
    halfway = _transfer(floor.data).copy()
    assert not np.array_equal(halfway, first)
    reference = floor.copy()
    reference.data = floor.data.copy()
    reference.name = "Floor at 6"
    twin = box.copy()
    twin.animation_data_clear()
    twin.location = box.matrix_world.translation
    twin.data = box.data.copy()
    twin.name = "Box at 6"
    for o in (reference, twin):
        scene.collection.objects.link(o)
    floor.hide_set(True)
    box.hide_set(True)
    scenes.select_only(reference, twin)
    assert bpy.ops.prt.bake(**SETTINGS) == {"FINISHED"}
    same = np.all(_transfer(reference.data) == halfway, axis=1)
    assert same.mean() >= 0.98, same.mean()
    assert np.abs(_transfer(reference.data) - halfway).max() <= 0.05
    scene.frame_set(1)
    np.testing.assert_array_equal(_transfer(floor.data), first)


def _stone(location=(25.0, 0.0, 0.3)):
    """A mesh not selected: a scene occluder, when the bake asks for them."""
    bpy.ops.mesh.primitive_ico_sphere_add(radius=0.3, location=location)
    stone = bpy.context.active_object
    stone.name = "Stone"
    return stone


def test_what_is_not_followed_is_said(scene, capfd):
    floor, box = _floor_and_box(scene)
    _lightmapped(32, floor, box)
    assert bpy.ops.prt.bake(order=3, rays=16, effects="AUTO", bounces=1, target="TEXELS", resolution=32) == \
        {"FINISHED"}
    out = capfd.readouterr().out
    assert ("Moving these meshes will not move their shadows on each other (adaptive texels are not followed: bake "
            "with Adaptive Texels off to follow them)") in out
    assert "Moves followed" not in out
    scenes.select_only(floor)
    assert bpy.ops.prt.bake(**SETTINGS) == {"FINISHED"}
    out = capfd.readouterr().out
    assert "Moves followed" not in out and "will not move their shadows" not in out  # alone: nothing to say


def test_a_scene_occluder_that_moves_is_followed(scene, capfd):
    """A stone not baked (a scene occluder) rolled beside the box: the floor's and the
    box's light is a fresh bake's where everything stands, the record holds where the
    stone stands (the suns' shadows are traced against it), and nothing is warned."""
    floor, box = _floor_and_box(scene)
    stone = _stone((-0.6, -0.5, 0.3))
    settings = dict(SETTINGS, use_scene_occluders=True)
    scenes.select_only(floor, box)
    assert bpy.ops.prt.bake(**settings) == {"FINISHED"}
    assert "Moves followed: when one of these 2 meshes or the occluder beside them moves, the shadows between " \
        "them move with it" in capfd.readouterr().out
    first = _transfer(floor.data).copy()
    stone.location = (0.9, -0.7, 0.3)
    bpy.context.view_layer.update()
    followed = [_transfer(o.data).copy() for o in (floor, box)]
    assert not np.array_equal(followed[0], first)
    assert json.loads(floor.data.prt.group)["occluders"][0][1][3] == pytest.approx(0.9)  # x, row-major
    assert _company(scene, [floor, box]) == {}
    scenes.select_only(floor, box)
    assert bpy.ops.prt.bake(**settings) == {"FINISHED"}  # fresh, where it stands
    _as_fresh(followed, (floor, box))
    stone.location = (-0.6, -0.5, 0.3)  # back: the first bake's light (float32 exact here)
    bpy.context.view_layer.update()
    assert np.abs(_transfer(floor.data) - first).max() <= 0.05


def _bounced(mesh, order):
    """The stored part bounces added, (V, n2) float32."""
    return _transfer(mesh, order, prefix="_prt_b")


def test_bounces_between_them_follow_the_move_and_a_lamp_bounces_with_them(scene):
    """A bake with bounces (AUTO, as a new user bakes): the box slid and turned over
    Suzanne's bumps; the transfer, its bounced part and the colours (under a point lamp,
    whose light bounces through the bake's hits too) are those of a fresh bake where they
    stand, but for rays grazing an edge (``prt.moves``)."""
    monkey, box = _floor_and_box(scene, "SUZANNE")
    scenes.lamp(scene, "POINT", (1.5, -1.0, 3.0), energy=300.0)
    settings = {"order": 3, "rays": 32, "effects": "AUTO", "bounces": 2}
    scenes.select_only(monkey, box)
    assert bpy.ops.prt.bake(**settings) == {"FINISHED"}
    assert monkey.data.prt.bounces >= 1
    first = [_transfer(o.data, 3).copy() for o in (monkey, box)]
    box.location = (-0.5, -0.8, 1.3)
    box.rotation_euler = (0.0, 0.4, 0.7)
    bpy.context.view_layer.update()
    followed = [(_transfer(o.data, 3).copy(), _bounced(o.data, 3), scenes.colors(o.data).copy())
                for o in (monkey, box)]
    assert not np.array_equal(followed[0][0], first[0]) and not np.array_equal(followed[1][0], first[1])
    scenes.select_only(monkey, box)
    assert bpy.ops.prt.bake(**settings) == {"FINISHED"}  # fresh, where they stand
    for (transfer, bounced, shown), o in zip(followed, (monkey, box), strict=True):
        fresh = _transfer(o.data, 3)
        assert np.median(np.abs(transfer - fresh).max(axis=1)) <= 1e-6, o.name
        assert np.abs(transfer - fresh).max() <= 0.05, o.name
        assert np.abs(bounced - _bounced(o.data, 3)).max() <= 0.05, o.name
        assert np.abs(bounced).max() > 0.01  # the bounces are there
        np.testing.assert_allclose(shown, scenes.colors(o.data), rtol=0, atol=0.02, err_msg=o.name)


def test_a_parent_moving_two_members_and_a_stretch_are_followed(scene):
    """A box parented to another moves with it (two members at once); a non-uniform
    scale of a member bakes its own light again where it stands: both against a fresh
    bake of the layout shown."""
    floor, box = _floor_and_box(scene, "SUZANNE")
    bpy.ops.mesh.primitive_cube_add(size=0.3, location=(0.3, 0.2, 2.0))
    lid = bpy.context.active_object
    lid.name = "Lid"
    scenes.white_diffuse(lid, (0.8, 0.8, 0.8))
    lid.parent = box
    lid.matrix_parent_inverse = box.matrix_world.inverted()
    scenes.select_only(floor, box, lid)
    assert bpy.ops.prt.bake(**SETTINGS) == {"FINISHED"}
    box.location = (-0.3, 0.5, 1.4)
    box.scale = (1.6, 0.7, 1.0)
    bpy.context.view_layer.update()
    followed = [_transfer(o.data).copy() for o in (floor, box, lid)]
    scenes.select_only(floor, box, lid)
    assert bpy.ops.prt.bake(**SETTINGS) == {"FINISHED"}
    _as_fresh(followed, (floor, box, lid))


def test_a_bake_that_does_not_follow_says_when_its_members_stand_apart(scene):
    """Adaptive texels are not followed: a member moved against the others is a MOVED
    warning (the shadows are the bake's); the whole group moved together is none."""
    import sys
    live = sys.modules[scenes.MODULE].operators.live.relight
    floor, box = _floor_and_box(scene)
    _lightmapped(32, floor, box)
    assert bpy.ops.prt.bake(order=3, rays=16, effects="INTERREFLECTED", bounces=1, target="TEXELS",
                            resolution=32) == {"FINISHED"}
    for o in (floor, box):
        o.location.z += 2.0  # together: nothing between them changed
    bpy.context.view_layer.update()
    assert not [p for p in live.relight_objects(scene, [floor, box])[1] if p.kind.value == "moved"]
    box.location.x += 0.5
    bpy.context.view_layer.update()
    moved = [p for p in live.relight_objects(scene, [floor, box])[1] if p.kind.value == "moved"]
    assert {p.name for p in moved} == {"Floor", "Box"}
    assert "Floor: Box moved against it since they were baked together, and this bake does not follow moves" in \
        str(moved[0]) + str(moved[1])


def _company(scene, objects):
    """{(object name, kind): text} of the live relight's warnings on what they were baked with."""
    import sys
    live = sys.modules[scenes.MODULE].operators.live.relight
    bpy.context.view_layer.update()
    problems = live.relight_objects(scene, objects)[1]
    return {(p.name, p.kind.value): str(p) for p in problems if p.kind.value in ("moved", "hidden", "among")}


def test_a_member_hidden_or_deleted_and_a_mesh_moved_among_them_are_said(scene):
    floor, box = _floor_and_box(scene)
    bpy.ops.mesh.primitive_uv_sphere_add(radius=0.2, location=(1.5, 1.5, 0.2))  # beside them at the bake
    beside = bpy.context.active_object
    bpy.ops.mesh.primitive_cone_add(radius1=0.3, depth=0.6, location=(30.0, 0.0, 0.3))  # far off
    cone = bpy.context.active_object
    cone.name = "Cone"
    scenes.select_only(floor, box)
    assert bpy.ops.prt.bake(**SETTINGS) == {"FINISHED"}
    assert _company(scene, [floor, box]) == {}  # the sphere stood there at the bake: left out on purpose
    cone.location = (-1.0, -1.0, 0.3)  # onto the floor: a handler update of a mesh not baked
    bpy.context.view_layer.update()
    said = _company(scene, [floor, box])
    assert said[("Floor", "among")] == ("Floor: Cone now stands among what it was baked with, but was not baked "
                                        "with it: no shadow of it is in its light (select them all and bake)")
    assert ("Box", "among") in said and beside.name not in said[("Floor", "among")]
    cone.location = (30.0, 0.0, 0.3)
    box.hide_set(True)
    said = _company(scene, [floor])
    assert said == {("Floor", "hidden"): "Floor: Box is hidden, but was baked with it: its shadow is still in the "
                                         "light (bake again without it)"}
    box.hide_set(False)
    bpy.data.objects.remove(box)
    done = _company(scene, [floor])  # no raise, no warning of what is gone
    assert done == {}


def test_a_move_is_saved_and_after_reopening_a_move_is_said(scene, tmp_path):
    floor, box = _floor_and_box(scene)
    scenes.select_only(floor, box)
    assert bpy.ops.prt.bake(**SETTINGS) == {"FINISHED"}
    box.location.x -= 1.2
    bpy.context.view_layer.update()  # followed
    moved = _transfer(floor.data).copy()
    path = str(tmp_path / "moved.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path)
    bpy.ops.wm.open_mainfile(filepath=path)
    floor, box = bpy.data.objects["Floor"], bpy.data.objects["Box"]
    np.testing.assert_array_equal(_transfer(floor.data), moved)  # the light of the layout followed
    assert _company(bpy.context.scene, [floor, box]) == {}  # they stand as their light shows
    box.location.y += 1.0  # not followed after reopening: said
    said = _company(bpy.context.scene, [floor, box])
    assert said[("Floor", "moved")].startswith("Floor: Box moved against it since they were baked together")


def test_a_move_while_the_bake_runs_is_followed_when_it_ends(scene, capfd, monkeypatch):
    """The bake reads the layout, then the box moves while the rays are traced (a UI
    bake runs modal): when the bake ends, its light follows the box where it stands,
    as a fresh bake there gives it, and the report says so."""
    import sys
    operator = sys.modules[scenes.MODULE].operators.ops.bake_operator
    floor, box = _floor_and_box(scene)
    drive = operator._drive

    def moving(job, printing):
        steps = job.steps()
        next(steps)
        box.location = (-1.1, 0.6, 0.3)  # mid-bake, as a user's drag between the modal's steps
        bpy.context.view_layer.update()
        for _ in steps:
            pass

    monkeypatch.setattr(operator, "_drive", moving)
    scenes.select_only(floor, box)
    assert bpy.ops.prt.bake(**SETTINGS) == {"FINISHED"}
    assert "Moved while baking: the light of Floor, Box follows where everything stands now" in capfd.readouterr().out
    followed = [_transfer(o.data).copy() for o in (floor, box)]
    monkeypatch.setattr(operator, "_drive", drive)
    scenes.select_only(floor, box)
    assert bpy.ops.prt.bake(**SETTINGS) == {"FINISHED"}  # fresh, where they stand
    _as_fresh(followed, (floor, box))


def test_a_move_undone_gives_back_the_first_colours_and_moves_are_still_followed(scene):
    floor, box = _floor_and_box(scene)
    scenes.select_only(floor, box)
    assert bpy.ops.prt.bake(**SETTINGS) == {"FINISHED"}
    first = scenes.colors(floor.data).copy()
    bpy.ops.ed.undo_push(message="baked")
    box.location = (-1.0, 0.8, 0.3)
    bpy.context.view_layer.update()
    moved = scenes.colors(floor.data).copy()
    assert not np.array_equal(moved, first)
    bpy.ops.ed.undo_push(message="moved")
    bpy.ops.ed.undo()
    bpy.context.view_layer.update()
    floor, box = bpy.data.objects["Floor"], bpy.data.objects["Box"]
    assert tuple(box.location) == pytest.approx((0.3, 0.2, 0.3))
    np.testing.assert_array_equal(scenes.colors(floor.data), first)
    box.location = (-1.0, 0.8, 0.3)  # moved again after the undo: still followed, to the same bits
    bpy.context.view_layer.update()
    np.testing.assert_array_equal(scenes.colors(floor.data), moved)
    assert _company(bpy.context.scene, [floor, box]) == {}
    bpy.ops.ed.redo()
    bpy.context.view_layer.update()
    floor = bpy.data.objects["Floor"]
    np.testing.assert_array_equal(scenes.colors(floor.data), moved)


def test_a_frame_step_bake_of_a_box_that_moves_is_said_and_its_frames_are_not_warned_of(scene, capfd):
    """Objects that move and deform at once bake with Frame Step: each frame baked holds
    the layout of that frame, so within them no MOVED is said; the report says that
    moves are not followed, and that meshes that only move need no Frame Step."""
    floor, box = _keyframed_floor_and_box(scene)
    assert bpy.ops.prt.bake(order=3, rays=16, effects="SHADOWED", bounces=0, frame_step=5, frame_start=1,
                            frame_end=11) == {"FINISHED"}
    assert ("Moving these meshes will not move their shadows on each other (a bake of several frames: at each "
            "frame baked the shadows are that frame's, blended between them; meshes that only move need no Frame "
            "Step, and then their moves are followed)") in capfd.readouterr().out
    for frame in (1, 6, 8, 11):
        scene.frame_set(frame)
        assert _company(scene, [floor, box]) == {}, frame


def test_turning_the_light_does_not_look_for_company_again(scene, monkeypatch):
    """The warnings on what a bake was baked with scan the scene's meshes: a relight for a
    change of the light alone reuses the last answer; one for a move asks again."""
    import sys
    live = sys.modules[scenes.MODULE].operators.live
    floor, box = _floor_and_box(scene)
    scenes.select_only(floor, box)
    assert bpy.ops.prt.bake(**SETTINGS) == {"FINISHED"}
    asked = []
    company = live.moves.company_problems
    monkeypatch.setattr(live.moves, "company_problems", lambda *a: asked.append(1) or company(*a))
    live.relight.relight_objects(scene, [floor, box])
    for _ in range(3):
        live.relight.relight_objects(scene, [floor, box], light_changed=True)
    assert len(asked) == 1
    live.relight.relight_objects(scene, [floor, box])
    assert len(asked) == 2


def test_the_export_after_a_move_writes_the_light_of_the_layout_shown(scene, tmp_path):
    """The glTF export reads the followed light: after a move, the floor's COLOR_0 and
    transfer are a fresh bake's where the box stands (but for rows a grazing ray
    changed), not the first bake's."""
    from gltf_readers import Glb
    floor, box = _floor_and_box(scene)
    scenes.select_only(floor, box)
    assert bpy.ops.prt.bake(**SETTINGS) == {"FINISHED"}

    def exported(name):
        path = tmp_path / f"{name}.glb"
        assert bpy.ops.prt.export_gltf(filepath=str(path), include_transfer=True) == {"FINISHED"}
        glb = Glb(path)
        return glb.attribute("Floor", "COLOR_0")[:, :3], glb.attribute("Floor", "_PRT_000")

    before = exported("before")
    box.location = (-1.2, 0.9, 0.3)
    bpy.context.view_layer.update()
    moved = exported("moved")
    scenes.select_only(floor, box)
    assert bpy.ops.prt.bake(**SETTINGS) == {"FINISHED"}  # fresh, where they stand
    fresh = exported("fresh")
    for got, want, first in zip(moved, fresh, before, strict=True):
        assert np.mean(np.all(got == want, axis=1)) >= 0.98
        assert np.abs(got - want).max() <= 0.05
        assert np.abs(got - first).max() > 0.05  # the box's shadow left where it stood


def _texel_transfer(mesh):
    import sys
    texel_io = sys.modules[scenes.MODULE].operators.data.texel_io
    rec = mesh.prt
    return texel_io.read(mesh, "transfer", rec.texel_count, rec.order, rec.channels)


@pytest.mark.parametrize("bounces", [0, 1])
def test_texels_every_one_traced_follow_the_box(scene, capfd, bounces):
    """A floor and a box baked per texel with Adaptive Texels off (every texel traced):
    the box slid and turned, each texel's light is a fresh bake's where it stands (but
    for texels a grazing ray changed), and the floor's light image is relit."""
    floor, box = _floor_and_box(scene)
    settings = {"order": 3, "rays": 32, "effects": "INTERREFLECTED" if bounces else "SHADOWED", "bounces": bounces,
                "target": "TEXELS", "resolution": 32, "adaptive": False}
    _lightmapped(32, floor, box)
    assert bpy.ops.prt.bake(**settings) == {"FINISHED"}
    assert "Moves followed: when one of these 2 meshes moves" in capfd.readouterr().out
    first = _texel_transfer(floor.data)
    image = floor.data.prt.image
    pixels = np.array(image.pixels[:])
    box.location = (-0.9, 0.7, 0.3)
    box.rotation_euler.z = 0.5
    bpy.context.view_layer.update()
    followed = [_texel_transfer(o.data) for o in (floor, box)]
    assert not np.array_equal(followed[0], first)
    assert not np.array_equal(np.array(image.pixels[:]), pixels)  # relit
    scenes.select_only(floor, box)
    assert bpy.ops.prt.bake(**settings) == {"FINISHED"}  # fresh, where they stand
    for got, o in zip(followed, (floor, box), strict=True):
        fresh = _texel_transfer(o.data)
        same = np.all((got == fresh).reshape(len(got), -1), axis=1)
        assert same.mean() >= 0.98, (o.name, same.mean())
        assert np.abs(got - fresh).max() <= 0.05, o.name


def test_a_member_hidden_is_said_by_the_next_relight_of_the_light_alone(scene):
    import sys
    live = sys.modules[scenes.MODULE].operators.live
    floor, box = _floor_and_box(scene)
    scenes.select_only(floor, box)
    assert bpy.ops.prt.bake(**SETTINGS) == {"FINISHED"}
    assert not live.relight.relight_objects(scene, [floor], light_changed=True)[1]
    box.hide_set(True)
    problems = live.relight.relight_objects(scene, [floor], light_changed=True)[1]
    assert [p.kind.value for p in problems] == ["hidden"]


def test_an_unfollowed_bake_that_occludes_a_followed_one_still_warns_of_its_own_moves(scene):
    """A cone and a ball baked together per texel, adaptive (not followed), stand as
    scene occluders of a followed floor and box: the ball moved against the cone is
    MOVED for the cone, though the floor's bake follows the ball."""
    floor, box = _floor_and_box(scene)
    bpy.ops.mesh.primitive_cone_add(radius1=0.3, depth=0.6, location=(-1.2, -1.2, 0.3))
    cone = bpy.context.active_object
    cone.name = "Cone"
    bpy.ops.mesh.primitive_uv_sphere_add(radius=0.25, location=(-1.2, -0.6, 0.25))
    ball = bpy.context.active_object
    ball.name = "Ball"
    _lightmapped(16, cone, ball)
    assert bpy.ops.prt.bake(order=2, rays=16, effects="SHADOWED", bounces=0, target="TEXELS", resolution=16) == \
        {"FINISHED"}
    scenes.select_only(floor, box)
    assert bpy.ops.prt.bake(**dict(SETTINGS, use_scene_occluders=True)) == {"FINISHED"}
    first = _transfer(floor.data).copy()
    ball.location.x += 0.5
    said = _company(scene, [cone, floor])
    assert ("Cone", "moved") in said and ("Floor", "moved") not in said
    assert not np.array_equal(_transfer(floor.data), first)  # the floor's bake followed the ball


def test_one_group_that_fails_to_follow_leaves_the_others_followed(scene, monkeypatch, capfd):
    import sys
    live_moves = sys.modules[scenes.MODULE].operators.live.moves
    floor, box = _floor_and_box(scene)
    scenes.select_only(floor, box)
    assert bpy.ops.prt.bake(**SETTINGS) == {"FINISHED"}
    broken = json.loads(floor.data.prt.group)["key"]
    bpy.ops.mesh.primitive_plane_add(size=2.0, location=(10.0, 0.0, 0.0))
    pad = bpy.context.active_object
    bpy.ops.mesh.primitive_cube_add(size=0.4, location=(10.0, 0.0, 0.2))
    cube = bpy.context.active_object
    scenes.select_only(pad, cube)
    assert bpy.ops.prt.bake(**SETTINGS) == {"FINISHED"}
    before = _transfer(pad.data).copy()

    def fails(places):
        raise RuntimeError("a follow that fails")

    monkeypatch.setattr(live_moves._groups[broken].follow, "move", fails)
    box.location.x += 0.5
    cube.location.x += 0.5
    bpy.context.view_layer.update()
    assert "a follow that fails" in capfd.readouterr().err
    assert broken not in live_moves._groups  # forgotten: its light stays that of the last layout followed
    assert live_moves.followed(pad) and not np.array_equal(_transfer(pad.data), before)
    assert ("Floor", "moved") in _company(scene, [floor])
