"""The bake engine with texel receivers (``prt.targets.group`` of one texel part): an open plane's
texels get the cosine transfer exactly; a box's shadow on a 2-triangle floor is what a
vertex bake of the same points finds; the white furnace inside a bowl tends to 1 and
never passes it, so a hit's gather of a texel carries light as the vertices'
barycentric one does."""

import math

import numpy as np
import pytest

from prt import bake, relight, targets, texels, transfer

import meshes


def _texel_group(p, t, uv, normals, albedo, resolution, sparse=True, **occluders):
    layout = targets.group([targets.TexelPart(p, t, uv, normals, albedo, resolution)], sparse=sparse, **occluders)
    return layout.group, layout.samples[0]


def _uniform(order):
    light = np.zeros(order * order)
    light[0] = math.sqrt(4.0 * math.pi)
    return light


def _floor_quad(extent=2.0):
    p = np.array([[-extent, -extent, 0.0], [extent, -extent, 0.0], [extent, extent, 0.0], [-extent, extent, 0.0]])
    t = np.array([[0, 1, 2], [0, 2, 3]])
    uv = (p[t][:, :, :2] + extent) / (2.0 * extent)
    return p, t, uv, np.tile([0.0, 0.0, 1.0], (2, 3, 1))


def test_an_open_plane_gets_the_cosine_transfer_at_every_texel():
    p, t, uv, n = _floor_quad()
    group, samples = _texel_group(p, t, uv, n, 0.8, 16)
    assert len(samples.texels) == 256
    got = bake.Bake(group, bake.Settings(order=4, rays=64, effects="SHADOWED")).run()
    want = transfer.unshadowed(np.tile([0.0, 0.0, 1.0], (256, 1)), 4) * 0.8
    np.testing.assert_allclose(got.transfer, want, rtol=0, atol=1e-12)


def test_a_box_shadows_a_two_triangle_floor_as_a_vertex_bake_of_the_same_points():
    p, t, uv, n = _floor_quad()
    box_p, _, box_t = meshes.box([-0.4, -0.4, 0.0], [0.4, 0.4, 0.8])
    res = 24
    group, samples = _texel_group(p, t, uv, n, 0.8, res, sparse=False, occluder_positions=box_p,
                                  occluder_triangles=box_t)
    settings = bake.Settings(order=4, rays=128, effects="SHADOWED")
    texel = bake.Bake(group, settings).run().transfer
    # The reference: the floor as a fine grid whose vertices are the texel samples, the
    # rays seeded by the same ids, the box an occluder as above.
    grid, grid_t = meshes._floor(res + 1, 2.0)  # the corners; the samples are added as vertices
    points = group.positions
    positions = np.vstack([points, grid])
    vertex = bake.Bake(bake.Group(positions, np.tile([0.0, 0.0, 1.0], (len(positions), 1)), grid_t + len(points),
                                  0.8, vertex_ids=np.r_[samples.texels, np.arange(len(grid)) + 10**6],
                                  occluder_positions=box_p, occluder_triangles=box_t,
                                  active=np.arange(len(points))), settings).run().transfer
    dark = relight.radiance(texel, _uniform(4))[:, 0] < 0.75
    assert dark.sum() > 20  # the box's contact shadow is there
    # Both scenes are the same shadow caster over a plane: equal up to the few rays that
    # graze the box's edges from ray origins the two scenes normalise differently.
    close = np.all(np.abs(texel - vertex) <= 1e-9, axis=1)
    assert close.mean() > 0.95
    np.testing.assert_allclose(texel, vertex, rtol=0, atol=0.05)


def _atlas(triangles):
    """Per-corner UVs giving every triangle a chart of its own in a grid of cells, each a
    right triangle with a margin (a layout Lightmap Pack could make)."""
    cells = math.ceil(math.sqrt(len(triangles)))
    k = np.arange(len(triangles))
    origin = np.stack([k % cells, k // cells], axis=1) / cells + 0.15 / cells
    shape = np.array([[0.0, 0.0], [0.7, 0.0], [0.0, 0.7]]) / cells
    return origin[:, None, :] + shape[None, :, :]


@pytest.fixture(scope="module")
def bowl_furnace():
    p, n, t = meshes.bowl(math.pi / 2.0, rings=6, segments=16)
    uv = _atlas(t)
    assert texels.check_uv(uv, 192) is None
    out = {}
    for bounces in (0, 1, 8, 32):
        group, _ = _texel_group(p, t, uv, n[t], 1.0, 192)
        effects = "INTERREFLECTED" if bounces else "SHADOWED"
        # The furnace's limit 1 is the smooth bowl's: no face planes (test_face_planes.py)
        result = bake.Bake(group, bake.Settings(order=3, rays=256, bounces=bounces, effects=effects,
                                                face_planes=False)).run()
        out[bounces] = relight.radiance(result.transfer, _uniform(3))[:, 0]
    return out


def test_the_white_furnace_in_a_texel_baked_bowl_tends_to_one(bowl_furnace):
    white = bowl_furnace
    assert np.all(white[0] < 0.6)  # the bowl shadows itself
    for lo, hi in ((0, 1), (1, 8), (8, 32)):
        assert np.all(white[hi] >= white[lo] - 1e-6)
    for radiance in white.values():
        assert radiance.max() <= 1.0 + 1e-6
    assert np.all(np.abs(white[32] - 1.0) <= 2e-3)


def test_a_surface_group_takes_no_triangles_of_its_own():
    p, t, uv, n = _floor_quad()
    group, _ = _texel_group(p, t, uv, n, 0.8, 4)
    group.triangles = t
    with pytest.raises(bake.BakeError, match="surface"):
        bake.Bake(group, bake.Settings())


def test_a_texel_keeps_what_its_own_triangles_plane_lets_through():
    """A floor quad whose corners shade with normals tilted 25 degrees off its plane: a
    texel's interpolated normal n leans off its triangle's normal n_f, and under a
    uniform sky it keeps (1 + n . n_f) / 2 of the light (the cosine-weighted share of the
    hemisphere about n above the triangle's plane; Cycles rejects the rest), where the
    smooth normal alone would keep it all."""
    p, t, uv, _ = _floor_quad()
    tilt = math.radians(25.0)
    lean = np.array([math.sin(tilt), 0.0, math.cos(tilt)])
    n = np.tile(lean, (2, 3, 1))
    group, samples = _texel_group(p, t, uv, n, 1.0, 8, sparse=False)
    got = bake.Bake(group, bake.Settings(order=3, rays=64, effects="SHADOWED")).run()
    radiance = got.transfer @ _uniform(3)
    np.testing.assert_allclose(radiance, (1.0 + math.cos(tilt)) / 2.0, rtol=0, atol=1e-6)
    assert got.creased == len(samples.texels)
