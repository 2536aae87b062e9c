"""Bad input to the SH core raises ValueError with a message (never a silent wrong answer
or a bare numpy error)."""

import math

import numpy as np
import pytest

from prt import sh

BAD_ORDERS = {
    "zero": 0,
    "negative": -3,
    "above_max": sh.MAX_ORDER + 1,
    "float_integral": 3.0,
    "float": 2.5,
    "bool_true": True,
    "bool_false": False,
    "numpy_bool": np.bool_(True),
    "string": "3",
    "none": None,
}

ORDER_TAKERS = {
    "basis": lambda order: sh.basis(np.array([[0.0, 0.0, 1.0]]), order),
    "rotation": lambda order: sh.rotation(np.eye(3), order),
    "rotation_z": lambda order: sh.rotation_z(0.5, order),
    "clamped_cosine": lambda order: sh.clamped_cosine(order),
    "window": lambda order: sh.window(order, "hanning"),
    "check_order": lambda order: sh.check_order(order),
}


@pytest.mark.parametrize("bad", sorted(BAD_ORDERS))
@pytest.mark.parametrize("func", sorted(ORDER_TAKERS))
def test_bad_order_raises_value_error(func, bad):
    with pytest.raises(ValueError, match="order|bands"):
        ORDER_TAKERS[func](BAD_ORDERS[bad])


@pytest.mark.parametrize("order", [1, 2, sh.MAX_ORDER, np.int64(4)])
def test_valid_orders_accepted(order):
    assert sh.check_order(order) == int(order)
    assert isinstance(sh.check_order(order), int)


def test_max_order_is_at_least_60():
    assert sh.MAX_ORDER >= 60  # the docstring promises tests to order 60


BAD_ROTATIONS = {
    "scaled": np.diag([1.0, 1.0, 1.1]),
    "sheared": np.array([[1.0, 0.2, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]),
    "zero": np.zeros((3, 3)),
    "reflection_x": np.diag([-1.0, 1.0, 1.0]),
    "point_reflection": -np.eye(3),
    "swap_xy": np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]),
    "shape_2x2": np.eye(2),
    "shape_3x4": np.eye(3, 4),
    "shape_4x4": np.eye(4),
    "shape_vector": np.ones(3),
    "shape_4d": np.broadcast_to(np.eye(3), (2, 2, 3, 3)),
    "nan": np.where(np.eye(3) == 1, np.nan, 0.0),
    "one_nan": np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, np.nan]]),
    "inf": np.array([[1.0, 0.0, 0.0], [0.0, np.inf, 0.0], [0.0, 0.0, 1.0]]),
}


@pytest.mark.parametrize("name", sorted(BAD_ROTATIONS))
def test_bad_rotation_matrix_raises(name):
    with pytest.raises(ValueError, match=r"R "):
        sh.rotation(BAD_ROTATIONS[name], 3)


def test_bad_matrix_inside_a_stack_raises():
    stack = np.stack([np.eye(3), np.diag([1.0, -1.0, 1.0]), np.eye(3)])
    with pytest.raises(ValueError, match="reflection"):
        sh.rotation(stack, 3)
    stack[1] = np.diag([1.0, 1.0, 2.0])
    with pytest.raises(ValueError, match="orthogonal"):
        sh.rotation(stack, 3)


BAD_DIRS = {
    "shape_n2": np.ones((4, 2)),
    "shape_n4": np.ones((4, 4)),
    "shape_3d": np.ones((2, 2, 3)),
    "shape_scalar": np.float64(1.0),
    "zero_length": np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 0.0]]),
    "nan": np.array([[np.nan, 0.0, 1.0]]),
    "all_nan": np.full((2, 3), np.nan),
    "inf": np.array([[np.inf, 0.0, 0.0]]),
}


@pytest.mark.parametrize("name", sorted(BAD_DIRS))
def test_bad_directions_raise(name):
    with pytest.raises(ValueError, match="dirs"):
        sh.basis(BAD_DIRS[name], 3)


@pytest.mark.parametrize("angle", [math.nan, math.inf, -math.inf])
def test_rotation_z_rejects_non_finite_angle(angle):
    with pytest.raises(ValueError, match="angle"):
        sh.rotation_z(angle, 3)
