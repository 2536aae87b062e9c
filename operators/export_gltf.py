"""``bpy.ops.prt.export_gltf``: baked meshes to a .glb, with their light and, if asked,
their transfer. It drives Blender's own glTF exporter; nothing here writes glTF.

Which objects: with ``use_selection`` (the default) the selected objects, when any are
selected: every selected mesh must hold a fresh bake (an unbaked or stale one is an
error naming it), other selected types (cameras, lights) are left out with a note. With
nothing selected, or ``use_selection`` off, every visible baked mesh of the view layer.
Only these objects are written, without materials (COLOR_0 is the light itself: a lit
glTF material would light it twice) and without animation; the base mesh is written,
modifiers not applied, since that is where the bake keeps its transfer.

COLOR_0: the relit colours computed afresh from the stored transfer and the scene's
current light (the live relight's own arithmetic, ``relight.colors_from_transfer``):
linear, scene-referred radiance times 2^exposure, clamped to [0, 1] as glTF requires,
alpha 1. The report says how many colour components were clamped.

``include_transfer``: Blender's exporter writes each POINT attribute whose name starts
with "_" as a custom glTF attribute, upper-cased, so the stored ``_prt_NNN`` attributes
arrive as ``_PRT_NNN`` (float32 SCALAR for grey transfer, VEC3 for RGB). Each node's
``extras.prt`` (``extras_for``) carries everything a runtime needs to relight: SH order,
channels, packing, the SH convention and frames, the light used and the exposure. The
exporter's custom-property option also writes the objects' other custom properties
(and, in Blender 4.2, which keeps add-on settings among them, the mesh's bake record and
the scene's settings under ``prt`` on the glTF mesh and scene: ``node.extras.prt``, with
``format`` "prt-bake", is the one to read).

Nothing of the user's changes: the colours go into a temporary FLOAT_COLOR attribute,
made active and render colour for the exporter, and the extras into a temporary custom
property; selection, active and render colours, attributes and custom properties are
put back in a ``finally`` (``contextlib.ExitStack``), success or not.

Atomic: the exporter writes a temporary file beside the target, which is checked and then
renamed over it (``os.replace``); on any failure the temporary file is removed and an
existing file at the target is left as it was. Only .glb is written: a .gltf with its
separate .bin is two files, which cannot be replaced atomically together.
"""

import contextlib
import json
import os
import struct
import tempfile

import bpy
import numpy as np
from bpy.props import BoolProperty, FloatProperty, StringProperty
from bpy_extras.io_utils import ExportHelper

from ..prt import frames, sh
from ..prt import relight as prt_relight
from . import lighting, live, mesh_io
from .bake import object_mode_poll
from .relight import colors_from_transfer, stale_reason

FORMAT_VERSION = 1
EXTRAS_KEY = "prt"
COLOR_NAME = "PRT_export"  # no leading "_": the exporter would also write it as a custom attribute

# Options of Blender's exporter that the export needs (present from 4.2 to 5.0) and ones
# it passes only where this Blender has them.
_REQUIRED_OPTIONS = ("export_format", "use_selection", "export_materials", "export_vertex_color",
                     "export_all_vertex_colors", "export_active_vertex_color_when_no_material",
                     "export_attributes", "export_extras", "export_yup")
_OPTIONAL_OPTIONS = {"export_apply": False, "export_animations": False}

SH_CONVENTION = {
    "basis": "real spherical harmonics, orthonormal over the sphere, Condon-Shortley phase",
    "index": "j = l*(l+1) + m for band l = 0..order-1 and m = -l..l",
    "definition": "y_l^m = sqrt(2) K_l^m cos(m phi) P_l^m(cos theta) for m > 0; "
                  "sqrt(2) K_l^|m| sin(|m| phi) P_l^|m|(cos theta) for m < 0; K_l^0 P_l^0(cos theta) for m = 0; "
                  "P_l^m carries the Condon-Shortley phase (-1)^m; theta from +Z, phi from +X toward +Y",
    "first_nine": ["0.282095", "-0.488603 y", "0.488603 z", "-0.488603 x", "1.092548 x y", "-1.092548 y z",
                   "0.315392 (3 z^2 - 1)", "-1.092548 x z", "0.546274 (x^2 - y^2)"],
    "frame": "transfer and light.local are functions of directions in Blender's object-local axes (Z up): "
             "a direction (x, y, z) in this node's mesh (the frame of POSITION and NORMAL) is (x, -z, y) there; "
             "light.world and light.environment use Blender's world axes: glTF world (x, y, z) is Blender (x, -z, y)",
    "rotation": "M(R) maps the coefficients of f to those of the turned function g(w) = f(R^T w); about Z by "
                "angle a it mixes only m = +k and -k of a band: c'(l,+k) = c(l,+k) cos(k a) - c(l,-k) sin(k a), "
                "c'(l,-k) = c(l,+k) sin(k a) + c(l,-k) cos(k a); m = 0 is unchanged",
}


