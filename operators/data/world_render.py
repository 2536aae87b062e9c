"""The World as Cycles shades it for the rays that light the scene, whatever its nodes:
rendered in a separate Blender to an equirectangular image (``world_render_job``).

Why a separate process: Cycles cannot render from inside a depsgraph handler, and a
render here would replace the user's Render Result; the job has its own data and
undo, and the World reaches it through a .blend of the World alone (its images and node
groups with it, paths made absolute). Why a camera at all: Cycles' ENVIRONMENT bake and
an equirectangular camera both start camera rays, so the job gives every Light Path
output the value a diffuse ray has before it renders (``world_render_job.DIFFUSE_RAY``).
"""

import hashlib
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


class _Job:
    """One World's render running in its own process: ``finished()``, then ``result()``."""

    def __init__(self, world, width: int, samples: int):
        self.name, self.started = world.name, time.perf_counter()
        self.folder = tempfile.TemporaryDirectory(prefix="prt-world-")
        blend, self.out = os.path.join(self.folder.name, "world.blend"), os.path.join(self.folder.name, "world.npy")
        bpy.data.libraries.write(blend, {world}, path_remap="ABSOLUTE", fake_user=True)
        args = command() + ["--", blend, world.name, self.out, str(int(width)), str(int(samples))]
        try:
            self.process = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        except OSError as err:
            self.folder.cleanup()
            raise WorldRenderError(f"World '{world.name}': its render did not run ({err})") from err

    def finished(self) -> bool:
        return self.process.poll() is not None

    def result(self, timeout: float = TIMEOUT) -> tuple[np.ndarray, float]:
        """(pixels, seconds) once the process ends (waiting up to ``timeout``);
        WorldRenderError if it failed."""
        try:
            stdout, stderr = self.process.communicate(timeout=timeout)
        except subprocess.TimeoutExpired as err:
            self.process.kill()
            self.process.communicate()
            self.folder.cleanup()
            raise WorldRenderError(f"World '{self.name}': its render took over {timeout:.0f} s") from err
        try:
            if self.process.returncode != 0 or not os.path.exists(self.out):
                tail = "; ".join((stderr or stdout).strip().splitlines()[-3:])
                raise WorldRenderError(f"World '{self.name}': its render failed ({tail})")
            return np.load(self.out), time.perf_counter() - self.started
        finally:
            self.folder.cleanup()


def render(world, width: int, samples: int) -> tuple[np.ndarray, float]:
    """((width / 2, width, 3) float32 radiance of ``world`` as diffuse rays see it,
    laid out as an Environment Texture's image, rows from the bottom; the seconds it
    took). WorldRenderError if the job fails."""
    return _Job(world, width, samples).result()


def nodes_of(world, kind: str) -> list:
    """The names of ``world``'s nodes of type ``kind`` (``bl_idname``), in its node
    groups too."""
    found, seen, trees = [], set(), [world.node_tree] if world.node_tree is not None else []
    while trees:
        tree = trees.pop()
        if tree.name_full in seen:
            continue
        seen.add(tree.name_full)
        for node in tree.nodes:
            if node.bl_idname == kind:
                found.append(node.name)
            elif node.bl_idname == "ShaderNodeGroup" and node.node_tree is not None:
                trees.append(node.node_tree)
    return found


# Node properties that change how a node looks in the editor, not what it gives.
_LOOKS = {"location", "location_absolute", "width", "height", "dimensions", "select", "show_options",
          "show_preview", "show_texture", "hide", "label", "use_custom_color", "color", "color_tag",
          "warning_propagation", "bl_width_default", "bl_width_min", "bl_width_max", "bl_height_default",
          "bl_height_min", "bl_height_max"}


def state_key(world) -> str:
    """A digest of everything of ``world`` a render depends on: its colour, every node's
    settings and inputs' values (as animated now: keyframes and drivers write them),
    its images (file, size, state) and node groups, and the links. Cheap enough to take
    on every relight: a change of it renders again."""
    parts: list = [world.name_full, tuple(world.color)]
    tree = world.node_tree
    if tree is not None:
        _tree_state(tree, parts, set())
    return hashlib.blake2b(repr(parts).encode(), digest_size=16).hexdigest()


