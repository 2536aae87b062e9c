"""A group's ray scene after one member changes shape: split into the triangles that
kept their corners (built once) and the moved ones (built anew), it answers every
shadow ray as a scene of the whole new shape does."""

import numpy as np
import pytest

from prt import sunlight

from meshes import height_field
from sh_reference import random_directions


def _bumped(positions, centre, radius, lift):
    """The height field with a bump raised near ``centre``: a local change of shape."""
    p = positions.copy()
    near = np.linalg.norm(p[:, :2] - centre, axis=1) < radius
    p[near, 2] += lift
    return p, near


@pytest.mark.parametrize("lift", [0.4, -0.2])
def test_a_split_scene_sees_what_a_whole_scene_of_the_new_shape_sees(lift):
    positions, normals, triangles = height_field(size=40)
    base = sunlight.GroupShadows(positions, normals, triangles)
    moved, near = _bumped(positions, np.array([0.2, -0.1]), 0.3, lift)
    assert 0 < near.sum() < 0.2 * len(positions)
    split = base.reshaped(0, moved, normals)
    whole = sunlight.GroupShadows(moved, normals, triangles)
    assert type(split.scene).__name__ == "SplitScene" and type(whole.scene).__name__ == "RayScene"
    rng = np.random.default_rng(3)
    for d in random_directions(rng, 24):
        d[2] = abs(d[2]) * 0.6 + 0.05  # low suns: long shadows across the bump
        d /= np.linalg.norm(d)
        assert np.array_equal(split.visible(d), whole.visible(d))
    ends = moved[near][:5].mean(axis=0) + np.array([0.0, 0.0, 1.0])
    rows = np.arange(0, len(positions), 7)
    targets = np.broadcast_to(ends, (len(rows), 1, 3))
    assert np.array_equal(split.segments_clear(rows, targets), whole.segments_clear(rows, targets))
    again = base.reshaped(0, _bumped(positions, np.array([0.2, -0.1]), 0.3, lift * 0.5)[0], normals)
    assert again.scene.still is split.scene.still  # the same triangles moved: the still part is kept
    for shadows in (split, whole, again, base):
        shadows.close()


def test_a_shape_that_moved_nothing_keeps_one_still_part():
    positions, normals, triangles = height_field(size=20)
    base = sunlight.GroupShadows(positions, normals, triangles)
    same = base.reshaped(0, positions.copy(), normals)
    assert same.scene.moving is None
    d = np.array([0.3, 0.1, 0.5]) / np.linalg.norm([0.3, 0.1, 0.5])
    assert np.array_equal(same.visible(d), base.visible(d))


def test_a_change_of_most_of_the_mesh_builds_one_scene():
    positions, normals, triangles = height_field(size=20)
    base = sunlight.GroupShadows(positions, normals, triangles)
    lifted = positions + np.array([0.0, 0.0, 0.1])
    assert type(base.reshaped(0, lifted, normals).scene).__name__ == "RayScene"
    with pytest.raises(ValueError, match="not all in the group"):
        base.reshaped(5, lifted, normals)
