"""prt.joint: the occluded sky against the analytic form factor of a square, and the
joint part of two keys: zero where they do not meet, large where they fold together."""

import numpy as np
import pytest

from prt import joint


def _grid(size=21, width=2.0):
    """A flat size x size grid in z = 0, width wide: (positions, triangles)."""
    xs = np.linspace(-width / 2, width / 2, size)
    x, y = np.meshgrid(xs, xs, indexing="ij")
    p = np.stack([x.ravel(), y.ravel(), np.zeros(x.size)], axis=1)
    i = np.arange(size - 1)[:, None] * size + np.arange(size - 1)[None, :]
    quads = np.stack([i, i + size, i + size + 1, i + 1], axis=-1).reshape(-1, 4)
    return p, np.concatenate([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]])


def _square_form_factor(half, height):
    """A point's cosine-weighted fraction of sky under a parallel square (side 2 half,
    centred above it at ``height``): four corner rectangles' form factors (Howell's
    catalogue, differential area to a parallel rectangle)."""
    a = b = half / height
    one = (a / np.sqrt(1 + a * a) * np.arctan(b / np.sqrt(1 + a * a))
           + b / np.sqrt(1 + b * b) * np.arctan(a / np.sqrt(1 + b * b))) / (2 * np.pi)
    return 4 * one


def test_a_point_under_a_square_sees_its_form_factor():
    floor, floor_t = _grid(3, 0.02)  # a tiny patch facing +z; its centre vertex is measured
    roof, roof_t = _grid(3, 1.0)
    roof[:, 2] = 0.4
    roof_t = roof_t[:, ::-1] + len(floor)  # facing down: the side a ray meets does not matter
    p, t = np.concatenate([floor, roof]), np.concatenate([floor_t, roof_t])
    got = joint.sky_occluded(p, t, [4], rays=16384)[0]
    assert got == pytest.approx(_square_form_factor(0.5, 0.4), abs=0.01)


def _folded(p, side, degrees):
    """``p`` with its half x * side > 0 folded up about the y axis by ``degrees``."""
    q = p.copy()
    half = q[:, 0] * side > 1e-9
    x, angle = q[half, 0], np.radians(degrees)
    q[half, 0], q[half, 2] = x * np.cos(angle), np.abs(x) * np.sin(angle)
    return q


def test_the_joint_part_is_zero_for_a_key_that_moves_nothing_and_large_for_a_v():
    p, t = _grid()
    every = np.arange(len(p))
    right, left = _folded(p, 1.0, 45.0), _folded(p, -1.0, 45.0)
    both = right + left - p
    assert joint.joint_shading(p, right, p, right, t, every) == 0.0  # key b moves nothing: the sum is exact
    assert joint.joint_shading(p, p, p, p, t, every) == 0.0
    v = joint.joint_shading(p, right, left, both, t, every)
    assert v > 0.05, v  # each flap covers sky the other's fold already took


def test_keys_far_apart_do_not_shade_each_other():
    p, t = _grid(41, 8.0)
    every = np.arange(len(p))
    # Each outer strip folds down, away from the other and from the grid's top.
    a, b = p.copy(), p.copy()
    a[p[:, 0] > 3.0, 2] -= (p[p[:, 0] > 3.0, 0] - 3.0)
    b[p[:, 0] < -3.0, 2] -= (-3.0 - p[p[:, 0] < -3.0, 0])
    assert joint.joint_shading(p, a, b, a + b - p, t, every) < 0.005


def test_probe_vertices_keep_a_small_moving_part():
    moved = np.zeros(100_000, dtype=bool)
    moved[500:600] = True
    picked = joint.probe_vertices(moved, most=1000)
    assert len(picked) <= 1000 and np.all(np.diff(picked) > 0)
    assert np.count_nonzero(moved[picked]) == 100
    assert joint.probe_vertices(moved[:800], most=1000).tolist() == list(range(800))


def test_a_v_splits_its_cells_by_the_sum_and_opposite_folds_by_the_difference():
    """Two halves folding toward each other: the sky follows the sum of the values (the
    V's opening), so the falling diagonal; one half folded up by one key and down by the
    other: their difference, so the rising one."""
    p, t = _grid(21)
    every = np.arange(len(p))
    steps = [1 / 3, 2 / 3, 1.0]
    v = joint.measure_pair(p, [_folded(p, 1.0, 90 * s) for s in steps], [_folded(p, -1.0, 90 * s) for s in steps],
                           t, every)
    assert v.shading > 0.05 and v.diagonal == "falling", v
    skies = joint.Skies(t, every)
    named = [joint.measure_pair(p, [(("a", s), _folded(p, 1.0, 90 * s)) for s in steps],
                                [(("b", s), _folded(p, -1.0, 90 * s)) for s in steps], t, every, skies)
             for _ in range(2)]
    assert named[0] == named[1] and named[0].shading == v.shading and len(skies._known) == 7  # basis, 3 + 3 alone
    assert v.errors["falling"] < 0.5 * v.errors["rising"], v
    # A second half-grid above the first, sheltering it; one key lifts the roof, the other the floor.
    roof = p + [0.0, 0.0, 0.5]
    both, tt = np.concatenate([p, roof]), np.concatenate([t, t[:, ::-1] + len(p)])
    up = [np.concatenate([p, roof + [0.0, 0.0, 0.5 * s]]) for s in steps]
    lift = [np.concatenate([p + [0.0, 0.0, 0.45 * s], roof]) for s in steps]
    apart = joint.measure_pair(both, up, lift, tt, np.arange(len(p)))
    assert apart.diagonal == "rising", apart
