"""The lightmap UV map a texel bake will read: bpy.ops.prt.lightmap_uv makes one that
fits (checked by prt.texels.check_uv, which tests/core/test_texels.py holds to exact
references), as one undo step, covering a stated share of the map on Suzanne subdivided
and made (never refused) on the test meshes at 256, 512 and 1024 texels; a map the user
made is never replaced; a map made for one resolution is taken at another where a texel
still parts its charts, else refused naming the fix; texel density follows each
object's size; the choice of UV map follows its rule; unfit maps are named with what is
wrong."""

import sys

import bpy
import numpy as np
import pytest

import model_files
import scenes
from installed import MODULE


def _lightmap():
    return sys.modules[MODULE].operators.data.lightmap


def _undo():
    with bpy.context.temp_override(window=bpy.context.window_manager.windows[0]):
        assert bpy.ops.ed.undo() == {"FINISHED"}


@pytest.mark.parametrize("add", [bpy.ops.mesh.primitive_cube_add, bpy.ops.mesh.primitive_monkey_add])
def test_make_lightmap_uv_fits_keeps_the_active_map_and_undoes(scene, add):
    add()
    name = bpy.context.active_object.name
    bpy.ops.ed.undo_push(message="Before")
    assert bpy.ops.prt.lightmap_uv("EXEC_DEFAULT", True, resolution=512) == {"FINISHED"}
    mesh = bpy.data.objects[name].data
    assert [l.name for l in mesh.uv_layers] == ["UVMap", "Lightmap"]
    assert mesh.uv_layers.active.name == "UVMap" and mesh.uv_layers["UVMap"].active_render
    assert _lightmap().problem(mesh, mesh.uv_layers["Lightmap"], 512) is None
    uv = _lightmap().corner_uv(mesh, mesh.uv_layers["Lightmap"])
    assert uv.min() >= 0.0 and uv.max() <= 1.0 and np.ptp(uv) > 0.5  # laid out over the square
    assert bpy.ops.prt.lightmap_uv("EXEC_DEFAULT", True, resolution=512) == {"FINISHED"}  # replaced, not added
    assert [l.name for l in mesh.uv_layers] == ["UVMap", "Lightmap"]
    _undo()
    _undo()
    assert [l.name for l in bpy.data.objects[name].data.uv_layers] == ["UVMap"]


def test_the_uv_map_chosen(scene):
    bpy.ops.mesh.primitive_plane_add()
    mesh = bpy.context.active_object.data
    choose = _lightmap().choose
    assert choose(mesh)[0].name == "UVMap" and "only" in choose(mesh)[1]
    mesh.uv_layers.new(name="Detail")
    assert choose(mesh)[0].name == "Detail" and "second" in choose(mesh)[1]
    mesh.uv_layers.new(name="UVMap_Lightmap")
    assert choose(mesh)[0].name == "UVMap_Lightmap" and "named for lightmaps" in choose(mesh)[1]
    assert choose(mesh, "UVMap")[0].name == "UVMap"
    with pytest.raises(_lightmap().LightmapError, match="no UV map 'Nope'"):
        choose(mesh, "Nope")
    while len(mesh.uv_layers):
        mesh.uv_layers.remove(mesh.uv_layers[0])
    with pytest.raises(_lightmap().LightmapError, match="has no UV map; make one"):
        choose(mesh)


@pytest.mark.parametrize("how, words", [("stacked", "overlaps itself"), ("doubled", "outside [0, 1]"),
                                        ("collapsed", "no area")])
def test_unfit_uv_maps_are_named(scene, how, words):
    bpy.ops.mesh.primitive_cube_add()
    mesh = bpy.context.active_object.data
    layer = mesh.uv_layers["UVMap"]
    uv = np.empty(len(mesh.loops) * 2, dtype=np.float32)
    layer.uv.foreach_get("vector", uv)
    uv = uv.reshape(-1, 2)
    if how == "stacked":  # every face on the whole square, as Reset unwraps
        uv[:] = np.tile([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]], (len(mesh.polygons), 1))
    elif how == "doubled":
        uv *= 2.0
    else:
        uv[:] = 0.5
    layer.uv.foreach_set("vector", uv.ravel())
    message = _lightmap().problem(mesh, layer, 256)
    assert message is not None and words in message and "Cube's UV map 'UVMap'" in message


def test_lightmap_uv_needs_object_mode_and_a_mesh(scene):
    assert not bpy.ops.prt.lightmap_uv.poll()
    bpy.ops.mesh.primitive_cube_add()
    assert bpy.ops.prt.lightmap_uv.poll()


# Measured (tests/bench/lightmap_bench.py): 46.8 %, 54.8 %, 56.7 %; a chart per face with a
# 3-texel margin covered 1.0 %, 22.2 %, 57.0 %.
@pytest.mark.parametrize("resolution, share", [(256, 0.44), (512, 0.52), (1024, 0.54)])
def test_suzanne_subdivided_once_is_covered_at_least_a_stated_share(scene, resolution, share):
    """The share of texel centres a UV triangle holds, on Suzanne subdivided once (1,968
    faces, quads: each a polygon whose corners xatlas's triangles must agree on)."""
    obj = scenes.suzanne(1)
    assert bpy.ops.prt.lightmap_uv(resolution=resolution) == {"FINISHED"}
    texels = sys.modules[MODULE].prt.texels
    uv = _lightmap().corner_uv(obj.data, obj.data.uv_layers["Lightmap"])
    assert texels.check_uv(uv, resolution) is None
    covered = np.count_nonzero(texels.sample(uv, resolution).inside) / resolution ** 2
    print(f"Suzanne, 1,968 faces, at {resolution}: {covered:.1%} of the texel centres covered")
    assert covered >= share, covered