LIGHT_ABOUT = (
    "SH radiance coefficients, one row [R, G, B] per index j, Blender's scene-linear units, exposure not "
    "included. environment: the scene's environment in Blender's world axes before PRT's own rotation (World "
    "Mapping, Background strength, PRT strength and ringing window included); world = M(R^T) environment, "
    "R = Rz(c) Ry(b) Rx(a) for rotation_euler_xyz = [a, b, c] radians (Scene.prt.rotation; [0, 0, t] turns the "
    "environment by t about Blender's Z); local = M(object_rotation^T) world, in this node's frame (object_rotation: the node's world "
    "rotation in Blender's axes, rows; a mirrored node's is minus its orthogonal part); strength: the PRT strength")


class ExportError(ValueError):
    """The export cannot go ahead; the message says what is wrong and what to do."""


# ------------------------------------------------------------------------ input

def target_path(filepath: str) -> str:
    """Absolute .glb path to write (".glb" appended when the name has no such suffix).
    ExportError if it names a .gltf, a folder, or a folder that is missing or read-only."""
    if not filepath:
        raise ExportError("No file path: give the .glb file to write")
    path = os.path.abspath(bpy.path.abspath(filepath))
    if path.lower().endswith(".gltf"):
        raise ExportError(f"{path}: PRT Bake writes .glb only (a .gltf and its separate .bin are two files, "
                          "which cannot be replaced atomically); choose a name ending in .glb")
    if not path.lower().endswith(".glb"):
        path += ".glb"
    folder = os.path.dirname(path)
    if os.path.isdir(path):
        raise ExportError(f"{path} is a folder; give a file name ending in .glb")
    if not os.path.isdir(folder):
        raise ExportError(f"The folder {folder} does not exist (or is not a folder); create it or choose another")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise ExportError(f"The folder {folder} is not writable; choose another folder")
    return path


def choose_objects(context, use_selection: bool) -> tuple[list, list]:
    """Objects to export and notes on what was left out; see the module docstring."""
    layer = context.view_layer.objects
    selected = [o for o in layer if o.select_get()] if use_selection else []
    if selected:
        notes = [f"{o.name}: left out, a {o.type.lower()} is not a mesh" for o in selected if o.type != "MESH"]
        return [o for o in selected if o.type == "MESH"], notes
    return [o for o in layer if o.type == "MESH" and o.data.prt.is_baked and o.visible_get()], []


def object_problem(obj, include_transfer: bool) -> str:
    """Why ``obj`` cannot be exported ('' if it can)."""
    mesh = obj.data
    if not mesh.prt.is_baked:
        return f"{obj.name}: has no PRT bake; bake it (Bake PRT) or deselect it"
    if mesh.library is not None or obj.library is not None:
        return f"{obj.name}: linked from a library, so the export cannot add its temporary data; make it local"
    if include_transfer and EXTRAS_KEY in obj.keys():
        return (f"{obj.name}: has a custom property '{EXTRAS_KEY}' of its own, where the export writes its extras; "
                "rename that property")
    return stale_reason(obj)


def check_objects(objects, include_transfer: bool) -> None:
    if not objects:
        raise ExportError("Nothing baked to export: bake PRT on a mesh first (or select baked meshes)")
    problems = [p for p in (object_problem(o, include_transfer) for o in objects) if p]
    if problems:
        raise ExportError("Nothing was written: " + "; ".join(problems))


# ----------------------------------------------------------------------- colours

class _Lit:
    """One object's COLOR_0: RGB (V, 3) clamped to [0, 1] from its stored transfer under
    world light (n2 or more, 3) and exposure (stops), and how many components were
    clamped."""

    def __init__(self, obj, light_world, exposure):
        rec = obj.data.prt
        self.obj = obj
        try:
            transfer = mesh_io.read_transfer(obj.data, rec.order, rec.channels)
        except KeyError as missing:
            raise ExportError(f"{obj.name}: transfer attribute {missing} is missing; re-bake") from missing
        try:
            rgb = colors_from_transfer(obj, transfer, light_world, exposure)
        except ValueError as err:  # a singular object matrix
            raise ExportError(f"{obj.name}: {err}") from err
        self.above = int(np.count_nonzero(rgb > 1.0))
        self.below = int(np.count_nonzero(rgb < 0.0))
        self.rgb = np.clip(rgb, 0.0, 1.0)


