"""Members that move (``prt.moves``, issue 33): after a move, the light is the bake of the
layout shown, ray for ray; only rows whose rays can meet the moved member are traced.

The reference is ``prt.bake`` run fresh on the moved layout, never ``prt.moves`` itself:
with the tracer's frame shared the bits must be equal; with the frame a fresh bake picks
(the new layout's bounds) the few rays that graze an edge are counted."""

import numpy as np
import pytest

from prt import bake, moves, raytrace, sampling

import meshes

ORDER, RAYS = 4, 32


def _turn_z(degrees):
    a = np.radians(degrees)
    return np.array([[np.cos(a), -np.sin(a), 0.0], [np.sin(a), np.cos(a), 0.0], [0.0, 0.0, 1.0]])


def _layout(field_size=16, extent=3.0):
    """(positions, normals, triangles, members): a height field that shadows itself, and
    a box hovering over it; each member's rays seeded by its own key."""
    fp, fn, ft = meshes.height_field(size=field_size, extent=extent)
    bp, bn, bt = meshes.box([-0.2, -0.2, 0.45], [0.2, 0.2, 0.85])
    members = [moves.Member(0, len(fp), 0, len(ft)), moves.Member(len(fp), len(bp), len(ft), len(bt))]
    ids = np.concatenate([sampling.receiver_ids(11, np.arange(len(fp))), sampling.receiver_ids(22, np.arange(len(bp)))])
    return np.vstack([fp, bp]), np.vstack([fn, bn]), np.vstack([ft, bt + len(fp)]), members, ids


def _group(positions, normals, triangles, ids):
    return bake.Group(positions, normals, triangles, 0.8, vertex_ids=ids)


def _moved(positions, normals, member, turn, shift):
    rows = member.vertex_rows
    centre = positions[rows].mean(axis=0)
    return (positions[rows] - centre) @ turn.T + centre + shift, normals[rows] @ turn.T


def _fresh(positions, normals, triangles, ids, settings, frame=None):
    """A fresh bake of the layout; in ``frame`` (the tracer's) when given."""
    scene = None if frame is None else raytrace.RayScene(positions, triangles, frame=frame)
    try:
        return bake.Bake(_group(positions, normals, triangles, ids), settings, scene=scene).run().transfer
    finally:
        if scene is not None:
            scene.close()


@pytest.fixture(params=["SHADOWED", "AUTO"])
def settings(request):
    return bake.Settings(order=ORDER, rays=RAYS, bounces=0, effects=request.param, seed=5)


def test_a_move_gives_the_bake_of_the_new_layout_ray_for_ray(settings):
    p, n, t, members, ids = _layout()
    follow = moves.Follow.baked(_group(p, n, t, ids), members, settings)
    np.testing.assert_array_equal(follow.transfer, _fresh(p, n, t, ids, settings))  # at the bake: the bake
    new_p, new_n = _moved(p, n, members[1], _turn_z(30.0), np.array([0.5, -0.3, 0.0]))
    done = follow.move({1: (new_p, new_n)})
    p2, n2 = p.copy(), n.copy()
    p2[members[1].vertex_rows], n2[members[1].vertex_rows] = new_p, new_n
    np.testing.assert_array_equal(follow.transfer, _fresh(p2, n2, t, ids, settings, follow.frame))
    # the light changed where the box stood and where it stands, and only there
    before = _fresh(p, n, t, ids, settings)
    changed = np.flatnonzero(np.any(follow.transfer != before, axis=1))
    assert np.isin(changed, done.rows).all()
    field_rows = done.rows[done.rows < members[0].vertices]
    assert 0 < field_rows.size < 0.5 * members[0].vertices, field_rows.size
    assert done.rays_traced < 0.2 * done.rays_tested
    follow.close()


def test_against_a_fresh_bake_only_rays_that_graze_an_edge_differ(settings):
    """A fresh bake normalises the tracer by the new layout's bounds: float32 rounding of
    the coordinates then moves a ray that grazes an edge, so a row may differ by a ray
    or two (1 / 32 of a basis value each); most rows are the same bits."""
    p, n, t, members, ids = _layout()
    follow = moves.Follow.baked(_group(p, n, t, ids), members, settings)
    new_p, new_n = _moved(p, n, members[1], _turn_z(-50.0), np.array([-0.4, 0.5, 0.3]))
    follow.move({1: (new_p, new_n)})
    p2, n2 = p.copy(), n.copy()
    p2[members[1].vertex_rows], n2[members[1].vertex_rows] = new_p, new_n
    fresh = _fresh(p2, n2, t, ids, settings)
    differ = np.any(follow.transfer != fresh, axis=1)
    assert np.count_nonzero(differ) <= 0.02 * len(p), np.count_nonzero(differ)
    one_ray = np.abs(sampling_table_max()) / RAYS * 2.01
    assert np.abs(follow.transfer - fresh).max() <= 2 * one_ray
    follow.close()


