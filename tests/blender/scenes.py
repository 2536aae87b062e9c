"""Scene builders and readers shared by the Blender-side tests."""

import os
import sys
import warnings

import bpy
import numpy as np

from installed import MODULE

HDRIS = ("city", "courtyard", "forest", "interior", "night", "studio", "sunrise", "sunset")


def _use_nodes(datablock):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)  # always on from Blender 6
        datablock.use_nodes = True


def set_node_input(modifier, identifier: str, value) -> None:
    """A geometry-nodes modifier's input, set as the running Blender keeps it: an RNA
    input where the modifier has ``properties`` (5.2 on), else its ID property."""
    if "properties" in modifier.bl_rna.properties:
        getattr(modifier.properties.inputs, identifier).value = value
    else:
        modifier[identifier] = value


def hdri_path(name: str) -> str:
    return os.path.join(bpy.utils.system_resource("DATAFILES"), "studiolights", "world", name + ".exr")


def world_with_image(scene, image, rotation=None, strength=1.0, mapping_type="POINT"):
    """World: Environment Texture (image) [<- Mapping(rotation)] -> Background(strength)."""
    world = bpy.data.worlds.new("World")
    scene.world = world
    _use_nodes(world)
    tree = world.node_tree
    bg = tree.nodes["Background"]
    bg.inputs["Strength"].default_value = strength
    env = tree.nodes.new("ShaderNodeTexEnvironment")
    env.image = image
    tree.links.new(env.outputs["Color"], bg.inputs["Color"])
    if rotation is not None:
        mapping = tree.nodes.new("ShaderNodeMapping")
        mapping.vector_type = mapping_type
        mapping.inputs["Rotation"].default_value = rotation
        coords = tree.nodes.new("ShaderNodeTexCoord")
        tree.links.new(coords.outputs["Generated"], mapping.inputs["Vector"])
        tree.links.new(mapping.outputs["Vector"], env.inputs["Vector"])
    return world


def world_with_hdri(scene, name, **kwargs):
    return world_with_image(scene, bpy.data.images.load(hdri_path(name), check_existing=True), **kwargs)


def uniform_world(scene, color=(1.0, 1.0, 1.0), strength=1.0):
    world = bpy.data.worlds.new("Uniform")
    scene.world = world
    _use_nodes(world)
    bg = world.node_tree.nodes["Background"]
    bg.inputs["Color"].default_value = (*color, 1.0)
    bg.inputs["Strength"].default_value = strength
    return world


def smooth_sphere(segments=64, rings=32, rotation=(0.0, 0.0, 0.0), location=(0.0, 0.0, 0.0), albedo=1.0):
    """A smooth UV sphere with a Diffuse BSDF of grey ``albedo`` (None: no material, so
    Blender's default surface)."""
    bpy.ops.mesh.primitive_uv_sphere_add(segments=segments, ring_count=rings, location=location)
    obj = bpy.context.active_object
    obj.data.shade_smooth()
    obj.rotation_euler = rotation
    if albedo is not None:
        white_diffuse(obj, (albedo, albedo, albedo))
    return obj


def select_only(*objects):
    for o in bpy.context.view_layer.objects:
        o.select_set(False)
    for o in objects:
        o.select_set(True)
    bpy.context.view_layer.objects.active = objects[0] if objects else None


def colors(mesh, name="PRT") -> np.ndarray:
    """(V, 3) float64 RGB of a FLOAT_COLOR POINT attribute; (L, 3), per face corner, of a
    CORNER one (a bake whose shading splits)."""
    attr = mesh.color_attributes[name]
    assert attr.domain in ("POINT", "CORNER") and attr.data_type == "FLOAT_COLOR"
    out = np.empty(len(attr.data) * 4, dtype=np.float32)
    attr.data.foreach_get("color", out)
    return out.reshape(-1, 4)[:, :3].astype(np.float64)


def corner_faces(mesh) -> np.ndarray:
    """(L,) the face of each face corner."""
    totals = np.empty(len(mesh.polygons), dtype=np.int64)
    mesh.polygons.foreach_get("loop_total", totals)
    return np.repeat(np.arange(len(mesh.polygons)), totals)


def positions(mesh) -> np.ndarray:
    """(V, 3) float64 vertex positions, object-local."""
    out = np.empty(len(mesh.vertices) * 3, dtype=np.float32)
    mesh.vertices.foreach_get("co", out)
    return out.reshape(-1, 3).astype(np.float64)


