"""``bpy.ops.prt.export_gltf``: baked meshes to a .glb, with their light and, if asked,
their transfer. It drives Blender's own glTF exporter; nothing here writes glTF.

Which objects: with ``use_selection`` (the default) the selected objects, when any are
selected: every selected mesh must hold a fresh bake (an unbaked or stale one is an
error naming it), other selected types (cameras, lights) are left out with a note. With
nothing selected, or ``use_selection`` off, every visible baked mesh of the view layer.
Only these objects are written, without animation (but for the shape keys' of a mesh
baked at every key); the base mesh is written, modifiers not applied, since that is
where the bake keeps its transfer, and its shape keys as the exporter's morph targets:
for a mesh baked at every shape key, COLOR_0 is the basis's light and each target
carries its key's (``export_shapes``). Every material written is
unlit (``KHR_materials_unlit``: COLOR_0 holds the light, a lit material would light it
twice): white under the radiance, or, with ``Scene.prt.color_output`` LIGHT, the mesh's
own base colour and texture under the light arriving (``export_looks``).

COLOR_0: the relit colours computed afresh from the stored transfer and the scene's
current light (``prt.relight.relit_colors``, the live relight's own arithmetic):
linear, scene-referred radiance times 2^exposure, clamped to [0, 1] as glTF requires
(``prt.gltf.color_0``), alpha 1. The report says how many colour components were clamped.

``include_transfer``: Blender's exporter writes each POINT attribute whose name starts
with "_" as a custom glTF attribute, upper-cased, so the stored ``_prt_NNN`` attributes
arrive as ``_PRT_NNN`` (float32 SCALAR for grey transfer, VEC3 for RGB). Each node's
``extras.prt`` (``prt.gltf.extras``) carries everything a runtime needs to relight: SH order,
channels, packing, the SH convention and frames, the light used and the exposure. The
exporter's custom-property option also writes the objects' other custom properties
(and, in Blender 4.2, which keeps add-on settings among them, the mesh's bake record and
the scene's settings under ``prt`` on the glTF mesh and scene: ``node.extras.prt``, with
``format`` "prt-bake", is the one to read).

Nothing of the user's changes: the colours go into a temporary FLOAT_COLOR attribute,
made active and render colour for the exporter, and the extras into a temporary custom
property; selection, active and render colours, attributes and custom properties are
put back in a ``finally`` (``contextlib.ExitStack``), success or not.

Lights: the bright lights (suns taken out of the HDRI, as temporary Sun lamps, and the
scene's Sun lamps) leave as KHR_lights_punctual directional lights, the Point and Spot
lamps the colours hold as point and spot lights (their Light settings made, for the
export, what Cycles means: ``_as_cycles_means``), all used but not required, since
COLOR_0 holds their light already; Area lamps have no glTF type. With the transfer,
``extras.prt`` lists every one of them (docs/lamps_gltf.md).

``include_backdrop`` (with the transfer): the light's HDRI, at most 1024 x 512, as a
Radiance .hdr in a buffer view that each node's ``extras.prt.backdrop`` names, for a
viewer to show behind the mesh (``export_backdrop``); the report gives its size.

Atomic (``prt.gltf.write_atomically``): the exporter writes a temporary file beside the
target, which is checked and then renamed over it; on any failure the temporary file is
removed and an existing file at the target is left as it was. Only .glb is written: a
.gltf with its separate .bin is two files, which cannot be replaced atomically together.
This module keeps what needs Blender: the selection, the temporary state, the exporter
and the report; ``prt.gltf`` the rest.
"""

import contextlib
import math

import bpy
import numpy as np
from bpy.props import BoolProperty, FloatProperty, StringProperty
from bpy_extras.io_utils import ExportHelper

from ...prt import gltf, gltf_texels
from ..data import lighting, mesh_io
from ..data.baked import object_mode_poll, one_user_per_mesh, stale_problem
from ..export import export_backdrop, export_corners, export_looks, export_shapes, export_texels
from ..live import relight as live
from ..problems import Kind, Problem

COLOR_NAME = "PRT_export"  # no leading "_": the exporter would also write it as a custom attribute

