"""White furnace: interreflections inside an open hemisphere bowl (front faces inside).

A point on the inside of a sphere sees any part of it with form factor area / (4 pi R^2),
so from anywhere in the hemisphere bowl half of the cosine-weighted hemisphere is the
bowl and half is the sky (exactly: the rim polygon's Lambert form factor, f_sky ~ 0.498
for the 24-gon). With albedo rho the radiance under a uniform sky of 1 after b bounces is
then rho (1 - f) sum_{k<=b} (rho f)^k with f = 1 - f_sky: 1 - f^(b+1) for rho = 1, which
increases with b and tends to 1 without ever passing it, and rho (1 - f) / (1 - rho f)
in the limit.

The engine's estimator keeps that structure exactly: a vertex's blocked rays carry
weights summing to its blocked fraction, so with albedo 1 the constant 1 is the fixed
point of (direct + bounce operator) and every partial sum is below it: only float32
rounding of the gathered values (~1e-7 per bounce) can overshoot, hence 1 + 1e-6.
"""

import math

import numpy as np
import pytest

from prt import bake, relight

import meshes

SEGMENTS = 24
BOUNCES = (0, 1, 2, 4, 8, 16, 32)


def uniform(order):
    light = np.zeros(order * order)
    light[0] = math.sqrt(4.0 * math.pi)
    return light


@pytest.fixture(scope="module")
def bowl():
    return meshes.bowl(math.pi / 2.0, rings=8, segments=SEGMENTS)


@pytest.fixture(scope="module")
def sky_fraction(bowl):
    p, n, _ = bowl
    rim = p[-SEGMENTS:]
    inner = [meshes.polygon_form_factor(p[i], n[i], rim) for i in range(len(p) - SEGMENTS)]
    return float(np.mean(inner))


def furnace(bowl, albedo, bounces, rays=512):
    p, n, t = bowl
    effects = "INTERREFLECTED" if bounces else "SHADOWED"
    # The closed forms are the smooth bowl's: no face planes (a faceted bowl's corners lose
    # the light below their faces' planes, tests/core/test_face_planes.py).
    res = bake.Bake(bake.Group(p, n, t, albedo), bake.Settings(order=3, rays=rays, bounces=bounces,
                                                                 effects=effects, face_planes=False)).run()
    assert res.bounces == bounces
    return relight.radiance(res.transfer, uniform(3))[:, 0]


@pytest.fixture(scope="module")
def white(bowl):
    return {b: furnace(bowl, 1.0, b) for b in BOUNCES}


def test_radiance_increases_with_bounces(white):
    for lo, hi in zip(BOUNCES, BOUNCES[1:], strict=False):
        assert np.all(white[hi] >= white[lo]), (lo, hi, np.min(white[hi] - white[lo]))
    # each of the first bounces adds a visible amount everywhere
    assert np.all(white[1] - white[0] > 0.2)


def test_radiance_tends_to_one_and_never_passes_it(white):
    for b in BOUNCES:
        assert np.all(np.isfinite(white[b]))
        assert white[b].max() <= 1.0 + 1e-6, (b, white[b].max())
    assert np.all(np.abs(white[32] - 1.0) <= 1e-3)
    assert np.all(white[0] < 0.55)  # the shadows are really there


def test_mean_radiance_follows_the_closed_form(white, sky_fraction):
    # mean over vertices of 1 - f^(b+1), f the blocked fraction: per-vertex fractions
    # differ by ~0.01 of noise (see test_bake_shadows) and by faceting, which a mean of
    # 257 vertices brings well under the 0.01 allowed.
    f = 1.0 - sky_fraction
    assert 0.49 < f < 0.51
    for b in BOUNCES:
        assert abs(np.mean(white[b]) - (1.0 - f ** (b + 1))) <= 0.01, (b, np.mean(white[b]))


def test_grey_furnace_stays_below_one(bowl, sky_fraction):
    rho = 0.99
    got = furnace(bowl, rho, 32)
    assert np.all(np.isfinite(got))
    assert np.all(got < 1.0)
    f = 1.0 - sky_fraction
    limit = rho * (1.0 - f) / (1.0 - rho * f)  # 0.980 (32 bounces: (rho f)^33 ~ 1e-10)
    assert np.all(np.abs(got - limit) <= 0.01), (got.min(), got.max(), limit)


# ----------------------------------------------- what a bounce may and may not bring

def _bake(p, n, t, effects, bounces, **group):
    return bake.Bake(bake.Group(p, n, t, 0.8, **group),
                     bake.Settings(order=3, rays=256, bounces=bounces, effects=effects)).run()


def test_back_faces_bring_no_light():
    # A ceiling over a floor. Facing down, its front is what the floor's rays hit, and a
    # bounce brings its light down; facing up, they hit its back: no light (the transfer
    # describes front faces only), so the floor's bounced bake is its shadowed one.
    p, n, t, floor = meshes.floor_and_ceiling(ceiling_faces_down=True)
    under = np.abs(p[:floor, :2]).max(axis=1) < 0.4
    shadowed = _bake(p, n, t, "SHADOWED", 0)
    bounced = _bake(p, n, t, "INTERREFLECTED", 2)
    gain = relight.radiance(bounced.transfer - shadowed.transfer, uniform(3))[:floor, 0]
    assert np.all(gain[under] > 0.05)
    p, n, t, floor = meshes.floor_and_ceiling(ceiling_faces_down=False)
    shadowed = _bake(p, n, t, "SHADOWED", 0)
    bounced = _bake(p, n, t, "INTERREFLECTED", 2)
    np.testing.assert_allclose(bounced.transfer[:floor], shadowed.transfer[:floor], rtol=0, atol=1e-12)
    assert np.all(relight.radiance(shadowed.transfer, uniform(3))[:floor, 0][under] < 0.8 * 0.8)


