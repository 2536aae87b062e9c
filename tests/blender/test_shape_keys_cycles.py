"""Issue 20's accuracy aims for shape keys, against Cycles on the shape shown.

A 41 x 41 grid (2 m, grey 0.8, smooth-shaded: flat-shaded, its fold line would get a
row per side, ``test_hard_edges_shapes``) whose half x > 0 folds up about its middle by
a shape key (``scenes.fold_grid``: the flap faces the fixed half, so it shades
it and bounces light onto it), under forest.exr, order 6, 512 rays, one bounce (the
issue's table's conditions; effects AUTO, bright lights extracted as the scene's
default), against Cycles' diffuse bake of the same evaluated surface (the keys set
before it) at 1,024 samples with one diffuse bounce (DIRECT + INDIRECT + COLOR). Each
shape is lit three ways: (a) a bake at value 0 only (``shape_keys='SHOWN'``, then the
keys set: the basis's light, as before the issue), (b) the EACH bake (the defaults)
relit at the values, (c) a fresh SHOWN bake of that very shape (the floor). Error per
vertex over Cycles' mean radiance, median / p95; ``-s`` prints every row (the tables in
docs/shape_keys.md)."""

import sys

import bpy
import numpy as np
import pytest

import scenes
from installed import MODULE

pytestmark = [pytest.mark.skipif(bpy.app.version < (5, 0, 0), reason="the aims were measured with Blender 5.0"),
              pytest.mark.slow]

BAKE = {"order": 6, "rays": 512, "bounces": 1}
SAMPLES = 1024
KEY_AT_ONE = 0.003  # a key at 1 alone is lit as a fresh bake of its shape, within 0.3 points
FLOOR_SLACK = (0.005, 0.03)  # a shape between the baked ones: 0.5 points over the floor's median, 3 over its p95


def _figures(colours, cycles):
    err = scenes.relative_error(colours, cycles)
    return float(np.median(err)), float(np.percentile(err, 95))


def _cycles(scene, obj, samples=SAMPLES):
    """Cycles' bake of the surface ``obj`` shows (its keys as set), with one diffuse
    bounce, every other object out of the render."""
    others = [o for o in scene.objects if o is not obj and not o.hide_render]
    for o in others:
        o.hide_render = True
    scene.cycles.max_bounces = 1
    scene.cycles.diffuse_bounces = 1
    try:
        return scenes.cycles_diffuse_bake(scene, obj, samples=samples, passes=("DIRECT", "INDIRECT", "COLOR"))
    finally:
        for o in others:
            o.hide_render = False


def _set(obj, values):
    for name, value in values.items():
        obj.data.shape_keys.key_blocks[name].value = value


def _three_ways(scene, obj, values, samples=SAMPLES):
    """{"a", "b", "c": (median, p95)} for ``obj`` (baked EACH) with its keys at
    ``values`` (name -> value): (a) a SHOWN bake at 0 relit there, (b) ``obj`` relit
    there, (c) a fresh SHOWN bake of that shape; each against Cycles on that shape
    (at ``samples``)."""
    basis = scenes.baked_copy_at(obj, {name: 0.0 for name in values}, BAKE)
    fresh = scenes.baked_copy_at(obj, values, BAKE)  # _copy_at leaves its twins out of the render
    _set(obj, values)
    _set(basis, values)
    each = scenes.relit(scene, obj)[0]
    before = scenes.relit(scene, basis)[0]
    cycles = _cycles(scene, obj, samples)
    return {"a": _figures(before, cycles), "b": _figures(each, cycles),
            "c": _figures(scenes.colors(fresh.data), cycles), "cycles": cycles, "each": each}


def _row(label, obj, figures):
    shapes = len(sys.modules[MODULE].operators.data.shape_keys.read_record(obj.data.prt)["samples"]) + 1
    cells = " | ".join(f"{figures[k][0]:.2%} / {figures[k][1]:.2%}" for k in "abc")
    print(f"\n| {label} | {shapes} | {cells} |")


def _limits(fresh, aim=None):
    """(median, p95) a shape between the baked ones is held to: the ``aim`` (None:
    none), or, where the fresh bake's floor ``fresh`` is above it, the floor plus its
    slack."""
    return tuple(fresh[i] + FLOOR_SLACK[i] if aim is None or fresh[i] > aim[i] else aim[i] for i in range(2))


def _meets(figures, limits):
    return figures[0] <= limits[0] and figures[1] <= limits[1]


def _as_fresh(figures):
    """Whether (b) is (c) within ``KEY_AT_ONE`` in median and p95."""
    return all(abs(figures["b"][i] - figures["c"][i]) <= KEY_AT_ONE for i in range(2))


