"""``bpy.ops.prt.bake(target='TEXELS')`` end to end (issue 18): a cube on a 4-vertex
floor, both texel-baked by the operator, the floor's light image against Cycles' DIFFUSE
image bake of the same UV map at 128 x 128 outside the cube's footprint; the light image
relights live, survives save and reopen, and undo takes the bake away; UV maps that
cannot hold a texel bake are refused with the mesh untouched."""

import os
import tempfile

import bpy
import numpy as np
import pytest

import scenes

TEXELS = 128


@pytest.mark.parametrize("hdri, adaptive", [("sunrise", True), ("forest", True), ("sunrise", False)])
def test_the_operators_light_image_of_a_floor_is_cycles_image_bake(scene, hdri, adaptive):
    floor, cube = scenes.cube_on_floor(scene, hdri, TEXELS)
    assert bpy.ops.prt.bake(target="TEXELS", resolution=TEXELS, order=6, rays=512, bounces=4,
                            effects="INTERREFLECTED", adaptive=adaptive) == {"FINISHED"}
    rec = floor.data.prt
    # The report says how many texels were traced and how many interpolated.
    assert ("interpolated from neighbours that agree" in rec.summary) == adaptive, rec.summary
    assert (rec.target, rec.resolution, rec.uv_map, rec.texel_count) == ("TEXELS", TEXELS, "UVMap", TEXELS ** 2)
    assert cube.data.prt.uv_map == "Lightmap" and cube.data.prt.image is not None
    assert tuple(rec.image.size) == (TEXELS, TEXELS) and rec.image.is_float
    ours = scenes.image_rgb(rec.image)
    cycles = scenes.cycles_image_bake(scene, floor, TEXELS)
    outside = scenes.outside_footprint(TEXELS)
    median, p95 = scenes.image_error(ours, cycles, outside)
    print(f"{hdri}{'' if adaptive else ', every texel traced'}: the operator's texel bake against Cycles' image "
          f"bake, median {median:.2%}, p95 {p95:.2%}")
    assert median <= 0.02 and p95 <= 0.08, (median, p95)
    shade = cycles.mean(axis=2)[outside]
    assert np.percentile(shade, 5) < 0.8 * np.median(shade)  # the scene really has shadows to get right


@pytest.fixture
def texel_baked(scene):
    floor, cube = scenes.cube_on_floor(scene, "sunrise", TEXELS)
    assert bpy.ops.prt.bake(target="TEXELS", resolution=TEXELS, order=4, rays=64, bounces=1) == {"FINISHED"}
    return floor.name, cube.name


