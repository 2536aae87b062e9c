"""The PRT panel and live relighting: what the artist touches, checked headless."""

import math
import sys

import bpy
import numpy as np
import pytest

import layout_recorder
import scenes
from installed import MODULE

PANELS = ("PRT_PT_main", "PRT_PT_lighting", "PRT_PT_bake", "PRT_PT_display")


def _baked_sphere(scene, hdri="sunset", order=4, **kwargs):
    scenes.world_with_hdri(scene, hdri)
    obj = scenes.smooth_sphere(segments=24, rings=12, **kwargs)
    assert bpy.ops.prt.bake(order=order, effects="UNSHADOWED") == {"FINISHED"}
    return obj


def test_panels_are_registered_in_the_prt_tab(addon):
    for name in PANELS:
        cls = getattr(bpy.types, name)
        assert cls.bl_space_type == "VIEW_3D" and cls.bl_region_type == "UI" and cls.bl_category == "PRT"


def test_every_setting_and_operator_property_has_a_tooltip(addon):
    groups = [bpy.types.Scene.bl_rna.properties["prt"].fixed_type, bpy.types.Mesh.bl_rna.properties["prt"].fixed_type,
              bpy.ops.prt.bake.get_rna_type(), bpy.ops.prt.relight.get_rna_type(), bpy.ops.prt.preview.get_rna_type(),
              bpy.ops.prt.export_gltf.get_rna_type(), bpy.ops.prt.bundled_hdri.get_rna_type()]
    for rna in groups:
        for prop in rna.properties:
            if prop.identifier != "rna_type":
                assert prop.description.strip(), f"{rna.identifier}.{prop.identifier} has no tooltip"


def test_changing_the_light_relights_at_once(scene):
    obj = _baked_sphere(scene)
    before = scenes.colors(obj.data)
    scene.prt.strength = 2.0  # no operator call: the property's update relights
    np.testing.assert_allclose(scenes.colors(obj.data), 2.0 * before, rtol=1e-5)
    scene.prt.exposure = -1.0
    np.testing.assert_allclose(scenes.colors(obj.data), before, rtol=1e-5)


def test_panel_rotation_means_a_mapping_rotation(scene):
    """An Image source turned by the panel equals a World source whose Mapping node has
    the same rotation (both are Blender's Euler XYZ on the lookup direction)."""
    euler = (0.4, -0.7, 1.3)
    image = bpy.data.images.load(scenes.hdri_path("sunrise"))
    scenes.world_with_image(scene, image, rotation=euler)
    obj = scenes.smooth_sphere(segments=24, rings=12)
    assert bpy.ops.prt.bake(order=5, effects="UNSHADOWED") == {"FINISHED"}
    world_mapped = scenes.colors(obj.data)
    scene.prt.image = image
    scene.prt.rotation = euler
    scene.prt.light_source = "IMAGE"
    np.testing.assert_allclose(scenes.colors(obj.data), world_mapped, rtol=1e-4, atol=1e-5)


