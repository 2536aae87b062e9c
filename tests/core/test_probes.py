"""Lamps through SH probes (``prt.probes``) against closed forms: the trilinear blend
reproduces any multilinear function; the light a surface facing a lamp gets is each
lamp's inverse-square closed form; a lamp's light through probes and an unshadowed
cosine transfer is E max(n . l, 0) albedo / pi at each receiver's own position; the
grid follows the lamps' distance and stays within its budget; the brightest lamps are
the exact ones."""

import math

import numpy as np
import pytest

from prt import lamps, probes, relight, sh


def _at(location, axes=None):
    m = np.eye(4)
    m[:3, :3] = np.eye(3) if axes is None else axes
    m[:3, 3] = location
    return m


def _box(count=300, seed=0, half=0.5):
    return np.random.default_rng(seed).uniform(-half, half, (count, 3))


def test_the_blend_reproduces_multilinear_functions_exactly():
    grid = probes.Grid(np.array([-1.0, -2.0, 0.5]), np.array([0.5, 1.0, 0.25]), (5, 5, 3))

    def f(p):
        x, y, z = p[:, 0], p[:, 1], p[:, 2]
        return np.stack([1.0 + 2.0 * x - y + 0.5 * z + x * y - 3.0 * y * z + 0.7 * x * y * z, x * z], axis=1)

    inside = np.column_stack([np.random.default_rng(1).uniform(lo, lo + 2.0 * s * (n - 1) / 2, 400)
                              for lo, s, n in zip([-1.0, -2.0, 0.5], [0.5, 1.0, 0.25], (5, 5, 3), strict=True)])
    got = grid.blend(f(grid.points), inside)
    np.testing.assert_allclose(got, f(inside), atol=1e-12)


def test_a_flat_grid_blends_in_the_plane():
    points = np.column_stack([_box(200)[:, :2], np.zeros(200)])
    grid = probes.grid_over([lamps.Lamp("POINT", _at((0, 0, 3)), [100.0, 100.0, 100.0])], points)
    assert grid.shape[2] == 1 and grid.spacing[2] == 0.0
    linear = grid.points @ np.array([1.0, -2.0, 0.0])
    np.testing.assert_allclose(grid.blend(linear, points), points @ np.array([1.0, -2.0, 0.0]), atol=1e-12)


@pytest.mark.parametrize("settings, formula", [
    ({"kind": "POINT"}, lambda d, cos_spot: 100.0 / (4 * math.pi * d * d)),
    ({"kind": "POINT", "radius": 0.3}, lambda d, cos_spot: 100.0 / (4 * math.pi * (d * d + 0.09))),
    ({"kind": "POINT", "radius": 0.3, "soft_falloff": False}, lambda d, cos_spot: 100.0 / (4 * math.pi * d * d)),
    ({"kind": "SPOT", "spot_size": math.radians(60), "spot_blend": 0.0},
     lambda d, cos_spot: 100.0 / (4 * math.pi * d * d) * (cos_spot > math.cos(math.radians(30)))),
])
def test_the_light_facing_a_lamp_is_its_inverse_square_law(settings, formula):
    lamp = lamps.Lamp(matrix=_at((0.2, -0.1, 2.0)), power=[100.0, 100.0, 100.0], **settings)
    points = _box(500, seed=2, half=1.0)
    light, toward = lamps.facing_light(lamp, points)
    t = np.array([0.2, -0.1, 2.0]) - points
    d = np.linalg.norm(t, axis=1)
    cos_spot = t[:, 2] / d  # the spot points down, -Z, toward the points below it
    np.testing.assert_allclose(toward, t / d[:, None], atol=1e-12)
    np.testing.assert_allclose(light[:, 0], formula(d, cos_spot), rtol=1e-12)


def test_a_small_area_lamp_far_away_is_its_form_factor():
    lamp = lamps.Lamp("AREA", _at((0.0, 0.0, 10.0)), [200.0, 200.0, 200.0], size=0.2)
    points = _box(50, seed=3)
    light, toward = lamps.facing_light(lamp, points)
    exact = lamps.irradiance(lamp, points, toward)  # Lambert's polygon form factor, facing the lamp
    np.testing.assert_allclose(light, exact.irradiance, rtol=2e-3)


def test_the_brightest_lamps_are_exact():
    near = lamps.Lamp("POINT", _at((0, 0, 1.5)), [10.0] * 3, name="near")
    far = lamps.Lamp("POINT", _at((0, 0, 30.0)), [1000.0] * 3, name="far")  # 100x the power, 400x the distance^2
    behind = lamps.Lamp("SPOT", _at((0, 0, -1.5), np.diag([1.0, 1.0, -1.0])), [50.0] * 3, spot_size=0.3,
                        name="pointing away")
    medium = lamps.Lamp("POINT", _at((3.0, 0, 0)), [40.0] * 3, name="medium")
    found = [far, near, behind, medium]
    exact, probed = probes.choose(found, _box(), 2)
    assert [lamp.name for lamp in exact] == ["near", "medium"]
    assert [lamp.name for lamp in probed] == ["far", "pointing away"]
    assert probes.choose(found, _box(), 4) == (found, [])
    assert probes.choose(found, _box(), 0) == ([], found)
    with pytest.raises(ValueError, match=">= 0"):
        probes.choose(found, _box(), -1)


