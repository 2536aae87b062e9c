"""Albedo from textures, against Cycles' own DIFFUSE COLOR bake of the same material at
the vertices: an image texture (read by PRT Bake, averaged around each vertex) and a
procedural one (evaluated by Cycles' bake)."""


import bpy
import numpy as np
import pytest

import scenes


def _grid(size=24):
    bpy.ops.mesh.primitive_grid_add(x_subdivisions=size, y_subdivisions=size, size=2.0)
    obj = bpy.context.active_object
    obj.rotation_euler = (0.4, 0.0, 0.3)  # not facing +Z: the bake sees it lit from the side too
    return obj


def _textured(obj, build, shader="ShaderNodeBsdfDiffuse"):
    """A material whose Diffuse BSDF's Color (or Principled BSDF's Base Color) ``build(tree)``
    feeds (it returns the output socket). Diffuse by default: Cycles' diffuse colour pass
    is then the colour itself, where a Principled BSDF's is its base colour less the
    light its specular layer takes (about 4 %, which the bake weighs too)."""
    mat = bpy.data.materials.new("Textured")
    scenes._use_nodes(mat)
    tree = mat.node_tree
    if shader == "ShaderNodeBsdfDiffuse":
        tree.nodes.remove(tree.nodes["Principled BSDF"])
        bsdf = tree.nodes.new(shader)
        tree.links.new(bsdf.outputs[0], tree.nodes["Material Output"].inputs["Surface"])
        tree.links.new(build(tree), bsdf.inputs["Color"])
    else:
        tree.links.new(build(tree), tree.nodes["Principled BSDF"].inputs["Base Color"])
    obj.data.materials.append(mat)
    return mat


def _image_node(image, mapping_scale=None):
    def build(tree):
        tex = tree.nodes.new("ShaderNodeTexImage")
        tex.image = image
        if mapping_scale is not None:
            mapping = tree.nodes.new("ShaderNodeMapping")
            mapping.inputs["Scale"].default_value = mapping_scale
            coords = tree.nodes.new("ShaderNodeTexCoord")
            tree.links.new(coords.outputs["UV"], mapping.inputs["Vector"])
            tree.links.new(mapping.outputs["Vector"], tex.inputs["Vector"])
        return tex.outputs["Color"]
    return build


def _baked_albedo(obj):
    scenes.select_only(obj)
    assert bpy.ops.prt.bake(order=2, effects="UNSHADOWED") == {"FINISHED"}
    out = np.empty(len(obj.data.vertices) * 3, dtype=np.float32)
    obj.data.attributes["_prt_albedo"].data.foreach_get("vector", out)
    return out.reshape(-1, 3).astype(np.float64)


def _cycles_colour(scene, obj):
    return scenes.cycles_diffuse_bake(scene, obj, samples=16, passes=("COLOR",))


def _within(ours, cycles, median=0.02):
    err = np.abs(ours - cycles).mean(axis=1) / cycles.mean()
    assert float(np.median(err)) <= median, float(np.median(err))
    return err


@pytest.mark.parametrize("float_buffer, colorspace", [(False, "sRGB"), (True, "Linear Rec.709"),
                                                      (False, "Non-Color")])
def test_image_texture_albedo_is_cycles_colour(scene, float_buffer, colorspace):
    scenes.uniform_world(scene)
    obj = _grid()
    _textured(obj, _image_node(scenes.image("Smooth", 128, 128, scenes.smooth_rgb(), float_buffer, colorspace)))
    ours = _baked_albedo(obj)
    _within(ours, _cycles_colour(scene, obj))
    assert obj.data.prt.channels == 3


def test_an_image_on_a_principled_bsdf_is_cycles_colour_less_its_specular_layer(scene):
    """The Base Color's texture weighed by the specular layer: as close to Cycles as the
    Diffuse BSDF's (unweighed, the bake would be 4 % brighter everywhere)."""
    scenes.uniform_world(scene)
    obj = _grid()
    image = scenes.image("Smooth", 128, 128, scenes.smooth_rgb())
    _textured(obj, _image_node(image), shader="ShaderNodeBsdfPrincipled")
    ours, cycles = _baked_albedo(obj), _cycles_colour(scene, obj)
    _within(ours, cycles)
    assert abs(ours.mean() / cycles.mean() - 1.0) < 0.01  # unweighed: 1.039


def test_image_through_a_mapping_node(scene):
    scenes.uniform_world(scene)
    obj = _grid()
    _textured(obj, _image_node(scenes.image("Smooth", 128, 128, scenes.smooth_rgb()), mapping_scale=(2.0, 0.5, 1.0)))
    _within(_baked_albedo(obj), _cycles_colour(scene, obj))


