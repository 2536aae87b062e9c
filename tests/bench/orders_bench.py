"""What each SH order costs at 100k vertices: the transfer's storage and the live relight.

    $(SCRIPT) tests/bench/orders_bench.py                  # orders 2-16, grey and RGB
    $(SCRIPT) tests/bench/orders_bench.py --orders 5 8 16  # some of them

The relight bench's smooth UV sphere (100,002 vertices, ``relight_bench.scene_with_mesh``)
baked at each order, cosine only (UNSHADOWED: the relight's cost is the transfer's size,
whatever the rays and shadows that made it), grey (one channel, albedo 0.8) and RGB
(three, albedo (0.9, 0.5, 0.2)), under forest.exr with everything in the SH. For each:

- storage, MiB (2^20 bytes): the transfer, float32 x order^2 coefficients x channels x
  vertices, as the bake's ``_prt_NNN`` mesh attributes hold it (in the .blend, and bit
  for bit in a glTF export); the live relight keeps a copy of it in memory. The formula
  is checked against the attributes the bake wrote. A bake with bounces stores as much
  again (``_prt_bNNN``, the bounced part), not baked here; every bake adds 40 bytes a
  vertex whatever the order (``_prt_albedo`` and ``_prt_normal``, float32 RGB and XYZ,
  and the ``PRT`` colours, float32 RGBA).
- relight, ms: assigning ``Scene.prt.rotation`` (the panel's path: its update relights
  every baked object), 60 turns of the environment, the median and the best of the last
  55; and numpy's product alone for the same arrays (``relight_bench.product_floor``,
  the floor).

The grey product is one (V, n2) x (n2, 3) matrix product, which numpy's OpenBLAS splits
over its threads (one per core unless ``OPENBLAS_NUM_THREADS`` says otherwise); with
another process busy on the other core, it waits for its second thread to be scheduled
(16 ms a relight, whatever the order, on this project's 2-core machine). The RGB path
(a matrix-vector product per channel) is not split so. The machine's load average is
recorded before and after; ``OPENBLAS_NUM_THREADS=1`` in the environment measures the
relight with one BLAS thread (written to orders_bench_blas1.json).

Prints a table and writes tests/bench/results/orders_bench.json with its provenance.
"""

import argparse
import os

import numpy as np
import provenance
import relight_bench

ORDERS = tuple(range(2, 17))
COLOURS = {"grey": (0.8, 0.8, 0.8), "rgb": (0.9, 0.5, 0.2)}
PER_VERTEX_EXTRA = 40  # bytes: _prt_albedo 12, _prt_normal 12, the PRT colours 16
MIB = 2 ** 20


def transfer_bytes(order: int, channels: int, vertices: int, bounces: bool = False) -> int:
    """The stored transfer's bytes: float32 x order^2 x channels x vertices, twice that
    with the bounced part of a bake with bounces."""
    return 4 * order * order * channels * vertices * (2 if bounces else 1)


def stored_bytes(mesh) -> tuple:
    """Bytes of the attributes the bake wrote, as (the transfer's: ``_prt_`` and three
    digits, the rest's: the other ``_prt_`` attributes and the ``PRT`` colours)."""
    size = {"FLOAT": 4, "FLOAT_VECTOR": 12, "FLOAT_COLOR": 16}
    ours = [a for a in mesh.attributes if a.name.startswith("_prt_") or a.name == "PRT"]
    transfer = sum(size[a.data_type] * len(a.data) for a in ours if a.name[5:].isdigit())
    return transfer, sum(size[a.data_type] * len(a.data) for a in ours) - transfer


def measure(order: int, label: str) -> dict:
    scene, obj = relight_bench.scene_with_mesh(COLOURS[label], smooth=True, order=order)
    mesh = obj.data
    vertices, channels = len(mesh.vertices), mesh.prt.channels
    assert (mesh.prt.order, channels) == (order, 1 if label == "grey" else 3), (mesh.prt.order, channels)
    stored, rest = stored_bytes(mesh)
    assert stored == transfer_bytes(order, channels, vertices), (stored, order, channels)
    assert rest == PER_VERTEX_EXTRA * vertices, (rest, [a.name for a in mesh.attributes])
    ms = relight_bench.time_updates(scene)
    return {"order": order, "channels": channels, "vertices": vertices, "transfer_mib": stored / MIB,
            "with_bounces_mib": transfer_bytes(order, channels, vertices, bounces=True) / MIB,
            "median_ms": float(np.median(ms)), "best_ms": float(ms.min()),
            "floor_ms": relight_bench.product_floor(vertices, channels, order * order)}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--orders", type=int, nargs="+", default=ORDERS, help="the SH orders (default 2-16)")
    args = parser.parse_args(argv)
    load_before = os.getloadavg()
    results = {f"order{order}_{label}": measure(order, label) for order in args.orders for label in COLOURS}
    vertices = next(iter(results.values()))["vertices"]
    print(f"order, {vertices:,} vertices | transfer MiB grey / RGB (x2 with bounces) | relight ms grey: median, "
          "best, product | RGB: median, best, product")
    for order in args.orders:
        grey, rgb = results[f"order{order}_grey"], results[f"order{order}_rgb"]
        print(f"{order:5d} | {grey['transfer_mib']:7.1f} / {rgb['transfer_mib']:7.1f} | "
              f"{grey['median_ms']:7.2f} {grey['best_ms']:7.2f} {grey['floor_ms']:7.2f} | "
              f"{rgb['median_ms']:7.2f} {rgb['best_ms']:7.2f} {rgb['floor_ms']:7.2f}")
    print(f"every bake adds {PER_VERTEX_EXTRA * vertices / MIB:.1f} MiB whatever the order (albedo, normal, colours)")
    threads = os.environ.get("OPENBLAS_NUM_THREADS", "")
    load = {"before": load_before, "after": os.getloadavg()}
    print(f"BLAS threads: {threads or 'numpy default'}; load average (1, 5, 15 min) before "
          f"{', '.join(f'{x:.2f}' for x in load['before'])}, after {', '.join(f'{x:.2f}' for x in load['after'])}")
    results["conditions"] = {"openblas_num_threads": threads or "default", "load_average": load}
    provenance.write("orders_bench" + (f"_blas{threads}" if threads else ""), results)


if __name__ == "__main__":
    main()
