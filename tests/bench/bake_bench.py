"""Bake speed against its floor and against what artists use today.

    make bench             (all three benchmarks; the Makefile's $(SCRIPT) runs this one as
                           tests/bench/bake_bench.py [--quick] with the helpers' PYTHONPATH)

In one process, on Suzanne with 3 subdivision levels (31,658 vertices), order 5, 256 rays
(then the fixed costs on convex ico spheres: AUTO, which traces nothing there, and a bake
with 1 ray, each against the shadowed bake with 256; aim AUTO <= 0.2 of it):
  (a) our shadows-only bake (the whole operator: reading the mesh, building the BVH,
      tracing, projecting, writing) against raw embreex tracing the same rays in the same
      scene (occlusion queries only, same threads, arrays built beforehand): aim <= 1.25;
  (b) Cycles' AO bake to a colour attribute, 256 samples, adaptive sampling off, against
      our bake: aim >= 10;
  (c) each bounce (1, 2, 4) against the shadowed bake: aim <= 35% extra.
Then the engine alone on 10k, 100k and 1M-vertex height fields (one subprocess each, for
an honest peak memory): time, peak RSS, time per vertex.
Each timing is the best of a few runs (baseline and bake alike). Prints a table and
writes tests/bench/results/bake_bench.json.
"""

import argparse
import concurrent.futures
import json
import pathlib
import resource
import subprocess
import sys
import time

import numpy as np
import provenance

ROOT = pathlib.Path(__file__).resolve().parents[2]

ORDER, RAYS = 5, 256


def suzanne(levels):
    import bpy
    bpy.ops.wm.read_factory_settings(use_empty=True)
    import demo
    demo.ensure_addon()
    bpy.ops.mesh.primitive_monkey_add()
    obj = bpy.context.active_object
    mod = obj.modifiers.new("Subdivision", "SUBSURF")
    mod.levels = mod.render_levels = levels
    bpy.ops.object.modifier_apply(modifier=mod.name)
    obj.data.shade_smooth()
    world = bpy.data.worlds.new("Uniform")
    bpy.context.scene.world = world
    return obj


def timed(fn):
    t = time.perf_counter()
    out = fn()
    return time.perf_counter() - t, out


def best_of(count, fn):
    """Fastest of ``count`` runs (this kind of machine varies by +-10% run to run)."""
    runs = [fn() for _ in range(count)]
    return min(runs, key=lambda r: r[0])