def test_a_fine_checker_is_averaged_around_each_vertex_not_sampled(scene):
    """Checks much smaller than the vertex spacing: each vertex's albedo is the checker's
    mean around it (near 0.5), where Cycles' point sample finds 0.1 or 0.9."""
    scenes.uniform_world(scene)
    obj = _grid(size=8)
    j, i = np.meshgrid(np.arange(256), np.arange(256))
    checker = np.where(((i // 4) + (j // 4)) % 2 == 0, 0.9, 0.1)[:, :, None] * np.ones(3)
    _textured(obj, _image_node(scenes.image("Checker", 256, 256, checker, True, "Linear Rec.709")))
    ours = _baked_albedo(obj)
    assert np.abs(ours - 0.5).max() < 0.08, ours[:, 0]
    assert obj.data.prt.channels == 1  # grey albedo stays one channel


def test_procedural_albedo_comes_from_cycles(scene):
    scenes.uniform_world(scene)
    obj = _grid()

    def noise(tree):
        node = tree.nodes.new("ShaderNodeTexNoise")
        node.inputs["Scale"].default_value = 1.5
        return node.outputs["Color"]
    _textured(obj, noise)
    ours = _baked_albedo(obj)
    _within(ours, _cycles_colour(scene, obj), median=0.01)
    assert ours.std() > 0.02  # the noise is there, not a grey guess


def test_cycles_albedo_puts_every_setting_back(scene):
    scenes.uniform_world(scene)
    scene.render.engine = "BLENDER_EEVEE_NEXT" if "BLENDER_EEVEE_NEXT" in {
        e.identifier for e in bpy.types.RenderSettings.bl_rna.properties["engine"].enum_items} else "BLENDER_EEVEE"
    engine = scene.render.engine
    obj = _grid(size=4)

    def wave(tree):
        return tree.nodes.new("ShaderNodeTexWave").outputs["Color"]
    _textured(obj, wave)
    other = _grid(size=2)
    scenes.select_only(obj, other)
    bpy.context.view_layer.objects.active = other
    names_before = sorted(o.name for o in bpy.data.objects)
    assert bpy.ops.prt.bake(order=2, effects="UNSHADOWED") == {"FINISHED"}
    assert scene.render.engine == engine
    assert sorted(o.name for o in bpy.data.objects) == names_before  # the temporary copy is gone
    assert {o.name for o in bpy.context.selected_objects} == {obj.name, other.name}
    assert bpy.context.view_layer.objects.active == other


def test_a_missing_image_bakes_grey_and_says_so(scene, capfd):
    scenes.uniform_world(scene)
    obj = _grid(size=4)
    image = bpy.data.images.new("Missing", 4, 4)
    image.source = "FILE"
    image.filepath = "/nonexistent/albedo.png"
    _textured(obj, _image_node(image))
    ours = _baked_albedo(obj)
    np.testing.assert_allclose(ours, 0.8, atol=1e-6)
    assert "has no pixels" in capfd.readouterr().out


def test_a_packed_image_is_read(scene, tmp_path):
    scenes.uniform_world(scene)
    obj = _grid()
    image = scenes.image("Packed", 128, 128, scenes.smooth_rgb())
    path = tmp_path / "packed.png"
    image.filepath_raw = str(path)
    image.file_format = "PNG"
    image.save()
    image.pack()
    path.unlink()  # only the packed copy is left
    _textured(obj, _image_node(image))
    _within(_baked_albedo(obj), _cycles_colour(scene, obj), median=0.03)


def test_bounces_carry_a_textured_floors_colour(scene):
    """A red-textured floor under a white box: with a bounce the box's underside turns
    red (colour bleeding), without one it stays grey."""
    scenes.uniform_world(scene)
    bpy.ops.mesh.primitive_grid_add(x_subdivisions=24, y_subdivisions=24, size=6.0)
    floor = bpy.context.active_object
    red = np.zeros((64, 64, 3))
    red[:, :, 0] = 0.9
    red[:, :, 1:] = 0.1
    _textured(floor, _image_node(scenes.image("Red", 64, 64, red, True, "Linear Rec.709")))
    bpy.ops.mesh.primitive_cube_add(size=1.0, location=(0.0, 0.0, 0.8))
    box = bpy.context.active_object
    scenes.white_diffuse(box, (0.8, 0.8, 0.8))
    scenes.select_only(floor, box)
    assert bpy.ops.prt.bake(order=3, effects="INTERREFLECTED", rays=256, bounces=1) == {"FINISHED"}
    assert box.data.prt.channels == 3
    # The flat box's light is per face corner: its bottom face's corners.
    under = np.array([f.normal.z < -0.5 for f in box.data.polygons])[scenes.corner_faces(box.data)]
    rgb = scenes.colors(box.data)[under]
    assert (rgb[:, 0] > 1.3 * rgb[:, 2]).all(), rgb
