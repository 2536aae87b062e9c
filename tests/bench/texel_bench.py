"""Texel bakes (issue 18): the live relight of a light image, the bake against Cycles'
image bake, and what a texel bake costs in memory and in the .blend.

    make bench            (or: PYTHONPATH=.:tests/core:tests/blender:tests/scripts:tests/bench
                           .venv/bin/python tests/bench/texel_bench.py)

1. Relight at 1024 x 1024 (a fully covered plane), order 5, grey: ms per turn of the
   environment through the panel's rotation (the update callback, the product, the
   gutter fill, ``foreach_set`` and the image update). Aim <= 50 ms, goal 20. Beside it,
   in the same process: numpy's product alone for the same transfer, and
   ``foreach_set`` of the image alone (the floor of this path).
2. The cube on a 4-vertex floor (the issue's scene) at 512 x 512 under sunrise.exr:
   our texel bake of floor and cube (order 6, 512 rays, up to 4 bounces; adaptive, the
   default, and with every texel traced) against Cycles' DIFFUSE image bake at the same
   resolution (CPU, 2 threads) of the floor at 256 samples (the tests' reference) and
   at 64, and of the cube at 256 (with the floor, the texels ours bakes). Aim: >= 10x.
3. The browser viewer on that plane's export: ms per turn, and ms for lightmap()
   (aim <= 2 ms per change at 1024 x 1024 in headless Chromium).
4. Memory and file size per resolution and order (grey, no bounces): the arrays kept on
   the mesh, the light image, and the .blend's growth when saved.

Prints tables and writes tests/bench/results/texel_bench.json with its provenance.
"""

import math
import os
import pathlib
import sys
import tempfile
import time

import numpy as np
import provenance

ROOT = pathlib.Path(__file__).resolve().parents[2]
TURNS = 30


def _fresh_scene(hdri="forest"):
    import bpy

    import demo
    import scenes
    bpy.ops.wm.read_factory_settings(use_empty=True)
    demo.ensure_addon()
    scene = bpy.context.scene
    scenes.world_with_hdri(scene, hdri)
    return scene


def _plane(resolution, order, effects="UNSHADOWED"):
    """A 2 x 2 plane whose UV map covers [0, 1] exactly, texel-baked at ``resolution``."""
    import bpy

    import scenes
    scene = _fresh_scene()
    scene.prt.light_extraction = "NONE"
    bpy.ops.mesh.primitive_plane_add(size=2.0)
    obj = bpy.context.active_object
    scenes.white_diffuse(obj, (0.8, 0.8, 0.8))
    start = time.perf_counter()
    assert bpy.ops.prt.bake(target="TEXELS", resolution=resolution, order=order, effects=effects) == {"FINISHED"}
    return scene, obj, time.perf_counter() - start


def relight_speed(resolution=1024, order=5):
    import bpy
    scene, obj, _ = _plane(resolution, order)
    assert obj.data.prt.texel_count == resolution * resolution
    times = []
    for i in range(TURNS):
        t = time.perf_counter()
        scene.prt.rotation = (0.0, 0.0, 2.0 * math.pi * i / TURNS)
        times.append(time.perf_counter() - t)
    times = np.array(times[3:]) * 1e3
    texels = resolution * resolution
    transfer = np.random.default_rng(0).random((order * order, texels), dtype=np.float32)
    light = np.random.default_rng(1).random(order * order, dtype=np.float32)
    product = []
    for _ in range(10):
        t = time.perf_counter()
        light @ transfer
        product.append(time.perf_counter() - t)
    image = bpy.data.images.new("bench", resolution, resolution, alpha=True, float_buffer=True)
    pixels = np.ones(texels * 4, np.float32)
    write = []
    for _ in range(10):
        t = time.perf_counter()
        image.pixels.foreach_set(pixels)
        image.update()
        write.append(time.perf_counter() - t)
    return {"median_ms": float(np.median(times)), "best_ms": float(times.min()),
            "product_ms": float(np.median(product) * 1e3), "image_write_ms": float(np.median(write) * 1e3)}


def viewer_speed(resolution=1024, order=5):
    """The browser viewer on a texel bake of a fully covered plane: ms per turn of the
    environment (the SH rotation and the uniforms: the relight itself), and ms for
    lightmap() (every texel's sum on the GPU, rendered into a float target and read
    back), in headless Chromium with SwiftShader (software WebGL on the CPU's 2 cores)."""
    import bpy

    import gltf_readers
    _plane(resolution, order)
    folder = pathlib.Path(tempfile.mkdtemp())
    path = folder / "plane.glb"
    assert bpy.ops.prt.export_gltf(filepath=str(path), include_transfer=True) == {"FINISHED"}
    bench = gltf_readers.browser_viewer({"benches": [{"file": str(path), "updates": 30}]}, folder)["benches"][0]
    turns = bench["javascript"]
    return {"turn_ms": float(np.median(turns)), "lightmap_ms": float(np.median(bench["lightmapMs"][0])),
            "file_mib": path.stat().st_size / 2**20, "user_agent": bench.get("userAgent", "")}