@pytest.fixture
def forest(scene):
    scenes.world_with_hdri(scene, "forest")
    return scene


def _each_baked(degrees, keys=("Fold",)):
    obj, _ = scenes.fold_grid(degrees, keys=keys)
    scenes.select_only(obj)
    assert bpy.ops.prt.bake(**BAKE) == {"FINISHED"}  # shape_keys='EACH', the default
    return obj


def test_a_fold_of_30_degrees_against_cycles(forest):
    """The 30 deg fold (no in-between: the basis and the key at 1): at 0.5 median <= 1 %,
    p95 <= 2 % (or the floor where it is above those), against Cycles at 4,096 samples:
    at 1,024 Cycles' own noise is of the aim's size (a second seed differs from the first
    by 0.64 % / 1.73 %, and the blend scores 2.00 % against one seed, 1.95 % to 1.99 %
    against others); at 1, as a fresh bake of that shape within 0.3 points."""
    obj = _each_baked(30)
    half = _three_ways(forest, obj, {"Fold": 0.5}, samples=4 * SAMPLES)
    _row("30 deg fold at 0.5", obj, half)
    again = _cycles(forest, obj)  # Cycles' own noise at 1,024 samples, beside the aim
    noise, other = _figures(again, half["cycles"]), _figures(half["each"], again)
    print(f"30 deg fold at 0.5: Cycles at 1,024 samples against 4,096 {noise[0]:.2%} / {noise[1]:.2%}; "
          f"(b) against Cycles at 1,024 {other[0]:.2%} / {other[1]:.2%}")
    one = _three_ways(forest, obj, {"Fold": 1.0})
    _row("30 deg fold at 1", obj, one)
    aim = (0.01, 0.02)
    assert not _meets(half["a"], aim)  # the basis's light misses the aim: the comparison can tell
    assert _as_fresh(one), one
    assert _meets(half["b"], _limits(half["c"], aim)), (half, _limits(half["c"], aim))


def test_a_fold_of_90_degrees_against_cycles(forest):
    """The 90 deg fold (in-betweens at 1/3 and 2/3): at 0.5 median <= 2 %, p95 <= 8 % at
    the defaults (or the floor); at 1, the key alone, as a fresh bake within 0.3 points."""
    obj = _each_baked(90)
    half = _three_ways(forest, obj, {"Fold": 0.5})
    _row("90 deg fold at 0.5", obj, half)
    one = _three_ways(forest, obj, {"Fold": 1.0})
    _row("90 deg fold at 1", obj, one)
    aim = (0.02, 0.08)
    assert not _meets(half["a"], aim)
    assert _meets(half["b"], _limits(half["c"], aim)), (half, _limits(half["c"], aim))
    assert _as_fresh(one) and one["a"][1] > one["b"][1] + 0.05, one


def test_two_keys_at_once_against_cycles(forest):
    """Two 90 deg keys folding the two halves toward each other (they shade each other, so
    they are baked together, at 0.25, 0.5, 0.75 and 1 each), both at 0.6 (a V of 72 deg),
    then at 0.4 and 0.8 (each between its baked shapes): each held to a fresh bake of
    that shape, within 0.5 points of its median and 3 points of its p95."""
    obj = _each_baked(90, keys=("Fold", "Left"))
    rows = {}
    for values in ({"Fold": 0.6, "Left": 0.6}, {"Fold": 0.4, "Left": 0.8}):
        label = "two 90 deg folds at " + " and ".join(f"{v}" for v in values.values())
        rows[label] = _three_ways(forest, obj, values)
        _row(label, obj, rows[label])
    for label, figures in rows.items():
        assert not _meets(figures["a"], _limits(figures["c"])), label
    failed = {label: (f, _limits(f["c"])) for label, f in rows.items() if not _meets(f["b"], _limits(f["c"]))}
    assert not failed, failed


def test_a_flap_closing_on_the_fixed_half_is_measured(forest):
    """Large motion near another surface: the flap folds 150 deg toward the fixed half (a
    30 deg wedge between them at value 1; in-betweens every 0.2). No aim: (b), (c) and
    what the defaults cost over the floor are printed, and must be finite."""
    obj = _each_baked(150)
    for value in (0.5, 0.9):
        figures = _three_ways(forest, obj, {"Fold": value})
        _row(f"150 deg fold at {value}", obj, figures)
        cost = np.subtract(figures["b"], figures["c"])
        print(f"150 deg fold at {value}: the defaults cost {cost[0] * 100:+.2f} points of median, "
              f"{cost[1] * 100:+.2f} of p95 over a fresh bake")
        assert np.all(np.isfinite([figures[k] for k in "abc"])), figures
