"""``bpy.ops.prt.bake``: bake SH transfer for the selected meshes, together.

All selected meshes are one rigid group: they shadow and light each other. Optionally
the scene's other visible meshes join as occluders only. The transfer is computed in
world space (``prt.bake``), then stored in each object's own frame.

Atomic: the selection and lighting are checked, and every mesh's transfer and colours
computed, before anything is written; a refusal, an error or Esc (in the UI, where the
bake runs modally with progress) leaves every mesh as it was. In background mode the
bake runs to the end and prints progress about once a second.
"""

import dataclasses
import functools
import json
import time

import bpy
import numpy as np
from bpy.props import BoolProperty, EnumProperty, FloatProperty, IntProperty, StringProperty

from ...prt import bake, moves, raytrace, relight, sampling, sh, sunlight, targets
from .. import shape_bake
from ..data import (
    corners,
    lamp_light,
    lighting,
    lightmap,
    materials,
    mesh_io,
    shape_keys,
    shown,
    texel_density,
    texel_io,
)
from ..data.baked import object_mode_poll, write_problem
from ..live import moves as live_moves
from ..live import relight as live
from ..live import shadows, viewport
from ..properties import ADAPTIVE_DESCRIPTION, BAKE_TARGET_ITEMS, EFFECT_ITEMS, MAX_BAKE_ORDER, SHAPE_KEY_ITEMS

MIN_RESOLUTION, MAX_RESOLUTION = 8, 8192  # texels a side of a texel bake's lightmap


class BakeInputError(ValueError):
    """The selection cannot be baked; the message says why and what to do."""


def _targets(context, single_user: bool = False):
    """The selection's objects to bake: one per mesh (with ``single_user`` every one, each
    to get a mesh of its own), the other users of a baked mesh (they cast shadows in the
    group, their mesh holds the first user's bake), and notes on what was skipped. Raises
    BakeInputError when nothing can be baked."""
    notes, chosen, seen, twins = [], [], {}, []
    selected = list(getattr(context, "selected_objects", None) or context.view_layer.objects.selected)
    if not selected:
        raise BakeInputError("Nothing is selected: select the mesh objects to bake")
    for obj in selected:
        if obj.type != "MESH":
            notes.append(f"{obj.name}: skipped, a {obj.type.lower()} is not a mesh")
            continue
        if obj.data.is_editmode:
            raise BakeInputError(f"{obj.name}'s mesh is in Edit Mode: switch to Object Mode to bake")
        key = obj.data.as_pointer()
        if key in seen and not single_user:
            notes.append(f"{obj.name}: shares its mesh '{obj.data.name}' with {seen[key]}, so it shows {seen[key]}'s "
                         f"colours, lit in {seen[key]}'s frame, and casts shadows in the group (single_user=True "
                         "gives each its own mesh and bake)")
            twins.append(obj)
            continue
        problem = write_problem(obj)
        if problem:
            notes.append(f"{problem}; skipped")
        elif len(obj.data.polygons) == 0:
            notes.append(f"{obj.name}: skipped, the mesh has no faces")
        else:
            seen[key] = obj.name
            chosen.append(obj)
    if not chosen:
        raise BakeInputError("No bakeable mesh in the selection. " + "; ".join(notes))
    return chosen, twins, notes


def _occluders(context, targets, depsgraph, twins=(), scene_occluders=False):
    """What casts shadows without being baked: the other users of a baked mesh
    (``twins``), and with ``scene_occluders`` the scene's other visible meshes: (objects,
    world positions, triangles, each one's (vertices, triangles) in them)."""
    chosen = {o.as_pointer() for o in targets}
    candidates = list(twins) + ([o for o in context.view_layer.objects if o not in twins] if scene_occluders else [])
    objects, positions, triangles, offset = [], [], [], 0
    for obj in candidates:
        if obj.type != "MESH" or obj.as_pointer() in chosen or not obj.visible_get():
            continue
        p, t = mesh_io.read_occluder(obj, depsgraph)
        objects.append(obj)
        positions.append(p)
        triangles.append(t + offset)
        offset += len(p)
    if not positions:
        return [], None, None, []
    sizes = [(len(p), len(t)) for p, t in zip(positions, triangles, strict=True)]
    return objects, np.concatenate(positions), np.concatenate(triangles), sizes


def _albedo_of(obj, mesh, depsgraph, split=None):
    """The bake's albedo per vertex, or per row of a ``split`` (its corners' mean): Cycles
    may bake what only it evaluates, with the live relight kept out of its temporary
    changes."""
    if split is None:
        return materials.vertex_albedo(obj, mesh, depsgraph, live.paused)
    return materials.row_albedo(obj, mesh, split.corner_row, split.rows, depsgraph, live.paused)


def _texel_albedo_of(obj, mesh, loops, lightmap_uv, resolution, samples):
    """A texel bake's albedo at its samples, in [0, 1], and notes."""
    return materials.sample_albedo(obj, mesh, loops, lightmap_uv, resolution, samples.triangles,
                                   samples.barycentric, bpy.context.evaluated_depsgraph_get(), live.paused)


