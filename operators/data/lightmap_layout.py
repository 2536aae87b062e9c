"""A mesh's lightmap laid out by ``prt.atlas`` (xatlas): the mesh read as world-space
triangles with their corners and polygons, the layout written into a UV map.

World space (the object's ``matrix_world``), so the charts keep the shape the object
shows under a non-uniform scale and the texel density the scale gives it.
"""

import numpy as np

from ...prt import atlas


def triangles(mesh, matrix_world) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(positions (V, 3) world space, triangles (T, 3) vertex indices, corners (T, 3)
    their loops, polygons (T,)) of ``mesh``'s loop triangles."""
    mesh.calc_loop_triangles()
    count = len(mesh.loop_triangles)
    vertices, loops = np.empty(count * 3, np.int64), np.empty(count * 3, np.int64)
    polygons = np.empty(count, np.int64)
    mesh.loop_triangles.foreach_get("vertices", vertices)
    mesh.loop_triangles.foreach_get("loops", loops)
    mesh.loop_triangles.foreach_get("polygon_index", polygons)
    co = np.empty(len(mesh.vertices) * 3, np.float32)
    mesh.vertices.foreach_get("co", co)
    world = np.asarray(matrix_world, dtype=np.float64)
    positions = co.reshape(-1, 3).astype(np.float64) @ world[:3, :3].T + world[:3, 3]
    return positions, vertices.reshape(-1, 3), loops.reshape(-1, 3), polygons


def lay_out(mesh, matrix_world, layer, resolution: int, margin: int) -> atlas.Layout:
    """Lay ``mesh``'s lightmap out into the UV map ``layer`` for ``resolution`` texels a
    side, ``margin`` texels between charts; the layout's figures."""
    positions, tris, corners, polygons = triangles(mesh, matrix_world)
    made = atlas.layout(positions, tris, corners, polygons, len(mesh.loops), resolution, margin)
    layer.uv.foreach_set("vector", made.uv.astype(np.float32).ravel())
    return made
