"""frames: Blender's XYZ Euler against scipy, rotation_part's polar decomposition."""

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from prt import frames

import sh_reference as ref

ANGLES = [(0.0, 0.0, 0.0), (0.3, -0.7, 1.9), (math.pi / 2, 0.0, 0.0), (0.0, math.pi / 2, 0.0),
          (1.0, math.pi / 2, -0.5), (math.pi, math.pi, math.pi), (-2.9, 0.1, 12.0)]


@pytest.mark.parametrize("angles", ANGLES)
def test_euler_xyz_matches_scipy_extrinsic_xyz(angles):
    np.testing.assert_allclose(frames.euler_xyz(angles), Rotation.from_euler("xyz", angles).as_matrix(),
                               rtol=0, atol=1e-14)


def test_euler_xyz_random_and_order_of_factors():
    rng = np.random.default_rng(0)
    for a, b, c in rng.uniform(-math.pi, math.pi, (20, 3)):
        R = frames.euler_xyz((a, b, c))
        np.testing.assert_allclose(R, Rotation.from_euler("xyz", [a, b, c]).as_matrix(), rtol=0, atol=1e-14)
        np.testing.assert_allclose(R, ref.rot_z(c) @ ref.rot_y(b) @ ref.rot_x(a), rtol=0, atol=1e-14)


def test_euler_xyz_single_axis_is_counter_clockwise():
    np.testing.assert_allclose(frames.euler_xyz((0, 0, math.pi / 2)) @ [1.0, 0, 0], [0, 1.0, 0], atol=1e-15)
    np.testing.assert_allclose(frames.euler_xyz((math.pi / 2, 0, 0)) @ [0, 1.0, 0], [0, 0, 1.0], atol=1e-15)
    np.testing.assert_allclose(frames.euler_xyz((0, math.pi / 2, 0)) @ [0, 0, 1.0], [1.0, 0, 0], atol=1e-15)


@pytest.mark.parametrize("angles", [(1.0, 2.0), (1.0, 2.0, 3.0, 4.0), (np.nan, 0, 0), (0, np.inf, 0)])
def test_euler_xyz_rejects_bad_angles(angles):
    with pytest.raises(ValueError, match="angles"):
        frames.euler_xyz(angles)


@pytest.mark.parametrize("scale", [(1.0, 1.0, 1.0), (2.0, 0.5, 3.0), (1e-3, 1e3, 1.0), (5.0, 5.0, 5.0)])
def test_rotation_part_removes_positive_scale(scale):
    rng = np.random.default_rng(int(sum(scale) * 10))
    for R in Rotation.random(4, rng=rng).as_matrix():
        np.testing.assert_allclose(frames.rotation_part(R @ np.diag(scale)), R, rtol=0, atol=1e-12)


def test_rotation_part_of_4x4_world_matrix():
    R = Rotation.from_euler("xyz", [0.4, -1.2, 2.2]).as_matrix()
    m = np.eye(4)
    m[:3, :3] = R @ np.diag([2.0, 3.0, 0.25])
    m[:3, 3] = [10.0, -4.0, 7.0]
    np.testing.assert_allclose(frames.rotation_part(m), R, rtol=0, atol=1e-12)


def test_rotation_part_of_float32_blender_matrix():
    R = Rotation.from_euler("xyz", [0.1, 0.2, 0.3]).as_matrix()
    got = frames.rotation_part((R * 2.0).astype(np.float32))
    np.testing.assert_allclose(got @ got.T, np.eye(3), rtol=0, atol=1e-12)
    np.testing.assert_allclose(got, R, rtol=0, atol=1e-6)


@pytest.mark.parametrize("scale", [(-1.0, 1.0, 1.0), (1.0, -2.0, 3.0), (-1.0, -1.0, -1.0)])
def test_rotation_part_of_mirrored_matrix_is_a_proper_rotation(scale):
    R = Rotation.from_euler("xyz", [0.7, 0.1, -0.4]).as_matrix()
    got = frames.rotation_part(R @ np.diag(scale))
    np.testing.assert_allclose(got @ got.T, np.eye(3), rtol=0, atol=1e-12)
    assert np.linalg.det(got) == pytest.approx(1.0, abs=1e-12)


