"""Ground truth: PRT's cosine transfer against Cycles' diffuse bake.

An unoccluded, white, smooth UV sphere (64 x 32), turned, under each bundled HDRI at
order 12, against Cycles (Diffuse BSDF, direct + colour, 1024 samples, adaptive sampling
off). Per-vertex error over the mean radiance: median <= 2%, 95th percentile <= 5%.
"""

import bpy
import numpy as np
import pytest

import scenes

ORDER = 12
SAMPLES = 1024
SPHERE_ROTATION = (0.4, 0.2, 0.9)  # the object turned, so object-frame handling is tested


def _bake_and_compare(scene):
    sphere = scenes.smooth_sphere(rotation=SPHERE_ROTATION)
    scenes.white_diffuse(sphere)
    scenes.select_only(sphere)
    assert bpy.ops.prt.bake(order=ORDER) == {"FINISHED"}
    prt = scenes.colors(sphere.data)
    reference = scenes.cycles_diffuse_bake(scene, sphere, samples=SAMPLES)
    err = scenes.relative_error(prt, reference)
    median, p95 = float(np.median(err)), float(np.percentile(err, 95))
    print(f"median {median:.4f}  p95 {p95:.4f}  mean PRT {prt.mean():.4f}  Cycles {reference.mean():.4f}")
    return median, p95


@pytest.mark.slow
@pytest.mark.parametrize("hdri", scenes.HDRIS)
def test_sphere_matches_cycles_under_each_hdri(scene, hdri):
    scenes.world_with_hdri(scene, hdri)
    median, p95 = _bake_and_compare(scene)
    assert median <= 0.02 and p95 <= 0.05, (hdri, median, p95)


@pytest.mark.parametrize("mapping_type", ["POINT", "TEXTURE"])
def test_sphere_matches_cycles_with_mapping_rotation(scene, mapping_type):
    scenes.world_with_hdri(scene, "sunrise", rotation=(0.3, -0.5, 1.2), mapping_type=mapping_type)
    median, p95 = _bake_and_compare(scene)
    assert median <= 0.02 and p95 <= 0.05, (median, p95)


def test_sphere_matches_cycles_with_background_strength_2(scene):
    scenes.world_with_hdri(scene, "sunset", strength=2.0)
    median, p95 = _bake_and_compare(scene)
    assert median <= 0.02 and p95 <= 0.05, (median, p95)