def sampling_table_max():
    """The largest |y_lm| of the shared ray set: what one ray adds to a sum."""
    from prt import visibility
    return np.abs(visibility.SharedSet(RAYS, ORDER).table).max()


def test_a_box_moved_away_leaves_the_floor_as_the_floor_baked_alone():
    """The same rays, the same seed: a flat floor's rays meet nothing once the box is
    gone, so its light is, to the bit, a fresh bake of the floor alone (its own frame)."""
    p, n, t = meshes.floor_with_box(size=16)
    floor = 16 * 16
    members = [moves.Member(0, floor, 0, 2 * 15 * 15), moves.Member(floor, 8, 2 * 15 * 15, 12)]
    ids = np.concatenate([sampling.receiver_ids(3, np.arange(floor)), sampling.receiver_ids(4, np.arange(8))])
    settings = bake.Settings(order=ORDER, rays=RAYS, bounces=0, effects="SHADOWED", seed=2)
    follow = moves.Follow.baked(_group(p, n, t, ids), members, settings)
    alone = _fresh(p[:floor], n[:floor], t[:2 * 15 * 15], ids[:floor], settings)
    assert np.any(follow.transfer[:floor] != alone)  # its shadow is there
    done = follow.move({1: (p[floor:] + [1000.0, 0.0, 0.0], n[floor:])})
    np.testing.assert_array_equal(follow.transfer[:floor], alone)
    assert done.rows.size < len(p)
    follow.close()


def test_moving_back_gives_the_first_bits_and_two_members_move_at_once(settings):
    p, n, t, members, ids = _layout(field_size=12)
    given = p.copy(), n.copy()
    follow = moves.Follow.baked(_group(p, n, t, ids), members, settings)
    first = follow.transfer.copy()
    follow.move({1: _moved(p, n, members[1], _turn_z(90.0), np.array([0.3, 0.3, 0.0]))})
    assert np.any(follow.transfer != first)
    follow.move({1: (p[members[1].vertex_rows], n[members[1].vertex_rows])})
    np.testing.assert_array_equal(follow.transfer, first)
    # both at once: the field lifted and turned, the box slid
    field_p, field_n = _moved(p, n, members[0], _turn_z(10.0), np.array([0.0, 0.0, -0.1]))
    box_p, box_n = _moved(p, n, members[1], np.eye(3), np.array([-0.3, 0.0, 0.0]))
    follow.move({0: (field_p, field_n), 1: (box_p, box_n)})
    p2, n2 = np.vstack([field_p, box_p]), np.vstack([field_n, box_n])
    np.testing.assert_array_equal(follow.transfer, _fresh(p2, n2, t, ids, settings, follow.frame))
    np.testing.assert_array_equal(p, given[0])  # the caller's arrays stay as given
    np.testing.assert_array_equal(n, given[1])
    follow.close()


def test_a_member_far_from_every_receiver_costs_nearly_nothing():
    p, n, t, members, ids = _layout()
    p = p.copy()
    p[members[1].vertex_rows] += [0.0, 0.0, -50.0]  # far below the field: under every horizon
    settings = bake.Settings(order=ORDER, rays=RAYS, bounces=0, effects="SHADOWED", seed=1)
    follow = moves.Follow.baked(_group(p, n, t, ids), members, settings)
    done = follow.move({1: (p[members[1].vertex_rows] + [3.0, 0.0, 0.0], n[members[1].vertex_rows])})
    assert done.rays_traced == 0
    np.testing.assert_array_equal(done.rows, np.arange(members[0].vertices, len(p)))  # the box's own rows
    follow.close()