class _Texels:
    """An object to bake at its texels: what ``texel_io.read_surface`` read, and what its
    bake record keeps (as ``mesh_io.Geometry`` for a vertex bake)."""

    def __init__(self, surface, geometry_hash):
        self.surface = surface
        self.rotation = surface.rotation
        self.geometry_hash = geometry_hash
        self.notes = surface.notes
        self.pose = self.signature = ""
        self.samples = self.pixel_rows = None  # set by the layout

    @property
    def resolution(self) -> int:
        return self.surface.part.resolution


def _check_appliable(obj, single_user: bool = False) -> None:
    """BakeInputError unless ``obj``'s modifiers can be applied into its mesh (a shared
    mesh only when it is to become single-user first)."""
    if not obj.modifiers:
        return
    if obj.data.library is not None or obj.library is not None:
        raise BakeInputError(f"{obj.name}: linked from a library, so its modifiers cannot be applied; make it local")
    if obj.data.users > 1 and not single_user:
        raise BakeInputError(f"{obj.name}: its mesh has {obj.data.users} users, so its modifiers cannot be applied "
                             "into it; make it single-user, or bake with apply_modifiers off")


def _apply_modifiers(obj) -> str:
    """Apply ``obj``'s modifiers shown in the viewport, in order (what the bake saw); the
    hidden ones stay. Returns what was applied, in words."""
    names = [m.name for m in obj.modifiers if m.show_viewport]
    with bpy.context.temp_override(object=obj, active_object=obj, selected_objects=[obj]):
        for name in names:
            if bpy.ops.object.modifier_apply(modifier=name) != {"FINISHED"}:
                raise BakeInputError(f"{obj.name}: the modifier '{name}' could not be applied")
    return ", ".join(f"'{n}'" for n in names)


class _Plan:
    """A bake prepared from the selection: the group handed to prt.bake, and where each
    object's written receivers are in it (``rows[i]``: group rows; ``picks[i]``: rows of
    the bake's result). ``geoms[i]``: a ``mesh_io.Geometry`` (a vertex bake) or
    ``_Texels``."""

    def __init__(self, objects, geoms, layout, light, occluders, occluder_sizes=()):
        self.objects = objects
        self.geoms = geoms
        self.occluders, self.occluder_sizes = occluders, list(occluder_sizes)  # each (vertices, triangles)
        self.group, self.rows, self.picks = layout
        self.light = light  # a lighting.SceneLight
        # the group, for the lights' shadows and its moves later
        self.record = shadows.new_record(objects, occluders, live_moves.beside(bpy.context.scene, objects, occluders))
        # Each object's world matrix as read: what its light is for (it may move while the bake runs)
        self.matrices = [np.array(o.matrix_world, dtype=np.float64) for o in objects]
        self.posed: tuple = ()  # the objects (indices) whose shape this plan gives, of several baked
        self.sample = None  # which shape: ((key index, value), ...), a frame, or None (the basis)
        self.diagonals: dict = {}  # the basis plan's: (object index, key, key) -> how keys baked together blend

    def spans(self):
        """(first row, count) of each object's shown surface in the group, for a vertex
        bake (None with texels, whose rows are laid out otherwise)."""
        if any(isinstance(g, _Texels) for g in self.geoms):
            return None
        offsets = np.cumsum([0] + [g.shown for g in self.geoms])
        return [(int(o), g.shown) for o, g in zip(offsets[:-1], self.geoms, strict=True)]

    def counts(self) -> tuple[int, int]:
        """(vertices, texels) the bake writes."""
        texels = sum(len(r) for g, r in zip(self.geoms, self.rows, strict=True) if isinstance(g, _Texels))
        return sum(len(r) for r in self.rows) - texels, texels


def ray_key(obj) -> int:
    """``obj``'s part of its rays' seed: its mesh's kept ray key, else (a first bake)
    its name's (``prt.sampling.object_key``); the bake keeps it in the record."""
    kept = obj.data.prt.ray_key
    return kept if kept >= 0 else sampling.object_key(obj.name)


def _vertex_layout(geoms, occluder_positions, occluder_triangles, whole: bool, keys):
    """(group, rows, picks) of meshes baked at their vertices: every shown vertex of every
    object in the group. Bounces gather from every shown vertex, so with them
    (``whole``) the whole surface is baked; shadows alone need only the written vertices
    (the others still occlude). Each object's rays are seeded by its ray key (``keys``)
    and its own rows (``prt.sampling.receiver_ids``): the same whatever else is baked."""
    offsets = np.cumsum([0] + [g.shown for g in geoms])
    rows = [g.rows + o for g, o in zip(geoms, offsets[:-1], strict=True)]
    written = np.cumsum([0] + [len(g.rows) for g in geoms])
    picks = rows if whole else [np.arange(a, b) for a, b in zip(written[:-1], written[1:], strict=True)]
    group = bake.Group(
        positions=np.concatenate([g.positions for g in geoms]),
        normals=np.concatenate([g.normals for g in geoms]),
        triangles=np.concatenate([g.triangles + o for g, o in zip(geoms, offsets, strict=False)]),
        albedo=np.concatenate([g.albedo for g in geoms]),
        valid=np.concatenate([g.valid for g in geoms]),
        vertex_ids=np.concatenate([sampling.receiver_ids(key, np.arange(g.shown))
                                   for g, key in zip(geoms, keys, strict=True)]),
        occluder_positions=occluder_positions,
        occluder_triangles=occluder_triangles,
        active=None if whole else np.concatenate(rows),
    )
    return group, rows, picks


