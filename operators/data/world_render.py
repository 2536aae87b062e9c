"""The World as Cycles shades it for the rays that light the scene, whatever its nodes:
rendered in a separate Blender to an equirectangular image (``world_render_job``).

Why a separate process: Cycles cannot render from inside a depsgraph handler, and a
render here would replace the user's Render Result; the job has its own data and
undo, and the World reaches it through a .blend of the World alone (its images and node
groups with it, paths made absolute). Why a camera at all: Cycles' ENVIRONMENT bake and
an equirectangular camera both start camera rays, so the job gives every Light Path
output the value a diffuse ray has before it renders (``world_render_job.DIFFUSE_RAY``;
a glossy ray's for GLOSSY, and the camera's own for the backdrop). The World goes in
parts (``world_parts``), each rendered with its turn at rest, so a turn renders nothing.
"""

import dataclasses
import hashlib
import json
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


def job_spec(split, rays: str = "DIFFUSE", osl: bool = False) -> dict:
    """What the job renders (``world_render_job``): the parts of ``split``
    (``world_parts.Split``) as ``rays`` (DIFFUSE: the light of the scene; GLOSSY: what
    glossy reflections see, for a later glossy capability; CAMERA: what the camera sees,
    the backdrop) see them, with Cycles' OSL on or off."""
    return {**split.spec(), "rays": rays, "osl": bool(osl)}


class _Job:
    """One World's render running in its own process: ``finished()``, then ``result()``."""

    def __init__(self, world, width: int, samples: int, spec: dict):
        self.name, self.started = world.name, time.perf_counter()
        self.folder = tempfile.TemporaryDirectory(prefix="prt-world-")
        blend, self.out = os.path.join(self.folder.name, "world.blend"), os.path.join(self.folder.name, "world.npz")
        spec_path = os.path.join(self.folder.name, "spec.json")
        with open(spec_path, "w", encoding="utf-8") as file:
            json.dump(spec, file)
        bpy.data.libraries.write(blend, {world}, path_remap="ABSOLUTE", fake_user=True)
        args = command() + ["--", blend, world.name, self.out, str(int(width)), str(int(samples)), spec_path]
        try:
            self.process = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        except OSError as err:
            self.folder.cleanup()
            raise WorldRenderError(f"World '{world.name}': its render did not run ({err})") from err

    def finished(self) -> bool:
        return self.process.poll() is not None

    def result(self, timeout: float = TIMEOUT) -> "Rendered":
        """The render once the process ends (waiting up to ``timeout``);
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
            with np.load(self.out) as held:
                pixels, spots = held["pixels"], held["spots"]
            pixels.setflags(write=False)
            return Rendered(pixels, spots, time.perf_counter() - self.started)
        finally:
            self.folder.cleanup()


@dataclasses.dataclass(frozen=True)
class Rendered:
    """A World's render: ``pixels`` (parts, width / 2, width, 3) float32 radiance of
    each part (``world_parts``), laid out as an Environment Texture's image, rows from
    the bottom; ``spots`` (n, 5) each bright spot's part, unit direction and angular
    diameter (radians) as its close-up measured them; ``seconds`` the render took."""

    pixels: np.ndarray
    spots: np.ndarray
    seconds: float

    def spots_of(self, part: int) -> list:
        """[(unit direction, angular diameter)] of part ``part``'s bright spots."""
        return [(row[1:4], float(row[4])) for row in self.spots if int(row[0]) == part]


def render(world, width: int, samples: int, spec: dict | None = None) -> Rendered:
    """``world`` rendered as ``spec`` says (``job_spec``; None: whole, as diffuse rays
    see it), at ``width`` x ``width / 2``. WorldRenderError if the job fails."""
    from .world_parts import whole
    return _Job(world, width, samples, spec or job_spec(whole())).result()


def nodes_of(world, kind: str) -> list:
    """The names of ``world``'s nodes of type ``kind`` (``bl_idname``), in its node
    groups too."""
    return tree_nodes_of(world.node_tree, kind) if world.node_tree is not None else []


def tree_nodes_of(tree, kind: str) -> list:
    """The names of the nodes of type ``kind`` in node tree ``tree`` and its groups."""
    found, seen, trees = [], set(), [tree]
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