def attribute_snapshot(mesh) -> dict:
    """Every attribute's name, type, domain and bytes: compare to prove nothing changed."""
    snap = {}
    for a in mesh.attributes:
        if a.name.startswith(".") or a.data_type not in ("FLOAT", "FLOAT_VECTOR", "FLOAT_COLOR", "INT"):
            continue
        width = {"FLOAT": 1, "INT": 1, "FLOAT_VECTOR": 3, "FLOAT_COLOR": 4}[a.data_type]
        field = {"FLOAT": "value", "INT": "value", "FLOAT_VECTOR": "vector", "FLOAT_COLOR": "color"}[a.data_type]
        buf = np.empty(len(a.data) * width, dtype=np.int32 if a.data_type == "INT" else np.float32)
        a.data.foreach_get(field, buf)
        snap[a.name] = (a.data_type, a.domain, buf.tobytes())
    return snap


def white_diffuse(obj, color=(1.0, 1.0, 1.0)):
    """A pure Lambertian material: its diffuse colour is ``color`` itself, where a
    Principled BSDF's specular layer takes about 4 % of it (which the bake weighs as
    Cycles does: tests/blender/test_principled.py), so a reference stays plain."""
    mat = bpy.data.materials.new("Diffuse")
    _use_nodes(mat)
    nodes = mat.node_tree.nodes
    nodes.remove(nodes["Principled BSDF"])
    diffuse = nodes.new("ShaderNodeBsdfDiffuse")
    diffuse.inputs["Color"].default_value = (*color, 1.0)
    mat.node_tree.links.new(diffuse.outputs["BSDF"], nodes["Material Output"].inputs["Surface"])
    obj.data.materials.clear()
    obj.data.materials.append(mat)


def cycles_diffuse_bake(scene, obj, samples=1024, passes=("DIRECT", "COLOR"), name="CYCLES"):
    """Cycles' diffuse bake of ``obj`` into a POINT colour attribute: the ground truth.
    Returns (V, 3) RGB; the attribute is removed again and PRT's colours stay active."""
    mesh = obj.data
    previous = mesh.color_attributes.active_color_name
    attr = mesh.color_attributes.new(name, "FLOAT_COLOR", "POINT")
    mesh.color_attributes.active_color = attr
    scene.render.engine = "CYCLES"
    scene.cycles.device = "CPU"
    scene.cycles.samples = samples
    scene.cycles.use_adaptive_sampling = False
    scene.render.bake.target = "VERTEX_COLORS"
    select_only(obj)
    bpy.ops.object.bake(type="DIFFUSE", pass_filter=set(passes))
    result = colors(mesh, name)
    mesh.color_attributes.remove(mesh.color_attributes[name])
    if previous and previous in mesh.color_attributes:  # 5.3 keeps a removed attribute's name active
        mesh.color_attributes.active_color = mesh.color_attributes[previous]
    return result


def lit_share(mesh) -> np.ndarray:
    """(V, 3) (one value repeated per channel) the share of an open sky's light each vertex keeps when, as Cycles bakes
    it, each of its corners is lit from its own triangle: the mean over its triangles of
    (1 + n . n_f) / 2, the cosine-weighted share of the hemisphere about the vertex
    normal n above the plane of a face of normal n_f (a closed form, independent of the
    bake's tables)."""
    mesh.calc_loop_triangles()
    tris = np.empty(len(mesh.loop_triangles) * 3, dtype=np.int64)
    mesh.loop_triangles.foreach_get("vertices", tris)
    face = np.empty(len(mesh.loop_triangles) * 3, dtype=np.float32)
    mesh.loop_triangles.foreach_get("normal", face)
    normals = np.empty(len(mesh.vertices) * 3, dtype=np.float32)
    mesh.vertex_normals.foreach_get("vector", normals)
    tris, face, normals = tris.reshape(-1, 3), face.reshape(-1, 3).astype(np.float64), normals.reshape(-1, 3)
    total = np.zeros(len(mesh.vertices))
    count = np.zeros(len(mesh.vertices))
    for k in range(3):
        np.add.at(total, tris[:, k], 0.5 * (1.0 + np.einsum("ij,ij->i", normals[tris[:, k]], face)))
        np.add.at(count, tris[:, k], 1.0)
    return np.repeat((total / np.maximum(count, 1.0))[:, None], 3, axis=1)


