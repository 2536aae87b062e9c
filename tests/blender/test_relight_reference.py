"""The live relight against the plain arithmetic it was optimised from (issue 17).

The reference below recomputes every colour from the bake's stored attributes and the
scene as it is now, without any of the live path's shortcuts: the World read afresh,
its projection windowed and scaled, turned into world space by the full SH rotation
matrix and into the object's frame by a second one, the SH product in float64, each
directional light in a pass of its own, its shadow rays traced in one batch and its
bounced light through the bounce part of the transfer. The live colours (float32) must
equal it to 1e-6 of the largest colour: the optimisations compose rotations and
reorder sums, nothing else. Then every change a cache could miss (the World's image,
strength and Mapping, an object's matrix, a Sun lamp, undo, a file reopened) must
relight to the reference of the changed scene.
"""

import math
import sys

import bpy
import numpy as np
import pytest

import scenes
from installed import MODULE


def _ops():
    return sys.modules[MODULE].operators


def _prt():
    return sys.modules[MODULE].prt


def _world_light(scene, order):
    """(world SH radiance (n2, 3), world lights [(direction, irradiance)]) as the scene's
    settings define them, with the full rotation matrices."""
    ops, sh = _ops(), _prt().sh
    settings = scene.prt
    graph = ops.data.lighting.read_world(scene.world)
    strength = graph.strength * settings.strength
    max_lights = settings.max_lights if settings.light_extraction == "AUTO" else 0
    coeffs, _, found = ops.data.lighting.project_image(graph.image, order, max_lights)
    coeffs = coeffs * sh.per_coefficient(ops.data.lighting.window_factors(settings, order), order)[:, None]
    lookup = graph.lookup_rotation @ _prt().frames.euler_xyz(tuple(settings.rotation))
    world = sh.rotation(lookup.T, order) @ coeffs * strength
    lights = [(lookup.T @ f.direction, f.irradiance * strength) for f in found]
    if settings.use_sun_lamps:
        lights += [(lamp.direction, lamp.irradiance) for lamp in ops.data.lighting.sun_lamps(scene)]
    return world, lights


def _visible(obj, local_direction):
    """(V,) bool toward a light (object frame), one batch of rays; None: no shadows baked."""
    found = _ops().live.shadows.for_object(obj)
    if found is None:
        return None
    group, rows, bake_rotation = found
    d = bake_rotation @ local_direction
    facing = group.usable[rows] & (group.normals[rows] @ d > 0.0)
    visible = np.zeros(len(rows), dtype=bool)
    origins = group.origins[rows][facing]
    visible[facing] = ~group.scene.occluded(origins, np.tile(d.astype(np.float32), (len(origins), 1)))
    return visible


def reference_colors(scene, obj):
    """(V, 3) float64 radiance of ``obj`` under the scene's light, from its attributes."""
    ops, prt = _ops(), _prt()
    mesh, rec = obj.data, obj.data.prt
    n2 = rec.order ** 2
    world, lights = _world_light(scene, rec.order)
    rotation = prt.frames.rotation_part(np.array(obj.matrix_world))
    gain = 2.0 ** scene.prt.exposure
    local = (prt.sh.rotation(rotation.T, rec.order) @ world[:n2] * gain).astype(np.float32).astype(np.float64)
    transfer = ops.data.mesh_io.read_transfer(mesh, rec.order, rec.channels).astype(np.float64)
    out = transfer @ local if transfer.ndim == 2 else np.einsum("vjc,jc->vc", transfer, local)
    if not lights:
        return out
    normals = ops.data.mesh_io.read_vectors(mesh, ops.data.mesh_io.NORMAL_ATTRIBUTE).astype(np.float64)
    length = np.linalg.norm(normals, axis=1)
    normals = np.where(length[:, None] > 0.5, normals / np.maximum(length, 1e-300)[:, None], 0.0)
    albedo = ops.data.mesh_io.read_vectors(mesh, ops.data.mesh_io.ALBEDO_ATTRIBUTE).astype(np.float64)
    bounced_light = np.zeros((n2, 3))
    for direction, irradiance in lights:
        d = rotation.T @ direction
        visible = _visible(obj, d) if rec.shadowed else None
        out += prt.relight.directional_radiance(normals, albedo, d, irradiance, visible) * gain
        bounced_light += prt.sh.basis(d, rec.order)[0][:, None] * irradiance[None, :] * gain
    if rec.bounces:
        bounced = ops.data.mesh_io.read_transfer(mesh, rec.order, rec.channels, ops.data.mesh_io.BOUNCE_PREFIX)
        b = bounced.astype(np.float64)
        part = b @ bounced_light if b.ndim == 2 else np.einsum("vjc,jc->vc", b, bounced_light)
        out += np.maximum(part, 0.0)
    return out


