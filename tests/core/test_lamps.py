"""Lamps near the object (``prt.lamps``) against closed forms: a point lamp over a plane
(E = P cos / (4 pi d^2)), a sphere lamp (the same outside it, P / (4 pi r^2) inside), a
soft-falloff lamp (P cos / (4 pi (d^2 + r^2))), area lamps by Lambert's form factor
(``meshes.polygon_form_factor``) and a disk's on-axis closed form, partly below the
horizon against a dense numerical integral; the spot's smoothstep in the cosine, its
hard edge at blend 0, its elliptic cone under non-uniform scale; shadows."""

import math

import numpy as np
import pytest

from prt import lamps

import meshes


def _matrix(location=(0.0, 0.0, 0.0), axes=None):
    m = np.eye(4)
    m[:3, :3] = np.eye(3) if axes is None else axes
    m[:3, 3] = location
    return m


def _plane(count=200, extent=3.0, seed=0):
    rng = np.random.default_rng(seed)
    p = np.column_stack([rng.uniform(-extent, extent, (count, 2)), np.zeros(count)])
    return p, np.tile([0.0, 0.0, 1.0], (count, 1))


def _down(location):
    """A lamp at ``location`` pointing down (its -Z toward -Z: identity axes)."""
    return _matrix(location)


def test_a_point_lamp_over_a_plane_is_the_inverse_square_law():
    p, n = _plane()
    lamp = lamps.Lamp("POINT", _matrix((0.3, -0.2, 1.5)), [100.0, 50.0, 10.0])
    got = lamps.irradiance(lamp, p, n)
    t = np.array([0.3, -0.2, 1.5]) - p
    d = np.linalg.norm(t, axis=1)
    want = (1.5 / d)[:, None] * np.array([100.0, 50.0, 10.0]) / (4 * math.pi * d[:, None] ** 2)
    np.testing.assert_allclose(got.irradiance, want, rtol=1e-12)
    np.testing.assert_allclose(got.toward, t / d[:, None], rtol=1e-12)
    # Normalize off (Blender 5.0): 1 / pi instead of 1 / (4 pi).
    off = lamps.Lamp("POINT", _matrix((0.3, -0.2, 1.5)), [100.0, 50.0, 10.0], normalize=False)
    np.testing.assert_allclose(lamps.irradiance(off, p, n).irradiance, 4 * want, rtol=1e-12)


@pytest.mark.parametrize("soft", [False, True])
def test_a_round_lamp_in_full_view_is_its_closed_form_without_noise(soft):
    p, n = _plane(extent=1.0)
    r, height, power = 0.3, 1.2, 80.0
    lamp = lamps.Lamp("POINT", _matrix((0.0, 0.0, height)), [power], radius=r, soft_falloff=soft)
    got = lamps.irradiance(lamp, p, n, samples=16).irradiance[:, 0]
    t = np.array([0.0, 0.0, height]) - p
    d2 = np.einsum("ij,ij->i", t, t)
    cos = height / np.sqrt(d2)
    want = power * cos / (4 * math.pi * (d2 + r * r if soft else d2))
    np.testing.assert_allclose(got, want, rtol=1e-10)


def test_inside_a_sphere_lamp_every_normal_gets_pi_times_its_radiance():
    lamp = lamps.Lamp("POINT", _matrix((0.0, 0.0, 0.0)), [10.0], radius=0.5, soft_falloff=False)
    rng = np.random.default_rng(1)
    n = rng.normal(size=(20, 3))
    n /= np.linalg.norm(n, axis=1)[:, None]
    got = lamps.irradiance(lamp, rng.uniform(-0.2, 0.2, (20, 3)), n).irradiance[:, 0]
    np.testing.assert_allclose(got, 10.0 / (4 * math.pi * 0.25), rtol=1e-12)