def test_the_grid_follows_the_nearest_lamp():
    points = _box(400, half=0.5)
    cells = []
    for distance in (8.0, 4.0, 2.0):
        grid = probes.grid_over([lamps.Lamp("POINT", _at((0.5 + distance, 0, 0)), [100.0] * 3)], points)
        cells.append(grid.shape[0] - 1)
    # spacing = distance / 4 over a 1 m box: 1 m / 2 m, 1 m / 1 m, 1 m / 0.5 m
    assert cells == [1, 1, 2] or cells == [1, 1, 3]
    grid = probes.grid_over([lamps.Lamp("POINT", _at((0.6, 0, 0)), [100.0] * 3)], points)
    assert grid.shape == (probes.MAX_CELLS + 1,) * 3


def test_ten_thousand_lamps_stay_within_the_budget():
    rng = np.random.default_rng(4)
    many = [lamps.Lamp("POINT", _at(p), [1.0] * 3) for p in rng.uniform(-0.6, 0.6, (10_000, 3))]
    grid = probes.grid_over(many, _box())
    assert int(np.prod(grid.shape)) * len(many) <= probes.BUDGET
    assert min(grid.shape) >= 2


@pytest.mark.parametrize("kind", ["POINT", "SPOT"])
def test_a_lamp_through_probes_and_a_cosine_transfer_is_the_inverse_square_law(kind):
    """Light from a lamp 3 m from a 1 m box, through the probes, times each receiver's
    unshadowed diffuse transfer (albedo / pi x A_l y_lm(n), order 12): the exact
    E(x) max(n . l(x), 0) albedo / pi, within the blend's and the SH's error."""
    order = 12
    lamp = lamps.Lamp(kind, _at((0.0, 0.0, 3.5)), [300.0, 200.0, 100.0], spot_size=math.radians(120),
                      spot_blend=0.5)
    x = _box(600, seed=5)
    n = sh.unit_vectors(np.random.default_rng(6).normal(size=(600, 3)) + [0.0, 0.0, 1.5])
    albedo = 0.8
    transfer = albedo / math.pi * sh.per_coefficient(sh.clamped_cosine(order), order)[None, :] * sh.basis(n, order)
    got = probes.probe_light([lamp], x, np.eye(3), order)
    colors = relight.probes_radiance(relight.PackedTransfer(transfer.astype(np.float32)), got)
    e, toward = lamps.facing_light(lamp, x)
    cos = np.einsum("vd,vd->v", n, toward)
    expected = albedo / math.pi * e * np.maximum(cos, 0.0)[:, None]
    lit = cos > 0.3
    scale = albedo / math.pi * e[lit].max(axis=0)
    assert np.max(np.abs(colors[lit] - expected[lit]) / scale) < 0.03


def test_probe_radiance_is_each_vertex_dot_its_own_light():
    rng = np.random.default_rng(7)
    grey = rng.normal(size=(50, 16))
    rgb = rng.normal(size=(50, 16, 3))
    light = rng.normal(size=(50, 25, 3))
    got = probes.ProbeLight(light.astype(np.float32), 3, 8, (2, 2, 2))
    np.testing.assert_allclose(relight.probes_radiance(relight.PackedTransfer(grey), got, 2.0),
                               2.0 * np.einsum("vk,vkc->vc", grey, light[:, :16]), rtol=1e-4, atol=1e-4)
    np.testing.assert_allclose(relight.probes_radiance(relight.PackedTransfer(rgb), got),
                               np.einsum("vkc,vkc->vc", rgb, light[:, :16]), rtol=1e-4, atol=1e-4)
    with pytest.raises(ValueError, match="probe light"):
        relight.probes_radiance(relight.PackedTransfer(rng.normal(size=(50, 36))), got)


def test_the_taylor_expansion_is_exact_at_the_centre_and_first_order_around_it():
    lamp = lamps.Lamp("POINT", _at((0.0, 0.0, 4.0)), [100.0] * 3)
    x = _box(200, seed=8, half=0.5)
    x = np.vstack([x, 0.5 * (x.min(axis=0) + x.max(axis=0))])
    exact = probes.probe_light([lamp], x, np.eye(3), 3)  # a fine grid: within its 5 %
    far = probes.taylor_light([lamp], x, np.eye(3), 3, gradient=False)
    near = probes.taylor_light([lamp], x, np.eye(3), 3)
    l0 = lambda p: p.coefficients[:, 0, 0]  # noqa: E731
    np.testing.assert_allclose(l0(near)[-1], l0(far)[-1], rtol=1e-12)
    e, _ = lamps.facing_light(lamp, x)
    truth = e[:, 0] * sh.basis(np.array([[0.0, 0.0, 1.0]]), 3)[0, 0]  # y_00 is the same everywhere
    # the gradient follows the 1 / d^2 falloff across the box: far closer than one probe
    assert np.abs(l0(near) - truth).max() < 0.3 * np.abs(l0(far) - truth).max()
    assert np.abs(l0(exact) - truth).max() < np.abs(l0(near) - truth).max()
