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
   rendered once, at rest), against today's turn of the same sky as an HDRI (its render
   in an Environment Texture) through a Mapping, on the hard case, the non-convex height
   field of 99,856 vertices baked at order 5 with shadows, whose extracted sun's shadow
   rays really are traced. Aim: the sky's turn in the time the HDRI's takes.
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


def _colors(obj) -> np.ndarray:
    import scenes
    return scenes.colors(obj.data).copy()


def _as_hdri(scene, pixels: np.ndarray):
    """``scene``'s World replaced by one Environment Texture of ``pixels`` (an equirect
    float image, rows from the bottom) behind a Mapping: (the Mapping's Rotation socket)."""
    import bpy

    import scenes
    height, width = pixels.shape[:2]
    image = bpy.data.images.new("sky.exr", width, height, float_buffer=True)
    image.colorspace_settings.name = "Linear Rec.709"
    rgba = np.concatenate([pixels, np.ones((height, width, 1), np.float32)], axis=2)
    image.pixels.foreach_set(rgba.ravel())
    image.pack()
    world = scenes.uniform_world(scene)
    tree = world.node_tree
    env, coordinates, mapping = (tree.nodes.new(kind) for kind in
                                 ("ShaderNodeTexEnvironment", "ShaderNodeTexCoord", "ShaderNodeMapping"))
    env.image = image
    tree.links.new(coordinates.outputs["Generated"], mapping.inputs["Vector"])
    tree.links.new(mapping.outputs["Vector"], env.inputs["Vector"])
    tree.links.new(env.outputs["Color"], tree.nodes["Background"].inputs["Color"])
    return mapping.inputs["Rotation"]


def _timed_turns(obj, set_turn) -> np.ndarray:
    before = _colors(obj)
    times = time_turns(set_turn)
    assert not np.allclose(before, _colors(obj)), "the turn relit nothing"
    return times


def turns(figures: dict) -> None:
    import bpy
    import relight_bench
    import test_any_world

    scene, obj = relight_bench.bumpy_field(hdri="sunrise", effects="SHADOWED", extraction="AUTO")
    t = time.perf_counter()
    world = test_any_world.sky_world(scene, elevation=25.0, rotation=0.0)  # the source set: relit, rendered once
    bpy.context.view_layer.update()
    first = time.perf_counter() - t
    sky = world.node_tree.nodes["Sky Texture"]
    turned = _timed_turns(obj, lambda angle: setattr(sky, "sun_rotation", angle))
    sky.sun_rotation = 0.0
    module = sys.modules["prt_bake"].operators.data
    pixels = module.world_render.render(world, module.lighting.render_width(5), module.lighting.RENDER_SAMPLES)
    rotation = _as_hdri(scene, np.array(pixels.pixels[0]))
    bpy.context.view_layer.update()
    hdri = _timed_turns(obj, lambda angle: setattr(rotation, "default_value", (0.0, 0.0, -angle)))
    figures.update(hdri_turn_ms=float(np.median(hdri)), sky_turn_ms=float(np.median(turned)),
                   sky_first_s=first, vertices=len(obj.data.vertices))
    print(f"a turn on the height field ({figures['vertices']:,} vertices, order 5, shadows, the sun taken out): "
          f"the Sky Texture's sun rotation {figures['sky_turn_ms']:.1f} ms; the same sky as an HDRI (its render "
          f"in an Environment Texture) turned by its Mapping, today's turn, {figures['hdri_turn_ms']:.1f} ms "
          f"({figures['sky_turn_ms'] / figures['hdri_turn_ms']:.2f}x); the sky's first light, rendered, {first:.1f} s")


def main():
    figures = {}
    renders(figures)
    turns(figures)
    provenance.write("world_bench", figures)


if __name__ == "__main__":
    sys.exit(main())