def test_bad_moves_are_refused_with_what_is_wrong():
    p, n, t, members, ids = _layout(field_size=8)
    follow = moves.Follow.baked(_group(p, n, t, ids), members, bake.Settings(order=2, rays=16, effects="SHADOWED"))
    with pytest.raises(ValueError, match="member 1 has 8 vertices"):
        follow.move({1: (np.zeros((3, 3)), np.zeros((3, 3)))})
    with pytest.raises(ValueError, match="no member 5"):
        follow.move({5: (np.zeros((8, 3)), np.zeros((8, 3)))})
    with pytest.raises(ValueError, match="must start at vertex"):
        moves.Follow.baked(_group(p, n, t, ids), members[1:], bake.Settings(order=2, rays=16, effects="SHADOWED"))
    with pytest.raises(ValueError, match="with shadows"):
        moves.Follow.baked(_group(p, n, t, ids), members, bake.Settings(order=2, rays=16, effects="UNSHADOWED"))
    follow.close()


def test_rays_of_creased_receivers_keep_their_face_planes_weights(settings):
    """A big box's corners (normals averaged over faces meeting at right angles) weigh
    their rays by the face planes they clear (``prt.faceplanes``): a small box moved by
    them changes such rays, and their sums stay those of a fresh bake."""
    bp, bn, bt = meshes.box([-1.0, -1.0, 0.0], [1.0, 1.0, 2.0])
    sp, sn, st = meshes.box([1.05, 1.05, 1.7], [1.45, 1.45, 2.1])  # by the top corner at (1, 1, 2)
    members = [moves.Member(0, 8, 0, 12), moves.Member(8, 8, 12, 12)]
    p, n, t = np.vstack([bp, sp]), np.vstack([bn, sn]), np.vstack([bt, st + 8])
    ids = np.concatenate([sampling.receiver_ids(7, np.arange(8)), sampling.receiver_ids(8, np.arange(8))])
    follow = moves.Follow.baked(_group(p, n, t, ids), members, settings)
    assert follow._bake.planes is not None and follow._bake.planes.faces[:8].all()  # every corner creased
    new_p = sp + [0.0, -2.5, 0.0]  # to the top corner at (1, -1, 2)
    done = follow.move({1: (new_p, sn)})
    assert np.any(done.rows < 8)  # big-box corners brought up to date by their changed rays
    p2 = np.vstack([bp, new_p])
    np.testing.assert_array_equal(follow.transfer, _fresh(p2, n, t, ids, settings, follow.frame))
    follow.close()


@pytest.fixture(params=["INTERREFLECTED", "AUTO"])
def bouncing(request):
    return bake.Settings(order=ORDER, rays=RAYS, bounces=2, effects=request.param, seed=3)


def _fresh_bake(positions, normals, triangles, ids, settings, frame):
    scene = raytrace.RayScene(positions, triangles, frame=frame)
    try:
        return bake.Bake(_group(positions, normals, triangles, ids), settings, scene=scene).run()
    finally:
        scene.close()


def test_with_bounces_a_move_gives_the_bake_of_the_new_layout_to_the_bit(bouncing):
    """The light bounced between the members follows them: the moved box's own rows, the
    field's rows whose rays met the box (their closest hits changed), and every row's
    bounces (a bounce reads every row) are those of a fresh bake, its bounced part and
    the bounces AUTO chose included."""
    p, n, t, members, ids = _layout(field_size=12)
    follow = moves.Follow.baked(_group(p, n, t, ids), members, bouncing)
    first = follow.transfer.copy()
    assert follow.bounces == 2 and follow.bounced is not None
    new_p, new_n = _moved(p, n, members[1], _turn_z(40.0), np.array([0.4, -0.2, -0.15]))
    done = follow.move({1: (new_p, new_n)})
    p2, n2 = p.copy(), n.copy()
    p2[members[1].vertex_rows], n2[members[1].vertex_rows] = new_p, new_n
    fresh = _fresh_bake(p2, n2, t, ids, bouncing, follow.frame)
    np.testing.assert_array_equal(follow.transfer, fresh.transfer)
    np.testing.assert_array_equal(follow.bounced, fresh.bounced)
    assert follow.bounces == fresh.bounces
    changed = np.flatnonzero(np.any(follow.transfer != first, axis=1))
    np.testing.assert_array_equal(np.sort(done.rows), changed)
    # the lamps' bounces: the moved layout's operator
    outgoing = np.random.default_rng(1).random((len(p), 3))
    np.testing.assert_array_equal(follow.light_bounce(outgoing), fresh.light_bounce(outgoing))
    # and back: the first bits
    follow.move({1: (p[members[1].vertex_rows], n[members[1].vertex_rows])})
    np.testing.assert_array_equal(follow.transfer, first)
    follow.close()


