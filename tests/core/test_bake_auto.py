"""AUTO's decisions (rays, bounces, channels) and what they mean, and the per-channel
linearity of colour bakes.

Closed forms for the spherical caps (inside of a sphere, front faces inward): a point on
a cap of polar half-angle c sees the cap with form factor f = (1 - cos c) / 2 (the
sphere's equal-view property), the sky with 1 - f. Under a uniform sky of 1, white,
bounce k adds f^k (1 - f), so the k-th bounce's share of the light gathered so far is
f^k / sum_{j<k} f^j: AUTO, which stops once that share is below BOUNCE_CUTOFF, must stop
after exactly the last k whose share is at least the cutoff.
"""

import math

import numpy as np
import pytest

from prt import bake, raytrace, relight

import meshes


def uniform(order):
    light = np.zeros(order * order)
    light[0] = math.sqrt(4.0 * math.pi)
    return light


def run(mesh, albedo=0.8, **settings):
    p, n, t = mesh
    group_keys = {"active", "vertex_ids", "occluder_positions", "occluder_triangles"}
    group = {k: settings.pop(k) for k in list(settings) if k in group_keys}
    settings.setdefault("order", 3)
    settings.setdefault("rays", 256)
    return bake.Bake(bake.Group(p, n, t, albedo, **group), bake.Settings(**settings)).run()


def expected_auto_bounces(f, asked):
    done = 0
    for k in range(1, asked + 1):
        share = f ** k / sum(f ** j for j in range(k))
        if share < bake.BOUNCE_CUTOFF:
            break
        done = k
    return done


# ---------------------------------------------------------------------- no rays

@pytest.mark.parametrize("mesh", [meshes.convex_sphere(200), meshes.box([0, 0, 0], [1, 2, 3])],
                         ids=["hull-sphere", "box"])
def test_convex_mesh_needs_no_rays(mesh):
    res = run(mesh, effects="AUTO", bounces=3)
    assert res.rays_traced == 0
    assert res.effects == "cosine only"
    assert res.bounces == 0
    assert "convex" in res.reason
    # and it really is the unshadowed transfer on the smooth surface, and a shadowed
    # bake's (nothing blocks) with each corner lit from its own face
    unshadowed = run(mesh, effects="UNSHADOWED")
    smooth = run(mesh, effects="AUTO", bounces=3, face_planes=False)
    np.testing.assert_allclose(smooth.transfer, unshadowed.transfer, rtol=0, atol=1e-12)
    np.testing.assert_allclose(res.transfer, run(mesh, effects="SHADOWED").transfer, rtol=0, atol=1e-12)


def test_convex_mesh_with_occluders_is_traced():
    p, n, t = meshes.convex_sphere(200)
    wall_p = np.array([[2.0, -5, -5], [2.0, 5, -5], [2.0, 0, 5]])
    res = run((p, n, t), effects="AUTO", bounces=0, occluder_positions=wall_p,
              occluder_triangles=np.array([[0, 1, 2]]))
    assert res.rays_traced > 0
    assert res.effects == "shadows"


def test_dented_sphere_is_not_convex():
    res = run(meshes.dented_sphere(200), effects="AUTO", bounces=0)
    assert res.rays_traced > 0
    assert "convex" not in res.reason


# -------------------------------------------------------------------- bounces

def test_dark_albedo_gets_no_bounces():
    mesh = meshes.bowl(math.pi / 2.0, rings=6, segments=24)
    res = run(mesh, 0.003, effects="AUTO", bounces=4)
    assert res.bounces == 0
    assert res.effects == "shadows"
    assert "albedo" in res.reason and "bounce" in res.reason
    assert res.rays_traced > 0
    # and what it left out is below the cutoff: the bounce adds 0.003 * 1/2 of the light
    full = run(mesh, 0.003, effects="INTERREFLECTED", bounces=4)
    add = relight.radiance(full.transfer - res.transfer, uniform(3))
    base = relight.radiance(res.transfer, uniform(3))
    assert np.mean(add) < bake.BOUNCE_CUTOFF * np.mean(base)


