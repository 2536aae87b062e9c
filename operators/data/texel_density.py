"""The resolution each object of a texel bake gets, so that texel density follows the
object's size when several share one Resolution setting.

Resolution is the largest object's (by world-space surface area, the surface its
modifiers show): every other object gets Resolution x sqrt(its area / the largest's),
rounded up to ``STEP`` texels and at least ``LEAST``, so a texel covers about as much
surface on each (a lightmap's charts fill about the same share of every square). A UV map
laid out for a larger square may put its charts closer than a texel at that size: the
object then gets the least resolution of ``ladder`` at which its map still fits, at most
Resolution.
"""

import numpy as np

from . import lightmap

STEP = 8  # texels: resolutions are multiples of this (block-compressed textures want 4)
LEAST = 32  # texels a side: the least a small object gets


def world_area(obj, depsgraph) -> float:
    """Surface area (world units squared) of the mesh ``obj`` shows, modifiers applied."""
    evaluated = obj.evaluated_get(depsgraph)
    mesh = evaluated.to_mesh()
    try:
        mesh.calc_loop_triangles()
        count = len(mesh.loop_triangles)
        vertices = np.empty(count * 3, np.int64)
        mesh.loop_triangles.foreach_get("vertices", vertices)
        co = np.empty(len(mesh.vertices) * 3, np.float32)
        mesh.vertices.foreach_get("co", co)
    finally:
        evaluated.to_mesh_clear()
    world = np.asarray(obj.matrix_world, dtype=np.float64)
    p = (co.reshape(-1, 3).astype(np.float64) @ world[:3, :3].T)[vertices.reshape(-1, 3)]
    return float(0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1).sum())


def resolutions(objects, resolution: int, depsgraph) -> dict[str, int]:
    """Object name -> texels a side: ``resolution`` for the largest of ``objects``, the
    others by their size (module docstring)."""
    areas = {o.name: world_area(o, depsgraph) for o in objects}
    largest = max(areas.values(), default=0.0)
    if largest <= 0.0:
        return {name: resolution for name in areas}
    return {name: _rounded(resolution * np.sqrt(area / largest), resolution) for name, area in areas.items()}


def _rounded(texels: float, resolution: int) -> int:
    return int(min(resolution, max(min(LEAST, resolution), STEP * np.ceil(texels / STEP))))


def ladder(least: int, resolution: int) -> list[int]:
    """The resolutions tried from ``least`` up to ``resolution``: a quarter more each step."""
    steps = [least]
    while steps[-1] < resolution:
        steps.append(_rounded(max(steps[-1] * 1.25, steps[-1] + STEP), resolution))
    return steps


def fitting(mesh, layer, recorded_on, least: int, resolution: int) -> int:
    """The least resolution of ``ladder(least, resolution)`` at which ``layer`` of
    ``mesh`` can hold a texel bake; LightmapError saying why it cannot at ``resolution``
    when none can."""
    for texels in ladder(least, resolution):
        if lightmap.problem(mesh, layer, texels, recorded_on) is None:
            return texels
    raise lightmap.LightmapError(lightmap.problem(mesh, layer, resolution, recorded_on))