# Options of Blender's exporter that the export needs (present from 4.2 to 5.0) and ones
# it passes only where this Blender has them.
_REQUIRED_OPTIONS = ("export_format", "use_selection", "export_materials", "export_vertex_color",
                     "export_all_vertex_colors", "export_active_vertex_color_when_no_material",
                     "export_attributes", "export_extras", "export_yup")
_OPTIONAL_OPTIONS = {"export_apply": False, "export_animations": False}
_LIGHTS_OPTION = "export_lights"  # KHR_lights_punctual: the bright lights and lamps, when there are any
DRACO_OPTION = "export_draco_mesh_compression_enable"  # Blender's exporter's defaults: 12 bits for the transfer


class ExportError(gltf.GltfError):
    """The export cannot go ahead; the message says what is wrong and what to do."""


# ------------------------------------------------------------------------ input

def target_path(filepath: str) -> str:
    """Absolute .glb path to write for a Blender path (``//`` relative to the .blend);
    see ``prt.gltf.target_path``."""
    if not filepath:
        raise ExportError("No file path: give the .glb file to write")
    return gltf.target_path(bpy.path.abspath(filepath))


def choose_objects(context, use_selection: bool) -> tuple[list, list]:
    """Objects to export and notes on what was left out; see the module docstring."""
    layer = context.view_layer.objects
    selected = [o for o in layer if o.select_get()] if use_selection else []
    if selected:
        notes = [f"{o.name}: left out, a {o.type.lower()} is not a mesh" for o in selected if o.type != "MESH"]
        return [o for o in selected if o.type == "MESH"], notes
    return [o for o in layer if o.type == "MESH" and o.data.prt.is_baked and o.visible_get()], []


def object_problem(obj, include_transfer: bool):
    """Why ``obj`` cannot be exported (None if it can)."""
    mesh = obj.data
    if not mesh.prt.is_baked:
        return Problem(Kind.UNBAKED, obj.name, f"{obj.name}: has no PRT bake; bake it (Bake PRT) or deselect it")
    if mesh.library is not None or obj.library is not None:
        return Problem(Kind.LINKED, obj.name, f"{obj.name}: linked from a library, so the export cannot add its "
                                              "temporary data; make it local")
    if include_transfer and gltf.EXTRAS_KEY in obj.keys():
        return Problem(Kind.PROPERTY_CLASH, obj.name,
                       f"{obj.name}: has a custom property '{gltf.EXTRAS_KEY}' of its own, where the export writes "
                       "its extras; rename that property")
    return stale_problem(obj)


def check_objects(objects, include_transfer: bool) -> None:
    if not objects:
        raise ExportError("Nothing baked to export: bake PRT on a mesh first (or select baked meshes)")
    problems = [p for p in (object_problem(o, include_transfer) for o in objects) if p]
    if problems:
        raise ExportError("Nothing was written: " + "; ".join(map(str, problems)))


# ----------------------------------------------------------------------- colours

def object_color_0(obj, light, exposure, light_only: bool) -> gltf.Color0:
    """``obj``'s COLOR_0 from its stored transfer under the scene's ``light`` (a
    SceneLight, bright lights included, with their shadows) and exposure (stops): the
    live relight's own colours (``live.object_colors``; the light arriving if
    ``light_only``, else the radiance), clamped."""
    rgb, problem = live.object_colors(obj, light, exposure, light_only)
    if rgb is None:
        raise ExportError(str(problem))
    return gltf.color_0(rgb)


def transfer_attributes(order: int) -> list:
    """glTF names of the transfer attributes: Blender's exporter upper-cases the
    stored ``_prt_NNN``."""
    return [mesh_io.coefficient_name(j).upper() for j in range(order * order)]