def test_a_square_area_lamp_is_lamberts_form_factor():
    p, n = _plane(extent=0.8)
    size, power, height = 0.6, 40.0, 1.0
    lamp = lamps.Lamp("AREA", _down((0.1, 0.0, height)), [power], shape="SQUARE", size=size)
    got = lamps.irradiance(lamp, p, n, samples=16).irradiance[:, 0]
    h = size / 2
    square = np.array([[0.1 - h, -h, height], [0.1 + h, -h, height], [0.1 + h, h, height], [0.1 - h, h, height]])
    radiance = power / (math.pi * size * size)
    want = [radiance * math.pi * meshes.polygon_form_factor(q, [0.0, 0.0, 1.0], square) for q in p]
    np.testing.assert_allclose(got, want, rtol=1e-9)
    # One-sided: from above it gives nothing.
    above = lamps.irradiance(lamp, p + [0.0, 0.0, 2.0], -n).irradiance
    assert np.all(above == 0.0)


def test_a_disk_area_lamp_on_its_axis_is_its_closed_form():
    radius, height, power = 0.4, 0.9, 30.0
    lamp = lamps.Lamp("AREA", _down((0.0, 0.0, height)), [power], shape="DISK", size=2 * radius)
    got = lamps.irradiance(lamp, [[0.0, 0.0, 0.0]], [[0.0, 0.0, 1.0]], samples=16).irradiance[0, 0]
    radiance = power / (math.pi * math.pi * radius * radius)
    want = radiance * math.pi * radius * radius / (height * height + radius * radius)
    assert math.isclose(got, want, rel_tol=2e-3)  # the 64-gon standing for the disk


def test_an_area_lamp_across_the_horizon_is_the_integral_over_its_visible_part():
    """A tilted receiver sees half the lamp above its horizon: the lamp's polygon clipped
    to the horizon, by Lambert's formula, against a dense midpoint sum over the lamp;
    exact with 4 samples (they only say what is hidden)."""
    lamp = lamps.Lamp("AREA", _down((0.0, 0.0, 0.5)), [10.0], shape="RECTANGLE", size=1.0, size_y=0.5)
    normal = np.array([1.0, 0.0, 0.0])
    got = lamps.irradiance(lamp, [[0.0, 0.0, 0.0]], [normal], samples=4).irradiance[0, 0]
    g = (np.arange(400) + 0.5) / 400 - 0.5
    xs, ys = np.meshgrid(g * 1.0, g * 0.5)
    y = np.stack([xs.ravel(), ys.ravel(), np.full(xs.size, 0.5)], axis=1)
    dist = np.linalg.norm(y, axis=1)
    unit = y / dist[:, None]
    integrand = np.maximum(unit @ normal, 0.0) * unit[:, 2] / dist ** 2
    want = 10.0 / (math.pi * 0.5) * integrand.sum() * (0.5 / y.shape[0])
    assert math.isclose(got, want, rel_tol=1e-4), (got, want)


