"""Shadowed and unshadowed transfer of the ray-traced bake against closed forms.

* The floor centre of an open cylindrical pit sees the sky through a cone of half-angle
  a = atan(r / h): under a uniform sky of 1 a white vertex returns sin(a)^2 (cosine-weighted
  solid angle / pi; for the mesh's polygonal rim, Lambert's polygon formula); under any
  band-limited light, (1 / pi) * integral over the opening of L(w) cos(theta) dw, by
  quadrature here.
* Every vertex inside a hemisphere bowl sees the sky through the rim polygon: Lambert's
  formula again, now for tilted normals (this checks the turn into world space).
* No rays, or rays that are never blocked: the analytic cosine transfer
  (albedo / pi) A_l y_lm(n), with A_l in closed form and y from scipy.

Monte Carlo tolerances. Every vertex uses the same stratified set turned about its
normal. For the pit's centre the cone is symmetric about the normal, so whether ray k
escapes depends on u_k = 1 - z_k^2 alone: the error is at most the star discrepancy of
the u_k, measured in ``test_shared_set_is_stratified`` below (N D*_N <= 2 + ln N, about
9 rays at N = 1024, far less in practice for a low-discrepancy set). We allow 6 rays'
worth, 6 / 1024, for the pit: well above the ~2 rays the bound's constant suggests for
this sequence (N D* = 2.1 at N = 1024, computed below), far below the 16 rays (0.016) of
one standard deviation of independent sampling. Off-axis (the bowl) the escape set is a
2-D region of the (u, phi) square, whose error for convex sets decays like N^-3/4
(about 0.009 at 512 rays); we allow 0.03 per vertex and 3e-3 for the mean over ~200
vertices, whose errors are decorrelated by their random spins.
"""

import math

import numpy as np
import pytest

from prt import bake, relight, sampling, transfer

import meshes
import sh_reference as ref

A_L = [math.pi, 2.0 * math.pi / 3.0, math.pi / 4.0, 0.0, -math.pi / 24.0, 0.0]  # clamped cosine


def uniform(order):
    light = np.zeros(order * order)
    light[0] = math.sqrt(4.0 * math.pi)
    return light


def cosine_transfer(normals, order, albedo):
    """(albedo / pi) A_l y_lm(n), independent of prt."""
    l, _ = ref.lm(order)
    return ref.basis(normals, order) * np.array(A_L)[l][None, :] / math.pi * np.asarray(albedo).reshape(-1, 1)


def run(positions, normals, triangles, albedo=1.0, **settings):
    group_keys = {"active", "vertex_ids", "valid", "occluder_positions", "occluder_triangles"}
    group = {k: settings.pop(k) for k in list(settings) if k in group_keys}
    settings.setdefault("bounces", 0)
    return bake.Bake(bake.Group(positions, normals, triangles, albedo, **group), bake.Settings(**settings)).run()


# ------------------------------------------------------------------- the shared set

def test_shared_set_is_stratified():
    # The bound the tolerances above rest on: the radial coordinate u = 1 - z^2 of every
    # prefix of the shared set has a small star discrepancy, and the set is
    # cosine-weighted (E[z] = 2/3 for pdf cos(theta) / pi).
    full = sampling.hemisphere_set(1024)
    np.testing.assert_allclose(np.linalg.norm(full, axis=1), 1.0, atol=1e-12)
    assert np.all(full[:, 2] >= 0.0)
    for n in (16, 32, 128, 256, 1024):
        u = np.sort(1.0 - full[:n, 2] ** 2)
        i = np.arange(1, n + 1)
        star = max(np.max(i / n - u), np.max(u - (i - 1) / n))
        assert n * star <= 2.0 + math.log(n), (n, n * star)
        assert abs(np.mean(full[:n, 2]) - 2.0 / 3.0) <= (2.0 + math.log(n)) / n
    # N D*_N at 1024 for this set, quoted in the docstring:
    u = np.sort(1.0 - full[:, 2] ** 2)
    i = np.arange(1, 1025)
    assert 1024 * max(np.max(i / 1024 - u), np.max(u - (i - 1) / 1024)) < 2.2


# ---------------------------------------------------------------------------- the pit

