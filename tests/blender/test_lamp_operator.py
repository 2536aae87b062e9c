"""Point, Spot and Area lamps (issue 19) through the operator: Suzanne beside each lamp
type and shape under a black World, against Cycles' direct diffuse light per vertex
(DIRECT + COLOR; the error over the mean radiance); moving a lamp relights and equals a
fresh bake; which lamps count (hidden, not rendered, no diffuse visibility, the switch);
emission shaders are named as not lamps."""

import math

import bpy
import numpy as np
import pytest

import scenes

LAMPS = {
    "point": ("POINT", {"energy": 60.0, "shadow_soft_size": 0.0}),
    "point soft 10 cm": ("POINT", {"energy": 60.0, "shadow_soft_size": 0.1}),
    "point sphere 10 cm": ("POINT", {"energy": 60.0, "shadow_soft_size": 0.1, "use_soft_falloff": False}),
    "spot": ("SPOT", {"energy": 150.0, "shadow_soft_size": 0.0, "spot_size": math.radians(35.0),
                      "spot_blend": 0.3}),
    "area square": ("AREA", {"energy": 80.0, "shape": "SQUARE", "size": 0.6}),
    "area rectangle, spread 90": ("AREA", {"energy": 80.0, "shape": "RECTANGLE", "size": 0.8, "size_y": 0.3,
                                           "spread": math.radians(90.0)}),
    "area disk": ("AREA", {"energy": 80.0, "shape": "DISK", "size": 0.6}),
    "area ellipse": ("AREA", {"energy": 80.0, "shape": "ELLIPSE", "size": 0.8, "size_y": 0.4}),
}


@pytest.mark.slow
@pytest.mark.parametrize("name", list(LAMPS))
def test_each_lamp_is_cycles_direct_light(scene, name):
    kind, settings = LAMPS[name]
    scenes.uniform_world(scene, strength=0.0)
    obj = scenes.suzanne(levels=2, rotation=(0.3, 0.0, 0.5), albedo=0.8)
    scenes.lamp(scene, kind, (1.2, -1.0, 0.9), **settings)
    assert bpy.ops.prt.bake(order=3, effects="SHADOWED", rays=64) == {"FINISHED"}
    ours = scenes.colors(obj.data)
    cycles = scenes.cycles_diffuse_bake(scene, obj, samples=1024)
    median, p95 = _compare(name, ours, cycles)
    assert cycles.mean() > 0.01  # the lamp lights it
    assert median <= 0.01 and p95 <= 0.03, (median, p95)


@pytest.mark.parametrize("kind, settings", [("POINT", {"energy": 30.0, "shadow_soft_size": 0.1}),
                                             ("SPOT", {"energy": 60.0, "spot_size": 1.2, "spot_blend": 0.3}),
                                             ("AREA", {"energy": 50.0, "size": 0.4})])
def test_moving_a_lamp_relights_at_once_as_a_fresh_bake_would(scene, kind, settings):
    scenes.uniform_world(scene, strength=0.0)
    obj = scenes.suzanne(levels=1, albedo=0.8)
    lamp = scenes.lamp(scene, kind, (1.0, -1.0, 1.0), **settings)
    assert bpy.ops.prt.bake(order=3, effects="SHADOWED", rays=32) == {"FINISHED"}
    before = scenes.colors(obj.data).copy()
    lamp.location = (-1.0, -1.2, 0.5)
    bpy.context.view_layer.update()  # the depsgraph handler relights
    moved = scenes.colors(obj.data).copy()
    assert np.abs(moved - before).max() > 0.05
    assert bpy.ops.prt.bake(order=3, effects="SHADOWED", rays=32) == {"FINISHED"}
    np.testing.assert_allclose(moved, scenes.colors(obj.data), rtol=0, atol=1e-5)


def test_only_lamps_cycles_renders_on_diffuse_surfaces_count(scene):
    import sys

    from installed import MODULE
    lighting = sys.modules[MODULE].operators.data.lighting
    scenes.uniform_world(scene, strength=0.0)
    lamp = scenes.lamp(scene, "POINT", (0.0, 0.0, 2.0), energy=10.0)
    (found,) = lighting.scene_light(scene, 2).lamps
    assert found.kind == "POINT" and found.name == lamp.name
    for owner, name in ((lamp, "hide_render"), (lamp, "visible_diffuse"), (scene.prt, "use_lamps")):
        shown = getattr(owner, name)
        setattr(owner, name, not shown)
        assert lighting.scene_light(scene, 2).lamps == (), name
        setattr(owner, name, shown)
        assert len(lighting.scene_light(scene, 2).lamps) == 1
    lamp.hide_set(True)
    assert lighting.scene_light(scene, 2).lamps == ()
    lamp.hide_set(False)
    # A spot scaled to nothing has no cone: left out, and a bake under it still works.
    spot = scenes.lamp(scene, "SPOT", (0.0, 0.0, 2.0), energy=10.0)
    spot.scale = (0.0, 1.0, 1.0)
    bpy.context.view_layer.update()
    assert [found.name for found in lighting.scene_light(scene, 2).lamps] == [lamp.name]
    scenes.suzanne(levels=0)
    assert bpy.ops.prt.bake(order=2) == {"FINISHED"}
    assert scene.prt.use_sun_lamps  # the old switch holds the new one's setting