def _part(geom, key: int):
    """A ``prt.targets`` part of one object: its texels, or its vertices (every shown one
    receives; its written ones are ``rows``), its rays seeded by its ray ``key``."""
    if isinstance(geom, _Texels):
        return dataclasses.replace(geom.surface.part, seed_key=key)
    return targets.VertexPart(geom.positions, geom.normals, geom.triangles, geom.albedo, geom.valid, geom.rows,
                              seed_key=key)


def _mixed_layout(geoms, occluder_positions, occluder_triangles, whole: bool, adaptive: bool, keys):
    """(group, rows, picks) of a group with texel-baked meshes among it
    (``prt.targets.group``); each ``_Texels`` gets its samples and the texel each pixel
    of its light image shows."""
    layout = targets.group([_part(g, key) for g, key in zip(geoms, keys, strict=True)], occluder_positions,
                           occluder_triangles, whole, adaptive)
    for g, samples in zip(geoms, layout.samples, strict=True):
        if isinstance(g, _Texels):
            g.samples, g.pixel_rows = samples, texel_io.pixel_rows(samples)
    return layout.group, layout.rows, layout.picks


def _group_shadows(group):
    """The ray scene for the bright lights' shadows on the group's receivers, as baked:
    a vertex group's own triangles, or the surface texel receivers sample."""
    normals = np.where(group.valid[:, None], group.normals, 0.0)
    if group.surface is None:
        return sunlight.GroupShadows(group.positions, normals, group.triangles, group.occluder_positions,
                                     group.occluder_triangles)
    surface_p = np.asarray(group.surface.positions, dtype=np.float64)
    count = len(group.positions)
    return sunlight.GroupShadows(np.concatenate([group.positions, surface_p]),
                                 np.concatenate([normals, np.zeros_like(surface_p)]),
                                 np.asarray(group.surface.triangles) + count, group.occluder_positions,
                                 group.occluder_triangles)


