"""Albedo from textures: an Image Texture on the Base Color, read here; any other node
tree, evaluated by Cycles' own bake.

Image Texture (``image_texture`` recognises it: the node fed by nothing, a UV Map node,
Texture Coordinate > UV, optionally through a Mapping node of fixed values): each face
corner gets the texture averaged over its share of its triangles, weighted by the
corner's barycentric coordinate (the hat function of the vertex), at 16 points per
triangle on a level of a box-filtered pyramid whose texels match the points' spacing; so
a vertex's albedo is the texture around it, not one texel. Bilinear (or closest)
lookups, with the node's extension (repeat, extend, clip, mirror), in linear light (an
8-bit sRGB image is decoded; Non-Color and linear images are taken as they are, as
Cycles takes them).

Any other tree (procedural textures, mixes, other shaders): ``cycles_albedo`` bakes the
DIFFUSE pass's COLOR of a temporary copy of the shown surface into a colour attribute,
with every setting it touches put back, so the albedo is what Cycles itself uses.
"""

import dataclasses
import math

import bpy
import numpy as np

from ...prt import frames

_SAMPLES = 4  # per triangle edge: 16 points per triangle


@dataclasses.dataclass
class ImageTexture:
    """An Image Texture read for albedo: its ``image``, the UV map (name, '' for the
    default), ``uv_matrix`` (3x3 affine, applied to (u, v, 1)), ``extension`` and
    ``closest`` (Closest interpolation)."""

    image: object
    uv_map: str
    uv_matrix: np.ndarray
    extension: str
    closest: bool


def _fixed(node, name):
    socket = node.inputs.get(name)
    if socket is None or socket.is_linked:
        return None
    return np.array(tuple(socket.default_value), dtype=np.float64)


def _mapping_matrix(node):
    """The affine map (3x3 on (u, v, 1)) of a Mapping node of fixed values, or None."""
    location, rotation, scale = (_fixed(node, n) for n in ("Location", "Rotation", "Scale"))
    if rotation is None or scale is None or (node.vector_type in ("POINT", "TEXTURE") and location is None):
        return None
    r = frames.euler_xyz(tuple(rotation))
    if node.vector_type == "POINT":
        linear, shift = r @ np.diag(scale), location
    elif node.vector_type == "TEXTURE":
        if np.any(scale == 0.0):
            return None
        linear = np.diag(1.0 / scale) @ r.T
        shift = -linear @ location
    elif node.vector_type == "VECTOR":
        linear, shift = r @ np.diag(scale), np.zeros(3)
    else:
        return None
    m = np.eye(3)
    m[:2, :2], m[:2, 2] = linear[:2, :2], shift[:2]
    return m


def _uv_source(socket):
    """(UV map name, 3x3 affine) of what feeds an Image Texture's Vector, or None when
    it is not a plain (mapped) UV lookup."""
    if not socket.is_linked:
        return "", np.eye(3)
    node = socket.links[0].from_node
    matrix = np.eye(3)
    if node.bl_idname == "ShaderNodeMapping":
        matrix = _mapping_matrix(node)
        if matrix is None or not node.inputs["Vector"].is_linked:
            return None
        node = node.inputs["Vector"].links[0].from_node
    if node.bl_idname == "ShaderNodeUVMap":
        return node.uv_map, matrix
    link = next((link for out in node.outputs for link in out.links), None)
    if node.bl_idname == "ShaderNodeTexCoord" and link is not None and link.from_socket.name == "UV":
        return "", matrix
    return None


def image_texture(node):
    """An ``ImageTexture`` when ``node`` (what feeds the Base Color, straight from its
    Color output) is an Image Texture this module can read, else None."""
    if node.bl_idname != "ShaderNodeTexImage" or node.image is None or node.projection != "FLAT":
        return None
    source = _uv_source(node.inputs["Vector"])
    if source is None:
        return None
    return ImageTexture(node.image, source[0], source[1], node.extension, node.interpolation == "Closest")


# ------------------------------------------------------------------------ sampling