@pytest.mark.parametrize("soft", [False, True])
def test_a_round_lamp_across_the_horizon_is_the_integral_over_its_visible_part(soft):
    """A receiver whose horizon cuts a sphere lamp (or a soft-falloff disk) in two,
    against a dense sum over the directions it subtends."""
    r, d = 0.4, 1.0
    lamp = lamps.Lamp("POINT", _matrix((d, 0.0, 0.1)), [50.0], radius=r, soft_falloff=soft)
    normal = np.array([0.0, 0.0, 1.0])
    got = lamps.irradiance(lamp, [[0.0, 0.0, 0.0]], [normal], samples=4).irradiance[0, 0]
    # The disk the receiver sees: the lamp's (soft) or the sphere's tangent circle.
    centre = np.array([d, 0.0, 0.1])
    dist = np.linalg.norm(centre)
    axis = centre / dist
    if soft:
        c, radius = centre, r
    else:
        c, radius = axis * (dist * dist - r * r) / dist, r * math.sqrt(dist * dist - r * r) / dist
    e1 = np.cross(axis, [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(axis, e1)
    g = (np.arange(1200) + 0.5) / 1200 * 2 - 1
    a, b = np.meshgrid(g, g)
    inside = a * a + b * b <= 1.0
    y = c + radius * (a[inside][:, None] * e1 + b[inside][:, None] * e2)
    length = np.linalg.norm(y, axis=1)
    unit = y / length[:, None]
    cell = (2 * radius / 1200) ** 2
    integrand = np.maximum(unit @ normal, 0.0) * (unit @ axis) / length ** 2
    want = 50.0 / (4 * math.pi ** 2 * r * r) * integrand.sum() * cell
    assert math.isclose(got, want, rel_tol=2e-3), (got, want)


def test_the_spot_mask_is_a_smoothstep_in_the_cosine_and_hard_at_blend_zero():
    size, blend = math.radians(60.0), 0.4
    lamp = lamps.Lamp("SPOT", _down((0.0, 0.0, 0.0)), [1.0], spot_size=size, spot_blend=blend)
    angles = np.radians(np.linspace(0.0, 40.0, 81))
    from_lamp = np.stack([np.sin(angles), np.zeros_like(angles), -np.cos(angles)], axis=1)
    got = lamps.spot_mask(lamp, from_lamp)
    c = math.cos(size / 2)
    x = np.clip((np.cos(angles) - c) / ((1 - c) * blend), 0, 1)
    np.testing.assert_allclose(got, x * x * (3 - 2 * x), atol=1e-12)
    hard = lamps.Lamp("SPOT", _down((0.0, 0.0, 0.0)), [1.0], spot_size=size, spot_blend=0.0)
    edge = np.array([[math.sin(size / 2), 0.0, -math.cos(size / 2)]])
    masks = lamps.spot_mask(hard, np.vstack([from_lamp, edge]))
    assert np.all(np.isfinite(masks)) and set(np.unique(masks)) <= {0.0, 1.0}
    np.testing.assert_array_equal(masks[:-1], (angles < size / 2).astype(float))


def test_a_non_uniformly_scaled_spot_has_an_elliptic_cone():
    size = math.radians(40.0)
    lamp = lamps.Lamp("SPOT", _matrix(axes=np.diag([2.0, 1.0, 1.0])), [1.0], spot_size=size, spot_blend=0.0)
    tan_half = math.tan(size / 2)
    # Along X the cone is twice as wide in tangent, along Y as it was.
    for axis, stretch in ((0, 2.0), (1, 1.0)):
        for inside, factor in ((True, 0.95), (False, 1.05)):
            d = np.zeros(3)
            d[axis] = stretch * tan_half * factor
            d[2] = -1.0
            assert lamps.spot_mask(lamp, (d / np.linalg.norm(d))[None, :])[0] == (1.0 if inside else 0.0)


def test_shadows_take_the_hidden_share_of_a_lamp():
    p, n = _plane(count=50, extent=0.5)
    lamp = lamps.Lamp("AREA", _down((0.0, 0.0, 1.0)), [10.0], size=0.5)
    free = lamps.irradiance(lamp, p, n, samples=64).irradiance[:, 0]
    none = lamps.irradiance(lamp, p, n, lambda rows, t: np.zeros(t.shape[:2], bool), samples=64).irradiance
    assert np.all(none == 0.0)
    # The lamp's x > 0 half hidden: about half the light (its halves are not equal from
    # off-centre points, so against the exact half by the form factor).
    half = lamps.irradiance(lamp, p, n, lambda rows, t: t[..., 0] < 0.0, samples=1024).irradiance[:, 0]
    left = np.array([[-0.25, -0.25, 1.0], [0.0, -0.25, 1.0], [0.0, 0.25, 1.0], [-0.25, 0.25, 1.0]])
    want = [10.0 / (math.pi * 0.25) * math.pi * meshes.polygon_form_factor(q, [0.0, 0.0, 1.0], left) for q in p]
    np.testing.assert_allclose(half, want, rtol=0.03)  # stratified noise at a hard edge: 1.5 % at worst
    assert np.all(half < free)
    # A lamp that casts no shadow ignores what blocks it.
    open_lamp = lamps.Lamp("AREA", _down((0.0, 0.0, 1.0)), [10.0], size=0.5, cast_shadow=False)
    np.testing.assert_allclose(lamps.irradiance(open_lamp, p, n, lambda r, t: np.zeros(t.shape[:2], bool),
                                                samples=64).irradiance[:, 0], free)


def test_a_lamp_of_no_power_or_no_size_gives_nothing_and_bad_settings_are_refused():
    p, n = _plane(count=10)
    assert np.all(lamps.irradiance(lamps.Lamp("POINT", _matrix((0, 0, 1)), [0.0]), p, n).irradiance == 0)
    assert np.all(lamps.irradiance(lamps.Lamp("AREA", _matrix((0, 0, 1)), [5.0], size=0.0), p, n).irradiance == 0)
    with pytest.raises(ValueError, match="kind"):
        lamps.Lamp("CANDLE", _matrix(), [1.0])
    with pytest.raises(ValueError, match="radius"):
        lamps.Lamp("POINT", _matrix(), [1.0], radius=-1.0)
    with pytest.raises(ValueError, match="matrix"):
        lamps.Lamp("POINT", np.full((4, 4), np.nan), [1.0])


def test_the_quick_answer_is_the_lamp_as_a_point_at_its_centre():
    """While a lamp moves the live relight shows it as a point at its centre: exact for
    a point lamp of radius 0, and within 1 % for a small area lamp far away (its form
    factor tends to the point's A cos / d^2)."""
    p, n = _plane()
    point = lamps.Lamp("POINT", _matrix((0.3, -0.2, 1.5)), [100.0, 50.0, 10.0])
    full, quick = lamps.irradiance(point, p, n), lamps.irradiance(point, p, n, quick=True)
    np.testing.assert_allclose(quick.irradiance, full.irradiance, rtol=1e-12)
    area = lamps.Lamp("AREA", _down((0.5, 0.0, 12.0)), [100.0, 100.0, 100.0], size=0.3)
    full, quick = lamps.irradiance(area, p, n), lamps.irradiance(area, p, n, quick=True)
    np.testing.assert_allclose(quick.irradiance, full.irradiance, rtol=1e-2)
    near = lamps.Lamp("AREA", _down((0.0, 0.0, 0.3)), [100.0, 100.0, 100.0], size=1.0)
    assert not np.allclose(lamps.irradiance(near, p, n, quick=True).irradiance, lamps.irradiance(near, p, n).irradiance,
                           rtol=0.05)  # near, it is only a first answer


def test_what_stands_inside_a_sphere_lamp_shadows_the_receivers_inside_it():
    """A receiver inside a sphere lamp gets pi L over the hemisphere it sees: a wall
    through it hiding every direction with x > 0 hides half the cosine-weighted
    hemisphere, and one tilted to hide the directions within 60 degrees of +Z hides
    sin^2(60) = 3/4 of it."""
    lamp = lamps.Lamp("POINT", _matrix((0.0, 0.0, 0.0)), [100.0] * 3, radius=0.5, soft_falloff=False)
    x = np.array([[0.0, 0.0, 0.1], [0.1, -0.1, 0.0]])
    n = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 1.0]])
    L = 100.0 / (4.0 * math.pi ** 2 * 0.25)
    half = lamps.irradiance(lamp, x, n, lambda rows, targets: targets[..., 0] < x[rows, None, 0])
    np.testing.assert_allclose(half.irradiance[:, 0], 0.5 * math.pi * L, rtol=0.02)
    cone = lamps.irradiance(lamp, x, n, lambda rows, targets: _off_z(targets - x[rows, None, :]) > math.radians(60))
    np.testing.assert_allclose(cone.irradiance[:, 0], 0.25 * math.pi * L, rtol=0.03)
    np.testing.assert_allclose(lamps.irradiance(lamp, x, n).irradiance[:, 0], math.pi * L, rtol=1e-12)


def _off_z(vectors):
    return np.arccos(np.clip(vectors[..., 2] / np.linalg.norm(vectors, axis=-1), -1.0, 1.0))