def extras_for(obj, settings, light_world, exposure: float, lamps=(), near=(), lamp_bounce: bool = False,
               shapes: dict | None = None) -> dict:
    """The node's ``extras.prt`` for ``obj`` (``prt.gltf.extras``); ``lamps`` the (lamp
    object, BrightLight) pairs of the bright lights; ``near`` the Point, Spot and Area
    lamps (``prt.lamps.Lamp``) whose light the colours hold; ``lamp_bounce``: their
    measured bounced light is in the temporary ``LAMP_BOUNCE_ATTRIBUTE``; ``shapes``: the
    block of a mesh baked at every shape key (``export_shapes``)."""
    rec = obj.data.prt
    lights = [gltf.ExportedLight(light.direction, light.irradiance, light.angle, light.source, not light.lamp,
                                 lamp.name) for lamp, light in lamps]
    exported = [gltf.ExportedLamp(lamp, lamp.name if lamp.kind in PUNCTUAL else "") for lamp in near]
    common = dict(order=rec.order, channels=rec.channels, light_world=light_world,
                  rotation_euler_xyz=tuple(settings.rotation), object_matrix=np.array(obj.matrix_world),
                  strength=settings.strength, source=settings.light_source, exposure=exposure, lights=lights,
                  lamps=exported)
    if rec.target == "TEXELS":  # its block is added with its buffer views, after the exporter
        return gltf.extras(**common, attributes=[], texels={})
    bounce = []
    if rec.bounces and obj.data.attributes.get(mesh_io.coefficient_name(0, mesh_io.BOUNCE_PREFIX)):
        bounce = [mesh_io.coefficient_name(j, mesh_io.BOUNCE_PREFIX).upper() for j in range(rec.order ** 2)]
    albedo = mesh_io.ALBEDO_ATTRIBUTE.upper() if obj.data.attributes.get(mesh_io.ALBEDO_ATTRIBUTE) else ""
    normal = mesh_io.NORMAL_ATTRIBUTE.upper() if obj.data.attributes.get(mesh_io.NORMAL_ATTRIBUTE) else ""
    return gltf.extras(**common, attributes=transfer_attributes(rec.order), albedo_attribute=albedo,
                       normal_attribute=normal, bounce_attributes=bounce,
                       lamp_bounce_attribute=LAMP_BOUNCE_ATTRIBUTE.upper() if lamp_bounce else "", shapes=shapes)


LAMP_BOUNCE_ATTRIBUTE = "_prt_lamp_bounce"  # the lamps' measured bounced light, for the export only


def temporary_lamp_bounce(mesh, radiance, undo) -> None:
    """The lamps' measured bounced light (V, 3) in a temporary FLOAT_VECTOR POINT
    attribute, which Blender's exporter writes as ``_PRT_LAMP_BOUNCE``; ``undo`` removes it."""
    domain, values = export_corners.corner_values(mesh, radiance)
    attr = mesh.attributes.new(LAMP_BOUNCE_ATTRIBUTE, "FLOAT_VECTOR", domain)
    undo.callback(_remove_attribute, mesh, LAMP_BOUNCE_ATTRIBUTE)
    attr.data.foreach_set("vector", np.ascontiguousarray(values, dtype=np.float32).ravel())


def _remove_attribute(mesh, name) -> None:
    attr = mesh.attributes.get(name)
    if attr is not None:
        mesh.attributes.remove(attr)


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
    rgba = np.ones((len(rgb), 4), dtype=np.float32)
    rgba[:, :3] = rgb
    domain, rgba = export_corners.corner_values(mesh, rgba)
    attr = attrs.new(name, "FLOAT_COLOR", domain)
    attr.data.foreach_set("color", np.ascontiguousarray(rgba).ravel())
    attrs.active_color = attr
    attrs.render_color_index = attrs.find(name)


def _drop_property(obj, key):
    if key in obj.keys():
        del obj[key]


def temporary_extras(obj, extras, undo) -> None:
    undo.callback(_drop_property, obj, gltf.EXTRAS_KEY)
    obj[gltf.EXTRAS_KEY] = extras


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

def _remove_lamp(name: str) -> None:
    obj = bpy.data.objects.get(name)
    if obj is not None:
        data = obj.data
        bpy.data.objects.remove(obj)
        if data is not None and data.users == 0:
            bpy.data.lights.remove(data)


