"""Each corner shaded from its own face (``prt.faceplanes``), as Cycles bakes a vertex.

The reference is independent of the engine: the transfer of a ridge vertex (smooth
normal +Z, two faces sloping at ``SLOPE`` on either side), integrated in polar
coordinates around the normal over the part of the hemisphere above each face's plane
(Gauss-Legendre on [mu0(beta), 1], where the plane crosses), with scipy's SH basis;
averaged over the vertex's triangle corners as Cycles averages them.
"""

import math

import numpy as np
import pytest

from prt import bake, sh

import meshes
import sh_reference

SLOPE = math.radians(30.0)
ORDER = 3


def _ridge(slope=SLOPE):
    """A 3 x 3 grid folded along x = 0: (positions (9, 3), triangles, normals with the
    ridge's three vertices at +Z, the others their face's)."""
    positions = np.array([(x, y, -abs(x) * math.tan(slope)) for x in (-1, 0, 1) for y in (-1, 0, 1)], float)
    quads = [(0, 3, 4, 1), (1, 4, 5, 2), (3, 6, 7, 4), (4, 7, 8, 5)]
    triangles = np.array([t for a, b, c, d in quads for t in ((a, b, c), (a, c, d))])
    normals = np.zeros_like(positions)
    normals[:, 0] = np.sign(positions[:, 0]) * math.sin(slope)
    normals[:, 2] = math.cos(slope)
    normals[3:6] = (0.0, 0.0, 1.0)
    return positions, triangles, normals


def _above_plane(side: float, slope: float, n_mu=64, n_beta=512) -> np.ndarray:
    """(n2,) integral of y(w) max(w_z, 0) / pi over the directions above the plane of the
    face whose normal is (side sin(slope), 0, cos(slope))."""
    x, wx = np.polynomial.legendre.leggauss(n_mu)
    total = np.zeros(ORDER * ORDER)
    for beta in (np.arange(n_beta) + 0.5) * 2.0 * math.pi / n_beta:
        toward = side * math.cos(beta)  # the face normal's tilt, seen along this azimuth
        t = math.tan(slope) * max(-toward, 0.0)
        mu0 = t / math.sqrt(1.0 + t * t)  # below it the plane hides the direction
        mu = mu0 + (1.0 - mu0) * 0.5 * (x + 1.0)
        s = np.sqrt(1.0 - mu * mu)
        w = np.stack([s * math.cos(beta), s * math.sin(beta), mu], axis=1)
        weight = (1.0 - mu0) * 0.5 * wx * mu / math.pi * (2.0 * math.pi / n_beta)
        total += weight @ sh_reference.basis(w, ORDER)
    return total


def _reference(vertex: int, triangles: np.ndarray) -> np.ndarray:
    """The ridge vertex's transfer: the mean over its triangle corners of each face's."""
    positions, _, _ = _ridge()
    at = triangles[np.any(triangles == vertex, axis=1)]
    sides = [np.sign(positions[t].mean(axis=0)[0]) for t in at]
    return np.mean([_above_plane(side, SLOPE) for side in sides], axis=0)


@pytest.mark.parametrize("effects", ["SHADOWED", "AUTO", "INTERREFLECTED"])
def test_a_ridge_vertex_loses_the_light_below_its_faces_planes(effects):
    positions, triangles, normals = _ridge()
    result = bake.Bake(bake.Group(positions, normals, triangles, 1.0),
                       bake.Settings(order=ORDER, rays=4096, effects=effects, bounces=1)).run()
    for vertex in (3, 4, 5):
        np.testing.assert_allclose(result.transfer[vertex], _reference(vertex, triangles), atol=1e-6)
    # Under a uniform sky of 1 the ridge gives (1 + cos 30) / 2 (Cycles, 4,096 samples: 0.9324).
    uniform = result.transfer[4, 0] * math.sqrt(4.0 * math.pi)
    assert uniform == pytest.approx((1.0 + math.cos(SLOPE)) / 2.0, abs=1e-6)
    assert result.creased == 3 and "each corner lit from its own face, as in Cycles" in result.reason


def test_the_reference_is_the_open_cosine_where_nothing_slopes():
    open_cosine = sh.per_coefficient(sh.clamped_cosine(ORDER), ORDER) / math.pi * sh.basis(
        np.array([[0.0, 0.0, 1.0]]), ORDER)[0]
    np.testing.assert_allclose(_above_plane(1.0, 0.0), open_cosine, atol=1e-9)


def test_vertices_whose_faces_share_their_normal_keep_every_bit():
    """Off the ridge (and on a flat mesh) every ray clears every plane: the same bits as
    a bake without face planes."""
    positions, triangles, normals = _ridge()
    on, off = (bake.Bake(bake.Group(positions, normals, triangles, 1.0),
                         bake.Settings(order=ORDER, rays=256, effects="SHADOWED", face_planes=planes)).run()
               for planes in (True, False))
    flat = [0, 1, 2, 6, 7, 8]
    assert np.array_equal(on.transfer[flat], off.transfer[flat])
    assert not np.allclose(on.transfer[4], off.transfer[4], atol=1e-2)


def test_cosine_only_asked_for_keeps_the_analytic_cosine():
    positions, triangles, normals = _ridge()
    result = bake.Bake(bake.Group(positions, normals, triangles, 1.0),
                       bake.Settings(order=ORDER, rays=256, effects="UNSHADOWED")).run()
    assert result.creased == 0
    assert result.transfer[4, 0] * math.sqrt(4.0 * math.pi) == pytest.approx(1.0, abs=1e-12)


def test_ranges_and_threads_give_the_whole_bakes_bits():
    """The weights are whole numbers until one division per row: a vertex range baked
    alone, or on one thread, gives exactly the whole bake's rows."""
    positions, normals, triangles = meshes.convex_sphere(200)
    settings = dict(order=4, rays=128, effects="AUTO", bounces=0)
    whole = bake.Bake(bake.Group(positions, normals, triangles, 0.8), bake.Settings(**settings)).run()
    assert whole.creased == len(positions)  # a faceted sphere: every vertex
    part = np.arange(5, len(positions), 3)
    alone = bake.Bake(bake.Group(positions, normals, triangles, 0.8, active=part),
                      bake.Settings(**settings, threads=1)).run()
    assert np.array_equal(alone.transfer, whole.transfer[part])
