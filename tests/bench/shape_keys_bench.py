"""Shape keys baked each (issue 20): ms per change of a key's value through the live
path (the slider set, the depsgraph handler relights), on the bench's 100,002-vertex UV
sphere at order 5 with four keys active (each bulging one side), under forest.exr.

    make bench            (or: PYTHONPATH=.:tests/core:tests/blender:tests/scripts:tests/bench
                           .venv/bin/python tests/bench/shape_keys_bench.py)

Aims per key change: <= 30 ms with SH light only (goal 15); <= 80 ms with an extracted
sun's shadows traced on the new shape (headless, where every change is traced at once;
in a UI session a change keeps the last shadows, traced once the keys rest, and both
are measured). Beside them, in the same process: a turn of the
environment on the same mesh (the relight's floor), the blend alone (``prt.shapes``),
and raw embreex building the new shape's ray scene and tracing the sun's shadow rays
(one per vertex facing it, arrays built beforehand, two threads). And what choosing the
shapes costs the bake: one pair of keys measured for shading each other, one key's path
turn, beside raw embreex building one ray scene of the mesh. And the sphere flat-shaded,
every shape a row per vertex and normal: a key change with SH light, and with the suns.
Prints the figures and writes tests/bench/results/shape_keys_bench.json with its provenance.
"""

import sys
import time

import lamp_bench
import numpy as np
import provenance

CHANGES = 24
KEYS = 4


def _scene(extraction, local=False, flat=False):
    """The UV sphere with ``KEYS`` keys, each bulging a side by up to 0.15 (normals
    turned under 30 degrees: one baked shape per key), baked at order 5 with shadows.
    Each key moves the hemisphere around its side (every vertex moves: the hard case),
    or with ``local`` the cap within 37 degrees of it (a tenth of the sphere each, as a
    face's keys move a part of it). ``flat``: flat-shaded, so every shape holds a row per
    vertex and face normal (light per face corner)."""
    import bpy

    import demo
    import scenes
    bpy.ops.wm.read_factory_settings(use_empty=True)
    demo.ensure_addon()
    bpy.ops.mesh.primitive_uv_sphere_add(segments=400, ring_count=251)  # 100,002 vertices
    obj = bpy.context.active_object
    obj.data.shade_flat() if flat else obj.data.shade_smooth()
    scenes.white_diffuse(obj, (0.8, 0.8, 0.8))
    scene = bpy.context.scene
    scenes.world_with_hdri(scene, "forest")
    scene.prt.light_extraction = extraction
    obj.shape_key_add(name="Basis")
    co = scenes.positions(obj.data).astype(np.float64)
    for k in range(KEYS):
        side = np.array([np.cos(k * np.pi / 2), np.sin(k * np.pi / 2), 0.0])
        along = co @ side
        reach = (np.clip((along - 0.8) / 0.2, 0.0, None) ** 2 if local else np.clip(along, 0.0, None) ** 4) * 0.15
        key = obj.shape_key_add(name=f"Bulge {k}")
        key.data.foreach_set("co", (co * (1.0 + reach[:, None])).astype(np.float32).ravel())
        key.value = 0.5
    scenes.select_only(obj)
    started = time.perf_counter()
    assert bpy.ops.prt.bake(order=5, effects="SHADOWED", rays=16) == {"FINISHED"}
    return scene, obj, time.perf_counter() - started


def time_key_changes(obj):
    """ms per change of one key's value (a different key each time, all four active)."""
    import bpy
    keys = obj.data.shape_keys.key_blocks[1:]
    times = []
    for i in range(CHANGES):
        keys[i % KEYS].value = 0.3 + 0.4 * ((i * 7) % 11) / 10
        t = time.perf_counter()
        bpy.context.view_layer.update()
        times.append(time.perf_counter() - t)
    return np.array(times[4:]) * 1e3


def time_turns(scene):
    import relight_bench
    return relight_bench.time_updates(scene)


def blend_alone(obj):
    """ms of ``prt.shapes`` alone for a change: the coefficients, the blended normals
    and edges, their frames and the blended transfer."""
    entry = sys.modules["prt_bake"].operators.live.relight._cache[obj.data.as_pointer()]
    shaped = entry.shaped
    keys = obj.data.shape_keys.key_blocks[1:]
    times = []
    for i in range(8):
        keys[0].value = 0.35 + 0.02 * i
        shaped.coefficients = None
        t = time.perf_counter()
        shaped.update(obj)
        times.append(time.perf_counter() - t)
    return float(np.median(times[2:]) * 1e3)


def raw_shadows(obj, scene):
    """Raw embreex: (ms to build the ray scene of the shape shown, ms to trace one ray
    per vertex facing the first bright light)."""
    package = sys.modules["prt_bake"]
    prt = package.prt
    positions, normals = package.operators.live.shaped.shown_surface(obj)
    group = package.operators.live.shadows.for_object(obj)[0]
    t = time.perf_counter()
    rays = prt.raytrace.RayScene(positions, group.triangles)
    build = (time.perf_counter() - t) * 1e3
    light = package.operators.data.lighting.scene_light(scene, 5).lights[0].direction
    facing = normals @ light > 0.0
    origins = rays.origins(positions[facing], normals[facing])
    dirs = np.repeat(light[None].astype(np.float32), len(origins), axis=0)
    step = prt.raytrace.RAYS_PER_TASK
    slices = [slice(lo, lo + step) for lo in range(0, len(dirs), step)]
    t = time.perf_counter()
    rays.map(lambda s: rays.occluded(origins[s], dirs[s]), slices)
    trace = (time.perf_counter() - t) * 1e3
    rays.close()
    return build, trace, int(facing.sum())


