"""Groups that mix targets (``prt.targets.group``): a bowl cut in two, one half baked at
its vertices and the other at its texels, still holds the white furnace (1 everywhere
after enough bounces, never above), so a bounce that hits either half reads that half's
receivers; the written rows of each part are where the layout says."""

import math

import numpy as np
import pytest

from prt import bake, relight, targets

import meshes


def _uniform(order):
    light = np.zeros(order * order)
    light[0] = math.sqrt(4.0 * math.pi)
    return light


def _atlas(triangles):
    cells = math.ceil(math.sqrt(len(triangles)))
    k = np.arange(len(triangles))
    origin = np.stack([k % cells, k // cells], axis=1) / cells + 0.15 / cells
    shape = np.array([[0.0, 0.0], [0.7, 0.0], [0.0, 0.7]]) / cells
    return origin[:, None, :] + shape[None, :, :]


def _halves():
    """A hemisphere bowl as two meshes: the triangles on the x < 0 side (baked per vertex)
    and the others (per texel), each with its own copy of the vertices on the cut."""
    p, n, t = meshes.bowl(math.pi / 2.0, rings=6, segments=16)
    west = p[t].mean(axis=1)[:, 0] < 0
    parts = []
    for pick in (west, ~west):
        used, local = np.unique(t[pick], return_inverse=True)
        parts.append((p[used], n[used], local.reshape(-1, 3)))
    return parts


@pytest.fixture(scope="module")
def mixed_furnace():
    (vp, vn, vt), (tp, tn, tt) = _halves()
    uv = _atlas(tt)
    out = {}
    for bounces in (0, 8, 32):
        layout = targets.group([targets.VertexPart(vp, vn, vt, np.ones((len(vp), 3))),
                                targets.TexelPart(tp, tt, uv, tn[tt], 1.0, 160)])
        effects = "INTERREFLECTED" if bounces else "SHADOWED"
        # The furnace's limit 1 is the smooth bowl's: no face planes (test_face_planes.py)
        result = bake.Bake(layout.group, bake.Settings(order=3, rays=256, bounces=bounces, effects=effects,
                                                       face_planes=False)).run()
        white = relight.radiance(result.transfer, _uniform(3))[:, 0]
        out[bounces] = [white[pick] for pick in layout.picks]
    return out


def test_the_white_furnace_holds_across_a_vertex_half_and_a_texel_half(mixed_furnace):
    for vertex_half, texel_half in mixed_furnace.values():
        assert vertex_half.max() <= 1.0 + 1e-6 and texel_half.max() <= 1.0 + 1e-6
    assert np.all(mixed_furnace[0][0] < 0.6) and np.all(mixed_furnace[0][1] < 0.6)
    for half in (0, 1):
        assert np.all(mixed_furnace[32][half] >= mixed_furnace[8][half] - 1e-6)
        assert np.all(np.abs(mixed_furnace[32][half] - 1.0) <= 2e-3)


def test_shadows_alone_bake_only_the_written_rows():
    (vp, vn, vt), (tp, tn, tt) = _halves()
    rows = np.array([0, 3, 5])
    layout = targets.group([targets.VertexPart(vp, vn, vt, np.full((len(vp), 3), 0.5), rows=rows),
                            targets.TexelPart(tp, tt, _atlas(tt), tn[tt], 0.5, 64)], whole=False)
    texel_count = len(layout.samples[1].texels)
    np.testing.assert_array_equal(layout.group.active, np.r_[rows, len(vp) + np.arange(texel_count)])
    result = bake.Bake(layout.group, bake.Settings(order=2, rays=16, effects="SHADOWED")).run()
    assert len(result.transfer) == 3 + texel_count
    np.testing.assert_array_equal(layout.picks[0], [0, 1, 2])
    assert np.all(result.transfer[:, 0] > 0)


def test_a_group_of_vertices_alone_is_refused():
    p, n, t = meshes.bowl(math.pi / 2.0, rings=2, segments=8)
    with pytest.raises(ValueError, match="texels"):
        targets.group([targets.VertexPart(p, n, t, np.ones((len(p), 3)))])


def test_a_parts_rays_under_its_seed_key_do_not_depend_on_the_others():
    """``seed_key``: a part's ray seeds are its key and its own receiver indices, so the
    same part gets the same seeds first, second or alone in a group; without keys the
    parts are offset by those before them (their seeds never repeat)."""
    (vp, vn, vt), (tp, tn, tt) = _halves()
    uv = _atlas(tt)

    def seeds(parts):
        layout = targets.group(parts)
        return [layout.group.vertex_ids[rows] for rows in layout.rows]

    vertex = targets.VertexPart(vp, vn, vt, np.ones((len(vp), 3)), seed_key=7)
    texel = targets.TexelPart(tp, tt, uv, tn[tt], 1.0, 16, seed_key=11)
    first, second = seeds([vertex, texel]), seeds([texel, vertex])
    np.testing.assert_array_equal(first[0], second[1])
    np.testing.assert_array_equal(first[1], second[0])
    assert np.all(first[0] >> 32 == 7) and np.all(first[1] >> 32 == 11)
    np.testing.assert_array_equal(seeds([texel])[0], first[1])
    plain = seeds([targets.VertexPart(vp, vn, vt, np.ones((len(vp), 3))),
                   targets.TexelPart(tp, tt, uv, tn[tt], 1.0, 16)])
    assert not set(plain[0].tolist()) & set(plain[1].tolist())