@pytest.mark.parametrize("matrix", [
    np.zeros((3, 3)),
    np.diag([1.0, 1.0, 0.0]),
    np.diag([1.0, 1e-14, 1.0]),
    np.array([[1.0, 2.0, 3.0], [2.0, 4.0, 6.0], [0.0, 0.0, 1.0]]),
    np.diag([0.0, 0.0, 0.0, 1.0]),
])
def test_rotation_part_of_singular_matrix_raises(matrix):
    with pytest.raises(ValueError, match="singular"):
        frames.rotation_part(matrix)


@pytest.mark.parametrize("matrix", [np.eye(2), np.eye(3, 4), np.full((3, 3), np.nan), np.ones(9)])
def test_rotation_part_rejects_bad_shape_or_values(matrix):
    with pytest.raises(ValueError, match="matrix"):
        frames.rotation_part(matrix)


def test_normal_matrix_keeps_normals_perpendicular():
    rng = np.random.default_rng(3)
    m = Rotation.random(rng=rng).as_matrix() @ np.diag([2.0, 0.5, 3.0])
    tangent = np.array([1.0, -1.0, 0.0])
    normal = np.array([1.0, 1.0, 0.5])
    normal -= tangent * (normal @ tangent) / (tangent @ tangent)
    assert abs(normal @ tangent) < 1e-15
    assert abs((frames.normal_matrix(m) @ normal) @ (m @ tangent)) < 1e-12
    np.testing.assert_allclose(frames.normal_matrix(m), np.linalg.inv(m).T, rtol=1e-12, atol=1e-14)


@pytest.mark.parametrize("mirror", [np.diag([-1.0, 1.0, 1.0]), np.diag([2.0, -2.0, 2.0]), -np.eye(3)])
def test_rotation_part_of_a_mirrored_object_turns_with_it(mirror):
    """R^T rotation_part(R @ M) must not depend on R: the frame a mirrored object's
    transfer is stored in stays attached to the object as it turns."""
    from scipy.spatial.transform import Rotation
    turns = Rotation.random(8, random_state=3).as_matrix()
    first = turns[0].T @ frames.rotation_part(turns[0] @ mirror)
    for r in turns[1:]:
        np.testing.assert_allclose(r.T @ frames.rotation_part(r @ mirror), first, atol=1e-9)
    assert np.linalg.det(first) > 0


def test_stretch_is_scipys_polar_factor_without_its_size():
    """frames.stretch against scipy.linalg.polar (right factor, M = U P), divided by
    det(P)^(1/3); turning, mirroring or scaling uniformly leaves it, a non-uniform scale
    or a shear does not."""
    from scipy.linalg import polar
    rng = np.random.default_rng(3)
    for _ in range(10):
        m = rng.normal(size=(3, 3))
        _, p = polar(m, side="right")
        np.testing.assert_allclose(frames.stretch(m), p / np.cbrt(np.linalg.det(p)), atol=1e-12)
        turned = 2.7 * Rotation.random(random_state=rng).as_matrix() @ m
        np.testing.assert_allclose(frames.stretch(turned), frames.stretch(m), atol=1e-12)
        mirrored = np.diag([-1.0, 1.0, 1.0]) @ m
        np.testing.assert_allclose(frames.stretch(mirrored), frames.stretch(m), atol=1e-12)
        assert np.abs(frames.stretch(m @ np.diag([1.0, 1.0, 1.3])) - frames.stretch(m)).max() > 0.01
    np.testing.assert_allclose(frames.stretch(np.diag([3.0, 3.0, 3.0])), np.eye(3), atol=1e-15)
    with pytest.raises(ValueError, match="singular"):
        frames.stretch(np.diag([1.0, 0.0, 1.0]))