def bake_against_cycles(resolution=512):
    """Ours (adaptive texels, the default, and every texel traced) against Cycles' image
    bake of the floor at 256 and 64 samples and of the cube at 256: the same texels
    ours bakes in one go."""
    import bpy

    import scenes
    out = {}
    _fresh_scene("sunrise")
    scene = bpy.context.scene
    floor, cube = scenes.cube_on_floor(scene, "sunrise", resolution)
    ours = {}
    for key, adaptive in (("ours", True), ("ours_every_texel", False)):
        start = time.perf_counter()
        assert bpy.ops.prt.bake(target="TEXELS", resolution=resolution, order=6, rays=512, bounces=4,
                                adaptive=adaptive) == {"FINISHED"}
        out[f"{key}_s"] = time.perf_counter() - start
        out[f"{key}_summary"] = floor.data.prt.summary
        ours[key] = scenes.image_rgb(floor.data.prt.image), scenes.image_rgb(cube.data.prt.image)
    out["ours_texels"] = floor.data.prt.texel_count + cube.data.prt.texel_count
    out["raw_embreex_rays_per_second"], out["rays"] = _raw_rays(floor, cube, bpy.context.evaluated_depsgraph_get())
    outside = scenes.outside_footprint(resolution)
    for samples in (256, 64):
        start = time.perf_counter()
        cycles = scenes.cycles_image_bake(scene, floor, resolution, samples=samples)
        out[f"cycles_{samples}_s"] = time.perf_counter() - start
        for key, (floor_light, _) in ours.items():
            out[f"{key}_error_against_cycles_{samples}"] = scenes.image_error(floor_light, cycles, outside)
    start = time.perf_counter()
    cycles_cube = scenes.cycles_image_bake(scene, cube, resolution, samples=256, uv_map="Lightmap")
    out["cycles_cube_256_s"] = time.perf_counter() - start
    covered = cycles_cube.sum(axis=2) > 0
    for key, (_, cube_light) in ours.items():
        out[f"{key}_cube_error_against_cycles_256"] = scenes.image_error(cube_light, cycles_cube, covered)
    return out


def _raw_rays(floor, cube, depsgraph, sample=1 << 15, rays=512):
    """Raw embreex's closest hits per second on the bake's own kind of rays (``sample``
    texels of floor and cube, each with the 512 cosine-distributed directions about its
    normal; arrays built beforehand, two threads, slices as the bake cuts them), and how
    many rays the bake traced: the floor of a bake's time with these dependencies."""
    import sys

    operators = sys.modules["prt_bake"].operators
    prt = sys.modules["prt_bake"].prt
    points, normals, tris, verts, offset = [], [], [], [], 0
    for obj in (floor, cube):
        positions, triangles, p, n = operators.data.texel_io.receivers_at(obj, depsgraph, obj.matrix_world)
        verts.append(positions)
        tris.append(triangles + offset)
        offset += len(positions)
        points.append(p)
        normals.append(n)
    scene = prt.raytrace.RayScene(np.concatenate(verts), np.concatenate(tris))
    pick = np.random.default_rng(0).choice(sum(len(p) for p in points), sample, replace=False)
    p, n = np.concatenate(points)[pick], np.concatenate(normals)[pick]
    frames = prt.sampling.frames(n, prt.sampling.spin_angles(0, pick)).astype(np.float32)
    local = prt.sampling.hemisphere_set(rays).astype(np.float32)
    dirs = prt.sampling.world_directions(frames, local).reshape(-1, 3)
    origins = np.repeat(scene.origins(p, n), rays, axis=0)
    step = prt.raytrace.RAYS_PER_TASK
    slices = [slice(lo, lo + step) for lo in range(0, len(dirs), step)]
    start = time.perf_counter()
    scene.map(lambda s: scene.closest_hits(origins[s], dirs[s]), slices)
    rate = len(dirs) / (time.perf_counter() - start)
    scene.close()
    traced = (floor.data.prt.texel_count + cube.data.prt.texel_count) * rays
    return rate, traced