def temporary_lamps(scene, bright_lights, undo) -> list:
    """One temporary Sun lamp per light taken out of the HDRI (so Blender's exporter
    writes it as a KHR_lights_punctual directional light, with its own conventions),
    oriented so that its -Z shines where the light does; the scene's own Sun lamps as
    they are. Returns (lamp object, BrightLight) pairs; ``undo`` removes the temporary ones."""
    from mathutils import Vector

    pairs, made = [], 0
    for light in bright_lights:
        if light.lamp:
            obj = bpy.data.objects.get(light.lamp)
            if obj is not None:
                values = _temperature_in_color(obj.data)  # 5.0's exporter fails on a Temperature
                undo.callback(_put_back, obj.data, {name: _copied(getattr(obj.data, name)) for name in values})
                _put_back(obj.data, values)
                pairs.append((obj, light))
            continue
        made += 1
        data = bpy.data.lights.new(f"PRT light {made}", "SUN")
        peak = float(np.max(light.irradiance))
        data.energy = peak
        data.color = tuple(light.irradiance / peak) if peak > 0.0 else (1.0, 1.0, 1.0)
        data.angle = min(float(light.angle), 3.14)
        obj = bpy.data.objects.new(data.name, data)
        undo.callback(_remove_lamp, obj.name)
        obj.rotation_mode = "QUATERNION"
        obj.rotation_quaternion = Vector(light.direction).to_track_quat("Z", "Y")  # +Z toward the light
        scene.collection.objects.link(obj)
        pairs.append((obj, light))
    return pairs


PUNCTUAL = {"POINT": "point", "SPOT": "spot"}  # the lamps KHR_lights_punctual has a type for


def _copied(value):
    """A setting's value, a colour copied (Blender's is a view of the Light)."""
    return tuple(value) if hasattr(value, "__len__") else value


def _put_back(datablock, values: dict) -> None:
    for name, value in values.items():
        setattr(datablock, name, value)


def _temperature_in_color(data) -> dict:
    """A Light's Temperature folded into its colour (above 1, as glTF's colour may not be,
    into the energy): the settings that light as Cycles does with Temperature off."""
    if not getattr(data, "use_temperature", False):
        return {}
    color = np.array(data.color[:3]) * np.array(data.temperature_color[:3])
    peak = max(float(color.max()), 1.0)  # glTF's colour is at most 1: the rest goes into the energy
    return {"use_temperature": False, "color": tuple(color / peak), "energy": float(data.energy) * peak}


def _as_cycles_means(data) -> dict:
    """The Light settings for which Blender's exporter writes what Cycles renders
    (docs/lamps_gltf.md): the Temperature's colour in the colour (5.0's exporter fails
    on it; above 1, as glTF's colour may not be, in the energy), Normalize off as the
    energy of a normalized lamp that gives the same light from afar (5.0's exporter
    fails on it too), no custom distance (EEVEE's cut-off, which Cycles ignores, would be written
    as the light's range), and a spot blend that puts the exported inner cone where
    Cycles' blend ends."""
    values = _temperature_in_color(data)
    energy = float(values.get("energy", data.energy))
    if not getattr(data, "normalize", True):  # Cycles: P / pi at radius 0, P r^2 at radius r, from afar
        radius = float(data.shadow_soft_size)
        values["normalize"] = True
        energy *= 4.0 if radius <= 0.0 else 4.0 * math.pi * radius ** 2
    if energy != data.energy:
        values["energy"] = energy
    if getattr(data, "use_custom_distance", False):
        values["use_custom_distance"] = False
    if data.type == "SPOT":
        values["spot_blend"] = gltf.gltf_spot_blend(data.spot_size, data.spot_blend)
    return values


def punctual_lamps(near, undo) -> list:
    """The lamp objects of the Point and Spot lamps among ``near`` (``prt.lamps.Lamp``),
    for Blender's exporter to write as KHR_lights_punctual point and spot lights, their
    Light settings made what Cycles means for the export (``_as_cycles_means``); ``undo``
    (an ExitStack) puts them back."""
    objects, done = [], set()
    for lamp in (lamp for lamp in near if lamp.kind in PUNCTUAL):
        obj = bpy.data.objects.get(lamp.name)
        if obj is None:
            continue
        objects.append(obj)
        if obj.data.as_pointer() in done:
            continue  # a Light shared by several lamps
        done.add(obj.data.as_pointer())
        values = _as_cycles_means(obj.data)
        undo.callback(_put_back, obj.data, {name: _copied(getattr(obj.data, name)) for name in values})
        _put_back(obj.data, values)
    return objects