class PRT_OT_bake(bpy.types.Operator):
    """Bake precomputed radiance transfer for the selected meshes and relight them"""

    bl_idname = "prt.bake"
    bl_label = "Bake PRT"
    bl_options = {"REGISTER", "UNDO"}

    # Soft limits only: a script passing order=0 gets a clear error, not a silent clamp.
    order: IntProperty(name="Order", default=5, soft_min=1, soft_max=12,
                       description="SH bands: 3 captures diffuse lighting well, 5-8 sharper shadows "
                                   "(order^2 coefficients per vertex)")
    rays: IntProperty(name="Rays", default=256, soft_min=1, soft_max=4096,
                      description="Rays per vertex for shadows and bounces")
    bounces: IntProperty(name="Bounces", default=1, soft_min=0, soft_max=8,
                         description="Most interreflection bounces to simulate")
    effects: EnumProperty(name="Effects", items=EFFECT_ITEMS, default="AUTO",
                          description="Which light transport to simulate")
    use_scene_occluders: BoolProperty(
        name="Scene Occluders", default=False,
        description="Let the scene's other visible meshes cast shadows (they are not baked)")
    seed: IntProperty(name="Seed", default=0, min=0, description="Seed of the ray directions (same seed, same bake)")
    single_user: BoolProperty(
        name="Single User", default=False,
        description="Give each selected object that shares its mesh a mesh of its own, and bake every one (each then "
                    "shows its own light); off: one bake per mesh, in its first user's frame")
    apply_modifiers: BoolProperty(
        name="Apply Modifiers", default=False,
        description="Apply the modifiers into the mesh first (one undo step with the bake) and bake every shown "
                    "vertex; off: the base vertices get the transfer of their points on the shown surface")
    memory_gib: FloatProperty(
        name="Memory Budget", default=2.0, min=0.01, soft_max=16.0, unit="NONE",
        description="Most memory the bake may use, in GiB; rays are traced in chunks to stay within it")
    target: EnumProperty(name="Target", items=BAKE_TARGET_ITEMS, default="VERTICES",
                         description="Where the light is stored: at the vertices, at the texels of a lightmap, or "
                                     "where each mesh's own Target says")
    resolution: IntProperty(name="Resolution", default=512, soft_min=16, soft_max=4096,
                            description="Texels a side of the lightmap (texel target)")
    uv_map: StringProperty(name="UV Map", default="",
                           description="The lightmap UV map of a texel bake ('' picks one named for lightmaps, "
                                       "else the second, else the active)")
    adaptive: BoolProperty(name="Adaptive Texels", default=True, description=ADAPTIVE_DESCRIPTION)
    shape_keys: EnumProperty(name="Shape Keys", items=SHAPE_KEY_ITEMS, default="EACH",
                             description="Meshes with shape keys: bake the basis and each key, so the light follows "
                                         "the keys live, or only the shape shown")
    frame_step: IntProperty(name="Frame Step", default=0, min=0, soft_max=50,
                            description="Bake the surface shown every this many frames, so the light follows any "
                                        "animation (armatures, keys, modifiers) between them (0: the frame shown)")
    frame_start: IntProperty(name="Start Frame", default=0,
                             description="First frame a frame-step bake bakes (with End Frame below it: the scene's "
                                         "range)")
    frame_end: IntProperty(name="End Frame", default=-1,
                           description="Last frame a frame-step bake bakes (below Start Frame: the scene's range)")
    show_colours: BoolProperty(name="Show the Colours", default=False, options={"SKIP_SAVE"},
                               description="Show the baked colours in the 3D views at once, unlit (as Preview in "
                                           "Viewport does; undoing the bake puts the shading back)")

    @classmethod
    def poll(cls, context):
        return object_mode_poll(cls, context, "bake PRT")

    # ----------------------------------------------------------------- prepare

    def _check_settings(self):
        if not 1 <= self.order <= MAX_BAKE_ORDER:
            raise BakeInputError(f"Order must be between 1 and {MAX_BAKE_ORDER} bands, got {self.order}")
        if self.rays < 1:
            raise BakeInputError(f"Rays must be at least 1 per vertex, got {self.rays}")
        if self.bounces < 0:
            raise BakeInputError(f"Bounces must be 0 or more, got {self.bounces}")
        if self.target != "VERTICES" and not MIN_RESOLUTION <= self.resolution <= MAX_RESOLUTION:
            raise BakeInputError(f"Resolution must be between {MIN_RESOLUTION} and {MAX_RESOLUTION} texels a side, "
                                 f"got {self.resolution}")

    def _settings(self):
        return bake.Settings(order=self.order, rays=self.rays, bounces=self.bounces, effects=self.effects,
                                 seed=self.seed, memory_budget=int(self.memory_gib * 2**30))

    def _prepare(self, context):
        """Check everything and read the selection: (plans, notes). One plan bakes every
        object as shown; with shape keys baked each or with ``frame_step``, one plan per
        shape (``shape_bake``), the first the basis or the first frame."""
        self._check_settings()
        objects, twins, notes = _targets(context, self.single_user)
        self._unfit = set()
        while True:  # once more per mesh whose faces change with its shape: that one per vertex
            try:
                return self._plans(context, objects, twins, list(notes))
            except mesh_io.RowsUnfit as err:
                if err.name in self._unfit:
                    raise BakeInputError(str(err)) from err
                self._unfit.add(err.name)

    def _plans(self, context, objects, twins, notes):
        """``_prepare``'s plans. A mesh baked at several shapes keeps one set of rows in all
        (``shape_bake.key_rows``, ``frame_rows``); one whose faces change with its shape,
        per vertex."""
        if self.frame_step > 0:
            framed = [i for i, o in enumerate(objects) if self._target_of(o) == "VERTICES"]
            notes += [f"{o.name}: a texel bake bakes the frame shown" for o in objects if o not in
                      [objects[i] for i in framed]]
            try:
                frames = shape_bake.frames_to_bake(context.scene, self.frame_start, self.frame_end, self.frame_step)
            except ValueError as err:
                raise BakeInputError(str(err)) from err
            rows = shape_bake.frame_rows(context, [objects[i] for i in framed], frames)
            read = functools.partial(self._read, context, objects, twins, set(), self._fit(rows))
            plans, more = shape_bake.frame_plans(context, read, frames, framed)
        else:
            keyed = self._keyed(objects, notes)
            rows = shape_bake.key_rows(context, keyed)
            read = functools.partial(self._read, context, objects, twins, {o.name for o in keyed}, self._fit(rows))
            if not keyed:
                plan, more = read()
                return [plan], notes + more
            plans, more = shape_bake.key_plans(context, read, objects, keyed)
        try:
            shape_bake.check_memory(plans, self.order, self.bounces > 0 and self.effects in ("AUTO", "INTERREFLECTED"),
                                    self.memory_gib)
        except ValueError as err:
            raise BakeInputError(str(err)) from err
        return plans, notes + more

    def _keyed(self, objects, notes) -> list:
        """The objects whose shape keys are each baked (``shape_keys`` EACH), with notes on
        those whose keys cannot be."""
        if self.shape_keys != "EACH":
            return []
        keyed = []
        for obj in objects:
            absolute = shape_keys.absolute_note(obj)
            if absolute:
                notes.append(absolute)
            elif not shape_keys.key_blocks(obj.data):
                continue
            elif self._target_of(obj) == "TEXELS":
                notes.append(f"{obj.name}: a texel bake bakes the shape shown; its shape keys relight only when "
                             "baked at the vertices")
            elif not (self.apply_modifiers and obj.modifiers):  # applying them is refused with its own message
                keyed.append(obj)
        return keyed

    def _fit(self, rows: dict) -> dict:
        """``rows`` (name -> ``corners.Split``, None, or ``corners.UNFIT``: its faces change
        with its shape) as the reads take them: an unfit mesh (or one found so by a read,
        ``_prepare``) per vertex, marked in ``_unfit``."""
        self._unfit |= {n for n, r in rows.items() if r is corners.UNFIT}
        return {n: None if n in self._unfit else r for n, r in rows.items()}

    def _read(self, context, objects, twins, keyed_names, rows):
        """The plan of one bake of ``objects`` as they are shown now, and its notes; the
        objects named in ``keyed_names`` record a bake of every key; those named in
        ``rows`` (name -> ``corners.Split`` or None: one per vertex) keep those rows,
        every shape's alike."""
        notes = []
        light = lighting.scene_light(context.scene, self.order)
        notes += [str(p) for p in (light.problem(),) if p]
        glowing = lamp_light.emitting_objects(context.scene)
        if glowing:
            notes.append(f"Emission shaders are not lamps: the light of {', '.join(glowing[:5])}"
                         f"{f' and {len(glowing) - 5} more' if len(glowing) > 5 else ''} is not included "
                         "(light with a lamp instead)")
        if self.apply_modifiers:
            for obj in objects:
                _check_appliable(obj, self.single_user)
        depsgraph = context.evaluated_depsgraph_get()
        # Texel density follows each object's size: Resolution is the largest's.
        self._least_texels = texel_density.resolutions([o for o in objects if self._target_of(o) == "TEXELS"],
                                                       self.resolution, depsgraph)
        geoms = []
        for obj in objects:
            if self._target_of(obj) == "TEXELS":
                geom = self._read_texels(obj, depsgraph)
                notes.extend(geom.notes)
                geoms.append(geom)
                continue
            try:
                geom = mesh_io.read_geometry(obj, depsgraph, _albedo_of,
                                             every_shown=self.apply_modifiers and bool(obj.modifiers),
                                             split=rows.get(obj.name, mesh_io.FIND))
            except mesh_io.RowsUnfit:
                raise
            except ValueError as err:  # e.g. an object scaled to zero
                raise BakeInputError(f"{obj.name}: {err}") from err
            geom.rows_from = "unfit" if obj.name in self._unfit else "shapes" if obj.name in rows else ""
            notes.extend(geom.notes)
            each_key = obj.name in keyed_names
            geom.pose = shown.pose(obj, context.scene.frame_current, keys=not each_key)
            geom.signature = shown.signature(obj, keys_baked=each_key)
            if geom.pose:
                notes.append(f"{obj.name}: baked in {geom.pose} (re-bake for another pose)")
            missing = int(np.count_nonzero(~geom.valid))
            if missing:
                notes.append(f"{obj.name}: {missing} vertices have no usable normal or position; left black")
            geoms.append(geom)
        occluders, occ_p, occ_t, sizes = _occluders(context, objects, depsgraph, twins, self.use_scene_occluders)
        whole = self.bounces > 0 and self.effects in ("AUTO", "INTERREFLECTED")
        texels = any(isinstance(g, _Texels) for g in geoms)
        keys = [ray_key(obj) for obj in objects]
        layout = (_mixed_layout(geoms, occ_p, occ_t, whole, self.adaptive, keys) if texels else
                  _vertex_layout(geoms, occ_p, occ_t, whole, keys))
        return _Plan(objects, geoms, layout, light, occluders, sizes), notes

    def _target_of(self, obj) -> str:
        """VERTICES or TEXELS for ``obj``: the bake's, or its mesh's own."""
        return obj.data.prt.own_target if self.target == "MESH" else self.target

    def _read_texels(self, obj, depsgraph):
        """An object's lightmap surface, checked before a ray is traced."""
        try:
            surface = texel_io.read_surface(obj, depsgraph, self.uv_map, self.resolution, _texel_albedo_of,
                                            getattr(self, "_least_texels", {}).get(obj.name))
        except lightmap.LightmapError as err:
            raise BakeInputError(str(err)) from err
        except ValueError as err:  # e.g. an object scaled to zero
            raise BakeInputError(f"{obj.name}: {err}") from err
        side = surface.part.resolution
        self.report({"INFO"}, f"{obj.name}: texels of {surface.why}, {side} x {side}")
        return _Texels(surface, mesh_io.geometry_hash(obj.data))

    # ----------------------------------------------------------------- finish

    def _outputs(self, context, plan, result):
        """Per object: (transfer and its bounced part in its frame, float32; albedo;
        normals; colours), and the group's ray scene for the lights' shadows - all in
        memory. A texel bake's rows are its covered texels, its colours the pixels of
        its light image."""
        # Lamps need the receivers' positions and their shadows whatever the bake traced.
        group_shadows = _group_shadows(plan.group) if result.shadowed or plan.light.lamps else None
        if group_shadows is not None:
            group_shadows.bounce = result.light_bounce
        sun_shadows = group_shadows if result.shadowed else None
        g = plan.group
        out, lamp_words = [], []
        for obj, geom, rows, pick in zip(plan.objects, plan.geoms, plan.rows, plan.picks, strict=True):
            transfer = sh.rotate_all(result.transfer[pick], geom.rotation.T).astype(np.float32)
            bounced = None
            if result.bounced is not None:
                bounced = sh.rotate_all(result.bounced[pick], geom.rotation.T).astype(np.float32)
            if isinstance(geom, _Texels):
                albedo = np.asarray(g.albedo)[rows].astype(np.float32)
                normals = (np.asarray(g.normals)[rows] @ geom.rotation).astype(np.float32)
            else:
                albedo = geom.albedo[geom.rows].astype(np.float32)
                normals = (geom.normals[geom.rows] @ geom.rotation).astype(np.float32)  # the object's frame
            # A texel bake is relit a row per pixel of its image, as the live relight does it.
            rows_of_pixels = geom.pixel_rows if isinstance(geom, _Texels) else None
            spread = functools.partial(_spread, rows_of_pixels)
            surface = live.make_surface(spread(normals), spread(albedo), None if bounced is None else spread(bounced))
            directional = [relight.DirectionalLight(
                b.direction, b.irradiance, spread(sun_shadows.visible(b.direction, rows)) if sun_shadows else None)
                for b in plan.light.lights]
            near = (lamp_light.lamp_lights(group_shadows, rows, np.eye(4), geom.rotation, plan.light.lamps,
                                           spread if rows_of_pixels is not None else None,
                                           order=self.order, limit=plan.light.max_lamps)
                    if plan.light.lamps else [])
            if near:
                lamp_words.append(f"{obj.name}: {lamp_light.counts(near)}")
                live.lamp_words[obj.name] = lamp_light.counts(near)  # what the panel shows
            else:
                live.lamp_words.pop(obj.name, None)
            rgb = relight.relit_colors(spread(transfer), plan.light.unturned, geom.rotation,
                                       context.scene.prt.exposure, lights=directional, surface=surface,
                                       light_only=context.scene.prt.color_output == "LIGHT",
                                       light_frame=plan.light.frame, lamps=near)
            out.append((transfer, bounced, albedo, normals, rgb))
        return out, group_shadows, lamp_words

    def _write(self, plan, result, outputs):
        counts = plan.counts()
        for obj, geom, matrix, (transfer, bounced, albedo, normals, rgb) in zip(plan.objects, plan.geoms,
                                                                                 plan.matrices, outputs, strict=True):
            if self.single_user and obj.data.users > 1:
                obj.data = obj.data.copy()  # a mesh of its own, to hold its own bake
                self.report({"INFO"}, f"{obj.name}: now has a mesh of its own, '{obj.data.name}'")
            mesh = obj.data
            if self.apply_modifiers and obj.modifiers:
                applied = _apply_modifiers(obj)
                self.report({"INFO"}, f"{obj.name}: applied {applied} into the mesh, so every shown vertex is "
                                      f"baked ({len(mesh.vertices):,})")
                geom.geometry_hash = mesh_io.geometry_hash(mesh)
                geom.signature = shown.signature(obj)  # no modifiers left to change
            if isinstance(geom, _Texels):
                _write_texels(mesh, geom, transfer, albedo, bounced, normals, rgb)
            else:
                texel_io.clear(mesh)
                mesh_io.write_transfer(mesh, transfer, albedo, bounced, normals, geom.split)
                mesh_io.write_colors(mesh, rgb, split=geom.split)
                _record_target(mesh.prt, "VERTICES", 0, "", 0)
            live.forget(mesh)
            rec = mesh.prt
            rec.order, rec.channels = self.order, result.channels
            rec.rays = self.rays if result.rays_traced else 0
            rec.bounces = result.bounces
            rec.effects, rec.reason, rec.seed = result.effects, result.reason, self.seed
            rec.ray_key = ray_key(obj)
            rec.seconds = result.seconds
            rec.vertex_count = len(mesh.vertices)
            rec.geometry_hash = geom.geometry_hash
            rec.baked_at = time.strftime("%Y-%m-%dT%H:%M:%S")
            rec.summary = _summary(obj.name if len(plan.objects) == 1 else f"{obj.name} (group of {len(plan.objects)})",
                                   result, counts, self.rays) + _domain_words(geom)
            rec.shadowed = result.shadowed
            rec.shown_vertices = 0 if isinstance(geom, _Texels) else geom.shown_vertices
            rec.pose = geom.pose
            rec.shown_signature = geom.signature
            rec.bake_matrix = [float(x) for row in matrix for x in row]
            rec.group = plan.record
            rec.shapes = ""  # one shape baked (``_write_shapes`` records a bake of every key)
            rec.is_baked = True

    def _complete(self, context, plans, notes, job):
        plan, result = plans[0], job.results[0]
        outputs, group_shadows, lamp_words = self._outputs(context, plan, result)
        shaped = shape_bake.outputs(plans, job.results, {i: outputs[i][:2] for i in plan.posed})
        self._write(plan, result, outputs)  # everything is computed: now, and only now, write
        for index, arrays in shaped.items():
            shape_bake.write(plan.objects[index], arrays, plans, job.results, index)
        if group_shadows is not None:
            shadows.keep(plan.record, group_shadows, plan.objects, plan.rows, plan.spans())
        followed, why_not = _follow_moves(plans, job)
        notes += [why_not] if why_not else []
        moved_meanwhile = live.catch_up(context.scene) if followed else []
        if shaped:
            notes += [str(p) for p in shape_bake.relight(context, [plan.objects[i] for i in shaped])]
            for index in shaped:
                self.report({"INFO"}, shape_bake.words(plan.objects[index], plans, job.results, index))
        for n in notes:
            self.report({"WARNING"}, n)
        if plan.light.path:
            self.report({"INFO"}, f"Light: {plan.light.path}")
        if plan.light.lights:
            self.report({"INFO"}, f"Bright lights: {plan.light.describe()}")
        for words in lamp_words:
            self.report({"INFO"}, f"Lamps: {words}")
        if followed:
            self.report({"INFO"}, f"Moves followed: when {_movers(plan)} moves, the shadows between them move with it")
        if moved_meanwhile:
            self.report({"INFO"}, f"Moved while baking: the light of {', '.join(o.name for o in moved_meanwhile)} "
                                  "follows where everything stands now")
        self.report({"INFO"}, plan.objects[0].data.prt.summary if len(plan.objects) == 1 else
                    _summary(f"{len(plan.objects)} meshes", result, plan.counts(), self.rays))
        if self.show_colours and viewport.show(list(viewport.views(context)), plan.objects):
            self.report({"INFO"}, "Showing the PRT colours in the 3D views, unlit (Preview in Viewport again, or "
                                  "undo the bake, puts the shading back)")
        return {"FINISHED"}

    # --------------------------------------------------------------------- run

    def execute(self, context):
        try:
            plans, notes = self._prepare(context)
            job = shape_bake.Chain([p.group for p in plans], self._settings(), keep=_followable(plans)[0])
            _drive(job, printing=bpy.app.background)
        except (BakeInputError, lighting.LightingError, bake.BakeError, raytrace.RaytraceUnavailable) as err:
            self.report({"ERROR"}, str(err))
            return {"CANCELLED"}
        return self._complete(context, plans, notes, job)

    def invoke(self, context, event):
        if bpy.app.background or context.window is None:
            return self.execute(context)
        try:
            self._plans, self._notes = self._prepare(context)
            self._job = shape_bake.Chain([p.group for p in self._plans], self._settings(),
                                         keep=_followable(self._plans)[0])
        except (BakeInputError, lighting.LightingError, bake.BakeError, raytrace.RaytraceUnavailable) as err:
            self.report({"ERROR"}, str(err))
            return {"CANCELLED"}
        self._steps = self._job.steps()
        self._started = time.perf_counter()
        wm = context.window_manager
        wm.progress_begin(0, 100)
        self._timer = wm.event_timer_add(0.05, window=context.window)
        wm.modal_handler_add(self)
        return {"RUNNING_MODAL"}

    def modal(self, context, event):
        if event.type == "ESC":
            self._end_modal(context)
            self._steps.close()
            self.report({"WARNING"}, "PRT bake cancelled: nothing was changed")
            return {"CANCELLED"}
        if event.type != "TIMER":
            return {"PASS_THROUGH"}
        try:
            finished, fraction = _advance(self._steps, seconds=0.1)
        except (bake.BakeError, raytrace.RaytraceUnavailable) as err:
            self._end_modal(context)
            self.report({"ERROR"}, str(err))
            return {"CANCELLED"}
        context.window_manager.progress_update(int(100 * fraction))
        context.workspace.status_text_set(_status(self._job, self._started, fraction))
        if not finished:
            return {"RUNNING_MODAL"}
        self._end_modal(context)
        return self._complete(context, self._plans, self._notes, self._job)

    def _end_modal(self, context):
        wm = context.window_manager
        wm.event_timer_remove(self._timer)
        wm.progress_end()
        context.workspace.status_text_set(None)