def test_quarter_turn_about_z_is_rolling_the_columns_a_quarter(scene):
    """Turning the lookup by +90 deg about Z shows the image at azimuth phi + 90 deg, i.e.
    u - 1/4: the same as the image with its columns rolled a quarter width to the right."""
    src = bpy.data.images.load(scenes.hdri_path("sunset"))
    w, h = src.size
    pixels = np.empty(w * h * 4, dtype=np.float32)
    src.pixels.foreach_get(pixels)
    rolled = bpy.data.images.new("Rolled", w, h, float_buffer=True)
    rolled.pixels.foreach_set(np.roll(pixels.reshape(h, w, 4), w // 4, axis=1).ravel())
    scene.prt.light_source = "IMAGE"
    scene.prt.image = rolled
    obj = scenes.smooth_sphere(segments=24, rings=12)
    assert bpy.ops.prt.bake(order=5, effects="UNSHADOWED") == {"FINISHED"}
    by_rolling = scenes.colors(obj.data)
    scene.prt.image = src
    scene.prt.rotation = (0.0, 0.0, math.pi / 2)
    np.testing.assert_allclose(scenes.colors(obj.data), by_rolling, rtol=1e-4, atol=1e-5)
    scene.prt.rotation = (0.0, 0.0, -math.pi / 2)  # the other way must differ: the test can fail
    assert np.abs(scenes.colors(obj.data) - by_rolling).max() > 0.05


def test_moving_the_object_relights_it_and_turning_both_changes_nothing(scene):
    obj = _baked_sphere(scene)
    still = scenes.colors(obj.data)
    euler = (0.3, 0.9, -1.2)
    obj.rotation_euler = euler
    bpy.context.view_layer.update()  # the depsgraph handler relights the moved object
    turned = scenes.colors(obj.data)
    assert np.abs(turned - still).max() > 0.05
    # independent check: the same turned sphere baked afresh gives the same colours
    fresh = scenes.smooth_sphere(segments=24, rings=12, rotation=euler, location=(4.0, 0.0, 0.0))
    scenes.select_only(fresh)
    assert bpy.ops.prt.bake(order=4, effects="UNSHADOWED") == {"FINISHED"}
    np.testing.assert_allclose(turned, scenes.colors(fresh.data), rtol=1e-4, atol=1e-5)
    # object and light turned together (about Z, the light's Mapping meaning): unchanged
    obj.rotation_euler = (0.0, 0.0, 0.7)
    scene.prt.rotation = (0.0, 0.0, -0.7)  # lookup turned back: the light turns with the object
    bpy.context.view_layer.update()
    np.testing.assert_allclose(scenes.colors(obj.data), still, rtol=1e-4, atol=1e-5)


def test_keyframed_rotation_plays(scene):
    obj = _baked_sphere(scene)
    settings = scene.prt
    settings.rotation = (0.0, 0.0, 0.0)
    settings.keyframe_insert("rotation", frame=1)
    settings.rotation = (0.0, 0.0, math.pi)
    settings.keyframe_insert("rotation", frame=11)
    scene.frame_set(6)
    at_six = scenes.colors(obj.data)
    angle = settings.rotation[2]
    assert 0.2 < angle < math.pi - 0.2
    scene.animation_data_clear()
    settings.rotation = (0.0, 0.0, angle)
    np.testing.assert_allclose(at_six, scenes.colors(obj.data), rtol=1e-4, atol=1e-5)


def test_stale_bake_is_refused_live_and_others_still_relight(scene):
    scenes.world_with_hdri(scene, "forest")
    a = scenes.smooth_sphere(segments=16, rings=8)
    b = scenes.smooth_sphere(segments=16, rings=8, location=(3.0, 0.0, 0.0))
    scenes.select_only(a, b)
    assert bpy.ops.prt.bake(order=3, effects="UNSHADOWED") == {"FINISHED"}
    a_before, b_before = scenes.colors(a.data), scenes.colors(b.data)
    b.data.vertices[0].co.z += 0.3
    b.data.update()
    bpy.context.view_layer.update()
    scene.prt.strength = 3.0
    np.testing.assert_allclose(scenes.colors(a.data), 3.0 * a_before, rtol=1e-5)
    np.testing.assert_array_equal(scenes.colors(b.data), b_before)


def _image(name, width, height, rgba, float_buffer=True):
    image = bpy.data.images.new(name, width, height, float_buffer=float_buffer, alpha=True)
    image.pixels.foreach_set(np.tile(np.asarray(rgba, np.float32), width * height))
    return image


@pytest.mark.parametrize("case", ["missing_file", "one_pixel", "byte_png", "alpha", "world_without_nodes"])
def test_bad_lighting_never_raises_from_an_update(scene, tmp_path, case, capsys):
    obj = _baked_sphere(scene, hdri="forest")
    before = scenes.colors(obj.data)
    if case == "missing_file":
        image = bpy.data.images.new("Gone", 8, 4, float_buffer=True)
        image.filepath = str(tmp_path / "gone.exr")
        image.source = "FILE"
        scene.prt.image = image
        scene.prt.light_source = "IMAGE"  # refused: colours stay, a message is printed
        np.testing.assert_array_equal(scenes.colors(obj.data), before)
        assert "has no pixels" in capsys.readouterr().out
    elif case == "one_pixel":
        scene.prt.image = _image("Tiny", 1, 1, (0.5, 0.5, 0.5, 1.0))
        scene.prt.light_source = "IMAGE"
        np.testing.assert_allclose(scenes.colors(obj.data), 0.5, rtol=1e-4)
    elif case == "byte_png":
        path = str(tmp_path / "grey.png")
        png = _image("Grey", 16, 8, (0.5, 0.5, 0.5, 1.0), float_buffer=False)
        png.filepath_raw = path
        png.file_format = "PNG"
        png.save()
        loaded = bpy.data.images.load(path)
        assert not loaded.is_float
        scene.prt.image = loaded
        scene.prt.light_source = "IMAGE"
        linear = ((round(0.5 * 255) / 255 + 0.055) / 1.055) ** 2.4  # sRGB 8-bit 0.5, decoded
        np.testing.assert_allclose(scenes.colors(obj.data), linear, rtol=2e-3)
    elif case == "alpha":
        scene.prt.image = _image("Seethrough", 8, 4, (0.25, 0.25, 0.25, 0.0))
        scene.prt.light_source = "IMAGE"  # alpha is not light: the RGB lights
        np.testing.assert_allclose(scenes.colors(obj.data), 0.25, rtol=1e-4)
    else:
        world = bpy.data.worlds.new("Bare")
        scenes._use_nodes(world)
        world.node_tree.nodes.clear()
        scene.world = world
        scene.prt.strength = 0.7  # refused: no Background; colours stay
        np.testing.assert_array_equal(scenes.colors(obj.data), before)
        assert "no Background" in capsys.readouterr().out


def test_preview_switches_the_view_and_back(scene):
    views = [s for w in bpy.context.window_manager.windows for a in w.screen.areas
             for s in a.spaces if s.type == "VIEW_3D"]
    if not views:
        pytest.skip("this headless session has no 3D view")
    shading = views[0].shading
    before = (shading.type, shading.color_type, shading.light)
    assert bpy.ops.prt.preview() == {"FINISHED"}
    assert (shading.type, shading.color_type, shading.light) == ("SOLID", "VERTEX", "FLAT")
    assert bpy.ops.prt.preview() == {"FINISHED"}
    assert (shading.type, shading.color_type, shading.light) == before


def test_live_relight_leaves_the_users_active_colour_attribute(scene):
    obj = _baked_sphere(scene)
    mine = obj.data.color_attributes.new("Mine", "FLOAT_COLOR", "POINT")
    obj.data.color_attributes.active_color = mine
    scene.prt.strength = 1.5
    bpy.context.view_layer.update()
    assert obj.data.color_attributes.active_color_name == "Mine"


def test_rgb_transfer_relights_live_per_channel(scene):
    """Coloured albedo bakes three channels; the live path (one product per channel)
    gives what the bake's own relight gives, and scales with strength."""
    scenes.world_with_hdri(scene, "sunrise")
    obj = scenes.suzanne(levels=0)
    scenes.white_diffuse(obj, (0.9, 0.5, 0.2))
    assert bpy.ops.prt.bake(order=3, rays=32, bounces=1, effects="INTERREFLECTED") == {"FINISHED"}
    assert obj.data.prt.channels == 3
    baked = scenes.colors(obj.data)
    scene.prt.strength = 2.0
    np.testing.assert_allclose(scenes.colors(obj.data), 2.0 * baked, rtol=1e-4, atol=1e-6)


@pytest.mark.parametrize("baked", [False, True])
@pytest.mark.smoke
def test_every_panel_draws(scene, baked):
    obj = _baked_sphere(scene) if baked else scenes.smooth_sphere(segments=8, rings=4)
    bpy.context.view_layer.objects.active = obj
    logs = {}
    for name in PANELS:
        log = logs[name] = layout_recorder.draw(name).log()
        assert log, name
    bake_labels = " ".join(t for kind, t in logs["PRT_PT_bake"] if kind == "label")
    assert ("needs a bake" in bake_labels) is (not baked)
    assert ("order 4" in bake_labels) is baked
    assert ("operator", "prt.bake") in logs["PRT_PT_bake"]
    lighting_labels = [t for kind, t in logs["PRT_PT_lighting"] if kind == "label"]
    # sunset.exr's sun, taken out of the SH, as the last relight found it
    assert any(t.startswith("Bright lights: 'sunset.exr': 1 light") for t in lighting_labels) is baked, lighting_labels
    assert ("operator", "prt.export_gltf") in logs["PRT_PT_display"]
    (export,) = [n for n in layout_recorder.draw("PRT_PT_display").items("operator") if n.idname == "prt.export_gltf"]
    assert export.properties == {"include_transfer": True}  # from the panel, a file the viewer can relight
    assert ("operator", "prt.view") in logs["PRT_PT_display"]


def _bake_labels(obj):
    bpy.context.view_layer.objects.active = obj
    log = _bake_labels.log = layout_recorder.draw(bpy.types.PRT_PT_bake).log()
    return " ".join(t for kind, t in log if kind == "label")


def test_the_panel_calls_stale_only_the_stale_mesh_whatever_the_names(scene):
    """The live relight's problem with an object is matched to it by name exactly and
    decided by its kind: "Cube: old" going stale says nothing about "Cube"."""
    scenes.uniform_world(scene)
    fresh = scenes.smooth_sphere(segments=8, rings=4)
    fresh.name = "Cube"
    edited = scenes.smooth_sphere(segments=8, rings=4, location=(3.0, 0.0, 0.0))
    edited.name = "Cube: old"
    scenes.select_only(fresh, edited)
    assert bpy.ops.prt.bake(order=2, effects="UNSHADOWED") == {"FINISHED"}
    edited.data.vertices[0].co.z += 0.3
    edited.data.update()
    bpy.context.view_layer.update()
    scene.prt.strength = 2.0  # a live relight: it finds the edit
    operators = sys.modules[MODULE].operators
    assert operators.live.relight.known_problem(edited).kind is operators.problems.Kind.STALE
    assert operators.live.relight.known_problem(fresh) is None
    assert "stale" in _bake_labels(edited)
    assert "stale" not in _bake_labels(fresh)


def test_a_closed_scenes_findings_are_not_a_new_objects_of_the_same_name(scene):
    """What the live relight found in a scene since closed (a file opened, File > New) says
    nothing about an object of the same name in the scene now, even where the new scene
    takes the old one's address: the panel once said a fresh Suzanne "shows another
    surface than baked" after a test before it had reshaped its own."""
    scenes.uniform_world(scene)
    old = scenes.smooth_sphere(segments=8, rings=4)
    old.name = "Suzanne"
    scenes.select_only(old)
    assert bpy.ops.prt.bake(order=2, effects="UNSHADOWED") == {"FINISHED"}
    old.data.vertices[0].co.z += 0.3
    old.data.update()
    bpy.context.view_layer.update()
    scene.prt.strength = 2.0  # a live relight: it finds the edit
    relight = sys.modules[MODULE].operators.live.relight
    assert relight.known_problem(old) is not None
    bpy.ops.wm.read_homefile(use_empty=True)  # the scene closes
    assert relight._last_problems == {}
    new_scene = bpy.context.scene
    scenes.uniform_world(new_scene)
    fresh = scenes.smooth_sphere(segments=8, rings=4)
    fresh.name = "Suzanne"
    scenes.select_only(fresh)
    assert bpy.ops.prt.bake(order=2, effects="UNSHADOWED") == {"FINISHED"}
    stale = relight.Problem(relight.Kind.RESHAPED, "Suzanne", "Suzanne: reshaped")
    relight._last_problems[new_scene.as_pointer() + 1] = [stale]  # another scene's, by the same name
    assert relight.known_problem(fresh) is None
    assert "another surface" not in _bake_labels(fresh) and "stale" not in _bake_labels(fresh)
    relight._last_problems[new_scene.as_pointer()] = [stale]  # its own scene's: said
    assert relight.known_problem(fresh) is stale


def test_the_bake_record_says_how_many_shown_vertices_it_stands_for(scene):
    scenes.uniform_world(scene)
    obj = scenes.suzanne(levels=0)
    obj.modifiers.new("Subdivision", "SUBSURF").levels = 2
    scenes.select_only(obj)
    assert bpy.ops.prt.bake(order=2, effects="SHADOWED", rays=16) == {"FINISHED"}
    assert "Baked at 507 of 7,958 shown vertices (Apply Modifiers bakes them all)" in _bake_labels(obj)
    assert bpy.ops.prt.bake(order=2, effects="SHADOWED", rays=16, apply_modifiers=True) == {"FINISHED"}
    assert "shown vertices" not in _bake_labels(obj) and len(obj.data.vertices) == 7958


def test_a_shared_mesh_says_whose_frame_its_colours_follow_and_offers_one_bake_each(scene):
    scenes.uniform_world(scene)
    obj = scenes.suzanne(levels=0)
    twin = obj.copy()
    twin.rotation_euler.z = 1.0
    scene.collection.objects.link(twin)
    scenes.select_only(obj)
    assert bpy.ops.prt.bake(order=2, effects="UNSHADOWED") == {"FINISHED"}
    labels = _bake_labels(twin)
    assert f"Mesh '{obj.data.name}' is shared by 2 objects: one set of colours, lit for {obj.name}" in labels
    log = _bake_labels.log
    at = log.index(("operator", "prt.bake"), log.index(("operator", "prt.bake")) + 1)  # the second bake button
    assert ("set", "single_user") in log[at:]
    assert "shared" not in _bake_labels(scenes.smooth_sphere(segments=8, rings=4))


def test_the_bake_record_names_the_pose_it_baked(scene):
    scenes.uniform_world(scene)
    obj = scenes.suzanne(levels=0)
    obj.shape_key_add(name="Basis")
    obj.shape_key_add(name="Smile").value = 0.5
    scenes.select_only(obj)
    assert bpy.ops.prt.bake(order=2, effects="UNSHADOWED", shape_keys="SHOWN") == {"FINISHED"}
    assert "Baked in the pose at frame 1: shape keys 'Smile' 0.50" in _bake_labels(obj)


def test_the_panel_offers_shape_keys_and_frame_step_and_says_what_the_mesh_holds(scene):
    scenes.uniform_world(scene)
    obj = scenes.suzanne(levels=0)
    _bake_labels(obj)
    assert ("prop", "bake_shape_keys") not in _bake_labels.log and ("prop", "bake_frame_step") in _bake_labels.log
    obj.shape_key_add(name="Basis")
    obj.shape_key_add(name="Smile").value = 0.5
    scene.prt.bake_frame_step = 0
    _bake_labels(obj)
    assert ("prop", "bake_shape_keys") in _bake_labels.log and ("set", "shape_keys") in _bake_labels.log
    assert ("set", "frame_step") in _bake_labels.log
    scenes.select_only(obj)
    assert bpy.ops.prt.bake(order=2, effects="UNSHADOWED") == {"FINISHED"}
    assert "Baked at the basis and 1 shape key: the light follows the keys' values" in _bake_labels(obj)


def test_the_panel_offers_the_texel_target_and_says_what_a_texel_bake_holds(scene):
    floor, _ = scenes.cube_on_floor(scene, "forest", 128)
    scenes.select_only(floor)
    scene.prt.bake_target = "TEXELS"
    scene.prt.bake_resolution = 64
    _bake_labels(floor)
    drawn = _bake_labels.log
    assert ("prop", "bake_resolution") in drawn and ("prop", "bake_uv_map") in drawn
    assert ("operator", "prt.lightmap_uv") in drawn and ("prop", "bake_apply_modifiers") not in drawn
    assert ("set", "target") in drawn and ("set", "resolution") in drawn
    assert bpy.ops.prt.bake(target="TEXELS", resolution=64, order=2, effects="UNSHADOWED") == {"FINISHED"}
    labels = _bake_labels(floor)
    assert "4,096 texels of 64 x 64 in UV map 'UVMap'" in labels and "Light image: PRT Light Plane" in labels
    scene.prt.bake_target = "MESH"
    _bake_labels(floor)
    assert ("prop", "own_target") in _bake_labels.log and ("prop", "bake_resolution") in _bake_labels.log


def _lighting_log():
    return layout_recorder.draw(bpy.types.PRT_PT_lighting).log()


def test_blenders_own_hdris_are_one_click_away_and_a_flat_world_says_why_turning_does_nothing(scene):
    """The panel offers every HDRI in Blender's studiolights/world folder by name; picking
    one lights with it (the image loaded from that path); a flat World is named as the
    reason a turn changes nothing, an HDRI World is not."""
    import os
    folder = os.path.join(bpy.utils.system_resource("DATAFILES"), "studiolights", "world")
    files = sorted(f for f in os.listdir(folder) if f.endswith(".exr"))
    assert "forest.exr" in files
    offered = sys.modules[MODULE].operators.ops.hdri_operator.bundled()  # the enum's items, by name
    assert sorted(name + ".exr" for name in offered) == files
    scenes.uniform_world(scene, (0.3, 0.4, 0.5))
    log = _lighting_log()
    assert ("menu", "prt.bundled_hdri") in log
    labels = [t for kind, t in log if kind == "label"]
    assert "The World is one flat colour: turning it changes nothing: pick an HDRI above" in labels, labels
    assert bpy.ops.prt.bundled_hdri(hdri="forest") == {"FINISHED"}
    settings = scene.prt
    assert settings.light_source == "IMAGE" and os.path.samefile(bpy.path.abspath(settings.image.filepath),
                                                                  os.path.join(folder, "forest.exr"))
    assert not [t for kind, t in _lighting_log() if kind == "label" and "flat colour" in t]
    settings.light_source = "WORLD"
    scenes.world_with_hdri(scene, "city")
    assert not [t for kind, t in _lighting_log() if kind == "label" and "flat colour" in t]


class _Shading:
    type, color_type, light = "MATERIAL", "MATERIAL", "STUDIO"


class _Space:
    def __init__(self):
        self.shading = _Shading()

    def as_pointer(self):
        return id(self)


class _Area:
    def tag_redraw(self):
        pass


def test_a_bake_from_the_panel_shows_its_colours_and_undoing_it_puts_the_shading_back(scene, monkeypatch, capfd):
    """``show_colours`` (the panel's bake sets it): the 3D views switch to the PRT
    colours unlit at once, as Preview in Viewport does, and the report says so; undoing
    the bake puts each view's own shading back (headless there is no 3D view: stand-ins)."""
    viewport = sys.modules[MODULE].operators.live.viewport
    views = [(_Area(), _Space()), (_Area(), _Space())]
    monkeypatch.setattr(viewport, "views", lambda context: iter(views))
    scenes.world_with_hdri(scene, "forest")
    scenes.smooth_sphere(segments=16, rings=8)
    window = bpy.context.window_manager.windows[0]
    with bpy.context.temp_override(window=window):
        bpy.ops.ed.undo_push(message="Before the bake")
    assert bpy.ops.prt.bake("EXEC_DEFAULT", True, order=3, effects="UNSHADOWED", show_colours=True) == {"FINISHED"}
    assert all((s.shading.type, s.shading.color_type, s.shading.light) == ("SOLID", "VERTEX", "FLAT")
               for _, s in views)
    assert "Showing the PRT colours in the 3D views, unlit" in capfd.readouterr().out
    with bpy.context.temp_override(window=window):
        assert bpy.ops.ed.undo() == {"FINISHED"}
    assert not bpy.data.objects[0].data.prt.is_baked
    assert all((s.shading.type, s.shading.color_type, s.shading.light) == ("MATERIAL", "MATERIAL", "STUDIO")
               for _, s in views)
    scenes.select_only(bpy.data.objects[0])
    assert bpy.ops.prt.bake(order=3, effects="UNSHADOWED") == {"FINISHED"}  # a script's bake leaves the views
    assert all(s.shading.type == "MATERIAL" for _, s in views)
