"""What accuracy costs in time: PRT bakes and Cycles renders against Cycles references.

    make accuracy                                   # both steps below, with the helpers' PYTHONPATH
    $(SCRIPT) tests/bench/accuracy.py references    # render the missing references
    $(SCRIPT) tests/bench/accuracy.py report        # the grid -> docs/accuracy.{csv,png,md}
    $(SCRIPT) tests/bench/accuracy.py report --quick  # a small subset (CI), no rendering

($(SCRIPT) is the Makefile's: .venv/bin/python with the repository and tests/{core,
blender,scripts,bench} on PYTHONPATH, the import path tests/pytest.ini gives the tests.)

Ground truth: Cycles' diffuse bake to a POINT colour attribute (Diffuse BSDF, grey
albedo 0.8, direct + indirect light with as many diffuse bounces as the PRT bake,
colour on) at 2048 samples, adaptive sampling off. Each is rendered once and stored in
``tests/bench/references/`` as float16 RGB per vertex (tens of kB), with the mesh's
geometry hash so a changed model or importer is refused instead of compared.

The grid (``GRID``): four models of at most ~8k vertices under all eight bundled HDRIs,
shadows only, at every order (2-16) and ray count (64-2048), every pair of the two (the
bakes past order 8 take seconds each; the Cycles sweep is most of the run); bounces 0-3
on two models under two HDRIs (one with a small bright sun); Cycles itself at 16-1024
samples (another seed) on the same shadow scenes, which is what an artist would do
instead, once per lighting. For each point: bake (or render) seconds, relight
milliseconds, and the per-vertex error over the mean radiance (median and 95th
percentile). The ringing windows are measured on the sun HDRIs at every order.
``--quick`` runs a subset against the stored references (CI's check).
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import hashlib
import math
import os
import pathlib
import time

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[2]

REFERENCES = ROOT / "tests" / "bench" / "references"
DOCS = ROOT / "docs"
HDRIS = ("city", "courtyard", "forest", "interior", "night", "studio", "sunrise", "sunset")
SUN_HDRIS = ("sunrise", "sunset")  # a small sun of tens of thousands
ALBEDO = 0.8
REFERENCE_SAMPLES = 2048
WINDOW_RAYS = 1024  # the windows' bakes: enough rays that truncation and ringing dominate
WINDOW_COLUMNS = ("model", "hdri", "order", "rays", "window", "error_median", "error_p95")
CSV_COLUMNS = ("model", "hdri", "method", "order", "rays", "bounces", "seconds", "relight_ms", "error_median",
               "error_p95")


@dataclasses.dataclass(frozen=True)
class Grid:
    models: tuple
    hdris: tuple
    orders: tuple
    rays: tuple
    bounce_models: tuple
    bounce_hdris: tuple
    bounce_counts: tuple
    bounce_orders: tuple
    bounce_rays: tuple
    cycles_samples: tuple
    cycles_hdris: tuple
    windows: tuple


GRID = Grid(models=("suzanne", "spot", "homer", "fandisk"), hdris=HDRIS, orders=(2, 3, 4, 5, 6, 8, 10, 12, 16),
            rays=(64, 128, 256, 512, 1024, 2048), bounce_models=("suzanne", "homer"),
            bounce_hdris=("forest", "sunrise"),
            bounce_counts=(0, 1, 2, 3), bounce_orders=(4, 6), bounce_rays=(256, 1024),
            cycles_samples=(16, 64, 256, 1024), cycles_hdris=HDRIS,
            windows=("NONE", "HANNING", "LANCZOS", "SLOAN"))
QUICK = Grid(models=("suzanne", "spot"), hdris=("forest", "sunrise"), orders=(4, 6), rays=(64, 256),
             bounce_models=("suzanne",), bounce_hdris=("forest",), bounce_counts=(0, 1), bounce_orders=(4,),
             bounce_rays=(256,), cycles_samples=(), cycles_hdris=(), windows=("NONE", "HANNING"))


# ------------------------------------------------------------------------ scenes

def _bpy():
    import bpy
    return bpy


def fresh_scene():
    """An empty scene with the add-on: the one already enabled (the tests' installed
    extension), else this checkout's."""
    bpy = _bpy()
    if hasattr(bpy.types.Scene, "prt"):
        bpy.ops.wm.read_homefile(use_empty=True)
    else:
        import demo
        bpy.ops.wm.read_factory_settings(use_empty=True)
        demo.ensure_addon()
    return bpy.context.scene


