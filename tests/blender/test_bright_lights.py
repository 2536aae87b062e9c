"""Bright lights through the operators: suns taken out of an HDRI and Sun lamps, with
exact per-vertex shadows, against closed forms, geometry and Cycles."""

import math
import sys

import bpy
import numpy as np
import pytest

import scenes
from installed import MODULE

SKY = np.array([0.3, 0.4, 0.5])


def _operators():
    return sys.modules[MODULE].operators


def _sky_with_sun(direction, radius, radiance, height=128, width=256, sub=6):
    """RGBA pixels (H, W, 4), row 0 at the bottom: a uniform sky plus a disk sun, each
    pixel the sky plus the sun's radiance times the share of sub x sub points of the
    pixel inside the disk (Blender's mapping: u = 0.5 - atan2(y, x) / 2 pi,
    v = 0.5 + asin(z) / pi)."""
    offsets = (np.arange(sub) + 0.5) / sub
    v = (np.arange(height)[:, None] + offsets) / height
    u = (np.arange(width)[:, None] + offsets) / width
    elev, phi = (v - 0.5) * math.pi, (0.5 - u) * 2.0 * math.pi
    x = np.cos(elev)[:, None, :, None] * np.cos(phi)[None, :, None, :]
    y = np.cos(elev)[:, None, :, None] * np.sin(phi)[None, :, None, :]
    z = np.broadcast_to(np.sin(elev)[:, None, :, None], x.shape)
    d = np.asarray(direction) / np.linalg.norm(direction)
    covered = ((x * d[0] + y * d[1] + z * d[2]) >= math.cos(radius)).mean(axis=(2, 3))
    rgba = np.ones((height, width, 4), dtype=np.float32)
    rgba[:, :, :3] = SKY[None, None, :] + covered[:, :, None] * np.asarray(radiance)[None, None, :]
    return rgba


def _image_light(scene, rgba, name="Sky with sun"):
    image = bpy.data.images.new(name, rgba.shape[1], rgba.shape[0], float_buffer=True)
    image.pixels.foreach_set(rgba.ravel())
    scene.prt.light_source = "IMAGE"
    scene.prt.image = image
    return image


def _world_normals(obj):
    n = np.empty(len(obj.data.vertices) * 3, dtype=np.float32)
    obj.data.vertices.foreach_get("normal", n)
    n = n.reshape(-1, 3).astype(np.float64) @ np.array(obj.matrix_world.to_3x3().normalized()).T
    return n / np.linalg.norm(n, axis=1)[:, None]


def _world_positions(obj):
    p = np.empty(len(obj.data.vertices) * 3, dtype=np.float32)
    obj.data.vertices.foreach_get("co", p)
    m = np.array(obj.matrix_world)
    return p.reshape(-1, 3).astype(np.float64) @ m[:3, :3].T + m[:3, 3]


# ---------------------------------------------------------------- closed forms

@pytest.mark.parametrize("albedo", [1.0, 0.6])
def test_sky_and_disk_sun_on_a_sphere_is_the_closed_form(scene, albedo):
    """albedo (sky + E / pi max(n . s, 0)) per channel, E the sun's irradiance integrated
    here from the image; the sphere is convex, so its bake is cosine only (no rays)."""
    sun = np.array([0.4, -0.6, 0.7])
    sun /= np.linalg.norm(sun)
    rgba = _sky_with_sun(sun, math.radians(1.5), [4000.0, 3500.0, 3000.0])
    _image_light(scene, rgba)
    obj = scenes.smooth_sphere(segments=48, rings=24, rotation=(0.2, 0.3, 0.4), albedo=albedo)
    assert bpy.ops.prt.bake(order=3) == {"FINISHED"}
    assert not obj.data.prt.shadowed
    height, width = rgba.shape[:2]
    omega = (2 * math.pi / width) * (np.cos(math.pi * np.arange(height) / height)
                                     - np.cos(math.pi * np.arange(1, height + 1) / height))
    irradiance = np.einsum("hwc,h->c", rgba[:, :, :3] - SKY, omega)
    n = _world_normals(obj)
    want = albedo * (SKY[None, :] + irradiance[None, :] / math.pi * np.maximum(n @ sun, 0.0)[:, None])
    got = scenes.colors(obj.data)
    away = np.abs(n @ sun) > math.sin(math.radians(2.5))  # the disk straddles the horizon elsewhere
    np.testing.assert_allclose(got[away], want[away], rtol=0, atol=2e-3 * albedo * irradiance.max() / math.pi)
    light = _operators().data.lighting.scene_light(scene, 3)
    assert len(light.lights) == 1 and "1 light" in light.describe()


