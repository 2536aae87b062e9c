"""Run by ``world_render`` in a separate Blender (``blender -b -P`` or a Python with the
bpy module): render one World as the diffuse rays see it, to an equirectangular float
image, and save its pixels as a ``.npy`` file. Nothing of the user's session is touched:
this process has its own data, Render Result and undo.

    <python or blender -b -P> world_render_job.py -- <world.blend> <world name> <out.npy>
        <width> <samples> <frame>

The World is read from the .blend its caller wrote; every Light Path output it uses is
replaced by a constant, the value a diffuse ray leaving a surface has (``DIFFUSE_RAY``),
so the camera's rays see what the rays that light the scene see. The camera is an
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


def as_diffuse_rays(tree) -> int:
    """Replace every link out of a Light Path node in ``tree`` (and the node groups it
    uses) by a Value node holding the diffuse ray's value; the links replaced."""
    replaced = 0
    for node in list(tree.nodes):
        if node.bl_idname == "ShaderNodeGroup" and node.node_tree is not None:
            replaced += as_diffuse_rays(node.node_tree)
        if node.bl_idname != "ShaderNodeLightPath":
            continue
        for output in node.outputs:
            for link in list(output.links):
                value = tree.nodes.new("ShaderNodeValue")
                value.outputs[0].default_value = DIFFUSE_RAY.get(output.name, 0.0)
                target = link.to_socket
                tree.links.remove(link)
                tree.links.new(value.outputs[0], target)
                replaced += 1
    return replaced


def render(world, width: int, samples: int, frame: int) -> np.ndarray:
    """(width / 2, width, 3) float32 radiance of ``world``, rows from the bottom."""
    scene = bpy.data.scenes.new("PRT World")
    scene.world = world
    scene.frame_set(frame)
    camera = bpy.data.cameras.new("PRT equirect")
    camera.type = "PANO"
    if hasattr(camera, "panorama_type"):
        camera.panorama_type = "EQUIRECTANGULAR"
    else:  # before Blender 4.? the panorama settings were Cycles'
        camera.cycles.panorama_type = "EQUIRECTANGULAR"
    obj = bpy.data.objects.new("PRT equirect", camera)
    scene.collection.objects.link(obj)
    obj.rotation_euler = (math.pi / 2.0, 0.0, -math.pi / 2.0)
    scene.camera = obj
    scene.render.engine = "CYCLES"
    cycles = scene.cycles
    cycles.device, cycles.samples, cycles.use_adaptive_sampling, cycles.use_denoising = "CPU", samples, False, False
    scene.render.resolution_x, scene.render.resolution_y = width, width // 2
    scene.render.resolution_percentage = 100
    scene.render.film_transparent = False
    scene.render.filter_size = 0.01  # each pixel its own directions: no blur across pixels
    scene.view_settings.view_transform = "Standard"
    scene.view_settings.look = "None"
    scene.view_settings.exposure, scene.view_settings.gamma = 0.0, 1.0
    scene.display_settings.display_device = "sRGB"
    settings = scene.render.image_settings
    settings.file_format, settings.color_depth = "OPEN_EXR", "32"
    path = sys.argv[sys.argv.index("--") + 3] + ".exr"
    scene.render.filepath = path
    bpy.ops.render.render(write_still=True, scene=scene.name)
    image = bpy.data.images.load(path)
    image.colorspace_settings.name = "Non-Color"
    pixels = np.empty(len(image.pixels), dtype=np.float32)
    image.pixels.foreach_get(pixels)
    return pixels.reshape(width // 2, width, 4)[:, :, :3]


def main(argv) -> None:
    source, name, out, width, samples, frame = argv
    with bpy.data.libraries.load(source) as (data_from, data_to):
        data_to.worlds = [name]
    world = data_to.worlds[0]
    if world.node_tree is not None:
        as_diffuse_rays(world.node_tree)
    np.save(out, render(world, int(width), int(samples), int(frame)))


if __name__ == "__main__":
    main(sys.argv[sys.argv.index("--") + 1:])
