"""The ray-traced bake through the operator: AUTO's choices, groups, occluders, albedo,
the bake record, progress, and bad geometry."""

import os
import subprocess
import sys

import bpy
import numpy as np
import pytest

import scenes
from installed import ROOT


def _bake(**kwargs):
    assert bpy.ops.prt.bake(**kwargs) == {"FINISHED"}


def test_auto_on_a_convex_mesh_shoots_no_rays(scene):
    scenes.uniform_world(scene)
    obj = scenes.smooth_sphere(segments=24, rings=12)
    _bake(order=3)
    rec = obj.data.prt
    assert rec.effects == "cosine only" and "convex" in rec.reason and rec.rays == 0
    assert "no rays" in rec.summary


def test_auto_on_suzanne_shadows_and_bounces_with_reasons(scene):
    scenes.uniform_world(scene)
    obj = scenes.suzanne(levels=1, albedo=0.8)
    _bake(order=3, rays=128, bounces=3)
    rec = obj.data.prt
    assert rec.effects.startswith("shadows + ") and rec.bounces >= 1 and rec.rays == 128
    assert "grey albedo, 1 channel" in rec.reason and rec.channels == 1
    assert f"{len(obj.data.vertices):,} vertices x 128 rays" in rec.summary


def test_auto_dark_albedo_gets_no_bounces(scene):
    scenes.uniform_world(scene)
    obj = scenes.suzanne(levels=1, albedo=0.002)
    _bake(order=3, rays=64, bounces=4)
    rec = obj.data.prt
    assert rec.bounces == 0 and rec.effects == "shadows" and "bounces cannot matter" in rec.reason


def test_coloured_albedo_bakes_three_channels(scene):
    scenes.uniform_world(scene)
    obj = scenes.suzanne(levels=1)
    scenes.white_diffuse(obj, (0.9, 0.5, 0.2))
    _bake(order=3, rays=64, bounces=2, effects="INTERREFLECTED")
    rec = obj.data.prt
    assert rec.channels == 3 and "3 channels" in rec.reason
    assert obj.data.attributes["_prt_000"].data_type == "FLOAT_VECTOR"
    rgb = scenes.colors(obj.data)
    assert np.all(rgb[:, 0] > rgb[:, 1]) and np.all(rgb[:, 1] > rgb[:, 2])
    assert np.all(rgb <= np.array([0.9, 0.5, 0.2]) + 1e-4)  # furnace bound: albedo under a sky of 1


def test_colour_attribute_feeding_base_color_is_the_albedo(scene):
    scenes.uniform_world(scene)
    obj = scenes.smooth_sphere(segments=16, rings=8, albedo=None)
    mesh = obj.data
    paint = mesh.color_attributes.new("Paint", "FLOAT_COLOR", "POINT")
    values = np.tile([0.25, 0.5, 0.75, 1.0], (len(mesh.vertices), 1)).astype(np.float32)
    paint.data.foreach_set("color", values.ravel())
    mat = bpy.data.materials.new("Painted")
    scenes._use_nodes(mat)
    node = mat.node_tree.nodes.new("ShaderNodeVertexColor")
    node.layer_name = "Paint"
    mat.node_tree.links.new(node.outputs["Color"], mat.node_tree.nodes["Principled BSDF"].inputs["Base Color"])
    mesh.materials.append(mat)
    _bake(order=2)
    # Under a sky of 1 the colours are the albedo: the paint, less the share the
    # Principled BSDF's specular layer takes (Cycles' diffuse colour of 0.8 is 0.770), and
    # less what each corner's own face hides of the sky (``scenes.lit_share``).
    weight = 0.770 / 0.8
    np.testing.assert_allclose(scenes.colors(mesh), np.array([0.25, 0.5, 0.75]) * weight * scenes.lit_share(mesh),
                               rtol=1e-3)
    assert "Paint" in mesh.color_attributes  # the user's attribute is kept


def test_no_material_bakes_blenders_default_grey(scene):
    scenes.uniform_world(scene)
    obj = scenes.smooth_sphere(segments=16, rings=8, albedo=None)
    _bake(order=2)
    np.testing.assert_allclose(scenes.colors(obj.data), 0.8 * scenes.lit_share(obj.data), rtol=1e-5)


def test_selected_meshes_shadow_each_other(scene):
    """Two spheres side by side: baked together, each darkens where the other blocks
    its sky; baked alone, a sphere is convex and unshadowed."""
    scenes.uniform_world(scene)
    a = scenes.smooth_sphere(segments=24, rings=12)
    b = scenes.smooth_sphere(segments=24, rings=12, location=(2.2, 0.0, 0.0))
    scenes.select_only(a, b)
    _bake(order=3, rays=128, bounces=0)
    facing = np.array([v.co.x for v in a.data.vertices]) > 0.9  # the side facing b
    assert scenes.colors(a.data)[facing].mean() < 0.9
    assert "group of 2" in a.data.prt.summary


