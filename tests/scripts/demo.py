"""The main job: a headless PRT bake of Suzanne under a bundled HDRI.

Writes ``<output>/demo.blend`` (the baked scene), ``demo.glb`` (``bpy.ops.prt.export_gltf``:
the relit colours as COLOR_0, the transfer as _PRT attributes) and ``demo.png`` (a Cycles
render of the baked colours),
and prints what it did with timings. Runs either way pipelines call Blender:

    python tests/scripts/demo.py --output out              # Blender as a module (bpy)
    blender -b --factory-startup --python-exit-code 1 -P tests/scripts/demo.py -- --output out
"""

import argparse
import importlib.util
import math
import os
import pathlib
import sys
import time

import bpy
import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[2]


def parse_args(argv=None):
    argv = sys.argv[sys.argv.index("--") + 1:] if argv is None and "--" in sys.argv else argv
    if argv is None:
        argv = sys.argv[1:]
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--output", default="out", help="folder for demo.blend, demo.glb, demo.png")
    p.add_argument("--hdri", default="forest",
                   help="bundled HDRI: city, courtyard, forest, interior, night, studio, sunrise, sunset")
    p.add_argument("--order", type=int, default=5, help="SH bands to bake")
    p.add_argument("--rays", type=int, default=256, help="rays per vertex")
    p.add_argument("--bounces", type=int, default=2, help="most interreflection bounces (AUTO decides)")
    p.add_argument("--subdivisions", type=int, default=2, help="subdivision levels applied to Suzanne")
    p.add_argument("--samples", type=int, default=16, help="Cycles samples for demo.png")
    p.add_argument("--resolution", type=int, default=640, help="width of demo.png in pixels")
    p.add_argument("--exposure", type=float, default=None,
                   help="PRT exposure in stops (default: chosen from the baked colours, see choose_exposure)")
    return p.parse_args(argv)


class Steps:
    """Prints each step with its wall time."""

    def __init__(self):
        self.start = time.perf_counter()

    def run(self, label, fn, *args, **kwargs):
        t = time.perf_counter()
        result = fn(*args, **kwargs)
        print(f"  {label:<44} {time.perf_counter() - t:7.2f} s", flush=True)
        return result

    def total(self):
        return time.perf_counter() - self.start


def load_checkout(name: str = "prt_bake"):
    """This checkout as the add-on package ``name`` (what an installed extension imports
    as ``bl_ext.<repo>.prt_bake``), whatever the checkout's folder is called. Here, in
    the script itself, so that ``blender -P`` (which puts no folder of the script's on
    ``sys.path``) runs it as it is."""
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, ROOT / "__init__.py", submodule_search_locations=[str(ROOT)])
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


def ensure_addon():
    """The add-on registered: the one already enabled, else this checkout's."""
    if not hasattr(bpy.types.Scene, "prt"):
        load_checkout().register()


def make_suzanne(levels):
    bpy.ops.mesh.primitive_monkey_add()
    obj = bpy.context.active_object
    if levels > 0:
        mod = obj.modifiers.new("Subdivision", "SUBSURF")
        mod.levels = mod.render_levels = levels
        bpy.ops.object.modifier_apply(modifier=mod.name)
    obj.data.shade_smooth()
    return obj


def make_world(scene, hdri):
    path = os.path.join(bpy.utils.system_resource("DATAFILES"), "studiolights", "world", hdri + ".exr")
    if not os.path.isfile(path):
        raise SystemExit(f"No bundled HDRI '{hdri}' (looked for {path})")
    world = bpy.data.worlds.new(f"PRT demo: {hdri}")
    scene.world = world
    world.use_nodes = True
    tree = world.node_tree
    env = tree.nodes.new("ShaderNodeTexEnvironment")
    env.image = bpy.data.images.load(path)
    tree.links.new(env.outputs["Color"], tree.nodes["Background"].inputs["Color"])


def bake(order, rays, bounces):
    result = bpy.ops.prt.bake(order=order, rays=rays, bounces=bounces)
    if result != {"FINISHED"}:
        raise SystemExit(f"bake failed: {result}")


def choose_exposure(obj, brightest=99.0, at=0.9) -> float:
    """Stops that put the ``brightest`` percentile of the baked colours' largest channel
    at ``at``: under forest.exr at exposure 0 Suzanne's head is above 1 nearly
    everywhere, so the picture (AgX) shows it near white and the export clamps a quarter
    of its colours; this keeps the shadows' and bounces' spread in both, and clamps at
    most the brightest 1 %. Rounded to a hundredth of a stop."""
    data = obj.data.attributes["PRT"].data
    rgba = np.empty(len(data) * 4, dtype=np.float32)
    data.foreach_get("color", rgba)
    top = float(np.percentile(rgba.reshape(-1, 4)[:, :3].max(axis=1), brightest))
    return round(float(np.log2(at / top)), 2) if top > 0.0 else 0.0