def test_with_bounces_and_creases_two_members_moved_at_once_match_a_fresh_bake(bouncing):
    bp, bn, bt = meshes.box([-1.0, -1.0, 0.0], [1.0, 1.0, 2.0])
    sp, sn, st = meshes.box([1.05, 1.05, 1.7], [1.45, 1.45, 2.1])
    members = [moves.Member(0, 8, 0, 12), moves.Member(8, 8, 12, 12)]
    p, n, t = np.vstack([bp, sp]), np.vstack([bn, sn]), np.vstack([bt, st + 8])
    ids = np.concatenate([sampling.receiver_ids(7, np.arange(8)), sampling.receiver_ids(8, np.arange(8))])
    follow = moves.Follow.baked(_group(p, n, t, ids), members, bouncing)
    big_p, big_n = _moved(p, n, members[0], _turn_z(15.0), np.array([0.0, 0.1, 0.0]))
    small_p = sp + [0.0, -2.4, 0.0]
    follow.move({0: (big_p, big_n), 1: (small_p, sn)})
    p2, n2 = np.vstack([big_p, small_p]), np.vstack([big_n, sn])
    fresh = _fresh_bake(p2, n2, t, ids, bouncing, follow.frame)
    np.testing.assert_array_equal(follow.transfer, fresh.transfer)
    follow.close()


def _with_stone(field_size=12):
    """The field and box, and a stone (a small box) as an occluder only: it shadows, it
    is not baked, and a hit on it returns no light."""
    p, n, t, members, ids = _layout(field_size=field_size)
    sp, _, st = meshes.box([0.6, 0.5, 0.3], [0.9, 0.8, 0.6])
    return p, n, t, members, ids, sp, st


def _occluded_group(p, n, t, ids, sp, st):
    return bake.Group(p, n, t, 0.8, vertex_ids=ids, occluder_positions=sp, occluder_triangles=st)


@pytest.mark.parametrize("effects", ["SHADOWED", "AUTO", "INTERREFLECTED"])
def test_an_occluder_that_moves_is_followed_as_members_are(effects):
    p, n, t, members, ids, sp, st = _with_stone()
    settings = bake.Settings(order=ORDER, rays=RAYS, bounces=1 if effects != "SHADOWED" else 0, effects=effects,
                             seed=4)
    stone = [moves.Member(0, len(sp), 0, len(st))]
    follow = moves.Follow.baked(_occluded_group(p, n, t, ids, sp, st), members, settings, stone)
    first = follow.transfer.copy()
    moved_stone = sp + [-1.2, -0.4, 0.1]
    done = follow.move({2: (moved_stone, None)})  # part 2: the first occluder
    assert 0 < done.rows.size < len(p)
    scene = raytrace.RayScene(np.vstack([p, moved_stone]), np.vstack([t, st + len(p)]), frame=follow.frame)
    try:
        fresh = bake.Bake(_occluded_group(p, n, t, ids, moved_stone, st), settings, scene=scene).run()
    finally:
        scene.close()
    np.testing.assert_array_equal(follow.transfer, fresh.transfer)
    # the box and the stone at once, then both back: the first bits
    box_p, box_n = _moved(p, n, members[1], _turn_z(20.0), np.array([0.2, 0.1, 0.0]))
    follow.move({1: (box_p, box_n), 2: (sp + [0.3, -1.5, 0.0], None)})
    follow.move({1: (p[members[1].vertex_rows], n[members[1].vertex_rows]), 2: (sp, None)})
    np.testing.assert_array_equal(follow.transfer, first)
    with pytest.raises(ValueError, match="occluder 0 has 8 vertices"):
        follow.move({2: (np.zeros((3, 3)), None)})
    follow.close()


def test_a_group_with_occluders_needs_them_named():
    p, n, t, members, ids, sp, st = _with_stone(field_size=8)
    with pytest.raises(ValueError, match="the occluders cover 0 vertices"):
        moves.Follow.baked(_occluded_group(p, n, t, ids, sp, st), members,
                           bake.Settings(order=2, rays=16, effects="SHADOWED"))


