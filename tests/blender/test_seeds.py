"""Rays seeded by object and receiver (issue 33's seeds, ``prt.sampling.receiver_ids``):
a floor's rays never depend on what else is selected with it, or in which order, per
vertex and per texel. The box baked beside it sits far below the floor, where no ray of
the floor's (all into the upper half) can meet it, so the floor's light must be the same
bits whether the box is baked with it or not."""

import bpy
import numpy as np
import pytest

import scenes

SETTINGS = {"order": 3, "rays": 32, "effects": "SHADOWED", "bounces": 0}


def _floor_and_far_box(scene, target):
    scenes.world_with_hdri(scene, "forest")
    bpy.ops.mesh.primitive_grid_add(x_subdivisions=12, y_subdivisions=12, size=4.0)
    floor = bpy.context.active_object
    floor.data.shade_smooth()
    scenes.white_diffuse(floor, (0.8, 0.8, 0.8))
    bpy.ops.mesh.primitive_cube_add(size=1.0, location=(0.0, 0.0, -40.0))
    box = bpy.context.active_object
    scenes.white_diffuse(box, (0.8, 0.8, 0.8))
    if target == "TEXELS":
        scenes.select_only(floor, box)
        assert bpy.ops.prt.lightmap_uv(resolution=32) == {"FINISHED"}
    return floor, box


def _floor_light(floor, target):
    if target == "TEXELS":
        return scenes.image_rgb(floor.data.prt.image).tobytes()
    return scenes.attribute_snapshot(floor.data)


@pytest.mark.parametrize("target", ["VERTICES", "TEXELS"])
def test_a_floors_rays_do_not_depend_on_what_is_baked_with_it(scene, target):
    floor, box = _floor_and_far_box(scene, target)
    settings = dict(SETTINGS, target=target, **({"resolution": 32} if target == "TEXELS" else {}))
    shots = []
    for selection in ((floor,), (box, floor), (floor, box)):
        scenes.select_only(*selection)
        bpy.context.view_layer.objects.active = selection[0]
        assert bpy.ops.prt.bake(**settings) == {"FINISHED"}
        shots.append(_floor_light(floor, target))
    assert shots[1] == shots[0] and shots[2] == shots[0]


def test_two_objects_get_rays_of_their_own(scene):
    """Two identical floors side by side, far apart: under one seed, each object's
    rays are its own, so their shadowless transfers differ in their rays' noise (the
    same rays would give the same bits)."""
    floor, _ = _floor_and_far_box(scene, "VERTICES")
    twin = floor.copy()
    twin.data = floor.data.copy()
    twin.location = (100.0, 0.0, 0.0)
    scene.collection.objects.link(twin)
    scenes.select_only(floor, twin)
    assert bpy.ops.prt.bake(**SETTINGS) == {"FINISHED"}
    ours, theirs = (np.frombuffer(scenes.attribute_snapshot(o.data)["PRT"][2], np.float32) for o in (floor, twin))
    assert not np.array_equal(ours, theirs)
