"""Run by ``world_render`` in a separate Blender (``blender -b -P`` or a Python with the
bpy module): render one World, in parts, as the rays a spec names see it, to
equirectangular float images, and save them as an ``.npz`` file. Nothing of the user's
session is touched: this process has its own data, Render Result and undo.

    <python or blender -b -P> world_render_job.py -- <world.blend> <world name> <out.npz>
        <width> <samples> <spec.json>

The World is read from the .blend its caller wrote. The spec (``world_parts.Split.spec``
and ``world_render.job_spec``) says which rays see it (``"rays"``: DIFFUSE, the light
of the scene; GLOSSY, what glossy reflections see; or CAMERA, the backdrop), whether
Cycles' OSL is on, and which parts to render: each a copy of the World, its turned
nodes at rest, either one leaf shader alone or the World with the turning leaves cut
out. For DIFFUSE and GLOSSY, every Light Path output is replaced by a constant, the
value such a ray leaving a surface has (``DIFFUSE_RAY``, ``GLOSSY_RAY``), so the
camera's rays see what those rays see.
The .npz holds ``pixels`` (parts, height, width, 3) and ``spots`` (n, 5): each bright
spot's part, unit direction and measured angular diameter (radians). The camera is an
equirectangular panorama at the origin, turned so its image is laid out as an
Environment Texture's (``prt.envmap``: u = 0.5 - atan2(y, x) / 2 pi, row 0 at the bottom).
"""

import math
import sys

import bpy
import numpy as np

# Light Path outputs as Cycles sets them for a diffuse ray off a surface hit by a camera ray.
DIFFUSE_RAY = {"Is Camera Ray": 0.0, "Is Shadow Ray": 0.0, "Is Diffuse Ray": 1.0, "Is Glossy Ray": 0.0,
               "Is Singular Ray": 0.0, "Is Reflection Ray": 1.0, "Is Transmission Ray": 0.0,
               "Is Volume Scatter Ray": 0.0, "Ray Length": 1.0e10, "Ray Depth": 1.0, "Diffuse Depth": 1.0,
               "Glossy Depth": 0.0, "Transparent Depth": 0.0, "Transmission Depth": 0.0, "Portal Depth": 0.0}
# ... and for a glossy reflection ray (what a later glossy capability lights by).
GLOSSY_RAY = {**DIFFUSE_RAY, "Is Diffuse Ray": 0.0, "Is Glossy Ray": 1.0, "Diffuse Depth": 0.0, "Glossy Depth": 1.0}
RAY_VALUES = {"DIFFUSE": DIFFUSE_RAY, "GLOSSY": GLOSSY_RAY}  # CAMERA: the panorama's own camera rays


def as_rays(tree, values: dict) -> int:
    """Replace every link out of a Light Path node in ``tree`` (and the node groups it
    uses) by a Value node holding that output's value in ``values``; the links replaced."""
    replaced = 0
    for node in list(tree.nodes):
        if node.bl_idname == "ShaderNodeGroup" and node.node_tree is not None:
            replaced += as_rays(node.node_tree, values)
        if node.bl_idname != "ShaderNodeLightPath":
            continue
        for output in node.outputs:
            for link in list(output.links):
                value = tree.nodes.new("ShaderNodeValue")
                value.outputs[0].default_value = values.get(output.name, 0.0)
                target = link.to_socket
                tree.links.remove(link)
                tree.links.new(value.outputs[0], target)
                replaced += 1
    return replaced


HOT = 100.0  # a pixel this many times the mean is part of a light smaller than a pixel, maybe
MAX_HOT_PIXELS = 64  # a bright spot of more pixels is resolved by the panorama itself
MAX_SPOTS = 4
ZOOM_SIZE = 64  # pixels a side of the close-up render of each bright spot