def clamp_report(lit) -> str:
    """'' if nothing was clamped, else what was, in numbers."""
    above = sum(x.above for x in lit)
    below = sum(x.below for x in lit)
    if not above + below:
        return ""
    total = sum(x.rgb.size for x in lit)
    hint = "; a lower exposure keeps more of the highlights" if above else ""
    return (f"COLOR_0: {above + below:,} of {total:,} colour components clamped to [0, 1] ({above:,} above 1, "
            f"{below:,} below 0){hint}")


# ------------------------------------------------------------------------ extras

def _rows(array) -> list:
    return np.asarray(array, dtype=np.float64).tolist()


def extras_for(obj, settings, light_world, exposure: float) -> dict:
    """The node's ``extras.prt``: everything a runtime needs to relight ``obj``.

    Light coefficients are SH radiance (Blender's scene-linear units), (order**2, 3) RGB
    rows; ``environment`` is the world light before PRT's own rotation (the World's
    Mapping, strength and ringing window included), ``world`` = M(R^T) environment with R
    the Euler XYZ ``rotation``, ``local`` = M(object_rotation^T) world. The exposure is in
    none of them."""
    rec = obj.data.prt
    order, channels = rec.order, rec.channels
    n2 = order * order
    rotation = tuple(settings.rotation)
    world = light_world[:n2]
    object_rotation = frames.rotation_part(np.array(obj.matrix_world))
    names = [mesh_io.coefficient_name(j).upper() for j in range(n2)]  # the exporter upper-cases names
    return {
        "format": "prt-bake",
        "version": FORMAT_VERSION,
        "order": order,
        "coefficients": n2,
        "channels": channels,
        "attributes": names,
        "packing": (f"attribute {names[0][:-3]}NNN (NNN = j, 3 digits) holds coefficient j of the vertex's transfer, "
                    "float32; " + ("SCALAR: one transfer for R, G and B alike" if channels == 1 else
                                   "VEC3: the transfer of the R, G and B channels")),
        "sh": SH_CONVENTION,
        "light": {
            "local": _rows(prt_relight.light_in_local_frame(world, object_rotation)),
            "world": _rows(world),
            "environment": _rows(sh.rotation(frames.euler_xyz(rotation), order) @ world),
            "rotation_euler_xyz": list(rotation),
            "object_rotation": _rows(object_rotation),  # mirrored: the proper rotation -q of its orthogonal part q
            "strength": float(settings.strength),
            "source": settings.light_source,
            "about": LIGHT_ABOUT,
        },
        "exposure": float(exposure),
        "gain": float(2.0 ** exposure),
        "radiance": "radiance[c] = gain * sum_j T_j[c] * light.local[j][c] (grey transfer: T_j[c] = T_j), "
                    "linear, scene-referred",
        "color_0": "COLOR_0 = (clamp(radiance, 0, 1), alpha 1), as exported",
    }


# -------------------------------------------------------------- temporary state

def _restore_colors(mesh, name, active, render):
    attrs = mesh.color_attributes
    temp = attrs.get(name)
    if temp is not None:
        attrs.remove(temp)
    if active and attrs.get(active) is not None:
        attrs.active_color = attrs[active]
    if render and attrs.get(render) is not None:
        attrs.render_color_index = attrs.find(render)


def _free_name(mesh, base=COLOR_NAME):
    name, k = base, 1
    while mesh.attributes.get(name) is not None:
        name, k = f"{base}.{k:03d}", k + 1
    return name


def temporary_colors(mesh, rgb, undo) -> None:
    """Put RGB (V, 3) in a new FLOAT_COLOR POINT attribute, active and render colour
    for the exporter; ``undo`` (an ExitStack) removes it and restores the previous ones."""
    attrs = mesh.color_attributes
    render = attrs[attrs.render_color_index].name if 0 <= attrs.render_color_index < len(attrs) else ""
    name = _free_name(mesh)
    undo.callback(_restore_colors, mesh, name, attrs.active_color_name, render)
    attr = attrs.new(name, "FLOAT_COLOR", "POINT")
    rgba = np.ones((len(rgb), 4), dtype=np.float32)
    rgba[:, :3] = rgb
    attr.data.foreach_set("color", rgba.ravel())
    attrs.active_color = attr
    attrs.render_color_index = attrs.find(name)


def _drop_property(obj, key):
    if key in obj.keys():
        del obj[key]


def temporary_extras(obj, extras, undo) -> None:
    undo.callback(_drop_property, obj, EXTRAS_KEY)
    obj[EXTRAS_KEY] = extras


