"""The geometry a bake reads from an object, for benchmarks that trace the same rays."""

import numpy as np


def geometry_of(obj, depsgraph):
    """World positions, unit world normals and triangles of ``obj``'s evaluated mesh."""
    evaluated = obj.evaluated_get(depsgraph)
    mesh = evaluated.to_mesh()
    try:
        count = len(mesh.vertices)
        co = np.empty(count * 3, np.float32)
        mesh.vertices.foreach_get("co", co)
        nor = np.empty(count * 3, np.float32)
        mesh.vertices.foreach_get("normal", nor)
        mesh.calc_loop_triangles()
        tris = np.empty(len(mesh.loop_triangles) * 3, np.int64)
        mesh.loop_triangles.foreach_get("vertices", tris)
        world = np.array(obj.matrix_world)
        positions = co.reshape(-1, 3).astype(np.float64) @ world[:3, :3].T + world[:3, 3]
        normals = nor.reshape(-1, 3).astype(np.float64) @ np.linalg.inv(world[:3, :3])
        normals /= np.linalg.norm(normals, axis=1)[:, None]
        return positions, normals, tris.reshape(-1, 3)
    finally:
        evaluated.to_mesh_clear()