PITS = [(1.0, 1.0), (1.0, 2.0), (2.0, 1.0), (1.0, 0.4)]


def test_pit_mesh_faces_inward():
    p, n, t = meshes.pit(1.0, 1.0)
    fn = meshes.front_normals(p, t)
    floor = np.all(p[t][:, :, 2] == 0.0, axis=1)
    assert np.allclose(fn[floor], [0.0, 0.0, 1.0])
    centre = p[t[~floor]].mean(axis=1)
    radial = centre[:, :2] / np.linalg.norm(centre[:, :2], axis=1, keepdims=True)
    assert np.all(np.einsum("ij,ij->i", fn[~floor][:, :2], radial) < -0.99)


@pytest.mark.parametrize("radius, height", PITS)
def test_pit_uniform_sky_is_sin_squared(radius, height):
    a = math.atan(radius / height)
    p, n, t = meshes.pit(radius, height)
    polygon = meshes.polygon_form_factor([0, 0, 0], [0, 0, 1], meshes.pit_rim(radius, height))
    assert abs(polygon - math.sin(a) ** 2) < 1e-3  # the 64-gon rim is close to the circle
    for seed in (0, 1):
        res = run(p, n, t, order=5, rays=1024, effects="SHADOWED", seed=seed, active=np.array([0]))
        assert res.transfer.shape == (1, 25)
        assert res.rays_traced == 1024
        got = relight.radiance(res.transfer, uniform(5))[0, 0]
        assert abs(got - polygon) <= 6.0 / 1024, (got, polygon)
        assert abs(got - math.sin(a) ** 2) <= 6.0 / 1024 + 1e-3


@pytest.mark.parametrize("radius, height", PITS)
def test_pit_band_limited_light_against_quadrature(radius, height):
    order = 4
    rng = np.random.default_rng(int(10 * radius + height))
    light = rng.normal(0.0, 0.4, order * order)
    light[0] = 3.0 * math.sqrt(4.0 * math.pi)  # radiance stays positive (3 + small)
    dirs = ref.random_directions(rng, 4000)
    values = ref.basis(dirs, order) @ light
    assert values.min() > 0.0
    want = meshes.pit_cone_integral(lambda d: ref.basis(d, order) @ light, radius, height)
    # the quadrature itself: with L = 1 it must give Lambert's polygon value
    polygon = meshes.polygon_form_factor([0, 0, 0], [0, 0, 1], meshes.pit_rim(radius, height))
    assert abs(meshes.pit_cone_integral(lambda d: np.ones(len(d)), radius, height) - polygon) < 1e-10
    p, n, t = meshes.pit(radius, height)
    res = run(p, n, t, order=order, rays=1024, effects="SHADOWED", active=np.array([0]))
    got = relight.radiance(res.transfer, light)[0, 0]
    # misclassified rays each carry at most max L / N: the pit's 6-ray allowance.
    assert abs(got - want) <= 6.0 / 1024 * values.max(), (got, want)
    # and the light's variation is visible at that tolerance (the test can fail)
    assert abs(want - polygon * light[0] / math.sqrt(4.0 * math.pi)) > 6.0 / 1024 * values.max()


def test_pit_albedo_scales_the_transfer():
    p, n, t = meshes.pit(1.0, 1.0)
    white = run(p, n, t, 1.0, order=3, rays=256, effects="SHADOWED", active=np.array([0]))
    grey = run(p, n, t, 0.3, order=3, rays=256, effects="SHADOWED", active=np.array([0]))
    np.testing.assert_allclose(grey.transfer, 0.3 * white.transfer, rtol=1e-12, atol=1e-15)


# --------------------------------------------------------------------------- the bowl

