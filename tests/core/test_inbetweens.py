"""prt.inbetweens: a key's in-betweens spaced evenly in its normals' turn, against the
turn of a folding flap worked by hand."""

import numpy as np
import pytest

from prt import geometry, inbetweens


def _strip(count=9):
    """A strip along x from 0 to 1 (two rows of vertices), and the same strip folded up
    90 degrees about the y axis: the straight-line key of a fold."""
    xs = np.linspace(0.0, 1.0, count)
    flat = np.array([(x, y, 0.0) for y in (0.0, 1.0) for x in xs])
    folded = np.array([(0.0, y, x) for y in (0.0, 1.0) for x in xs])
    i = np.arange(count - 1)
    quads = np.stack([i, i + 1, i + 1 + count, i + count], axis=1)
    return flat, folded, np.concatenate([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]])


def test_a_fold_turns_by_the_angle_of_its_straight_line_and_is_split_where_that_is_even():
    """Each vertex moves from (x, 0) to (0, x): at value t the strip is the line through
    the origin and ((1 - t) x, t x), so it has turned atan(t / (1 - t)); three equal parts
    of 90 deg are at t = tan(a) / (1 + tan(a)), a = 30 and 60 deg."""
    flat, folded, triangles = _strip()
    values, turn = inbetweens.path_turn(flat, folded, triangles, fine=64)
    assert turn[-1] == pytest.approx(90.0, abs=1e-6)
    assert turn == pytest.approx(np.degrees(np.arctan2(values, 1.0 - values)), abs=1e-6)
    expected = [np.tan(np.radians(a)) / (1.0 + np.tan(np.radians(a))) for a in (30.0, 60.0)]
    assert inbetweens.spaced(values, turn, 3) == pytest.approx(expected, abs=2e-3)


def test_no_turn_is_spaced_evenly_and_a_turn_through_flat_counts_whole():
    flat, _, triangles = _strip()
    lifted = flat + [0.0, 0.0, 2.0]
    values, turn = inbetweens.path_turn(flat, lifted, triangles)
    assert turn[-1] == 0.0 and inbetweens.spaced(values, turn, 4).tolist() == [0.25, 0.5, 0.75]
    # The strip's far half slopes down 45 deg and the key mirrors it up: flat halfway.
    bump = flat.copy()
    bump[:, 2] = np.where(flat[:, 0] > 0.5, -(flat[:, 0] - 0.5), 0.0)
    mirrored = bump.copy()
    mirrored[:, 2] *= -1.0
    values, turn = inbetweens.path_turn(bump, mirrored, triangles)
    assert np.degrees(np.arccos(np.clip(np.einsum(
        "vi,vi->v", geometry.vertex_normals(bump, triangles), geometry.vertex_normals(mirrored, triangles)), -1, 1))
        ).max() == pytest.approx(90.0, abs=1e-6)
    assert turn[-1] == pytest.approx(90.0, abs=1e-6)  # 45 deg to flat, 45 on up
    assert inbetweens.spaced(values, turn, 2) == pytest.approx([0.5])


def test_vertex_normals_are_area_weighted_and_zero_where_there_are_none():
    p = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 0], [0, 0, 1], [5, 5, 5]])
    t = np.array([[0, 1, 2], [0, 3, 4]])  # the second is degenerate (repeated corner)
    n = geometry.vertex_normals(p, t)
    assert n[:3].tolist() == [[0.0, 0.0, 1.0]] * 3 and n[5].tolist() == [0.0, 0.0, 0.0]


def test_a_key_that_moves_a_small_part_is_measured_on_that_part():
    """One corner vertex of a 41 x 41 grid pulled up steeply: its triangles turn by most
    of 90 deg, though they are a fraction of a percent of the mesh."""
    xs = np.linspace(0.0, 2.0, 41)
    x, y = np.meshgrid(xs, xs, indexing="ij")
    flat = np.stack([x.ravel(), y.ravel(), np.zeros(x.size)], axis=1)
    i = np.arange(40)[:, None] * 41 + np.arange(40)[None, :]
    quads = np.stack([i, i + 41, i + 42, i + 1], axis=-1).reshape(-1, 4)
    triangles = np.concatenate([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]])
    pulled = flat.copy()
    pulled[0, 2] = 1.0
    _, turn = inbetweens.path_turn(flat, pulled, triangles)
    assert turn[-1] > 60.0, turn[-1]