def test_occluders_cast_shadows_but_bring_no_light():
    p, n, t, floor = meshes.floor_and_ceiling(ceiling_faces_down=True)
    fp, fn, ft = p[:floor], n[:floor], t[np.all(t < floor, axis=1)]
    occ_p, occ_t = p[floor:], t[np.all(t >= floor, axis=1)] - floor
    under = np.abs(fp[:, :2]).max(axis=1) < 0.4
    open_sky = _bake(fp, fn, ft, "SHADOWED", 0)
    shadowed = _bake(fp, fn, ft, "SHADOWED", 0, occluder_positions=occ_p, occluder_triangles=occ_t)
    bounced = _bake(fp, fn, ft, "INTERREFLECTED", 2, occluder_positions=occ_p, occluder_triangles=occ_t)
    dark = relight.radiance(shadowed.transfer, uniform(3))[:, 0]
    assert np.all(dark[under] < relight.radiance(open_sky.transfer, uniform(3))[:, 0][under] - 0.2)
    np.testing.assert_allclose(bounced.transfer, shadowed.transfer, rtol=0, atol=1e-12)


def _triangle_integral(func, a, b, c, n=24):
    """Integral over the triangle (a, b, c) of func(points (N, 3), barycentrics (N, 3)),
    by Gauss-Legendre on the unit square mapped onto it (Duffy: s, t -> (1 - s, s (1 - t), s t))."""
    x, w = np.polynomial.legendre.leggauss(n)
    s, ws = (x + 1.0) / 2.0, w / 2.0
    ss, tt = np.meshgrid(s, s, indexing="ij")
    bary = np.stack([1.0 - ss, ss * (1.0 - tt), ss * tt], axis=-1).reshape(-1, 3)
    weight = (ws[:, None] * ws[None, :] * ss).ravel() * np.linalg.norm(np.cross(b - a, c - a))
    points = bary @ np.stack([a, b, c])
    return float(np.sum(weight * func(points, bary)))


def test_first_bounce_against_quadrature_over_the_ceiling():
    # The first bounce at a floor vertex v is (albedo_v / pi) * integral over the
    # ceiling of (its outgoing radiance at q) cos(theta_v) cos(theta_q) / r^2 dA, the
    # radiance at q the barycentric blend of the ceiling corners' direct radiance. One
    # ceiling corner is white and the others black, so the blend matters. The corners'
    # direct transfer is taken from the engine's SHADOWED bake (data here, not the thing
    # checked); the bounce (hits, weights, barycentrics, 1/R) is what is checked.
    p, n, t, floor = meshes.floor_and_ceiling(size=12, ceiling_faces_down=True)
    albedo = np.full(len(p), 0.8)
    albedo[floor:] = [0.0, 1.0, 0.0, 0.0]
    settings = dict(order=3, rays=1024)
    direct = bake.Bake(bake.Group(p, n, t, albedo), bake.Settings(bounces=0, effects="SHADOWED", **settings)).run()
    once = bake.Bake(bake.Group(p, n, t, albedo), bake.Settings(bounces=1, effects="INTERREFLECTED", **settings)).run()
    corner_radiance = relight.radiance(direct.transfer[floor:], uniform(3))[:, 0]
    assert corner_radiance[1] > 0.3 and np.all(corner_radiance[[0, 2, 3]] == 0.0)
    got = relight.radiance(once.transfer - direct.transfer, uniform(3))[:floor, 0]
    ceiling_tris = t[np.all(t >= floor, axis=1)] - floor
    corners = p[floor:]
    under = np.nonzero(np.abs(p[:floor, :2]).max(axis=1) < 0.7)[0]
    assert under.size >= 16
    for v in under:
        x = p[v]

        def integrand(q, bary, tri, x=x):
            d = q - x
            r2 = np.einsum("ij,ij->i", d, d)
            cos_v = d[:, 2] / np.sqrt(r2)           # floor normal +Z
            cos_q = d[:, 2] / np.sqrt(r2)           # ceiling normal -Z, seen from below
            return (bary @ corner_radiance[tri]) * cos_v * cos_q / r2

        total = sum(_triangle_integral(lambda q, b, tri=tri: integrand(q, b, tri), *corners[tri])
                    for tri in ceiling_tris)
        want = 0.8 / math.pi * total
        # misclassified / mis-weighted rays each carry at most albedo x max radiance / N;
        # the 2-D region's discrepancy (~N^-3/4 = 0.0055) with room: 0.011 x that max
        assert abs(got[v] - want) <= 0.011 * 0.8 * corner_radiance.max() + 1e-4, (v, got[v], want)
    assert np.max(got[under]) > 0.02  # a bounce worth checking