def exporter_options(include_transfer: bool, export_materials: str = "NONE") -> dict:
    """Keyword arguments for ``bpy.ops.export_scene.gltf``, for the options this
    Blender's exporter has. ExportError if one the export needs is missing."""
    have = bpy.ops.export_scene.gltf.get_rna_type().properties.keys()
    missing = [o for o in _REQUIRED_OPTIONS if o not in have]
    if missing:
        raise ExportError(f"Blender's glTF exporter has no option {', '.join(missing)}; "
                          "PRT Bake needs the glTF add-on of Blender 4.2 or later, enabled")
    options = dict(export_format="GLB", use_selection=True, export_materials=export_materials,
                   export_vertex_color="ACTIVE",
                   export_all_vertex_colors=False, export_active_vertex_color_when_no_material=True,
                   export_attributes=include_transfer, export_extras=include_transfer, export_yup=True)
    options.update({k: v for k, v in _OPTIONAL_OPTIONS.items() if k in have})
    return options


def draco_options(refused: list) -> dict:
    """The exporter's options for Draco compression; ExportError naming the ``refused``
    objects (texel bakes, meshes baked at every shape key: their layers and morph colours
    are added to the written buffers afterwards, which Draco's compressed ones do not
    take) when there are any."""
    if refused:
        raise ExportError(f"Draco Compression cannot take {', '.join(refused)} (baked at texels or at every shape "
                          "key); export without it, then compress with `gltf-transform draco` if you need to")
    if DRACO_OPTION not in bpy.ops.export_scene.gltf.get_rna_type().properties.keys():
        raise ExportError("This Blender's glTF exporter has no Draco option; export without Draco Compression")
    return {DRACO_OPTION: True}


def exporter_animation(wanted: dict) -> dict:
    """Of the animation options ``wanted``, those this Blender's exporter has."""
    have = bpy.ops.export_scene.gltf.get_rna_type().properties.keys()
    return {k: v for k, v in wanted.items() if k in have}


def run_exporter(path: str, options: dict) -> None:
    """Blender's glTF exporter into ``path``; ExportError if it fails."""
    try:
        result = bpy.ops.export_scene.gltf(filepath=path, **options)
    except RuntimeError as err:
        raise ExportError(f"Blender's glTF exporter failed: {err}") from err
    if result != {"FINISHED"}:
        raise ExportError(f"Blender's glTF exporter returned {result}; nothing was written")


def write_glb(path: str, options: dict, looks: gltf.Looks, texels=(), shapes=(), include_transfer=True,
              backdrop=None) -> None:
    """Blender's exporter into ``path``, then every material made unlit as ``looks`` says
    and the lights made optional (COLOR_0 holds their light already); the shape-keyed
    meshes' morph colours (``export_shapes``) and the texel bakes' light textures and
    layers (``export_texels``) and the HDRI backdrop (``export_backdrop``) added."""
    run_exporter(path, options)

    def edit(document):
        gltf.show_unlit(document, looks)
        gltf.lights_optional(document)

    gltf.rewrite_glb_json(path, edit)
    if shapes:  # before the texels: it renumbers buffer views, which their extras name
        gltf_texels.rewrite_glb(path, lambda document, binary: export_shapes.add_to(document, binary, shapes,
                                                                                     include_transfer))
    if texels:
        gltf_texels.rewrite_glb(path, lambda document, binary: export_texels.add_to(document, binary, texels))
    if backdrop is not None:  # last: the buffer views before it stay as they are
        gltf_texels.rewrite_glb(path, lambda document, binary: export_backdrop.add_to(document, binary, backdrop))