def load_model(name: str):
    """The model as one smooth mesh object with a grey Diffuse BSDF: Suzanne with two
    subdivision levels (7,958 vertices), or an OBJ of tests/models with its custom
    normals cleared (PRT and Cycles then both shade with the interpolated vertex normals)."""
    bpy = _bpy()
    import scenes
    if name == "suzanne":
        obj = scenes.suzanne(levels=2, rotation=(0.3, 0.0, 0.5), albedo=ALBEDO)
    else:
        import model_files
        bpy.ops.wm.obj_import(filepath=str(model_files.path(name)))
        obj = bpy.context.selected_objects[0]
        bpy.context.view_layer.objects.active = obj
        if obj.data.has_custom_normals:
            bpy.ops.mesh.customdata_custom_splitnormals_clear()
        obj.data.shade_smooth()
        scenes.white_diffuse(obj, (ALBEDO, ALBEDO, ALBEDO))
    scenes.select_only(obj)
    return obj


def set_hdri(scene, hdri: str, extraction: str = "NONE"):
    import scenes
    scenes.world_with_hdri(scene, hdri)
    scene.prt.light_source = "WORLD"
    scene.prt.light_extraction = extraction


def geometry_hash(obj) -> str:
    """Hash of the mesh's vertex positions and face corners, as loaded."""
    mesh = obj.data
    positions = np.empty(len(mesh.vertices) * 3, dtype=np.float32)
    mesh.vertices.foreach_get("co", positions)
    corners = np.empty(len(mesh.loops), dtype=np.int32)
    mesh.loops.foreach_get("vertex_index", corners)
    return hashlib.blake2b(positions.tobytes() + corners.tobytes(), digest_size=12).hexdigest()


# -------------------------------------------------------------------- references

def reference_path(model: str, hdri: str, bounces: int) -> pathlib.Path:
    return REFERENCES / f"{model}_{hdri}_b{bounces}.npz"


def cycles_colors(scene, obj, bounces: int, samples: int, seed: int = 0):
    """(V, 3) Cycles diffuse bake of ``obj`` and its seconds."""
    import scenes
    scene.cycles.seed = seed
    scene.cycles.max_bounces = max(bounces, 1)
    scene.cycles.diffuse_bounces = bounces
    scene.cycles.glossy_bounces = scene.cycles.transmission_bounces = 0
    passes = ("DIRECT", "INDIRECT", "COLOR") if bounces else ("DIRECT", "COLOR")
    t = time.perf_counter()
    colors = scenes.cycles_diffuse_bake(scene, obj, samples=samples, passes=passes, name="REFERENCE")
    return colors, time.perf_counter() - t


def reference_scenes(grid: Grid):
    """(model, hdri, bounces) of every reference the grid compares with."""
    wanted = {(m, h, 0) for m in grid.models for h in grid.hdris}
    wanted |= {(m, h, b) for m in grid.bounce_models for h in grid.bounce_hdris for b in grid.bounce_counts}
    return sorted(wanted)


def render_references(grid: Grid):
    """Render each missing reference once (the slow part) and store it."""
    REFERENCES.mkdir(parents=True, exist_ok=True)
    quick_first = reference_scenes(QUICK) + [s for s in reference_scenes(grid) if s not in reference_scenes(QUICK)]
    for model, hdri, bounces in quick_first:
        path = reference_path(model, hdri, bounces)
        if path.exists():
            continue
        scene = fresh_scene()
        obj = load_model(model)
        set_hdri(scene, hdri)
        colors, seconds = cycles_colors(scene, obj, bounces, REFERENCE_SAMPLES)
        tmp = path.with_suffix(".tmp.npz")
        np.savez_compressed(tmp, colors=colors.astype(np.float16), geometry_hash=geometry_hash(obj),
                            samples=REFERENCE_SAMPLES, seconds=seconds, blender=_bpy().app.version_string)
        os.replace(tmp, path)
        print(f"reference {path.name}: {len(colors):,} vertices, {seconds:.1f} s", flush=True)


