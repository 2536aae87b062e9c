"""bpy.ops.prt.bake / prt.relight: what they write, the furnace, frames, and bad input."""

import sys
import warnings

import bpy
import numpy as np
import pytest

import scenes
from installed import MODULE


def _transfer(mesh, order):
    out = []
    for j in range(order * order):
        attr = mesh.attributes[f"_prt_{j:03d}"]
        assert attr.data_type == "FLOAT" and attr.domain == "POINT"
        buf = np.empty(len(mesh.vertices), dtype=np.float32)
        attr.data.foreach_get("value", buf)
        out.append(buf)
    return np.stack(out, axis=1)


def test_bake_writes_transfer_colors_and_record(scene):
    scenes.uniform_world(scene)
    bpy.ops.mesh.primitive_monkey_add()
    obj = bpy.context.active_object
    obj.data.shade_smooth()  # per vertex (a flat one is per face corner: test_hard_edges.py)
    assert bpy.ops.prt.bake(order=4) == {"FINISHED"}
    mesh = obj.data
    names = sorted(a.name for a in mesh.attributes if a.name.startswith("_prt_"))
    # the transfer, the albedo directional lights need, and the part bounces added
    bounced = [f"_prt_b{j:03d}" for j in range(16)] if mesh.prt.bounces else []
    assert mesh.prt.bounces == 1  # AUTO: Suzanne's concave eyes keep a bounce
    assert names == [f"_prt_{j:03d}" for j in range(16)] + ["_prt_albedo"] + bounced + ["_prt_normal"], names
    assert mesh.attributes["_prt_albedo"].data_type == "FLOAT_VECTOR"
    color = mesh.color_attributes["PRT"]
    assert color.data_type == "FLOAT_COLOR" and color.domain == "POINT"
    assert mesh.color_attributes.active_color_name == "PRT"
    assert mesh.color_attributes[mesh.color_attributes.render_color_index].name == "PRT"
    rec = mesh.prt
    assert rec.is_baked and rec.order == 4 and rec.vertex_count == len(mesh.vertices)
    assert rec.effects and rec.summary and rec.geometry_hash


def test_white_furnace_uniform_world_gives_its_radiance(scene):
    """Unoccluded cosine transfer under a uniform World returns the World's radiance
    (independent answer: a white Lambertian surface reflects what it receives), less
    what each corner's own face hides of it (``scenes.lit_share``, as Cycles)."""
    scenes.uniform_world(scene, color=(0.25, 0.5, 1.0), strength=2.0)
    obj = scenes.smooth_sphere(segments=16, rings=8)
    assert bpy.ops.prt.bake(order=3) == {"FINISHED"}
    want = np.array([0.5, 1.0, 2.0]) * scenes.lit_share(obj.data)
    assert scenes.lit_share(obj.data).min() < 0.99  # the faces' planes really hide some
    np.testing.assert_allclose(scenes.colors(obj.data), want, rtol=1e-5)
    scene.prt.exposure = 1.0
    scene.prt.strength = 0.5
    assert bpy.ops.prt.relight() == {"FINISHED"}
    np.testing.assert_allclose(scenes.colors(obj.data), want, rtol=1e-5)


@pytest.mark.skipif(bpy.app.version >= (5, 0, 0), reason="from Blender 5.0 every World uses nodes")
def test_world_without_nodes_uses_its_colour(scene):
    world = bpy.data.worlds.new("Plain")
    world.color = (0.2, 0.3, 0.4)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)  # use_nodes goes in Blender 6
        world.use_nodes = False
    scene.world = world
    obj = scenes.smooth_sphere(segments=8, rings=4)
    assert bpy.ops.prt.bake(order=2) == {"FINISHED"}
    # the World's colour, less what each corner's own face hides of it (as Cycles)
    np.testing.assert_allclose(scenes.colors(obj.data), np.array([0.2, 0.3, 0.4]) * scenes.lit_share(obj.data),
                               rtol=1e-5)


