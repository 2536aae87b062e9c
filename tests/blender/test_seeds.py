"""Rays seeded by object and receiver (issue 33's seeds, ``prt.sampling.receiver_ids``):
a Suzanne's rays never depend on the order of the selection, per vertex and per texel.
Her self-shadowing is traced (her rays meet her); the box baked beside her sits far
off, where none of her rays meets it. Seeded by their rows in the group, as before, the
box selected first moved her seeds, and her bits; now they are the same bits.

Baked alone she gets the same rays too, but not yet the same bits: the ray tracer's
float32 coordinates are normalised by the group's extent (``prt.raytrace``), which the
box changes, so a ray that grazes an edge may land on its other side. Issue 33 (objects
that move) is where that goes."""

import bpy
import numpy as np
import pytest

import scenes

SETTINGS = {"order": 3, "rays": 32, "effects": "SHADOWED", "bounces": 0}
RESOLUTION = 64


def _suzanne_and_far_box(scene, target):
    """(a Suzanne, a box 1 km away)."""
    scenes.world_with_hdri(scene, "forest")
    monkey = scenes.suzanne(levels=0, albedo=0.8)
    bpy.ops.mesh.primitive_cube_add(size=1.0, location=(0.0, 60.0, 0.0))
    box = bpy.context.active_object
    scenes.white_diffuse(box, (0.8, 0.8, 0.8))
    if target == "TEXELS":
        scenes.select_only(monkey, box)
        assert bpy.ops.prt.lightmap_uv(resolution=RESOLUTION) == {"FINISHED"}
    return monkey, box


def _light_of(monkey, target):
    if target == "TEXELS":
        return scenes.image_rgb(monkey.data.prt.image).tobytes()
    return scenes.attribute_snapshot(monkey.data)


@pytest.mark.parametrize("target", ["VERTICES", "TEXELS"])
def test_an_objects_rays_do_not_depend_on_the_order_of_the_selection(scene, target):
    monkey, box = _suzanne_and_far_box(scene, target)
    settings = dict(SETTINGS, target=target, **({"resolution": RESOLUTION} if target == "TEXELS" else {}))
    shots, orders = [], []
    for last in (monkey, box):  # the box first in the group, then Suzanne first
        for collection in list(last.users_collection):  # relinked: last in its collection, so in the group
            collection.objects.unlink(last)
            collection.objects.link(last)
        scenes.select_only(monkey, box)
        orders.append([o.name for o in bpy.context.selected_objects])
        assert bpy.ops.prt.bake(**settings) == {"FINISHED"}
        shots.append(_light_of(monkey, target))
    assert orders == [[box.name, monkey.name], [monkey.name, box.name]]
    assert shots[1] == shots[0]


def test_two_objects_get_rays_of_their_own(scene):
    """Two identical Suzannes far apart: under one seed, each object's rays are its own,
    so their light differs by their rays' noise (the same rays would give the same
    bits)."""
    monkey, _ = _suzanne_and_far_box(scene, "VERTICES")
    twin = monkey.copy()
    twin.data = monkey.data.copy()
    twin.location = (100.0, 0.0, 0.0)
    scene.collection.objects.link(twin)
    scenes.select_only(monkey, twin)
    assert bpy.ops.prt.bake(**SETTINGS) == {"FINISHED"}
    ours, theirs = (np.frombuffer(scenes.attribute_snapshot(o.data)["PRT"][2], np.float32) for o in (monkey, twin))
    assert not np.array_equal(ours, theirs)
