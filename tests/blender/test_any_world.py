"""Any World as Cycles shades it (issue 32): a World that is more than one Environment
Texture is rendered as the diffuse rays see it (``world_render``) and lit as an HDRI of
those pixels is, its bright lights (a Sky Texture's sun disc) taken out; one
Environment Texture keeps the direct path; the report says which. Against Cycles:
Suzanne over a floor under a Sky Texture, a Light Path World and a gradient mixed with
an HDRI (the slow tier); a keyframed sky lights each frame by its own sun."""

import math
import sys

import bpy
import numpy as np
import pytest

import scenes
from installed import MODULE


def _lighting():
    return sys.modules[MODULE].operators.data.lighting


def sky_world(scene, elevation=30.0, rotation=0.7):
    """Blender's default Sky Texture with its sun disc ``elevation`` degrees up, turned by
    ``rotation`` (radians) about the zenith."""
    world = scenes.uniform_world(scene)
    sky = world.node_tree.nodes.new("ShaderNodeTexSky")
    sky.sun_disc, sky.sun_elevation, sky.sun_rotation = True, math.radians(elevation), rotation
    world.node_tree.links.new(sky.outputs["Color"], world.node_tree.nodes["Background"].inputs["Color"])
    scene.prt.light_source = "WORLD"
    return world


def light_path_world(scene):
    """The camera sees a flat white; every other ray (the diffuse ones) forest.exr."""
    world = scenes.world_with_hdri(scene, "forest", rotation=(0.0, 0.0, 0.8))
    tree = world.node_tree
    forest = tree.nodes["Background"]
    white = tree.nodes.new("ShaderNodeBackground")
    mix = tree.nodes.new("ShaderNodeMixShader")
    path = tree.nodes.new("ShaderNodeLightPath")
    tree.links.new(path.outputs["Is Camera Ray"], mix.inputs["Fac"])
    tree.links.new(forest.outputs[0], mix.inputs[1])
    tree.links.new(white.outputs[0], mix.inputs[2])
    tree.links.new(mix.outputs[0], tree.nodes["World Output"].inputs["Surface"])
    scene.prt.light_source = "WORLD"
    return world


def gradient_world(scene):
    """forest.exr mixed half and half with a blue-to-white gradient up the sky."""
    world = scenes.world_with_hdri(scene, "forest")
    tree = world.node_tree
    env, background = tree.nodes["Environment Texture"], tree.nodes["Background"]
    coordinates = tree.nodes.new("ShaderNodeTexCoord")
    gradient = tree.nodes.new("ShaderNodeTexGradient")
    gradient.gradient_type = "SPHERICAL"
    ramp = tree.nodes.new("ShaderNodeValToRGB")
    ramp.color_ramp.elements[0].color = (0.1, 0.2, 0.6, 1.0)
    ramp.color_ramp.elements[1].color = (1.0, 1.0, 1.0, 1.0)
    mix = tree.nodes.new("ShaderNodeMix")
    mix.data_type = "RGBA"
    mix.inputs["Factor"].default_value = 0.5
    tree.links.new(coordinates.outputs["Generated"], gradient.inputs["Vector"])
    tree.links.new(gradient.outputs["Fac"], ramp.inputs["Fac"])
    tree.links.new(env.outputs["Color"], mix.inputs["A"])
    tree.links.new(ramp.outputs["Color"], mix.inputs["B"])
    tree.links.new(mix.outputs["Result"], background.inputs["Color"])
    scene.prt.light_source = "WORLD"
    return world


def test_an_environment_texture_alone_is_read_directly(scene):
    scenes.world_with_hdri(scene, "forest", rotation=(0.0, 0.0, 0.4))
    scene.prt.light_source = "WORLD"
    path = _lighting().scene_light(scene, 4).path
    assert path.startswith("the World's Environment Texture 'forest.exr', read directly"), path


