"""sh.rotation and sh.rotation_z: the defining identity basis(R d) (M c) == basis(d) c
(checked with scipy's basis, not the code's), orthogonality, composition, block
structure, gimbal-lock poses, stacks, and concrete functions turned by hand."""

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from prt import sh

import sh_reference as ref


def _random_rotations(seed, count):
    return Rotation.random(count, rng=np.random.default_rng(seed)).as_matrix()


def _band_mask(order):
    band = np.floor(np.sqrt(np.arange(order * order))).astype(int)
    return band[:, None] == band[None, :]


def _assert_turns(R, M, order, seed=0, n_dirs=64, rtol=1e-10):
    """basis(R @ d) @ (M @ c) == basis(d) @ c, with scipy's basis."""
    rng = np.random.default_rng(seed)
    d = ref.random_directions(rng, n_dirs)
    c = rng.standard_normal(order * order)
    lhs = ref.basis(d @ np.asarray(R).T, order) @ (M @ c)
    rhs = ref.basis(d, order) @ c
    scale = max(1.0, np.abs(rhs).max())
    assert np.abs(lhs - rhs).max() <= rtol * scale, np.abs(lhs - rhs).max() / scale


@pytest.mark.parametrize("order", [1, 2, 3, 8, 20])
def test_rotation_identity_for_random_rotations(order):
    for k, R in enumerate(_random_rotations(100 + order, 4)):
        _assert_turns(R, sh.rotation(R, order), order, seed=k)


@pytest.mark.parametrize("order", [1, 2, 5, 13, 30])
def test_rotation_is_orthogonal(order):
    n2 = order * order
    for R in _random_rotations(order, 3):
        M = sh.rotation(R, order)
        assert M.shape == (n2, n2)
        np.testing.assert_allclose(M @ M.T, np.eye(n2), rtol=0, atol=1e-10)
        np.testing.assert_allclose(M.T @ M, np.eye(n2), rtol=0, atol=1e-10)


def test_rotation_of_identity_is_identity():
    np.testing.assert_allclose(sh.rotation(np.eye(3), 15), np.eye(225), rtol=0, atol=1e-13)


@pytest.mark.parametrize("order", [4, 12, 20])
def test_rotation_composes(order):
    A, B = _random_rotations(7 * order, 2)
    np.testing.assert_allclose(sh.rotation(A @ B, order), sh.rotation(A, order) @ sh.rotation(B, order),
                               rtol=0, atol=1e-10)


def test_rotation_of_inverse_is_transpose():
    R = _random_rotations(3, 1)[0]
    np.testing.assert_allclose(sh.rotation(R.T, 10), sh.rotation(R, 10).T, rtol=0, atol=1e-11)


@pytest.mark.parametrize("order", [2, 6, 15])
def test_rotation_is_block_diagonal(order):
    R = _random_rotations(order, 1)[0]
    M = sh.rotation(R, order)
    mask = _band_mask(order)
    assert np.abs(M[~mask]).max(initial=0.0) <= 1e-14
    # and every block is genuinely used (a random rotation mixes all m of a band)
    for l in range(1, order):
        block = M[l * l:(l + 1) ** 2, l * l:(l + 1) ** 2]
        assert np.count_nonzero(np.abs(block) > 1e-12) > 2 * l + 1


def _gimbal_poses():
    poses = {}
    for a, g in [(0.0, 0.0), (0.3, -1.1), (2.0, 0.7)]:
        poses[f"zyz_beta0_{a}_{g}"] = Rotation.from_euler("ZYZ", [a, 0.0, g]).as_matrix()
        poses[f"zyz_betapi_{a}_{g}"] = Rotation.from_euler("ZYZ", [a, math.pi, g]).as_matrix()
    for name, fn in (("x", ref.rot_x), ("y", ref.rot_y), ("z", ref.rot_z)):
        for deg in (90, -90, 180):
            m = fn(math.radians(deg))
            m[np.abs(m) < 1e-15] = 0.0  # exact 0 / +-1 entries
            poses[f"{name}{deg}"] = m
    poses["exact_x180"] = np.diag([1.0, -1.0, -1.0])
    poses["exact_y180"] = np.diag([-1.0, 1.0, -1.0])
    poses["exact_z180"] = np.diag([-1.0, -1.0, 1.0])
    poses["exact_z90"] = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    poses["axis_permutation"] = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    return poses