def test_no_lights_when_asked_for_none(scene):
    _image_light(scene, _sky_with_sun([0, 0, 1], math.radians(2), [3000.0] * 3))
    assert len(_operators().data.lighting.scene_light(scene, 3).lights) == 1
    scene.prt.light_extraction = "NONE"
    assert _operators().data.lighting.scene_light(scene, 3).lights == ()
    scene.prt.light_extraction = "AUTO"
    scene.prt.max_lights = 0
    assert _operators().data.lighting.scene_light(scene, 3).lights == ()


def test_sun_lamps_count_when_visible_rendered_and_asked_for(scene):
    scenes.uniform_world(scene, strength=0.0)
    lamp = scenes.sun_lamp(scene, (0.0, 0.0, 1.0), 3.0, color=(1.0, 0.5, 0.25))
    (found,) = _operators().data.lighting.scene_light(scene, 2).lights
    np.testing.assert_allclose(found.irradiance, [3.0, 1.5, 0.75])
    np.testing.assert_allclose(found.direction, [0.0, 0.0, 1.0], atol=1e-6)
    assert found.lamp == "Sun" and "Sun lamp 'Sun'" in found.source
    lamp.hide_render = True
    assert _operators().data.lighting.scene_light(scene, 2).lights == ()
    lamp.hide_render = False
    lamp.hide_set(True)
    assert _operators().data.lighting.scene_light(scene, 2).lights == ()
    lamp.hide_set(False)
    scene.prt.use_sun_lamps = False
    assert _operators().data.lighting.scene_light(scene, 2).lights == ()
    scene.prt.use_sun_lamps = True
    lamp.data.energy = 0.0
    obj = scenes.smooth_sphere(segments=16, rings=8)
    assert bpy.ops.prt.bake(order=2) == {"FINISHED"}
    np.testing.assert_allclose(scenes.colors(obj.data), 0.0, atol=1e-7)  # a lamp of strength 0 adds nothing


# ---------------------------------------------------------------- shadows

def _floor_and_box(scene):
    """A 4 x 4 floor of 64 x 64 quads and a 0.8-unit box standing on it, baked together
    with shadows, under a black World."""
    scenes.uniform_world(scene, strength=0.0)
    bpy.ops.mesh.primitive_grid_add(x_subdivisions=64, y_subdivisions=64, size=4.0)
    floor = bpy.context.active_object
    bpy.ops.mesh.primitive_cube_add(size=0.8, location=(0.0, 0.0, 0.4))
    box = bpy.context.active_object
    for obj in (floor, box):
        scenes.white_diffuse(obj, (0.8, 0.8, 0.8))
    scenes.select_only(floor, box)
    return floor, box


def _box_hides(points, direction, lo, hi):
    """(N,) bool: the ray from each point toward ``direction`` passes through the box
    [lo, hi] (slab test), an answer from geometry alone."""
    with np.errstate(divide="ignore", invalid="ignore"):
        t0 = (lo[None, :] - points) / direction[None, :]
        t1 = (hi[None, :] - points) / direction[None, :]
    near = np.nanmax(np.minimum(t0, t1), axis=1)
    far = np.nanmin(np.maximum(t0, t1), axis=1)
    return (far >= np.maximum(near, 0.0)) & (far > 0.0)