def render(world, width: int, samples: int, osl: bool = False) -> tuple[np.ndarray, list]:
    """((width / 2, width, 3) float32 radiance of ``world``, rows from the bottom; its
    bright spots (direction, angular diameter)). Each bright spot (a sun disc smaller
    than a pixel, which a pixel's few samples hit or miss) is given the power a close-up
    render of it measures (``_mend_spots``)."""
    scene = bpy.data.scenes.new("PRT World")
    scene.world = world
    camera = bpy.data.cameras.new("PRT camera")
    obj = bpy.data.objects.new("PRT camera", camera)
    scene.collection.objects.link(obj)
    scene.camera = obj
    _settings(scene, samples)
    scene.cycles.shading_system = bool(osl)
    pixels = _panorama(scene, camera, obj, width)
    spots = _mend_spots(scene, camera, obj, pixels)
    bpy.data.scenes.remove(scene)
    return pixels, spots


def part_world(world, spec: dict, part: dict):
    """A copy of ``world`` as ``part`` of ``spec`` renders it: its rests at zero, and
    either its leaf alone into the World Output or the spec's cuts removed."""
    copy = world.copy()
    if hasattr(copy, "cycles_visibility"):
        copy.cycles_visibility.camera = True  # the panorama's camera rays must see it, whatever the scene's may
    tree = copy.node_tree
    if tree is None:
        return copy
    for name, what in part["rests"]:
        node = tree.nodes[name]
        if what == "SUN_ROTATION":
            node.sun_rotation = 0.0
        elif what == "ROTATION":
            node.inputs["Rotation"].default_value = (0.0, 0.0, 0.0)
        else:
            raise ValueError(f"unknown rest {what!r} of node '{name}'")
    if part["leaf"] is not None:
        name, identifier = part["leaf"]
        source = next(s for s in tree.nodes[name].outputs if s.identifier == identifier)
        tree.links.new(source, tree.nodes[spec["output"]].inputs["Surface"])
    else:
        cuts = {tuple(cut) for cut in spec["cuts"]}
        for link in list(tree.links):
            if (link.to_node.name, link.to_socket.identifier) in cuts:
                tree.links.remove(link)
    if spec["rays"] in RAY_VALUES:
        as_rays(tree, RAY_VALUES[spec["rays"]])
    return copy