def state_key(world, rests=()) -> str:
    """A digest of everything of ``world`` a render depends on: its colour, every node's
    settings and inputs' values (as animated now: keyframes and drivers write them),
    its images (file, size, state) and node groups, and the links; not the ``rests``
    (node name, ROTATION or SUN_ROTATION: ``world_parts``), which the render sets to
    zero. Cheap enough to take on every relight: a change of it renders again."""
    visibility = getattr(world, "cycles_visibility", None)
    parts: list = [world.name_full, tuple(world.color),
                   _struct_state(visibility, [], set(), depth=0) if visibility is not None else None]
    tree = world.node_tree
    if tree is not None:
        _tree_state(tree, parts, set(), {tuple(rest) for rest in rests})
    return hashlib.blake2b(repr(parts).encode(), digest_size=16).hexdigest()


def _tree_state(tree, parts: list, seen: set, rests=frozenset()) -> None:
    if tree.name_full in seen:
        return
    seen.add(tree.name_full)
    for node in sorted(tree.nodes, key=lambda n: n.name):
        parts.append((node.name, node.bl_idname))
        for prop in node.bl_rna.properties:
            if (prop.identifier in _LOOKS or prop.identifier in ("rna_type", "id_data", "parent")
                    or prop.identifier.startswith("bl_") or prop.type == "COLLECTION"
                    or (prop.identifier == "sun_rotation" and (node.name, "SUN_ROTATION") in rests)):
                continue
            parts.append((prop.identifier, _plain(getattr(node, prop.identifier, None), parts, seen)))
        for socket in node.inputs:
            if socket.identifier == "Rotation" and (node.name, "ROTATION") in rests:
                continue
            parts.append((socket.identifier, socket.is_linked, _plain(getattr(socket, "default_value", None),
                                                                      parts, seen)))
        for socket in node.outputs:  # a Value or RGB node holds its value on its output
            if hasattr(socket, "default_value"):
                parts.append(("out", socket.identifier, _plain(socket.default_value, parts, seen)))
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


_rendered: dict = {}  # (state key, spec, width, samples) -> Rendered, least recently used first
_running: dict = {}  # (state key, spec, width, samples) -> _Job, rendering while the session goes on
_KEEP = 4
listeners: list = []  # called (no arguments) when a render that ran beside the session is in


def cached_render(world, width: int, samples: int, spec: dict, wait: bool = True):
    """``render`` of ``world`` as it is now, kept until it changes (``state_key``, the
    spec's rests left out: a turn of a part renders nothing): (Rendered, the key it is
    kept by). With ``wait`` False (a UI session, where a render would hold the
    interface for seconds) a World not rendered yet starts rendering beside the session
    and gives None; a timer (``poll``) takes it in and calls the ``listeners``."""
    rests = [tuple(rest) for part in spec["parts"] for rest in part["rests"]]
    key = (state_key(world, rests), json.dumps(spec, sort_keys=True), int(width), int(samples))
    hit = _rendered.pop(key, None)
    if hit is not None:
        _rendered[key] = hit  # the most recently used is the last dropped
        return hit, key
    if not wait:
        if key not in _running:
            for old in list(_running):  # an earlier state of the World: no longer wanted
                _running.pop(old).process.kill()
            _running[key] = _Job(world, width, samples, spec)
            if not bpy.app.timers.is_registered(poll):
                bpy.app.timers.register(poll, first_interval=0.25)
        return None
    job = _running.pop(key, None) or _Job(world, width, samples, spec)
    rendered = job.result()
    _keep(key, rendered)
    return rendered, key


def _keep(key, rendered: Rendered) -> None:
    if len(_rendered) >= _KEEP:
        _rendered.pop(next(iter(_rendered)))
    _rendered[key] = rendered


def poll():
    """Take in the renders that ended (``bpy.app.timers``: again in 0.25 s while one
    runs, else done); the listeners are called once some came in. A failed render is
    dropped: the next relight asks again and, waiting, says why."""
    ended = [key for key, job in _running.items() if job.finished()]
    for key in ended:
        job = _running.pop(key)
        try:
            _keep(key, job.result(timeout=1.0))
        except WorldRenderError as err:
            print(f"PRT Bake: {err}")
    if ended:
        for listener in list(listeners):
            listener()
    return 0.25 if _running else None
