"""prt.shapes: the per-vertex turn against scipy's SH, the local frames, and the blend's
exactness at baked shapes and under rigid motion."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from prt import sh, shapes

from sh_reference import basis, random_directions

ORDER = 5


def _rotations(rng, count):
    return Rotation.random(count, random_state=rng.integers(1 << 31)).as_matrix()


def _rz(a):
    return Rotation.from_euler("z", a).as_matrix()


def _ry(b):
    return Rotation.from_euler("y", b).as_matrix()


@pytest.mark.parametrize("special", ["random", "identity", "half_turn_y", "tiny_tilt"])
def test_zyz_pairs_rebuild_each_rotation(special):
    rng = np.random.default_rng(1)
    r = _rotations(rng, 50)
    if special == "identity":
        r[:] = np.eye(3)
    elif special == "half_turn_y":
        r = np.einsum("ij,vjk->vik", _ry(np.pi), _rotations(rng, 50) * 0 + _rz(0.7))
    elif special == "tiny_tilt":
        r = np.stack([_rz(0.3) @ _ry(1e-12) @ _rz(-1.1)] * 50)
    (ca, sa), (cb, sb), (cg, sg) = shapes.zyz_pairs(r)
    for v in range(len(r)):
        rebuilt = _rz(np.arctan2(sa[v], ca[v])) @ _ry(np.arctan2(sb[v], cb[v])) @ _rz(np.arctan2(sg[v], cg[v]))
        assert np.abs(rebuilt - r[v]).max() < 1e-9


def test_a_blend_turns_every_vertex_by_its_frame_as_scipy_says():
    """Two equal shapes in the identity frame, blended half and half and shown in frame
    R_v: each vertex's function becomes f(R_v^T w), checked at random directions with
    scipy's SH (float32 within 1e-5 of the function's size)."""
    rng = np.random.default_rng(2)
    count = 40
    t = rng.standard_normal((count, ORDER * ORDER))
    eye = np.broadcast_to(np.eye(3), (count, 3, 3))
    blend = shapes.ShapeTransfers([t, t], [eye, eye])
    r = _rotations(rng, count)
    packed = blend.blend([0.5, 0.5], shapes.zyz_pairs(r))
    turned = packed.blocks[0]
    dirs = random_directions(rng, 64)
    for v in range(count):
        expected = basis(dirs @ r[v], ORDER) @ t[v]  # f(R^T w): rows of dirs @ R are R^T w
        got = basis(dirs, ORDER) @ turned[v]
        assert np.abs(got - expected).max() < 1e-5 * np.abs(t[v]).sum()


def test_rgb_transfer_turns_each_channel_alike():
    rng = np.random.default_rng(3)
    count = 30
    t = rng.standard_normal((count, ORDER * ORDER, 3))
    eye = np.broadcast_to(np.eye(3), (count, 3, 3))
    r = _rotations(rng, count)
    packed = shapes.ShapeTransfers([t, t], [eye, eye]).blend([0.25, 0.75], shapes.zyz_pairs(r))
    for c in range(3):
        grey = shapes.ShapeTransfers([t[:, :, c], t[:, :, c]], [eye, eye]).blend([0.25, 0.75], shapes.zyz_pairs(r))
        assert np.array_equal(packed.blocks[c], grey.blocks[0])


def test_one_baked_shape_exactly_is_its_own_transfer_bit_for_bit():
    rng = np.random.default_rng(4)
    t0, t1 = (rng.standard_normal((20, ORDER * ORDER)).astype(np.float32) for _ in range(2))
    f = _rotations(rng, 20)
    blend = shapes.ShapeTransfers([t0, t1], [f, f])
    assert np.array_equal(blend.blend([1.0, 0.0], None).blocks[0], t0)
    assert np.array_equal(blend.blend([0.0, 1.0], None).blocks[0], t1)
    with pytest.raises(ValueError, match="frames"):
        blend.blend([0.5, 0.5], None)
    with pytest.raises(ValueError, match="2 finite coefficients"):
        blend.blend([0.5, np.nan], shapes.zyz_pairs(f))


def test_a_rigid_turn_of_the_surface_is_undone_and_the_blend_is_continuous():
    """Shape 1 is shape 0 turned by R, surface and light lobes alike: shown at shape 0's
    frames, any blend of the two is shape 0's transfer; shown turned by R it is shape
    1's; and toward c = (0, 1) with frames toward shape 1's the blend tends to T1."""
    rng = np.random.default_rng(5)
    count = 25
    t0 = rng.standard_normal((count, ORDER * ORDER))
    f0 = _rotations(rng, count)
    turn = Rotation.from_rotvec([0.0, 1.2, 0.4]).as_matrix()
    t1 = sh.rotate_all(t0, turn)
    f1 = np.einsum("ij,vjk->vik", turn, f0)
    blend = shapes.ShapeTransfers([t0, t1], [f0, f1])
    for c in (0.3, 0.5, 0.9):
        assert np.abs(blend.blend([1.0 - c, c], shapes.zyz_pairs(f0)).blocks[0] - t0).max() < 1e-5
        assert np.abs(blend.blend([1.0 - c, c], shapes.zyz_pairs(f1)).blocks[0] - t1).max() < 1e-5
    near = blend.blend([1e-7, 1.0 - 1e-7], shapes.zyz_pairs(f1)).blocks[0]
    assert np.abs(near - t1).max() < 1e-5


def test_local_frames_are_right_handed_carry_the_normal_and_turn_with_the_mesh():
    rng = np.random.default_rng(6)
    p = rng.standard_normal((30, 3))
    n = random_directions(rng, 30)
    nbr = np.roll(np.arange(30), 1)
    f = shapes.local_frames(shapes.edges_to(p, nbr), n)
    assert np.abs(np.einsum("vji,vjk->vik", f, f) - np.eye(3)).max() < 1e-12
    assert np.allclose(np.linalg.det(f), 1.0)
    assert np.abs(f[:, :, 2] - n).max() < 1e-12
    r = _rotations(rng, 1)[0]
    turned = shapes.local_frames(shapes.edges_to(p @ r.T + 5.0, nbr), n @ r.T)
    assert np.abs(turned - np.einsum("ij,vjk->vik", r, f)).max() < 1e-9
    lonely = shapes.local_frames(np.zeros((3, 3)), np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]))
    assert np.allclose(lonely[1], np.eye(3)) and np.allclose(np.linalg.det(lonely), 1.0)


def test_frame_pairs_are_the_frames_pairs_in_float32():
    rng = np.random.default_rng(7)
    p = rng.standard_normal((200, 3))
    n = random_directions(rng, 200)
    n[:3] = [[0.0, 0.0, 1.0], [0.0, 0.0, -1.0], [0.0, 0.0, 0.0]]
    edges = shapes.edges_to(p, np.roll(np.arange(200), 1))
    fast = shapes.frame_pairs(edges, n)
    slow = shapes.zyz_pairs(shapes.local_frames(edges, n))
    for (c1, s1), (c2, s2) in zip(fast, slow, strict=True):
        assert c1.dtype == np.float32
        assert np.abs(c1 - c2).max() < 1e-5 and np.abs(s1 - s2).max() < 1e-5


def _zyz(pairs):
    """(V, 3, 3) Rz(alpha) Ry(beta) Rz(gamma) from (cos, sin) pairs."""
    (ca, sa), (cb, sb), (cg, sg) = (tuple(np.asarray(x, dtype=np.float64) for x in pair) for pair in pairs)
    z = lambda c, s: np.stack([np.stack([c, -s, 0 * c], -1), np.stack([s, c, 0 * c], -1),  # noqa: E731
                               np.stack([0 * c, 0 * c, 1 + 0 * c], -1)], -2)
    y = np.stack([np.stack([cb, 0 * cb, sb], -1), np.stack([0 * cb, 1 + 0 * cb, 0 * cb], -1),
                  np.stack([-sb, 0 * cb, cb], -1)], -2)
    return z(ca, sa) @ y @ z(cg, sg)


def test_frame_pairs_near_a_pole_are_finite_and_the_frames_in_float32():
    """A normal a few float32 ulps off the pole (a blend of folds meeting at a crease):
    the ZYZ split would divide rounded-away entries by each other; the turn stays the
    frame's, within float32."""
    n = np.array([[-1.5e-8, 0.0, 1.0], [1e-6, 2e-7, 1.0], [3e-5, 0.0, -1.0], [2e-4, 1e-4, 1.0]])
    n /= np.linalg.norm(n, axis=1)[:, None]
    edges = np.array([[-0.03, 0.0, 0.04], [0.05, 0.0, 0.0], [0.0, 0.05, 0.0], [0.05, 0.05, 0.0]])
    fast = shapes.frame_pairs(edges.astype(np.float32), n.astype(np.float32))
    assert all(np.all(np.isfinite(x)) for pair in fast for x in pair)
    assert np.abs(_zyz(fast) - shapes.local_frames(edges, n)).max() < 1e-4


