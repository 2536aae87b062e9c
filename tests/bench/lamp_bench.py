"""Lamps near the object (issue 19): ms per change of a lamp through the live path (the
lamp moved, the depsgraph handler relights), on the bench's 100,002-vertex UV sphere
baked at order 5 with shadows, under a black World.

    make bench            (or: PYTHONPATH=.:tests/core:tests/blender:tests/scripts:tests/bench
                           .venv/bin/python tests/bench/lamp_bench.py)

Aims per change: a Point lamp of radius 0 <= 40 ms (aim 20); an Area lamp <= 60 ms for
the first answer (a UI session: the lamp as a point at its centre), full quality <= 300 ms
(the relight once it rests). Also: 24 Point lamps, 16 of them through probes, one moved.
Beside them, in the same process: the relight with no lamp (the floor this adds to) and
raw embreex tracing the Point lamp's shadow rays (one per vertex facing it; arrays built
beforehand, two threads).
Prints the figures and writes tests/bench/results/lamp_bench.json with its provenance.
"""

import sys
import time

import numpy as np
import provenance

MOVES = 20


def _scene():

    import relight_bench

    import scenes
    scene, obj = relight_bench.scene_with_mesh((0.8, 0.8, 0.8), effects="SHADOWED")
    scenes.uniform_world(scene, strength=0.0)
    return scene, obj


def time_moves(lamp):
    """ms per move of ``lamp`` (each to a new place, the relight included)."""
    import bpy
    times = []
    for i in range(MOVES):
        lamp.location = (2.0 + 0.05 * i, -1.5, 1.0 + 0.03 * i)
        t = time.perf_counter()
        bpy.context.view_layer.update()
        times.append(time.perf_counter() - t)
    return np.array(times[2:]) * 1e3


def progressive(timed):
    """(median ms of ``timed()``'s changes (an array of ms) with a first answer, as in a
    UI session; ms of the full-quality relight once they rest). Shared by the benches
    of what the viewport answers first: lamps moved, shape keys changed."""
    live = sys.modules["prt_bake"].operators.live.relight
    live._progressive, plain = (lambda: True), live._progressive
    try:
        first = float(np.median(timed()))
        live._rough["since"] -= live.REST_SECONDS
        t = time.perf_counter()
        live.lamps_at_rest()
        rest = (time.perf_counter() - t) * 1e3
    finally:
        live._progressive = plain
        import bpy
        if bpy.app.timers.is_registered(live.lamps_at_rest):
            bpy.app.timers.unregister(live.lamps_at_rest)
    return first, rest


def two_dozen(scene):
    """24 Point lamps of radius 0 around the sphere, 2.5 to 4.8 m from its centre (at the
    defaults the 8 nearest exact, the rest through probes): (nearest, farthest)."""
    import scenes
    rng = np.random.default_rng(24)
    directions = rng.normal(size=(24, 3))
    found = [scenes.lamp(scene, "POINT", tuple(d / np.linalg.norm(d) * (2.5 + 0.1 * k)), energy=20.0,
                         shadow_soft_size=0.0) for k, d in enumerate(directions)]
    return found[0], found[-1]


def time_turns(lamp):
    """ms per move of ``lamp`` around the sphere's centre at its own distance."""
    import bpy
    from mathutils import Matrix
    times = []
    for _ in range(MOVES):
        lamp.location = Matrix.Rotation(0.02, 3, "Z") @ lamp.location
        t = time.perf_counter()
        bpy.context.view_layer.update()
        times.append(time.perf_counter() - t)
    return np.array(times[2:]) * 1e3


def raw_rays(obj, lamp):
    """Raw embreex's occlusion rays per second on the Point lamp's own shadow rays."""
    prt = sys.modules["prt_bake"].prt
    group, rows, _ = sys.modules["prt_bake"].operators.live.shadows.for_object(obj, lamps=True)
    p, n = group.positions[rows], group.normals[rows]
    to_lamp = np.array(lamp.matrix_world.translation) - p
    facing = np.einsum("ij,ij->i", to_lamp, n) > 0
    origins = group.origins[rows][facing]
    ends = group.scene.normalise(np.repeat(np.array(lamp.matrix_world.translation)[None], facing.sum(), 0))
    dirs = (ends - origins).astype(np.float32)
    reach = np.linalg.norm(dirs, axis=1).astype(np.float32)
    dirs /= reach[:, None]
    step = prt.raytrace.RAYS_PER_TASK
    slices = [slice(lo, lo + step) for lo in range(0, len(dirs), step)]
    t = time.perf_counter()
    group.scene.map(lambda s: group.scene.occluded(origins[s], dirs[s], reach[s]), slices)
    return len(dirs) / (time.perf_counter() - t), len(dirs)


def main():
    import bpy
    figures = {}
    scene, obj = _scene()
    import relight_bench
    figures["no_lamp_ms"] = float(np.median(relight_bench.time_updates(scene)))
    import scenes
    point = scenes.lamp(scene, "POINT", (2.0, -1.5, 1.0), energy=100.0, shadow_soft_size=0.0)
    figures["point_ms"] = float(np.median(time_moves(point)))
    figures["raw_rays_per_second"], figures["point_rays"] = raw_rays(obj, point)
    bpy.data.objects.remove(point)
    area = scenes.lamp(scene, "AREA", (2.0, -1.5, 1.0), energy=100.0, size=0.5)
    figures["area_ms"] = float(np.median(time_moves(area)))
    figures["area_first_ms"], figures["area_rest_ms"] = progressive(lambda: time_moves(area))
    bpy.data.objects.remove(area)
    nearest, farthest = two_dozen(scene)
    figures["many_exact_moved_ms"] = float(np.median(time_turns(nearest)))
    figures["many_probed_moved_ms"] = float(np.median(time_turns(farthest)))
    figures["vertices"] = len(obj.data.vertices)
    raw_ms = figures["point_rays"] / figures["raw_rays_per_second"] * 1e3
    print(f"lamps, {figures['vertices']:,} vertices, order 5, shadows: no lamp {figures['no_lamp_ms']:.1f} ms per "
          f"change; a Point lamp of radius 0 moved {figures['point_ms']:.1f} ms (aim <= 40, goal 20; its "
          f"{figures['point_rays']:,} shadow rays take {raw_ms:.1f} ms in raw embreex); an Area lamp moved "
          f"{figures['area_ms']:.1f} ms at full quality (aim <= 300), in a UI session "
          f"{figures['area_first_ms']:.1f} ms for the first answer (aim <= 60) and {figures['area_rest_ms']:.1f} ms "
          f"for full quality once it rests; 24 Point lamps (8 exact, 16 through probes): an exact one moved "
          f"{figures['many_exact_moved_ms']:.1f} ms, a probed one {figures['many_probed_moved_ms']:.1f} ms")
    provenance.write("lamp_bench", figures)


if __name__ == "__main__":
    sys.exit(main())
