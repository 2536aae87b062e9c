"""A Principled BSDF's diffuse albedo two ways, against Cycles' DIFFUSE COLOR pass at
Suzanne's vertices (one subdivision level, 2,012 vertices; baked along the normal, COLOR
alone): the weight computed from the inputs' values (``prt.principled``), and Cycles'
own bake of a temporary copy (``textures.cycles_albedo``, what the bake uses for any
other node tree). Each row's error per vertex (mean |difference| over RGB over Cycles'
mean there, absolute where Cycles gives 0) and the time of the albedo alone, the median
of 5 runs (the first computed weight builds the tables once: its time is printed apart).

    make bench            (or: python tests/bench/principled_bench.py with the helpers on PYTHONPATH)

Prints a table and writes tests/bench/results/principled_bench.json (under Blender 4.5:
principled_bench_4.5.json, ``make bench VENV=.venv45``).
"""

import statistics
import time

import numpy as np

BENCH_ROWS = ("defaults", "metallic 0.5", "metallic 1", "coat 1", "transmission 1", "rough, diamond",
              "ior level 1, tinted", "tinted coat")  # test_principled.ROWS: Base Color 0.8 and these inputs


def _error(ours, cycles) -> tuple[float, float]:
    if np.abs(cycles).max() == 0.0:
        e = np.abs(ours).mean(axis=1)
    else:
        e = np.abs(ours - cycles).mean(axis=1) / np.maximum(cycles.mean(axis=1), 1e-9)
    return float(np.median(e)), float(np.percentile(e, 95))


def _timed(run, *args, repeats=5):
    """(what ``run(*args)`` returned, the median of its times in s)."""
    import bpy

    times, out = [], None
    for _ in range(repeats):
        bpy.context.view_layer.update()  # the copy Cycles baked is gone from the view layer
        t = time.perf_counter()
        out = run(*args)
        times.append(time.perf_counter() - t)
    return out, statistics.median(times)


def _both(obj, mat, addon, repeats=5):
    """The albedo two ways: ((analytic, s), (Cycles' bake, s))."""
    import bpy

    data, live = addon.operators.data, addon.operators.live.relight
    depsgraph = bpy.context.evaluated_depsgraph_get()
    (analytic, _), analytic_s = _timed(data.materials.vertex_albedo, obj, obj.data, depsgraph, live.paused,
                                       repeats=repeats)
    (baked, _), cycles_s = _timed(data.textures.cycles_albedo, obj, depsgraph, len(obj.data.vertices), live.paused,
                                  [mat], repeats=repeats)
    return (analytic, analytic_s), (baked, cycles_s)


def main():
    import bpy
    import provenance
    from test_principled import ROWS, _principled

    import demo
    import scenes

    bpy.ops.wm.read_factory_settings(use_empty=True)
    demo.ensure_addon()
    addon = demo.load_checkout()
    scene = bpy.context.scene
    scenes.uniform_world(scene)
    obj = scenes.suzanne(levels=1)
    obj.data.color_attributes.new("Shown", "FLOAT_COLOR", "POINT")  # the active colours the reference puts back
    t = time.perf_counter()
    addon.prt.principled.diffuse_weight(addon.prt.principled.Principled())
    tables_s = time.perf_counter() - t
    _, (_, first_cycles_s) = _both(obj, _principled(obj, "first")[0], addon, repeats=1)  # Cycles' first, then warm
    rows = {}
    for name in BENCH_ROWS:
        mat, _ = _principled(obj, name, **ROWS[name])
        bpy.context.view_layer.update()
        cycles = scenes.cycles_diffuse_bake(scene, obj, samples=1, passes=("COLOR",))
        (analytic, analytic_s), (baked, cycles_s) = _both(obj, mat, addon)
        rows[name] = {"analytic": _error(analytic, cycles), "analytic_s": analytic_s,
                      "cycles": _error(baked, cycles), "cycles_s": cycles_s,
                      "mean_cycles": float(cycles.mean()), "mean_analytic": float(analytic.mean())}
    sizes = {}
    for levels in (3, 4):
        big = scenes.suzanne(levels=levels)
        (_, analytic_s), (_, cycles_s) = _both(big, _principled(big, f"level {levels}", **ROWS["coat 1"])[0], addon,
                                               repeats=3)
        sizes[len(big.data.vertices)] = {"analytic_s": analytic_s, "cycles_s": cycles_s}
    print(f"Blender {bpy.app.version_string}, Suzanne {len(obj.data.vertices):,} vertices, Base Color 0.8; "
          f"the tables built once in {tables_s:.3f} s; Cycles' first bake in the process {first_cycles_s:.2f} s")
    print(f"{'inputs':<22} {'Cycles':>6} {'ours':>6}  {'analytic median / p95':>22} {'time':>8}  "
          f"{'Cycles bake median / p95':>25} {'time':>7}")
    for name, r in rows.items():
        print(f"{name:<22} {r['mean_cycles']:6.3f} {r['mean_analytic']:6.3f}  "
              f"{r['analytic'][0]:10.4%} / {r['analytic'][1]:8.4%} {r['analytic_s'] * 1e3:6.1f} ms  "
              f"{r['cycles'][0]:12.4%} / {r['cycles'][1]:8.4%} {r['cycles_s']:6.2f} s")
    for count, r in sizes.items():
        print(f"Suzanne {count:,} vertices, Coat Weight 1: the albedo analytic {r['analytic_s'] * 1e3:.0f} ms, "
              f"Cycles' bake {r['cycles_s']:.2f} s")
    name = "principled_bench" if bpy.app.version >= (5, 3, 0) else "principled_bench_{}.{}".format(*bpy.app.version)
    provenance.write(name, {"tables_seconds": tables_s, "first_cycles_seconds": first_cycles_s,
                            "vertices": len(obj.data.vertices), "rows": rows, "sizes": sizes})


if __name__ == "__main__":
    main()
