"""The test models bake through ``bpy.ops.prt.bake`` at orders 2 to 8, finite.

The teapot (open, non-manifold, degenerate pole triangles), the Stanford bunny (a scan
with holes, 0.15 units across, 35,947 vertices) and fandisk (sharp creases, flat
regions), from ``tests/models`` (xz-compressed, decompressed once), imported as OBJ (no
materials: Blender's default grey 0.8). Few rays, so it stays fast; every effects mode
takes its turn over the orders. Under a uniform World of radiance 1 the colours must
equal sqrt(4 pi) times the stored coefficient 0 and lie within [0, 0.8] (energy
conservation: shadows only take light away, a bounce returns at most what was blocked).
Then a sun HDRI relights the last bake: still finite.
"""

import math
import re

import bpy
import numpy as np
import pytest

import model_files
import scenes

ORDERS = range(2, 9)
EFFECTS_BY_ORDER = ("INTERREFLECTED", "SHADOWED", "AUTO", "INTERREFLECTED", "UNSHADOWED", "SHADOWED", "INTERREFLECTED")
GREY = 0.8  # Blender's default surface, what a mesh without material bakes


def _stored_transfer(mesh, order):
    """(V, order**2) float32 from the _prt_ attributes, read here (not by the add-on); where
    the shading splits (the models' own normals), (L, order**2) at each face corner: its
    row, the vertex's attributes or the extra rows beside them (docs/conventions.md)."""
    names = sorted(a.name for a in mesh.attributes if re.fullmatch(r"_prt_\d{3}", a.name))
    assert names == [f"_prt_{j:03d}" for j in range(order * order)]
    extra = np.frombuffer(mesh["_prt_rows"]["vertex"], dtype=np.int32) if "_prt_rows" in mesh else np.zeros(0)
    out = np.empty((len(mesh.vertices) + len(extra), order * order), dtype=np.float32)
    for j, name in enumerate(names):
        attr = mesh.attributes[name]
        assert attr.data_type == "FLOAT" and attr.domain == "POINT"  # grey albedo: one channel
        column = np.empty(len(mesh.vertices), dtype=np.float32)
        attr.data.foreach_get("value", column)
        out[:, j] = np.concatenate([column, np.frombuffer(mesh["_prt_rows"][name], np.float32) if len(extra) else []])
    if mesh.attributes.get("_prt_row") is None:
        return out
    rows = np.empty(len(mesh.loops), dtype=np.int32)
    mesh.attributes["_prt_row"].data.foreach_get("value", rows)
    return out[rows]


@pytest.mark.parametrize("model", ["teapot", "stanford-bunny", "fandisk"])
def test_model_bakes_finite_at_orders_2_to_8(scene, model):
    path = model_files.path(model)
    scenes.uniform_world(scene)
    bpy.ops.wm.obj_import(filepath=str(path))
    obj = bpy.context.selected_objects[0]
    scenes.select_only(obj)
    mesh = obj.data
    assert len(mesh.materials) == 0
    for order, effects in zip(ORDERS, EFFECTS_BY_ORDER, strict=True):
        assert bpy.ops.prt.bake(order=order, rays=16, bounces=2, effects=effects) == {"FINISHED"}, (order, effects)
        transfer = _stored_transfer(mesh, order)
        colours = scenes.colors(mesh)
        where = f"{model}, order {order}, {effects} ({mesh.prt.effects})"
        assert mesh.prt.is_baked and mesh.prt.order == order and mesh.prt.vertex_count == len(mesh.vertices), where
        assert np.all(np.isfinite(transfer)) and np.all(np.isfinite(colours)), where
        np.testing.assert_allclose(colours, np.repeat(transfer[:, :1], 3, axis=1) * math.sqrt(4.0 * math.pi),
                                   rtol=1e-5, atol=1e-6, err_msg=where)
        assert colours.min() >= -1e-6 and colours.max() <= GREY + 1e-5, (where, colours.min(), colours.max())
        if effects != "UNSHADOWED":
            assert colours.mean() < GREY - 1e-3, where  # the shadows are there
    scenes.world_with_hdri(scene, "sunrise")  # sun of 34,560
    assert bpy.ops.prt.relight() == {"FINISHED"}
    lit = scenes.colors(mesh)
    assert np.all(np.isfinite(lit)) and lit.max() > 0.1, model
