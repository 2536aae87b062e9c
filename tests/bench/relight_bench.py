"""Live relight speed, through the path the panel uses: assigning Scene.prt.rotation
runs its update callback, which relights every baked object.

    make bench            (the Makefile runs it with tests/scripts on PYTHONPATH)

A 100k-vertex mesh baked at order 5, with grey (1-channel) and coloured (RGB) transfer.
Aims (issue 4): <= 3 ms per update with scalar transfer, <= 6 ms with RGB. Baseline in
the same process: numpy's matrix product alone for the same arrays (the floor).
Then the same mesh baked with shadows under sunrise.exr (issue 11): each rotation turns
the extracted sun, so its shadows are traced again (one ray per vertex facing it): aim
<= 40 ms (20 ms the goal); with light_extraction NONE the path stays within 3 ms.
Prints a table and writes tests/bench/results/relight_bench.json.
"""

import json
import math
import pathlib
import sys
import time

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[2]

UPDATES = 60


def scene_with_mesh(color, hdri="forest", effects="UNSHADOWED", extraction="NONE", smooth=False):
    """The 100,002-vertex UV sphere baked at order 5; ``smooth`` shades it smooth, so a
    glTF export keeps one vertex per vertex (flat faces split every corner)."""
    import bpy

    import demo
    bpy.ops.wm.read_factory_settings(use_empty=True)
    demo.ensure_addon()
    bpy.ops.mesh.primitive_uv_sphere_add(segments=400, ring_count=251)  # 100,002 vertices
    obj = bpy.context.active_object
    if smooth:
        obj.data.shade_smooth()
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
    assert bpy.ops.prt.bake(order=5, effects=effects, rays=16) == {"FINISHED"}
    return scene, obj


def time_updates(scene):
    times = []
    for i in range(UPDATES):
        angle = 2.0 * math.pi * i / UPDATES
        t = time.perf_counter()
        scene.prt.rotation = (0.0, 0.0, angle)
        times.append(time.perf_counter() - t)
    return np.array(times[5:]) * 1e3  # ms; the first few warm the caches


def main():
    rows, figures = [], {}
    for label, color, aim in (("scalar", (0.8, 0.8, 0.8), 3.0), ("rgb", (0.9, 0.5, 0.2), 6.0)):
        scene, obj = scene_with_mesh(color)
        assert obj.data.prt.channels == (1 if label == "scalar" else 3)
        ms = time_updates(scene)
        channels = 1 if label == "scalar" else 3
        transfer = np.ones((len(obj.data.vertices), 25 * channels), np.float32)
        light = np.ones((25 * channels, 3), np.float32)
        t = time.perf_counter()
        for _ in range(20):
            transfer @ light  # the one product a relight cannot avoid
        floor = (time.perf_counter() - t) / 20 * 1e3
        rows.append((f"relight 100k vertices, order 5, {label} transfer", float(np.median(ms)), float(ms.min()),
                     f"aim <= {aim:.0f} ms; numpy product alone {floor:.2f} ms"))
        figures[label] = {"median_ms": float(np.median(ms)), "best_ms": float(ms.min()), "floor_ms": floor}
    for extraction, aim in (("AUTO", "aim <= 40 ms (goal 20 ms)"), ("NONE", "aim <= 3 ms")):
        scene, obj = scene_with_mesh((0.8, 0.8, 0.8), "sunrise", "SHADOWED", extraction)
        lights = len(sys.modules["prt_bake"].operators.lighting.scene_light(scene, 5).lights)
        ms = time_updates(scene)
        label = f"relight 100k, shadows, sunrise, {lights} light(s), extraction {extraction}"
        rows.append((label, float(np.median(ms)), float(ms.min()), aim))
        figures[f"sunrise_{extraction.lower()}"] = {"median_ms": float(np.median(ms)), "best_ms": float(ms.min()),
                                                    "lights": lights}
    print(f"{'benchmark':<64} {'median ms':>9} {'best ms':>8}  note")
    for name, med, best, note in rows:
        print(f"{name:<64} {med:9.2f} {best:8.2f}  {note}")
    out = ROOT / "tests" / "bench" / "results"
    out.mkdir(parents=True, exist_ok=True)
    (out / "relight_bench.json").write_text(json.dumps(figures, indent=1))


if __name__ == "__main__":
    main()