# ----------------------------------------------------------------------- helpers

def _followable(plans) -> tuple[bool, str]:
    """(whether the bake of ``plans`` can follow its members' and occluders' moves, why
    not): a vertex bake of two or more meshes, or of one with occluders, of one shape,
    with shadows."""
    plan = plans[0]
    if len(plan.objects) + len(plan.occluders) < 2:
        return False, ""  # alone, a mesh's move changes nothing of its light but its turn
    if len(plans) > 1 and isinstance(plans[1].sample, int):
        return False, ("a bake of several frames: at each frame baked the shadows are that frame's, blended "
                       "between them; meshes that only move need no Frame Step, and then their moves are followed")
    if len(plans) > 1:
        return False, "a bake of several shapes (keys)"
    if plan.group.surface is not None and plan.group.surface.refine is not None:
        return False, "adaptive texels are not followed: bake with Adaptive Texels off to follow them"
    return True, ""


def _follow_moves(plans, job) -> tuple[bool, str]:
    """Keep the group's bake to follow its members' moves (``live.moves``): (whether it
    is followed, else why not, '' when there is nothing to say)."""
    plan = plans[0]
    live_moves.forget(json.loads(plan.record)["key"])
    can, why = _followable(plans)
    if can and (job.first is None or job.first.kept is None):
        can, why = False, ""  # no ray traced: nothing can shadow another member
    if not can:
        return False, (f"Moving these meshes will not move their shadows on each other ({why}): re-bake after "
                       "moving them") if why else ""
    if plan.group.surface is None:
        members = _members([(g.shown, len(g.triangles)) for g in plan.geoms])
    else:  # texels among them: receivers apart from the surface rays meet
        receivers = [len(g.samples.texels) if isinstance(g, _Texels) else g.shown for g in plan.geoms]
        sizes = [(len(g.surface.part.positions), len(g.surface.part.triangles)) if isinstance(g, _Texels) else
                 (g.shown, len(g.triangles)) for g in plan.geoms]
        first_rows = np.cumsum([0] + receivers)
        members = [dataclasses.replace(m, first_row=int(first_rows[i]), rows=receivers[i])
                   for i, m in enumerate(_members(sizes))]
    occluders = _members(plan.occluder_sizes)
    live_moves.keep(plan.record, moves.Follow(job.first, plan.group, members, occluders), plan.objects, plan.picks,
                    plan.matrices)
    return True, ""