GIMBAL = _gimbal_poses()


@pytest.mark.parametrize("name", sorted(GIMBAL))
def test_rotation_identity_at_gimbal_lock_poses(name):
    R = GIMBAL[name]
    order = 16
    M = sh.rotation(R, order)
    assert np.all(np.isfinite(M))
    _assert_turns(R, M, order, seed=len(name))
    np.testing.assert_allclose(M @ M.T, np.eye(order * order), rtol=0, atol=1e-10)


def test_rotation_stack_matches_one_at_a_time():
    Rs = _random_rotations(42, 5)
    Rs[2] = GIMBAL["exact_y180"]
    stacked = sh.rotation(Rs, 9)
    assert stacked.shape == (5, 81, 81)
    for k, R in enumerate(Rs):
        np.testing.assert_allclose(stacked[k], sh.rotation(R, 9), rtol=0, atol=1e-13)


@pytest.mark.parametrize("angle", [0.0, 0.1, math.pi / 2, math.pi, -math.pi / 3, 2.5, 7.0, -12.3])
def test_rotation_z_equals_rotation_of_hand_built_rz(angle):
    order = 12
    Mz = sh.rotation_z(angle, order)
    np.testing.assert_allclose(Mz, sh.rotation(ref.rot_z(angle), order), rtol=0, atol=1e-11)
    _assert_turns(ref.rot_z(angle), Mz, order, seed=3)


# ------------------------------------------------------------ concrete functions by hand

Y1 = math.sqrt(3.0 / (4.0 * math.pi))  # 0.488603: y_1^-1 = -Y1 y, y_1^0 = Y1 z, y_1^1 = -Y1 x


def _coeffs_of_wx():
    c = np.zeros(4)
    c[3] = -1.0 / Y1
    return c


def test_coefficients_of_wx_really_are_wx():
    d = ref.random_directions(np.random.default_rng(5), 40)
    np.testing.assert_allclose(ref.basis(d, 2) @ _coeffs_of_wx(), d[:, 0], rtol=0, atol=1e-13)


@pytest.mark.parametrize("how", ["rotation", "rotation_z"])
def test_wx_turned_90_degrees_about_z_becomes_wy(how):
    # Turning f(w) = w_x counter-clockwise by 90 deg about +Z gives g(w) = f(R^T w) = w_y.
    M = sh.rotation(ref.rot_z(math.pi / 2), 2) if how == "rotation" else sh.rotation_z(math.pi / 2, 2)
    g = M @ _coeffs_of_wx()
    want = np.zeros(4)
    want[1] = -1.0 / Y1  # w_y
    np.testing.assert_allclose(g, want, rtol=0, atol=1e-13)
    d = ref.random_directions(np.random.default_rng(6), 40)
    np.testing.assert_allclose(ref.basis(d, 2) @ g, d[:, 1], rtol=0, atol=1e-13)


def test_wz_turned_90_degrees_about_x_becomes_minus_wy():
    # R = Rx(90) sends +Z to -Y, so the lobe f = w_z turned by R is g(w) = -w_y.
    c = np.zeros(4)
    c[2] = 1.0 / Y1
    g = sh.rotation(ref.rot_x(math.pi / 2), 2) @ c
    want = np.zeros(4)
    want[1] = 1.0 / Y1  # -w_y = (1/Y1) * (-Y1 w_y)
    np.testing.assert_allclose(g, want, rtol=0, atol=1e-13)


def test_xy_turned_45_degrees_about_z_becomes_half_y2_minus_x2():
    # f = xy = y_2^-2 / 1.092548; g(w) = f(R^T w) = (y^2 - x^2) / 2 = -y_2^2 / (2 * 0.546274)
    k22 = 0.5 * math.sqrt(15.0 / math.pi)  # 1.092548
    k2 = 0.25 * math.sqrt(15.0 / math.pi)  # 0.546274
    c = np.zeros(9)
    c[4] = 1.0 / k22
    for M in (sh.rotation(ref.rot_z(math.pi / 4), 3), sh.rotation_z(math.pi / 4, 3)):
        want = np.zeros(9)
        want[8] = -0.5 / k2
        np.testing.assert_allclose(M @ c, want, rtol=0, atol=1e-13)