def test_an_emission_shader_is_named_as_not_a_lamp(scene, capfd):
    scenes.uniform_world(scene, strength=1.0)
    obj = scenes.suzanne(levels=0)
    bpy.ops.mesh.primitive_plane_add(location=(0.0, 0.0, 3.0))
    glow = bpy.context.active_object
    material = bpy.data.materials.new("Glow")
    scenes._use_nodes(material)
    tree = material.node_tree
    emission = tree.nodes.new("ShaderNodeEmission")
    emission.inputs["Strength"].default_value = 5.0
    tree.links.new(emission.outputs[0], tree.nodes["Material Output"].inputs["Surface"])
    glow.data.materials.append(material)
    scenes.select_only(obj)
    capfd.readouterr()
    assert bpy.ops.prt.bake(order=2) == {"FINISHED"}
    out = capfd.readouterr().out
    assert "Emission shaders are not lamps" in out and glow.name in out, out


def test_a_texel_baked_plane_under_a_point_lamp_is_the_inverse_square_law(scene):
    """Each texel of a plane's light image against albedo / pi x P cos / (4 pi d^2) at its
    centre: the lamp's light per texel, at each texel's own position."""
    scenes.uniform_world(scene, strength=0.0)
    bpy.ops.mesh.primitive_plane_add(size=2.0)
    plane = bpy.context.active_object
    scenes.white_diffuse(plane, (0.8, 0.8, 0.8))
    position = np.array([0.3, -0.2, 1.5])
    scenes.lamp(scene, "POINT", tuple(position), energy=40.0, shadow_soft_size=0.0)
    res = 32
    assert bpy.ops.prt.bake(target="TEXELS", resolution=res, order=2) == {"FINISHED"}
    ours = scenes.image_rgb(plane.data.prt.image)
    centre = (np.arange(res) + 0.5) / res * 2.0 - 1.0
    x, y = np.meshgrid(centre, centre)  # rows from the bottom: y grows with the row
    to_lamp = position[None, None, :] - np.stack([x, y, np.zeros_like(x)], axis=-1)
    d2 = np.einsum("ijk,ijk->ij", to_lamp, to_lamp)
    want = 0.8 / math.pi * 40.0 * (position[2] / np.sqrt(d2)) / (4.0 * math.pi * d2)
    np.testing.assert_allclose(ours[:, :, 0], want, rtol=1e-5)


def _compare(name, ours, cycles):
    err = scenes.relative_error(ours, cycles)
    median, p95 = float(np.median(err)), float(np.percentile(err, 95))
    print(f"{name}: median {median:.2%}, p95 {p95:.2%} (mean radiance {cycles.mean():.3g})")
    return median, p95


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["POINT", "SPOT", "AREA"])
def test_a_lamp_with_one_bounce_is_cycles_with_one_diffuse_bounce(scene, kind):
    """Suzanne over a floor (a plane baked with it, in one group), lit by a lamp; Cycles
    with DIRECT + INDIRECT + COLOR and one diffuse bounce. The floor's bounced light
    reaches the chin and the underside, through the bake's bounce part at each vertex's
    own direction to the lamp."""
    scenes.uniform_world(scene, strength=0.0)
    obj = scenes.suzanne(levels=2, rotation=(0.3, 0.0, 0.5), albedo=0.8)
    bpy.ops.mesh.primitive_grid_add(x_subdivisions=40, y_subdivisions=40, size=4.0, location=(0.0, 0.0, -1.0))
    floor = bpy.context.active_object
    scenes.white_diffuse(floor, (0.8, 0.8, 0.8))
    settings = LAMPS[{"POINT": "point", "SPOT": "spot", "AREA": "area square"}[kind]][1]
    scenes.lamp(scene, kind, (1.2, -1.0, 0.9), **settings)
    obj.select_set(True)
    bpy.context.view_layer.objects.active = obj
    assert bpy.ops.prt.bake(order=5, effects="INTERREFLECTED", rays=512, bounces=1) == {"FINISHED"}
    ours = scenes.colors(obj.data)
    scene.cycles.max_bounces = 1
    scene.cycles.diffuse_bounces = 1
    cycles = scenes.cycles_diffuse_bake(scene, obj, samples=1024, passes=("DIRECT", "INDIRECT", "COLOR"))
    direct = scenes.cycles_diffuse_bake(scene, obj, samples=256)
    assert (cycles - direct).mean() > 0.05 * cycles.mean()  # the bounce matters here
    median, p95 = _compare(f"{kind.lower()}, one bounce", ours, cycles)
    assert median <= 0.02 and p95 <= 0.06, (median, p95)