def test_the_light_image_relights_live_and_after_reopening(texel_baked):
    floor_name, _ = texel_baked
    image = bpy.data.objects[floor_name].data.prt.image
    baked = scenes.image_rgb(image)
    bpy.context.scene.prt.rotation = (0.0, 0.0, 1.2)
    turned = scenes.image_rgb(image)
    assert np.abs(turned - baked).max() > 0.05  # the sun's shadow moved
    path = os.path.join(tempfile.mkdtemp(), "texels.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path)
    bpy.ops.wm.open_mainfile(filepath=path)
    image = bpy.data.objects[floor_name].data.prt.image
    np.testing.assert_array_equal(scenes.image_rgb(image), turned)  # packed as it was shown
    bpy.context.scene.prt.rotation = (0.0, 0.0, 0.0)
    np.testing.assert_array_equal(scenes.image_rgb(image), baked)  # the transfer and the shadows, as baked
    bpy.context.scene.prt.rotation = (0.0, 0.0, 1.2)
    np.testing.assert_array_equal(scenes.image_rgb(image), turned)


def test_the_prt_material_shows_the_light_image_through_the_lightmap_uv(texel_baked):
    for name in texel_baked:
        obj = bpy.data.objects[name]
        scenes.select_only(obj)
        assert bpy.ops.prt.material() == {"FINISHED"}
        tree = obj.material_slots[0].material.node_tree
        assert tree.nodes.active.bl_idname == "ShaderNodeTexImage"  # Solid mode's Texture colour shows it
        # Cycles reads the material at each texel through the lightmap UV map: the light
        # image itself.
        side = obj.data.prt.resolution  # the cube's, smaller than the floor's: texel density follows size
        emitted = scenes.cycles_image_bake(bpy.context.scene, obj, side, samples=1, uv_map=obj.data.prt.uv_map,
                                           kind="EMIT")
        light = scenes.image_rgb(obj.data.prt.image)
        covered = np.zeros(side * side, bool)
        covered[np.frombuffer(obj.data["_prt_texel_texel"], np.int32)] = True
        # Up to 5.2 Cycles bakes the texels whose centre a triangle holds and leaves a chart's
        # rim empty; 5.3 bakes rim texels too (the cube's 10,251 here against 9,600), its
        # sample off the triangle: the light is compared away from a chart's rim, at texels
        # whose four neighbours the bake covers as well.
        baked = emitted.max(axis=2) > 0
        covered = covered.reshape(side, side)
        assert np.count_nonzero(baked & covered) >= 0.75 * np.count_nonzero(covered)
        inner = covered.copy()
        inner[1:-1, 1:-1] &= covered[:-2, 1:-1] & covered[2:, 1:-1] & covered[1:-1, :-2] & covered[1:-1, 2:]
        inner[[0, -1], :] = inner[:, [0, -1]] = False
        covered &= baked & inner
        # Cycles jitters its bake sample within the texel, so the bilinear read moves a little.
        error = np.abs(emitted[covered] - light[covered]).max(axis=1) / np.maximum(light[covered].max(axis=1), 0.05)
        assert np.median(error) < 1e-3 and np.percentile(error, 99) < 1e-2, (np.median(error), error.max())


def test_a_vertex_bake_replaces_a_texel_bake_and_back(texel_baked):
    floor = bpy.data.objects[texel_baked[0]]
    scenes.select_only(floor)
    assert bpy.ops.prt.bake(order=3, effects="UNSHADOWED") == {"FINISHED"}
    mesh = floor.data
    assert mesh.prt.target == "VERTICES" and mesh.prt.image is None
    assert not [k for k in mesh.keys() if k.startswith("_prt_texel_")]
    assert mesh.color_attributes.get("PRT") is not None
    assert bpy.ops.prt.bake(target="TEXELS", resolution=32, order=3, effects="UNSHADOWED") == {"FINISHED"}
    assert mesh.prt.target == "TEXELS" and tuple(mesh.prt.image.size) == (32, 32)
    assert not [a.name for a in mesh.attributes if a.name.startswith("_prt_") or a.name == "PRT"]


def test_a_textures_albedo_at_each_texel_is_cycles_color_bake(scene):
    """A 4-vertex plane whose colour is an 8-bit sRGB texture of 64 x 64 random
    colours (Closest): each texel's albedo is its own pixel, as Cycles' COLOR bake finds,
    where a vertex average would give the plane four colours."""
    scenes.world_with_hdri(scene, "forest")
    bpy.ops.mesh.primitive_plane_add(size=2.0)
    plane = bpy.context.active_object
    image = bpy.data.images.new("Random", 64, 64)
    pixels = np.random.default_rng(3).random((64 * 64, 4)).astype(np.float32)
    pixels[:, 3] = 1.0  # opaque: Cycles' bake weights a colour by its alpha
    image.pixels.foreach_set(pixels.ravel())
    material = bpy.data.materials.new("Textured")
    scenes._use_nodes(material)
    texture = material.node_tree.nodes.new("ShaderNodeTexImage")
    texture.image, texture.interpolation = image, "Closest"
    nodes = material.node_tree.nodes
    nodes.remove(nodes["Principled BSDF"])  # Lambertian: its COLOR pass is its colour
    diffuse = nodes.new("ShaderNodeBsdfDiffuse")
    material.node_tree.links.new(texture.outputs["Color"], diffuse.inputs["Color"])
    material.node_tree.links.new(diffuse.outputs["BSDF"], nodes["Material Output"].inputs["Surface"])
    plane.data.materials.append(material)
    scenes.select_only(plane)
    assert bpy.ops.prt.bake(target="TEXELS", resolution=64, order=2, effects="UNSHADOWED") == {"FINISHED"}
    rec = plane.data.prt
    ours = np.frombuffer(plane.data["_prt_texel_albedo"], np.float32).reshape(-1, 3)
    texel = np.frombuffer(plane.data["_prt_texel_texel"], np.int32)
    # One sample: the COLOR pass is deterministic at a point, and from Blender 5.2 Cycles' image
    # bake spreads its later samples past the texel (at 16 samples 188 of these 4,096 texels
    # mix in a neighbour's pixel, at 64 samples 718; at 1 sample none, on every version).
    cycles = scenes.cycles_image_bake(scene, plane, 64, samples=1, color_only=True).reshape(-1, 3)
    assert rec.texel_count == 64 * 64
    np.testing.assert_allclose(ours, cycles[texel], rtol=0, atol=2e-3)
    assert np.ptp(ours, axis=0).min() > 0.5  # not four corner colours blended


def _suzanne_under_a_sun_against_cycles(scene, levels, smooth, resolution):
    """Suzanne (``levels`` subdivisions) under a Sun lamp alone, laid out by Make
    Lightmap UV and texel-baked at ``resolution``, shadows only, against Cycles' direct
    light at the texels it bakes away from a chart's edge: (median, p95) of the error
    over the mean radiance."""
    from scipy import ndimage
    scenes.uniform_world(scene, strength=0.0)
    scenes.sun_lamp(scene, (0.4, -0.5, 0.75), 3.0)
    monkey = scenes.suzanne(levels)
    (monkey.data.shade_smooth if smooth else monkey.data.shade_flat)()
    scenes.white_diffuse(monkey, (0.8, 0.8, 0.8))
    scenes.select_only(monkey)
    assert bpy.ops.prt.lightmap_uv(resolution=resolution) == {"FINISHED"}
    assert bpy.ops.prt.bake(target="TEXELS", resolution=resolution, order=3, rays=64,
                            effects="SHADOWED") == {"FINISHED"}
    ours = scenes.image_rgb(monkey.data.prt.image).mean(axis=2)
    cycles = scenes.cycles_image_bake(scene, monkey, resolution, samples=64, uv_map="Lightmap", direct_only=True)
    cycles = cycles.mean(axis=2)
    inner = ndimage.binary_erosion(cycles > 0, np.ones((3, 3)))
    error = np.abs(ours - cycles)[inner] / cycles[inner].mean()
    median, p95 = float(np.median(error)), float(np.percentile(error, 95))
    print(f"Suzanne ({len(monkey.data.polygons)} faces), {'smooth' if smooth else 'flat'}, Sun lamp, {resolution} "
          f"texels, {inner.sum()} compared: median {median:.2%}, p95 {p95:.2%}, p99 {np.percentile(error, 99):.2%}")
    return median, p95


@pytest.mark.parametrize("smooth", [False, True])
def test_an_object_of_many_charts_under_a_sun_lamp_is_cycles_image_bake(scene, smooth):
    """Suzanne (500 faces, xatlas's charts) under a Sun lamp alone, shadows only, flat
    and smooth shaded, against Cycles' direct light at the texels it bakes away from a
    chart's edge (at a rim Cycles' jittered samples leave the triangle): a flat face
    shaded with its triangle's own normal, as Cycles does; a smooth one's texels lifted
    onto the smooth surface, so they do not shadow themselves near the terminator."""
    median, p95 = _suzanne_under_a_sun_against_cycles(scene, 0, smooth, 256)
    assert median <= 0.005 and p95 <= 0.05, (median, p95)


@pytest.mark.slow
def test_make_lightmap_uvs_map_of_a_subdivided_suzanne_bakes_as_cycles_at_256(scene):
    """Suzanne subdivided once (1,968 faces), Make Lightmap UV's map at 256 texels (a
    chart per face left the charts 1 % of the map there), flat shaded under a Sun lamp:
    the texel bake against Cycles' direct light."""
    median, p95 = _suzanne_under_a_sun_against_cycles(scene, 1, False, 256)
    assert median <= 0.01 and p95 <= 0.05, (median, p95)


def test_a_floor_meeting_a_wall_neither_leaks_nor_darkens(scene):
    """A thin wall standing on a 4-vertex floor, both texel-baked, under sunrise.exr: the
    floor against Cycles outside the wall's footprint, and on both sides right at its foot
    (within three texels), where a leak would light the shadowed side."""
    scenes.world_with_hdri(scene, "sunrise")
    bpy.ops.mesh.primitive_plane_add(size=4.0)
    floor = bpy.context.active_object
    scenes.white_diffuse(floor, (0.8, 0.8, 0.8))
    bpy.ops.mesh.primitive_cube_add(size=1.0, location=(0.0, 0.0, 0.5))
    wall = bpy.context.active_object
    wall.scale = (2.0, 0.1, 1.0)
    bpy.ops.object.transform_apply(scale=True)
    scenes.white_diffuse(wall, (0.8, 0.8, 0.8))
    scenes.select_only(wall)
    assert bpy.ops.prt.lightmap_uv(resolution=256) == {"FINISHED"}
    scenes.select_only(floor, wall)
    assert bpy.ops.prt.bake(target="TEXELS", resolution=TEXELS, order=6, rays=512, bounces=4,
                            effects="INTERREFLECTED") == {"FINISHED"}
    ours = scenes.image_rgb(floor.data.prt.image)
    cycles = scenes.cycles_image_bake(scene, floor, TEXELS)
    texel = 4.0 / TEXELS
    centre = (np.arange(TEXELS) + 0.5) * texel - 2.0
    x, y = np.meshgrid(centre, centre)
    outside = (np.abs(x) > 1.0 + texel) | (np.abs(y) > 0.05 + texel)
    at_foot = outside & (np.abs(x) < 1.0) & (np.abs(y) < 0.05 + 3 * texel)
    median, p95 = scenes.image_error(ours, cycles, outside)
    near_median, _ = scenes.image_error(ours, cycles, at_foot)
    print(f"floor and wall: median {median:.2%}, p95 {p95:.2%}; at the wall's foot median {near_median:.2%}, "
          f"mean {ours[at_foot].mean():.3f} against Cycles' {cycles[at_foot].mean():.3f}")
    assert median <= 0.02 and p95 <= 0.08, (median, p95)
    assert near_median <= 0.06
    assert ours[at_foot].mean() <= 1.02 * cycles[at_foot].mean()  # no light through the wall


def _bad_uv(kind):
    """A 4 x 4 grid with a UV map unfit for texels in the way ``kind`` says."""
    bpy.ops.mesh.primitive_grid_add(x_subdivisions=4, y_subdivisions=4, size=2.0)
    obj = bpy.context.active_object
    mesh = obj.data
    if kind == "none":
        mesh.uv_layers.remove(mesh.uv_layers[0])
        return obj
    uv = np.empty(len(mesh.loops) * 2, np.float32)
    mesh.uv_layers[0].uv.foreach_get("vector", uv)
    uv = uv.reshape(-1, 2)
    if kind == "outside":
        uv = uv * 1.5
    elif kind == "overlap":
        uv = np.where(uv > 0.5, uv - 0.5, uv) * 1.8  # the quarters folded onto each other
    elif kind == "collapsed":
        uv[:] = 0.25
    mesh.uv_layers[0].uv.foreach_set("vector", uv.ravel())
    return obj


@pytest.mark.parametrize("kind, words", [("none", "no UV map"), ("outside", "outside"), ("overlap", "overlap"),
                                         ("collapsed", "area")])
def test_a_uv_map_unfit_for_texels_is_refused_and_nothing_changes(scene, kind, words):
    scenes.world_with_hdri(scene, "forest")
    obj = _bad_uv(kind)
    scenes.white_diffuse(obj, (0.5, 0.5, 0.5))
    before = (sorted(a.name for a in obj.data.attributes), sorted(obj.data.keys()), len(bpy.data.images))
    with pytest.raises(RuntimeError, match=words):
        bpy.ops.prt.bake(target="TEXELS", resolution=64, order=3, rays=16)
    assert not obj.data.prt.is_baked
    assert (sorted(a.name for a in obj.data.attributes), sorted(obj.data.keys()), len(bpy.data.images)) == before


def test_a_resolution_out_of_range_is_refused(scene):
    obj = _bad_uv("fine")
    with pytest.raises(RuntimeError, match="Resolution"):
        bpy.ops.prt.bake(target="TEXELS", resolution=4, order=3)
    assert not obj.data.prt.is_baked


def _undo():
    with bpy.context.temp_override(window=bpy.context.window_manager.windows[0]):
        assert bpy.ops.ed.undo() == {"FINISHED"}


def test_undo_takes_a_texel_bake_away(scene):
    floor_name = scenes.cube_on_floor(scene, "forest", TEXELS)[0].name
    bpy.ops.ed.undo_push(message="Before")
    assert bpy.ops.prt.bake("EXEC_DEFAULT", True, target="TEXELS", resolution=TEXELS, order=3,
                            effects="UNSHADOWED") == {"FINISHED"}
    assert bpy.data.objects[floor_name].data.prt.is_baked
    _undo()
    mesh = bpy.data.objects[floor_name].data
    assert not mesh.prt.is_baked and mesh.prt.image is None
    assert not [k for k in mesh.keys() if k.startswith("_prt_texel_")]


def test_a_group_may_mix_targets_a_sphere_per_vertex_over_a_floor_per_texel(scene):
    """target='MESH': a smooth sphere baked at its vertices and its 4-vertex floor at its
    texels, together: the floor holds the sphere's shadow and the light it bounces, as
    Cycles' image bake of the floor does, outside the sphere's footprint."""
    scenes.world_with_hdri(scene, "sunrise")
    bpy.ops.mesh.primitive_plane_add(size=4.0)
    floor = bpy.context.active_object
    scenes.white_diffuse(floor, (0.8, 0.8, 0.8))
    floor.data.prt.own_target = "TEXELS"
    sphere = scenes.smooth_sphere(segments=48, rings=24, location=(0.0, 0.0, 0.55), albedo=0.8)
    sphere.scale = (0.5, 0.5, 0.5)
    scenes.select_only(floor, sphere)
    assert bpy.ops.prt.bake(target="MESH", resolution=TEXELS, order=6, rays=512, bounces=4,
                            effects="INTERREFLECTED") == {"FINISHED"}
    assert (floor.data.prt.target, sphere.data.prt.target) == ("TEXELS", "VERTICES")
    assert "vertices and" in floor.data.prt.summary and "texels" in floor.data.prt.summary
    assert sphere.data.color_attributes.get("PRT") is not None and sphere.data.prt.image is None
    ours = scenes.image_rgb(floor.data.prt.image)
    cycles = scenes.cycles_image_bake(scene, floor, TEXELS)
    centre = (np.arange(TEXELS) + 0.5) / TEXELS * 4.0 - 2.0
    x, y = np.meshgrid(centre, centre)
    outside = np.hypot(x, y) > 0.5 + 4.0 / TEXELS
    median, p95 = scenes.image_error(ours, cycles, outside)
    print(f"sphere per vertex over a floor per texel: median {median:.2%}, p95 {p95:.2%}")
    assert median <= 0.02 and p95 <= 0.08, (median, p95)


def test_a_texel_bake_stopped_midway_leaves_nothing_made(scene):
    """What Esc does in the UI's modal bake, headless: the operator's own preparation
    (every mesh read and its UV map checked), then the bake's steps stopped after the
    first few: no array, image or attribute was made and no record changed, since the
    bake writes only once everything is computed."""
    import sys

    from installed import MODULE
    operators = sys.modules[MODULE].operators
    floor, cube = scenes.cube_on_floor(scene, "forest", TEXELS)
    before = [(sorted(o.data.keys()), sorted(a.name for a in o.data.attributes)) for o in (floor, cube)]
    images = len(bpy.data.images)
    operator_class = operators.ops.bake_operator.PRT_OT_bake

    class Modal:  # the operator's methods and settings, without Blender's operator machinery
        order, rays, bounces, effects, seed, memory_gib = 4, 256, 1, "AUTO", 0, 2.0
        use_scene_occluders = single_user = apply_modifiers = False
        target, resolution, uv_map, adaptive = "TEXELS", TEXELS, "", True
        shape_keys, frame_step, frame_start, frame_end = "EACH", 0, 0, -1
        reports: list = []

        def report(self, kind, text):
            self.reports.append(text)

    for name in ("_check_settings", "_settings", "_prepare", "_plans", "_fit", "_read", "_keyed", "_read_texels",
                 "_target_of"):
        setattr(Modal, name, getattr(operator_class, name))
    modal = Modal()
    plans, _ = modal._prepare(bpy.context)
    steps = operators.shape_bake.Chain([p.group for p in plans], modal._settings()).steps()
    for _ in range(3):
        assert next(steps) < 1.0
    steps.close()  # Esc
    assert [(sorted(o.data.keys()), sorted(a.name for a in o.data.attributes)) for o in (floor, cube)] == before
    assert len(bpy.data.images) == images and not floor.data.prt.is_baked and not cube.data.prt.is_baked


def test_a_coloured_floor_of_two_charts_is_rgb_agrees_across_its_seam_and_relights_when_turned(scene):
    """A coloured floor of two UV charts (its halves, laid apart in the lightmap) beside a
    cube: the bake is RGB (the albedo is coloured) and its image keeps the albedo's hue;
    the texels on either side of the seam between the charts agree, as the surface is
    one; turning the floor relights its image."""
    scenes.world_with_hdri(scene, "forest")
    bpy.ops.mesh.primitive_grid_add(x_subdivisions=2, y_subdivisions=1, size=4.0)  # two quads side by side
    floor = bpy.context.active_object
    scenes.white_diffuse(floor, (0.8, 0.4, 0.2))
    mesh = floor.data
    layer = mesh.uv_layers.new(name="Lightmap")
    co = np.array([mesh.vertices[v].co[:2] for v in (mesh.loops[i].vertex_index for i in range(len(mesh.loops)))])
    face_of_loop = np.repeat(np.arange(len(mesh.polygons)), [p.loop_total for p in mesh.polygons])
    face_left = np.array([np.mean([mesh.vertices[v].co.x for v in p.vertices]) < 0 for p in mesh.polygons])
    u = (co[:, 0] + 2.0) / 4.0 * 0.4 + np.where(face_left[face_of_loop], 0.05, 0.55 - 0.2)
    v = (co[:, 1] + 2.0) / 4.0 * 0.8 + 0.1
    layer.uv.foreach_set("vector", np.stack([u, v], axis=1).astype(np.float32).ravel())
    bpy.ops.mesh.primitive_cube_add(size=1.0, location=(1.0, 0.0, 0.5))  # beside the seam, on one chart
    cube = bpy.context.active_object
    scenes.white_diffuse(cube, (0.8, 0.8, 0.8))
    scenes.select_only(floor)
    assert bpy.ops.prt.bake(target="TEXELS", resolution=TEXELS, uv_map="Lightmap", order=4, rays=256, bounces=1,
                            use_scene_occluders=True) == {"FINISHED"}
    assert floor.data.prt.channels == 3
    image = scenes.image_rgb(floor.data.prt.image)
    texel = np.frombuffer(floor.data["_prt_texel_texel"], np.int32)
    rgb = image.reshape(-1, 3)[texel]
    ratio = np.median(rgb[:, 0] / rgb[:, 2])
    assert 3.0 < ratio < 5.0, ratio  # the albedo's 0.8 : 0.2, under a sky of nearly even colour
    # The seam is x = 0: the left chart's last column of texels and the right chart's first.
    centre_u = (np.arange(TEXELS) + 0.5) / TEXELS
    row = slice(int(0.3 * TEXELS), int(0.7 * TEXELS))  # away from the floor's own edges
    left_u = 0.05 + 0.2 - 0.5 / TEXELS  # u of x = 0 on the left chart, half a texel inside
    right_u = 0.35 + 0.2 + 0.5 / TEXELS
    left_col, right_col = np.argmin(np.abs(centre_u - left_u)), np.argmin(np.abs(centre_u - right_u))
    a, b = image[row, left_col].mean(axis=1), image[row, right_col].mean(axis=1)
    inner = image[row, left_col - 1].mean(axis=1)  # one texel further in: the light's own variation
    across, within = np.abs(a - b), np.abs(a - inner)
    assert np.all(a > 0) and np.all(b > 0)
    assert np.median(across) <= 2.0 * np.median(within) + 0.005 * a.mean(), (np.median(across), np.median(within))
    assert across.max() <= 0.12 * a.mean(), (across.max(), a.mean())
    floor.rotation_euler.z += 0.7  # the environment turns in the floor's frame: its image relights at once
    bpy.context.view_layer.update()
    turned = scenes.image_rgb(floor.data.prt.image)
    assert np.abs(turned - image).max() > 0.01 * image.mean()