def check_written(path: str, objects, include_transfer: bool, lamps=(), plan=None, texels=(), shapes=(),
                  draco: bool = False, backdrop=None) -> None:
    """The exporter wrote what this export promises for every object: COLOR_0 (and the
    _PRT attributes and extras), unlit materials with the textures ``plan`` names, every
    lamp object of ``lamps`` as its KHR_lights_punctual light (a bright light as a
    directional light, a Point or Spot lamp as a point or spot light), and a COLOR_0 in
    every morph target of ``shapes``, and Draco compression if ``draco``; ExportError
    naming what is missing otherwise."""
    try:
        written = gltf.read_glb_json(path)
    except gltf.GltfError as err:
        raise ExportError(f"Blender's glTF exporter did not write a readable .glb ({err}); nothing was saved") from err
    if draco and "KHR_draco_mesh_compression" not in written.get("extensionsUsed", []):
        raise ExportError("Blender's glTF exporter wrote no Draco compression (its Draco library is missing from "
                          "this Blender); export without Draco Compression. Nothing was saved")
    for export in texels:
        lacking = export_texels.missing(written, export, include_transfer)
        if lacking:
            raise ExportError(f"Blender's glTF exporter left out {lacking}; nothing was saved")
    for obj in (o for o in objects if o.data.prt.target != "TEXELS"):
        wanted = ["COLOR_0"] + (transfer_attributes(obj.data.prt.order) if include_transfer else [])
        lacking = gltf.missing_from_export(written, obj.name, wanted, include_transfer)
        if lacking:
            raise ExportError(f"Blender's glTF exporter did not write {lacking}; nothing was saved")
    lacking = export_looks.base_colors_problem(written, plan, objects) if plan is not None else ""
    lacking = lacking or export_shapes.missing(written, shapes) or export_backdrop.missing(written, backdrop)
    if lacking:
        raise ExportError(f"Blender's glTF exporter did not write {lacking}; nothing was saved")
    lacking = gltf.missing_lights(written, {lamp.name: PUNCTUAL.get(lamp.data.type, "directional") for lamp in lamps})
    if lacking:
        raise ExportError(f"Blender's glTF exporter did not write the lights {lacking}; nothing was saved")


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
    use_draco: BoolProperty(
        name="Draco Compression", default=False,
        description="Compress the meshes with Blender's own Draco option (KHR_draco_mesh_compression): about a "
                    "third of the size, the transfer quantized to 12 bits (relit within 0.07 % of the mean colour, "
                    "median 0.02 %: docs/gltf_pipeline.md); off keeps it float32, the reference. Not with shape "
                    "keys or texel bakes",
    )
    include_backdrop: BoolProperty(
        name="Include HDRI Backdrop", default=False,
        description="Also carry the light's HDRI (the World's Environment Texture or the Image source), at most "
                    "1024 x 512 and area-averaged, as a Radiance .hdr in the file, for PRT Bake's viewer to show "
                    "behind the mesh, turning with the light: about 2 MiB at that size. Needs Include Transfer",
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
            path, lit, notes, looks, backdrop = self._export(context, exposure)
        except (gltf.GltfError, lighting.LightingError) as err:
            self.report({"ERROR"}, str(err))
            return {"CANCELLED"}
        except OSError as err:
            self.report({"ERROR"}, f"Could not write the file: {err}; nothing was saved")
            return {"CANCELLED"}
        for note in notes:
            self.report({"WARNING"}, note)
        clamped = gltf.clamp_report([color for _, color in lit])
        if clamped:
            self.report({"WARNING"}, clamped)
        names = ", ".join(obj.name for obj, _ in lit)
        self.report({"INFO"}, f"Exported {len(lit)} mesh(es) ({names}) to {path}"
                              + (" with transfer" if self.include_transfer else "") + f"; {looks}"
                              + ("" if clamped else "; no colour needed clamping")
                              + (f"; {backdrop.describe()}" if backdrop is not None else ""))
        if not self.include_transfer:
            self.report({"INFO"}, "Without the transfer a viewer shows these colours as baked and cannot relight "
                                  "them (PRT Bake's browser viewer needs it): export with Include Transfer to relight")
        return {"FINISHED"}

    def _export(self, context, exposure):
        """Check, compute, then write: (path written, (object, Color0) per mesh, notes,
        what viewers show, the Backdrop written or None)."""
        path = target_path(self.filepath)
        objects, notes = choose_objects(context, self.use_selection)
        check_objects(objects, self.include_transfer)
        scene = context.scene
        texel_objects = [o for o in objects if o.data.prt.target == "TEXELS"]
        no_draco = [o.name for o in objects if o in texel_objects or export_shapes.exports_shapes(o)]
        draco = draco_options(no_draco) if self.use_draco else {}  # refused before any work
        plan = export_looks.plan([o for o in objects if o not in texel_objects], scene.prt.color_output)
        options = exporter_options(self.include_transfer, plan.export_materials)
        options.update(draco)
        scene_light = lighting.scene_light(scene, max(o.data.prt.order for o in objects))
        notes += [str(p) for p in (scene_light.problem(),) if p] + plan.notes
        backdrop = export_backdrop.prepare(scene, self.include_backdrop, self.include_transfer, notes)
        users, shared = one_user_per_mesh(objects)  # a mesh holds one set of colours
        shaped = export_shapes.prepare_all([o for o in users if o not in texel_objects], objects, scene_light,
                                           exposure, plan.light_only)  # COLOR_0 at the basis, and each key's
        if shaped and not self.include_transfer:
            options["export_attributes"] = True  # for the vertex map; every custom attribute is taken off after
        notes += export_shapes.clamp_notes(shaped.values())
        lit = [(obj, shaped[obj.name].base if obj.name in shaped else
                object_color_0(obj, scene_light, exposure, plan.light_only[obj.data.name]))
               for obj in users if obj not in texel_objects]
        blocks = {obj.data.as_pointer(): shaped[obj.name].block for obj in users if obj.name in shaped}
        bounced = {obj.name: live.lamp_bounce(obj) for obj, _ in lit} if self.include_transfer else {}
        texels = [export_texels.prepare(obj, scene_light, exposure, self.include_transfer) for obj in users
                  if obj in texel_objects]
        light = scene_light.coefficients
        context.view_layer.update()  # the user's own pending changes relight as usual
        with contextlib.ExitStack() as undo:
            undo.enter_context(live.paused())
            undo.callback(context.view_layer.update)  # spends the restores' updates while paused
            lamps = temporary_lamps(scene, scene_light.lights, undo)
            punctual = punctual_lamps(scene_light.lamps, undo)
            if lamps or punctual:
                options[_LIGHTS_OPTION] = True
            for obj, color in lit:
                temporary_colors(obj.data, color.rgb, undo)
            for obj in texel_objects:
                export_texels.temporary_without_arrays(obj.data, undo)
            for obj in objects if plan.export_materials != "NONE" else ():
                export_looks.temporary_own_materials(obj, undo)
            for obj, _ in lit:
                if bounced.get(obj.name) is not None:
                    temporary_lamp_bounce(obj.data, bounced[obj.name], undo)
                if obj.name in shaped:
                    export_shapes.temporary_vertex_map(obj.data, undo)
            for obj, _ in lit:  # last: the temporary attributes above are laid out by the rows it sets aside
                export_corners.temporary_corner_rows(obj.data, undo)
            for obj in objects if self.include_transfer else ():
                extras = extras_for(obj, scene.prt, light, exposure, lamps, scene_light.lamps,
                                    obj.data.attributes.get(LAMP_BOUNCE_ATTRIBUTE) is not None,
                                    blocks.get(obj.data.as_pointer()))
                temporary_extras(obj, extras, undo)
            written_lamps = [lamp for lamp, _ in lamps] + punctual
            temporary_selection(context.view_layer, list(objects) + written_lamps, undo)
            exports = list(shaped.values())
            if any(export_shapes.animated(obj) for obj in users if obj.name in shaped):
                options.update(exporter_animation(export_shapes.ANIMATION_OPTIONS))  # the keys' weights, alone
                export_shapes.temporary_without_actions(list(objects) + written_lamps, undo)
            gltf.write_atomically(path, lambda tmp: write_glb(tmp, options, plan.looks, texels, exports,
                                                              self.include_transfer, backdrop),
                                  lambda tmp: check_written(tmp, objects, self.include_transfer, written_lamps, plan,
                                                            texels, exports, self.use_draco, backdrop))
        notes += [f"{name}: baked at texels, exported as its light texture (the radiance) through its lightmap UV "
                  "map" for name in (t.name for t in texels)]
        return path, lit, notes + [str(p) for p in shared], export_looks.looks_note(plan), backdrop


def menu_export(self, context):
    self.layout.operator(PRT_OT_export_gltf.bl_idname, text="PRT Bake glTF (.glb)")


CLASSES = (PRT_OT_export_gltf,)


def register():
    bpy.types.TOPBAR_MT_file_export.append(menu_export)


def unregister():
    bpy.types.TOPBAR_MT_file_export.remove(menu_export)