def _two_dozen_lamps(scene):
    """24 small lamps around Suzanne, 1.6 to 2.6 m from her centre, of mixed colours and
    power, a third of them spots aimed at her."""
    rng = np.random.default_rng(24)
    found = []
    for k in range(24):
        direction = rng.normal(size=3)
        direction[2] = abs(direction[2]) * 0.8 - 0.2
        direction /= np.linalg.norm(direction)
        where = direction * rng.uniform(1.6, 2.6)
        kind = "SPOT" if k % 3 == 0 else "POINT"
        settings = {"energy": float(rng.uniform(5.0, 40.0)), "shadow_soft_size": 0.05,
                    "color": tuple(float(c) for c in rng.uniform(0.5, 1.0, 3))}
        if kind == "SPOT":
            settings.update(spot_size=math.radians(50.0), spot_blend=0.2)
        found.append(scenes.lamp(scene, kind, tuple(where), target=(0.0, 0.0, 0.0), **settings))
    return found


def _anchors(scene, obj):
    """The colours of ``obj`` (baked with every lamp through probes) with the grid's light
    swapped for Annen et al.'s first-order Taylor expansion, and for one probe."""
    import sys

    from installed import MODULE
    addon = sys.modules[MODULE]
    probes, relight = addon.prt.probes, addon.prt.relight
    rec = obj.data.prt
    packed = relight.PackedTransfer(addon.operators.data.mesh_io.read_transfer(obj.data, rec.order, rec.channels))
    group, rows, rotation = addon.operators.live.shadows.for_object(obj, lamps=True)
    found = addon.operators.data.lighting.scene_light(scene, rec.order).lamps
    points = group.positions[rows]
    grid = relight.probes_radiance(packed, probes.probe_light(found, points, rotation, rec.order))
    shown = scenes.colors(obj.data)
    return {name: shown - grid + relight.probes_radiance(packed, probes.taylor_light(found, points, rotation,
                                                                                     rec.order, gradient))
            for name, gradient in (("SH gradients (Annen 2004)", True), ("one probe", False))}


@pytest.mark.slow
def test_two_dozen_lamps_through_probes_are_cycles_direct_light(scene, capfd):
    """Past ``max_lamps`` exact lamps the rest go through SH probes around the object,
    lit through the transfer (its soft shadows): against Cycles' direct light, at the
    default 8 exact, and all 24 through probes; all 24 exact for the comparison."""
    scenes.uniform_world(scene, strength=0.0)
    obj = scenes.suzanne(levels=2, rotation=(0.3, 0.0, 0.5), albedo=0.8)
    _two_dozen_lamps(scene)
    cycles = scenes.cycles_diffuse_bake(scene, obj, samples=1024)
    errors = {}
    for limit in (24, 8, 0):
        scene.prt.max_lamps = limit
        scenes.select_only(obj)
        capfd.readouterr()
        assert bpy.ops.prt.bake(order=5, effects="SHADOWED", rays=256) == {"FINISHED"}
        out = capfd.readouterr().out
        errors[limit] = _compare(f"{limit} exact", scenes.colors(obj.data), cycles)
        if limit < 24:
            assert f"{limit} lamps exact, {24 - limit} through" in out, out
    # The anchor, on the bake with every lamp through probes: Annen et al.'s SH gradient
    # at the centre, and one probe shared by every vertex, in place of the grid.
    for name, light in _anchors(scene, obj).items():
        errors[name] = _compare(f"all through {name}", light, cycles)
        assert errors[name][1] > errors[0][1], errors  # the grid beats them
    assert errors[24][0] <= 0.01 and errors[24][1] <= 0.03, errors
    assert errors[8][0] <= 0.03 and errors[8][1] <= 0.08, errors  # the aim, at the defaults
    # All 24 through probes: their shadows are the order-5 SH's, softer than a 5 cm lamp's.
    assert errors[0][0] <= 0.05 and errors[0][1] <= 0.25, errors
    assert errors[24][1] < errors[8][1] < errors[0][1], errors


