"""Lightmap UV layouts compared: PRT > Make Lightmap UV (xatlas), Blender's own Smart UV
Project + Pack Islands (Fraction margin) and Lightmap Pack (a chart per face, what Make
Lightmap UV did before), each laid out for 256, 512 and 1024 texels with a 2-texel
margin, on Suzanne subdivided once and twice and the test meshes (spot, teapot, homer,
fandisk). Per layout: the share of texel centres a UV triangle holds (coverage), charts,
seams (mesh edges whose two sides part in UV), seconds, and whether the texel bake takes
it (``prt.texels.check_uv``). Then the texel bake of Suzanne (once subdivided, flat
shaded) under a Sun lamp alone at 256, on each method's map, against Cycles' direct light
at the texels it bakes away from a chart's edge (``test_texel_operator``'s comparison).

    PYTHONPATH=.:tests/core:tests/blender:tests/scripts:tests/bench \\
        .venv/bin/python tests/bench/lightmap_bench.py [--no-cycles]

Prints the tables and writes tests/bench/results/lightmap_bench.json with its provenance.
"""

import math
import sys
import time

import numpy as np
import provenance

RESOLUTIONS = (256, 512, 1024)
MARGIN = 2
MESHES = ("suzanne-1", "suzanne-2", "spot", "teapot", "homer", "fandisk")
METHODS = ("xatlas", "smart_uv", "lightmap_pack")
# Smart UV Project + Pack Islands only here: Pack Islands took 12 s and 21 s on Suzanne
# subdivided once at 256 and 512, and at 1024 had not finished after 10 minutes (CPU
# mostly idle), so the larger cases would hold the bench for hours.
SMART_UV = {("suzanne-1", 256), ("suzanne-1", 512), ("suzanne-2", 256)}


def _mesh(name):
    import bpy

    import demo
    import model_files
    bpy.ops.wm.read_factory_settings(use_empty=True)
    demo.ensure_addon()
    if name.startswith("suzanne"):
        obj = demo.make_suzanne(int(name.split("-")[1]))
    else:
        bpy.ops.wm.obj_import(filepath=str(model_files.path(name)))
        obj = bpy.context.selected_objects[0]
    for o in bpy.context.selected_objects:
        o.select_set(False)
    obj.select_set(True)
    bpy.context.view_layer.objects.active = obj
    return obj


def _blender_layout(obj, method, resolution):
    """Smart UV Project + Pack Islands, or Lightmap Pack, into a new active UV map."""
    import bpy
    layer = obj.data.uv_layers.new(name=f"Bench {method}")
    obj.data.uv_layers.active = layer
    name = layer.name  # the layer itself moves in memory in Edit Mode
    if method == "lightmap_pack":
        bpy.ops.uv.lightmap_pack(PREF_CONTEXT="ALL_FACES", PREF_PACK_IN_ONE=False, PREF_NEW_UVLAYER=False,
                                 PREF_BOX_DIV=12, PREF_MARGIN_DIV=min(1.0, 100.0 * MARGIN / resolution))
        return name
    bpy.ops.object.mode_set(mode="EDIT")
    bpy.ops.mesh.select_all(action="SELECT")
    bpy.ops.uv.smart_project(angle_limit=math.radians(66.0), island_margin=0.0, area_weight=0.0)
    bpy.ops.uv.select_all(action="SELECT")
    bpy.ops.uv.pack_islands(rotate=True, margin_method="FRACTION", margin=MARGIN / resolution)
    bpy.ops.object.mode_set(mode="OBJECT")
    return name


def _lay_out(obj, method, resolution):
    """(UV map name, seconds) of ``method``'s layout of ``obj`` for ``resolution``."""
    import bpy
    started = time.perf_counter()
    if method == "xatlas":
        assert bpy.ops.prt.lightmap_uv(resolution=resolution, margin=MARGIN) == {"FINISHED"}
        name = obj.data["_prt_lightmap"]["uv_map"]  # the operator's record of the map it made
    else:
        name = _blender_layout(obj, method, resolution)
    return name, time.perf_counter() - started