def test_bowl_every_vertex_sees_the_rim_polygon():
    segments = 24
    p, n, t = meshes.bowl(math.pi / 2.0, rings=8, segments=segments)
    fn = meshes.front_normals(p, t)
    assert np.all(np.einsum("ij,ij->i", fn, -p[t].mean(axis=1)) > 0.9)
    inner = np.arange(len(p) - segments)  # the rim's own vertices lie on the polygon
    rim = p[-segments:]
    want = np.array([meshes.polygon_form_factor(p[i], n[i], rim) for i in inner])
    assert np.all(np.abs(want - 0.5) < 0.01)  # nearly the sphere's 1/2
    # The form factor is the smooth bowl's: no face planes (tests/core/test_face_planes.py)
    res = run(p, n, t, 1.0, order=4, rays=512, effects="SHADOWED", active=inner, face_planes=False)
    got = relight.radiance(res.transfer, uniform(4))[:, 0]
    err = got - want
    assert np.max(np.abs(err)) <= 0.03, np.max(np.abs(err))
    assert abs(np.mean(err)) <= 3e-3, np.mean(err)


# ------------------------------------------------------------- no rays, no blocking

def test_unshadowed_is_the_cosine_transfer_and_traces_nothing():
    p, n, t = meshes.height_field(16)
    rng = np.random.default_rng(0)
    grey = rng.uniform(0.0, 1.0, len(p))
    for order in (1, 3, 6):
        res = run(p, n, t, grey, order=order, rays=64, bounces=3, effects="UNSHADOWED")
        assert res.rays_traced == 0 and res.bounces == 0 and res.channels == 1
        assert res.effects == "cosine only"
        np.testing.assert_allclose(res.transfer, transfer.unshadowed(n, order) * grey[:, None], rtol=0, atol=1e-12)
        np.testing.assert_allclose(res.transfer, cosine_transfer(n, order, grey), rtol=0, atol=1e-12)
    colour = rng.uniform(0.0, 1.0, (len(p), 3))
    res = run(p, n, t, colour, order=4, rays=64, effects="UNSHADOWED")
    assert res.channels == 3 and res.transfer.shape == (len(p), 16, 3)
    for c in range(3):
        np.testing.assert_allclose(res.transfer[:, :, c], cosine_transfer(n, 4, colour[:, c]), rtol=0, atol=1e-12)


def test_unblocked_vertices_get_the_exact_cosine_transfer():
    # Vertices on a sphere of radius 10 with outward (random-looking) normals around one
    # small triangle at the centre: every ray leaves outward and hits nothing, so the
    # control variate leaves the analytic transfer, with no noise at all.
    normals = meshes.fibonacci_sphere(40)
    positions = 10.0 * normals
    tri_p = np.array([[0.1, 0.0, 0.0], [0.0, 0.1, 0.0], [0.0, 0.0, 0.1]])
    p = np.vstack([positions, tri_p])
    n = np.vstack([normals, np.tile([0.0, 0.0, 1.0], (3, 1))])
    t = np.array([[40, 41, 42]])
    active = np.arange(40)
    for order in (2, 5):
        res = run(p, n, t, 0.7, order=order, rays=128, effects="SHADOWED", active=active, seed=3)
        assert res.rays_traced == 40 * 128
        np.testing.assert_allclose(res.transfer, cosine_transfer(normals, order, np.full(40, 0.7)), rtol=0, atol=1e-9)
    single = run(p, n, t, 1.0, order=5, rays=1024, effects="SHADOWED", active=np.array([7]))
    np.testing.assert_allclose(single.transfer, cosine_transfer(normals[7:8], 5, [1.0]), rtol=0, atol=1e-9)
    np.testing.assert_allclose(relight.radiance(single.transfer, uniform(5)), 1.0, atol=1e-9)


@pytest.mark.parametrize("angles", [(0.3, 1.1, -0.4), (2.0, 2.5, 0.7)])
def test_tilted_pit_band_limited_light(angles):
    # The pit turned by R (positions and normals): its floor normal is R z, and the
    # light it sees through the opening is L(R w) for w in the upright pit's cone. An
    # upright pit sees mostly the m = 0 part of the light (its cone is symmetric about
    # the normal); turned, every coefficient counts, so this checks the turn of the
    # transfer into world space and the light's orientation.
    order, radius, height = 4, 1.0, 0.8
    rot = ref.rot_z(angles[0]) @ ref.rot_y(angles[1]) @ ref.rot_z(angles[2])
    rng = np.random.default_rng(42)
    light = rng.normal(0.0, 0.5, order * order)
    light[0] = 3.0 * math.sqrt(4.0 * math.pi)
    want = meshes.pit_cone_integral(lambda d: ref.basis(d @ rot.T, order) @ light, radius, height)
    upright = meshes.pit_cone_integral(lambda d: ref.basis(d, order) @ light, radius, height)
    scale = np.max(ref.basis(ref.random_directions(rng, 4000), order) @ light)
    assert abs(want - upright) > 3 * 6.0 / 1024 * scale  # the turn matters here
    p, n, t = meshes.pit(radius, height)
    res = run(p @ rot.T, n @ rot.T, t, order=order, rays=1024, effects="SHADOWED", active=np.array([0]))
    got = relight.radiance(res.transfer, light)[0, 0]
    assert abs(got - want) <= 6.0 / 1024 * scale, (got, want)