def relative_error(estimate: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """Per-vertex error over the mean radiance: mean |diff| over RGB / mean reference."""
    return np.abs(estimate - reference).mean(axis=1) / reference.mean()


# ------------------------------------------------------------- band-limited worlds

class BandLimitedWorld:
    """Radiance c + sum_i w_i ((1 + d_i . w) / 2)^p: positive, and a polynomial of degree
    p in the direction, so exactly band-limited to order p + 1."""

    def __init__(self, constant, weights, directions, power):
        self.constant = float(constant)
        self.weights = np.asarray(weights, dtype=np.float64)
        self.directions = np.asarray(directions, dtype=np.float64)
        self.directions /= np.linalg.norm(self.directions, axis=1)[:, None]
        self.power = int(power)

    def radiance(self, dirs):
        dots = dirs @ self.directions.T
        return self.constant + (((1.0 + dots) / 2.0) ** self.power) @ self.weights

    def image(self, width=512, height=256):
        """An equirect float image of the same radiance, for PRT's Image source."""
        import sys

        from installed import MODULE
        envmap = sys.modules[MODULE].prt.envmap
        u = (np.arange(width) + 0.5) / width
        v = (np.arange(height) + 0.5) / height
        uu, vv = np.meshgrid(u, v)
        rad = self.radiance(envmap.uv_to_direction(uu.ravel(), vv.ravel())).reshape(height, width)
        pixels = np.ones((height, width, 4), dtype=np.float32)
        pixels[:, :, :3] = rad[:, :, None]
        image = bpy.data.images.new("BandLimited", width, height, float_buffer=True)
        image.pixels.foreach_set(pixels.ravel())
        return image

    def world(self, scene):
        """The same radiance as a Cycles World built from math nodes on the view
        direction (Texture Coordinate > Generated)."""
        world = bpy.data.worlds.new("BandLimited")
        scene.world = world
        _use_nodes(world)
        tree = world.node_tree
        nodes, links = tree.nodes, tree.links
        coords = nodes.new("ShaderNodeTexCoord")
        total = nodes.new("ShaderNodeValue")
        total.outputs[0].default_value = self.constant
        acc = total.outputs[0]
        for w, d in zip(self.weights, self.directions, strict=True):
            dot = nodes.new("ShaderNodeVectorMath")
            dot.operation = "DOT_PRODUCT"
            links.new(coords.outputs["Generated"], dot.inputs[0])
            dot.inputs[1].default_value = tuple(d)
            half = nodes.new("ShaderNodeMath")
            half.operation = "MULTIPLY_ADD"
            links.new(dot.outputs["Value"], half.inputs[0])
            half.inputs[1].default_value = 0.5
            half.inputs[2].default_value = 0.5
            power = nodes.new("ShaderNodeMath")
            power.operation = "POWER"
            links.new(half.outputs[0], power.inputs[0])
            power.inputs[1].default_value = self.power
            add = nodes.new("ShaderNodeMath")
            add.operation = "MULTIPLY_ADD"
            links.new(power.outputs[0], add.inputs[0])
            add.inputs[1].default_value = w
            links.new(acc, add.inputs[2])
            acc = add.outputs[0]
        links.new(acc, nodes["Background"].inputs["Color"])
        return world


def suzanne(levels=1, rotation=(0.0, 0.0, 0.0), albedo=1.0):
    bpy.ops.mesh.primitive_monkey_add(rotation=rotation)
    obj = bpy.context.active_object
    if levels:
        mod = obj.modifiers.new("Subdivision", "SUBSURF")
        mod.levels = mod.render_levels = levels
        bpy.ops.object.modifier_apply(modifier=mod.name)
    obj.data.shade_smooth()
    white_diffuse(obj, (albedo, albedo, albedo))
    return obj


def unshadowed(obj, world_directions) -> np.ndarray:
    """(V,) bool: the vertices that no part of ``obj`` hides from any of the directional
    lights (unit directions toward them, world space), by Blender's own BVH tree
    (mathutils), independent of PRT's Embree scene. A vertex facing away from a light is
    not hidden from it (it gets none of it anyway). Rays in the object's space, from each
    vertex pushed 1e-4 of the object's size along its normal."""
    from mathutils import Vector
    from mathutils.bvhtree import BVHTree
    tree = BVHTree.FromObject(obj, bpy.context.evaluated_depsgraph_get())
    rotation = np.array(obj.matrix_world.to_3x3().normalized())
    size = max(obj.dimensions) / max(obj.scale)
    clear = np.ones(len(obj.data.vertices), dtype=bool)
    for d in world_directions:
        local = Vector(rotation.T @ np.asarray(d, dtype=np.float64))
        for v in obj.data.vertices:
            if v.normal.dot(local) > 0.0 and tree.ray_cast(v.co + 1e-4 * size * v.normal, local)[0] is not None:
                clear[v.index] = False
    return clear


def image(name, width, height, rgb, float_buffer=False, colorspace="sRGB"):
    image = bpy.data.images.new(name, width, height, float_buffer=float_buffer)
    image.colorspace_settings.name = colorspace  # first: changing it regenerates a generated image's pixels
    rgba = np.ones((height, width, 4), dtype=np.float32)
    rgba[:, :, :3] = rgb
    image.pixels.foreach_set(rgba.ravel())
    return image


def smooth_rgb(width=128, height=128):
    """A smooth colour field in [0.1, 0.9]: low frequency, so averaging around a vertex
    and Cycles' point sample agree closely."""
    v, u = np.meshgrid((np.arange(height) + 0.5) / height, (np.arange(width) + 0.5) / width, indexing="ij")
    return np.stack([0.5 + 0.4 * np.sin(2 * np.pi * u), 0.5 + 0.4 * np.cos(2 * np.pi * v),
                     0.5 + 0.4 * np.sin(2 * np.pi * (u + v))], axis=-1)


def cycles_image_bake(scene, obj, size, samples=256, uv_map=None, kind="DIFFUSE", color_only=False,
                      direct_only=False):
    """(size, size, 3) float64 outgoing radiance of ``obj``'s texels in its active UV map
    (or ``uv_map``), rows from the bottom: Cycles' DIFFUSE image bake (direct + indirect
    + colour, margin 0), the reference a texel bake is held to; ``color_only``: the
    albedo (the COLOR pass alone); ``direct_only``: no bounces; or another ``kind`` (EMIT: what its material emits)."""
    image = bpy.data.images.new(f"Cycles {obj.name}", size, size, float_buffer=True)
    tree = obj.material_slots[0].material.node_tree
    node = tree.nodes.new("ShaderNodeTexImage")
    node.image = image
    tree.nodes.active = node
    if uv_map is not None:
        obj.data.uv_layers.active = obj.data.uv_layers[uv_map]
    scene.render.engine = "CYCLES"
    scene.cycles.device = "CPU"
    scene.cycles.samples = samples
    scene.cycles.use_adaptive_sampling = False
    bake = scene.render.bake
    bake.target, bake.margin = "IMAGE_TEXTURES", 0
    bake.use_pass_direct = not color_only
    bake.use_pass_indirect = not (color_only or direct_only)
    bake.use_pass_color = True
    select_only(obj)
    assert bpy.ops.object.bake(type=kind) == {"FINISHED"}
    tree.nodes.remove(node)
    pixels = np.empty(size * size * 4, np.float32)
    image.pixels.foreach_get(pixels)
    bpy.data.images.remove(image)
    return pixels.reshape(size, size, 4)[:, :, :3].astype(np.float64)


def image_rgb(image) -> np.ndarray:
    """(height, width, 3) float64 RGB of an image's pixels, rows from the bottom."""
    width, height = image.size
    pixels = np.empty(width * height * 4, np.float32)
    image.pixels.foreach_get(pixels)
    return pixels.reshape(height, width, 4)[:, :, :3].astype(np.float64)


def cube_on_floor(scene, hdri, lightmap_resolution):
    """Issue 18's scene: a unit cube standing on a 4 x 4 floor of 4 vertices (its UV map
    the whole square), both grey 0.8 Lambertian, under ``hdri``; the cube gets a Lightmap
    UV map laid out for ``lightmap_resolution``. Floor and cube are selected."""
    world_with_hdri(scene, hdri)
    bpy.ops.mesh.primitive_plane_add(size=4.0)
    floor = bpy.context.active_object
    white_diffuse(floor, (0.8, 0.8, 0.8))
    bpy.ops.mesh.primitive_cube_add(size=1.0, location=(0.0, 0.0, 0.5))
    cube = bpy.context.active_object
    white_diffuse(cube, (0.8, 0.8, 0.8))
    select_only(cube)
    assert bpy.ops.prt.lightmap_uv(resolution=lightmap_resolution) == {"FINISHED"}
    select_only(floor, cube)
    return floor, cube


def outside_footprint(resolution):
    """(res, res) bool: the floor's texels of ``cube_on_floor`` outside the cube's
    footprint and its rim texels."""
    centre = (np.arange(resolution) + 0.5) / resolution * 4.0 - 2.0
    x, y = np.meshgrid(centre, centre)
    return np.maximum(np.abs(x), np.abs(y)) > 0.5 + 4.0 / resolution


def image_error(ours, cycles, mask) -> tuple[float, float]:
    """(median, p95) over ``mask`` of the per-texel error of ``ours`` against ``cycles``
    ((res, res, 3) each): the mean absolute RGB difference over Cycles' own radiance at
    that texel (relative per texel, so it is strict in the shadows)."""
    error = (np.abs(ours - cycles).mean(axis=2) / np.maximum(cycles.mean(axis=2), 1e-6))[mask]
    return float(np.median(error)), float(np.percentile(error, 95))


def sun_lamp(scene, direction, strength, color=(1.0, 1.0, 1.0), angle=0.0):
    """A Sun lamp whose light comes from ``direction`` (it shines along its -Z)."""
    from mathutils import Vector
    data = bpy.data.lights.new("Sun", "SUN")
    data.energy, data.color, data.angle = strength, color, angle
    lamp = bpy.data.objects.new("Sun", data)
    scene.collection.objects.link(lamp)
    lamp.rotation_mode = "QUATERNION"
    lamp.rotation_quaternion = Vector(direction).normalized().to_track_quat("Z", "Y")
    return lamp


def lamp(scene, kind, location, target=(0.0, 0.0, 0.0), **settings):
    """A Point, Spot or Area lamp (``kind``) at ``location`` aimed (its -Z) at ``target``,
    its Light's ``settings`` set by name."""
    from mathutils import Vector
    data = bpy.data.lights.new(kind.title(), kind)
    for name, value in settings.items():
        setattr(data, name, value)
    obj = bpy.data.objects.new(kind.title(), data)
    scene.collection.objects.link(obj)
    obj.location = location
    obj.rotation_mode = "QUATERNION"
    obj.rotation_quaternion = (Vector(location) - Vector(target)).normalized().to_track_quat("Z", "Y")
    bpy.context.view_layer.update()
    return obj


# ------------------------------------------------------------------- shape keys

def fold_grid(degrees, name="Grid", size=41, keys=("Fold",)):
    """A ``size`` x ``size`` grid 2 m wide, grey; key 'Fold' folds its half x > 0 up about
    the y axis by ``degrees`` (value 0: flat); a second key 'Left' folds the half x < 0."""
    bpy.ops.mesh.primitive_grid_add(x_subdivisions=size - 1, y_subdivisions=size - 1, size=2.0)
    obj = bpy.context.object
    obj.name = name
    obj.data.shade_smooth()  # one normal per vertex at every shape (folded flat faces: test_hard_edges_shapes)
    white_diffuse(obj, (0.8, 0.8, 0.8))
    obj.shape_key_add(name="Basis")
    flat = positions(obj.data).astype(np.float64)
    angle = np.radians(degrees)
    made = []
    for key_name, side in zip(keys, (1.0, -1.0), strict=False):
        key = obj.shape_key_add(name=key_name)
        co = flat.copy()
        half = co[:, 0] * side > 1e-6
        x = co[half, 0]
        co[half, 0], co[half, 2] = x * np.cos(angle), np.abs(x) * np.sin(angle)
        key.data.foreach_set("co", co.astype(np.float32).ravel())
        key.value = 0.0
        made.append(key)
    return obj, made[0]


def baked_copy_at(obj, values, bake=None):
    """A copy of ``obj`` (its own mesh) with its keys at ``values`` (name -> value), baked
    alone as shown (``bake``: the bake's settings)."""
    twin = obj.copy()
    twin.data = obj.data.copy()
    twin.name = obj.name + " fresh"
    bpy.context.scene.collection.objects.link(twin)
    for name, value in values.items():
        twin.data.shape_keys.key_blocks[name].value = value
    select_only(twin)
    assert bpy.ops.prt.bake(**(bake or {"order": 4, "rays": 64}), shape_keys="SHOWN") == {"FINISHED"}
    twin.hide_render = True
    twin.hide_set(True)
    return twin


def relit(scene, obj):
    """``obj`` relit by the installed extension's live path after the view layer's
    update: (its colours, copied; the problems)."""
    bpy.context.view_layer.update()
    done, problems = sys.modules[MODULE].operators.live.relight.relight_objects(scene, [obj])
    assert done == [obj.name], problems
    return colors(obj.data).copy(), problems