def test_scene_occluders_cast_shadows_but_are_not_baked(scene):
    scenes.uniform_world(scene)
    obj = scenes.smooth_sphere(segments=24, rings=12)
    bpy.ops.mesh.primitive_plane_add(size=10.0, location=(0.0, 0.0, 1.5))
    roof = bpy.context.active_object
    scenes.select_only(obj)
    _bake(order=3, rays=128, bounces=0)
    open_sky = scenes.colors(obj.data).mean()
    _bake(order=3, rays=128, bounces=0, use_scene_occluders=True)
    assert scenes.colors(obj.data).mean() < open_sky - 0.1
    assert not roof.data.prt.is_baked


def test_background_bake_prints_progress(tmp_path):
    script = tmp_path / "bake.py"
    script.write_text(
        "import sys\n"
        "import bpy, demo\n"
        "bpy.ops.wm.read_factory_settings(use_empty=True)\n"
        "demo.ensure_addon()\n"
        "bpy.ops.mesh.primitive_monkey_add()\n"
        "obj = bpy.context.active_object\n"
        "mod = obj.modifiers.new('s', 'SUBSURF'); mod.levels = 3\n"
        "bpy.ops.object.modifier_apply(modifier='s')\n"
        "bpy.context.scene.world = bpy.data.worlds.new('W')\n"
        "print(bpy.ops.prt.bake(order=4, rays=1024, bounces=1, effects='INTERREFLECTED'), flush=True)\n"
        # bpy 4.2 and 4.5 as modules crash or hang at exit once a property update callback
        # exists (a Blender bug, not in 5.0 or the Blender binary): leave as the docs advise.
        "import os\n"
        "if bpy.app.version < (5, 0, 0) and not bpy.app.binary_path:\n"
        "    sys.stdout.flush(); os._exit(0)\n"
    )
    env = dict(os.environ, PYTHONPATH=str(ROOT / "tests" / "scripts"))  # demo.py: this checkout's add-on
    run = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=600, env=env)
    assert run.returncode == 0, run.stderr[-2000:]
    progress = [line for line in run.stdout.splitlines() if line.startswith("PRT bake: ")]
    assert progress and "rays at" in progress[0] and "FINISHED" in run.stdout


# ------------------------------------------------------------------ bad geometry

def _mesh_object(name, vertices, faces):
    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata(vertices, [], faces)
    obj = bpy.data.objects.new(name, mesh)
    bpy.context.scene.collection.objects.link(obj)
    scenes.select_only(obj)
    return obj


def test_zero_area_faces_and_loose_vertices_give_finite_colours(scene):
    scenes.uniform_world(scene)
    verts = [(0, 0, 0), (1, 0, 0), (0, 1, 0), (0.5, 0.5, 0), (2, 2, 2), (1, 1, 0)]
    obj = _mesh_object("Degenerate", verts, [(0, 1, 2), (1, 5, 2), (0, 1, 3)])
    obj.data.vertices[3].co = (0.5, 0.0, 0.0)  # face (0, 1, 3) now has zero area
    _bake(order=3, rays=64, effects="SHADOWED")
    assert np.all(np.isfinite(scenes.colors(obj.data)))


def test_nan_coordinates_are_left_black_and_the_rest_bakes(scene):
    scenes.uniform_world(scene)
    obj = scenes.suzanne(levels=0)
    obj.data.vertices[0].co = (float("nan"), 0.0, 0.0)
    _bake(order=3, rays=64, effects="SHADOWED")
    rgb = scenes.colors(obj.data)
    assert np.all(np.isfinite(rgb)) and np.all(rgb[0] == 0.0) and rgb[1:].mean() > 0.1


def test_refused_bake_leaves_the_mesh_untouched(scene):
    scenes.uniform_world(scene)
    obj = scenes.suzanne(levels=0)
    _bake(order=3, rays=32, effects="SHADOWED")
    before = scenes.attribute_snapshot(obj.data)
    with pytest.raises(RuntimeError, match="GiB"):
        bpy.ops.prt.bake(order=30, rays=32, memory_gib=0.001)
    assert scenes.attribute_snapshot(obj.data) == before


def test_linked_library_mesh_is_skipped_and_named(scene, tmp_path):
    scenes.uniform_world(scene)
    lib_obj = scenes.smooth_sphere(segments=8, rings=4)
    lib_obj.name = "Library Ball"
    path = str(tmp_path / "lib.blend")
    bpy.data.libraries.write(path, {lib_obj.data})
    bpy.data.objects.remove(lib_obj)
    with bpy.data.libraries.load(path, link=True) as (src, dst):
        dst.meshes = list(src.meshes)
    linked = bpy.data.objects.new("Linked", dst.meshes[0])
    scene.collection.objects.link(linked)
    local = scenes.smooth_sphere(segments=8, rings=4, location=(3, 0, 0))
    scenes.select_only(linked, local)
    _bake(order=2, effects="UNSHADOWED")
    assert local.data.prt.is_baked and not linked.data.prt.is_baked
    scenes.select_only(linked)
    with pytest.raises(RuntimeError, match="linked from a library"):
        bpy.ops.prt.bake(order=2)