def _restore_selection(layer, selected, active):
    for obj in layer.objects:
        obj.select_set(obj.name in selected)
    layer.objects.active = active


def temporary_selection(layer, objects, undo) -> None:
    """Select exactly ``objects`` for the exporter's use_selection; put the user's back."""
    undo.callback(_restore_selection, layer, {o.name for o in layer.objects if o.select_get()}, layer.objects.active)
    chosen = {o.name for o in objects}
    for obj in layer.objects:
        obj.select_set(obj.name in chosen)


# ---------------------------------------------------------------------- writing

def exporter_options(include_transfer: bool) -> dict:
    """Keyword arguments for ``bpy.ops.export_scene.gltf``, for the options this
    Blender's exporter has. ExportError if one the export needs is missing."""
    have = bpy.ops.export_scene.gltf.get_rna_type().properties.keys()
    missing = [o for o in _REQUIRED_OPTIONS if o not in have]
    if missing:
        raise ExportError(f"Blender's glTF exporter has no option {', '.join(missing)}; "
                          "PRT Bake needs the glTF add-on of Blender 4.2 or later, enabled")
    options = dict(export_format="GLB", use_selection=True, export_materials="NONE", export_vertex_color="ACTIVE",
                   export_all_vertex_colors=False, export_active_vertex_color_when_no_material=True,
                   export_attributes=include_transfer, export_extras=include_transfer, export_yup=True)
    options.update({k: v for k, v in _OPTIONAL_OPTIONS.items() if k in have})
    return options


def run_exporter(path: str, options: dict) -> None:
    """Blender's glTF exporter into ``path``; ExportError if it fails."""
    try:
        result = bpy.ops.export_scene.gltf(filepath=path, **options)
    except RuntimeError as err:
        raise ExportError(f"Blender's glTF exporter failed: {err}") from err
    if result != {"FINISHED"}:
        raise ExportError(f"Blender's glTF exporter returned {result}; nothing was written")


def glb_json(path: str) -> dict:
    """The JSON chunk of a binary glTF file; ExportError if it is not one."""
    with open(path, "rb") as f:
        head = f.read(20)
        body = f.read(struct.unpack_from("<I", head, 12)[0]) if len(head) == 20 else b""
    if head[:4] != b"glTF" or head[16:20] != b"JSON":
        raise ExportError(f"{path}: Blender's glTF exporter did not write a .glb; nothing was saved")
    try:
        return json.loads(body)
    except ValueError as err:
        raise ExportError(f"{path}: the .glb's JSON is unreadable ({err}); nothing was saved") from err


def check_written(path: str, objects, include_transfer: bool) -> None:
    """The exporter wrote what this export promises for every object: COLOR_0 (and the
    _PRT attributes and extras); ExportError naming what is missing otherwise."""
    gltf = glb_json(path)
    nodes = {n.get("name"): n for n in gltf.get("nodes", [])}
    meshes = gltf.get("meshes", [])
    for obj in objects:
        node = nodes.get(obj.name)
        if node is None or "mesh" not in node:
            raise ExportError(f"Blender's glTF exporter did not write {obj.name}; nothing was saved")
        wanted = {"COLOR_0"}
        if include_transfer:
            wanted |= {mesh_io.coefficient_name(j).upper() for j in range(obj.data.prt.order ** 2)}
            if node.get("extras", {}).get(EXTRAS_KEY, {}).get("format") != "prt-bake":
                raise ExportError(f"Blender's glTF exporter did not write the extras of {obj.name}; nothing was saved")
        for prim in meshes[node["mesh"]]["primitives"]:
            lacking = wanted - set(prim["attributes"])
            if lacking:
                raise ExportError(f"Blender's glTF exporter did not write {', '.join(sorted(lacking))} for "
                                  f"{obj.name}; nothing was saved")


def _new_file_mode(path: str) -> int:
    """Permissions for the new file: the existing file's, else the umask's default."""
    try:
        return os.stat(path).st_mode & 0o7777
    except FileNotFoundError:
        mask = os.umask(0)
        os.umask(mask)
        return 0o666 & ~mask


