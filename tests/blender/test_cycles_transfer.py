"""Ground truth for shadows and interreflections: PRT against Cycles' diffuse bake.

A World whose radiance is c + sum_i w_i ((1 + d_i . w) / 2)^p is positive and exactly
band-limited to order p + 1, so a bake of that order has no truncation error: PRT and
Cycles must agree up to noise. Cycles sees the World as math nodes on the view direction;
PRT sees an equirect image of the same function (its Image source). Suzanne, one
subdivision level, turned; 1024 rays against 1024 Cycles samples. Per-vertex error over
the mean radiance: median <= 2 %, 95th percentile <= 6 %.
"""

import bpy
import numpy as np

import scenes

POWER = 4
ORDER = POWER + 1
ROTATION = (0.5, -0.3, 0.8)


def _world(scene):
    band = scenes.BandLimitedWorld(constant=0.15, weights=[1.2, 0.7, 0.4],
                                   directions=[[0.3, -0.5, 0.8], [-0.7, 0.2, 0.3], [0.1, 0.9, -0.4]], power=POWER)
    band.world(scene)
    scene.prt.light_source = "IMAGE"
    scene.prt.image = band.image()
    return band


def _compare(prt, reference, label):
    err = scenes.relative_error(prt, reference)
    median, p95 = float(np.median(err)), float(np.percentile(err, 95))
    print(f"{label}: median {median:.4f}  p95 {p95:.4f}  mean PRT {prt.mean():.4f}  Cycles {reference.mean():.4f}")
    assert median <= 0.02 and p95 <= 0.06, (label, median, p95)


def test_shadowed_matches_cycles_direct(scene):
    _world(scene)
    obj = scenes.suzanne(levels=1, rotation=ROTATION, albedo=1.0)
    scenes.select_only(obj)
    assert bpy.ops.prt.bake(order=ORDER, rays=1024, effects="SHADOWED") == {"FINISHED"}
    assert obj.data.prt.effects == "shadows"
    prt = scenes.colors(obj.data)
    reference = scenes.cycles_diffuse_bake(scene, obj, samples=1024, passes=("DIRECT", "COLOR"))
    _compare(prt, reference, "shadowed")


def test_interreflected_matches_cycles_with_two_bounces(scene):
    _world(scene)
    obj = scenes.suzanne(levels=1, rotation=ROTATION, albedo=0.7)
    scenes.select_only(obj)
    assert bpy.ops.prt.bake(order=ORDER, rays=1024, bounces=2, effects="INTERREFLECTED") == {"FINISHED"}
    assert obj.data.prt.bounces == 2
    prt = scenes.colors(obj.data)
    scene.cycles.max_bounces = 2
    scene.cycles.diffuse_bounces = 2
    reference = scenes.cycles_diffuse_bake(scene, obj, samples=1024, passes=("DIRECT", "INDIRECT", "COLOR"))
    _compare(prt, reference, "interreflected")