def load_reference(model: str, hdri: str, bounces: int, obj):
    """The stored reference colours (V, 3) float64 for this object, checked against its
    geometry hash; FileNotFoundError names the command that renders it."""
    path = reference_path(model, hdri, bounces)
    if not path.exists():
        raise FileNotFoundError(f"{path} is missing: run `tests/bench/accuracy.py references`")
    data = np.load(path)
    if str(data["geometry_hash"]) != geometry_hash(obj):
        raise ValueError(f"{path.name} was rendered for another mesh than {model} is now: render it again")
    return data["colors"].astype(np.float64)


# -------------------------------------------------------------------- measuring

def error_stats(estimate, reference):
    import scenes
    err = scenes.relative_error(estimate, reference)
    return float(np.median(err)), float(np.percentile(err, 95))


def prt_colors(scene, obj):
    bpy = _bpy()
    assert bpy.ops.prt.relight() == {"FINISHED"}
    import scenes
    return scenes.colors(obj.data)


def relight_ms(scene, repeats: int = 7) -> float:
    """Best time of a live relight (a change of the panel's rotation), milliseconds."""
    best = math.inf
    for i in range(repeats):
        t = time.perf_counter()
        scene.prt.rotation = (0.0, 0.0, 1e-3 * (i % 2))
        best = min(best, time.perf_counter() - t)
    scene.prt.rotation = (0.0, 0.0, 0.0)
    return best * 1e3


def bake(obj, order, rays, bounces, effects):
    bpy = _bpy()
    t = time.perf_counter()
    result = bpy.ops.prt.bake(order=order, rays=rays, bounces=bounces, effects=effects)
    seconds = time.perf_counter() - t
    assert result == {"FINISHED"}, (obj.name, order, rays, bounces, effects)
    return seconds


def row(model, hdri, method, order, rays, bounces, seconds, relight, stats):
    return {"model": model, "hdri": hdri, "method": method, "order": order, "rays": rays, "bounces": bounces,
            "seconds": round(seconds, 4), "relight_ms": round(relight, 3) if relight is not None else "",
            "error_median": round(stats[0], 6), "error_p95": round(stats[1], 6)}


# The relight's two ways with an HDRI's bright lights: everything in the SH ("prt"), or
# the compact bright lights taken out and lit exactly with their shadows ("prt+lights",
# Scene.prt.light_extraction AUTO, the default). One bake serves both: the transfer
# does not depend on the lighting.
METHODS = {"prt": "NONE", "prt+lights": "AUTO"}


def shadow_rows(grid: Grid, log=print):
    """PRT, shadows only: one bake per (model, order, rays), relit under every HDRI both
    ways (``METHODS``). Also AUTO's choice at the defaults (order 5, 256 rays, no
    bounces asked)."""
    rows, auto = [], []
    for model in grid.models:
        scene = fresh_scene()
        obj = load_model(model)
        set_hdri(scene, grid.hdris[0])
        references = {h: load_reference(model, h, 0, obj) for h in grid.hdris}
        settings = [(o, r, "SHADOWED") for o in grid.orders for r in grid.rays] + [(5, 256, "AUTO")]
        for order, rays, effects in settings:
            seconds = bake(obj, order, rays, 0, effects)
            for hdri in grid.hdris:
                for method, extraction in METHODS.items():
                    set_hdri(scene, hdri, extraction)
                    stats = error_stats(prt_colors(scene, obj), references[hdri])
                    entry = row(model, hdri, method, order, rays, 0, seconds, relight_ms(scene), stats)
                    (auto if effects == "AUTO" else rows).append(dict(entry, chosen=obj.data.prt.effects))
        log(f"{model}: {len(settings)} bakes done", flush=True)
    return rows, auto