def test_transfer_is_in_the_object_frame(scene):
    """Turning and moving an object does not change its baked transfer, and a sphere
    turned by R under a World f looks like an unturned one under the World mapped by R
    (Blender's Mapping semantics, checked against Cycles in test_cycles_sphere): both
    see f(R w) in the object's frame."""
    euler = (0.7, -0.3, 2.0)
    scenes.world_with_hdri(scene, "sunset")
    a = scenes.smooth_sphere(segments=24, rings=12)
    b = scenes.smooth_sphere(segments=24, rings=12, rotation=euler, location=(3.0, 0.0, 0.0))
    scenes.select_only(a, b)
    # Cosine only: baked together, the two spheres would (rightly) shadow each other.
    assert bpy.ops.prt.bake(order=5, effects="UNSHADOWED") == {"FINISHED"}
    np.testing.assert_allclose(_transfer(a.data, 5), _transfer(b.data, 5), atol=1e-6)
    turned_object = scenes.colors(b.data)
    scenes.world_with_hdri(scene, "sunset", rotation=euler)
    assert bpy.ops.prt.relight() == {"FINISHED"}
    turned_world = scenes.colors(a.data)
    assert np.ptp(turned_world) > 0.1  # a directional light, so the test can fail
    np.testing.assert_allclose(turned_object, turned_world, rtol=1e-4, atol=1e-5)


def test_rebake_at_lower_order_drops_extra_coefficients(scene):
    scenes.uniform_world(scene)
    obj = scenes.smooth_sphere(segments=8, rings=4)
    bpy.ops.prt.bake(order=6)
    bpy.ops.prt.bake(order=2)
    stored = sorted(a.name for a in obj.data.attributes if a.name.startswith("_prt_"))
    assert stored == [f"_prt_{j:03d}" for j in range(4)] + ["_prt_albedo", "_prt_normal"]


def test_skips_non_mesh_and_bakes_the_mesh(scene):
    scenes.uniform_world(scene)
    obj = scenes.smooth_sphere(segments=8, rings=4)
    bpy.ops.object.camera_add()
    cam = bpy.context.active_object
    scenes.select_only(obj, cam)
    assert bpy.ops.prt.bake(order=2) == {"FINISHED"}
    assert obj.data.prt.is_baked


def test_generative_modifier_bakes_base_vertices(scene):
    scenes.uniform_world(scene, color=(0.5, 0.5, 0.5))
    obj = scenes.smooth_sphere(segments=8, rings=4)
    count = len(obj.data.vertices)
    obj.modifiers.new("Subdivision", "SUBSURF")
    assert bpy.ops.prt.bake(order=2) == {"FINISHED"}
    assert obj.data.prt.vertex_count == count and len(obj.data.vertices) == count
    shown = obj.evaluated_get(bpy.context.evaluated_depsgraph_get()).to_mesh()
    share = scenes.lit_share(shown)[:count]  # the base vertices come first on the subdivided surface
    obj.evaluated_get(bpy.context.evaluated_depsgraph_get()).to_mesh_clear()
    np.testing.assert_allclose(scenes.colors(obj.data), 0.5 * share, rtol=1e-5)


def test_shared_mesh_is_baked_once_and_relight_warns(scene):
    scenes.uniform_world(scene)
    a = scenes.smooth_sphere(segments=8, rings=4)
    b = bpy.data.objects.new("Twin", a.data)
    scene.collection.objects.link(b)
    b.rotation_euler = (0.0, 0.0, 1.0)
    scenes.select_only(a, b)
    assert bpy.ops.prt.bake(order=2) == {"FINISHED"}
    assert a.data.prt.is_baked
    operators = sys.modules[MODULE].operators
    done, problems = operators.live.relight.relight_objects(scene, verify=True)
    assert len(done) == 1 and [p.kind for p in problems] == [operators.problems.Kind.SHARED_MESH]
    assert "turned differently" in problems[0].text and problems[0].name == a.name


# ------------------------------------------------------------------------- bad input

def _refused(match):
    return pytest.raises(RuntimeError, match=match)


def test_nothing_selected_is_refused(scene):
    scenes.uniform_world(scene)
    obj = scenes.smooth_sphere(segments=8, rings=4)
    scenes.select_only()
    with _refused("Nothing is selected"):
        bpy.ops.prt.bake()
    assert not obj.data.prt.is_baked and "PRT" not in obj.data.color_attributes