def test_neighbours_are_each_vertexs_first_edge():
    got = shapes.neighbours([[0, 1], [1, 2], [3, 1]], 5)
    assert got.tolist() == [1, 0, 1, 1, 4]


def test_key_and_frame_coefficients():
    ones = [(0, 1.0), (1, 1.0)]
    assert shapes.key_coefficients([0.5, 0.25], ones).tolist() == [0.25, 0.5, 0.25]
    assert shapes.key_coefficients([1.0, 0.0], ones).tolist() == [0.0, 1.0, 0.0]
    assert shapes.key_coefficients([-0.5, 2.0], ones).tolist() == [-0.5, -0.5, 2.0]
    # Key 0 with an in-between at 1/3 and 2/3: piecewise linear along its samples, each exact.
    third = np.float32(1 / 3).item()
    steps = [(0, third), (0, 2 * third), (0, 1.0), (1, 1.0)]
    assert shapes.key_coefficients([third, 0.0], steps).tolist() == [0.0, 1.0, 0.0, 0.0, 0.0]
    assert shapes.key_coefficients([0.5, 0.0], steps) == pytest.approx([0.0, 0.5, 0.5, 0.0, 0.0])
    got = shapes.key_coefficients([0.1, 1.0], steps)
    assert got == pytest.approx([1.0 - 0.1 / third - 1.0, 0.1 / third, 0.0, 0.0, 1.0])
    assert shapes.key_coefficients([1.5, 0.0], steps) == pytest.approx([0.0, 0.0, -0.5 / third, 1.0 + 0.5 / third,
                                                                        0.0])
    with pytest.raises(ValueError, match="no baked shape"):
        shapes.key_coefficients([0.0, 0.5], [(0, 1.0)])
    assert shapes.frame_coefficients([1, 6, 11], 6).tolist() == [0.0, 1.0, 0.0]
    assert shapes.frame_coefficients([1, 6, 11], 7).tolist() == pytest.approx([0.0, 0.8, 0.2])
    assert shapes.frame_coefficients([1, 6, 11], 1).tolist() == [1.0, 0.0, 0.0]
    assert shapes.frame_coefficients([1, 6, 11], 12) is None
    with pytest.raises(ValueError, match="ascending"):
        shapes.frame_coefficients([3, 1], 2)