def assert_relit_as_reference(scene, objects):
    for obj in objects:
        want = reference_colors(scene, obj)
        got = scenes.colors(obj.data)
        assert np.abs(want).max() > 1e-3, "nothing lit: the check would be empty"
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-6 * np.abs(want).max(), err_msg=obj.name)


def _sun_lamp(scene, direction, strength):
    from mathutils import Vector
    lamp = bpy.data.objects.new("Sun", bpy.data.lights.new("Sun", "SUN"))
    lamp.data.energy = strength
    scene.collection.objects.link(lamp)
    lamp.rotation_mode = "QUATERNION"
    lamp.rotation_quaternion = Vector(direction).normalized().to_track_quat("Z", "Y")
    return lamp


def _grey(scene):
    scenes.world_with_hdri(scene, "forest")
    obj = scenes.smooth_sphere(segments=32, rings=16, rotation=(0.4, -0.3, 0.9), albedo=0.8)
    scene.prt.light_extraction = "NONE"
    return [obj], dict(order=5, effects="UNSHADOWED")


def _rgb(scene):
    objects, bake = _grey(scene)
    scenes.white_diffuse(objects[0], (0.9, 0.5, 0.2))
    return objects, bake


def _lights(scene):
    scenes.world_with_hdri(scene, "sunrise", rotation=(0.2, -0.1, 0.7))
    obj = scenes.suzanne(levels=1, rotation=(0.3, 0.2, -0.5), albedo=0.7)
    _sun_lamp(scene, (0.4, -0.6, 0.7), 3.0)
    scene.prt.light_extraction = "AUTO"
    return [obj], dict(order=4, effects="SHADOWED", rays=64)


def _bounces(scene):
    objects, _ = _lights(scene)
    return objects, dict(order=4, effects="INTERREFLECTED", rays=64, bounces=1)


def _several(scene):
    scenes.world_with_hdri(scene, "forest", rotation=(0.0, 0.3, 1.2))
    monkey = scenes.suzanne(levels=1, rotation=(1.0, 0.2, 0.4), albedo=0.6)
    ball = scenes.smooth_sphere(segments=32, rings=16, location=(1.6, 0.0, 0.0))
    scenes.white_diffuse(ball, (0.3, 0.8, 0.4))
    scene.prt.light_extraction = "AUTO"
    scenes.select_only(monkey, ball)
    return [monkey, ball], dict(order=4, effects="INTERREFLECTED", rays=64, bounces=1)


@pytest.mark.parametrize("case", [_grey, _rgb, _lights, _bounces, _several], ids=lambda f: f.__name__[1:])
def test_the_live_relight_is_the_plain_arithmetic(scene, case):
    objects, bake = case(scene)
    assert bpy.ops.prt.bake(**bake) == {"FINISHED"}
    if case is _lights:
        assert len(_world_light(scene, 4)[1]) >= 2  # the sun of sunrise.exr and the lamp
    for rotation in ((0.0, 0.0, 0.9), (0.5, -0.4, 2.0), (math.pi, 0.2, -1.0)):
        scene.prt.rotation = rotation
        assert_relit_as_reference(scene, objects)
    objects[0].rotation_euler = (0.1, 1.2, -0.3)  # a turned object: its frame anew
    bpy.context.view_layer.update()
    assert_relit_as_reference(scene, objects)
    assert bpy.ops.prt.relight() == {"FINISHED"}
    assert_relit_as_reference(scene, objects)


