"""A rendered World's turns (issue 32): the sky's sun rotation and a Mapping rotation in a
World Cycles renders relight as a turn, by an SH rotation of the part at rest, with no
new render; where one branch of a Mix Shader turns and the other does not, each keeps
its own projection. Checked against a fresh render of the World as it stands (the
whole World, one part), not against the turn's own output. Also: the sun taken out at
the size the sky gives it, an OSL Script node where Cycles' OSL is off said plainly,
and a rendered World's backdrop in the glTF export (the camera's branch)."""

import importlib
import math
import sys

import bpy
import numpy as np
import pytest
from test_any_world import light_path_world, sky_world

import scenes
from installed import MODULE

ORDER = 6


def _module(name):
    return importlib.import_module(f"{MODULE}.operators.data.{name}")


def _plain(scene):
    scene.prt.light_extraction, scene.prt.window = "NONE", "NONE"


def _off_by(ours, fresh) -> float:
    return float(np.abs(ours - fresh).max() / np.abs(fresh[0]).max())


def _whole(scene, monkeypatch, order=ORDER):
    """The scene's light from a fresh render of the whole World as it stands (one part,
    no turn), through the same projection and extraction."""
    parts = _module("world_parts")
    with monkeypatch.context() as patch:
        patch.setattr(parts, "split", lambda world, output, *rest: parts.whole(output.name))
        return _lighting().scene_light(scene, order)


def test_the_skys_sun_rotation_turns_with_no_render(scene, monkeypatch):
    """Sky Texture alone: rendered once at rest; its sun turned from 0.7 to 2.3 radians
    relights with no render. Against a fresh render of the sky at 2.3: the light
    without the sun within 1 % of the constant term, the sun's irradiance within 2 %
    and its direction within a pixel (0.7 degrees)."""
    world = sky_world(scene, elevation=30.0, rotation=0.7)
    scene.prt.window = "NONE"
    lighting = _lighting()
    first = lighting.scene_light(scene, ORDER)
    assert "rendered at rest and turned as the World shows it (Sky Texture 'Sky Texture' sun rotation)" in first.path
    world.node_tree.nodes["Sky Texture"].sun_rotation = 2.3
    fresh = _whole(scene, monkeypatch)
    monkeypatch.setattr(_module("world_render"), "_Job", _refuse)
    turned = lighting.scene_light(scene, ORDER)
    error = _off_by(turned.coefficients, fresh.coefficients)
    sun, fresh_sun = (max(light.lights, key=lambda x: x.share) for light in (turned, fresh))
    off = math.degrees(math.acos(min(1.0, float(np.dot(sun.direction, fresh_sun.direction)))))
    power = float(np.abs(sun.irradiance / fresh_sun.irradiance - 1.0).max())
    print(f"\nthe turned sky against a fresh render: {error:.3%} of the constant term; the sun {off:.2f} degrees "
          f"off, its irradiance {power:.2%}")
    assert error < 0.01 and off < 0.71 and power < 0.02
    assert _off_by(first.coefficients, fresh.coefficients) > 0.05  # the turn is no small change


