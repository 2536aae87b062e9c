"""The browser viewer's relight speed, in the page (issue 13).

    make bench            (the Makefile runs it with tests/bench and tests/scripts on PYTHONPATH)

The 100k-vertex sphere of relight_bench.py, baked at order 5 with grey (1-channel) and
coloured (RGB) transfer, exported with its transfer, opened in the viewer in headless
Chromium (tests/gltf/viewer.mjs). The page turns the environment 60 times and times
each relight with performance.now() (SH rotation to the mesh's frame and the product,
nothing drawn): with the WebAssembly SIMD kernel (viewer/src/relight.wat), and with the
JavaScript loop on the same data in the same page, the baseline. Aim: <= 5 ms per change.
Prints a table and writes tests/bench/results/viewer_bench.json.
"""

import json
import pathlib
import tempfile

import bpy
import numpy as np
import viewer_driver
from relight_bench import scene_with_mesh

ROOT = pathlib.Path(__file__).resolve().parents[2]
AIM_MS = 5.0
UPDATES = 60


def export(path):
    assert bpy.ops.prt.export_gltf(filepath=str(path), include_transfer=True) == {"FINISHED"}
    return path


def main():
    with tempfile.TemporaryDirectory() as tmp:
        tmp = pathlib.Path(tmp)
        files = {}
        for label, color in (("grey", (0.8, 0.8, 0.8)), ("rgb", (0.9, 0.5, 0.2))):
            _, obj = scene_with_mesh(color, smooth=True)
            assert obj.data.prt.channels == (1 if label == "grey" else 3)
            files[label] = export(tmp / f"{label}.glb")
        job = {"loads": [], "benches": [{"file": str(p), "updates": UPDATES} for p in files.values()]}
        report = viewer_driver.run(job, tmp)
    figures, rows = {"browser": report["browser"], "aim_ms": AIM_MS}, []
    for label, bench in zip(files, report["benches"], strict=True):
        assert not bench["errors"], bench["errors"]
        wasm, js = np.array(bench["wasm"]), np.array(bench["javascript"])
        (mesh,) = bench["meshes"]
        figures[label] = {"vertices": mesh["vertices"], "order": mesh["order"], "channels": mesh["channels"],
                          "wasm_median_ms": float(np.median(wasm)), "wasm_p95_ms": float(np.percentile(wasm, 95)),
                          "javascript_median_ms": float(np.median(js)),
                          "javascript_p95_ms": float(np.percentile(js, 95)),
                          "wasm_kernel_median_ms": float(np.median(bench["wasmKernel"])),
                          "javascript_kernel_median_ms": float(np.median(bench["javascriptKernel"])),
                          "speedup": float(np.median(js) / np.median(wasm))}
        rows.append((f"viewer relight {mesh['vertices']:,} vertices, order {mesh['order']}, {label}",
                     figures[label]))
    print(f"{report['browser']}: relight per change, performance.now() in the page, {UPDATES} turns")
    print(f"{'benchmark':<50} {'wasm ms':>8} {'p95':>6} {'product':>7} {'js ms':>7} {'p95':>6} {'product':>7} "
          f"{'ratio':>6}  aim <= {AIM_MS:.0f} ms")
    for name, f in rows:
        print(f"{name:<50} {f['wasm_median_ms']:8.2f} {f['wasm_p95_ms']:6.2f} {f['wasm_kernel_median_ms']:7.2f} "
              f"{f['javascript_median_ms']:7.2f} {f['javascript_p95_ms']:6.2f} {f['javascript_kernel_median_ms']:7.2f} "
              f"{f['speedup']:6.1f}")
    out = ROOT / "tests" / "bench" / "results"
    out.mkdir(parents=True, exist_ok=True)
    (out / "viewer_bench.json").write_text(json.dumps(figures, indent=1))


if __name__ == "__main__":
    main()