def _linear_pixels(image) -> np.ndarray | None:
    """(H, W, 3) float32 linear RGB of ``image``, row 0 at the bottom; None if it has no
    pixels (a missing file)."""
    if not image.has_data:
        try:
            image.reload()
        except RuntimeError:
            return None
    width, height = image.size
    if width == 0 or height == 0 or not image.has_data:
        return None
    flat = np.empty(width * height * image.channels, dtype=np.float32)
    image.pixels.foreach_get(flat)
    pix = flat.reshape(height, width, image.channels)
    rgb = pix[:, :, :3] if image.channels >= 3 else np.repeat(pix[:, :, :1], 3, axis=2)
    if not image.is_float and image.colorspace_settings.name == "sRGB":
        rgb = np.where(rgb <= 0.04045, rgb / 12.92, ((rgb + 0.055) / 1.055) ** 2.4).astype(np.float32)
    return np.ascontiguousarray(rgb)


def _pyramid_level(pix: np.ndarray, levels: int) -> np.ndarray:
    """``pix`` box-filtered down ``levels`` times (2 x 2 means; an odd edge row or column
    is averaged into its neighbour's cell by edge padding)."""
    for _ in range(levels):
        h, w = pix.shape[:2]
        if h < 2 and w < 2:
            break
        pix = np.pad(pix, ((0, h % 2), (0, w % 2), (0, 0)), mode="edge")
        pix = pix.reshape(pix.shape[0] // 2, 2, pix.shape[1] // 2, 2, 3).mean(axis=(1, 3))
    return pix


def _wrap(index: np.ndarray, size: int, extension: str):
    """Pixel indices for the node's extension, and which lookups fall outside (CLIP)."""
    if extension == "REPEAT":
        return np.mod(index, size), None
    if extension == "MIRROR":
        period = np.mod(index, 2 * size)
        return np.where(period < size, period, 2 * size - 1 - period), None
    outside = (index < 0) | (index >= size)
    return np.clip(index, 0, size - 1), (outside if extension == "CLIP" else None)


def sample(pix: np.ndarray, uv: np.ndarray, extension: str, closest: bool) -> np.ndarray:
    """(N, 3) texture values at ``uv`` (N, 2): pixel (i, j) covers u in [j/W, (j+1)/W],
    v in [i/H, (i+1)/H], centre sampled; bilinear unless ``closest``."""
    h, w = pix.shape[:2]
    x, y = uv[:, 0] * w - 0.5, uv[:, 1] * h - 0.5
    if closest:
        (j, out_j), (i, out_i) = _wrap(np.floor(x + 0.5).astype(np.int64), w, extension), \
            _wrap(np.floor(y + 0.5).astype(np.int64), h, extension)
        values = pix[i, j]
        outside = None if out_i is None else (out_i | out_j)
    else:
        x0, y0 = np.floor(x), np.floor(y)
        fx, fy = (x - x0)[:, None], (y - y0)[:, None]
        (j0, oj0), (j1, oj1) = _wrap(x0.astype(np.int64), w, extension), _wrap(x0.astype(np.int64) + 1, w, extension)
        (i0, oi0), (i1, oi1) = _wrap(y0.astype(np.int64), h, extension), _wrap(y0.astype(np.int64) + 1, h, extension)
        corners = [pix[i0, j0], pix[i0, j1], pix[i1, j0], pix[i1, j1]]
        if oi0 is not None:  # CLIP: what falls outside is transparent black
            for k, out in enumerate((oi0 | oj0, oi0 | oj1, oi1 | oj0, oi1 | oj1)):
                corners[k] = np.where(out[:, None], 0.0, corners[k])
        values = ((1 - fx) * (1 - fy) * corners[0] + fx * (1 - fy) * corners[1] + (1 - fx) * fy * corners[2]
                  + fx * fy * corners[3])
        outside = None
    return np.where(outside[:, None], 0.0, values) if outside is not None else values


def _points(n: int) -> np.ndarray:
    """(n^2, 3) barycentric centroids of the n^2 equal sub-triangles of a triangle."""
    out = []
    for i in range(n):
        for j in range(n - i):
            out.append(((i + 1 / 3) / n, (j + 1 / 3) / n))
            if i + j < n - 1:
                out.append(((i + 2 / 3) / n, (j + 2 / 3) / n))
    ab = np.array(out)
    return np.column_stack([ab[:, 0], ab[:, 1], 1.0 - ab.sum(axis=1)])


def _uv_layer(mesh, name: str):
    layers = mesh.uv_layers
    if name:
        return layers.get(name)
    return next((layer for layer in layers if layer.active_render), layers.active)


def _readable(mesh, texture: ImageTexture):
    """(UV layer, linear pixels, '') of ``texture`` on ``mesh``, or (None, None, why not)."""
    layer = _uv_layer(mesh, texture.uv_map)
    if layer is None:
        return None, None, f"no UV map '{texture.uv_map or '(default)'}' for its image texture; baked as grey 0.8"
    pix = _linear_pixels(texture.image)
    if pix is None:
        return None, None, (f"its image '{texture.image.name}' has no pixels (is '{texture.image.filepath}' "
                            "missing?); baked as grey 0.8")
    return layer, pix, ""


def corner_albedo(mesh, texture: ImageTexture, triangle_mask: np.ndarray) -> tuple[np.ndarray | None, str]:
    """(L, 3) per face corner: the texture averaged over each corner's share of the loop
    triangles in ``triangle_mask`` (NaN at corners of no such triangle), and a note
    ('' if all went well); None when the texture cannot be read."""
    layer, pix, note = _readable(mesh, texture)
    if pix is None:
        return None, note
    loops = np.empty(len(mesh.loop_triangles) * 3, dtype=np.int64)
    mesh.loop_triangles.foreach_get("loops", loops)
    loops = loops.reshape(-1, 3)[triangle_mask]
    corner_uv = _texture_uv(mesh, layer, texture, loops)  # (T, 3, 2)
    points = _points(_SAMPLES)  # (P, 3)
    # A level whose texels are at least the points' spacing (the median triangle's UV area
    # shared among its points), rounded up so no detail between the points aliases.
    edge1, edge2 = corner_uv[:, 1] - corner_uv[:, 0], corner_uv[:, 2] - corner_uv[:, 0]
    area = np.abs(edge1[:, 0] * edge2[:, 1] - edge1[:, 1] * edge2[:, 0]) / 2.0
    texels = float(np.median(area)) * pix.shape[0] * pix.shape[1] / len(points) if len(area) else 1.0
    level = int(max(0, math.ceil(0.5 * math.log2(max(texels, 1.0)))))
    pix = _pyramid_level(pix, level)
    at = np.einsum("pk,tkd->tpd", points, corner_uv).reshape(-1, 2)
    values = sample(pix, at, texture.extension, texture.closest).reshape(len(loops), len(points), 3)
    per_corner = np.einsum("pk,tpc->tkc", points, values) / points.sum(axis=0)[None, :, None]  # hat-weighted
    out = np.full((len(mesh.loops), 3), np.nan)
    total = np.zeros((len(mesh.loops), 3))
    hits = np.bincount(loops.ravel(), minlength=len(mesh.loops))
    for c in range(3):
        total[:, c] = np.bincount(loops.ravel(), weights=per_corner[:, :, c].ravel(), minlength=len(mesh.loops))
    used = hits > 0
    out[used] = total[used] / hits[used][:, None]
    return out, ""


def _texture_uv(mesh, layer, texture: ImageTexture, loops: np.ndarray) -> np.ndarray:
    """(F, 3, 2) the texture's UV (its Mapping applied) at the corners ``loops`` (F, 3)."""
    uv = np.empty(len(mesh.loops) * 2, dtype=np.float32)
    layer.uv.foreach_get("vector", uv)
    uv = np.column_stack([uv.reshape(-1, 2).astype(np.float64), np.ones(len(mesh.loops))]) @ texture.uv_matrix.T
    return uv[loops][:, :, :2]


def _area(corners: np.ndarray) -> np.ndarray:
    e1, e2 = corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]
    return np.abs(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]) / 2.0


