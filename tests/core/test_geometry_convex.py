"""geometry.is_convex against scipy's convex hull: every hull is convex, anything else
a hull cannot be (a dent, a hole, a second body, a face used twice) is not, each with
its reason; the answer does not depend on how the triangles are listed."""

import numpy as np
import pytest
from scipy.spatial import ConvexHull

from prt import geometry

import meshes


def _hull(points):
    hull = ConvexHull(points)
    return points, meshes.orient(points, hull.simplices, points[hull.simplices].mean(axis=1) - points.mean(axis=0))


@pytest.mark.parametrize("seed", range(5))
def test_every_convex_hull_is_convex(seed):
    rng = np.random.default_rng(seed)
    p, t = _hull(rng.standard_normal((300, 3)) * [1.0, 2.0, 0.5])
    assert geometry.is_convex(p, t) == (True, "convex")
    shuffled = rng.permutation(len(t))
    rolled = np.roll(t[shuffled], rng.integers(3), axis=1)  # same faces, other corners first
    assert geometry.is_convex(p, rolled) == (True, "convex")


def test_a_box_is_convex_and_a_dent_is_not():
    p, _, t = meshes.box((0, 0, 0), (1, 2, 3))
    assert geometry.is_convex(p, t)[0]
    p, _, t = meshes.dented_sphere(200, depth=0.3)
    assert geometry.is_convex(p, t) == (False, "not convex (it has a concave edge)")


def test_two_bodies_an_open_surface_and_a_doubled_face_are_not():
    p, _, t = meshes.convex_sphere(100)
    two = geometry.is_convex(np.concatenate([p, p + 3.0]), np.concatenate([t, t + len(p)]))
    assert two == (False, "several separate parts")
    assert geometry.is_convex(p, t[1:]) == (False, "not closed (it has open edges)")
    assert geometry.is_convex(p, np.concatenate([t, t[:1]])) == (
        False, "not manifold (an edge is used twice in one direction)")
    flipped = t.copy()
    flipped[0] = flipped[0, ::-1]  # one face wound the other way: its edges repeat a direction
    assert geometry.is_convex(p, flipped)[1] == "not manifold (an edge is used twice in one direction)"


def test_too_few_or_broken_triangles_are_not():
    p, _, t = meshes.box((0, 0, 0), (1, 1, 1))
    assert geometry.is_convex(p, t[:3]) == (False, "fewer than 4 triangles")
    p = p.copy()
    p[0, 0] = np.nan
    assert geometry.is_convex(p, t) == (False, "non-finite vertices")


@pytest.mark.parametrize("seed", range(4))
def test_component_labels_are_scipys_components_named_by_their_smallest_node(seed):
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    rng = np.random.default_rng(seed)
    count = 500
    a, b = rng.integers(0, count, 400), rng.integers(0, count, 400)
    got = geometry.component_labels(count, a, b)
    _, theirs = connected_components(coo_matrix((np.ones(400), (a, b)), shape=(count, count)), directed=False)
    smallest = {c: np.flatnonzero(theirs == c).min() for c in np.unique(theirs)}
    np.testing.assert_array_equal(got, [smallest[c] for c in theirs])