def _wall_blocked_integral(func, d, half_width, height, n=48):
    """(1 / pi) integral over the directions from the origin that hit the wall x = d,
    |y| <= half_width, 0 <= z <= height, of L(w) cos(theta) dw, as an integral over the
    wall: dw = (d / r) / r^2 dA and cos(theta) = z / r. Smooth, so Gauss-Legendre."""
    xy, wy = np.polynomial.legendre.leggauss(n)
    xz, wz = np.polynomial.legendre.leggauss(n)
    y, wy = half_width * xy, half_width * wy
    z, wz = height / 2.0 * (xz + 1.0), height / 2.0 * wz
    yy, zz = np.meshgrid(y, z, indexing="ij")
    q = np.stack([np.full_like(yy, d), yy, zz], axis=-1).reshape(-1, 3)
    r = np.linalg.norm(q, axis=1)
    weight = (wy[:, None] * wz[None, :]).ravel() * (q[:, 2] / r) * (d / r) / r ** 2
    return float(np.sum(weight * func(q / r[:, None]))) / math.pi


@pytest.mark.parametrize("angles", [(0.0, 0.0, 0.0), (0.7, 1.9, -1.2)])
def test_wall_beside_a_vertex_under_a_band_limited_light(angles):
    # A wall on one side of the vertex: the occlusion is not symmetric about the normal,
    # so the per-vertex spin of the ray set and the turn of the blocked part into world
    # space both matter (16 copies of the vertex with different ids, hence spins).
    # Reference: cosine part by quadrature over the hemisphere minus the wall's part.
    order, d, half_width, height = 3, 0.5, 1.0, 1.0
    rot = ref.rot_z(angles[0]) @ ref.rot_y(angles[1]) @ ref.rot_z(angles[2])
    rng = np.random.default_rng(0)
    light = rng.normal(0.0, 1.0, 9)
    light[0], light[1], light[3] = 4.0 * math.sqrt(4.0 * math.pi), 2.0, -3.0  # strong x and y lobes
    local_light = lambda w: ref.basis(w @ rot.T, order) @ light  # noqa: E731  L seen in the wall's frame
    cos_part = ref.clamped_cosine_integral([0.0, 0.0, 1.0], local_light) / math.pi
    want = cos_part - _wall_blocked_integral(local_light, d, half_width, height)
    assert _wall_blocked_integral(lambda w: np.ones(len(w)), d, half_width, height) > 0.2  # a real shadow
    wall = np.array([[d, -half_width, -0.1], [d, half_width, -0.1], [d, half_width, height], [d, -half_width, height]])
    wall_t = meshes.orient(wall, [[0, 1, 2], [0, 2, 3]], np.tile([-1.0, 0.0, 0.0], (2, 1)))
    k = 16
    p = np.vstack([np.zeros((k, 3)), wall]) @ rot.T
    n = np.vstack([np.tile([0.0, 0.0, 1.0], (k, 1)), np.tile([-1.0, 0.0, 0.0], (4, 1))]) @ rot.T
    res = run(p, n, wall_t + k, order=order, rays=1024, effects="SHADOWED", active=np.arange(k))
    got = relight.radiance(res.transfer, light)[:, 0]
    scale = np.max(local_light(ref.random_directions(rng, 4000)))
    # a 2-D blocked region: the discrepancy for convex sets, ~N^-3/4 = 0.0055 at 1024,
    # times the largest radiance, with a factor 2 of room
    assert np.max(np.abs(got - want)) <= 0.011 * scale, (got - want, scale)