@pytest.mark.parametrize("settings, match", [
    ({"order": 0}, "Order must be between 1 and"),
    ({"order": 31}, "Order must be between 1 and"),
    ({"rays": 0}, "Rays must be at least 1"),
    ({"bounces": -1}, "Bounces must be 0 or more"),
])
def test_out_of_range_settings_are_refused(scene, settings, match):
    scenes.uniform_world(scene)
    obj = scenes.smooth_sphere(segments=8, rings=4)
    with _refused(match):
        bpy.ops.prt.bake(**settings)
    assert not obj.data.prt.is_baked


def test_world_without_image_is_refused_and_earlier_bake_kept(scene):
    scenes.uniform_world(scene)
    obj = scenes.smooth_sphere(segments=8, rings=4)
    bpy.ops.prt.bake(order=3)
    before = scenes.attribute_snapshot(obj.data)
    world = scenes.world_with_image(scene, None)
    assert world.node_tree.nodes["Environment Texture"].image is None
    with _refused("has no image"):
        bpy.ops.prt.bake(order=5)
    assert scenes.attribute_snapshot(obj.data) == before
    assert obj.data.prt.order == 3


def test_no_world_is_refused(scene):
    scene.world = None
    obj = scenes.smooth_sphere(segments=8, rings=4)
    with _refused("no World"):
        bpy.ops.prt.bake()
    assert not obj.data.prt.is_baked


def test_missing_image_file_is_refused(scene, tmp_path):
    image = bpy.data.images.new("Gone", 8, 4, float_buffer=True)
    image.filepath = str(tmp_path / "missing.exr")
    image.source = "FILE"
    scene.prt.light_source = "IMAGE"
    scene.prt.image = image
    obj = scenes.smooth_sphere(segments=8, rings=4)
    with _refused("has no pixels"):
        bpy.ops.prt.bake()
    assert not obj.data.prt.is_baked


def test_nan_inf_negative_pixels_are_mended(scene):
    width, height = 32, 16
    pixels = np.ones((height, width, 4), dtype=np.float32)
    pixels[3, 4, 0] = np.nan
    pixels[5, 6, 1] = np.inf
    pixels[7, 8, 2] = -5.0
    image = bpy.data.images.new("Bad", width, height, float_buffer=True)
    image.pixels.foreach_set(pixels.ravel())
    scene.prt.light_source = "IMAGE"
    scene.prt.image = image
    obj = scenes.smooth_sphere(segments=16, rings=8)
    assert bpy.ops.prt.bake(order=4) == {"FINISHED"}
    rgb = scenes.colors(obj.data)
    assert np.all(np.isfinite(rgb))
    # Three of 512 pixels lose one channel each: the light stays close to uniform 1
    # (less what each corner's face hides of it, as Cycles).
    np.testing.assert_allclose(rgb, scenes.lit_share(obj.data), atol=0.02)


def test_edit_mode_is_refused(scene):
    scenes.uniform_world(scene)
    obj = scenes.smooth_sphere(segments=8, rings=4)
    bpy.ops.object.mode_set(mode="EDIT")
    try:
        with _refused("Object Mode"):
            bpy.ops.prt.bake()
    finally:
        bpy.ops.object.mode_set(mode="OBJECT")
    assert not obj.data.prt.is_baked


def test_relight_refuses_stale_bake(scene):
    scenes.uniform_world(scene)
    obj = scenes.smooth_sphere(segments=8, rings=4)
    bpy.ops.prt.bake(order=2)
    before = scenes.colors(obj.data)
    obj.data.vertices[0].co.x += 0.5
    with _refused("edited since its bake"):
        bpy.ops.prt.relight()
    np.testing.assert_array_equal(scenes.colors(obj.data), before)


def test_colour_name_clash_is_refused_and_user_attribute_kept(scene):
    scenes.uniform_world(scene)
    obj = scenes.smooth_sphere(segments=8, rings=4)
    obj.data.attributes.new("PRT", "FLOAT", "POINT")
    before = scenes.attribute_snapshot(obj.data)
    with _refused("rename that attribute"):
        bpy.ops.prt.bake(order=2)
    assert scenes.attribute_snapshot(obj.data) == before and not obj.data.prt.is_baked