def point_albedo(mesh, texture: ImageTexture, loops: np.ndarray, lightmap_uv: np.ndarray, resolution: int,
                 triangles: np.ndarray, barycentric: np.ndarray) -> tuple[np.ndarray | None, str]:
    """(S, 3) the texture at points of the loop triangles (``triangles`` (S,) into
    ``loops`` (F, 3), ``barycentric`` (S, 3)): a texel bake's albedo, the texture at the
    sample's own UV, on a level of the box-filtered pyramid whose pixels are about one
    lightmap texel (``lightmap_uv`` (F, 3, 2) at ``resolution``) across, so a texture finer
    than the lightmap bakes as its mean over the texel. None and a note when it cannot be
    read."""
    layer, pix, note = _readable(mesh, texture)
    if pix is None:
        return None, note
    corner_uv = _texture_uv(mesh, layer, texture, loops)
    used = np.unique(triangles)
    lightmap = _area(lightmap_uv[used])
    ratio = _area(corner_uv[used]) * pix.shape[0] * pix.shape[1] / np.maximum(lightmap * resolution ** 2, 1e-300)
    pixels_per_texel = float(np.median(ratio[lightmap > 0])) if np.any(lightmap > 0) else 1.0
    level = int(max(0, math.floor(0.5 * math.log2(max(pixels_per_texel, 1.0)) + 1e-9)))
    at = np.einsum("sk,skd->sd", barycentric, corner_uv[triangles])
    return sample(_pyramid_level(pix, level), at, texture.extension, texture.closest), ""