def _seams(mesh, layer) -> int:
    """Mesh edges used by two faces whose UVs differ at either end between the two sides."""
    loops = len(mesh.loops)
    vertex = np.empty(loops, np.int64)
    mesh.loops.foreach_get("vertex_index", vertex)
    start = np.empty(len(mesh.polygons), np.int64)
    total = np.empty(len(mesh.polygons), np.int64)
    mesh.polygons.foreach_get("loop_start", start)
    mesh.polygons.foreach_get("loop_total", total)
    uv = np.empty(loops * 2, np.float32)
    layer.uv.foreach_get("vector", uv)
    uv = uv.reshape(-1, 2)
    face = np.repeat(np.arange(len(start)), total)
    nxt = np.arange(loops) + 1
    nxt[start + total - 1] = start  # each face's last corner runs back to its first
    a, b = vertex, vertex[nxt]
    key = np.minimum(a, b) * (len(mesh.vertices) + 1) + np.maximum(a, b)
    order = np.argsort(key, kind="stable")
    pair = np.flatnonzero(key[order][1:] == key[order][:-1])
    first, second = order[pair], order[pair + 1]
    shared = face[first] != face[second]
    first, second = first[shared], second[shared]
    # The same edge seen from the other face runs the other way: its ends swap.
    same_dir = vertex[first] == vertex[second]
    uv_a1, uv_b1 = uv[first], uv[nxt[first]]
    uv_a2 = np.where(same_dir[:, None], uv[second], uv[nxt[second]])
    uv_b2 = np.where(same_dir[:, None], uv[nxt[second]], uv[second])
    return int(np.count_nonzero(np.any(uv_a1 != uv_a2, axis=1) | np.any(uv_b1 != uv_b2, axis=1)))


def _measure(obj, method, resolution, addon):
    lightmap = addon.operators.data.lightmap
    texels = addon.prt.texels
    name, seconds = _lay_out(obj, method, resolution)
    layer = obj.data.uv_layers[name]
    uv = lightmap.corner_uv(obj.data, layer)
    problem = texels.check_uv(uv, resolution)
    samples = texels.sample(np.clip(uv, 0.0, 1.0), resolution)
    return {"uv_map": name, "coverage": np.count_nonzero(samples.inside) / resolution ** 2,
            "charts": int(np.unique(texels.chart_labels(uv)).size), "seams": _seams(obj.data, layer),
            "seconds": seconds, "refused": problem.split(";")[0] if problem else None}


def _addon():
    import demo
    return demo.load_checkout()


def layouts():
    addon = _addon()
    rows = []
    for mesh in MESHES:
        for resolution in RESOLUTIONS:
            for method in METHODS:
                if method == "smart_uv" and (mesh, resolution) not in SMART_UV:
                    continue
                obj = _mesh(mesh)
                row = {"mesh": mesh, "faces": len(obj.data.polygons), "resolution": resolution, "method": method}
                row.update(_measure(obj, method, resolution, addon))
                rows.append(row)
                print(f"{mesh:10} {row['faces']:6} {resolution:5} {method:14} coverage {row['coverage']:6.1%} "
                      f"charts {row['charts']:6} seams {row['seams']:6} {row['seconds']:6.2f} s  "
                      f"{row['refused'] or 'taken'}", flush=True)
    return rows


def cycles_against(method, resolution=256):
    """Suzanne (once subdivided, flat) under a Sun lamp, texel-baked at ``resolution`` on
    ``method``'s map, against Cycles' direct light away from a chart's edge: (median,
    p95) of the error over the mean radiance, or the bake's refusal."""
    import bpy
    from scipy import ndimage

    import scenes
    obj = _mesh("suzanne-1")
    obj.data.shade_flat()
    scene = bpy.context.scene
    scenes.uniform_world(scene, strength=0.0)
    scenes.sun_lamp(scene, (0.4, -0.5, 0.75), 3.0)
    scenes.white_diffuse(obj, (0.8, 0.8, 0.8))
    scenes.select_only(obj)
    name, _ = _lay_out(obj, method, resolution)
    try:
        bpy.ops.prt.bake(target="TEXELS", resolution=resolution, uv_map=name, order=3, rays=64, effects="SHADOWED")
    except RuntimeError as err:
        return {"method": method, "refused": str(err).strip()[:160]}
    ours = scenes.image_rgb(obj.data.prt.image).mean(axis=2)
    cycles = scenes.cycles_image_bake(scene, obj, resolution, samples=64, uv_map=name, direct_only=True).mean(axis=2)
    inner = ndimage.binary_erosion(cycles > 0, np.ones((3, 3)))
    error = np.abs(ours - cycles)[inner] / cycles[inner].mean()
    return {"method": method, "texels": int(inner.sum()), "median": float(np.median(error)),
            "p95": float(np.percentile(error, 95))}


def main():
    figures = {"margin": MARGIN, "layouts": layouts(), "cycles": []}
    if "--no-cycles" not in sys.argv:
        for method in METHODS:
            row = cycles_against(method)
            figures["cycles"].append(row)
            print("Suzanne (1 subdivision, flat) at 256 under a Sun lamp against Cycles,", method, ":",
                  row.get("refused") or f"{row['texels']} texels, median {row['median']:.2%}, p95 {row['p95']:.2%}",
                  flush=True)
    provenance.write("lightmap_bench", figures)


if __name__ == "__main__":
    main()