@pytest.mark.parametrize("elevation, azimuth, turn", [(60, 30, 0.0), (35, -120, 0.0), (45, 80, 0.7)])
def test_the_box_shadows_the_floor_where_geometry_says(scene, elevation, azimuth, turn):
    """Vertices in the box's shadow get no sun, the others albedo / pi E cos; the shadow's
    edge lies where the slab test puts it, within one vertex spacing (vertices whose
    neighbours disagree are let through). ``turn``: the group turned about Z after the
    bake, the lamp not: no re-bake, the shadow must follow."""
    floor, box = _floor_and_box(scene)
    assert bpy.ops.prt.bake(order=2, effects="SHADOWED", rays=16) == {"FINISHED"}
    assert floor.data.prt.shadowed
    for obj in (floor, box):
        obj.rotation_euler = (0.0, 0.0, turn)
    el, az = math.radians(elevation), math.radians(azimuth)
    sun = np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
    scenes.sun_lamp(scene, sun, 5.0)
    bpy.context.view_layer.update()  # the lamp's update relights every baked object
    got = scenes.colors(floor.data)[:, 0]
    # In the group's frame (turned by -turn) the box is [-0.4, 0.4]^2 x [0, 0.8].
    c, s = math.cos(-turn), math.sin(-turn)
    local_sun = np.array([c * sun[0] - s * sun[1], s * sun[0] + c * sun[1], sun[2]])
    p = np.empty(len(floor.data.vertices) * 3, np.float32)
    floor.data.vertices.foreach_get("co", p)
    p = p.reshape(-1, 3).astype(np.float64)
    lo, hi = np.array([-0.4, -0.4, 0.0]), np.array([0.4, 0.4, 0.8])
    hidden = _box_hides(p, local_sun, lo, hi)
    spacing = 4.0 / 64
    sure = np.ones(len(p), dtype=bool)
    for dx, dy in ((1, 0), (-1, 0), (0, 1), (0, -1)):
        sure &= _box_hides(p + spacing * np.array([dx, dy, 0.0]), local_sun, lo, hi) == hidden
    under = (np.abs(p[:, 0]) < 0.4) & (np.abs(p[:, 1]) < 0.4)  # beneath the box itself
    lit = 0.8 / math.pi * 5.0 * sun[2]
    assert hidden[~under].sum() > 20 and (~hidden).sum() > 1000
    np.testing.assert_allclose(got[sure & hidden & ~under], 0.0, atol=1e-6)
    np.testing.assert_allclose(got[sure & ~hidden], lit, rtol=1e-5)


# ---------------------------------------------------------------- live

def _fresh_colors(obj, settings):
    """The colours a fresh bake gives under the scene's lighting as it is now."""
    assert bpy.ops.prt.bake(**settings) == {"FINISHED"}
    return scenes.colors(obj.data)


def test_turning_the_hdri_the_object_and_the_lamp_relights_as_a_fresh_bake(scene):
    """Each change relights at once (no re-bake) and gives what a bake made now gives."""
    scenes.world_with_hdri(scene, "sunrise")
    obj = scenes.suzanne(levels=1)
    lamp = scenes.sun_lamp(scene, (0.3, -0.5, 0.8), 2.0)
    settings = dict(order=3, effects="SHADOWED", rays=1024, seed=3)  # little Monte Carlo noise between bakes
    assert bpy.ops.prt.bake(**settings) == {"FINISHED"}
    changes = [lambda: setattr(scene.prt, "rotation", (0.0, 0.0, 1.1)),
               lambda: setattr(obj, "rotation_euler", (0.2, 0.0, -0.8)),
               lambda: setattr(lamp, "rotation_quaternion", (0.9, 0.3, 0.1, 0.2))]
    for change in changes:
        before = scenes.colors(obj.data)
        change()
        bpy.context.view_layer.update()
        live = scenes.colors(obj.data)
        assert np.abs(live - before).max() > 0.01
        fresh = _fresh_colors(obj, settings)
        # The object turned since its first bake: a fresh bake traces other rays in the
        # world (its transfer differs within Monte Carlo noise); the lights are exact.
        np.testing.assert_allclose(live, fresh, atol=0.02 * np.abs(fresh).mean() + 1e-6)