def test_rotation_of_a_polynomial_projected_by_quadrature():
    # f is a degree-4 polynomial (band < 5); project f and g(w) = f(R^T w) independently
    # with exact quadrature and scipy's basis, then compare M @ c_f with c_g.
    def f(w):
        x, y, z = w.T
        return x ** 3 * y - 2.0 * z * z * x + y + 0.3 + 0.7 * x * y * z * z

    order = 5
    nodes, weights = ref.sphere_quadrature(12, 24)
    B = ref.basis(nodes, order) * weights[:, None]
    R = _random_rotations(9, 1)[0]
    c_f = B.T @ f(nodes)
    c_g = B.T @ f(nodes @ R)  # rows of nodes @ R are R^T w
    np.testing.assert_allclose(ref.basis(nodes, order) @ c_f, f(nodes), rtol=0, atol=1e-12)  # band-limited
    np.testing.assert_allclose(sh.rotation(R, order) @ c_f, c_g, rtol=0, atol=1e-12)


def test_float32_rotation_still_gives_orthogonal_matrix():
    # Blender hands over float32 matrices: only ~1e-7 orthogonal, yet M must stay orthogonal.
    R = _random_rotations(77, 1)[0].astype(np.float32)
    M = sh.rotation(R, 20)
    np.testing.assert_allclose(M @ M.T, np.eye(400), rtol=0, atol=1e-10)
    np.testing.assert_allclose(M, sh.rotation(R.astype(np.float64), 20), rtol=0, atol=1e-5)


# ------------------------------------------------- sh.rotate: one block, no matrix built

_POSES = {
    "identity": np.eye(3),
    "about z": ref.rot_z(0.7),
    "about z by pi": ref.rot_z(math.pi),
    "x by pi": ref.rot_x(math.pi),
    "y by pi": ref.rot_y(math.pi),
    "x by pi/2": ref.rot_x(math.pi / 2),
    "near z, tilted 1e-9": ref.rot_z(0.3) @ ref.rot_x(1e-9),
    "near flipped, tilted 1e-9": ref.rot_x(math.pi - 1e-9) @ ref.rot_z(1.1),
    "z row at the 1/2 switch": ref.rot_x(math.pi / 3) @ ref.rot_z(0.4),
}


@pytest.mark.parametrize("name", sorted(_POSES))
@pytest.mark.parametrize("order", [1, 2, 5, 12])
def test_rotate_turns_as_the_identity_says(name, order):
    """basis(R d) . rotate(c, R) == basis(d) . c with scipy's basis, at the poses where
    Euler angles degenerate (the ones rotate switches frames at) and random ones."""
    R = _POSES[name]
    rng = np.random.default_rng(order)
    d = ref.random_directions(rng, 64)
    c = rng.standard_normal((order * order, 3))
    lhs = ref.basis(d @ R.T, order) @ sh.rotate(c, R)
    rhs = ref.basis(d, order) @ c
    assert np.abs(lhs - rhs).max() <= 1e-10 * max(1.0, np.abs(rhs).max())


@pytest.mark.parametrize("order", [3, 6, 9])
def test_rotate_is_the_rotation_matrix_times_the_block(order):
    rng = np.random.default_rng(order)
    for R in _random_rotations(7 + order, 50):
        c = rng.standard_normal(order * order)
        np.testing.assert_allclose(sh.rotate(c, R), sh.rotation(R, order) @ c, rtol=0, atol=1e-13)


def test_rotate_refuses_what_rotation_refuses():
    with pytest.raises(ValueError, match="proper rotation"):
        sh.rotate(np.ones(9), np.diag([1.0, 1.0, -1.0]))
    with pytest.raises(ValueError, match="3x3"):
        sh.rotate(np.ones(9), np.eye(4))
    with pytest.raises(ValueError, match="finite"):
        sh.rotate(np.full(9, np.nan), np.eye(3))
    with pytest.raises(ValueError):
        sh.rotate(np.ones(8), np.eye(3))