def test_a_sky_world_is_rendered_and_its_sun_taken_out(scene):
    """The sky's sun disc, a light far smaller and brighter than any pixel's share, is
    found at the sky's own elevation and most of the light."""
    sky_world(scene, elevation=30.0)
    light = _lighting().scene_light(scene, 6)
    print(f"\n{light.path}; bright lights: {light.describe()}")
    assert light.path.startswith("World 'Uniform' rendered by Cycles as the diffuse rays see it, since its "
                                 "Background's colour comes from 'Sky Texture' (ShaderNodeTexSky): 512 x 256 pixels")
    sun = max(light.lights, key=lambda x: x.share)
    assert abs(math.degrees(math.asin(sun.direction[2])) - 30.0) < 1.0
    assert sun.share > 0.5
    again = _lighting().scene_light(scene, 6)  # the World unchanged: no second render
    assert again.path == light.path and np.array_equal(again.unturned, light.unturned)


def test_a_change_of_the_worlds_nodes_renders_again(scene):
    world = sky_world(scene, elevation=30.0)
    first = _lighting().scene_light(scene, 4)
    world.node_tree.nodes["Sky Texture"].sun_elevation = math.radians(50.0)
    second = _lighting().scene_light(scene, 4)
    sun = max(second.lights, key=lambda x: x.share)
    assert abs(math.degrees(math.asin(sun.direction[2])) - 50.0) < 1.0
    assert not np.allclose(first.unturned, second.unturned)


def _suzanne_over_a_floor(scene):
    obj = scenes.suzanne(levels=2, rotation=(0.3, 0.0, 0.5), albedo=0.8)
    # A floor of many vertices: the bounce it gives follows the shadow Suzanne casts on it.
    bpy.ops.mesh.primitive_grid_add(x_subdivisions=64, y_subdivisions=64, size=8.0, location=(0.0, 0.0, -1.2))
    floor = bpy.context.active_object
    scenes.white_diffuse(floor, (0.8, 0.8, 0.8))
    scenes.select_only(obj, floor)
    return obj


def _against_cycles(scene, obj):
    scene.cycles.max_bounces = scene.cycles.diffuse_bounces = 1
    # Cycles clamps each indirect sample at 10 by default: the floor's bounce of a sun disc
    # of thousands, sampled at the floor, is cut to a fraction (here about 28 % of that light lost).
    scene.cycles.sample_clamp_indirect = 0.0
    assert bpy.ops.prt.bake(order=6, rays=512, bounces=1) == {"FINISHED"}
    ours = scenes.colors(obj.data)
    cycles = scenes.cycles_diffuse_bake(scene, obj, samples=1024, passes=("DIRECT", "INDIRECT", "COLOR"))
    err = scenes.relative_error(ours, cycles)
    return float(np.median(err)), float(np.percentile(err, 95))


@pytest.mark.slow
@pytest.mark.parametrize("make", [sky_world, light_path_world, gradient_world])
def test_suzanne_over_a_floor_against_cycles(scene, make):
    """Order 6, 512 rays, one bounce, against Cycles at 1,024 samples: median <= 2 %,
    p95 <= 8 % (the issue's aims)."""
    make(scene)
    obj = _suzanne_over_a_floor(scene)
    median, p95 = _against_cycles(scene, obj)
    print(f"\n{make.__name__}: median {median:.2%}, p95 {p95:.2%}")
    assert median <= 0.02 and p95 <= 0.08


def test_a_keyframed_sky_lights_each_frame_by_its_sun(scene):
    """The sun's elevation keyframed 20 degrees at frame 1 and 50 at 11: a frame change
    renders the World as animated there (the render holds the values of the frame
    shown, not its own evaluation of the keys)."""
    world = sky_world(scene, elevation=20.0)
    sky = world.node_tree.nodes["Sky Texture"]
    for frame, degrees in ((1, 20.0), (11, 50.0)):
        sky.sun_elevation = math.radians(degrees)
        sky.keyframe_insert("sun_elevation", frame=frame)
    for frame, degrees in ((11, 50.0), (1, 20.0)):
        scene.frame_set(frame)
        sun = max(_lighting().scene_light(scene, 4).lights, key=lambda x: x.share)
        assert abs(math.degrees(math.asin(sun.direction[2])) - degrees) < 1.0, frame


def _sun(scene):
    return max(_lighting().scene_light(scene, 4).lights, key=lambda x: x.share)


