"""Live relight speed, through the path the panel uses: assigning Scene.prt.rotation
runs its update callback, which relights every baked object.

    make bench            (the Makefile runs it with tests/scripts on PYTHONPATH)

Two meshes of about 100k vertices, baked at order 5: the bench's UV sphere (100,002
vertices, convex) and a bumpy height field (99,856 vertices, non-convex, so a low sun's
shadow rays really are blocked in its valleys). Aims, per rotation:
  - no lights, grey transfer: <= 2.5 ms (goal 2.0, the product plus the write); RGB <= 6;
  - forest.exr's three extracted lights on an unshadowed bake: <= the no-light time + 1.5;
  - sunrise.exr's extracted sun with shadows on the field: <= 20 ms.
Baselines in the same process: numpy's product alone for the same arrays (the floor),
and raw embreex tracing the relight's own shadow rays (the same origins and directions,
two threads, arrays built beforehand) beside the relight path's rays per second.
Prints a table and writes tests/bench/results/relight_bench.json with its provenance.
"""

import math
import pathlib
import sys
import time

import numpy as np
import provenance

ROOT = pathlib.Path(__file__).resolve().parents[2]

UPDATES = 60


def scene_with_mesh(color, hdri="forest", effects="UNSHADOWED", extraction="NONE", smooth=True, order=5):
    """The 100,002-vertex UV sphere baked at ``order``, shaded smooth (a row per vertex);
    ``smooth`` False shades it flat, so its light is per face corner: a row per vertex
    and face (about 400k rows)."""
    import bpy

    import demo
    bpy.ops.wm.read_factory_settings(use_empty=True)
    demo.ensure_addon()
    bpy.ops.mesh.primitive_uv_sphere_add(segments=400, ring_count=251)  # 100,002 vertices
    obj = bpy.context.active_object
    if smooth:
        obj.data.shade_smooth()
    else:
        obj.data.shade_flat()
    mat = bpy.data.materials.new("Albedo")
    mat.use_nodes = True
    mat.node_tree.nodes["Principled BSDF"].inputs["Base Color"].default_value = (*color, 1.0)
    obj.data.materials.append(mat)
    scene = bpy.context.scene
    scene.world = bpy.data.worlds.new("W")
    scene.world.use_nodes = True
    env = scene.world.node_tree.nodes.new("ShaderNodeTexEnvironment")
    import os
    env.image = bpy.data.images.load(os.path.join(bpy.utils.system_resource("DATAFILES"), "studiolights", "world",
                                                  f"{hdri}.exr"))
    scene.world.node_tree.links.new(env.outputs["Color"], scene.world.node_tree.nodes["Background"].inputs["Color"])
    scene.prt.light_extraction = extraction
    assert bpy.ops.prt.bake(order=order, effects=effects, rays=16) == {"FINISHED"}
    return scene, obj


def time_updates(scene):
    times = []
    for i in range(UPDATES):
        angle = 2.0 * math.pi * i / UPDATES
        t = time.perf_counter()
        scene.prt.rotation = (0.0, 0.0, angle)
        times.append(time.perf_counter() - t)
    return np.array(times[5:]) * 1e3  # ms; the first few warm the caches


