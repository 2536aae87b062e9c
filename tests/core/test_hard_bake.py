"""Hard cases of the bake stay numerically stable.

Interreflection (what test_bake_furnace does not already cover: it checks the bowl at
bounces 0, 1, 2, 4, 8, 16, 32 with albedo 1, and albedo 0.99 at 32 bounces, grey, order 3):
here a deep pit (light needs many bounces to climb out), every bounce count 0..32, grey
0.99, white and coloured albedo at order 4. Under a uniform sky of radiance 1 a vertex's
radiance is its coefficient 0 times sqrt(4 pi) (the rotation to world space keeps band 0),
and energy conservation bounds it by its own albedo: the direct part is albedo times the
open fraction, each bounce albedo times weights summing to at most the blocked fraction
of values that are themselves at most 1. Each bounce adds non-negative light, so more
bounces never give less.

float32 storage: the transfer is stored in float32 attributes and relit in float32. Under
a sky with a sun of radiance 35,000 (SH ringing makes radiance cross zero near the sun's
shadow, so per-vertex relative error is meaningless there) the error is measured as in
the README, over the mean radiance, and against the rounding bound 2^-24 sum_j |T_j L_j|.
"""

import math

import numpy as np
import pytest

from prt import bake, envmap, relight, sh

import meshes

SQRT_4PI = math.sqrt(4.0 * math.pi)
BOUNCES = tuple(range(33))


@pytest.fixture(scope="module")
def pit():
    return meshes.pit(1.0, 2.0, segments=16, wall_rows=6)


def _uniform_radiance(transfer):
    """(V, C) radiance under a uniform sky of 1: coefficient 0 times sqrt(4 pi)."""
    t = transfer[:, 0]
    return (t[:, None] if t.ndim == 1 else t) * SQRT_4PI


def _ladder(mesh, albedo, order=4, rays=64):
    p, n, t = mesh
    out = []
    for b in BOUNCES:
        res = bake.Bake(bake.Group(p, n, t, albedo),
                        bake.Settings(order=order, rays=rays, bounces=b, effects="INTERREFLECTED", seed=3)).run()
        assert res.bounces == b
        out.append(res.transfer)
    return out


@pytest.fixture(scope="module")
def ladders(pit):
    colour = np.tile([0.99, 0.6, 1.0], (len(pit[0]), 1))
    return {"grey 0.99": (np.full((len(pit[0]), 1), 0.99), _ladder(pit, 0.99)),
            "white": (np.ones((len(pit[0]), 1)), _ladder(pit, 1.0)),
            "colour": (colour, _ladder(pit, colour))}


@pytest.mark.parametrize("name", ["grey 0.99", "white", "colour"])
def test_more_bounces_never_give_less_light(ladders, name):
    albedo, ladder = ladders[name]
    light = [_uniform_radiance(t) for t in ladder]
    for b in BOUNCES[1:]:
        assert np.all(light[b] >= light[b - 1]), (name, b, float(np.min(light[b] - light[b - 1])))
    # and the bounces matter: the pit floor (vertex 0) sees a fifth of the sky, so most
    # of its light comes from the walls where the albedo is near 1
    gain = light[32][0] - light[0][0]
    assert np.all(gain[albedo[0] >= 0.99] > 0.5) and np.all(gain > 0.05), gain


@pytest.mark.parametrize("name", ["grey 0.99", "white", "colour"])
def test_furnace_bound_holds_at_every_bounce(ladders, name):
    albedo, ladder = ladders[name]
    for b, t in zip(BOUNCES, ladder, strict=True):
        assert np.all(np.isfinite(t)), (name, b)
        light = _uniform_radiance(t)
        assert light.min() >= -1e-9, (name, b)
        # float32 gathers round each bounce by ~1e-7: the bound with that room
        assert np.all(light <= albedo + 1e-6), (name, b, float(np.max(light - albedo)))


def test_transfer_norm_stays_within_the_estimator_bound(ladders, pit):
    # ||T_direct|| <= ||cosine transfer|| + (blocked fraction) * order / sqrt(4 pi) (each
    # blocked ray subtracts y(d) / R, and sum_lm y_lm(d)^2 = order^2 / 4 pi); a bounce
    # is a weighted mean over hits with weights summing to <= albedo * blocked fraction,
    # so it multiplies the largest norm by at most albedo. Hence for albedo <= rho:
    # ||T_B|| <= (||cos|| + order / sqrt(4 pi)) sum_{b <= B} rho^b.
    order = 4
    cosine = np.linalg.norm(sh.per_coefficient(sh.clamped_cosine(order), order) / math.pi
                            * sh.basis(np.array([[0.0, 0.0, 1.0]]), order)[0])
    for name, rho in (("grey 0.99", 0.99), ("white", 1.0)):
        t = ladders[name][1][32]
        bound = (cosine + order / SQRT_4PI) * sum(rho ** b for b in BOUNCES)
        assert np.linalg.norm(t, axis=1).max() <= bound, name
        # (in practice far below: the sky is never more than the hemisphere)
        assert np.linalg.norm(t, axis=1).max() <= 2.0 * cosine, name