def write_atomically(path: str, write, check) -> None:
    """``write(temporary path)``, ``check(temporary path)``, then rename over ``path``.
    On any failure the temporary file goes and ``path`` is untouched."""
    folder, name = os.path.split(path)
    try:
        fd, temporary = tempfile.mkstemp(prefix=f".{name}.", suffix=".part.glb", dir=folder)
    except OSError as err:
        raise ExportError(f"Cannot write in {folder} ({err.strerror}); choose another folder") from err
    os.close(fd)
    try:
        write(temporary)
        check(temporary)
        os.chmod(temporary, _new_file_mode(path))
        os.replace(temporary, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.remove(temporary)
        raise


# --------------------------------------------------------------------- operator

class PRT_OT_export_gltf(bpy.types.Operator, ExportHelper):
    """Export baked meshes to glTF binary (.glb): the relit colours as COLOR_0 (linear,
    exposure applied, clamped to [0, 1]) and, if asked, the transfer and lighting a
    runtime needs to relight them. The selected baked meshes, or with nothing selected
    every visible baked mesh; the file is replaced only when the export succeeded"""

    bl_idname = "prt.export_gltf"
    bl_label = "Export PRT glTF"
    bl_options = {"REGISTER"}

    filename_ext = ".glb"
    filter_glob: StringProperty(default="*.glb", options={"HIDDEN"}, description="Files the browser shows")
    include_transfer: BoolProperty(
        name="Include Transfer", default=False,
        description="Also write the SH transfer (custom attributes _PRT_000...) and, in each node's extras 'prt', "
                    "the SH convention and lighting a runtime needs to relight",
    )
    exposure: FloatProperty(
        name="Exposure", default=0.0, soft_min=-10.0, soft_max=10.0,
        description="Scales COLOR_0 by 2^exposure (stops) before clamping; unset: the scene's PRT exposure",
    )
    use_selection: BoolProperty(
        name="Selected Only", default=True,
        description="Export the selected baked meshes (with nothing selected, every visible baked mesh); "
                    "off: every visible baked mesh",
    )

    @classmethod
    def poll(cls, context):
        return object_mode_poll(cls, context, "export")

    def invoke(self, context, event):
        if not self.properties.is_property_set("exposure"):
            self.exposure = context.scene.prt.exposure
        return ExportHelper.invoke(self, context, event)

    def execute(self, context):
        scene = context.scene
        exposure = self.exposure if self.properties.is_property_set("exposure") else scene.prt.exposure
        try:
            path, lit, notes = self._export(context, exposure)
        except (ExportError, lighting.LightingError) as err:
            self.report({"ERROR"}, str(err))
            return {"CANCELLED"}
        except OSError as err:
            self.report({"ERROR"}, f"Could not write the file: {err}; nothing was saved")
            return {"CANCELLED"}
        for note in notes:
            self.report({"WARNING"}, note)
        clamped = clamp_report(lit)
        if clamped:
            self.report({"WARNING"}, clamped)
        names = ", ".join(x.obj.name for x in lit)
        self.report({"INFO"}, f"Exported {len(lit)} mesh(es) ({names}) to {path}"
                              + (" with transfer" if self.include_transfer else "")
                              + ("" if clamped else "; no colour needed clamping"))
        return {"FINISHED"}

    def _export(self, context, exposure):
        """Check, compute, then write: (path written, _Lit per mesh, notes)."""
        path = target_path(self.filepath)
        objects, notes = choose_objects(context, self.use_selection)
        check_objects(objects, self.include_transfer)
        options = exporter_options(self.include_transfer)
        scene = context.scene
        light, note = lighting.scene_light(scene, max(o.data.prt.order for o in objects))
        if "mended" in note:
            notes.append(f"Lighting {note}")
        users, shared = live.one_user_per_mesh(objects)  # a mesh holds one set of colours
        lit = [_Lit(obj, light, exposure) for obj in users]
        extras = {o.name: extras_for(o, scene.prt, light, exposure) for o in objects} if self.include_transfer else {}
        context.view_layer.update()  # the user's own pending changes relight as usual
        with contextlib.ExitStack() as undo:
            undo.enter_context(live.paused())
            undo.callback(context.view_layer.update)  # spends the restores' updates while paused
            for x in lit:
                temporary_colors(x.obj.data, x.rgb, undo)
            for obj in objects if self.include_transfer else ():
                temporary_extras(obj, extras[obj.name], undo)
            temporary_selection(context.view_layer, objects, undo)
            write_atomically(path, lambda tmp: run_exporter(tmp, options),
                             lambda tmp: check_written(tmp, objects, self.include_transfer))
        return path, lit, notes + shared


def menu_export(self, context):
    self.layout.operator(PRT_OT_export_gltf.bl_idname, text="PRT Bake glTF (.glb)")


CLASSES = (PRT_OT_export_gltf,)


def register():
    bpy.types.TOPBAR_MT_file_export.append(menu_export)


def unregister():
    bpy.types.TOPBAR_MT_file_export.remove(menu_export)