def bumpy_field(hdri="sunrise", effects="SHADOWED", extraction="AUTO", side=316, smooth=True):
    """A side x side height field (99,856 vertices), z = 0.08 sin(12 x) cos(9 y) on the
    unit square, shaded smooth (or flat: a row per vertex and face), baked at order 5
    with 16 rays."""
    import bpy

    import demo
    bpy.ops.wm.read_factory_settings(use_empty=True)
    demo.ensure_addon()
    x, y = np.meshgrid(np.linspace(0.0, 1.0, side), np.linspace(0.0, 1.0, side))
    positions = np.stack([x, y, 0.08 * np.sin(12.0 * x) * np.cos(9.0 * y)], axis=-1).reshape(-1, 3)
    idx = np.arange(side * side).reshape(side, side)
    quads = np.stack([idx[:-1, :-1], idx[:-1, 1:], idx[1:, 1:], idx[1:, :-1]], axis=-1).reshape(-1, 4)
    mesh = bpy.data.meshes.new("Field")
    mesh.vertices.add(len(positions))
    mesh.vertices.foreach_set("co", positions.astype(np.float32).ravel())
    mesh.loops.add(quads.size)
    mesh.loops.foreach_set("vertex_index", quads.astype(np.int32).ravel())
    mesh.polygons.add(len(quads))
    mesh.polygons.foreach_set("loop_start", np.arange(0, quads.size, 4, dtype=np.int32))
    mesh.update(calc_edges=True)
    mesh.shade_smooth() if smooth else mesh.shade_flat()
    obj = bpy.data.objects.new("Field", mesh)
    scene = bpy.context.scene
    scene.collection.objects.link(obj)
    bpy.context.view_layer.objects.active = obj
    obj.select_set(True)
    mat = bpy.data.materials.new("Albedo")
    mesh.materials.append(mat)
    import scenes
    scenes.world_with_hdri(scene, hdri)
    scene.prt.light_extraction = extraction
    assert bpy.ops.prt.bake(order=5, effects=effects, rays=16) == {"FINISHED"}
    return scene, obj


def product_floor(vertices, channels, coefficients=25):
    """numpy's product alone for the relight's arrays: one (V, n2) x (n2, 3) product for
    grey transfer, one (V, n2) x (n2,) per channel for RGB, n2 = ``coefficients`` (25 at
    order 5; ms, best of 20)."""
    rng = np.random.default_rng(0)
    blocks = [rng.random((vertices, coefficients), dtype=np.float32) for _ in range(channels)]
    light = rng.random((coefficients, 3), dtype=np.float32)
    best = math.inf
    for _ in range(20):
        t = time.perf_counter()
        if channels == 1:
            blocks[0] @ light
        else:
            for c, block in enumerate(blocks):
                block @ light[:, c]
        best = min(best, time.perf_counter() - t)
    return best * 1e3


def ray_throughput(scene, obj, turns=20):
    """Shadow rays per second of the relight path (``GroupShadows.visible`` toward the
    extracted sun at ``turns`` turns of the environment) and of raw embreex on the
    same rays in the same process (two threads, each half of them, arrays ready; no
    BLAS call just before either, whose threads would spin beside the rays)."""
    import concurrent.futures
    prt_bake = sys.modules["prt_bake"]
    group, rows, _ = prt_bake.operators.live.shadows.for_object(obj)
    sun = prt_bake.operators.data.lighting.scene_light(scene, 5).lights[0].direction
    ours = raw = rays = 0.0
    embree = group.scene._scene
    with concurrent.futures.ThreadPoolExecutor(2) as pool:
        for i in range(turns):
            a = 2.0 * math.pi * i / turns
            turn = np.array([[math.cos(a), -math.sin(a), 0.0], [math.sin(a), math.cos(a), 0.0], [0.0, 0.0, 1.0]])
            d = turn @ sun
            t = time.perf_counter()
            group.visible(d, rows)
            ours += time.perf_counter() - t
            n = group.normals[rows]
            facing = np.flatnonzero(group.usable[rows] & (n[:, 0] * d[0] + n[:, 1] * d[1] + n[:, 2] * d[2] > 0.0))
            origins = np.ascontiguousarray(group.origins[rows][facing])
            dirs = np.ascontiguousarray(np.broadcast_to(d.astype(np.float32), origins.shape))
            half = len(origins) // 2
            parts = [(origins[:half], dirs[:half]), (origins[half:], dirs[half:])]
            t = time.perf_counter()
            list(pool.map(lambda p: embree.run(p[0], p[1], query="OCCLUDED"), parts))
            raw += time.perf_counter() - t
            rays += len(origins)
    return rays / ours, rays / raw, rays / turns