def test_colour_channels_bounce_as_their_own_grey_bakes(ladders):
    # A coloured bake's channel c equals a grey bake of albedo c (same rays, same hits):
    # a different code path (3 channels at once) for the same numbers.
    colour = ladders["colour"][1][32]
    assert colour.shape[2] == 3
    np.testing.assert_allclose(colour[:, :, 0], ladders["grey 0.99"][1][32], rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(colour[:, :, 2], ladders["white"][1][32], rtol=1e-6, atol=1e-9)


def test_zero_bounces_interreflected_is_the_shadowed_bake(pit, ladders):
    p, n, t = pit
    shadowed = bake.Bake(bake.Group(p, n, t, 0.99), bake.Settings(order=4, rays=64, bounces=0, effects="SHADOWED",
                                                                   seed=3)).run()
    np.testing.assert_array_equal(ladders["grey 0.99"][1][0], shadowed.transfer)


@pytest.mark.parametrize("bounces", [1000])
def test_hundreds_of_white_bounces_converge_below_one(pit, bounces):
    # The white pit converges to the furnace's fixed point 1 and never runs away; with
    # each corner lit from its own face, the light below the faces' planes is lost, so
    # it converges lower, never above.
    p, n, t = pit
    smooth, faceted = (bake.Bake(bake.Group(p, n, t, 1.0), bake.Settings(
        order=4, rays=64, bounces=bounces, effects="INTERREFLECTED", face_planes=planes)).run()
        for planes in (False, True))
    light = _uniform_radiance(smooth.transfer)
    assert np.all(np.isfinite(smooth.transfer)) and np.all(np.isfinite(faceted.transfer))
    assert light.max() <= 1.0 + 1e-6 and light.min() >= 0.99
    assert np.all(_uniform_radiance(faceted.transfer) <= light + 1e-6)


def test_auto_with_many_bounces_keeps_the_furnace_bound(pit):
    p, n, t = pit
    res = bake.Bake(bake.Group(p, n, t, 0.99), bake.Settings(order=4, rays=64, bounces=32, effects="AUTO")).run()
    assert np.all(np.isfinite(res.transfer))
    light = _uniform_radiance(res.transfer)
    assert light.min() >= -1e-9 and light.max() <= 0.99 + 1e-6
    assert res.bounces >= 2  # a deep white-ish pit needs them, so AUTO took them


# ------------------------------------------------------------------ float32 storage

def _sun_sky(height=256, width=512, sun_radiance=35000.0):
    """An equirect sky: a bluish gradient above, brown ground below, a 1.6-degree sun."""
    v = (np.arange(height) + 0.5) / height
    u = (np.arange(width) + 0.5) / width
    uu, vv = np.meshgrid(u, v)
    d = envmap.uv_to_direction(uu.ravel(), vv.ravel()).reshape(height, width, 3)
    up = np.clip(d[..., 2], 0.0, 1.0)
    img = np.stack([0.3 + 0.7 * up, 0.4 + 0.6 * up, np.full(up.shape, 0.9)], axis=-1)
    img[d[..., 2] < 0.0] = [0.2, 0.15, 0.1]
    sun = np.array([0.3, 0.5, 0.6]) / np.linalg.norm([0.3, 0.5, 0.6])
    disc = d @ sun > math.cos(math.radians(0.8))
    assert disc.sum() >= 4
    img[disc] = [sun_radiance, 0.95 * sun_radiance, 0.85 * sun_radiance]
    return img


@pytest.fixture(scope="module")
def sun_sky():
    return _sun_sky()


def _relit_error(transfer, light):
    """(storage error, live error, the rounding bound's worst ratio) of float32 transfer
    relit against the float64 transfer, errors over the mean |radiance| per channel."""
    exact = relight.radiance(transfer, light)
    stored = transfer.astype(np.float32)
    storage = relight.radiance(stored.astype(np.float64), light)
    live = relight.radiance(stored, light.astype(np.float32)).astype(np.float64)  # the live path
    mean = np.abs(exact).mean(axis=0)
    magnitude = relight.radiance(np.abs(transfer), np.abs(light))  # sum_j |T_j L_j|
    bound_ratio = np.max(np.abs(storage - exact) / (2.0 ** -24 * magnitude * 1.01 + 1e-300))
    return float(np.max(np.abs(storage - exact) / mean)), float(np.max(np.abs(live - exact) / mean)), bound_ratio


@pytest.mark.parametrize("order", [3, 5, 8])
@pytest.mark.parametrize("albedo", ["grey", "colour"])
def test_float32_transfer_relights_within_1e_5(sun_sky, order, albedo):
    p, n, t = meshes.bowl(math.pi / 2.0, rings=6, segments=16)
    a = 0.8 if albedo == "grey" else np.tile([0.9, 0.5, 0.2], (len(p), 1))
    T = bake.Bake(bake.Group(p, n, t, a), bake.Settings(order=order, rays=64, bounces=2,
                                                         effects="INTERREFLECTED")).run().transfer
    light = envmap.project_equirect(sun_sky, order)
    assert np.abs(light).max() > 10.0  # the sun is in there
    storage, live, bound = _relit_error(T, light)
    print(f"\norder {order} {albedo}: float32 storage {storage:.2e}, float32 live relight {live:.2e} "
          f"of the mean radiance; rounding bound used {bound:.0%}")
    assert storage < 1e-5 and live < 1e-5
    assert bound <= 1.0  # each stored T_j is within half an ulp: the bound cannot fail