@pytest.mark.parametrize("resolution", [256, 512, 1024])
@pytest.mark.parametrize("name", ["spot", "teapot", "homer", "fandisk"])
def test_the_test_meshes_get_a_map_at_each_resolution(scene, name, resolution):
    bpy.ops.wm.obj_import(filepath=str(model_files.path(name)))
    obj = bpy.context.selected_objects[0]
    scenes.select_only(obj)
    assert bpy.ops.prt.lightmap_uv(resolution=resolution) == {"FINISHED"}
    made = _lightmap().record(obj.data)
    assert made["resolution"] == resolution and made["margin"] == 2
    assert _lightmap().problem(obj.data, obj.data.uv_layers[made["uv_map"]], resolution) is None


def _uv(layer):
    uv = np.empty(len(layer.uv) * 2, np.float32)
    layer.uv.foreach_get("vector", uv)
    return uv


def test_a_map_the_user_made_is_never_replaced(scene):
    """A 'Lightmap' of the user's stays as it was (the new map is 'Lightmap.001', the
    one a bake then takes); the operator's own map is replaced on the next run, unless
    the user edited it since; each run one undo step."""
    bpy.ops.mesh.primitive_monkey_add()
    obj = bpy.context.active_object
    mesh = obj.data
    mine = mesh.uv_layers.new(name="Lightmap")
    before = _uv(mine)
    bpy.ops.ed.undo_push(message="Before")
    assert bpy.ops.prt.lightmap_uv("EXEC_DEFAULT", True, resolution=256) == {"FINISHED"}
    mesh = bpy.data.objects[obj.name].data
    assert [l.name for l in mesh.uv_layers] == ["UVMap", "Lightmap", "Lightmap.001"]
    np.testing.assert_array_equal(_uv(mesh.uv_layers["Lightmap"]), before)
    assert _lightmap().choose(mesh)[0].name == "Lightmap.001"
    assert bpy.ops.prt.lightmap_uv("EXEC_DEFAULT", True, resolution=512) == {"FINISHED"}  # its own: replaced
    mesh = bpy.data.objects[obj.name].data
    assert [l.name for l in mesh.uv_layers] == ["UVMap", "Lightmap", "Lightmap.001"]
    assert _lightmap().record(mesh)["resolution"] == 512
    _undo()
    mesh = bpy.data.objects[obj.name].data
    assert _lightmap().record(mesh)["resolution"] == 256  # one step back: the first run's map
    edited = _uv(mesh.uv_layers["Lightmap.001"]) * 0.5
    mesh.uv_layers["Lightmap.001"].uv.foreach_set("vector", edited)
    assert bpy.ops.prt.lightmap_uv("EXEC_DEFAULT", True, resolution=256) == {"FINISHED"}  # edited: kept
    mesh = bpy.data.objects[obj.name].data
    assert [l.name for l in mesh.uv_layers] == ["UVMap", "Lightmap", "Lightmap.001", "Lightmap.002"]
    np.testing.assert_array_equal(_uv(mesh.uv_layers["Lightmap.001"]), edited)
    _undo()
    assert [l.name for l in bpy.data.objects[obj.name].data.uv_layers] == ["UVMap", "Lightmap", "Lightmap.001"]


def test_a_map_made_for_one_resolution_is_taken_or_refused_naming_the_fix_at_another(scene):
    """Made for 512 (2 texels between charts): baked at 1024 the charts are 4 texels
    apart, taken; at 128 half a texel, refused with the operator and resolution that fix
    it, and that fix works."""
    scenes.uniform_world(scene)
    obj = scenes.suzanne(1)
    assert bpy.ops.prt.lightmap_uv(resolution=512) == {"FINISHED"}
    assert bpy.ops.prt.bake(target="TEXELS", resolution=1024, order=2, effects="UNSHADOWED") == {"FINISHED"}
    assert obj.data.prt.resolution == 1024
    with pytest.raises(RuntimeError) as refused:
        bpy.ops.prt.bake(target="TEXELS", resolution=128, order=2, effects="UNSHADOWED")
    said = str(refused.value)
    assert "closer than one texel at 128 x 128" in said and "laid out for 512 texels" in said, said
    assert "PRT > Make Lightmap UV at Resolution 128" in said, said
    assert bpy.ops.prt.lightmap_uv(resolution=128) == {"FINISHED"}
    assert bpy.ops.prt.bake(target="TEXELS", resolution=128, order=2, effects="UNSHADOWED") == {"FINISHED"}
    assert obj.data.prt.resolution == 128


def test_texel_density_follows_each_objects_size(scene):
    """A 4 x 4 floor and a unit cube laid out and baked together at 128: the floor, the
    larger, gets 128 texels a side, the cube 128 x sqrt(6 / 16) rounded up to 8: 80, in
    its map's layout and its bake alike."""
    scenes.uniform_world(scene)
    bpy.ops.mesh.primitive_plane_add(size=4.0)
    floor = bpy.context.active_object
    bpy.ops.mesh.primitive_cube_add(size=1.0, location=(0.0, 0.0, 0.5))
    cube = bpy.context.active_object
    scenes.select_only(floor, cube)
    assert bpy.ops.prt.lightmap_uv(resolution=128) == {"FINISHED"}
    assert (_lightmap().record(floor.data)["resolution"], _lightmap().record(cube.data)["resolution"]) == (128, 80)
    assert bpy.ops.prt.bake(target="TEXELS", resolution=128, order=2, effects="UNSHADOWED") == {"FINISHED"}
    assert (floor.data.prt.resolution, cube.data.prt.resolution) == (128, 80)
