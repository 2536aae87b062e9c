"""A bake is a pure function of (geometry, materials, settings, seed) (docs/conventions.md,
section 7): threads, chunk sizes and a vertex range baked alone never change a byte; the seed does,
within Monte Carlo noise; and the scene's scale changes nothing.

The engine takes no inverse trigonometry on its byte-exact path: numpy 1.26's arctan2
(and arcsin, arctan) round differently in its AVX-512 and scalar loops, and which loop
runs depends on where arrays sit in memory. Frames come straight from the normal's
components instead (``sampling.normal_cos_sin``); these tests run the real code path.
"""

import math

import numpy as np
import pytest

from prt import bake, bounce, raytrace, relight, sampling

import meshes


@pytest.fixture(scope="module")
def field():
    return meshes.height_field(24)  # 576 vertices, valleys that shadow and light each other


def bake_it(mesh, effects="SHADOWED", bounces=0, rays=256, order=4, albedo=0.8, scale=1.0, **kw):
    p, n, t = mesh
    group_keys = {"active", "vertex_ids"}
    group = {k: kw.pop(k) for k in list(kw) if k in group_keys}
    res = bake.Bake(bake.Group(p * scale, n, t, albedo, **group),
                    bake.Settings(order=order, rays=rays, bounces=bounces, effects=effects, **kw)).run()
    return res


CASES = [("SHADOWED", 0), ("INTERREFLECTED", 2)]
ALL_CASES = CASES + [("AUTO", 3)]  # AUTO: a probe pass, then the rest where it was blocked


# ---------------------------------------------------------------- threads, chunks

@pytest.mark.parametrize("effects, bounces", ALL_CASES)
def test_threads_never_change_a_byte(monkeypatch, field, effects, bounces):
    one = bake_it(field, effects, bounces, threads=1)
    # small work items so two threads really share the tracing (and, where the bounce
    # gather has blocks, the bounces)
    monkeypatch.setattr(raytrace, "RAYS_PER_TASK", 4096)
    monkeypatch.setattr(bounce, "_ENTRIES_PER_BLOCK", 1000)
    two = bake_it(field, effects, bounces, threads=2)
    assert one.rays_traced == two.rays_traced <= 576 * 256
    assert one.effects == two.effects and one.bounces == two.bounces
    assert np.array_equal(one.transfer, two.transfer)


@pytest.mark.parametrize("effects, bounces", ALL_CASES)
def test_chunk_size_never_changes_a_byte(monkeypatch, field, effects, bounces):
    p, n, t = field
    whole = bake_it(field, effects, bounces)
    # A memory budget just big enough for the transfer itself (576 x 16 coefficients x
    # 1 channel x 8 bytes x 3) and tiny work items (3 vertices of 256 rays) cut the
    # bake into a couple of hundred pieces, whichever of the two sets the chunking.
    need = 576 * 16 * 1 * 8 * 3
    monkeypatch.setattr(raytrace, "RAYS_PER_TASK", 1000)
    monkeypatch.setattr(bounce, "_ENTRIES_PER_BLOCK", 37)
    job = bake.Bake(bake.Group(p, n, t, 0.8),
                    bake.Settings(order=4, rays=256, bounces=bounces, effects=effects, memory_budget=need))
    progress = list(job.steps())
    assert len(progress) > 50  # really in small pieces (one progress step per piece)
    assert progress[-1] == 1.0  # (monotony: see test_bake_auto.test_progress_never_goes_back)
    assert job.result.rays_traced == whole.rays_traced
    assert job.result.effects == whole.effects
    assert np.array_equal(whole.transfer, job.result.transfer)