def planning(obj):
    """ms the bake spends choosing shapes for the sphere's first two keys, from their
    positions (``prt.joint.measure_pair``: the occluded sky at the basis, each key and
    both, and one cell's centre; ``prt.inbetweens.path_turn`` of one key), beside raw
    embreex building one ray scene of the mesh: the measure builds five."""
    package = sys.modules["prt_bake"]
    prt, coordinates = package.prt, package.operators.data.shape_keys.coordinates
    blocks = obj.data.shape_keys.key_blocks
    p0, pa, pb = (coordinates(b).astype(np.float64) for b in blocks[:3])
    mesh = obj.data
    mesh.calc_loop_triangles()
    triangles = np.empty(len(mesh.loop_triangles) * 3, dtype=np.int32)
    mesh.loop_triangles.foreach_get("vertices", triangles)
    triangles = triangles.reshape(-1, 3)
    probe = prt.joint.probe_vertices(np.any(pa != p0, axis=1) | np.any(pb != p0, axis=1))
    t = time.perf_counter()
    measured = prt.joint.measure_pair(p0, [pa], [pb], triangles, probe)
    pair = (time.perf_counter() - t) * 1e3
    t = time.perf_counter()
    prt.inbetweens.path_turn(p0, pa, triangles)
    path = (time.perf_counter() - t) * 1e3
    t = time.perf_counter()
    prt.raytrace.RayScene(p0, triangles).close()
    return pair, path, (time.perf_counter() - t) * 1e3, measured.shading


def main():
    figures = {}
    scene, obj, figures["bake_seconds"] = _scene("NONE")
    figures["vertices"] = len(obj.data.vertices)
    figures["shapes"] = 1 + KEYS
    figures["sh_key_change_ms"] = float(np.median(time_key_changes(obj)))
    figures["sh_blend_alone_ms"] = blend_alone(obj)
    figures["sh_turn_ms"] = float(np.median(time_turns(scene)))
    figures["pair_measure_ms"], figures["path_turn_ms"], figures["raw_scene_ms"], figures["pair_shading"] = \
        planning(obj)
    scene, obj, _ = _scene("AUTO")
    figures["sun_key_change_ms"] = float(np.median(time_key_changes(obj)))
    figures["sun_first_answer_ms"], figures["sun_at_rest_ms"] = lamp_bench.progressive(
        lambda: time_key_changes(obj))
    figures["sun_turn_ms"] = float(np.median(time_turns(scene)))
    figures["raw_build_ms"], figures["raw_trace_ms"], figures["sun_rays"] = raw_shadows(obj, scene)
    scene, obj, _ = _scene("AUTO", local=True)
    figures["local_sun_key_change_ms"] = float(np.median(time_key_changes(obj)))
    moving = sys.modules["prt_bake"].operators.live.relight._cache[obj.data.as_pointer()]._shaped_group.scene.moving
    figures["local_moving_triangles"] = len(moving.triangles)
    scene, obj, _ = _scene("NONE", flat=True)
    figures["flat_sh_key_change_ms"] = float(np.median(time_key_changes(obj)))
    figures["flat_rows"] = sys.modules["prt_bake"].operators.live.relight._cache[obj.data.as_pointer()].split.rows
    scene, obj, _ = _scene("AUTO", flat=True)
    figures["flat_sun_key_change_ms"] = float(np.median(time_key_changes(obj)))
    print(f"shape keys, {figures['vertices']:,} vertices, order 5, {KEYS} keys active ({figures['shapes']} shapes "
          f"baked in {figures['bake_seconds']:.1f} s): a key change relights in {figures['sh_key_change_ms']:.1f} ms "
          f"with SH light only (aim <= 30, goal 15; the blend alone {figures['sh_blend_alone_ms']:.1f} ms, a turn of "
          f"the environment {figures['sh_turn_ms']:.1f} ms), {figures['sun_key_change_ms']:.1f} ms with forest.exr's "
          f"extracted suns traced on the new shape (aim <= 80), in a UI session {figures['sun_first_answer_ms']:.1f} "
          f"ms with the shadows of the shape last at rest and {figures['sun_at_rest_ms']:.1f} ms once the keys rest "
          f"(raw embreex builds the new shape's ray scene in "
          f"{figures['raw_build_ms']:.1f} ms and traces one sun's {figures['sun_rays']:,} rays in "
          f"{figures['raw_trace_ms']:.1f} ms; a turn {figures['sun_turn_ms']:.1f} ms); with keys that each move a "
          f"tenth of the sphere, {figures['local_sun_key_change_ms']:.1f} ms with the suns (the still triangles' "
          f"scene kept, {figures['local_moving_triangles']:,} moving ones built anew). Choosing the shapes: "
          f"{figures['pair_measure_ms']:.0f} ms to measure whether two keys shade each other (they miss "
          f"{figures['pair_shading']:.1%} of the sky: not baked together), {figures['path_turn_ms']:.0f} ms for a "
          f"key's path turn; raw embreex builds one ray scene of the mesh in {figures['raw_scene_ms']:.0f} ms. "
          f"Flat-shaded (light per face corner, {figures['flat_rows']:,} rows): a key change relights in "
          f"{figures['flat_sh_key_change_ms']:.1f} ms with SH light only, {figures['flat_sun_key_change_ms']:.1f} ms "
          "with the suns")
    provenance.write("shape_keys_bench", figures)


if __name__ == "__main__":
    sys.exit(main())