def bounce_rows(grid: Grid, log=print):
    """PRT with 1-3 bounces against references with as many diffuse bounces (bounce 0
    is the shadow grid's point for the same scene and setting)."""
    rows = []
    for model in grid.bounce_models:
        scene = fresh_scene()
        obj = load_model(model)
        for hdri in grid.bounce_hdris:
            set_hdri(scene, hdri)
            for bounces in [b for b in grid.bounce_counts if b > 0]:
                reference = load_reference(model, hdri, bounces, obj)
                for order in grid.bounce_orders:
                    for rays in grid.bounce_rays:
                        seconds = bake(obj, order, rays, bounces, "INTERREFLECTED")
                        for method, extraction in METHODS.items():
                            set_hdri(scene, hdri, extraction)
                            stats = error_stats(prt_colors(scene, obj), reference)
                            rows.append(row(model, hdri, method, order, rays, bounces, seconds, relight_ms(scene),
                                            stats))
        log(f"{model}: bounces done", flush=True)
    return rows


def cycles_rows(grid: Grid, log=print):
    """Cycles at each sample count (seed 1; the references used seed 0) on the shadow
    scenes of ``cycles_hdris``: what an artist would bake instead, again for every
    change of lighting."""
    rows = []
    for model in grid.models if grid.cycles_samples else ():
        scene = fresh_scene()
        obj = load_model(model)
        for hdri in grid.cycles_hdris:
            set_hdri(scene, hdri)
            reference = load_reference(model, hdri, 0, obj)
            for samples in grid.cycles_samples:
                colors, seconds = cycles_colors(scene, obj, 0, samples, seed=1)
                rows.append(row(model, hdri, "cycles", "", samples, 0, seconds, None, error_stats(colors, reference)))
        log(f"{model}: Cycles sweep done", flush=True)
    return rows


def window_rows(grid: Grid, log=print):
    """The sun problem: per-order error on the sun HDRIs with each ringing window (PRT at
    1024 rays, so what remains is the truncation and its ringing)."""
    rows = []
    for model in grid.models:
        scene = fresh_scene()
        obj = load_model(model)
        hdris = [h for h in grid.hdris if h in SUN_HDRIS] or list(grid.hdris[:1])
        set_hdri(scene, hdris[0])
        references = {h: load_reference(model, h, 0, obj) for h in hdris}
        rays = WINDOW_RAYS if WINDOW_RAYS in grid.rays else max(grid.rays)
        for order in grid.orders:
            bake(obj, order, rays, 0, "SHADOWED")
            for hdri in hdris:
                set_hdri(scene, hdri)
                for window in grid.windows:
                    scene.prt.window = window
                    stats = error_stats(prt_colors(scene, obj), references[hdri])
                    rows.append({"model": model, "hdri": hdri, "order": order, "rays": rays, "window": window,
                                 "error_median": round(stats[0], 6), "error_p95": round(stats[1], 6)})
                scene.prt.window = "NONE"
        log(f"{model}: windows done", flush=True)
    return rows


# ---------------------------------------------------------------------- writing

def write_csv(path, rows, columns):
    tmp = path.with_suffix(path.suffix + ".tmp")
    with open(tmp, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=columns, extrasaction="ignore")
        writer.writeheader()
        writer.writerows(rows)
    os.replace(tmp, path)


def report(grid: Grid, out: pathlib.Path):
    import provenance
    run = provenance.record()  # before the files change: the commit as it was run
    started = time.perf_counter()
    out.mkdir(parents=True, exist_ok=True)
    shadows, auto = shadow_rows(grid)
    bounces = bounce_rows(grid)
    cycles = cycles_rows(grid)
    windows = window_rows(grid)
    write_csv(out / "accuracy.csv", shadows + bounces + cycles, CSV_COLUMNS)
    write_csv(out / "accuracy_auto.csv", auto, CSV_COLUMNS + ("chosen",))
    write_csv(out / "accuracy_windows.csv", windows, WINDOW_COLUMNS)
    import accuracy_plot
    accuracy_plot.plot(out)
    accuracy_plot.summary(out, time.perf_counter() - started, run)
    print(f"report in {time.perf_counter() - started:.0f} s: {out}")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("what", choices=("references", "report"))
    parser.add_argument("--quick", action="store_true", help="the CI subset (no rendering)")
    parser.add_argument("--output", type=pathlib.Path, default=DOCS, help="folder for accuracy.{csv,png,md}")
    args = parser.parse_args(argv)
    grid = QUICK if args.quick else GRID
    if args.what == "references":
        render_references(grid)
    else:
        report(grid, args.output)


if __name__ == "__main__":
    main()
