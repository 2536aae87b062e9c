"""A box moved over a floor (issue 33's speed aim): what ``prt.moves.Follow.move`` costs
against a full re-bake of the same group and against raw embreex on the same rays.

    make bench     (or: $(SCRIPT) tests/bench/moves_bench.py)

The floor is a 100k-vertex height field 10 m across whose bumps shadow each other (its
shadow rays really are traced), the box 1,536 vertices, 1 m, standing on it; order 5, 32
rays, shadows (issue 33: a 1,500-vertex box over a 100k-vertex floor, <= 200 ms, goal
60 ms). Each move slides the box 1 m and turns it; the first move of a member also builds
the ray scene of what stands still (kept while the same member moves), timed apart. The
raw embreex baseline traces every ray of the group (all 32 of every vertex) against the
whole scene, occlusion only, in the same process. The same again with one bounce
(INTERREFLECTED): every row a ray of which met the box is re-baked with its hits, and
the whole group bounced again. Writes tests/bench/results/moves_bench.json.
"""

import time

import numpy as np
import provenance

from prt import bake, moves, raytrace, sampling

import meshes

ORDER, RAYS = 5, 32
FLOOR_SIDE = 317  # 100,489 vertices
BOX_CELLS = 15    # 16 x 16 vertices a side: 1,536


def _box(cells=BOX_CELLS, half=0.5):
    """A 1 m box of six separate grid faces (normals outward), standing at z = 0."""
    u = np.linspace(-half, half, cells + 1)
    uu, vv = (a.ravel() for a in np.meshgrid(u, u, indexing="ij"))
    quads = [[i * (cells + 1) + j, (i + 1) * (cells + 1) + j, (i + 1) * (cells + 1) + j + 1, i * (cells + 1) + j + 1]
             for i in range(cells) for j in range(cells)]
    positions, normals, triangles = [], [], []
    for axis in range(3):
        for side in (-1.0, 1.0):
            p = np.zeros((uu.size, 3))
            others = [a for a in range(3) if a != axis]
            p[:, axis], p[:, others[0]], p[:, others[1]] = side * half, uu, vv
            n = np.zeros(3)
            n[axis] = side
            tris = np.array([[a, b, c] for a, b, c, d in quads] + [[a, c, d] for a, b, c, d in quads])
            triangles.append(meshes.orient(p, tris, np.tile(n, (len(tris), 1))) + sum(len(x) for x in positions))
            positions.append(p)
            normals.append(np.tile(n, (len(p), 1)))
    p = np.vstack(positions)
    p[:, 2] += half + 0.15  # on the floor's highest bumps
    return p, np.vstack(normals), np.vstack(triangles)


def _layout():
    fp, fn, ft = meshes.height_field(size=FLOOR_SIDE, amplitude=0.15, extent=5.0)
    bp, bn, bt = _box()
    members = [moves.Member(0, len(fp), 0, len(ft)), moves.Member(len(fp), len(bp), len(ft), len(bt))]
    ids = np.concatenate([sampling.receiver_ids(1, np.arange(len(fp))), sampling.receiver_ids(2, np.arange(len(bp)))])
    group = bake.Group(np.vstack([fp, bp]), np.vstack([fn, bn]), np.vstack([ft, bt + len(fp)]), 0.8, vertex_ids=ids)
    return group, members


def _turned(points, degrees, shift, centre):
    a = np.radians(degrees)
    r = np.array([[np.cos(a), -np.sin(a), 0.0], [np.sin(a), np.cos(a), 0.0], [0.0, 0.0, 1.0]])
    return (points - centre) @ r.T + centre + shift


def _raw_embreex(group):
    """Seconds to trace every ray of the group (occlusion) with raw embreex calls."""
    scene = raytrace.RayScene(group.positions, group.triangles)
    shared = sampling.hemisphere_set(RAYS).astype(np.float32)
    normals = np.asarray(group.normals)
    frames = sampling.frames(normals, sampling.spin_angles(0, group.vertex_ids)).astype(np.float32)
    origins = scene.origins(np.asarray(group.positions), normals)
    step = raytrace.RAYS_PER_TASK // RAYS
    blocks = [(origins[lo:lo + step], sampling.world_directions(frames[lo:lo + step], shared))
              for lo in range(0, len(origins), step)]
    start = time.perf_counter()
    scene.map(lambda b: scene.occluded(np.repeat(b[0], RAYS, axis=0), b[1].reshape(-1, 3)), blocks)
    seconds = time.perf_counter() - start
    scene.close()
    return seconds


