"""Sparse texel tracing (``prt.refine``): texels interpolated from coarser neighbours
reproduce what is linear across them exactly, never cross a gap between charts, and
miss no small occluder standing between them (the closed-form form factor of a thin
pole's sides); the interpolation operator and the transport composed with it are the
dense matrix products numpy computes."""

import math

import numpy as np

from prt import bake, refine, relight, targets

import meshes


def _plane_refine(res, extent=1.0):
    """A TexelRefine over a fully covered res x res plane in z = 0, texel centres as
    points, every normal +Z."""
    texels = np.arange(res * res)
    x, y = texels % res, texels // res
    points = np.stack([(x + 0.5) / res * 2 * extent - extent, (y + 0.5) / res * 2 * extent - extent,
                       np.zeros(len(texels))], axis=1)
    normals = np.tile([0.0, 0.0, 1.0], (len(texels), 1))
    return refine.TexelRefine(texels, res, points, normals, np.ones(len(texels), bool)), points


def _run_levels(r, fraction, probe=64, rays=512):
    """Drive a TexelRefine as the bake does, every probe answering ``fraction``."""
    fills, traced = [], [r.first()]
    while (candidates := r.candidates(fraction)) is not None:
        assert len(candidates)
        fill, rest = r.decide(fraction, probe, rays)
        fills.append(fill)
        traced.append(rest)
    return fills, np.concatenate(traced)


