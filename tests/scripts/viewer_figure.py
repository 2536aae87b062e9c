"""docs/viewer.png: the demo's Suzanne in the browser viewer, beside Blender's render of
the same colours.

Left: demo.blend's ``PRT`` colours (the bake's relight, the bright lights' hard shadows
included) rendered by Cycles as an unlit emission through demo.py's camera, in the
Standard view transform, the HDRI itself behind. Right: demo.glb in the browser viewer
(viewer/, headless Chromium, tests/gltf/viewer.mjs) through the same camera: the transfer
relit in the page, the extracted lights drawn by three.js with shadow maps, the sky
reconstructed from the file's SH. Both at one display exposure, sRGB out of linear light.
Prints the median and 95th-percentile difference over the object's pixels.

    make viewer-figure        (runs `make demo` first when out/demo.* are missing)
    python tests/scripts/viewer_figure.py --demo out --output docs/viewer.png
"""

import argparse
import math
import pathlib
import sys
import tempfile

import bpy
import numpy as np
import viewer_driver
from mathutils import Vector

from prt.gltf import read_glb_json

import demo

WIDTH = 800


def parse_args(argv):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--demo", default="out", help="folder with demo.blend and demo.glb (make demo)")
    parser.add_argument("--output", default="docs/viewer.png")
    parser.add_argument("--samples", type=int, default=32)
    parser.add_argument("--exposure", type=float, default=0.0,
                        help="display exposure in stops for both, over the demo's own (Blender's view exposure, the "
                             "viewer's slider); make demo already chose one that keeps Suzanne below 1")
    return parser.parse_args(argv)


def blender_render(blend, path, background, samples, exposure):
    """Cycles through demo.py's camera, Standard view, into ``path``, then the same
    without Suzanne into ``background``; returns the camera's glTF pose."""
    bpy.ops.wm.open_mainfile(filepath=str(blend))
    scene = bpy.context.scene
    scene.view_settings.exposure = exposure
    demo.render(scene, path, samples, WIDTH, view_transform="Standard")
    bpy.data.objects["Suzanne"].hide_render = True
    scene.render.filepath = str(background)
    bpy.ops.render.render(write_still=True)
    cam = scene.camera
    # Blender (x, y, z) is glTF (x, z, -y); the camera looks along its -Z.
    x, y, z = cam.location
    forward = cam.matrix_world.to_3x3() @ Vector((0.0, 0.0, -1.0))
    tx, ty, tz = cam.location + 6.0 * forward
    aspect = scene.render.resolution_y / scene.render.resolution_x
    fov = math.degrees(2.0 * math.atan(math.tan(cam.data.angle_x / 2.0) * aspect))  # vertical, as three.js takes it
    return {"position": [x, z, -y], "target": [tx, tz, -ty], "fov": fov}, scene.render.resolution_y


def viewer_screenshot(glb, camera, height, exposure, path, folder):
    """The page's file exposure is the bake's (the colours in demo.blend are after it):
    ``exposure`` is added to it, as Blender's view exposure is."""
    nodes = read_glb_json(str(glb))["nodes"]
    prt_exposure = next(n["extras"]["prt"]["exposure"] for n in nodes if "prt" in n.get("extras", {}))
    job = {"loads": [{"file": str(glb), "angles": [], "camera": camera, "viewport": {"width": WIDTH, "height": height},
                      "exposure": prt_exposure + exposure, "backdrop": "sky",  # the file's SH sky, windowed
                      "hidePanel": True, "screenshot": str(path)}]}
    (load,) = viewer_driver.run(job, folder)["loads"]
    if "error" in load or load["errors"]:
        raise SystemExit(f"the viewer failed on {glb}: {load.get('error')} {load['errors']}")
    return load


def compose(blender_png, viewer_png, background_png, output):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib import image as mpimg
    left, right = (mpimg.imread(str(p))[:, :, :3] for p in (blender_png, viewer_png))
    background = mpimg.imread(str(background_png))[:, :, :3]
    mask = np.abs(left - background).max(axis=2) > 2.0 / 255.0  # the object's pixels in Blender's render
    gap = np.abs(left - right).max(axis=2)[mask] * 255.0
    fig, axes = plt.subplots(1, 2, figsize=(12.8, 5.2), dpi=100, facecolor="#202124")
    titles = ("Blender: the baked PRT colours (Cycles, emission, Standard view)",
              "Browser viewer: demo.glb relit in the page (three.js, sRGB)")
    for ax, image, title in zip(axes, (left, right), titles, strict=True):
        ax.imshow(image)
        ax.set_title(title, color="#e8eaed", fontsize=11)
        ax.axis("off")
    fig.text(0.5, 0.03, f"over Suzanne's pixels, |Blender - viewer|: median {np.median(gap):.1f}/255, "
             f"95th percentile {np.percentile(gap, 95):.1f}/255 (the sky differs by design: SH vs the HDRI)",
             ha="center", color="#9aa0a6", fontsize=10)
    fig.tight_layout(rect=(0, 0.05, 1, 0.97))
    fig.savefig(output, facecolor=fig.get_facecolor())
    return float(np.median(gap)), float(np.percentile(gap, 95))


def main(argv=None):
    args = parse_args(argv)
    folder = pathlib.Path(args.demo).resolve()
    output = pathlib.Path(args.output).resolve()
    for name in ("demo.blend", "demo.glb"):
        if not (folder / name).is_file():
            raise SystemExit(f"{folder / name} is missing: run `make demo` first")
    with tempfile.TemporaryDirectory() as tmp:
        tmp = pathlib.Path(tmp)
        camera, height = blender_render(folder / "demo.blend", tmp / "blender.png", tmp / "background.png",
                                        args.samples, args.exposure)
        viewer_screenshot(folder / "demo.glb", camera, height, args.exposure, tmp / "viewer.png", tmp)
        median, p95 = compose(tmp / "blender.png", tmp / "viewer.png", tmp / "background.png", output)
    print(f"wrote {output}: over the object, median {median:.1f}/255, p95 {p95:.1f}/255 apart")
    return 0


if __name__ == "__main__":
    code = main(sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else None)
    demo.exit_module_safely(code)