def test_a_keyframed_sun_plays(scene):
    scenes.uniform_world(scene, strength=0.1)
    obj = scenes.suzanne(levels=1)
    lamp = scenes.sun_lamp(scene, (0.0, -1.0, 0.3), 3.0)
    assert bpy.ops.prt.bake(order=3, effects="SHADOWED", rays=16) == {"FINISHED"}
    lamp.keyframe_insert("rotation_quaternion", frame=1)
    lamp.rotation_quaternion = (0.5, 0.5, 0.5, 0.5)
    lamp.keyframe_insert("rotation_quaternion", frame=20)
    scene.frame_set(1)
    first = scenes.colors(obj.data)
    scene.frame_set(20)
    last = scenes.colors(obj.data)
    assert np.abs(last - first).max() > 0.05
    fresh = _fresh_colors(obj, dict(order=3, effects="SHADOWED", rays=16))
    np.testing.assert_allclose(last, fresh, atol=1e-5)


# ---------------------------------------------------------------- Cycles

def test_a_sun_lamp_against_cycles_then_turned_without_a_rebake(scene):
    """Suzanne under a Sun lamp and a dim World, against Cycles' direct diffuse light:
    median <= 1.5 %, p95 <= 5 %; the same after the lamp turns, with no new bake."""
    scenes.uniform_world(scene, strength=0.02)
    obj = scenes.suzanne(levels=2, rotation=(0.3, 0.0, 0.5), albedo=0.8)
    lamp = scenes.sun_lamp(scene, (0.5, -0.7, 0.6), 4.0)
    assert bpy.ops.prt.bake(order=4, effects="SHADOWED", rays=256) == {"FINISHED"}
    for turn in (None, (0.8, 0.2, 0.5, 0.3)):
        if turn is not None:
            lamp.rotation_quaternion = turn
            bpy.context.view_layer.update()
        ours = scenes.colors(obj.data)
        cycles = scenes.cycles_diffuse_bake(scene, obj, samples=256)
        err = scenes.relative_error(ours, cycles)
        median, p95 = float(np.median(err)), float(np.percentile(err, 95))
        print(f"Sun lamp {'turned' if turn else 'as baked'}: median {median:.2%}, p95 {p95:.2%}")
        assert median <= 0.015 and p95 <= 0.05, (turn, median, p95)


def test_shadows_survive_a_reopened_file_and_are_missed_when_the_group_is_gone(scene, tmp_path):
    """After the file is saved and opened again, the lights' shadows come from the group
    rebuilt from the bake records, as they were; a member renamed is still found by its
    bake record; one deleted leaves the others lit without shadows, and says so."""
    floor, box = _floor_and_box(scene)
    names = floor.name, box.name  # the objects are gone once the file is opened again
    assert bpy.ops.prt.bake(order=2, effects="SHADOWED", rays=16) == {"FINISHED"}
    scenes.sun_lamp(scene, (0.4, 0.3, 0.8), 5.0)
    bpy.context.view_layer.update()
    before = scenes.colors(floor.data)
    path = tmp_path / "shadows.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    bpy.ops.wm.open_mainfile(filepath=str(path))
    scene = bpy.context.scene
    floor = bpy.data.objects[names[0]]
    scene.prt.strength = 1.0  # any lighting change relights
    assert bpy.ops.prt.relight() == {"FINISHED"}
    np.testing.assert_allclose(scenes.colors(floor.data), before, rtol=1e-6, atol=1e-7)
    bpy.data.objects[names[1]].name = "Renamed"
    _operators().live.shadows.forget()  # as opening the file again does
    done, problems = _operators().live.relight.relight_objects(scene, [floor], verify=True)
    assert done == [floor.name] and problems == []
    np.testing.assert_allclose(scenes.colors(floor.data), before, rtol=1e-6, atol=1e-7)
    bpy.data.objects.remove(bpy.data.objects["Renamed"])
    stand_in = floor.copy()  # a copy of the floor holds the group's bake too: it cannot stand in for the box
    stand_in.data = floor.data.copy()
    scene.collection.objects.link(stand_in)
    _operators().live.shadows.forget()
    done, problems = _operators().live.relight.relight_objects(scene, [floor], verify=True)
    assert done == [floor.name]
    assert [p.kind for p in problems] == [_operators().problems.Kind.NO_SHADOWS]
    assert scenes.colors(floor.data).max() > before.max() - 1e-6  # the box's shadow is gone
    assert (scenes.colors(floor.data) > before + 1e-3).any()