@pytest.mark.parametrize("change, match", [
    ("scale", "its Mapping node 'Mapping' scales (Scale (-1.0, 1.0, 1.0))"),
    ("location", "its Mapping node 'Mapping' has a Location"),
    ("unlinked", "its Mapping node 'Mapping' has no Vector input"),
    ("object_coords", "'Mapping' reads its vector from 'Texture Coordinate', not Texture Coordinate > Generated"),
])
def test_a_mapping_that_is_not_a_rotation_is_rendered(scene, change, match):
    """No turn of the image is what Cycles shows (issue 32: once refused): the World is
    rendered, and the light says why."""
    world = scenes.world_with_hdri(scene, "forest", rotation=(0.0, 0.0, 0.5))
    tree = world.node_tree
    mapping, coords = tree.nodes["Mapping"], tree.nodes["Texture Coordinate"]
    if change == "scale":
        mapping.inputs["Scale"].default_value = (-1.0, 1.0, 1.0)
    elif change == "location":
        mapping.inputs["Location"].default_value = (0.0, 0.0, 1.0)
    elif change == "unlinked":
        tree.links.remove(mapping.inputs["Vector"].links[0])
    else:
        tree.links.remove(mapping.inputs["Vector"].links[0])
        tree.links.new(coords.outputs["Object"], mapping.inputs["Vector"])
    obj = scenes.smooth_sphere(segments=8, rings=4)
    assert bpy.ops.prt.bake(order=2) == {"FINISHED"} and obj.data.prt.is_baked
    path = sys.modules[MODULE].operators.data.lighting.scene_light(scene, 2).path
    assert path.startswith("World 'World' rendered by Cycles") and match in path, path


def test_zero_scale_object_is_refused(scene):
    scenes.uniform_world(scene)
    obj = scenes.smooth_sphere(segments=8, rings=4)
    obj.scale = (1.0, 0.0, 1.0)
    with _refused("scale"):
        bpy.ops.prt.bake(order=2)
    assert not obj.data.prt.is_baked


def test_relight_skips_an_object_in_edit_mode_and_relights_the_others(scene):
    scenes.uniform_world(scene)
    a = scenes.smooth_sphere(segments=8, rings=4)
    b = scenes.smooth_sphere(segments=8, rings=4, location=(3.0, 0.0, 0.0))
    scenes.select_only(a, b)
    assert bpy.ops.prt.bake(order=2, effects="UNSHADOWED") == {"FINISHED"}
    scenes.select_only(b)
    bpy.ops.object.mode_set(mode="EDIT")
    try:
        scene.prt.strength = 0.5  # relights live: a follows, b (in Edit Mode) is left alone
        done, problems = sys.modules[MODULE].operators.live.relight.relight_objects(scene, verify=True)
    finally:
        bpy.ops.object.mode_set(mode="OBJECT")
    kind = sys.modules[MODULE].operators.problems.Kind
    assert done == [a.name] and [(p.kind, p.name) for p in problems] == [(kind.EDIT_MODE, b.name)]
    assert "Edit Mode" in problems[0].text
    np.testing.assert_allclose(scenes.colors(a.data), 0.5, rtol=1e-5)
    # Back in Object Mode, unedited, b catches up with the light it missed.
    bpy.context.view_layer.update()
    np.testing.assert_allclose(scenes.colors(b.data), 0.5, rtol=1e-5)


def test_mirrored_object_relights_correctly_when_turned(scene):
    """A mirrored sphere is still a sphere: under any light it must look like an
    unmirrored one at the same world normals (compare with Blender's own normals)."""
    scenes.world_with_hdri(scene, "sunset")
    obj = scenes.smooth_sphere(segments=24, rings=12)
    obj.scale = (-1.0, 1.0, 1.0)
    ref = scenes.smooth_sphere(segments=24, rings=12, location=(3.0, 0.0, 0.0))
    scenes.select_only(obj, ref)
    assert bpy.ops.prt.bake(order=4, effects="UNSHADOWED") == {"FINISHED"}
    obj.rotation_euler = (0.3, 1.1, -0.4)
    ref.rotation_euler = (0.3, 1.1, -0.4)
    bpy.context.view_layer.update()
    assert bpy.ops.prt.relight() == {"FINISHED"}
    def world_normals(o):
        n = np.array([v.normal[:] for v in o.data.vertices]) @ np.linalg.inv(np.array(o.matrix_world.to_3x3()))
        return n / np.linalg.norm(n, axis=1)[:, None]
    na, nb = world_normals(obj), world_normals(ref)
    match = np.argmax(na @ nb.T, axis=1)
    assert np.all(np.max(na @ nb.T, axis=1) > 0.9999)  # a mirrored UV sphere has the same normals
    np.testing.assert_allclose(scenes.colors(obj.data), scenes.colors(ref.data)[match], rtol=1e-4, atol=1e-5)