def test_halves_baked_alone_match_the_whole(field):
    ids = np.arange(576)[::-1] * 7 + 3  # vertex ids need not be the indices
    whole = bake_it(field, vertex_ids=ids)
    first = bake_it(field, vertex_ids=ids, active=np.arange(288))
    second = bake_it(field, vertex_ids=ids, active=np.arange(288, 576))
    assert first.transfer.shape == (288, 16)
    assert np.array_equal(np.concatenate([first.transfer, second.transfer]), whole.transfer)
    odd = bake_it(field, vertex_ids=ids, active=np.arange(1, 576, 2))
    assert np.array_equal(odd.transfer, whole.transfer[1::2])
    # AUTO without bounces too: its probe decides per vertex
    whole = bake_it(field, "AUTO", 0, vertex_ids=ids)
    first = bake_it(field, "AUTO", 0, vertex_ids=ids, active=np.arange(288))
    second = bake_it(field, "AUTO", 0, vertex_ids=ids, active=np.arange(288, 576))
    assert first.rays_traced + second.rays_traced == whole.rays_traced < 576 * 256
    assert np.array_equal(np.concatenate([first.transfer, second.transfer]), whole.transfer)


def test_vertex_ids_not_indices_seed_the_rays(field):
    # the same vertex under another id gets other rays: ids really are the seed
    base = bake_it(field)
    moved = bake_it(field, vertex_ids=np.arange(576) + 1000)
    assert not np.array_equal(base.transfer, moved.transfer)


# ------------------------------------------------------------------------ the seed

def test_seed_same_bytes_and_other_seed_consistent():
    segments = 24
    mesh = meshes.bowl(math.pi / 2.0, rings=8, segments=segments)
    p, n, _ = mesh
    inner = np.arange(len(p) - segments)
    want = np.array([meshes.polygon_form_factor(p[i], n[i], p[-segments:]) for i in inner])
    light = np.zeros(16)
    light[0] = math.sqrt(4.0 * math.pi)
    results = {}
    for seed in (5, 5, 6):
        # The form factor is the smooth surface's: no face planes (tests/core/test_face_planes.py)
        res = bake_it(mesh, rays=512, albedo=1.0, seed=seed, active=inner, face_planes=False)
        if seed in results:
            assert np.array_equal(res.transfer, results[seed].transfer)
        results[seed] = res
    assert not np.array_equal(results[5].transfer, results[6].transfer)
    # both are right within the noise of test_bake_shadows' bowl check
    for seed in (5, 6):
        err = relight.radiance(results[seed].transfer, light)[:, 0] - want
        assert np.max(np.abs(err)) <= 0.03 and abs(np.mean(err)) <= 3e-3
    diff = relight.radiance(results[5].transfer - results[6].transfer, light)[:, 0]
    assert 0.0 < np.max(np.abs(diff)) <= 0.06


# ------------------------------------------------------------------------ the scale

@pytest.mark.parametrize("effects, bounces", CASES)
@pytest.mark.parametrize("scale", [1e-3, 1e3])
def test_scale_changes_nothing(field, effects, bounces, scale):
    base = bake_it(field, effects, bounces)
    scaled = bake_it(field, effects, bounces, scale=scale)
    assert scaled.rays_traced == base.rays_traced
    np.testing.assert_allclose(scaled.transfer, base.transfer, rtol=0, atol=1e-6)


@pytest.mark.parametrize("scale", [1e-3, 1e3])
def test_scale_changes_nothing_in_the_pit(scale):
    p, n, t = meshes.pit(1.0, 1.0)
    base = bake.Bake(bake.Group(p, n, t, 1.0, active=np.array([0])),
                     bake.Settings(order=5, rays=1024, bounces=0, effects="SHADOWED")).run()
    other = bake.Bake(bake.Group(p * scale, n, t, 1.0, active=np.array([0])),
                      bake.Settings(order=5, rays=1024, bounces=0, effects="SHADOWED")).run()
    np.testing.assert_allclose(other.transfer, base.transfer, rtol=0, atol=1e-6)


# ------------------------------------------------------------- bugs, left failing