def mixed_world(scene, turn=0.4, reroute=False):
    """forest.exr through a Mapping (turned ``turn`` about Z) mixed 0.4 into a
    blue-to-white gradient up the sky that reads Texture Coordinate itself: one branch
    turns, one does not (``reroute``: the turning branch reaches the mix through a
    Reroute node)."""
    world = scenes.world_with_hdri(scene, "forest", rotation=(0.0, 0.0, turn))
    tree = world.node_tree
    forest = tree.nodes["Background"]
    coordinates = tree.nodes.new("ShaderNodeTexCoord")
    gradient = tree.nodes.new("ShaderNodeTexGradient")
    gradient.gradient_type = "SPHERICAL"
    ramp = tree.nodes.new("ShaderNodeValToRGB")
    ramp.color_ramp.elements[0].color = (0.1, 0.2, 0.6, 1.0)
    sky = tree.nodes.new("ShaderNodeBackground")
    sky.name = "Gradient"
    mix = tree.nodes.new("ShaderNodeMixShader")
    mix.inputs["Fac"].default_value = 0.4
    tree.links.new(coordinates.outputs["Generated"], gradient.inputs["Vector"])
    tree.links.new(gradient.outputs["Fac"], ramp.inputs["Fac"])
    tree.links.new(ramp.outputs["Color"], sky.inputs["Color"])
    tree.links.new(sky.outputs[0], mix.inputs[1])
    if reroute:
        via = tree.nodes.new("NodeReroute")
        tree.links.new(forest.outputs[0], via.inputs[0])
        tree.links.new(via.outputs[0], mix.inputs[2])
    else:
        tree.links.new(forest.outputs[0], mix.inputs[2])
    tree.links.new(mix.outputs[0], tree.nodes["World Output"].inputs["Surface"])
    scene.prt.light_source = "WORLD"
    return world


@pytest.mark.parametrize("reroute", [False, True])
def test_one_branch_of_a_mix_turns_alone(scene, monkeypatch, reroute):
    """The Mapping's branch turns from 0.4 to 1.9 radians with no render; the gradient
    branch keeps its own projection; together they equal a fresh render of the whole
    World within 0.5 % of the constant term (a Reroute before the mix too: the part
    that does not turn cuts the branch at the mix's socket, not a link's ends)."""
    world = mixed_world(scene, turn=0.4, reroute=reroute)
    _plain(scene)
    lighting = _lighting()
    first = lighting.scene_light(scene, ORDER)
    assert "in 2 parts, rendered at rest and turned as the World shows it (Mapping 'Mapping' rotation)" in first.path
    world.node_tree.nodes["Mapping"].inputs["Rotation"].default_value = (0.0, 0.0, 1.9)
    fresh = _whole(scene, monkeypatch).coefficients
    monkeypatch.setattr(_module("world_render"), "_Job", _refuse)
    turned = lighting.scene_light(scene, ORDER)
    error = _off_by(turned.coefficients, fresh)
    print(f"\nthe mix, one branch turned, off a fresh render by {error:.3%} of the constant term")
    assert error < 0.005
    assert _off_by(first.coefficients, fresh) > 0.02


def test_a_change_of_anything_else_renders_again(scene, monkeypatch):
    """The gradient's colour is no turn: it renders again (and the parts' projections
    with it)."""
    world = mixed_world(scene)
    _plain(scene)
    lighting = _lighting()
    first = lighting.scene_light(scene, 3)
    world.node_tree.nodes["Color Ramp"].color_ramp.elements[0].color = (0.8, 0.2, 0.1, 1.0)
    again = lighting.scene_light(scene, 3)
    fresh = _whole(scene, monkeypatch, order=3).coefficients
    assert _off_by(again.coefficients, fresh) < 0.005 < _off_by(first.coefficients, fresh)


def _split(world):
    return _lighting().split_world(world)


