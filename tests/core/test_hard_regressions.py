"""Hard cases that once failed, kept as regressions.

1. Bounces are scale-invariant: the back-face test uses unit triangle normals from the
   scene's normalised frame (world-space normals, ~edge^2 in size, overflowed or
   underflowed float32 from about 1e20 and 1e-21 units and dropped every bounce).
2. ``sh.basis`` and the bake's normals accept directions of any float64 length
   (``np.linalg.norm`` alone overflows past ~1e154 and underflows below ~1e-154).
3. Malformed triangle arrays ((F, 2), (F, 4), None, fractional indices) are refused with
   a ``BakeError`` naming them, never re-read as other triangles.
"""

import math

import numpy as np
import pytest

from prt import bake, sh

import meshes


@pytest.fixture(scope="module")
def bowl():
    return meshes.bowl(math.pi / 2.0, rings=4, segments=8)


def _bake(mesh, scale, effects):
    p, n, t = mesh
    return bake.Bake(bake.Group(p * scale, n, t, 0.8),
                     bake.Settings(order=3, rays=32, bounces=2, effects=effects)).run().transfer


@pytest.mark.parametrize("scale", [1e-30, 1e-22, 1e20, 1e30])
def test_bounces_are_the_same_at_any_scale(bowl, scale):
    # As for shadows, the same transfer: the scene is normalised before tracing.
    with np.errstate(all="ignore"):
        np.testing.assert_allclose(_bake(bowl, scale, "INTERREFLECTED"), _bake(bowl, 1.0, "INTERREFLECTED"),
                                   rtol=0, atol=1e-6)


@pytest.mark.parametrize("length", [1e-200, 1e200])
def test_basis_of_very_short_or_long_directions(length):
    # The pole's values, as for length 1 (once 1e200 gave the zero vector's values).
    with np.errstate(all="ignore"):
        got = sh.basis(np.array([[0.0, 0.0, length], [length, 0.0, 0.0]]), 4)
    np.testing.assert_allclose(got, sh.basis(np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0]]), 4), rtol=1e-14, atol=0)


def test_a_long_normal_is_a_usable_normal(bowl):
    # A normal is a direction: (0, 0, 1e200) bakes like (0, 0, 1).
    p, n, t = bowl
    long = n.copy()
    long[0] *= 1e200
    settings = bake.Settings(order=3, rays=16, bounces=0, effects="UNSHADOWED")
    with np.errstate(all="ignore"):
        got = bake.Bake(bake.Group(p, long, t, 0.8), settings).run().transfer
    np.testing.assert_allclose(got, bake.Bake(bake.Group(p, n, t, 0.8), settings).run().transfer, rtol=1e-12, atol=0)


@pytest.mark.parametrize("what", ["(F, 2)", "(F, 4)", "(6, 2)", "(6, 4)", "1-D, not 3k long", "None",
                                  "fractional"])
def test_malformed_triangles_raise_bake_error(bowl, what):
    # A BakeError naming triangles, not numpy's errors or a bake of other triangles.
    p, n, t = bowl
    bad = {"(F, 2)": t[:, :2], "(F, 4)": np.hstack([t, t[:, :1]]), "(6, 2)": t[:6, :2],
           "(6, 4)": np.hstack([t[:6], t[:6, :1]]), "1-D, not 3k long": t.ravel()[:-1], "None": None,
           "fractional": np.array([[0.0, 1.7, 2.9]])}[what]
    with pytest.raises(bake.BakeError, match="triangles"):
        bake.Bake(bake.Group(p, n, bad, 0.8), bake.Settings(order=2, rays=4, effects="SHADOWED")).run()