def test_a_scene_occluders_modifiers_shadow_after_the_group_is_rebuilt(scene):
    """A scene occluder (not baked) with an Array modifier: the bake's lights shadow the
    floor with every copy the modifier shows, and so does the group rebuilt from the
    records (as after a reopen), not with its base mesh alone."""
    scenes.uniform_world(scene, strength=0.0)
    bpy.ops.mesh.primitive_grid_add(x_subdivisions=64, y_subdivisions=64, size=4.0)
    floor = bpy.context.active_object
    scenes.white_diffuse(floor, (0.8, 0.8, 0.8))
    bpy.ops.mesh.primitive_cube_add(size=0.6, location=(-1.2, 0.0, 0.5))
    pillars = bpy.context.active_object
    array = pillars.modifiers.new("Array", "ARRAY")
    array.count, array.relative_offset_displace = 3, (2.0, 0.0, 0.0)  # copies at x = -1.2, 0, 1.2
    scenes.select_only(floor)
    assert bpy.ops.prt.bake(order=2, effects="SHADOWED", rays=16, use_scene_occluders=True) == {"FINISHED"}
    scenes.sun_lamp(scene, (0.0, 0.0, 1.0), 5.0)  # straight down: each copy shadows the floor under it
    bpy.context.view_layer.update()
    before = scenes.colors(floor.data)
    positions = scenes.positions(floor.data)
    for x in (-1.2, 0.0, 1.2):  # the floor under each copy is in shadow
        below = (np.abs(positions[:, 0] - x) < 0.2) & (np.abs(positions[:, 1]) < 0.2)
        assert before[below].max() < 0.5 * before.max(), x
    _operators().live.shadows.forget()  # as opening the file again does
    done, problems = _operators().live.relight.relight_objects(scene, [floor], verify=True)
    assert done == [floor.name] and problems == []
    np.testing.assert_allclose(scenes.colors(floor.data), before, rtol=1e-6, atol=1e-7)


@pytest.mark.skipif(bpy.app.version < (5, 0, 0), reason="the references were rendered with Blender 5.0's meshes")
def test_a_sunny_hdri_with_bounces_against_the_stored_cycles_reference(addon):
    """Suzanne under sunrise.exr with one bounce, against the stored 2,048-sample Cycles
    reference with one diffuse bounce: the sun's direct and bounced light taken out of
    the SH brings the 95th-percentile error under 4 %, from over 20 % with everything in
    the SH."""
    import accuracy
    scene = accuracy.fresh_scene()
    obj = accuracy.load_model("suzanne")
    accuracy.set_hdri(scene, "sunrise", "AUTO")
    reference = accuracy.load_reference("suzanne", "sunrise", 1, obj)
    assert bpy.ops.prt.bake(order=6, rays=512, bounces=1, effects="INTERREFLECTED") == {"FINISHED"}
    assert obj.data.prt.bounces == 1
    with_lights = accuracy.error_stats(scenes.colors(obj.data), reference)
    scene.prt.light_extraction = "NONE"
    sh_only = accuracy.error_stats(scenes.colors(obj.data), reference)
    print(f"sunrise, 1 bounce: p95 {with_lights[1]:.2%} with the sun extracted, {sh_only[1]:.2%} SH only")
    assert with_lights[1] < 0.04 and sh_only[1] > 0.2 and with_lights[0] < 0.5 * sh_only[0]