def _movers(plan) -> str:
    """What moves, in the words of the report of a bake that follows moves."""
    meshes, occluders = len(plan.objects), len(plan.occluders)
    baked = "this mesh" if meshes == 1 else f"one of these {meshes} meshes"
    if not occluders:
        return baked
    beside = "the occluder" if occluders == 1 else f"one of the {occluders} occluders"
    return f"{baked} or {beside} beside {'it' if meshes == 1 else 'them'}"


def _members(sizes) -> list:
    """``prt.moves.Member`` of parts laid one after another, each (vertices, triangles)."""
    vertices = np.cumsum([0] + [v for v, _ in sizes])
    triangles = np.cumsum([0] + [t for _, t in sizes])
    return [moves.Member(int(vertices[i]), v, int(triangles[i]), t) for i, (v, t) in enumerate(sizes)]

def _spread(pixel_rows, per_row):
    """Per-texel rows as per-pixel rows of a light image (``pixel_rows``), or as they are
    for a vertex bake (None)."""
    return per_row if pixel_rows is None else np.asarray(per_row)[pixel_rows]


def _record_target(rec, target: str, resolution: int, uv_map: str, texel_count: int) -> None:
    rec.target, rec.resolution, rec.uv_map, rec.texel_count = target, resolution, uv_map, texel_count
    if target == "VERTICES":
        rec.image = None  # a texel bake's light image, no longer relit


