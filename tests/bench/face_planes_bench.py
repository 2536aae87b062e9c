"""Each corner lit from its own face (``prt/faceplanes.py``): what it buys against Cycles
and what it costs, on the model whose creases say most (fandisk, 701 of its 6,475
vertices more than 20 degrees from one of their faces).

    make bench     (or: $(SCRIPT) tests/bench/face_planes_bench.py)

One bake of fandisk at order 8 and 2,048 rays, shadows, with the face planes and one
without them (``prt.bake.Settings.face_planes``, the core's switch, turned off for the
second through the operator's settings), each relit under four HDRIs with the bright
lights extracted, against the stored Cycles references of ``accuracy.py`` (2,048
samples): the per-vertex error over the mean radiance, median and 95th percentile, and
the bake's seconds in the same process. Writes tests/bench/results/face_planes_bench.json.
"""

import sys
import time

import provenance

import accuracy

MODEL = "fandisk"
HDRIS = ("sunset", "sunrise", "city", "forest")
ORDER, RAYS = 8, 2048


def _bake_module():
    """The add-on's ``prt.bake`` as the operator imports it."""
    return next(m for name, m in sys.modules.items() if name.endswith(".prt.bake"))


def _measure(scene, obj, references, planes: bool) -> dict:
    core = _bake_module()
    kept = core.Settings.__init__.__defaults__
    names = core.Settings.__dataclass_fields__
    default = list(kept)
    default[list(names).index("face_planes")] = planes  # dataclass defaults, in field order
    core.Settings.__init__.__defaults__ = tuple(default)
    try:
        accuracy.set_hdri(scene, HDRIS[0])
        start = time.perf_counter()
        accuracy.bake(obj, ORDER, RAYS, 0, "SHADOWED")
        seconds = time.perf_counter() - start
    finally:
        core.Settings.__init__.__defaults__ = kept
    out = {"bake_seconds": seconds}
    for hdri in HDRIS:
        accuracy.set_hdri(scene, hdri, "AUTO")
        median, p95 = accuracy.error_stats(accuracy.prt_colors(scene, obj), references[hdri])
        out[hdri] = {"error_median": median, "error_p95": p95}
    return out


def main():
    scene = accuracy.fresh_scene()
    obj = accuracy.load_model(MODEL)
    references = {h: accuracy.load_reference(MODEL, h, 0, obj) for h in HDRIS}
    figures = {"without": _measure(scene, obj, references, False), "with": _measure(scene, obj, references, True)}
    print(f"{MODEL}, order {ORDER}, {RAYS} rays, shadows, lights extracted: p95 (median) against Cycles")
    for hdri in HDRIS:
        a, b = figures["without"][hdri], figures["with"][hdri]
        print(f"  {hdri:<8} without face planes {a['error_p95']:6.2%} ({a['error_median']:.2%})   "
              f"with {b['error_p95']:6.2%} ({b['error_median']:.2%})")
    print(f"  bake: {figures['without']['bake_seconds']:.2f} s without, {figures['with']['bake_seconds']:.2f} s with "
          f"({figures['with']['bake_seconds'] / figures['without']['bake_seconds']:.2f} x)")
    provenance.write("face_planes_bench", figures)


if __name__ == "__main__":
    main()
