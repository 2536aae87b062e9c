"""Texel bakes in Blender: the surface a mesh's lightmap samples, the
per-texel transfer kept on the mesh, and the image the relit light is written to.

Storage: float32 (and int32) ID property arrays on the mesh, ``_prt_texel_*``, one flat
array each over the covered texels (T of them) in ``prt.texels.sample`` order. Chosen by
measurement over packed float images of stacked coefficient planes (1024 x 1024, order
5, grey): setting one takes 0.11 s, reading it is a zero-copy buffer view (30 us; a
packed EXR image reads back in 0.17 s), saving adds 0.25 s and its bytes exactly; the
values are the bake's float32, bit for bit (an image of the planes would also have to
hold the gutters). Names starting with an
underscore are hidden from the Custom Properties panel; the arrays are undone with the
mesh.

The light image (``Mesh.prt.image``): float, linear, ``resolution`` square, RGBA with
alpha 1, every texel written (a gutter texel copies its nearest covered texel, so
filtered and mipmapped reads never meet an empty one); packed into the .blend at the
bake and again before each save, so a file renders without the extension.
"""

import bpy
import numpy as np

from ...prt import frames, targets, texels
from . import lightmap, mesh_io, texel_density

_PREFIX = "_prt_texel_"
PIXEL_ROWS = _PREFIX + "pixel_row"
# name -> dtype and columns of each stored array (0: the transfer's own shape)
_ARRAYS = {"transfer": (np.float32, 0), "bounced": (np.float32, 0), "albedo": (np.float32, 3),
           "normal": (np.float32, 3), "texel": (np.int32, 1), "triangle": (np.int32, 1),
           "barycentric": (np.float64, 3), "pixel_row": (np.int32, 1)}


# ------------------------------------------------------------------- the surface

def _corner_loops(mesh) -> np.ndarray:
    """(F, 3) the loop (face corner) at each loop triangle's corners."""
    mesh.calc_loop_triangles()
    loops = np.empty(len(mesh.loop_triangles) * 3, dtype=np.int64)
    mesh.loop_triangles.foreach_get("loops", loops)
    return loops.reshape(-1, 3)


def _corner_normals(mesh, world: np.ndarray) -> np.ndarray:
    """(L, 3) unit world normals Blender shades each corner with (smooth, flat, sharp
    edges, custom normals), zero where there is none."""
    local = np.empty(len(mesh.loops) * 3, dtype=np.float32)
    mesh.corner_normals.foreach_get("vector", local)
    n = np.einsum("lj,ij->li", local.reshape(-1, 3).astype(np.float64), frames.normal_matrix(world))
    length = np.linalg.norm(n, axis=1)
    good = np.isfinite(length) & (length > 1e-12)
    return np.where(good[:, None], n / np.where(good, length, 1.0)[:, None], 0.0)


def _shown(obj, depsgraph, world):
    """World positions (P, 3) at ``world`` (4x4), loop triangles (F, 3) and per corner the
    shading normals (F, 3, 3) of the surface ``obj`` shows, and the evaluated mesh (to
    be cleared by the caller)."""
    evaluated = obj.evaluated_get(depsgraph)
    mesh = evaluated.to_mesh()
    positions = mesh_io._transformed(mesh_io._vertex_array(mesh, "co"), world[:3, :3]) + world[:3, 3]
    triangles = mesh_io.triangles(mesh)
    normals = _corner_normals(mesh, world)[_corner_loops(mesh)]
    flat = _flat_triangles(mesh)
    if flat.any():
        normals[flat] = _triangle_normals(mesh, triangles[flat], world)[:, None, :]
    return positions, triangles, normals, mesh


def _flat_triangles(mesh) -> np.ndarray:
    """(F,) bool: the loop triangles of flat-shaded faces."""
    sharp = mesh.attributes.get("sharp_face")
    if sharp is None or sharp.domain != "FACE":
        return np.zeros(len(mesh.loop_triangles), dtype=bool)
    face_flat = np.empty(len(mesh.polygons), dtype=bool)
    sharp.data.foreach_get("value", face_flat)
    face = np.empty(len(mesh.loop_triangles), dtype=np.int64)
    mesh.loop_triangles.foreach_get("polygon_index", face)
    return face_flat[face]