# ------------------------------------------------------------ no cache serves stale light

@pytest.fixture
def lit(scene):
    """Suzanne with shadows under sunrise.exr turned by a Mapping, and a Sun lamp."""
    objects, bake = _lights(scene)
    assert bpy.ops.prt.bake(**bake) == {"FINISHED"}
    scene.prt.rotation = (0.0, 0.0, 0.4)
    assert_relit_as_reference(scene, objects)
    return objects


def _nodes(scene):
    return scene.world.node_tree.nodes


def _relit_by_a_turn(scene, objects, z=1.3):
    """Relight as the panel does (a turn of the light), then check against the reference."""
    before = [scenes.colors(o.data) for o in objects]
    scene.prt.rotation = (0.0, 0.0, z)
    assert_relit_as_reference(scene, objects)
    return before


def _changed(before, objects):
    return max(np.abs(scenes.colors(o.data) - b).max() for o, b in zip(objects, before, strict=True)) > 1e-3


@pytest.mark.parametrize("change", ["strength", "image", "mapping", "panel strength", "window"])
def test_a_changed_world_is_read_again(scene, lit, change):
    nodes = _nodes(scene)
    scene.prt.rotation = (0.0, 0.0, 1.3)
    before = [scenes.colors(o.data) for o in lit]
    if change == "strength":
        nodes["Background"].inputs["Strength"].default_value = 2.5
    elif change == "image":
        env = next(n for n in nodes if n.bl_idname == "ShaderNodeTexEnvironment")
        env.image = bpy.data.images.load(scenes.hdri_path("forest"), check_existing=True)
    elif change == "mapping":
        next(n for n in nodes if n.bl_idname == "ShaderNodeMapping").inputs["Rotation"].default_value = (0.5, 0.1, -2)
    elif change == "panel strength":
        scene.prt.strength = 0.5
    else:
        scene.prt.window = "HANNING"
    bpy.context.view_layer.update()
    scene.prt.rotation = (0.0, 0.0, 1.3)  # the same turn: only the World changed
    assert _changed(before, lit)
    assert_relit_as_reference(scene, lit)


def test_a_world_change_relights_by_itself(scene, lit):
    """Editing the World's nodes relights at once, as a Sun lamp's change does."""
    before = [scenes.colors(o.data) for o in lit]
    _nodes(scene)["Background"].inputs["Strength"].default_value = 0.3
    bpy.context.view_layer.update()
    assert _changed(before, lit)
    assert_relit_as_reference(scene, lit)


def test_a_moved_object_and_a_changed_lamp_relight(scene, lit):
    lit[0].rotation_euler = (0.9, -0.4, 0.2)
    bpy.context.view_layer.update()
    assert_relit_as_reference(scene, lit)
    lamp = bpy.data.objects["Sun"]
    before = [scenes.colors(o.data) for o in lit]
    lamp.rotation_quaternion = (0.8, 0.4, 0.2, 0.4)
    lamp.data.energy = 6.0
    bpy.context.view_layer.update()
    assert _changed(before, lit)
    assert_relit_as_reference(scene, lit)


def test_undo_and_a_reopened_file_relight_from_what_they_restore(scene, lit, tmp_path):
    window = bpy.context.window_manager.windows[0]
    bpy.ops.ed.undo_push(message="Before the strength")
    _nodes(scene)["Background"].inputs["Strength"].default_value = 3.0
    bpy.ops.ed.undo_push(message="Strength")
    _relit_by_a_turn(scene, lit, 0.8)
    with bpy.context.temp_override(window=window):
        assert bpy.ops.ed.undo() == {"FINISHED"}
    scene = bpy.context.scene
    objects = [bpy.data.objects[o] for o in ("Suzanne",)]
    assert _nodes(scene)["Background"].inputs["Strength"].default_value == pytest.approx(1.0)
    _relit_by_a_turn(scene, objects, 2.1)
    path = tmp_path / "relit.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    bpy.ops.wm.open_mainfile(filepath=str(path))
    scene = bpy.context.scene
    objects = [bpy.data.objects["Suzanne"]]
    _relit_by_a_turn(scene, objects, -0.6)