def test_same_bake_twice_gives_the_same_bytes_in_one_process():
    # numpy 1.26 on AVX-512 rounds arctan2 differently in its SIMD and scalar loops, and
    # picks the loop by where the output sits in memory. Reproduction (the reason the
    # engine takes no inverse trigonometry):
    #     V = 576; a = np.random.default_rng(0).uniform(0, 1, V)
    #     b = np.random.default_rng(1).uniform(-1, 1, V)
    #     buf = np.zeros(4 * V); m = buf[:3 * V].reshape(V, 3); m[:, 2] = b
    #     np.arctan2(a, m[:, 2], out=buf[3 * V:])  # != np.arctan2(a, m[:, 2]) in ~170 places
    # Other allocations between calls, as any program makes, vary that placement.
    found = []
    # (1) the function itself, on fresh copies of the same normals
    for size in (12, 16, 20, 24, 30):
        n = meshes.height_field(size)[1]
        first = np.array(sampling.normal_cos_sin(np.array(n)))
        keep = []
        for i in range(300):
            keep = keep[-50:] + [np.empty(1 + (i * 7919) % 3000)]
            again = np.array(sampling.normal_cos_sin(np.array(n)))
            if not np.array_equal(again, first):
                found.append(f"normal_cos_sin: {size * size} normals, call {i}: max change "
                             f"{np.abs(again - first).max():.1e}")
                break
    # (2) its effect on the bake's bytes
    for size in (12, 16, 20, 24):
        mesh = meshes.height_field(size)
        first = bake_it(mesh, rays=64, order=3, threads=1).transfer
        keep = []
        for i in range(25):
            keep = keep[-50:] + [np.empty(1 + (i * 7919) % 3000)]
            again = bake_it(mesh, rays=64, order=3, threads=1).transfer
            if not np.array_equal(again, first):
                change = np.abs(again - first).max()
                found.append(f"bake of {size * size} vertices, run {i + 2}: max change {change:.1e}")
                break
    assert not found, "identical inputs, different bytes: " + "; ".join(found)


def test_bounces_with_active_vertices_are_refused_clearly(field):
    """A bounce needs the transfer of every vertex a ray hits, so a vertex range cannot
    bounce on its own: the engine says so instead of bouncing wrong (ranges merge
    exactly for shadows, see test_halves_baked_alone_match_the_whole)."""
    p, n, t = field
    for effects in ("INTERREFLECTED", "AUTO"):
        with pytest.raises(bake.BakeError, match="Bounces need every vertex"):
            bake.Bake(bake.Group(p, n, t, 0.8, active=np.arange(288, 576)),
                      bake.Settings(order=4, rays=64, bounces=2, effects=effects)).run()


def test_bounces_with_every_vertex_in_another_order_are_right(field):
    """``active`` may list every vertex in any order: rows follow it, bounces too."""
    p, n, t = field
    settings = bake.Settings(order=4, rays=64, bounces=2, effects="INTERREFLECTED")
    forward = bake.Bake(bake.Group(p, n, t, 0.8), settings).run().transfer
    order = np.arange(len(p))[::-1]
    backward = bake.Bake(bake.Group(p, n, t, 0.8, active=order), settings).run().transfer
    np.testing.assert_allclose(backward, forward[order], rtol=0, atol=1e-6)


def test_receiver_ids_keep_an_objects_key_and_its_own_indices():
    ids = sampling.receiver_ids(sampling.object_key("Floor"), np.arange(5))
    assert ids.dtype == np.int64 and np.all(ids >= 0)
    np.testing.assert_array_equal(ids & 0xFFFFFFFF, np.arange(5))
    assert len(set((ids >> 32).tolist())) == 1
    assert sampling.object_key("Floor") == sampling.object_key("Floor") != sampling.object_key("Floor.001")
    with pytest.raises(ValueError, match="31-bit"):
        sampling.receiver_ids(2 ** 31, np.arange(2))
    with pytest.raises(ValueError, match="receiver indices"):
        sampling.receiver_ids(1, np.array([-1]))
