"""The texel engine (prt.texels with prt.bake, ahead of the texel bake operator) against
Cycles' image bake, issue 18's first scene: a cube standing on a 4-vertex floor under an
HDRI, the floor's texels at 128 x 128 against Cycles' DIFFUSE bake (direct + indirect +
colour, 256 samples, margin 0) of the same UV map and resolution, outside the cube's
footprint. A vertex bake of this floor has no shadow at all (median 15.5 %, p95 54 %
under sunrise.exr, measured in the issue).

The floor and the cube are one surface of texel receivers, so the cube's lit faces light
the floor; their lightmap is one atlas of 256 texels a side, the floor's own UV map in
its lower-left quarter (its texels then are Cycles' texels) and the cube's Lightmap Pack
beside it. The scene's light is read by the extension's lighting (its sun extracted and
shadowed per texel) and relit by prt.relight, as the live relight does.
"""

import sys
import time

import numpy as np
import pytest

import scenes
from installed import MODULE

FLOOR_TEXELS = 128  # Cycles' image and the floor's quarter of the atlas
ATLAS = 2 * FLOOR_TEXELS


def _corners(obj, uv_name):
    """World positions (P, 3), loop triangles (F, 3), and per corner the UV (F, 3, 2) and
    the normal Blender shades with (F, 3, 3), read here from the mesh itself."""
    mesh = obj.data
    mesh.calc_loop_triangles()
    count = len(mesh.loop_triangles)
    loops, verts = np.empty(count * 3, np.int64), np.empty(count * 3, np.int64)
    mesh.loop_triangles.foreach_get("loops", loops)
    mesh.loop_triangles.foreach_get("vertices", verts)
    co = np.empty(len(mesh.vertices) * 3, np.float32)
    mesh.vertices.foreach_get("co", co)
    world = np.array(obj.matrix_world)
    positions = co.reshape(-1, 3).astype(np.float64) @ world[:3, :3].T + world[:3, 3]
    uv = np.empty(len(mesh.loops) * 2, np.float32)
    mesh.uv_layers[uv_name].uv.foreach_get("vector", uv)
    normals = np.empty(len(mesh.loops) * 3, np.float32)
    mesh.corner_normals.foreach_get("vector", normals)
    loops = loops.reshape(-1, 3)
    return (positions, verts.reshape(-1, 3), uv.reshape(-1, 2).astype(np.float64)[loops],
            normals.reshape(-1, 3).astype(np.float64)[loops])


def _texel_floor(scene, floor, cube, order=6, rays=512, bounces=4):
    """(128, 128, 3) the floor's texels relit from a texel bake of floor and cube."""
    prt, ops = sys.modules[MODULE].prt, sys.modules[MODULE].operators
    fp, ft, fuv, fn = _corners(floor, "UVMap")
    cp, ct, cuv, cn = _corners(cube, "Lightmap")
    uv = np.concatenate([fuv * 0.5, cuv * 0.5 + [0.5, 0.0]])
    positions, triangles = np.concatenate([fp, cp]), np.concatenate([ft, ct + len(fp)])
    assert prt.texels.check_uv(uv, ATLAS) is None
    layout = prt.targets.group([prt.targets.TexelPart(positions, triangles, uv, np.concatenate([fn, cn]), 0.8, ATLAS)])
    group, samples = layout.group, layout.samples[0]
    start = time.perf_counter()
    baked = prt.bake.Bake(group, prt.bake.Settings(order=order, rays=rays, bounces=bounces,
                                                   effects="INTERREFLECTED")).run()
    print(f"texel bake: {len(samples.texels):,} texels x {rays} rays, {baked.effects}, "
          f"{time.perf_counter() - start:.1f} s")
    normals = np.asarray(group.normals, dtype=np.float64)
    normals /= np.linalg.norm(normals, axis=1)[:, None]
    shadows = prt.sunlight.GroupShadows(group.positions, normals, np.zeros((0, 3), np.int64), positions, triangles)
    light = ops.data.lighting.scene_light(scene, order)
    assert light.lights, "the HDRI's sun was extracted"
    directional = [prt.relight.DirectionalLight(b.direction, b.irradiance, shadows.visible(b.direction))
                   for b in light.lights]
    surface = prt.relight.Surface(np.full((len(normals), 3), 0.8), normals,
                                  prt.relight.PackedTransfer(baked.bounced.astype(np.float32)))
    radiance = prt.relight.relit_colors(baked.transfer.astype(np.float32), light.unturned, np.eye(3),
                                        lights=directional, surface=surface, light_frame=light.frame)
    x, y = samples.texels % ATLAS, samples.texels // ATLAS
    on_floor = (x < FLOOR_TEXELS) & (y < FLOOR_TEXELS)
    image = np.full((FLOOR_TEXELS, FLOOR_TEXELS, 3), np.nan)
    image[y[on_floor], x[on_floor]] = radiance[on_floor]
    return image


@pytest.mark.parametrize("hdri", ["sunrise", "forest"])
def test_a_cube_on_a_four_vertex_floor_shadows_and_lights_it_as_cycles_does(scene, hdri):
    floor, cube = scenes.cube_on_floor(scene, hdri, FLOOR_TEXELS)
    ours = _texel_floor(scene, floor, cube)
    cycles = scenes.cycles_image_bake(scene, floor, FLOOR_TEXELS)
    outside = scenes.outside_footprint(FLOOR_TEXELS)
    assert np.all(np.isfinite(ours[outside]))
    median, p95 = scenes.image_error(ours, cycles, outside)
    print(f"{hdri}: texel PRT against Cycles' image bake, median {median:.2%}, p95 {p95:.2%}")
    assert median <= 0.02 and p95 <= 0.08, (median, p95)
    shade = cycles.mean(axis=2)[outside]
    assert np.percentile(shade, 5) < 0.8 * np.median(shade)  # the scene really has shadows to get right
