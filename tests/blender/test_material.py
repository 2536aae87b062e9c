"""bpy.ops.prt.material: the baked light in renders (Eevee and Cycles, headless), and the
user's own materials put back exactly."""

import math

import bpy
import numpy as np
import pytest

import scenes

ENGINES = ["CYCLES", "BLENDER_EEVEE_NEXT" if "BLENDER_EEVEE_NEXT" in {
    e.identifier for e in bpy.types.RenderSettings.bl_rna.properties["engine"].enum_items} else "BLENDER_EEVEE"]


def _front_camera(scene, distance=4.0):
    cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    scene.collection.objects.link(cam)
    cam.location = (0.0, -distance, 0.0)
    cam.rotation_euler = (math.radians(90.0), 0.0, 0.0)
    cam.data.type = "ORTHO"
    cam.data.ortho_scale = 2.4
    scene.camera = cam


def _render(scene, engine, path):
    """The linear RGB (H, W, 3) a render of the scene gives, through Standard (no view
    transform curve) and no film look: what the shader emits."""
    scene.render.engine = engine
    scene.render.resolution_x = scene.render.resolution_y = 48
    scene.render.resolution_percentage = 100
    scene.render.film_transparent = True
    scene.view_settings.view_transform = "Standard"
    scene.view_settings.look = "None"
    scene.view_settings.exposure = 0.0
    scene.view_settings.gamma = 1.0
    if engine == "CYCLES":
        scene.cycles.samples = 8
        scene.cycles.use_denoising = False
        scene.cycles.device = "CPU"
    else:
        scene.eevee.taa_render_samples = 4
    scene.render.image_settings.file_format = "OPEN_EXR"
    scene.render.filepath = str(path)
    bpy.ops.render.render(write_still=True)
    image = bpy.data.images.load(str(path))
    width, height = image.size
    pix = np.empty(width * height * 4, np.float32)
    image.pixels.foreach_get(pix)
    bpy.data.images.remove(image)
    return pix.reshape(height, width, 4)


def _plane_facing_camera():
    bpy.ops.mesh.primitive_plane_add(size=2.0, rotation=(math.radians(90.0), 0.0, 0.0))
    return bpy.context.active_object


def _two_tone_texture():
    image = bpy.data.images.new("Two tone", 64, 64, float_buffer=True)
    rgba = np.ones((64, 64, 4), np.float32)
    rgba[:, :32, :3] = (0.9, 0.2, 0.1)  # left half (u < 0.5)
    rgba[:, 32:, :3] = (0.1, 0.3, 0.8)
    image.pixels.foreach_set(rgba.ravel())
    return image


def _textured_material(obj, image):
    mat = bpy.data.materials.new("Own")
    scenes._use_nodes(mat)
    tex = mat.node_tree.nodes.new("ShaderNodeTexImage")
    tex.image = image
    tex.interpolation = "Closest"
    mat.node_tree.links.new(tex.outputs["Color"], mat.node_tree.nodes["Principled BSDF"].inputs["Base Color"])
    obj.data.materials.append(mat)
    return mat


@pytest.mark.parametrize("engine", ENGINES)
def test_radiance_renders_as_the_baked_colours(scene, tmp_path, engine):
    """A plane under a uniform World of 0.5, albedo 0.6: its PRT colours are 0.3 (the
    furnace); Eevee and Cycles render the PRT material at that value."""
    scenes.uniform_world(scene, strength=0.5)
    plane = _plane_facing_camera()
    scenes.white_diffuse(plane, (0.6, 0.6, 0.6))
    _front_camera(scene)
    assert bpy.ops.prt.bake(order=2, effects="UNSHADOWED") == {"FINISHED"}
    np.testing.assert_allclose(scenes.colors(plane.data), 0.3, rtol=1e-5)
    scenes.select_only(plane)
    assert bpy.ops.prt.material() == {"FINISHED"}
    pix = _render(scene, engine, tmp_path / f"{engine}.exr")
    inside = pix[12:36, 12:36]
    np.testing.assert_allclose(inside[:, :, :3], 0.3, atol=0.01)
    assert inside[:, :, 3].min() > 0.99