def test_baked_shapes_blend_normals_edges_and_transfers_alike():
    """``BakedShapes.shown`` blends normals and edges into the shown frames and turns
    the blended transfers into them, the bounced part alike; a pure shape is its own
    arrays."""
    rng = np.random.default_rng(8)
    count, shapes_count = 301, 3
    normals = [random_directions(rng, count) for _ in range(shapes_count)]
    edges = [rng.standard_normal((count, 3)) for _ in range(shapes_count)]
    transfers = [rng.standard_normal((count, ORDER * ORDER, 3)) for _ in range(shapes_count)]
    bounced = [0.5 * t for t in transfers]
    c = np.array([0.2, 0.5, 0.3])
    many = shapes.BakedShapes(transfers, normals, edges, bounced).shown(c)
    n = sum(w * x for w, x in zip(c, normals, strict=True))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    assert np.abs(many.normals - n).max() < 1e-6
    frames = shapes.local_frames(sum(w * x for w, x in zip(c, edges, strict=True)), n)
    alone = shapes.ShapeTransfers(transfers, [shapes.local_frames(e, x) for e, x in zip(edges, normals, strict=True)])
    reference = alone.blend(c, shapes.zyz_pairs(frames))
    for got in (many,):
        assert got.pure == -1
        for ch in range(3):
            assert np.abs(got.transfer.blocks[ch] - reference.blocks[ch]).max() < 1e-5
            assert np.abs(got.bounced.blocks[ch] - 0.5 * reference.blocks[ch]).max() < 1e-5
    exact = shapes.BakedShapes(transfers, normals, edges, bounced).shown([0.0, 1.0, 0.0])
    assert exact.pure == 1
    assert np.array_equal(exact.transfer.blocks[0], transfers[1][:, :, 0].astype(np.float32))
    assert np.array_equal(exact.normals, normals[1].astype(np.float32))