@pytest.mark.parametrize("cap_degrees", [45, 60])
def test_auto_stops_bouncing_where_the_closed_form_says(cap_degrees):
    cap = math.radians(cap_degrees)
    f = (1.0 - math.cos(cap)) / 2.0
    want = expected_auto_bounces(f, 10)
    # margins: the deciding shares are >= 2x / <= 0.6x the cutoff, far outside the few
    # per cent that ray noise and faceting move f by
    assert want == {45: 2, 60: 3}[cap_degrees]
    res = run(meshes.bowl(cap, rings=6, segments=24), 1.0, effects="AUTO", bounces=10)
    assert res.bounces == want < 10
    assert res.effects == f"shadows + {want} bounces"
    ordinal = {3: "3rd", 4: "4th"}[want + 1]
    assert f"a {ordinal} bounce would add" in res.reason, res.reason
    # asking for fewer than AUTO would do is obeyed, and the reason says it was the limit
    res = run(meshes.bowl(cap, rings=6, segments=24), 1.0, effects="AUTO", bounces=1)
    assert res.bounces == 1
    assert "stopped at the 1-bounce limit" in res.reason and "asked for" not in res.reason, res.reason


def test_interreflected_does_every_bounce_asked_for():
    res = run(meshes.bowl(math.radians(45), rings=6, segments=24), 1.0, effects="INTERREFLECTED", bounces=10)
    assert res.bounces == 10
    assert res.effects == "shadows + 10 bounces"


# ------------------------------------------------------------------------ rays

def test_auto_traces_fewer_rays_where_the_sky_is_open():
    mesh = meshes.floor_with_box(size=20)
    auto = run(mesh, effects="AUTO", bounces=0)
    shadowed = run(mesh, effects="SHADOWED", bounces=0)
    count = len(mesh[0])
    assert shadowed.rays_traced == count * 256
    probe = count * 32  # an eighth of the rays, for every vertex
    assert probe <= auto.rays_traced < 0.5 * shadowed.rays_traced
    # a vertex either stopped after its probe (then it has the unshadowed transfer) or
    # traced the rest of its rays: then it has exactly SHADOWED's rays, hence its bytes
    unshadowed = run(mesh, effects="UNSHADOWED")
    traced = np.any(np.abs(auto.transfer - unshadowed.transfer) > 1e-12, axis=1)
    assert 0 < traced.sum() < 0.5 * count
    np.testing.assert_allclose(auto.transfer[traced], shadowed.transfer[traced], rtol=0, atol=1e-12)
    # the floor right next to the box is among the traced (the box covers much of its sky)
    floor_near = np.linalg.norm(mesh[0][:, :2], axis=1) < 0.7
    floor_near[400:] = False
    assert floor_near.sum() >= 4 and np.all(traced[floor_near])


def test_auto_probe_passers_are_not_biased():
    # BUG (prt/bake.py AUTO probe; README "their cosine transfer is exact"): a vertex
    # whose 32-ray probe is never blocked stops with the *unshadowed* transfer, which is
    # exact only if nothing at all blocks its hemisphere. On a shallow bowl (cap of
    # 25 degrees, inside) every vertex has f = (1 - cos 25 deg) / 2 = 4.7% of its
    # cosine-weighted hemisphere blocked, so (1 - f)^32 = 21% of them pass the probe and
    # come out 4.7% too bright (white, uniform sky: 1.0 instead of 0.953); SHADOWED gets
    # them right. Reproduction:
    #     p, n, t = meshes.bowl(math.radians(25), rings=6, segments=24)
    #     Bake(Group(p, n, t, 1.0), Settings(order=3, rays=256, bounces=0, effects="AUTO"))
    #     -> rays_traced 16288 of 37120; radiance 1.0 at the probe-passers.
    # AUTO is meant to save rays without changing the answer beyond the ray noise.
    cap = math.radians(25)
    mesh = meshes.bowl(cap, rings=6, segments=24)
    p, n, _ = mesh
    inner = np.arange(len(p) - 24)
    want = np.array([meshes.polygon_form_factor(p[i], n[i], p[-24:]) for i in inner])
    assert np.all(np.abs(want - (1.0 - (1.0 - math.cos(cap)) / 2.0)) < 0.01)
    # the noise allowance of the shadow tests (0.03 at 512 rays; here 256): SHADOWED passes
    shadowed = run(mesh, 1.0, effects="SHADOWED", bounces=0, active=inner)
    err_s = relight.radiance(shadowed.transfer, uniform(3))[:, 0] - want
    assert np.max(np.abs(err_s)) <= 0.03
    auto = run(mesh, 1.0, effects="AUTO", bounces=0, active=inner)
    err_a = relight.radiance(auto.transfer, uniform(3))[:, 0] - want
    assert np.max(np.abs(err_a)) <= 0.03, (
        f"AUTO is off by up to {np.max(np.abs(err_a)):.3f} at {np.sum(np.abs(err_a) > 0.03)} of {inner.size} vertices")