def test_a_linear_function_is_interpolated_exactly_from_the_coarse_lattice():
    res = 33
    r, points = _plane_refine(res)
    fills, traced = _run_levels(r, np.zeros(res * res))
    filled = np.concatenate([f.rows for f in fills])
    assert len(filled) + len(traced) == res * res and np.intersect1d(filled, traced).size == 0
    # An open plane: everything but the lattice of every 8th texel is interpolated.
    np.testing.assert_array_equal(np.sort(traced), np.flatnonzero((np.arange(res * res) % res % 8 == 0)
                                                                   & (np.arange(res * res) // res % 8 == 0)))
    linear = 0.3 + 2.0 * points[:, 0] - 0.7 * points[:, 1]
    values = np.where(np.isin(np.arange(res * res), traced), linear, np.nan)
    for fill in fills:
        fill.apply(values)
    np.testing.assert_allclose(values, linear, rtol=0, atol=1e-12)
    # The resolved operator says the same from the traced texels alone.
    interp = refine.Interpolation(res * res, fills)
    np.testing.assert_array_equal(interp.basis, np.sort(traced))
    np.testing.assert_allclose(interp.expand(linear[interp.basis]), linear, rtol=0, atol=1e-12)
    assert math.isclose(interp.share.sum(), res * res)


def test_texels_whose_neighbours_disagree_beyond_their_noise_are_traced():
    res = 17
    r, points = _plane_refine(res)
    # A step in the blocked share along x = 0: far beyond 512 rays' noise.
    fraction = np.where(points[:, 0] < 0.0, 0.5, 0.1)
    fills, traced = _run_levels(r, fraction)
    assert sum(len(f.rows) for f in fills) > 0.5 * res * res  # both flat sides are interpolated
    # Every texel whose sources straddle the step, or whose own probe disagrees with
    # them, is traced: so what was interpolated is the step itself, exactly.
    values = np.where(np.isin(np.arange(res * res), traced), fraction, np.nan)
    for fill in fills:
        fill.apply(values)
    np.testing.assert_array_equal(values, fraction)


def test_texels_between_charts_far_apart_in_space_are_traced():
    res = 17
    r, points = _plane_refine(res)
    # The right half of the image is a chart lifted 5 units away: same UV neighbours.
    right = points[:, 0] > 0.0
    r.points[right, 2] += 5.0
    fills, traced = _run_levels(r, np.zeros(res * res))
    for fill in fills:
        assert np.all((right[fill.rows][:, None] == right[fill.sources]) | (fill.weights == 0))


def test_interpolation_and_composed_transport_are_the_dense_products():
    res = 12
    r, _ = _plane_refine(res)
    rng = np.random.default_rng(3)
    fills, _ = _run_levels(r, np.zeros(res * res))
    interp = refine.Interpolation(res * res, fills)
    # The dense interpolation matrix, built by filling unit vectors level by level.
    t = len(interp.basis)
    dense = np.zeros((res * res, t))
    dense[interp.basis, np.arange(t)] = 1.0
    for fill in fills:
        fill.apply(dense)
    np.testing.assert_allclose(interp.expand(np.eye(t)), dense, rtol=0, atol=1e-15)
    # Transport entries from basis rows to any rows, resolved onto the basis.
    rows = np.sort(rng.choice(interp.basis, 200))
    cols = rng.integers(0, res * res, 200)
    weights = rng.random(200).astype(np.float32)
    position = np.full(res * res, -1)
    position[interp.basis] = np.arange(t)
    composed = interp.compose((rows, cols, weights))
    got = np.zeros((t, t))
    np.add.at(got, (composed[0], composed[1]), composed[2])
    full = np.zeros((t, res * res))
    np.add.at(full, (position[rows], cols), weights.astype(np.float64))
    np.testing.assert_allclose(got, full @ dense, rtol=1e-6, atol=1e-7)


def test_a_thin_pole_between_lattice_texels_keeps_its_contact_shadow():
    """A pole 6 cm thick on a 4 m floor, standing in the middle of a cell of the coarse
    lattice (every 8th texel, 50 cm apart): the four lattice texels around it see it
    alike, so only the texels' own probes can tell the shadow at its foot is there.
    Against the closed form (1 - the form factor of the sides each texel sees)."""
    ext, res, half = 2.0, 64, 0.03
    p = np.array([[-ext, -ext, 0.0], [ext, -ext, 0.0], [ext, ext, 0.0], [-ext, ext, 0.0]])
    t = np.array([[0, 1, 2], [0, 2, 3]])
    uv = (p[t][:, :, :2] + ext) / (2 * ext)
    centre = -ext + (36 + 0.5) * (2 * ext / res)
    lo, hi = [centre - half, centre - half, 0.0], [centre + half, centre + half, 1.0]
    box_p, _, box_t = meshes.box(lo, hi)
    layout = targets.group([targets.TexelPart(p, t, uv, np.tile([0.0, 0.0, 1.0], (2, 3, 1)), 1.0, res)],
                           occluder_positions=box_p, occluder_triangles=box_t)
    result = bake.Bake(layout.group, bake.Settings(order=4, rays=512, effects="SHADOWED")).run()
    assert result.interpolated > 0.9 * res * res
    light = np.zeros(16)
    light[0] = math.sqrt(4.0 * math.pi)
    radiance = relight.radiance(result.transfer, light)[:, 0]
    points = layout.group.positions
    distance = np.max(np.abs(points[:, :2] - centre), axis=1)
    near = (distance < 0.3) & (distance > half)
    c0, c1 = centre - half, centre + half
    sides = [[[c0, c0, 0], [c1, c0, 0], [c1, c0, 1], [c0, c0, 1]], [[c1, c0, 0], [c1, c1, 0], [c1, c1, 1], [c1, c0, 1]],
             [[c1, c1, 0], [c0, c1, 0], [c0, c1, 1], [c1, c1, 1]], [[c0, c1, 0], [c0, c0, 0], [c0, c0, 1], [c0, c1, 1]]]
    want = []
    for q in points[near]:
        seen = 0.0
        for side in np.array(sides, dtype=float):
            outward = np.cross(side[1] - side[0], side[3] - side[0])
            if np.dot(q - side.mean(axis=0), outward) > 0:
                seen += meshes.polygon_form_factor(q, [0.0, 0.0, 1.0], side)
        want.append(1.0 - seen)
    want = np.array(want)
    assert want.min() < 0.8  # the pole darkens its foot by over a fifth
    np.testing.assert_allclose(radiance[near], want, rtol=0, atol=0.03)