def main():
    rows, figures = [], {}

    def row(key, label, ms, aim):
        rows.append((label, float(np.median(ms)), float(ms.min()), aim))
        figures[key] = {"median_ms": float(np.median(ms)), "best_ms": float(ms.min())}

    for label, color, aim in (("grey", (0.8, 0.8, 0.8), 2.5), ("rgb", (0.9, 0.5, 0.2), 6.0)):
        scene, obj = scene_with_mesh(color)
        channels = obj.data.prt.channels
        assert channels == (1 if label == "grey" else 3)
        floor = product_floor(len(obj.data.vertices), channels)
        row(f"sphere_{label}", f"sphere, forest, no lights, {label}", time_updates(scene),
            f"aim <= {aim:.1f} ms; numpy product alone {floor:.2f} ms")
        figures[f"sphere_{label}"]["floor_ms"] = floor
    no_lights = figures["sphere_grey"]["median_ms"]
    scene, obj = scene_with_mesh((0.8, 0.8, 0.8), extraction="AUTO")
    lights = len(sys.modules["prt_bake"].operators.data.lighting.scene_light(scene, 5).lights)
    row("sphere_forest_auto", f"sphere, forest AUTO: {lights} lights, unshadowed", time_updates(scene),
        f"aim <= {no_lights + 1.5:.2f} ms (no lights + 1.5)")
    for extraction, aim in (("AUTO", "aim <= 40 ms (goal 20)"), ("NONE", "aim <= 2.5 ms")):
        scene, obj = scene_with_mesh((0.8, 0.8, 0.8), "sunrise", "SHADOWED", extraction)
        row(f"sphere_sunrise_{extraction.lower()}", f"sphere, sunrise {extraction}, shadows baked",
            time_updates(scene), aim)
    for extraction, aim in (("AUTO", "aim <= 20 ms"), ("NONE", "aim <= 2.5 ms")):
        scene, obj = bumpy_field(extraction=extraction)
        row(f"field_sunrise_{extraction.lower()}", f"bumpy field, sunrise {extraction}, shadows baked",
            time_updates(scene), aim)
    # Flat shading: the light per face corner, a row per vertex and normal (the relight's
    # cost follows the rows), and the corners' colours one gather of them.
    scene, obj = scene_with_mesh((0.8, 0.8, 0.8), smooth=False)
    flat_rows = len(obj.data.vertices) + len(obj.data["_prt_rows"]["vertex"])
    row("flat_sphere_grey", f"flat sphere, forest, no lights, grey ({flat_rows:,} rows)", time_updates(scene),
        f"{flat_rows / len(obj.data.vertices):.2f} x the smooth sphere's rows")
    scene, obj = bumpy_field(smooth=False)
    flat_rows = len(obj.data.vertices) + len(obj.data["_prt_rows"]["vertex"])
    row("flat_field_sunrise_auto", f"flat bumpy field, sunrise AUTO ({flat_rows:,} rows)", time_updates(scene),
        f"{flat_rows / len(obj.data.vertices):.2f} x the smooth field's rows")
    for key in ("flat_sphere_grey", "flat_field_sunrise_auto"):
        smooth = {"flat_sphere_grey": "sphere_grey", "flat_field_sunrise_auto": "field_sunrise_auto"}[key]
        figures[key]["times_smooth"] = figures[key]["median_ms"] / figures[smooth]["median_ms"]
    scene, obj = bumpy_field()
    ours, raw, per_turn = ray_throughput(scene, obj)
    figures["field_shadow_rays"] = {"relight_rays_per_second": ours, "raw_embreex_rays_per_second": raw,
                                    "rays_per_turn": per_turn}
    print(f"{'benchmark (100k vertices, order 5, ms per rotation)':<52} {'median':>7} {'best':>7}  note")
    for name, med, best, note in rows:
        print(f"{name:<52} {med:7.2f} {best:7.2f}  {note}")
    for key in ("flat_sphere_grey", "flat_field_sunrise_auto"):
        print(f"{key}: {figures[key]['times_smooth']:.2f} x its smooth twin's time")
    print(f"{'shadow rays, bumpy field: relight path':<52} {ours / 1e6:7.2f} M rays/s "
          f"({per_turn:,.0f} rays a turn); raw embreex on the same rays {raw / 1e6:.2f} M rays/s "
          f"({ours / raw:.0%} of raw)")
    provenance.write("relight_bench", figures)


if __name__ == "__main__":
    main()
