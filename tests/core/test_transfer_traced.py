"""prt.transfer.shadowed / interreflected, the public names of the traced transfer,
against closed forms."""

import math

import numpy as np

from prt import transfer

import meshes

UNIFORM = np.zeros(9)
UNIFORM[0] = math.sqrt(4.0 * math.pi)  # a sky of radiance 1


def test_shadowed_pit_floor_sees_the_sky_through_its_opening():
    radius, height = 0.5, 1.0
    p, n, t = meshes.pit(radius, height)
    floor_centre = int(np.argmin(np.linalg.norm(p - [0.0, 0.0, 0.0], axis=1)))
    T = transfer.shadowed(p, n, t, order=3, rays=1024)
    want = math.sin(math.atan(radius / height)) ** 2  # cosine-weighted cone / pi
    assert abs(float(T[floor_centre] @ UNIFORM) - want) < 6 / 1024 + 0.01


def test_interreflected_white_bowl_under_a_white_sky_tends_to_one():
    p, n, t = meshes.bowl(math.radians(60), rings=6, segments=24)
    light = [float(np.mean(transfer.interreflected(p, n, t, order=3, bounces=b, rays=256) @ UNIFORM))
             for b in (0, 2, 16)]
    # Not quite 1: each corner loses the sky below its own faces' planes (about 0.5 % on
    # this 24-segment bowl, as Cycles would); the smooth bowl's limit 1 is test_bake_furnace's.
    assert light[0] < light[1] < light[2] <= 1.0 + 1e-6 and light[2] > 0.99


def test_coloured_albedo_gives_one_transfer_per_channel():
    p, n, t = meshes.bowl(math.radians(60), rings=4, segments=16)
    T = transfer.interreflected(p, n, t, order=2, bounces=1, rays=64, albedo=np.tile([0.9, 0.5, 0.1], (len(p), 1)))
    assert T.shape == (len(p), 4, 3)