def _measure(group, members, settings):
    """Figures of six moves of the box under ``settings``: against a full re-bake of the
    same group, and the last layout against a fresh bake of it (its own frame)."""
    start = time.perf_counter()
    fresh = bake.Bake(group, settings).run()
    full = time.perf_counter() - start
    follow = moves.Follow.baked(group, members, settings)
    box = members[1].vertex_rows
    rest_p, rest_n = np.asarray(group.positions)[box], np.asarray(group.normals)[box]
    centre = rest_p.mean(axis=0)
    timings, rows, traced = [], [], []
    for k in range(6):
        shift = np.array([1.0 * (k + 1) / 2.0, 0.3 * k, 0.0])
        p = _turned(rest_p, 15.0 * (k + 1), shift, centre)
        n = _turned(rest_n, 15.0 * (k + 1), 0.0, np.zeros(3))
        done = follow.move({1: (p, n)})
        timings.append(done.seconds)
        rows.append(int(done.rows.size))
        traced.append(done.rays_traced)
    follow.close()
    layout = bake.Group(follow._positions, follow._normals, group.triangles, 0.8, vertex_ids=group.vertex_ids)
    fresh_now = bake.Bake(layout, settings).run().transfer  # the last layout, baked afresh (its own frame)
    same = np.all((follow.transfer == fresh_now).reshape(len(fresh_now), -1), axis=1)
    later = timings[1:]
    return {
        "bounces": fresh.bounces, "full_rebake_s": full, "first_move_s": timings[0],
        "move_median_s": float(np.median(later)), "move_max_s": float(np.max(later)),
        "rows_changed_median": int(np.median(rows[1:])), "rays_traced_median": int(np.median(traced[1:])),
        "full_over_move": full / float(np.median(later)), "rays_traced_in_bake": fresh.rays_traced,
        "rows_as_fresh_bake": float(same.mean()),
        "max_difference_from_fresh": float(np.abs(follow.transfer - fresh_now).max()),
    }


def _print(title, f, tested):
    print(title)
    print(f"  full re-bake          {f['full_rebake_s'] * 1000:8.0f} ms")
    print(f"  first move            {f['first_move_s'] * 1000:8.0f} ms (builds what stands still)")
    print(f"  a move                {f['move_median_s'] * 1000:8.0f} ms median, "
          f"{f['move_max_s'] * 1000:.0f} ms max; {f['rows_changed_median']:,} rows changed, "
          f"{f['rays_traced_median']:,} rays traced of {tested:,} tested")
    print(f"  full re-bake / move   {f['full_over_move']:8.1f} x")
    print(f"  after the last move, {f['rows_as_fresh_bake']:.4%} of the rows are a fresh bake's bits (largest "
          f"difference {f['max_difference_from_fresh']:.2e}: rays grazing an edge, the tracer's frame)")


def main():
    group, members = _layout()
    raw = _raw_embreex(group)
    tested = (members[0].vertices + members[1].vertices) * RAYS
    figures = {"floor_vertices": members[0].vertices, "box_vertices": members[1].vertices, "order": ORDER,
               "rays": RAYS, "raw_embreex_all_rays_s": raw, "rays_tested": tested}
    figures.update(_measure(group, members, bake.Settings(order=ORDER, rays=RAYS, bounces=0, effects="SHADOWED")))
    bounced = _measure(group, members, bake.Settings(order=ORDER, rays=RAYS, bounces=1, effects="INTERREFLECTED"))
    figures["with_one_bounce"] = bounced
    print(f"A {figures['box_vertices']:,}-vertex box moved over a {figures['floor_vertices']:,}-vertex floor "
          f"(order {ORDER}, {RAYS} rays); raw embreex, all rays, occlusion: {raw * 1000:.0f} ms")
    _print("shadows", figures, tested)
    _print("shadows + 1 bounce", bounced, tested)
    provenance.write("moves_bench", figures)


if __name__ == "__main__":
    main()