def raw_embreex_seconds(obj):
    """Occlusion queries alone for the bake's own rays (built beforehand), 2 threads."""
    import bpy
    from operators_probe import geometry_of

    from prt import raytrace, sampling
    positions, normals, triangles = geometry_of(obj, bpy.context.evaluated_depsgraph_get())
    scene = raytrace.RayScene(positions, triangles)
    local = sampling.hemisphere_set(RAYS)
    frames_v = sampling.frames(normals, sampling.spin_angles(0, np.arange(len(positions))))
    dirs = sampling.world_directions(frames_v, local).reshape(-1, 3)
    origins = np.repeat(scene.origins(positions, normals), RAYS, axis=0)
    embree = scene._scene
    parts = np.array_split(np.arange(len(dirs)), 2 * max(1, len(dirs) // (1 << 18)))
    with concurrent.futures.ThreadPoolExecutor(raytrace.default_threads()) as pool:
        t = time.perf_counter()
        list(pool.map(lambda idx: embree.run(origins[idx[0]:idx[-1] + 1], dirs[idx[0]:idx[-1] + 1], query="OCCLUDED"),
                      parts))
        return time.perf_counter() - t, len(dirs)


def cycles_ao_seconds(obj, samples=256):
    import bpy
    scene = bpy.context.scene
    attr = obj.data.color_attributes.new("AO", "FLOAT_COLOR", "POINT")
    obj.data.color_attributes.active_color = attr
    scene.render.engine = "CYCLES"
    scene.cycles.device = "CPU"
    scene.cycles.samples = samples
    scene.cycles.use_adaptive_sampling = False
    scene.render.bake.target = "VERTEX_COLORS"
    seconds, _ = timed(lambda: bpy.ops.object.bake(type="AO"))
    obj.data.color_attributes.remove(attr)
    return seconds


def bake_seconds(effects, bounces=0):
    import bpy
    seconds, result = timed(lambda: bpy.ops.prt.bake(order=ORDER, rays=RAYS, bounces=bounces, effects=effects))
    assert result == {"FINISHED"}
    obj = bpy.context.active_object
    return seconds, obj.data.prt.summary


def sphere(subdivisions):
    """A smooth ico sphere under a uniform World: convex, so AUTO needs no ray. (Not a
    UV sphere: Blender makes a fine one's vertices up to 7e-6 off the radius, in float32,
    which the exact convexity test rightly calls concave, so AUTO probes it.)"""
    import bpy
    bpy.ops.wm.read_factory_settings(use_empty=True)
    import demo
    demo.ensure_addon()
    bpy.ops.mesh.primitive_ico_sphere_add(subdivisions=subdivisions)
    obj = bpy.context.active_object
    obj.data.shade_smooth()
    bpy.context.scene.world = bpy.data.worlds.new("Uniform")
    return obj


def fixed_costs():
    """The bake's fixed costs (issue 17), on convex ico spheres of 10,242, 40,962 and
    163,842 vertices: AUTO, which finds the sphere convex and traces nothing, and a shadowed
    bake with 1 ray (all of a bake but its tracing), each against a shadowed bake with
    256 rays (aim: AUTO <= 0.2 of it). Best of three each."""
    import bpy

    def bake(effects, rays):
        return best_of(3, lambda: timed(lambda: bpy.ops.prt.bake(order=ORDER, rays=rays, bounces=0,
                                                                  effects=effects)))[0]

    rows, figures = [], []
    for subdivisions in (6, 7, 8):
        verts = len(sphere(subdivisions).data.vertices)
        auto, one_ray, shadowed = bake("AUTO", RAYS), bake("SHADOWED", 1), bake("SHADOWED", RAYS)
        figures.append({"vertices": verts, "auto_seconds": auto, "one_ray_seconds": one_ray,
                        "shadowed_seconds": shadowed, "auto_over_shadowed": auto / shadowed})
        rows.append((f"sphere {verts:,} vertices: AUTO (convex, no ray)", auto,
                     f"{auto / shadowed:.2f} of the shadowed bake (aim <= 0.2)"))
        rows.append((f"sphere {verts:,} vertices: shadows, 1 ray", one_ray,
                     f"the fixed cost; {one_ray / verts * 1e6:.1f} us/vertex"))
        rows.append((f"sphere {verts:,} vertices: shadows, {RAYS} rays", shadowed, ""))
    return rows, figures


def _peak_rss_bytes() -> int:
    """This process's peak resident memory. VmHWM, not ru_maxrss: on Linux ru_maxrss
    survives exec, so a child would report its parent's peak."""
    for line in pathlib.Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) * 1024
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024


def scaling_run(count):
    """Child process: bake a wavy height field of ``count`` vertices; print JSON."""
    from prt import bake
    side = int(round(count ** 0.5))
    x, y = np.meshgrid(np.linspace(0, 1, side), np.linspace(0, 1, side))
    z = 0.08 * np.sin(12 * x) * np.cos(9 * y)
    positions = np.stack([x, y, z], axis=-1).reshape(-1, 3)
    idx = np.arange(side * side).reshape(side, side)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel()
    triangles = np.concatenate([np.stack([a, b, d], 1), np.stack([a, d, c], 1)])
    dz_dy, dz_dx = np.gradient(z, 1 / (side - 1))  # rows run along y, columns along x
    normals = np.stack([-dz_dx, -dz_dy, np.ones_like(z)], axis=-1).reshape(-1, 3)
    normals /= np.linalg.norm(normals, axis=1)[:, None]
    job = bake.Bake(bake.Group(positions, normals, triangles, 0.8), bake.Settings(order=ORDER, rays=RAYS, bounces=0,
                                                                                   effects="SHADOWED"))
    seconds, result = timed(job.run)
    peak = _peak_rss_bytes()
    print(json.dumps({"vertices": side * side, "seconds": seconds, "peak_bytes": peak,
                      "rays": result.rays_traced, "ray_seconds": result.ray_seconds}))


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="skip the 1M-vertex run")
    parser.add_argument("--scaling-child", type=int, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.scaling_child:
        return scaling_run(args.scaling_child)

    rows, figures = [], {}
    obj = suzanne(3)
    verts = len(obj.data.vertices)
    raw, rays = best_of(3, lambda: raw_embreex_seconds(obj))
    ours, summary = best_of(3, lambda: bake_seconds("SHADOWED"))
    rows.append((f"raw embreex, {rays / 1e6:.1f} M occlusion rays", raw, f"{rays / raw / 1e6:.1f} M rays/s"))
    rows.append((f"PRT bake, shadows ({verts:,} vertices)", ours, f"(a) {ours / raw:.2f} x raw embreex (aim <= 1.25)"))
    figures.update(vertices=verts, raw_seconds=raw, shadowed_seconds=ours, ratio_to_raw=ours / raw)
    auto, auto_summary = bake_seconds("AUTO", bounces=0)
    rows.append(("PRT bake, AUTO (bounces 0)", auto, "AUTO chose: " + auto_summary.split(": ", 1)[1].split(" (")[0]))
    figures["auto_seconds"] = auto
    for bounces in (1, 2, 4):
        secs, _ = best_of(2, lambda b=bounces: bake_seconds("INTERREFLECTED", b))
        extra = (secs - ours) / ours
        rows.append((f"PRT bake, shadows + {bounces} bounce(s)", secs,
                     f"(c) +{extra / bounces:.0%} per bounce (aim <= 35%)"))
        figures[f"bounces_{bounces}_seconds"] = secs
    cycles = cycles_ao_seconds(obj)
    rows.append(("Cycles AO bake, 256 samples", cycles, f"(b) {cycles / ours:.1f} x our bake (aim >= 10)"))
    figures.update(cycles_ao_seconds=cycles, cycles_over_ours=cycles / ours)

    fixed_rows, figures["fixed_costs"] = fixed_costs()
    rows += fixed_rows

    sizes = (10_000, 100_000) if args.quick else (10_000, 100_000, 1_000_000)
    scaling = []
    for count in sizes:
        out = subprocess.run([sys.executable, __file__, "--scaling-child", str(count)], capture_output=True,
                             text=True, check=True)
        run = json.loads(out.stdout.strip().splitlines()[-1])
        scaling.append(run)
        rows.append((f"engine, height field {run['vertices']:,} vertices", run["seconds"],
                     f"peak {run['peak_bytes'] / 2**20:.0f} MiB, "
                     f"{run['seconds'] / run['vertices'] * 1e6:.1f} us/vertex"))
    figures["scaling"] = scaling

    print(f"{'benchmark':<52} {'seconds':>8}  note")
    for name, secs, note in rows:
        print(f"{name:<52} {secs:8.2f}  {note}")
    provenance.write("bake_bench", figures)


if __name__ == "__main__":
    main()
