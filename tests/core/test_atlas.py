"""prt.atlas, xatlas's lightmap layout: a wavy sheet of quads (each polygon two
triangles sharing its corners) and a sphere laid out hold a texel bake at the
resolution they were laid out for (``prt.texels.check_uv``), every quad's corners one UV
each; a quad whose triangles xatlas put in two charts is glued back as the surface lies;
a fold is detached into a chart of its own."""

import numpy as np
import pytest

from prt import atlas, texels

import meshes

pytestmark = pytest.mark.skipif(atlas.missing() is not None, reason="xatlas is not installed")


def _wavy_quads(size=16):
    """(positions, triangles, corners, polygons, loops) of a size x size sheet of quads,
    a quad's corners its loops (4 a quad), each quad cut along a diagonal."""
    x, y = np.meshgrid(np.linspace(-1, 1, size + 1), np.linspace(-1, 1, size + 1))
    positions = np.stack([x, y, 0.3 * np.sin(3 * x) * np.cos(2 * y)], axis=-1).reshape(-1, 3)
    i, j = np.meshgrid(np.arange(size), np.arange(size))
    v0 = (j * (size + 1) + i).ravel()
    quad = np.stack([v0, v0 + 1, v0 + size + 2, v0 + size + 1], axis=1)
    loops = np.arange(quad.size).reshape(-1, 4)
    triangles = np.concatenate([quad[:, [0, 1, 2]], quad[:, [0, 2, 3]]])
    corners = np.concatenate([loops[:, [0, 1, 2]], loops[:, [0, 2, 3]]])
    polygons = np.tile(np.arange(len(quad)), 2)
    return positions, triangles, corners, polygons, quad.size


@pytest.mark.parametrize("resolution", [64, 256])
def test_a_sheet_of_quads_and_a_sphere_hold_a_texel_bake_at_their_resolution(resolution):
    sheet = _wavy_quads()
    layout = atlas.layout(*sheet[:4], sheet[4], resolution, 2)
    uv = layout.uv[sheet[2]]
    assert texels.check_uv(uv, resolution) is None
    assert layout.side <= resolution and layout.charts >= 1
    covered = np.count_nonzero(texels.sample(uv, resolution).inside) / resolution ** 2
    assert covered > 0.3, covered
    positions, _, triangles = meshes.convex_sphere(300)
    corners = np.arange(triangles.size).reshape(-1, 3)  # a triangle mesh: each triangle its own polygon
    sphere = atlas.layout(positions, triangles, corners, np.arange(len(triangles)), triangles.size, resolution, 2)
    assert texels.check_uv(sphere.uv[corners], resolution) is None
    assert sphere.charts >= 2  # a closed surface is cut to lie flat


def test_a_quad_cut_between_two_charts_is_glued_as_the_surface_lies():
    """A unit square quad, its triangles (0, 1, 2) and (0, 2, 3) charted apart: the second
    is unfolded onto the first's diagonal, so corner 3 lands where the square puts it."""
    positions = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0], [0.0, 1.0, 0.0]])
    triangles = np.array([[0, 1, 2], [0, 2, 3]])
    charted = np.array([[[10.0, 10.0], [12.0, 10.0], [12.0, 12.0]],  # a chart at scale 2
                        [[50.0, 50.0], [51.0, 51.0], [50.0, 51.0]]])  # another, elsewhere
    uv, glued = atlas._glued(charted, positions[triangles], triangles, np.zeros(2, np.int64),
                             np.array([0.5, 0.5]), 4)
    assert glued == 1
    np.testing.assert_allclose(uv, [[10.0, 10.0], [12.0, 10.0], [12.0, 12.0], [10.0, 12.0]], atol=1e-12)


def test_a_fold_is_detached_into_a_chart_of_its_own():
    """Two triangles of one chart lying on each other: one is moved out, the charts end
    apart and the layout overlaps nowhere."""
    uv = np.array([[0.0, 0.0], [4.0, 0.0], [0.0, 4.0], [4.0, 4.0], [1.0, 1.0], [5.0, 1.0], [1.0, 5.0]])
    corners = np.array([[0, 1, 2], [1, 3, 2], [4, 5, 6]])
    folded = texels.overlapping(uv[corners] / 8.0, 8)
    assert folded.tolist() == [True, True, True]
    assert atlas._detach(uv, corners, np.arange(3), np.array([False, False, True])) == 1
    assert not texels.overlapping(uv[corners] / uv.max(), 64).any()