def _panorama(scene, camera, obj, width: int) -> np.ndarray:
    camera.type = "PANO"
    if hasattr(camera, "panorama_type"):
        camera.panorama_type = "EQUIRECTANGULAR"
    else:  # Blender before 4.2 kept the panorama settings in Cycles'
        camera.cycles.panorama_type = "EQUIRECTANGULAR"
    obj.rotation_mode = "XYZ"
    obj.rotation_euler = (math.pi / 2.0, 0.0, -math.pi / 2.0)
    return _shot(scene, width, width // 2)


def _mend_spots(scene, camera, obj, pixels: np.ndarray) -> list:
    """For each of up to ``MAX_SPOTS`` bright spots of the panorama (the brightest first):
    a close-up render about it, and the spot's pixels scaled so the panorama holds the
    power the close-up measures over the same directions. A spot takes every bright
    pixel its close-up would see, so no close-up's edge cuts through another spot. In
    place; the spots' (unit direction, angular diameter in radians) as the close-ups
    measure them."""
    height, width = pixels.shape[:2]
    luminance = pixels.mean(axis=2)
    hot = np.flatnonzero(luminance.ravel() > HOT * max(float(luminance.mean()), 1e-12))
    if hot.size == 0 or hot.size > MAX_SPOTS * MAX_HOT_PIXELS:
        return []
    rows, columns = np.divmod(hot, width)
    directions = _equirect_directions(rows, columns, width, height)
    step = 2.0 * math.pi / width
    spots = _spots(directions, luminance.ravel()[hot], step)
    spots.sort(key=lambda spot: -float(luminance.ravel()[hot[spot]].sum()))
    return [_mend_spot(scene, camera, obj, pixels, rows[spot], columns[spot], directions[spot], step)
            for spot in spots[:MAX_SPOTS] if spot.size <= MAX_HOT_PIXELS]


def _spots(directions: np.ndarray, weights: np.ndarray, step: float) -> list:
    """The bright pixels (unit ``directions``, ``weights``) in spots: pixels within three
    pixels of each other join, and so does every pixel within a spot's close-up view
    (``_view``), until none joins."""
    group = np.arange(len(directions))
    near = directions @ directions.T > math.cos(3.0 * step)
    while True:
        for i, j in zip(*np.nonzero(near), strict=True):
            group[group == group[j]] = group[i]
        joined = False
        for g in np.unique(group):
            members = group == g
            centre, half = _view(directions[members], weights[members], step)
            seen = (directions @ centre > math.cos(half * math.sqrt(2.0) + step)) & ~members
            if seen.any():
                near[np.flatnonzero(members)[0], np.flatnonzero(seen)] = True
                joined = True
        if not joined:
            return [np.flatnonzero(group == g) for g in np.unique(group)]


def _view(directions: np.ndarray, weights: np.ndarray, step: float) -> tuple:
    """(centre, half angle) of a spot's close-up: about its weighted centre, its pixels
    and a margin of two and a half pixels."""
    centre = (directions * weights[:, None]).sum(axis=0)
    centre /= np.linalg.norm(centre)
    spread = float(np.arccos(np.clip(directions @ centre, -1.0, 1.0)).max())
    return centre, spread + 2.5 * step


def _mend_spot(scene, camera, obj, pixels, rows, columns, directions, step) -> tuple:
    height, width = pixels.shape[:2]
    centre, half = _view(directions, pixels[rows, columns].mean(axis=1), step)
    camera.type = "PERSP"
    camera.sensor_fit = "HORIZONTAL"
    camera.angle = 2.0 * half
    from mathutils import Vector
    obj.rotation_mode = "QUATERNION"
    obj.rotation_quaternion = Vector(centre.tolist()).to_track_quat("-Z", "Y")
    close = _shot(scene, ZOOM_SIZE, ZOOM_SIZE).astype(np.float64)
    basis = np.array(obj.rotation_quaternion.to_matrix(), dtype=np.float64)  # columns: camera x, y, z in the world
    tan = math.tan(half)
    t = ((np.arange(ZOOM_SIZE) + 0.5) / ZOOM_SIZE * 2.0 - 1.0) * tan
    x, y = np.meshgrid(t, t)  # rows from the bottom: y up
    cos = 1.0 / np.sqrt(1.0 + x * x + y * y)
    solid = (2.0 * tan / ZOOM_SIZE) ** 2 * cos ** 3
    power = (close * solid[:, :, None]).reshape(-1, 3).sum(axis=0)
    # The panorama's pixels whose centres the close-up sees, and their power.
    band = (np.abs(_equirect_rows(height) - math.asin(float(np.clip(centre[2], -1, 1)))) < half * 1.5 + step)
    band_rows = np.flatnonzero(band)
    grid_r, grid_c = np.meshgrid(band_rows, np.arange(width), indexing="ij")
    seen = _equirect_directions(grid_r.ravel(), grid_c.ravel(), width, height) @ basis
    inside = (seen[:, 2] < 0.0) & (np.abs(seen[:, 0]) < -seen[:, 2] * tan) & (np.abs(seen[:, 1]) < -seen[:, 2] * tan)
    in_r, in_c = grid_r.ravel()[inside], grid_c.ravel()[inside]
    areas = _pixel_solid_angles(height, width)
    held = (pixels[in_r, in_c].astype(np.float64) * areas[in_r, None]).sum(axis=0)
    spot_power = (pixels[rows, columns].astype(np.float64) * areas[rows, None]).sum(axis=0)
    wanted = spot_power + (power - held)  # the rest of the close-up's view is the panorama's own
    scale = np.where(spot_power > 0.0, np.maximum(wanted, 0.0) / np.where(spot_power > 0.0, spot_power, 1.0), 1.0)
    pixels[rows, columns] = (pixels[rows, columns] * scale[None, :]).astype(np.float32)
    return _measured(close.mean(axis=2), x, y, solid, basis)


def _measured(luminance, x, y, solid, basis) -> tuple:
    """(unit direction, angular diameter) of the bright spot a close-up shows: its
    centroid, and the diameter of the uniform disc of the same RMS spread (the meaning of
    ``prt.lights.Light.angle`` and a Sun lamp's angle), over the pixels above a hundredth
    of the brightest, the close-up's dimmest pixel taken as the sky behind."""
    above = luminance - luminance.min()
    weight = np.where(above > 0.01 * above.max(), above, 0.0) * solid
    if not weight.sum() > 0.0:
        return basis @ np.array([0.0, 0.0, -1.0]), 0.0
    local = np.stack([x, y, -np.ones_like(x)], axis=-1)
    local /= np.linalg.norm(local, axis=-1, keepdims=True)
    centre = (local * weight[:, :, None]).reshape(-1, 3).sum(axis=0)
    centre /= np.linalg.norm(centre)
    angles = np.arccos(np.clip(local @ centre, -1.0, 1.0))
    spread = math.sqrt(float((weight * angles ** 2).sum() / weight.sum()))
    return basis @ centre, 2.0 * math.sqrt(2.0) * spread


def _equirect_rows(height: int) -> np.ndarray:
    """The elevation (radians) of each panorama row's centre, rows from the bottom."""
    return ((np.arange(height) + 0.5) / height - 0.5) * math.pi


def _equirect_directions(rows, columns, width: int, height: int) -> np.ndarray:
    """Unit world directions of panorama pixels' centres (``prt.envmap``'s layout:
    u = 0.5 - atan2(y, x) / 2 pi, v = 0.5 + asin(z) / pi)."""
    phi = (0.5 - (np.asarray(columns) + 0.5) / width) * 2.0 * math.pi
    z = np.sin(((np.asarray(rows) + 0.5) / height - 0.5) * math.pi)
    r = np.sqrt(np.maximum(0.0, 1.0 - z * z))
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=-1)


