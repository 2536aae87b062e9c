"""A seeded fuzz over bad meshes: every bake ends in finite transfer or a BakeError.

Each case is a random mesh of one kind (triangle soups, slivers, duplicate vertices and
faces, zero-area faces, flipped normals or windings, non-manifold edges and bowtie
vertices, open shells), then maybe scaled to 1e6 or 1e-6 units, moved far off the
origin, and given NaN / Inf / zero entries in its positions or normals; albedo grey or
coloured. Every case is baked with every effects mode at a small order and few rays.

What must hold, whatever the mesh (independent of the engine's own numbers):

* the bake returns, or raises ``BakeError``: never an exception from numpy or embreex;
* the transfer is finite, (V, n2) or (V, n2, 3);
* a vertex without a finite position and a finite, non-zero normal gets zero transfer;
* under a uniform sky of radiance 1 every vertex returns between 0 and its albedo (energy
  conservation: shadows only remove light, bounces return at most what was blocked);
* UNSHADOWED is the closed form albedo / pi * A_l * y_lm(n) (scipy's basis, A_l = pi,
  2 pi / 3, pi / 4, 0) wherever the normal is a clear direction (|n| >= 1e-6; a shorter
  one, such as a degenerate face's 1e-16, the bake may call unusable).
"""

import math

import numpy as np
import pytest

from prt import bake

import meshes
import sh_reference as ref

EFFECTS = ("AUTO", "UNSHADOWED", "SHADOWED", "INTERREFLECTED")
CASES = 100
A_L = np.array([math.pi, 2.0 * math.pi / 3.0, math.pi / 4.0, 0.0])  # clamped cosine, l < 4


def _unit(v):
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def _soup(rng):
    count = int(rng.integers(3, 60))
    triangles = rng.integers(0, count, (int(rng.integers(1, 80)), 3))  # repeated corners too
    return rng.uniform(-1.0, 1.0, (count, 3)), _unit(rng.standard_normal((count, 3))), triangles


def _slivers(rng):
    faces = int(rng.integers(2, 30))
    a, b = rng.uniform(-1.0, 1.0, (2, faces, 3))
    height = 10.0 ** rng.uniform(-15.0, -6.0, (faces, 1))  # third corner just off the edge a-b
    c = a + rng.uniform(0.0, 1.0, (faces, 1)) * (b - a) + height * _unit(rng.standard_normal((faces, 3)))
    positions = np.stack([a, b, c], axis=1).reshape(-1, 3)
    normals = np.repeat(_unit(np.cross(b - a, c - a)), 3, axis=0)
    return positions, normals, np.arange(3 * faces).reshape(faces, 3)


