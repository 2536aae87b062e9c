"""The World rendered as the diffuse rays see it (``operators/data/world_render.py``, in a
separate Blender): laid out as an Environment Texture's image, so an HDRI World renders
to today's projection of it; a flat World to its colour; a Light Path World to the
branch the diffuse rays take; a Sky Texture's sun disc at the sky's own elevation."""

import importlib
import math
import sys

import numpy as np
import pytest

from prt import envmap

import scenes
from installed import MODULE

WIDTH, SAMPLES = 512, 16


def _render(world, width=WIDTH, samples=SAMPLES, rays="DIFFUSE"):
    module = importlib.import_module(MODULE + ".operators.data.world_render")
    whole = importlib.import_module(MODULE + ".operators.data.world_parts").whole("World Output")
    rendered = module.render(world, width, samples, module.job_spec(whole, rays=rays))
    print(f"\nWorld '{world.name}' rendered at {width} x {width // 2}, {samples} samples, in {rendered.seconds:.2f} s")
    assert rendered.pixels.shape == (1, width // 2, width, 3) and rendered.pixels.dtype == np.float32
    return rendered.pixels[0]


def _background(tree, color, strength=1.0):
    node = tree.nodes.new("ShaderNodeBackground")
    node.inputs["Color"].default_value = (*color, 1.0)
    node.inputs["Strength"].default_value = strength
    return node


def test_an_hdri_world_renders_to_todays_projection(scene):
    """forest.exr turned by a Mapping node: the render's SH (order 6) is the projection
    today's path makes of the image, turned, within 0.3 % of the constant term."""
    scenes.world_with_hdri(scene, "forest", rotation=(0.3, 0.2, 1.0))
    scene.prt.light_source, scene.prt.light_extraction, scene.prt.window = "WORLD", "NONE", "NONE"
    today = sys.modules[MODULE].operators.data.lighting.scene_light(scene, 6).coefficients
    rendered = envmap.project_equirect(_render(scene.world).astype(np.float64), 6)
    error = np.abs(rendered - today).max() / np.abs(today[0]).max()
    print(f"largest coefficient off by {error:.3%} of the constant term")
    assert error < 0.003


def test_a_flat_world_renders_its_colour(scene):
    scenes.uniform_world(scene, color=(0.2, 0.5, 0.9), strength=2.0)
    pixels = _render(scene.world, width=64, samples=1)
    np.testing.assert_allclose(pixels.reshape(-1, 3), np.tile([0.4, 1.0, 1.8], (64 * 32, 1)), rtol=1e-5)


@pytest.mark.parametrize("rays, output, taken", [
    ("DIFFUSE", "Is Camera Ray", 0), ("DIFFUSE", "Is Diffuse Ray", 1), ("DIFFUSE", "Is Glossy Ray", 0),
    ("GLOSSY", "Is Glossy Ray", 1), ("GLOSSY", "Is Diffuse Ray", 0), ("CAMERA", "Is Camera Ray", 1),
    ("CAMERA", "Is Diffuse Ray", 0)])
def test_a_light_path_world_gives_the_branch_its_rays_take(scene, rays, output, taken):
    """Mix Shader by a Light Path output: factor 0 shows the first Background, 1 the
    second; the diffuse rays (the light of the scene), the glossy ones (kept for a later
    glossy capability) and the camera's (the backdrop) each take the branch their value
    picks."""
    world = scenes.uniform_world(scene)
    tree = world.node_tree
    colors = [(0.9, 0.1, 0.1), (0.1, 0.2, 0.8)]
    mix = tree.nodes.new("ShaderNodeMixShader")
    path = tree.nodes.new("ShaderNodeLightPath")
    tree.links.new(path.outputs[output], mix.inputs["Fac"])
    for i, color in enumerate(colors):
        tree.links.new(_background(tree, color).outputs[0], mix.inputs[1 + i])
    tree.links.new(mix.outputs[0], tree.nodes["World Output"].inputs["Surface"])
    pixels = _render(world, width=64, samples=1, rays=rays)
    np.testing.assert_allclose(pixels.reshape(-1, 3), np.tile(colors[taken], (64 * 32, 1)), rtol=1e-5)


def test_a_sky_textures_sun_disc_is_at_its_elevation(scene):
    """A Sky Texture (Blender's default type) with its sun 30 degrees up: the brightest
    pixel is the disc, at 30 degrees within a pixel (0.7 degrees at 512 x 256)."""
    world = scenes.uniform_world(scene)
    sky = world.node_tree.nodes.new("ShaderNodeTexSky")
    sky.sun_disc, sky.sun_elevation = True, math.radians(30.0)
    world.node_tree.links.new(sky.outputs["Color"], world.node_tree.nodes["Background"].inputs["Color"])
    pixels = _render(world)
    row, column = np.unravel_index(np.argmax(pixels.sum(axis=2)), pixels.shape[:2])
    direction = envmap.uv_to_direction((column + 0.5) / WIDTH, (row + 0.5) / (WIDTH // 2))
    elevation = math.degrees(math.asin(float(np.ravel(direction)[2])))
    print(f"{sky.sky_type}: the disc at {elevation:.2f} degrees, {pixels.max():.0f} at its brightest")
    assert abs(elevation - 30.0) < 0.71
    assert pixels.max() > 100.0 * np.median(pixels)


def test_the_users_data_stays_as_it_was(scene):
    """A World's render runs in its own process: the session gains no datablock (no
    Render Result, scene, camera or image), and its World is not changed."""
    import bpy

    world = scenes.uniform_world(scene)
    sky = world.node_tree.nodes.new("ShaderNodeTexSky")
    world.node_tree.links.new(sky.outputs["Color"], world.node_tree.nodes["Background"].inputs["Color"])
    kinds = ("images", "scenes", "cameras", "objects", "worlds", "node_groups", "texts")
    before = {kind: sorted(item.name for item in getattr(bpy.data, kind)) for kind in kinds}
    state = importlib.import_module(MODULE + ".operators.data.world_render").state_key(world)
    _render(world, width=64, samples=1)
    assert {kind: sorted(item.name for item in getattr(bpy.data, kind)) for kind in kinds} == before
    assert "Render Result" not in bpy.data.images
    assert importlib.import_module(MODULE + ".operators.data.world_render").state_key(world) == state
