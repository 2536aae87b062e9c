"""The World as Cycles shades it for the rays that light the scene, whatever its nodes:
rendered in a separate Blender to an equirectangular image (``world_render_job``).

Why a separate process: Cycles cannot render from inside a depsgraph handler, and a
render here would replace the user's Render Result; the job has its own data and
undo, and the World reaches it through a .blend of the World alone (its images and node
groups with it, paths made absolute). Why a camera at all: Cycles' ENVIRONMENT bake and
an equirectangular camera both start camera rays, so the job gives every Light Path
output the value a diffuse ray has before it renders (``world_render_job.DIFFUSE_RAY``).
"""

import os
import subprocess
import sys
import tempfile
import time

import bpy
import numpy as np

JOB = os.path.join(os.path.dirname(os.path.abspath(__file__)), "world_render_job.py")
TIMEOUT = 600.0  # seconds a World's render may take before it is given up


class WorldRenderError(RuntimeError):
    """The World could not be rendered: what went wrong, in words."""


def command() -> list:
    """How to start a Blender that runs a script: Blender's own binary in the background
    (a UI or ``blender -b`` session), or this Python (Blender as a module: it imports
    bpy)."""
    if bpy.app.binary_path:
        return [bpy.app.binary_path, "-b", "--factory-startup", "-noaudio", "--python-exit-code", "1", "-P", JOB]
    return [sys.executable, JOB]


def render(world, width: int, samples: int, frame: int) -> tuple[np.ndarray, float]:
    """((width / 2, width, 3) float32 radiance of ``world`` as diffuse rays see it,
    laid out as an Environment Texture's image, rows from the bottom; the seconds it
    took). WorldRenderError if the job fails."""
    started = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="prt-world-") as folder:
        blend, out = os.path.join(folder, "world.blend"), os.path.join(folder, "world.npy")
        bpy.data.libraries.write(blend, {world}, path_remap="ABSOLUTE", fake_user=True)
        args = command() + ["--", blend, world.name, out, str(int(width)), str(int(samples)), str(int(frame))]
        try:
            done = subprocess.run(args, capture_output=True, text=True, timeout=TIMEOUT, check=False)
        except (OSError, subprocess.TimeoutExpired) as err:
            raise WorldRenderError(f"World '{world.name}': its render did not run ({err})") from err
        if done.returncode != 0 or not os.path.exists(out):
            tail = "; ".join((done.stderr or done.stdout).strip().splitlines()[-3:])
            raise WorldRenderError(f"World '{world.name}': its render failed ({tail})")
        pixels = np.load(out)
    return pixels, time.perf_counter() - started