def test_a_sun_lamps_temperature_is_cycles(scene):
    """A Sun lamp's Temperature colours its light (Cycles multiplies it in, light.cpp),
    and one invisible to diffuse rays gives none."""
    if "use_temperature" not in bpy.types.Light.bl_rna.properties:
        pytest.skip("Blender before 4.4 has no lamp temperature")
    scenes.uniform_world(scene, strength=0.0)
    bpy.ops.mesh.primitive_grid_add(x_subdivisions=4, y_subdivisions=4, size=2.0)
    plane = bpy.context.active_object
    scenes.white_diffuse(plane, (0.8, 0.8, 0.8))
    sun = scenes.lamp(scene, "SUN", (0.5, -0.3, 2.0), energy=3.0, angle=0.0, use_temperature=True,
                      temperature=3200.0)
    assert bpy.ops.prt.bake(order=2, effects="SHADOWED", rays=16) == {"FINISHED"}
    ours = scenes.colors(plane.data)
    cycles = scenes.cycles_diffuse_bake(scene, plane, samples=16)
    assert np.all(ours[:, 0] > 1.5 * ours[:, 2])  # warm
    np.testing.assert_allclose(ours, cycles, rtol=2e-3)
    sun.visible_diffuse = False
    assert bpy.ops.prt.bake(order=2, effects="SHADOWED", rays=16) == {"FINISHED"}
    np.testing.assert_allclose(scenes.colors(plane.data), 0.0, atol=1e-7)


def test_a_moving_area_lamp_gives_a_first_answer_then_full_quality_at_rest(scene, monkeypatch):
    """In a UI session a lamp's change is shown at once as the lamp at its centre (one
    ray per vertex), and once the lamp rests (``live.lamps_at_rest``, a timer) at full
    quality: then equal to a fresh bake's colours."""
    import sys

    from installed import MODULE
    live = sys.modules[MODULE].operators.live.relight
    monkeypatch.setattr(live, "_progressive", lambda: True)
    scenes.uniform_world(scene, strength=0.0)
    obj = scenes.suzanne(levels=1, albedo=0.8)
    lamp = scenes.lamp(scene, "AREA", (1.0, -1.0, 1.0), energy=50.0, size=0.8)
    assert bpy.ops.prt.bake(order=3, effects="SHADOWED", rays=32) == {"FINISHED"}
    lamp.location = (-1.0, -1.2, 0.5)
    bpy.context.view_layer.update()
    first = scenes.colors(obj.data).copy()
    assert bpy.app.timers.is_registered(live.lamps_at_rest)
    live._rough["since"] -= live.REST_SECONDS  # the lamp has rested
    try:
        assert live.lamps_at_rest() is None
    finally:
        if bpy.app.timers.is_registered(live.lamps_at_rest):
            bpy.app.timers.unregister(live.lamps_at_rest)
    rested = scenes.colors(obj.data).copy()
    assert bpy.ops.prt.bake(order=3, effects="SHADOWED", rays=32) == {"FINISHED"}
    baked = scenes.colors(obj.data)
    np.testing.assert_allclose(rested, baked, rtol=0, atol=1e-5)
    lit = baked.mean(axis=1) > 0.0
    err = scenes.relative_error(first[lit], baked[lit])
    print(f"area lamp, first answer against full, lit vertices: median {np.median(err):.2%}, "
          f"p95 {np.percentile(err, 95):.2%}")
    assert 0.0 < np.median(err) < 0.1  # a first answer, near the full one


@pytest.mark.parametrize("kind", ["POINT", "AREA"])
def test_a_texel_baked_floor_under_a_lamp_is_cycles_image_bake(scene, kind):
    """The cube on the 4-vertex floor, texel-baked at 128 x 128, under a soft point lamp
    or an area lamp and a black World: the floor's light image against Cycles' direct
    image bake outside the cube's footprint (the cube's soft shadow on it included), the
    error over the mean radiance."""
    res = 128
    floor, cube = scenes.cube_on_floor(scene, "sunrise", res)
    scenes.uniform_world(scene, strength=0.0)
    settings = ({"energy": 150.0, "shadow_soft_size": 0.2} if kind == "POINT" else
                {"energy": 200.0, "shape": "SQUARE", "size": 0.8})
    scenes.lamp(scene, kind, (1.2, -0.9, 1.8), **settings)
    scenes.select_only(floor, cube)
    assert bpy.ops.prt.bake(target="TEXELS", resolution=res, order=3, rays=64, effects="SHADOWED") == {"FINISHED"}
    ours = scenes.image_rgb(floor.data.prt.image)
    cycles = scenes.cycles_image_bake(scene, floor, res, samples=256, direct_only=True)
    outside = scenes.outside_footprint(res)
    error = np.abs(ours - cycles).mean(axis=2)[outside] / cycles.mean(axis=2)[outside].mean()
    median, p95 = float(np.median(error)), float(np.percentile(error, 95))
    print(f"texel floor under a {kind.lower()} lamp: median {median:.2%}, p95 {p95:.2%}, max {error.max():.2%}")
    shade = cycles.mean(axis=2)[outside]
    assert np.percentile(shade, 2) < 0.5 * np.median(shade)  # the cube's shadow is on the floor
    assert median <= 0.01 and p95 <= 0.03, (median, p95)