@pytest.mark.parametrize("engine", ENGINES)
def test_light_renders_as_the_light_times_the_texture(scene, tmp_path, engine):
    """LIGHT colours (1 under a uniform World of 1) times the material's own texture and
    the share of it its specular layer leaves diffuse: each half of the plane renders in
    its texture colour so weighed, the radiance the bake computed."""
    scenes.uniform_world(scene, strength=1.0)
    plane = _plane_facing_camera()
    _textured_material(plane, _two_tone_texture())
    _front_camera(scene)
    scene.prt.color_output = "LIGHT"
    assert bpy.ops.prt.bake(order=2, effects="UNSHADOWED") == {"FINISHED"}
    np.testing.assert_allclose(scenes.colors(plane.data), 1.0, rtol=1e-4)
    scenes.select_only(plane)
    assert bpy.ops.prt.material() == {"FINISHED"}
    pix = _render(scene, engine, tmp_path / f"{engine}.exr")
    left, right = pix[16:32, 6:18, :3].reshape(-1, 3), pix[16:32, 30:42, :3].reshape(-1, 3)
    weight = 0.770 / 0.8  # what the Principled BSDF's specular layer leaves diffuse (Cycles: 0.8 -> 0.770)
    np.testing.assert_allclose(np.median(left, axis=0), np.multiply((0.9, 0.2, 0.1), weight), atol=0.02)
    np.testing.assert_allclose(np.median(right, axis=0), np.multiply((0.1, 0.3, 0.8), weight), atol=0.02)


def test_the_toggle_puts_the_users_materials_back_exactly(scene):
    scenes.uniform_world(scene)
    plane = _plane_facing_camera()
    own = _textured_material(plane, _two_tone_texture())
    bpy.ops.mesh.primitive_cube_add(location=(3.0, 0.0, 0.0))
    bare = bpy.context.active_object  # no material at all
    scenes.select_only(plane, bare)
    assert bpy.ops.prt.bake(order=2, effects="UNSHADOWED") == {"FINISHED"}
    materials_before = sorted(m.name for m in bpy.data.materials)
    assert bpy.ops.prt.material() == {"FINISHED"}
    assert plane.material_slots[0].material.name.startswith("PRT ") and plane.material_slots[0].link == "OBJECT"
    assert plane.data.materials[0] == own  # the mesh keeps its own material
    assert len(bare.material_slots) == 1 and bare.material_slots[0].material.name.startswith("PRT ")
    assert bpy.ops.prt.material() == {"FINISHED"}  # again: back
    assert plane.material_slots[0].material == own and plane.material_slots[0].link == "DATA"
    assert len(bare.material_slots) == 0 and len(bare.data.materials) == 0
    assert sorted(m.name for m in bpy.data.materials) == materials_before  # the PRT materials are gone
    assert "prt_materials" not in plane.keys()


def test_the_toggle_survives_a_saved_file(scene, tmp_path):
    scenes.uniform_world(scene)
    plane = _plane_facing_camera()
    own = _textured_material(plane, _two_tone_texture())
    scenes.select_only(plane)
    assert bpy.ops.prt.bake(order=2, effects="UNSHADOWED") == {"FINISHED"}
    assert bpy.ops.prt.material() == {"FINISHED"}
    names = plane.name, own.name
    path = tmp_path / "material.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    bpy.ops.wm.open_mainfile(filepath=str(path))
    plane = bpy.data.objects[names[0]]
    scenes.select_only(plane)
    assert bpy.ops.prt.material() == {"FINISHED"}
    assert plane.material_slots[0].material.name == names[1] and plane.material_slots[0].link == "DATA"


@pytest.mark.parametrize("procedural", [False, True])
def test_a_bake_while_the_prt_material_shows_takes_the_albedo_of_the_users(scene, procedural):
    """The slots hold PRT emission materials; the albedo still comes from the own ones
    (an image texture read directly, a procedural one through Cycles' bake)."""
    scenes.uniform_world(scene)
    bpy.ops.mesh.primitive_grid_add(x_subdivisions=15, y_subdivisions=15, size=2.0)
    plane = bpy.context.active_object
    own = _textured_material(plane, _two_tone_texture())
    if procedural:
        tree = own.node_tree
        checker = tree.nodes.new("ShaderNodeTexChecker")
        tree.links.new(checker.outputs["Color"], tree.nodes["Principled BSDF"].inputs["Base Color"])
    scenes.select_only(plane)
    assert bpy.ops.prt.bake(order=2, effects="UNSHADOWED") == {"FINISHED"}
    albedo = _albedo(plane)
    assert albedo.std(axis=0).max() > 0.05, "the test needs an albedo that is not one colour"
    assert bpy.ops.prt.material() == {"FINISHED"}
    assert bpy.ops.prt.bake(order=2, effects="UNSHADOWED") == {"FINISHED"}
    np.testing.assert_allclose(_albedo(plane), albedo, atol=0.01 if procedural else 1e-6)
    assert plane.material_slots[0].material.name.startswith("PRT ")  # the bake left the render set-up alone


def _albedo(obj):
    out = np.empty(len(obj.data.vertices) * 3, np.float32)
    obj.data.attributes["_prt_albedo"].data.foreach_get("vector", out)
    return out.reshape(-1, 3)