def _atlas(triangles):
    """A lightmap UV per corner (F, 3, 2): each triangle in its own cell of a square grid."""
    cells = int(np.ceil(np.sqrt(len(triangles))))
    k = np.arange(len(triangles))
    return (np.stack([k % cells, k // cells], axis=1) / cells + 0.15 / cells)[:, None, :] + \
        np.array([[0.0, 0.0], [0.7, 0.0], [0.0, 0.7]])[None] / cells


def _baked_in(group, settings, frame):
    """A fresh bake of a group of receivers sampling a surface, traced in ``frame``."""
    surface = group.surface
    scene = raytrace.RayScene(surface.positions, surface.triangles, frame=frame)
    try:
        return bake.Bake(group, settings, scene=scene).run().transfer
    finally:
        scene.close()


def _texel_layout(box_positions, bn, bt, fp, fn, ft, uv, samples=None):
    from prt import targets
    return targets.group([targets.TexelPart(fp, ft, uv, fn[ft], 0.8, 24, samples=samples, seed_key=11),
                          targets.VertexPart(box_positions, bn, bt, np.full((len(box_positions), 3), 0.8),
                                             seed_key=22)], whole=True, sparse=False)


@pytest.mark.parametrize("effects", ["SHADOWED", "AUTO", "INTERREFLECTED"])
def test_texels_traced_every_one_follow_the_box_ray_for_ray(effects):
    """A field baked per texel (every texel traced, none interpolated) under a box baked
    per vertex: the box moved, every texel's light is a fresh bake's of the new layout."""
    fp, fn, ft = meshes.height_field(size=10, extent=3.0)
    bp, bn, bt = meshes.box([-0.2, -0.2, 0.45], [0.2, 0.2, 0.85])
    uv = _atlas(ft)
    layout = _texel_layout(bp, bn, bt, fp, fn, ft, uv)
    texels = len(layout.rows[0])
    members = [moves.Member(0, len(fp), 0, len(ft), 0, texels), moves.Member(len(fp), len(bp), len(ft), len(bt),
                                                                            texels, len(bp))]
    settings = bake.Settings(order=ORDER, rays=RAYS, bounces=1 if effects != "SHADOWED" else 0, effects=effects,
                             seed=6)
    follow = moves.Follow.baked(layout.group, members, settings)
    first = follow.transfer.copy()
    new_bp, new_bn = _moved(bp, bn, moves.Member(0, len(bp), 0, len(bt)), _turn_z(25.0), np.array([0.5, 0.3, 0.0]))
    done = follow.move({1: (new_bp, new_bp, new_bn)})
    assert 0 < np.count_nonzero(done.rows < texels) < texels
    fresh_layout = _texel_layout(new_bp, bn @ _turn_z(25.0).T, bt, fp, fn, ft, uv, layout.samples[0])
    fresh = _baked_in(fresh_layout.group, settings, follow.frame)
    np.testing.assert_array_equal(follow.transfer, fresh)
    # the field slid under the box (its triangles now numbered after the box's by the
    # split scene): its texels' points as the layout makes them
    from prt import targets
    new_fp = fp + [0.3, -0.2, 0.05]
    points, normals, _ = targets.texel_points(layout.samples[0], new_fp, ft, fn[ft])
    follow.move({0: (new_fp, points, normals)})
    fresh_layout = _texel_layout(new_bp, bn @ _turn_z(25.0).T, bt, new_fp, fn, ft, uv, layout.samples[0])
    fresh = _baked_in(fresh_layout.group, settings, follow.frame)
    np.testing.assert_array_equal(follow.transfer, fresh)
    follow.move({0: (fp, *targets.texel_points(layout.samples[0], fp, ft, fn[ft])[:2]), 1: (bp, bp, bn)})
    np.testing.assert_array_equal(follow.transfer, first)
    follow.close()


def test_interpolated_texels_are_refused_with_why():
    from prt import targets
    fp, fn, ft = meshes.height_field(size=6, extent=3.0)
    uv = _atlas(ft)
    layout = targets.group([targets.TexelPart(fp, ft, uv, fn[ft], 0.8, 16)], sparse=True)
    with pytest.raises(ValueError, match="interpolated from their neighbours"):
        moves.Follow.baked(layout.group, [moves.Member(0, len(fp), 0, len(ft), 0, len(layout.rows[0]))],
                           bake.Settings(order=2, rays=16, effects="SHADOWED"))