def _duplicates(rng):
    p, n, t = meshes.height_field(int(rng.integers(3, 10)))
    copy = rng.integers(0, 2, t.shape) * len(p)  # each corner from either copy
    return np.vstack([p, p]), np.vstack([n, n]), np.vstack([t + copy, t, t[: len(t) // 2]])


def _zero_area(rng):
    count = int(rng.integers(3, 30))
    base, along = rng.uniform(-1.0, 1.0, 3), _unit(rng.standard_normal((1, 3)))[0]
    positions = base + rng.uniform(-1.0, 1.0, (count, 1)) * along  # all on one line
    if rng.random() < 0.3:
        positions[:] = base  # all at one point
    return positions, _unit(rng.standard_normal((count, 3))), rng.integers(0, count, (int(rng.integers(1, 40)), 3))


def _flipped(rng):
    p, n, t = meshes.convex_sphere(int(rng.integers(8, 80)))
    how = int(rng.integers(0, 3))
    if how == 0:
        return p, -n, t  # normals inward, winding outward
    if how == 1:
        return p, n, t[:, [0, 2, 1]]  # winding inward
    t = t.copy()
    flip = rng.random(len(t)) < 0.5
    t[flip] = t[flip][:, [0, 2, 1]]
    return p, n * np.where(rng.random(len(n)) < 0.5, -1.0, 1.0)[:, None], t


def _non_manifold(rng):
    fins = int(rng.integers(3, 8))  # triangles sharing the edge 0-1
    angle = 2.0 * math.pi * np.arange(fins) / fins + rng.uniform(0.0, 0.3, fins)
    tips = np.stack([np.cos(angle), np.sin(angle), np.zeros(fins)], axis=1) * rng.uniform(0.1, 2.0, (fins, 1))
    bowtie = [[1.0, 1.0, -2.0], [1.0, -1.0, -2.0], [-1.0, 1.0, -2.0], [-1.0, -1.0, -2.0]]
    positions = np.vstack([[[0.0, 0.0, -1.0], [0.0, 0.0, 1.0]], tips + [0.0, 0.0, rng.uniform(-1.0, 1.0)], bowtie])
    k = 2 + fins
    triangles = np.vstack([[[0, 1, 2 + i] for i in range(fins)],
                           [[0, k, k + 1], [0, k + 2, k + 3]],  # two faces meeting at vertex 0 only
                           [[0, 1, 2]]])                        # and a face given twice
    return positions, _unit(rng.standard_normal((len(positions), 3))), triangles


def _open_shell(rng):
    kind = int(rng.integers(0, 4))
    if kind == 0:
        return meshes.bowl(rng.uniform(0.2, 3.0), rings=int(rng.integers(2, 6)), segments=int(rng.integers(3, 12)))
    if kind == 1:
        return meshes.pit(1.0, rng.uniform(0.1, 3.0), segments=int(rng.integers(3, 16)), wall_rows=2)
    if kind == 2:
        return meshes.height_field(int(rng.integers(2, 8)), amplitude=rng.uniform(0.0, 2.0))
    p = rng.uniform(-1.0, 1.0, (3, 3))
    return p, _unit(np.tile(np.cross(p[1] - p[0], p[2] - p[0]), (3, 1))), np.array([[0, 1, 2]])


KINDS = (_soup, _slivers, _duplicates, _zero_area, _flipped, _non_manifold, _open_shell)


def _case(seed):
    """(kind, positions, normals, triangles, albedo, rng for the settings) of one case."""
    rng = np.random.default_rng(seed)
    kind = KINDS[seed % len(KINDS)]
    p, n, t = kind(rng)
    p, n, t = np.array(p, dtype=np.float64), np.array(n, dtype=np.float64), np.array(t, dtype=np.int64)
    p *= rng.choice([1.0, 1e6, 1e-6])
    if rng.random() < 0.3:
        p += rng.uniform(-1.0, 1.0, 3) * rng.choice([1e-6, 1.0, 1e6])
    for arr, values in ((p, [np.nan, np.inf, -np.inf]), (n, [np.nan, np.inf, -np.inf, 0.0])):
        if rng.random() < 0.3:
            rows = rng.integers(0, len(arr), int(rng.integers(1, 4)))
            arr[rows, rng.integers(0, 3, rows.size)] = rng.choice(values, rows.size)
    if rng.random() < 0.2:
        n[rng.integers(0, len(n))] = 0.0
    albedo = (rng.uniform(0.0, 1.0, (len(p), 3)) if rng.random() < 0.5
              else np.full((len(p), 3), rng.choice([0.0, 0.5, 0.99, 1.0])))
    return kind.__name__.strip("_"), p, n, t, albedo, rng


def _problems(seed):
    kind, p, n, t, albedo, rng = _case(seed)
    usable = np.all(np.isfinite(p), axis=1) & np.all(np.isfinite(n), axis=1) & (np.abs(n).max(axis=1) > 0.0)
    with np.errstate(all="ignore"):
        clear = usable & (np.linalg.norm(np.where(usable[:, None], n, 0.0), axis=1) >= 1e-6)
    problems = []
    for effects in EFFECTS:
        settings = bake.Settings(order=int(rng.integers(1, 5)), rays=int(rng.choice([1, 3, 8, 16])),
                                 bounces=int(rng.choice([0, 1, 3])), effects=effects,
                                 seed=int(rng.integers(0, 1000)), threads=int(rng.integers(1, 3)))
        where = f"case {seed} ({kind}), {effects}"
        try:
            with np.errstate(all="ignore"):  # NaN input may warn on its way to being masked
                res = bake.Bake(bake.Group(p, n, t, albedo), settings).run()
        except bake.BakeError as err:
            if not str(err).strip():
                problems.append(f"{where}: BakeError without a message")
            continue
        except Exception as err:  # noqa: BLE001 - any other exception is the finding
            problems.append(f"{where}: {type(err).__name__} from inside: {err}")
            continue
        tr, n2 = res.transfer, settings.order ** 2
        if tr.shape not in ((len(p), n2), (len(p), n2, 3)):
            problems.append(f"{where}: transfer shape {tr.shape}")
            continue
        if not np.all(np.isfinite(tr)):
            problems.append(f"{where}: {np.count_nonzero(~np.isfinite(tr))} non-finite transfer values")
            continue
        if np.any(tr[~usable] != 0.0):
            problems.append(f"{where}: a vertex without a usable position and normal has non-zero transfer")
        light = (tr[:, 0, :] if tr.ndim == 3 else tr[:, :1]) * math.sqrt(4.0 * math.pi)
        top = albedo if tr.ndim == 3 else albedo[:, :1]
        if light.min() < -1e-9 or np.any(light > top + 1e-6):
            problems.append(f"{where}: uniform-sky radiance {light.min():.3g}..{light.max():.3g} outside [0, albedo]")
        if effects == "UNSHADOWED":
            cosine = ref.basis(n[clear], settings.order) / math.pi * A_L[ref.lm(settings.order)[0]][None, :]
            a = albedo[clear]
            want = cosine * a[:, :1] if tr.ndim == 2 else cosine[:, :, None] * a[:, None, :]
            if not np.allclose(tr[clear], want, rtol=0, atol=1e-12):
                problems.append(f"{where}: cosine transfer is not albedo / pi A_l y_lm(n)")
    return problems


@pytest.mark.parametrize("block", range(4))
def test_fuzzed_meshes_bake_to_finite_transfer_or_a_bake_error(block):
    seeds = range(block * CASES // 4, (block + 1) * CASES // 4)
    problems = [p for seed in seeds for p in _problems(seed)]
    assert not problems, "\n".join(problems)


def test_the_fuzz_covers_what_it_says():
    # Guards the generator: every kind, both scales, non-finite entries and colour occur.
    seen = {"kinds": set(), "scales": set(), "bad positions": 0, "bad normals": 0, "colour": 0}
    for seed in range(CASES):
        kind, p, n, _, albedo, _ = _case(seed)
        seen["kinds"].add(kind)
        finite = p[np.all(np.isfinite(p), axis=1)]
        span = np.ptp(finite, axis=0).max() if len(finite) > 1 else 0.0
        seen["scales"].add("huge" if span > 1e4 else "tiny" if 0 < span < 1e-4 else "unit")
        seen["bad positions"] += int(not np.all(np.isfinite(p)))
        seen["bad normals"] += int(not np.all(np.isfinite(n)))
        seen["colour"] += int(np.ptp(albedo, axis=1).max() > 0)
    assert seen["kinds"] == {k.__name__.strip("_") for k in KINDS}
    assert seen["scales"] == {"huge", "tiny", "unit"}
    assert min(seen["bad positions"], seen["bad normals"], seen["colour"]) >= 10, seen


# ------------------------------------------------------------------------- far scales

@pytest.fixture(scope="module")
def bowl():
    return meshes.bowl(math.pi / 2.0, rings=4, segments=8)


def _scaled_bake(mesh, scale, effects, offset=0.0):
    p, n, t = mesh
    return bake.Bake(bake.Group(p * scale + offset, n, t, 0.8),
                     bake.Settings(order=3, rays=32, bounces=2, effects=effects)).run().transfer


@pytest.mark.parametrize("scale", [1e-15, 1e-6, 1e6, 1e15])
@pytest.mark.parametrize("effects", EFFECTS)
def test_every_effect_is_the_same_from_1e_15_to_1e15(bowl, scale, effects):
    # (test_bake_determinism checks 1e-3 and 1e3; a millimetre scan and a planet are further)
    np.testing.assert_allclose(_scaled_bake(bowl, scale, effects), _scaled_bake(bowl, 1.0, effects),
                               rtol=0, atol=1e-6)


@pytest.mark.parametrize("scale", [1e-40, 1e-25, 1e25, 1e100, 1e150])
def test_shadows_are_the_same_at_any_scale(bowl, scale):
    np.testing.assert_allclose(_scaled_bake(bowl, scale, "SHADOWED"), _scaled_bake(bowl, 1.0, "SHADOWED"),
                               rtol=0, atol=1e-6)


def test_a_small_mesh_far_from_the_origin_bakes_as_at_the_origin(bowl):
    # 2 mm across, 1e5 units away: float64 positions hold it to 1e-11, the ray scene
    # (float32, normalised about the mesh's own centre) to 1e-7 of its size.
    for effects in EFFECTS:
        np.testing.assert_allclose(_scaled_bake(bowl, 1e-3, effects, offset=1e5), _scaled_bake(bowl, 1.0, effects),
                                   rtol=0, atol=1e-6)