def _write_texels(mesh, geom, transfer, albedo, bounced, normals, rgb) -> None:
    """A texel bake's arrays on the mesh (any vertex bake's removed, with its PRT colours)
    and its light in the light image, packed."""
    mesh_io.clear_transfer(mesh)
    colors = mesh.color_attributes.get(mesh_io.COLOR_ATTRIBUTE)
    if colors is not None and not mesh_io.color_target_problem(mesh):
        mesh.color_attributes.remove(colors)  # a vertex bake's colours, no longer relit
    samples = geom.samples
    rows = geom.pixel_rows
    texel_io.write(mesh, {"transfer": transfer, "bounced": bounced, "albedo": albedo, "normal": normals,
                          "texel": samples.texels, "triangle": samples.triangles,
                          "barycentric": samples.barycentric, "pixel_row": rows})
    image = texel_io.light_image(mesh, samples.resolution)
    texel_io.write_image(image, texel_io.rgba(rgb))
    image.pack()
    _record_target(mesh.prt, "TEXELS", samples.resolution, geom.surface.uv_name, len(samples.texels))


def _advance(steps, seconds):
    """Run the bake generator for about ``seconds``: (finished, last progress 0..1)."""
    end = time.perf_counter() + seconds
    fraction = 0.0
    while time.perf_counter() < end:
        try:
            fraction = next(steps)
        except StopIteration:
            return True, 1.0
    return False, fraction