def test_what_turns_and_what_does_not(scene):
    """The split, read from the nodes alone (no render): two branches turned by one
    Mapping turn together; a Mapping a branch that does not turn also reads turns
    nothing; a leaf reached twice is one part, its weights summed; a World with a
    Volume renders whole."""
    world = mixed_world(scene)
    tree = world.node_tree
    assert [(p.leaf, p.weight, p.rests) for p in _split(world).parts] == [
        (("Background", "Background"), pytest.approx(0.4), (("Mapping", "ROTATION"),)), (None, 1.0, ())]
    gradient, mapping = tree.nodes["Gradient Texture"], tree.nodes["Mapping"]
    tree.links.new(mapping.outputs["Vector"], gradient.inputs["Vector"])  # the gradient turns with it
    turned = (("Mapping", "ROTATION"),)
    assert [(p.leaf, p.rests) for p in _split(world).parts] == [(("Gradient", "Background"), turned),
                                                                (("Background", "Background"), turned)]
    both = tree.nodes.new("ShaderNodeVectorMath")  # ... and reads the direction unturned too: it does not turn
    tree.links.new(mapping.outputs["Vector"], both.inputs[0])
    tree.links.new(tree.nodes["Texture Coordinate"].outputs["Generated"], both.inputs[1])
    tree.links.new(both.outputs["Vector"], gradient.inputs["Vector"])
    assert [p.leaf for p in _split(world).parts] == [None]
    tree.links.new(tree.nodes["Texture Coordinate"].outputs["Generated"], gradient.inputs["Vector"])
    add = tree.nodes.new("ShaderNodeAddShader")
    for socket in add.inputs[:2]:
        tree.links.new(tree.nodes["Background"].outputs[0], socket)
    tree.links.new(add.outputs[0], tree.nodes["World Output"].inputs["Surface"])
    (part,) = _split(world).parts
    assert part.weight == 2.0 and part.leaf == ("Background", "Background")
    tree.links.new(tree.nodes.new("ShaderNodeVolumeScatter").outputs[0], tree.nodes["World Output"].inputs["Volume"])
    assert [p.leaf for p in _split(world).parts] == [None]


def test_a_world_hidden_from_diffuse_rays_lights_nothing(scene):
    """World > Ray Visibility > Diffuse off: Cycles gives diffuse surfaces none of its
    light, and the light says so (lamps alone light the scene)."""
    world = sky_world(scene)
    world.cycles_visibility.diffuse = False
    light = _lighting().scene_light(scene, 3)
    assert not np.any(light.coefficients) and "is hidden from diffuse rays" in light.path


def test_a_value_nodes_change_renders_again(scene):
    """A Value node keeps its number on its output: the digest reads it."""
    world = mixed_world(scene)
    tree = world.node_tree
    value = tree.nodes.new("ShaderNodeValue")
    tree.links.new(value.outputs[0], tree.nodes["Mix Shader"].inputs["Fac"])
    render = _module("world_render")
    first = render.state_key(world)
    value.outputs[0].default_value = 0.9
    assert render.state_key(world) != first


@pytest.mark.parametrize("size", [0.545, 3.0])
def test_the_sun_is_taken_out_at_the_skys_own_size(scene, size):
    """The sky's sun disc of ``size`` degrees: the light taken out has that angular
    diameter within 15 % (the uniform disc of the same RMS spread; the sky darkens the
    disc's limb, so a little under), not the panorama pixel's 0.7 degrees."""
    world = sky_world(scene, elevation=35.0)
    world.node_tree.nodes["Sky Texture"].sun_size = math.radians(size)
    sun = max(_lighting().scene_light(scene, ORDER).lights, key=lambda x: x.share)
    print(f"\nsun of {size} degrees taken out at {math.degrees(sun.angle):.3f} degrees")
    assert abs(math.degrees(sun.angle) - size) < 0.15 * size


def test_a_script_node_without_osl_is_said_plainly(scene):
    """An OSL Script node feeding the Background where Cycles' OSL is off: the bake
    refuses, says so and where to turn it on, and writes nothing."""
    world = scenes.uniform_world(scene)
    tree = world.node_tree
    script = tree.nodes.new("ShaderNodeScript")
    script.outputs.new("NodeSocketColor", "Col")  # as a compiled script's output (this bpy cannot compile OSL)
    tree.links.new(script.outputs["Col"], tree.nodes["Background"].inputs["Color"])
    scene.prt.light_source = "WORLD"
    scene.cycles.shading_system = False
    obj = scenes.suzanne(levels=0)
    scenes.select_only(obj)
    with pytest.raises(RuntimeError, match="has the OSL Script node 'Script', which Cycles runs only with Open "
                                           "Shading Language on"):
        bpy.ops.prt.bake(order=3, effects="UNSHADOWED")
    assert not [a.name for a in obj.data.attributes if a.name.startswith("prt")]
    assert not obj.data.color_attributes