def storage(resolution, order):
    import bpy
    scene, obj, seconds = _plane(resolution, order)
    mesh = obj.data
    kept = sum(np.frombuffer(mesh[k], np.uint8).size for k in mesh.keys() if k.startswith("_prt_texel_"))
    folder = tempfile.mkdtemp()
    baked = os.path.join(folder, "baked.blend")
    bpy.ops.wm.save_as_mainfile(filepath=baked)
    # A plane's cosine transfer is one value repeated, which the file's compression
    # squeezes away; a real bake's transfer varies texel to texel: the worst case is
    # values no two alike.
    transfer = np.frombuffer(mesh["_prt_texel_transfer"], np.float32)
    mesh["_prt_texel_transfer"] = np.random.default_rng(0).random(transfer.size, dtype=np.float32)
    varied = os.path.join(folder, "varied.blend")
    bpy.ops.wm.save_as_mainfile(filepath=varied)
    for key in [k for k in mesh.keys() if k.startswith("_prt_texel_")]:
        del mesh[key]
    image = mesh.prt.image
    mesh.prt.image = None
    bpy.data.images.remove(image)
    bare = os.path.join(folder, "bare.blend")
    bpy.ops.wm.save_as_mainfile(filepath=bare)
    return {"bake_s": seconds, "arrays_mib": kept / 2**20, "image_mib": resolution * resolution * 16 / 2**20,
            "file_growth_mib": (os.path.getsize(baked) - os.path.getsize(bare)) / 2**20,
            "file_growth_varied_mib": (os.path.getsize(varied) - os.path.getsize(bare)) / 2**20,
            "compressed": bpy.context.preferences.filepaths.use_file_compression}


def main():
    figures = {"relight_1024_order5_grey": relight_speed()}
    r = figures["relight_1024_order5_grey"]
    print(f"relight, 1024 x 1024 texels, order 5, grey: median {r['median_ms']:.1f} ms, best {r['best_ms']:.1f} ms "
          f"per turn (aim <= 50, goal 20); numpy product alone {r['product_ms']:.1f} ms, image write alone "
          f"{r['image_write_ms']:.1f} ms")
    table = {}
    for resolution in (256, 512, 1024):
        for order in (3, 5):
            table[f"{resolution}_{order}"] = storage(resolution, order)
    figures["storage"] = table
    print(f"{'resolution':>10} {'order':>5} {'arrays MiB':>10} {'image MiB':>9} {'.blend +MiB plane':>17} "
          f"{'.blend +MiB varied':>18}")
    for key, s in table.items():
        resolution, order = key.split("_")
        print(f"{resolution:>10} {order:>5} {s['arrays_mib']:10.1f} {s['image_mib']:9.1f} "
              f"{s['file_growth_mib']:17.1f} {s['file_growth_varied_mib']:18.1f}")
    v = figures["viewer_1024_order5_grey"] = viewer_speed()
    print(f"viewer, 1024 x 1024 texels, order 5, grey ({v['file_mib']:.0f} MiB .glb): {v['turn_ms']:.2f} ms per turn "
          f"(uniforms), lightmap() {v['lightmap_ms']:.0f} ms (every texel on SwiftShader, read back)")
    c = figures["cube_on_floor_512"] = bake_against_cycles()
    same_texels = c["cycles_256_s"] + c["cycles_cube_256_s"]
    print(f"cube on floor, 512 x 512, sunrise: ours {c['ours_s']:.1f} s ({c['ours_texels']:,} texels; "
          f"{c['ours_summary']}); every texel traced {c['ours_every_texel_s']:.1f} s")
    print(f"  Cycles, the floor: 256 samples {c['cycles_256_s']:.1f} s ({c['cycles_256_s'] / c['ours_s']:.1f}x ours), "
          f"64 samples {c['cycles_64_s']:.1f} s ({c['cycles_64_s'] / c['ours_s']:.1f}x); the floor and the cube (the "
          f"texels ours bakes) at 256: {same_texels:.1f} s ({same_texels / c['ours_s']:.1f}x)")
    for key in ("ours", "ours_every_texel"):
        floor_error, cube_error = c[f"{key}_error_against_cycles_256"], c[f"{key}_cube_error_against_cycles_256"]
        print(f"  {key} against Cycles 256 (median, p95): floor {floor_error[0]:.2%}, {floor_error[1]:.2%}; "
              f"cube {cube_error[0]:.2%}, {cube_error[1]:.2%}")
    floor_s = c["rays"] / c["raw_embreex_rays_per_second"]
    print(f"  raw embreex on the bake's rays: {c['raw_embreex_rays_per_second'] / 1e6:.1f} M rays/s on 2 threads, so "
          f"every texel's {c['rays'] / 1e6:.0f} M rays take {floor_s:.1f} s at the least; 10x Cycles' 256 samples of "
          f"the floor is {c['cycles_256_s'] / 10:.1f} s")
    provenance.write("texel_bench", figures)


if __name__ == "__main__":
    sys.exit(main())