def _triangle_normals(mesh, triangles: np.ndarray, world: np.ndarray) -> np.ndarray:
    """(F, 3) unit world geometric normals of loop ``triangles``: what Cycles shades a
    flat face with (each triangle its own; Blender's viewport takes the polygon's, which
    differs on a face that is not planar)."""
    local = mesh_io._vertex_array(mesh, "co").astype(np.float64)[triangles]
    n = np.cross(local[:, 1] - local[:, 0], local[:, 2] - local[:, 0])
    n = np.einsum("fj,ij->fi", n, frames.normal_matrix(world))
    length = np.linalg.norm(n, axis=1)
    return np.where(length[:, None] > 0, n / np.maximum(length, 1e-300)[:, None], 0.0)


def receivers_at(obj, depsgraph, matrix) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A texel bake's receivers rebuilt for the lights' shadows, as the bake made them:
    (surface positions (P, 3), its triangles (F, 3), the covered texels' points (T, 3)
    and unit normals (T, 3)), world space at the bake's ``matrix``; KeyError if the
    stored samples are missing or do not fit the surface."""
    rec = obj.data.prt
    count = rec.texel_count
    samples = texels.TexelSamples(rec.resolution, read(obj.data, "texel", count),
                                  read(obj.data, "triangle", count), read(obj.data, "barycentric", count),
                                  np.zeros(count, bool))
    evaluated = obj.evaluated_get(depsgraph)
    try:
        positions, triangles, normals, _ = _shown(obj, depsgraph, np.asarray(matrix, dtype=np.float64))
    finally:
        evaluated.to_mesh_clear()
    if count and samples.triangles.max() >= len(triangles):
        raise KeyError(_PREFIX + "triangle")
    points, unit, _ = targets.texel_points(samples, positions, triangles, normals)
    return positions, triangles, points, unit


class Surface:
    """What a texel bake reads of one object: its ``part`` (a ``prt.targets.TexelPart`` on
    the surface its modifiers show, world space), the UV map's name and why it was
    chosen, the object's frame (``rotation``), ``notes``."""

    def __init__(self, part, uv_name, why, rotation, notes):
        self.part, self.uv_name, self.why, self.rotation, self.notes = part, uv_name, why, rotation, notes


def read_surface(obj, depsgraph, uv_map: str, resolution: int, albedo_at, least: int | None = None) -> Surface:
    """The lightmap surface ``obj`` shows, checked: LightmapError when no UV map fits
    (none, not the one named, or one ``prt.texels.check_uv`` refuses at ``resolution``).
    With ``least``, the texels a side are the least from ``least`` up to ``resolution``
    at which the map fits (``texel_density.fitting``; ``part.resolution`` says which).
    ``albedo_at(obj, mesh, loops, lightmap_uv, resolution, samples)`` -> ((S, 3) in
    [0, 1] at the texel samples, notes)."""
    layer, why = lightmap.choose(obj.data, uv_map)
    name = layer.name
    world = np.array(obj.matrix_world, dtype=np.float64)
    evaluated = obj.evaluated_get(depsgraph)
    try:
        positions, faces, normals, mesh = _shown(obj, depsgraph, world)
        shown_layer = mesh.uv_layers.get(name)
        if shown_layer is None:
            raise lightmap.LightmapError(f"{obj.name}: its modifiers drop the UV map '{name}'; bake with a UV map "
                                         "they keep, or apply them first")
        resolution = texel_density.fitting(mesh, shown_layer, obj.data, least or resolution, resolution)
        uv = lightmap.corner_uv(mesh, shown_layer)
        samples = texels.sample(uv, resolution)
        albedo, notes = albedo_at(obj, mesh, _corner_loops(mesh), uv, resolution, samples)
        part = targets.TexelPart(positions, faces, uv, normals, albedo, resolution, samples)
    finally:
        evaluated.to_mesh_clear()
    return Surface(part, name, why, frames.rotation_part(world), notes)


# ------------------------------------------------------------------- storage

def write(mesh, arrays: dict) -> None:
    """Store the texel bake's ``arrays`` (names of ``_ARRAYS``; a None or missing one is
    removed) on ``mesh``, replacing an earlier bake's."""
    unknown = set(arrays) - set(_ARRAYS)
    if unknown:
        raise KeyError(f"not texel arrays: {sorted(unknown)}")
    for name, (dtype, _) in _ARRAYS.items():
        key = _PREFIX + name
        values = arrays.get(name)
        if values is None:
            if key in mesh:
                del mesh[key]
        else:
            mesh[key] = np.ascontiguousarray(values, dtype=dtype).ravel()