@pytest.mark.parametrize("diagonal, shear", [("falling", 0.1), ("rising", -0.1)])
def test_two_keys_baked_together_blend_over_triangles_as_scipy_interpolates(diagonal, shear):
    """Keys 0 and 1 baked alone at 0.5 and 1 and together on that grid, key 2 alone at 1:
    a quantity baked per shape, blended by the coefficients, is scipy's linear
    interpolation over the pair's grid split along ``diagonal`` (Delaunay on the grid
    sheared so that diagonal is the shorter: barycentric weights do not change under
    the shear) plus key 2's linear part; exact at grid shapes."""
    from scipy.interpolate import LinearNDInterpolator

    grid = [0.0, 0.5, 1.0]
    samples: list = [(0, 0.5), (0, 1.0), (1, 0.5), (1, 1.0), (2, 1.0)]
    samples += [((0, a), (1, b)) for a in grid[1:] for b in grid[1:]]
    shape_at = {(0.0, 0.0): 0, (0.5, 0.0): 1, (1.0, 0.0): 2, (0.0, 0.5): 3, (0.0, 1.0): 4}
    shape_at.update({(s[0][1], s[1][1]): j for j, s in enumerate(samples, start=1) if j > 5})
    table = np.random.default_rng(7).normal(size=(3, 3))  # the quantity at (key 0, key 1), key 2 at 0
    lift = 0.37  # key 2 alone at 1 adds this (it does not meet the others)
    baked = np.zeros(len(samples) + 1)
    for (a, b), j in shape_at.items():
        baked[j] = table[grid.index(a), grid.index(b)]
    baked[5] = table[0, 0] + lift
    points = [(a + shear * b, b) for a in grid for b in grid]
    reference = LinearNDInterpolator(points, [table[i, j] for i in range(3) for j in range(3)])
    way = {(0, 1): diagonal}
    for a, b, k in [(0.3, 0.8, 0.0), (0.5, 0.5, 0.0), (0.9, 0.2, 0.5), (0.7, 0.6, 0.0), (0.25, 0.0, 1.0),
                    (0.1, 0.45, 0.0)]:
        c = shapes.key_coefficients([a, b, k], samples, way)
        assert c.sum() == pytest.approx(1.0)
        assert c @ baked == pytest.approx(reference(a + shear * b, b)[()] + k * lift, abs=1e-12)
    exact = shapes.key_coefficients([0.5, 1.0, 0.0], samples, way)
    assert exact.tolist() == [1.0 if j == shape_at[(0.5, 1.0)] else 0.0 for j in range(len(baked))]
    with pytest.raises(ValueError, match="not at 1 and 0.5"):
        shapes.key_coefficients([0.9, 0.4, 0.0], samples[:-2] + samples[-1:], way)
    with pytest.raises(ValueError, match="say how their cells are split"):
        shapes.key_coefficients([0.9, 0.4, 0.0], samples)
