"""The lightmap UV map a texel bake will read (issue 18): bpy.ops.prt.lightmap_uv makes
one that fits (checked by prt.texels.check_uv, which tests/core/test_texels.py holds to
exact references), as one undo step; the choice of UV map follows its rule; unfit maps
are named with what is wrong."""

import sys

import bpy
import numpy as np
import pytest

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