def _pixel_solid_angles(height: int, width: int) -> np.ndarray:
    """(height,) the solid angle of a pixel of each panorama row."""
    edges = np.cos(math.pi * np.arange(height + 1) / height)
    return (2.0 * math.pi / width) * (edges[:-1] - edges[1:])[::-1]


def _settings(scene, samples: int) -> None:
    scene.render.engine = "CYCLES"
    cycles = scene.cycles
    cycles.device, cycles.samples, cycles.use_adaptive_sampling, cycles.use_denoising = "CPU", samples, False, False
    scene.render.resolution_percentage = 100
    scene.render.film_transparent = False
    scene.render.filter_size = 0.01  # each pixel its own directions: no blur across pixels
    scene.view_settings.view_transform = "Standard"
    scene.view_settings.look = "None"
    scene.view_settings.exposure, scene.view_settings.gamma = 0.0, 1.0
    scene.display_settings.display_device = "sRGB"
    settings = scene.render.image_settings
    settings.file_format, settings.color_depth = "OPEN_EXR", "32"


def _shot(scene, width: int, height: int) -> np.ndarray:
    """(height, width, 3) float32 of the scene's camera, rows from the bottom."""
    scene.render.resolution_x, scene.render.resolution_y = width, height
    path = sys.argv[sys.argv.index("--") + 3] + f".{width}x{height}.exr"
    scene.render.filepath = path
    bpy.ops.render.render(write_still=True, scene=scene.name)
    image = bpy.data.images.load(path)
    image.colorspace_settings.name = "Non-Color"
    pixels = np.empty(len(image.pixels), dtype=np.float32)
    image.pixels.foreach_get(pixels)
    bpy.data.images.remove(image)
    return pixels.reshape(height, width, 4)[:, :, :3].copy()


def main(argv) -> None:
    import json

    source, name, out, width, samples, spec_path = argv
    with open(spec_path, encoding="utf-8") as file:
        spec = json.load(file)
    with bpy.data.libraries.load(source) as (data_from, data_to):
        data_to.worlds = [name]
    world = data_to.worlds[0]
    for animated in [world, *bpy.data.node_groups] + ([world.node_tree] if world.node_tree is not None else []):
        animated.animation_data_clear()  # the values written are the caller's, as animated at its frame
    shots, spots = [], []
    for index, part in enumerate(spec["parts"]):
        pixels, found = render(part_world(world, spec, part), int(width), int(samples), spec.get("osl", False))
        shots.append(pixels)
        spots += [(index, *direction, angle) for direction, angle in found]
    np.savez(out, pixels=np.stack(shots), spots=np.array(spots, dtype=np.float64).reshape(-1, 5))


if __name__ == "__main__":
    main(sys.argv[sys.argv.index("--") + 1:])