def emission_from_colors(obj, attribute="PRT"):
    """Show the baked colours as they are: an unlit emission of the colour attribute."""
    mat = bpy.data.materials.new("PRT colours")
    mat.use_nodes = True
    nodes, links = mat.node_tree.nodes, mat.node_tree.links
    nodes.remove(nodes["Principled BSDF"])
    attr = nodes.new("ShaderNodeAttribute")
    attr.attribute_name = attribute
    emit = nodes.new("ShaderNodeEmission")
    links.new(attr.outputs["Color"], emit.inputs["Color"])
    links.new(emit.outputs["Emission"], nodes["Material Output"].inputs["Surface"])
    obj.data.materials.clear()
    obj.data.materials.append(mat)


def render(scene, path, samples, width, view_transform="Standard"):
    """Cycles, through demo.py's camera. Standard shows the linear colours as they are, as
    the .glb's COLOR_0 and the browser viewer show them (with the exposure ``main``
    chose, nothing of the head is above 1); AgX, Blender's default, would compress the
    head's bright half toward white and flatten the shadows PRT bakes."""
    cam_data = bpy.data.cameras.new("Camera")
    cam = bpy.data.objects.new("Camera", cam_data)
    scene.collection.objects.link(cam)
    cam.location = (0.0, -6.0, 0.1)
    cam.rotation_euler = (math.radians(90.0), 0.0, 0.0)
    scene.camera = cam
    scene.render.engine = "CYCLES"
    scene.cycles.device = "CPU"
    scene.cycles.samples = samples
    scene.cycles.use_denoising = False
    scene.render.resolution_x = width
    scene.render.resolution_y = width * 3 // 4
    scene.render.resolution_percentage = 100
    scene.view_settings.view_transform = view_transform
    scene.render.image_settings.file_format = "PNG"
    scene.render.filepath = str(path)
    bpy.ops.render.render(write_still=True)


def export_glb(path):
    """PRT Bake's glTF export: COLOR_0 the relit colours (clamped), plus the transfer and
    the light a runtime needs to relight them."""
    result = bpy.ops.prt.export_gltf(filepath=str(path), include_transfer=True)
    if result != {"FINISHED"}:
        raise SystemExit(f"glTF export failed: {result}")


def main(argv=None):
    args = parse_args(argv)
    out = pathlib.Path(args.output).resolve()
    out.mkdir(parents=True, exist_ok=True)
    steps = Steps()
    print(f"PRT Bake demo: Suzanne ({args.subdivisions} subdivisions) under {args.hdri}.exr, order {args.order}")
    bpy.ops.wm.read_factory_settings(use_empty=True)
    steps.run("enable the add-on (from this checkout)", ensure_addon)
    scene = bpy.context.scene
    obj = steps.run("make Suzanne", make_suzanne, args.subdivisions)
    steps.run(f"World: {args.hdri}.exr", make_world, scene, args.hdri)
    steps.run(f"bake PRT ({len(obj.data.vertices):,} vertices)", bake, args.order, args.rays, args.bounces)
    print(f"    {obj.data.prt.summary}")
    exposure = choose_exposure(obj) if args.exposure is None else args.exposure
    scene.prt.exposure = exposure  # relights the colours; the export takes the scene's exposure
    print(f"    exposure {exposure:+.2f} stops" + (" (the brightest 1 % of the colours at 0.9)" if args.exposure is None
                                                 else ""))
    emission_from_colors(obj)
    steps.run("save demo.blend", bpy.ops.wm.save_as_mainfile, filepath=str(out / "demo.blend"), check_existing=False)
    steps.run("export demo.glb", export_glb, out / "demo.glb")
    steps.run(f"render demo.png (Cycles, {args.samples} samples)", render, scene, out / "demo.png", args.samples,
              args.resolution)
    print(f"done in {steps.total():.2f} s: {out / 'demo.blend'}, {out / 'demo.glb'}, {out / 'demo.png'}")
    return 0


def exit_module_safely(code: int) -> None:
    """Blender 4.2 as a Python module crashes at process exit once the glTF exporter has
    run or any add-on property has an update callback (a SpaceType destructor calls into
    the finalised interpreter), and 4.5's can hang there; 5.0 and later exit cleanly. The
    work is done and flushed by then, so leave without running C++ static destructors.
    Blender itself (``blender -b -P``, where ``binary_path`` is set) exits normally."""
    if not bpy.app.binary_path and bpy.app.version < (5, 0, 0):
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    sys.exit(code)


if __name__ == "__main__":
    exit_module_safely(main())