def _drive(job, printing: bool):
    """Run a bake to the end; in background mode print progress about once a second."""
    started = last = time.perf_counter()
    for fraction in job.steps():
        now = time.perf_counter()
        if printing and now - last >= 1.0:
            last = now
            print(f"PRT bake: {_status(job, started, fraction)}", flush=True)


def _status(job, started, fraction):
    seconds = time.perf_counter() - started
    rate = job.rays_traced / max(job.ray_seconds, 1e-9) / 1e6
    share = fraction or 0.0
    left_text = f", {seconds * (1.0 - share) / share:.0f} s left" if share > 0.01 else ""
    return f"{100 * share:.0f}%, {job.rays_traced:,} rays at {rate:.1f} M rays/s{left_text} (Esc cancels)"


def _domain_words(geom) -> str:
    """Where a vertex bake keeps its light, in words: per vertex, or per face corner."""
    if isinstance(geom, _Texels):
        return ""
    split, source = geom.split, geom.rows_from
    if source == "unfit":
        return ("; light per vertex (its faces change with its shape, a modifier's doing, so no one set of rows "
                "per vertex and normal fits every shape's corners)")
    shapes = " of its shapes" if source else ""
    if split is None:
        return f"; light per vertex (the shading{shapes} does not split at any vertex)"
    kept = "; every shape keeps these rows, one per normal a vertex has in any of them" if source else ""
    return (f"; light per face corner: the shading{shapes} splits at {split.split_vertices:,} of "
            f"{split.vertices:,} vertices (flat faces, sharp edges or custom normals), so {split.rows:,} rows, one "
            f"per vertex and normal{kept}")


def _summary(name, result, counts, rays):
    vertices, texels = counts
    what = " and ".join(f"{n:,} {kind}" for n, kind in ((vertices, "vertices"), (texels, "texels")) if n) or "nothing"
    rays_text = f"{what} x {rays} rays" if result.rays_traced else f"{what}, no rays"
    if result.rays_traced and result.interpolated:
        rays_text += (f" ({texels - result.interpolated:,} texels traced, {result.interpolated:,} interpolated "
                      "from neighbours that agree)")
    return f"{name}: {result.effects} ({result.reason}); {rays_text} in {result.seconds:.2f} s"


CLASSES = (PRT_OT_bake,)
