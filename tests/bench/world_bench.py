"""Any World (issue 32): what a World Cycles renders costs, and what its turn costs.

    make bench            (or: PYTHONPATH=.:tests/core:tests/blender:tests/scripts:tests/bench
                           .venv/bin/python tests/bench/world_bench.py)

1. A World's render (``operators/data/world_render``: a separate Blender, the World's
   .blend written, the panorama, the sun's close-up) at the width order 6 and order 12
   call for, 16 samples, for a Sky Texture, a Light Path World and a gradient mixed with
   an HDRI; beside it, in this process, raw Cycles rendering the same equirectangular
   panorama of the same World (no process, no close-up): the ratio is what the route
   adds.
2. A turn, live (the depsgraph handler relights): the sky's sun rotation (the World
   rendered once, at rest), against today's turn of an HDRI through its Mapping, on the
   hard case, the non-convex height field of 99,856 vertices baked at order 5 with
   shadows, whose extracted sun's shadow rays really are traced. Aim: the sky's turn in
   the time an HDRI's takes.
Prints the figures and writes tests/bench/results/world_bench.json with its provenance.
"""

import math
import sys
import time

import numpy as np
import provenance

TURNS = 12


def worlds(scene):
    """{name: a function making that World in ``scene``}."""
    import test_any_world
    return {"sky": lambda: test_any_world.sky_world(scene, elevation=30.0),
            "light path": lambda: test_any_world.light_path_world(scene),
            "gradient mix": lambda: test_any_world.gradient_world(scene)}


def raw_cycles(world, width: int, samples: int) -> float:
    """Seconds raw Cycles takes, in this process, for the equirectangular panorama of
    ``world`` at ``width`` x ``width / 2`` (the render alone: no file written)."""
    import bpy
    scene = bpy.data.scenes.new("raw")
    scene.world = world
    camera = bpy.data.cameras.new("raw")
    camera.type = "PANO"
    if hasattr(camera, "panorama_type"):
        camera.panorama_type = "EQUIRECTANGULAR"
    obj = bpy.data.objects.new("raw", camera)
    obj.rotation_euler = (math.pi / 2.0, 0.0, -math.pi / 2.0)
    scene.collection.objects.link(obj)
    scene.camera = obj
    scene.render.engine = "CYCLES"
    scene.cycles.device, scene.cycles.samples = "CPU", samples
    scene.cycles.use_adaptive_sampling = scene.cycles.use_denoising = False
    scene.render.resolution_x, scene.render.resolution_y, scene.render.resolution_percentage = width, width // 2, 100
    t = time.perf_counter()
    bpy.ops.render.render(scene=scene.name)
    seconds = time.perf_counter() - t
    bpy.data.scenes.remove(scene)
    bpy.data.objects.remove(obj)
    return seconds


def renders(figures: dict) -> None:
    import bpy

    import demo
    bpy.ops.wm.read_factory_settings(use_empty=True)
    demo.ensure_addon()
    module = sys.modules["prt_bake"].operators.data
    scene = bpy.context.scene
    for name, make in worlds(scene).items():
        world = make()
        for order in (6, 12):
            width = module.lighting.render_width(order)
            ours = min(module.world_render.render(world, width, module.lighting.RENDER_SAMPLES).seconds
                       for _ in range(2))
            raw = min(raw_cycles(world, width, module.lighting.RENDER_SAMPLES) for _ in range(2))
            figures[f"{name}, order {order}"] = {"width": width, "seconds": ours, "raw_cycles_seconds": raw}
            print(f"{name}, order {order} ({width} x {width // 2}, {module.lighting.RENDER_SAMPLES} samples): "
                  f"{ours:.2f} s, raw Cycles {raw:.2f} s in this process ({ours / raw:.1f}x)")


def time_turns(set_turn) -> np.ndarray:
    """ms per turn through the live path: ``set_turn(angle)``, then the depsgraph update
    (the handler relights)."""
    import bpy
    times = []
    for i in range(TURNS):
        t = time.perf_counter()
        set_turn(0.3 + 2.0 * math.pi * i / TURNS)
        bpy.context.view_layer.update()
        times.append(time.perf_counter() - t)
    return np.array(times[2:]) * 1e3


def turns(figures: dict) -> None:
    import bpy
    import relight_bench
    import test_any_world

    scene, obj = relight_bench.bumpy_field(hdri="sunrise", effects="SHADOWED", extraction="AUTO")
    tree = scene.world.node_tree
    coordinates = tree.nodes.new("ShaderNodeTexCoord")
    mapping = tree.nodes.new("ShaderNodeMapping")
    tree.links.new(coordinates.outputs["Generated"], mapping.inputs["Vector"])
    tree.links.new(mapping.outputs["Vector"], tree.nodes["Environment Texture"].inputs["Vector"])
    rotation = mapping.inputs["Rotation"]
    hdri = time_turns(lambda angle: setattr(rotation, "default_value", (0.0, 0.0, angle)))
    test_any_world.sky_world(scene, elevation=25.0)
    sky = scene.world.node_tree.nodes["Sky Texture"]
    t = time.perf_counter()
    sky.sun_rotation = 0.1
    bpy.context.view_layer.update()  # the World rendered, once
    first = time.perf_counter() - t
    turned = time_turns(lambda angle: setattr(sky, "sun_rotation", angle))
    figures.update(hdri_turn_ms=float(np.median(hdri)), sky_turn_ms=float(np.median(turned)),
                   sky_first_s=first, vertices=len(obj.data.vertices))
    print(f"a turn on the height field ({figures['vertices']:,} vertices, order 5, shadows, the sun taken out): "
          f"sunrise.exr through its Mapping {figures['hdri_turn_ms']:.1f} ms; the Sky Texture's sun rotation "
          f"{figures['sky_turn_ms']:.1f} ms ({figures['sky_turn_ms'] / figures['hdri_turn_ms']:.2f}x; the "
          f"sky's first light, rendered, {first:.1f} s)")


def main():
    figures = {}
    renders(figures)
    turns(figures)
    provenance.write("world_bench", figures)


if __name__ == "__main__":
    sys.exit(main())
