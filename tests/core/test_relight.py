"""relight.radiance against explicit loops, and relight.light_in_local_frame's meaning."""

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from prt import relight, transfer

import sh_reference as ref


def _loop_radiance(T, L):
    """Explicit loops: (V, n2[, C]) transfer with (n2', C) light."""
    V, n2 = T.shape[:2]
    C = L.shape[1]
    out = np.zeros((V, C))
    for v in range(V):
        for c in range(C):
            t = T[v, :, c] if T.ndim == 3 else T[v]
            out[v, c] = sum(float(t[j]) * float(L[j, c]) for j in range(n2))
    return out


@pytest.fixture
def rng():
    return np.random.default_rng(1234)


def test_grey_transfer_with_colour_light(rng):
    T = rng.standard_normal((7, 16))
    L = rng.standard_normal((16, 3))
    got = relight.radiance(T, L)
    assert got.shape == (7, 3)
    np.testing.assert_allclose(got, _loop_radiance(T, L), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(got, np.einsum("vj,jc->vc", T, L), rtol=1e-12, atol=1e-12)


def test_colour_transfer_with_colour_light(rng):
    T = rng.standard_normal((6, 9, 3))
    L = rng.standard_normal((9, 3))
    got = relight.radiance(T, L)
    assert got.shape == (6, 3)
    np.testing.assert_allclose(got, _loop_radiance(T, L), rtol=1e-12, atol=1e-12)


def test_single_channel_light_vector(rng):
    T = rng.standard_normal((5, 25))
    L = rng.standard_normal(25)
    got = relight.radiance(T, L)
    assert got.shape == (5, 1)
    np.testing.assert_allclose(got[:, 0], [sum(T[v, j] * L[j] for j in range(25)) for v in range(5)],
                               rtol=1e-12, atol=1e-12)


def test_single_channel_light_vector_with_colour_transfer_of_one_channel(rng):
    T = rng.standard_normal((4, 9, 1))
    L = rng.standard_normal(9)
    np.testing.assert_allclose(relight.radiance(T, L), _loop_radiance(T, L[:, None]), rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("transfer_shape", [(5, 9), (5, 9, 3)])
def test_longer_light_is_truncated(rng, transfer_shape):
    T = rng.standard_normal(transfer_shape)
    L = rng.standard_normal((36, 3))
    np.testing.assert_allclose(relight.radiance(T, L), _loop_radiance(T, L[:9]), rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("transfer_shape", [(5, 16), (5, 16, 3)])
def test_shorter_light_raises(rng, transfer_shape):
    with pytest.raises(ValueError, match="coefficients"):
        relight.radiance(rng.standard_normal(transfer_shape), rng.standard_normal((9, 3)))


@pytest.mark.parametrize("T_shape, L_shape", [
    ((5, 10), (16, 3)),        # transfer not a square count
    ((5, 9), (10, 3)),         # light not a square count
    ((5, 9, 3), (9, 2)),       # channel mismatch
    ((9,), (9, 3)),            # transfer 1-D
    ((2, 5, 9, 3), (9, 3)),    # transfer 4-D
    ((5, 9), (9, 3, 1)),       # light 3-D
])
def test_shape_mismatches_raise(rng, T_shape, L_shape):
    with pytest.raises(ValueError):
        relight.radiance(rng.standard_normal(T_shape), rng.standard_normal(L_shape))


@pytest.mark.parametrize("transfer_shape", [(8, 16), (8, 16, 3)])
@pytest.mark.parametrize("light_dtype", [np.float32, np.float64])
def test_float32_transfer_gives_float32(rng, transfer_shape, light_dtype):
    T = rng.standard_normal(transfer_shape)
    L = rng.standard_normal((16, 3))
    got = relight.radiance(T.astype(np.float32), L.astype(light_dtype))
    assert got.dtype == np.float32
    np.testing.assert_allclose(got, _loop_radiance(T, L), rtol=1e-4, atol=1e-4)


def test_float64_transfer_gives_float64(rng):
    got = relight.radiance(rng.standard_normal((3, 4)), rng.standard_normal((4, 3)).astype(np.float32))
    assert got.dtype == np.float64


@pytest.mark.parametrize("transfer_shape", [(8, 16), (8, 16, 3)])
@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_out_argument_is_written_into(rng, transfer_shape, dtype):
    T = rng.standard_normal(transfer_shape).astype(dtype)
    L = rng.standard_normal((25, 3)).astype(dtype)
    out = np.full((8, 3), np.nan, dtype=dtype)
    got = relight.radiance(T, L, out=out)
    assert got is out
    tol = 1e-4 if dtype == np.float32 else 1e-12
    np.testing.assert_allclose(out, _loop_radiance(T, L), rtol=tol, atol=tol)


# ------------------------------------------------------------------ light in local frame

@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("order", [2, 3, 6])
def test_turned_object_sees_world_light_at_turned_normal(seed, order):
    rng = np.random.default_rng(seed)
    R = Rotation.random(rng=rng).as_matrix()
    L = rng.standard_normal((order * order, 3))
    L[0] += 4.0
    n_local = ref.random_directions(rng, 20)
    n_world = n_local @ R.T  # R @ n for every row
    local = relight.radiance(transfer.unshadowed(n_local, order), relight.light_in_local_frame(L, R))
    world = relight.radiance(transfer.unshadowed(n_world, order), L)
    np.testing.assert_allclose(local, world, rtol=1e-11, atol=1e-11)


def test_local_light_is_world_light_looked_up_through_r():
    # L_local(w) = L_world(R w), evaluated with scipy's basis.
    rng = np.random.default_rng(5)
    order = 7
    R = Rotation.random(rng=rng).as_matrix()
    L = rng.standard_normal(order * order)
    w = ref.random_directions(rng, 50)
    local = relight.light_in_local_frame(L, R)
    np.testing.assert_allclose(ref.basis(w, order) @ local, ref.basis(w @ R.T, order) @ L, rtol=0, atol=1e-11)


def test_local_frame_of_a_concrete_turn():
    # A sun at world +Y; an object turned 90 deg about +Z (local +X -> world +Y) sees it at
    # local +X. Band-1 light f(w) = w_y in the world is w_x in the object's frame.
    y1 = math.sqrt(3.0 / (4.0 * math.pi))
    L = np.zeros(4)
    L[1] = -1.0 / y1  # w_y
    local = relight.light_in_local_frame(L, ref.rot_z(math.pi / 2))
    want = np.zeros(4)
    want[3] = -1.0 / y1  # w_x
    np.testing.assert_allclose(local, want, rtol=0, atol=1e-13)


@pytest.mark.parametrize("L, R", [(np.ones(5), np.eye(3)), (np.ones(4), np.eye(4)),
                                  (np.ones(4), np.diag([1.0, 1.0, -1.0]))])
def test_light_in_local_frame_rejects_bad_input(L, R):
    with pytest.raises(ValueError):
        relight.light_in_local_frame(L, R)


@pytest.mark.parametrize("transfer_shape", [(1, 9), (1, 9, 3)])
def test_out_of_wrong_shape_raises(rng, transfer_shape):
    # A (V, n2, C) result copied into ``out`` would broadcast a wrong shape silently;
    # radiance must refuse it, as numpy's matmul does for the (V, n2) path.
    T = rng.standard_normal(transfer_shape)
    L = rng.standard_normal((9, 3))
    with pytest.raises(ValueError):
        relight.radiance(T, L, out=np.zeros((5, 3)))


# ------------------------------------------------------------- the colours Blender shows

def _coloured(white, albedo):
    """Grey transfer (V, n2) times a grey albedo, or (V, n2, 3) for an RGB one."""
    return white * albedo if np.ndim(albedo) == 0 else white[:, :, None] * np.asarray(albedo)[None, None, :]


@pytest.mark.parametrize("albedo", [0.8, [0.9, 0.5, 0.2]])
def test_relit_colors_are_the_world_space_radiance_times_the_gain(rng, albedo):
    """An unshadowed transfer baked in the object's frame and relit through the object's
    rotation equals the same transfer at the world normals under the world light."""
    order = 4
    R = Rotation.random(rng=rng).as_matrix()
    n_local = ref.random_directions(rng, 30)
    local_t = _coloured(transfer.unshadowed(n_local, order), albedo).astype(np.float32)
    L = rng.standard_normal((25, 3))  # longer than the transfer: truncated
    L[0] += 5.0
    got = relight.relit_colors(local_t, L, R, exposure=1.5)
    assert got.dtype == np.float32 and got.shape == (30, 3)
    want = 2.0 ** 1.5 * _loop_radiance(_coloured(transfer.unshadowed(n_local @ R.T, order), albedo), L[:16])
    np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize("shape", [(50, 9), (50, 9, 3)])
def test_packed_transfer_and_strided_out_give_the_same_bytes(rng, shape):
    T = rng.standard_normal(shape).astype(np.float32)
    L = rng.standard_normal((9, 3))
    R = Rotation.random(rng=rng).as_matrix()
    plain = relight.relit_colors(T, L, R, exposure=-0.5)
    rgba = np.full((50, 4), 7.0, dtype=np.float32)
    packed = relight.PackedTransfer(T)
    assert (packed.order, packed.channels, packed.count) == (3, 1 if len(shape) == 2 else 3, 50)
    out = relight.relit_colors(packed, L, R, exposure=-0.5, out=rgba[:, :3])
    assert np.shares_memory(out, rgba)
    np.testing.assert_array_equal(rgba[:, :3], plain)
    assert np.all(rgba[:, 3] == 7.0)  # alpha untouched


def test_relit_colors_reject_bad_input(rng):
    T = rng.standard_normal((4, 9)).astype(np.float32)
    with pytest.raises(ValueError, match="at least 9"):
        relight.relit_colors(T, np.ones((4, 3)), np.eye(3))
    with pytest.raises(ValueError, match="exposure"):
        relight.relit_colors(T, np.ones((9, 3)), np.eye(3), exposure=float("nan"))
    with pytest.raises(ValueError, match="proper rotation"):
        relight.relit_colors(T, np.ones((9, 3)), np.diag([1.0, 1.0, -1.0]))


def test_light_only_is_the_light_arriving(rng):
    """Under uniform radiance 1 an unoccluded vertex receives 1 whatever its albedo
    (radiance / albedo); where the albedo is 0 the light is unknown: 0."""
    normals = ref.random_directions(rng, 12)
    albedo = np.column_stack([np.linspace(0.0, 1.0, 12), np.full(12, 0.5), np.full(12, 0.25)])
    T = (transfer.unshadowed(normals, 3)[:, :, None] * albedo[:, None, :]).astype(np.float32)
    L = np.zeros((9, 3))
    L[0] = math.sqrt(4.0 * math.pi)
    surface = relight.Surface(albedo, normals)
    radiance = relight.relit_colors(T, L, np.eye(3), surface=surface)
    light = relight.relit_colors(T, L, np.eye(3), surface=surface, light_only=True)
    np.testing.assert_allclose(radiance, albedo, rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(light[1:], 1.0, rtol=1e-6)
    assert light[0, 0] == 0.0 and abs(light[0, 1] - 1.0) < 1e-6
    with pytest.raises(ValueError, match="surface"):
        relight.relit_colors(T, L, np.eye(3), light_only=True)


# --------------------------------------------------------- directional lights, all at once

@pytest.mark.parametrize("channels", [1, 3])
@pytest.mark.parametrize("bounces", [False, True])
def test_lights_radiance_is_each_light_summed_by_a_loop(rng, channels, bounces):
    """Several lights, some shadowed, one below every normal's horizon, relit in one
    pass, equal the sum over lights and vertices of albedo / pi E max(n . l, 0) vis,
    plus, with bounces, max(bounced . sum_k E_k y(R^T d_k), 0) with scipy's basis."""
    count, order = 40, 4
    normals = ref.random_directions(rng, count)
    normals[3] = 0.0  # a vertex with no normal is never lit directly
    albedo = rng.uniform(0.1, 0.9, (count, channels))
    R = Rotation.random(rng=rng).as_matrix()
    directions = ref.random_directions(rng, 3)
    irradiance = rng.uniform(0.5, 30.0, (3, channels))
    visible = [None, rng.random(count) > 0.4, np.zeros(count, bool)]
    bounced = rng.standard_normal((count, order * order) + ((channels,) if channels > 1 else ())) * 0.1
    lights = [relight.DirectionalLight(d, e, v) for d, e, v in zip(directions, irradiance, visible, strict=True)]
    surface = relight.Surface(albedo, normals, relight.PackedTransfer(bounced) if bounces else None)
    got = relight.lights_radiance(surface, lights, R, gain=2.0)
    want = np.zeros((count, channels))
    for v in range(count):
        coeffs = np.zeros((order * order, channels))
        for d, e, vis in zip(directions, irradiance, visible, strict=True):
            local = R.T @ d
            seen = 1.0 if vis is None else float(vis[v])
            want[v] += albedo[v] / math.pi * e * max(float(normals[v] @ local), 0.0) * seen
            coeffs += ref.basis(local[None], order)[0][:, None] * e[None, :]
        if bounces:
            b = bounced[v] if channels > 1 else bounced[v][:, None]
            want[v] += np.maximum(np.einsum("jc,jc->c", np.broadcast_to(b, coeffs.shape), coeffs), 0.0)
    assert got.dtype == np.float32
    np.testing.assert_allclose(got, 2.0 * want, rtol=1e-6, atol=1e-6 * np.abs(want).max())


def test_a_grey_light_on_a_coloured_albedo_lights_each_channel(rng):
    normals = ref.random_directions(rng, 10)
    albedo = rng.uniform(0.1, 0.9, (10, 3))
    d = np.array([0.0, 0.0, 1.0])
    got = relight.lights_radiance(relight.Surface(albedo, normals), [relight.DirectionalLight(d, np.array([2.0]))],
                                  np.eye(3))
    want = albedo / math.pi * 2.0 * np.maximum(normals @ d, 0.0)[:, None]
    np.testing.assert_allclose(got, want, rtol=1e-6, atol=1e-7)