def update_transfer(mesh, transfer: np.ndarray, bounced: np.ndarray | None) -> None:
    """Overwrite a texel bake's transfer and its bounced part (None: none, zeros where the
    bake stored one) with the light of a moved layout (``live.moves``), same rows, order
    and channels; the rest of the bake stays."""
    mesh[_PREFIX + "transfer"] = np.ascontiguousarray(transfer, dtype=np.float32).ravel()
    if bounced is not None or _PREFIX + "bounced" in mesh:
        values = np.zeros_like(transfer) if bounced is None else bounced
        mesh[_PREFIX + "bounced"] = np.ascontiguousarray(values, dtype=np.float32).ravel()


def take_all(mesh) -> dict:
    """Remove every texel array from ``mesh`` and return them (name -> a copy), for
    ``put_all`` to put back: Blender's glTF exporter writes a mesh's custom properties
    as JSON extras, and a texel bake's arrays would be hundreds of MB of numbers there."""
    taken = {}
    for name, (dtype, _) in _ARRAYS.items():
        stored = mesh.get(_PREFIX + name)
        if stored is not None:
            taken[name] = np.array(np.frombuffer(stored, dtype=dtype) if hasattr(stored, "typecode") else stored,
                                   dtype=dtype)
            del mesh[_PREFIX + name]
    return taken


def put_all(mesh, taken: dict) -> None:
    """Put back what ``take_all`` took."""
    for name, values in taken.items():
        mesh[_PREFIX + name] = values


def clear(mesh) -> None:
    """Remove every texel array (a vertex bake replaces a texel bake)."""
    write(mesh, {})


def read(mesh, name: str, rows: int, order: int = 0, channels: int = 1) -> np.ndarray:
    """A copy of the stored array ``name`` as (rows, columns) (the transfer: (rows, n2) or
    (rows, n2, 3) for ``order`` and ``channels``); KeyError if missing or misshapen."""
    dtype, columns = _ARRAYS[name]
    stored = mesh.get(_PREFIX + name)
    if stored is None:
        raise KeyError(_PREFIX + name)
    flat = np.frombuffer(stored, dtype=dtype) if hasattr(stored, "typecode") else np.asarray(stored, dtype=dtype)
    if columns == 0:
        shape = (rows, order * order) if channels == 1 else (rows, order * order, 3)
    else:
        shape = (rows,) if columns == 1 else (rows, columns)
    if flat.size != int(np.prod(shape)):
        raise KeyError(_PREFIX + name)
    return flat.reshape(shape).copy()


def pixel_rows(samples: texels.TexelSamples) -> np.ndarray:
    """(res * res,) int32: the covered texel's row (in ``samples.texels`` order) each pixel
    of the light image copies: itself where covered, else a nearest covered texel."""
    return samples.pixel_rows.astype(np.int32)


def rgba(rgb: np.ndarray) -> np.ndarray:
    """(P, 4) float32 RGBA, alpha 1, of (P, 3) colours."""
    out = np.ones((len(rgb), 4), dtype=np.float32)
    out[:, :3] = rgb
    return out


def has(mesh, name: str = "transfer") -> bool:
    """Whether the texel array ``name`` is stored on ``mesh``."""
    return _PREFIX + name in mesh


# ------------------------------------------------------------------- the light image

def light_image(mesh, resolution: int):
    """``mesh.prt.image`` when it is a float image of ``resolution`` square, else a new one
    (named for the mesh), set there."""
    image = mesh.prt.image
    if image is not None and tuple(image.size) == (resolution, resolution) and image.is_float:
        return image
    image = bpy.data.images.new(f"PRT Light {mesh.name}", resolution, resolution, alpha=True, float_buffer=True)
    mesh.prt.image = image
    return image


def write_image(image, pixels: np.ndarray) -> None:
    """Write (res * res, 4) float32 RGBA (rows bottom first) into ``image``; the viewport
    and renders see it at once."""
    image.pixels.foreach_set(pixels.ravel())
    image.update()


def pack_light_images() -> None:
    """Pack every PRT light image changed since it was packed (before a save), so the
    file holds the light the viewport shows."""
    for mesh in bpy.data.meshes:
        image = mesh.prt.image if mesh.prt.is_baked else None
        if image is not None and (image.is_dirty or image.packed_file is None):
            image.pack()