def test_a_rendered_worlds_backdrop_is_the_cameras_branch(scene, tmp_path, capfd):
    """A Light Path World shows the camera flat white and lights by forest.exr: the
    export's backdrop is the white, rendered (the camera's branch), in world space."""
    from test_gltf_backdrop import _backdrop, _read_hdr, suzanne_exported

    light_path_world(scene)
    scene.prt.light_extraction = "NONE"
    path = tmp_path / "backdrop.glb"
    obj, out = suzanne_exported(path, capfd, order=3)
    assert "as the camera sees it, rendered by Cycles (1024 x 512" in out
    block, data = _backdrop(path, obj.name)
    decoded = _read_hdr(data)
    assert decoded.shape == (512, 1024, 3)
    np.testing.assert_allclose(decoded, 0.8, rtol=1.0 / 128)  # the white Background's default colour, in RGBE
    np.testing.assert_allclose(block["mapping_rotation"], np.eye(3).tolist(), atol=1e-12)


def _lighting():
    return sys.modules[MODULE].operators.data.lighting


def _refuse(*args, **kwargs):
    raise AssertionError("a World render was started for a turn")


@pytest.mark.slow
def test_the_skys_sun_turned_live_against_cycles(scene, monkeypatch):
    """Suzanne over a floor baked under the sky with its sun at rotation 0.7, then the
    sun turned to 2.4 and relit live (the depsgraph handler, no render); against Cycles
    at 1,024 samples with the sun at 2.4: median <= 2 %, p95 <= 8 % (the issue's aims,
    as for a sky baked where it stands)."""
    from test_any_world import _suzanne_over_a_floor

    world = sky_world(scene, elevation=30.0, rotation=0.7)
    obj = _suzanne_over_a_floor(scene)
    scene.cycles.max_bounces = scene.cycles.diffuse_bounces = 1
    scene.cycles.sample_clamp_indirect = 0.0  # as test_any_world's comparisons: the floor's bounce of the sun kept
    assert bpy.ops.prt.bake(order=6, rays=512, bounces=1) == {"FINISHED"}
    before = scenes.colors(obj.data).copy()
    monkeypatch.setattr(_module("world_render"), "_Job", _refuse)
    world.node_tree.nodes["Sky Texture"].sun_rotation = 2.4
    bpy.context.view_layer.update()
    ours = scenes.colors(obj.data)
    assert not np.allclose(before, ours)
    monkeypatch.undo()
    cycles = scenes.cycles_diffuse_bake(scene, obj, samples=1024, passes=("DIRECT", "INDIRECT", "COLOR"))
    err = scenes.relative_error(ours, cycles)
    median, p95 = float(np.median(err)), float(np.percentile(err, 95))
    print(f"\nthe sky's sun turned live: median {median:.2%}, p95 {p95:.2%}")
    assert median <= 0.02 and p95 <= 0.08


def _sky_types():
    return list(bpy.types.ShaderNodeTexSky.bl_rna.properties["sky_type"].enum_items.keys())


@pytest.mark.parametrize("sky_type", _sky_types())
def test_every_sky_type_lights(scene, sky_type):
    """Every Sky Texture type this Blender has lights the scene (Preetham and
    Hosek-Wilkie under Blender 4.5 give the lower half the horizon's light, brighter
    than their zenith: no more is asked than light); the types that place the sun by a
    rotation turn, the others (a sun direction) render again."""
    world = sky_world(scene, elevation=30.0)
    sky = world.node_tree.nodes["Sky Texture"]
    sky.sky_type = sky_type
    light = _lighting().scene_light(scene, 3)
    print(f"\n{sky_type}: {light.path}")
    assert np.all(light.coefficients[0] > 0.0)
    turns = sky_type in ("NISHITA", "SINGLE_SCATTERING", "MULTIPLE_SCATTERING")
    assert ("sun rotation" in light.path) == turns
