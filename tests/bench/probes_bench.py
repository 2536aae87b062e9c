"""Lamps through probes (issue 19): trilinear on a grid, against tetrahedral on the same
probes (as Unity's light probes blend: scipy's Delaunay tetrahedra, barycentric weights),
against Annen et al.'s SH gradients and one probe: the error of the SH radiance each
receiver gets, against the exact projection at its own position (each lamp a delta
toward it carrying what a surface facing it would get), and the time to blend.

    make bench            (or: PYTHONPATH=.:tests/core:tests/bench .venv/bin/python tests/bench/probes_bench.py)

The receivers: 100,000 points on a unit sphere's surface, 16 point lamps 1.6 to 2.6 m
from its centre (the 24-lamp scene's probed ones). The error per receiver: |L - exact|
over its 25 coefficients and 3 channels (root sum of squares), over the mean exact |L|.
Prints the figures and writes tests/bench/results/probes_bench.json with its provenance.
"""

import sys
import time

import numpy as np
import provenance
from scipy.spatial import Delaunay

from prt import lamps, probes

ORDER = 5


def _scene():
    rng = np.random.default_rng(16)
    points = rng.normal(size=(100_000, 3))
    points /= np.linalg.norm(points, axis=1)[:, None]
    found = []
    for k in range(16):
        matrix = np.eye(4)
        direction = rng.normal(size=3)
        matrix[:3, 3] = direction / np.linalg.norm(direction) * (1.6 + k / 15.0)
        found.append(lamps.Lamp("POINT", matrix, rng.uniform(5.0, 40.0, 3)))
    return points, found


def exact(found, points):
    """(R, n2, 3) each receiver's own projection."""
    return probes.project(found, points, np.eye(3), ORDER)


def tetrahedral(found, points):
    """The grid's probes, blended by the Delaunay tetrahedron each receiver lies in."""
    grid = probes.grid_over(found, points)
    at = grid.points
    values = exact(found, at)
    tets = Delaunay(at)
    simplex = tets.find_simplex(points)
    corners = tets.simplices[simplex]  # (R, 4)
    transform = tets.transform[simplex]  # (R, 4, 3)
    bary = np.einsum("rij,rj->ri", transform[:, :3, :], points - transform[:, 3, :])
    weights = np.column_stack([bary, 1.0 - bary.sum(axis=1)])
    t = time.perf_counter()
    blended = np.einsum("rk,rkmc->rmc", weights, values[corners])
    return blended, time.perf_counter() - t, len(at)


def error(got, truth):
    diff = np.sqrt(np.sum((got - truth) ** 2, axis=(1, 2)))
    scale = np.sqrt(np.sum(truth ** 2, axis=(1, 2))).mean()
    return float(np.median(diff) / scale), float(np.percentile(diff, 95) / scale)


def main():
    points, found = _scene()
    truth = exact(found, points)
    figures = {"receivers": len(points), "lamps": len(found), "order": ORDER}
    t = time.perf_counter()
    grid = probes.probe_light(found, points, np.eye(3), ORDER)
    figures["trilinear_seconds"] = time.perf_counter() - t
    figures["probes"] = grid.probes
    figures["trilinear"] = error(grid.coefficients, truth)
    tet, seconds, count = tetrahedral(found, points)
    figures["tetrahedral"], figures["tetrahedral_blend_seconds"] = error(tet, truth), seconds
    figures["gradients"] = error(probes.taylor_light(found, points, np.eye(3), ORDER).coefficients, truth)
    figures["one_probe"] = error(probes.taylor_light(found, points, np.eye(3), ORDER, False).coefficients, truth)
    print(f"{len(found)} point lamps 1.6 to 2.6 m from a unit sphere's 100,000 receivers, order {ORDER}: "
          f"the SH radiance each gets against its own projection (median / p95 over the mean):")
    print(f"  trilinear on the {grid.shape} grid ({grid.probes} probes): {figures['trilinear'][0]:.2%} / "
          f"{figures['trilinear'][1]:.2%}, {figures['trilinear_seconds'] * 1e3:.0f} ms with the projection")
    print(f"  tetrahedral on the same probes ({count}): {figures['tetrahedral'][0]:.2%} / "
          f"{figures['tetrahedral'][1]:.2%}, blend alone {seconds * 1e3:.0f} ms")
    print(f"  SH gradients (Annen 2004): {figures['gradients'][0]:.2%} / {figures['gradients'][1]:.2%}")
    print(f"  one probe: {figures['one_probe'][0]:.2%} / {figures['one_probe'][1]:.2%}")
    provenance.write("probes_bench", figures)


if __name__ == "__main__":
    sys.exit(main())