# ------------------------------------------------------------------- Cycles' bake

def cycles_albedo(obj, depsgraph, count: int, paused, slots) -> tuple[np.ndarray | None, str]:
    """(S, 3) per shown vertex: Cycles' DIFFUSE COLOR bake of the materials ``slots`` (one
    per slot of ``obj``) on a
    temporary copy of its shown surface (``count`` vertices), every setting it touches
    put back; None and a note if Cycles cannot bake it. ``paused``: a context manager
    that keeps the live relight out of the temporary changes."""
    scene = bpy.context.scene
    layer = bpy.context.view_layer
    mesh = bpy.data.meshes.new_from_object(obj.evaluated_get(depsgraph), preserve_all_data_layers=True,
                                           depsgraph=depsgraph)
    temp = bpy.data.objects.new("PRT albedo", mesh)
    saved = (scene.render.engine, scene.cycles.samples, scene.render.bake.target, scene.render.bake.use_clear,
             [o for o in layer.objects if o.select_get()], layer.objects.active)
    try:
        with paused():
            if len(mesh.vertices) != count:
                return None, "Cycles could not evaluate its albedo (the shown surface differs); baked as grey 0.8"
            for slot, material in zip(temp.material_slots, slots, strict=False):
                slot.link = "OBJECT"
                slot.material = material
            temp.matrix_world = obj.matrix_world
            scene.collection.objects.link(temp)
            attr = mesh.color_attributes.new("PRT albedo", "FLOAT_COLOR", "POINT")
            mesh.color_attributes.active_color = attr
            scene.render.engine = "CYCLES"
            scene.cycles.samples = 4
            scene.render.bake.target = "VERTEX_COLORS"
            for o in layer.objects:
                o.select_set(False)
            temp.select_set(True)
            layer.objects.active = temp
            with bpy.context.temp_override(object=temp, active_object=temp, selected_objects=[temp]):
                bpy.ops.object.bake(type="DIFFUSE", pass_filter={"COLOR"})
            rgba = np.empty(count * 4, dtype=np.float32)
            attr.data.foreach_get("color", rgba)
            return rgba.reshape(-1, 4)[:, :3].astype(np.float64), ""
    except RuntimeError as err:
        return None, f"Cycles could not bake its albedo ({err}); baked as grey 0.8"
    finally:
        engine, samples, target, clear, selected, active = saved
        scene.render.engine = engine
        scene.cycles.samples = samples
        scene.render.bake.target, scene.render.bake.use_clear = target, clear
        for o in layer.objects:
            o.select_set(o in selected)
        layer.objects.active = active
        bpy.data.objects.remove(temp)
        bpy.data.meshes.remove(mesh)