def _tree_state(tree, parts: list, seen: set) -> None:
    if tree.name_full in seen:
        return
    seen.add(tree.name_full)
    for node in sorted(tree.nodes, key=lambda n: n.name):
        parts.append((node.name, node.bl_idname))
        for prop in node.bl_rna.properties:
            if (prop.identifier in _LOOKS or prop.identifier in ("rna_type", "id_data", "parent")
                    or prop.identifier.startswith("bl_") or prop.type == "COLLECTION"):
                continue
            parts.append((prop.identifier, _plain(getattr(node, prop.identifier, None), parts, seen)))
        for socket in node.inputs:
            parts.append((socket.identifier, socket.is_linked, _plain(getattr(socket, "default_value", None),
                                                                      parts, seen)))
    parts += [(link.from_node.name, link.from_socket.identifier, link.to_node.name, link.to_socket.identifier,
               link.is_muted, link.is_valid) for link in tree.links]


def _plain(value, parts: list, seen: set):
    """``value`` as plain Python: arrays as tuples, an image by what its pixels depend on,
    a node group walked into ``parts``, another ID by name."""
    if isinstance(value, bpy.types.Image):
        return (value.name_full, value.filepath_raw, value.source, value.is_dirty, tuple(value.size),
                value.colorspace_settings.name, value.packed_file is not None)
    if isinstance(value, bpy.types.NodeTree):
        _tree_state(value, parts, seen)
        return value.name_full
    if isinstance(value, bpy.types.ID):
        return value.name_full
    if isinstance(value, bpy.types.bpy_struct):
        return _struct_state(value, parts, seen, depth=0)
    if isinstance(value, (bool, int, float, str)) or value is None:
        return value
    try:
        return tuple(value)
    except TypeError:
        return repr(value)


def _struct_state(struct, parts: list, seen: set, depth: int):
    """The settings of a node's own struct (a Color Ramp and its elements, a curve
    mapping, a texture mapping), walked a few levels deep."""
    if depth > 3:
        return None
    out = []
    for prop in struct.bl_rna.properties:
        if prop.identifier in ("rna_type", "id_data"):  # (a struct's "color" is its colour, not a node's look)
            continue
        value = getattr(struct, prop.identifier, None)
        if prop.type == "COLLECTION":
            out.append(tuple(_struct_state(item, parts, seen, depth + 1) for item in value))
        elif isinstance(value, bpy.types.bpy_struct) and not isinstance(value, bpy.types.ID):
            out.append(_struct_state(value, parts, seen, depth + 1))
        else:
            out.append(_plain(value, parts, seen))
    return tuple(out)


_rendered: dict = {}  # (state key, width, samples) -> (pixels, seconds)
_running: dict = {}  # (state key, width, samples) -> _Job, rendering while the session goes on
_KEEP = 4
listeners: list = []  # called (no arguments) when a render that ran beside the session is in


def cached_render(world, width: int, samples: int, wait: bool = True):
    """``render`` of ``world`` as it is now, kept until it changes (``state_key``):
    (pixels, the seconds its render took, the key it is kept by). With
    ``wait`` False (a UI session, where a render would hold the interface for seconds)
    a World not rendered yet starts rendering beside the session and gives None; a
    timer (``poll``) takes it in and calls the ``listeners``."""
    key = (state_key(world), int(width), int(samples))
    hit = _rendered.get(key)
    if hit is not None:
        return hit[0], hit[1], key
    if not wait:
        if key not in _running:
            for old in list(_running):  # an earlier state of the World: no longer wanted
                _running.pop(old).process.kill()
            _running[key] = _Job(world, width, samples)
            if not bpy.app.timers.is_registered(poll):
                bpy.app.timers.register(poll, first_interval=0.25)
        return None
    job = _running.pop(key, None) or _Job(world, width, samples)
    pixels, seconds = job.result()
    _keep(key, pixels, seconds)
    return pixels, seconds, key


def _keep(key, pixels: np.ndarray, seconds: float) -> None:
    pixels.setflags(write=False)
    if len(_rendered) >= _KEEP:
        _rendered.pop(next(iter(_rendered)))
    _rendered[key] = (pixels, seconds)


def poll():
    """Take in the renders that ended (``bpy.app.timers``: again in 0.25 s while one
    runs, else done); the listeners are called once some came in. A failed render is
    dropped: the next relight asks again and, waiting, says why."""
    ended = [key for key, job in _running.items() if job.finished()]
    for key in ended:
        job = _running.pop(key)
        try:
            _keep(key, *job.result(timeout=1.0))
        except WorldRenderError as err:
            print(f"PRT Bake: {err}")
    if ended:
        for listener in list(listeners):
            listener()
    return 0.25 if _running else None