def test_a_driven_sky_follows_the_frame(scene, monkeypatch):
    """A driver on the sky's sun elevation (20 + frame degrees) renders the World again
    at each new frame; one on its rotation (frame / 10 radians) turns it, rendering
    nothing."""
    world = sky_world(scene, elevation=20.0, rotation=0.0)
    sky = world.node_tree.nodes["Sky Texture"]
    driver = sky.driver_add("sun_elevation").driver
    driver.type, driver.expression = "SCRIPTED", "radians(20 + frame)"
    for frame in (10, 15):
        scene.frame_set(frame)
        assert abs(math.degrees(math.asin(_sun(scene).direction[2])) - (20.0 + frame)) < 1.0, frame
    sky.driver_remove("sun_elevation")
    driver = sky.driver_add("sun_rotation").driver
    driver.type, driver.expression = "SCRIPTED", "frame / 10"
    scene.frame_set(20)
    _sun(scene)
    render = sys.modules[MODULE].operators.data.world_render
    monkeypatch.setattr(render, "_Job", lambda *a: pytest.fail("a render for a turn"))
    azimuths = []
    for frame in (21, 22, 23):
        scene.frame_set(frame)
        sun = _sun(scene)
        azimuths.append(math.atan2(sun.direction[1], sun.direction[0]))
    np.testing.assert_allclose(np.abs(np.diff(np.unwrap(azimuths))), 0.1, atol=0.01)


def test_a_change_inside_a_colour_ramp_renders_again(scene):
    """The digest that decides a new render reads a node's own structs (a Color Ramp's
    elements), not only its inputs; a change of a node's place in the editor is none."""
    world = gradient_world(scene)
    module = sys.modules[MODULE].operators.data.world_render
    first = module.state_key(world)
    ramp = world.node_tree.nodes["Color Ramp"]
    ramp.location = (400.0, 300.0)
    assert module.state_key(world) == first
    ramp.color_ramp.elements[1].color = (1.0, 0.5, 0.2, 1.0)
    assert module.state_key(world) != first


def test_in_a_ui_session_the_last_light_answers_while_the_world_renders(scene, monkeypatch):
    """The live relight does not wait for a World's render in a UI session: the last
    light of the same order answers first, the render runs beside the session, and its
    timer (``poll``) takes it in and relights (the listeners)."""
    import importlib
    import time

    render = importlib.import_module(MODULE + ".operators.data.world_render")
    lighting = _lighting()
    world = sky_world(scene, elevation=30.0)
    first = lighting.scene_light(scene, 4, wait=False)  # no light before it: waited for
    monkeypatch.setattr(lighting, "WAIT_FOR_RENDERS", False)  # as in a UI session
    called = []
    monkeypatch.setattr(render, "listeners", [lambda: called.append(True)])
    world.node_tree.nodes["Sky Texture"].sun_elevation = math.radians(43.0)  # a sky no test rendered
    answer = lighting.scene_light(scene, 4, wait=False)
    assert "is rendering anew" in answer.path and np.array_equal(answer.unturned, first.unturned)
    assert render._running and bpy.app.timers.is_registered(render.poll)
    deadline = time.monotonic() + 120.0
    while render.poll() is not None and time.monotonic() < deadline:
        time.sleep(0.1)
    assert called and not render._running
    done = lighting.scene_light(scene, 4, wait=False)
    sun = max(done.lights, key=lambda x: x.share)
    assert abs(math.degrees(math.asin(sun.direction[2])) - 43.0) < 1.0 and "rendering anew" not in done.path
    bpy.app.timers.unregister(render.poll)


def test_a_world_only_the_camera_sees_is_said_plainly(scene):
    """Light Path > Is Camera Ray picks forest.exr for the camera and nothing for every
    other ray: the render is black, and the light says why."""
    world = scenes.world_with_hdri(scene, "forest")
    tree = world.node_tree
    mix = tree.nodes.new("ShaderNodeMixShader")
    path = tree.nodes.new("ShaderNodeLightPath")
    tree.links.new(path.outputs["Is Camera Ray"], mix.inputs["Fac"])
    tree.links.new(tree.nodes["Background"].outputs[0], mix.inputs[2])  # factor 1: the camera's
    tree.links.new(mix.outputs[0], tree.nodes["World Output"].inputs["Surface"])
    scene.prt.light_source = "WORLD"
    light = _lighting().scene_light(scene, 3)
    assert light.path.endswith("; it gives the rays that light the scene no light (only the camera sees it, "
                               "through its Light Path node), so only lamps light them"), light.path
    assert not np.any(light.unturned)