# -------------------------------------------------------------------- progress

@pytest.mark.parametrize("effects", ["SHADOWED", "INTERREFLECTED", "AUTO"])
def test_progress_never_goes_back(monkeypatch, effects):
    # BUG (prt/bake.py Bake._trace, AUTO only): progress is rays traced / rays planned,
    # and AUTO plans only its probe pass at first (an eighth of the rays), so it climbs to
    # 0.99 during the probe, then falls back when the second pass is planned (here from
    # 0.99 to 0.74; the operator's progress bar and "s left" follow it). Reproduction
    # (slices of 4096 rays, so the probe takes several steps; a 30k-vertex mesh at the
    # default slice size does the same):
    #     raytrace.RAYS_PER_TASK = 4096
    #     list(Bake(Group(*meshes.floor_with_box(), 0.8), Settings(order=4, rays=256,
    #          bounces=0, effects="AUTO")).steps())
    #     -> [0.314, 0.627, 0.941, 0.99, 0.739, 0.913, 0.99, 1.0]
    # A fraction done must not decrease.
    monkeypatch.setattr(raytrace, "RAYS_PER_TASK", 4096)
    p, n, t = meshes.floor_with_box()
    job = bake.Bake(bake.Group(p, n, t, 0.8), bake.Settings(order=4, rays=256, bounces=1, effects=effects))
    progress = list(job.steps())
    assert len(progress) > 3 and progress[-1] == 1.0
    assert all(0.0 <= x <= 1.0 for x in progress)
    assert all(b >= a for a, b in zip(progress, progress[1:], strict=False)), [round(x, 3) for x in progress]


# -------------------------------------------------------------------- channels

def test_grey_albedo_bakes_one_channel():
    mesh = meshes.height_field(12)
    rng = np.random.default_rng(1)
    grey = rng.uniform(0.1, 0.9, len(mesh[0]))
    for albedo in (0.5, grey, np.repeat(grey[:, None], 3, axis=1)):
        res = run(mesh, albedo, effects="AUTO", bounces=2)
        assert res.channels == 1 and res.transfer.ndim == 2
        assert "grey" in res.reason and "1 channel" in res.reason


def test_coloured_albedo_with_bounces_bakes_three_channels():
    mesh = meshes.height_field(12)
    count = len(mesh[0])
    albedo = np.tile([0.8, 0.4, 0.2], (count, 1))
    for effects in ("AUTO", "INTERREFLECTED"):
        res = run(mesh, albedo, effects=effects, bounces=2, order=4)
        assert res.channels == 3
        assert res.transfer.shape == (count, 16, 3)
        assert "3 channels" in res.reason


@pytest.mark.parametrize("effects, bounces", [("INTERREFLECTED", 2), ("SHADOWED", 0), ("UNSHADOWED", 0)])
def test_each_channel_is_a_grey_bake_with_that_albedo(effects, bounces):
    # The engine is linear per channel: the colour bake's channel c equals a grey bake
    # with albedo[:, c] (same rays; float32 bounce sums, hence 1e-5).
    mesh = meshes.bowl(math.pi / 2.0, rings=6, segments=24)
    count = len(mesh[0])
    rng = np.random.default_rng(2)
    albedo = np.tile([0.8, 0.4, 0.2], (count, 1)) * rng.uniform(0.7, 1.0, (count, 1))
    colour = run(mesh, albedo, effects=effects, bounces=bounces, order=4)
    assert colour.transfer.shape == (count, 16, 3)
    for c in range(3):
        grey = run(mesh, albedo[:, c], effects=effects, bounces=bounces, order=4)
        assert grey.channels == 1
        np.testing.assert_allclose(colour.transfer[:, :, c], grey.transfer, rtol=0, atol=1e-5)
    # not trivially equal: bounces make the channels differ by more than the albedo ratio
    if bounces:
        ratio = colour.transfer[:, 0, 2] / colour.transfer[:, 0, 0]
        assert np.all(ratio < albedo[:, 2] / albedo[:, 0] - 0.01)