def test_light_output_is_the_radiance_over_the_albedo_and_switches_live(scene):
    """color_output LIGHT: the light arriving (a lightmap), the same for every albedo
    under a uniform sky; RADIANCE again puts the albedo back; with bounces LIGHT x albedo
    is still RADIANCE (every term of the transfer carries the receiver's albedo)."""
    scenes.uniform_world(scene)
    ball = scenes.smooth_sphere(segments=16, rings=8)
    scenes.white_diffuse(ball, (0.9, 0.5, 0.2))
    bpy.ops.mesh.primitive_plane_add(size=6.0, location=(0.0, 0.0, -1.0))
    floor = bpy.context.active_object
    scenes.white_diffuse(floor, (0.3, 0.6, 0.3))
    scenes.select_only(ball, floor)
    assert bpy.ops.prt.bake(order=3, effects="INTERREFLECTED", rays=128, bounces=2) == {"FINISHED"}
    radiance = scenes.colors(ball.data)
    scene.prt.color_output = "LIGHT"  # relights live
    light = scenes.colors(ball.data)
    np.testing.assert_allclose(light * np.array([0.9, 0.5, 0.2]), radiance, rtol=1e-5, atol=1e-6)
    top = np.array([v.co.z > 0.9 for v in ball.data.vertices])  # open sky above: the light is the sky's
    np.testing.assert_allclose(light[top], 1.0, atol=0.02)
    scene.prt.color_output = "RADIANCE"
    np.testing.assert_allclose(scenes.colors(ball.data), radiance, rtol=1e-6, atol=1e-7)


def test_instances_cast_shadows_and_single_user_bakes_each_its_own(scene, capfd):
    """Linked duplicates: by default one bake per mesh, in the first user's frame, the
    others casting shadows in the group and the report saying whose colours they show;
    single_user=True gives each its own mesh and bake, lit in its own frame."""
    scenes.world_with_hdri(scene, "sunrise")
    a = scenes.suzanne(levels=0)
    b = bpy.data.objects.new("Twin", a.data)
    scene.collection.objects.link(b)
    b.location, b.rotation_euler = (0.0, -1.2, 0.0), (0.0, 0.0, 2.5)  # in front of a, turned
    alone = scenes.suzanne(levels=0)
    alone.location = (6.0, 0.0, 0.0)
    scenes.select_only(alone)
    assert bpy.ops.prt.bake(order=3, effects="SHADOWED", rays=64) == {"FINISHED"}
    scenes.select_only(a, b)
    capfd.readouterr()
    assert bpy.ops.prt.bake(order=3, effects="SHADOWED", rays=64) == {"FINISHED"}
    note = f"Twin: shares its mesh '{a.data.name}' with {a.name}, so it shows {a.name}'s colours"
    assert note in capfd.readouterr().out
    shaded = scenes.colors(a.data)
    assert a.data == b.data and a.data.prt.is_baked
    # the twin in front casts shadows on a: a is darker than the same monkey alone
    assert shaded.mean() < scenes.colors(alone.data).mean() - 1e-3
    assert bpy.ops.prt.bake(order=3, effects="SHADOWED", rays=64, single_user=True) == {"FINISHED"}
    assert a.data != b.data and a.data.prt.is_baked and b.data.prt.is_baked
    assert np.abs(scenes.colors(a.data) - scenes.colors(b.data)).max() > 0.05  # each lit in its own frame
    done, problems = sys.modules[MODULE].operators.live.relight.relight_objects(scene, [a, b], verify=True)
    assert sorted(done) == sorted([a.name, b.name]) and problems == []
