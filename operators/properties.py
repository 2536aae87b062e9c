"""Blender-side settings: ``Scene.prt`` (the lighting) and ``Mesh.prt`` (the bake record).

The bake record lives on the mesh because the transfer does: it is mesh data, stored in
the object's local (rotation) frame, so objects sharing a mesh share one bake.
"""

import bpy
from bpy.props import (
    BoolProperty,
    EnumProperty,
    FloatProperty,
    FloatVectorProperty,
    IntProperty,
    PointerProperty,
    StringProperty,
)

from ..prt import bake, sh
from .live import relight as live

LIGHT_SOURCE_ITEMS = [
    ("WORLD", "World", "Light with the scene World's Environment Texture, its Mapping rotation "
     "and Background strength (a plain Background colour lights uniformly)", "WORLD", 0),
    ("IMAGE", "Image", "Light with an equirectangular HDRI image chosen here", "IMAGE_DATA", 1),
]


WINDOW_ITEMS = [
    ("NONE", "None", "No ringing window: the lighting as projected"),
    ("HANNING", "Hanning", "Hanning window over the bands (Sloan 2008): smooth, strong damping"),
    ("LANCZOS", "Lanczos", "Lanczos (sinc) window over the bands: keeps more detail"),
    ("SLOAN", "Sloan", "Sloan's lambda: the least-squares fit with the smallest Laplacian (SHReduceRinging)"),
]


EXTRACTION_ITEMS = [
    ("AUTO", "Auto", "Take the compact bright lights (suns, lamps) out of the HDRI and light them exactly, with "
     "per-vertex shadows; a smooth sky has none"),
    ("NONE", "None", "Everything in the SH, as projected"),
]

COLOR_OUTPUT_ITEMS = [
    ("RADIANCE", "Radiance", "The light leaving the surface: what the object looks like (the albedo in it)"),
    ("LIGHT", "Light", "The light arriving (outgoing radiance over the albedo), as a lightmap holds it: multiply it by "
     "the texture at full resolution (the PRT material's Light mode, the glTF export's base colour)"),
]

EFFECT_ITEMS = [
    ("AUTO", "Auto", "Simulate only what the scene calls for, and say why"),
    ("UNSHADOWED", "Cosine only", "Diffuse cosine transfer, no shadows (no rays)"),
    ("SHADOWED", "Shadows", "Cosine transfer with self-shadowing"),
    ("INTERREFLECTED", "Shadows + bounces", "Self-shadowing and diffuse interreflections"),
]

TARGET_ITEMS = [
    ("VERTICES", "Vertices", "Store the light at the vertices (the PRT colour attribute): as fine as the mesh"),
    ("TEXELS", "Texels", "Store the light at the texels of a lightmap UV map (the light image): shadows and bounces "
     "inside large faces, for low-poly meshes"),
]

BAKE_TARGET_ITEMS = TARGET_ITEMS + [
    ("MESH", "Each Mesh's Own", "Each mesh where its own Target (the Bake panel, for the active mesh) says: a "
     "character at its vertices and its floor at its texels, baked together"),
]

SHAPE_KEY_ITEMS = [
    ("EACH", "Each Key", "Bake the basis and every shape key at value 1 alone, so the light follows the keys' "
     "values live (sliders, drivers, animation): one transfer per key"),
    ("SHOWN", "Shape Shown", "Bake only the shape shown now; a change of a key's value later is lit as baked"),
]

ADAPTIVE_DESCRIPTION = (
    "Texel bakes: trace every 8th texel first, then interpolate each texel between them whose neighbours lie on "
    "one smooth surface and agree, and whose own probe of its rays agrees with them (off: every texel traces "
    "all its rays, and the shadows between meshes baked together follow their moves)")

MAX_BAKE_ORDER = 30  # 900 attributes per mesh; beyond this nothing diffuse changes

# The enums name exactly what the core accepts.
assert [item[0] for item in EFFECT_ITEMS] == list(bake.EFFECTS)
assert [item[0].lower() for item in WINDOW_ITEMS] == list(sh.WINDOW_KINDS)


def _relight(settings, context):
    live.on_light_change(settings, context)


class PRT_SceneSettings(bpy.types.PropertyGroup):
    """Lighting used to relight baked meshes (world space)."""

    light_source: EnumProperty(
        name="Source", items=LIGHT_SOURCE_ITEMS, default="WORLD", update=_relight,
        description="Where the environment lighting comes from",
    )
    image: PointerProperty(
        name="HDRI", type=bpy.types.Image, update=_relight,
        description="Equirectangular environment image (linear HDR, or 8-bit sRGB) used when the source is Image",
    )
    rotation: FloatVectorProperty(
        name="Rotation", size=3, subtype="EULER", unit="ROTATION", default=(0.0, 0.0, 0.0), update=_relight,
        description="Turns the environment, Euler XYZ, with the meaning of a World Mapping node's Rotation "
                    "(for the World source it applies on top of the World's own Mapping)",
    )
    strength: FloatProperty(
        name="Strength", default=1.0, min=0.0, soft_max=10.0, update=_relight,
        description="Multiplies the environment's radiance (on top of the World's Background strength)",
    )
    exposure: FloatProperty(
        name="Exposure", default=0.0, soft_min=-10.0, soft_max=10.0, update=_relight,
        description="Scales the relit colours by 2^exposure (stops)",
    )
    window: EnumProperty(
        name="Ringing Window", items=WINDOW_ITEMS, default="NONE", update=_relight,
        description="Damps the ripples (and negative light) that cutting an HDRI to a few SH bands leaves",
    )
    window_strength: FloatProperty(
        name="Window Strength", default=1.0, min=0.0, max=1.0, subtype="FACTOR", update=_relight,
        description="1: the window at its usual width; smaller: milder; 0: no window",
    )
    color_output: EnumProperty(
        name="Colours", items=COLOR_OUTPUT_ITEMS, default="RADIANCE", update=_relight,
        description="What the PRT colours hold: the light leaving the surface, or the light arriving",
    )
    light_extraction: EnumProperty(
        name="Bright Lights", items=EXTRACTION_ITEMS, default="AUTO", update=_relight,
        description="A small, very bright light casts a hard shadow no SH order holds: take it out of the SH "
                    "and light it exactly",
    )
    max_lights: IntProperty(
        name="Max Lights", default=4, min=0, max=16, update=_relight,
        description="Most bright lights taken out of the HDRI, brightest first",
    )
    use_sun_lamps: BoolProperty(
        name="Lamps", default=True, update=_relight,
        description="Visible lamps light the baked objects too, as in Cycles: Sun lamps (W/m^2) and Point, Spot "
                    "and Area lamps (W), each at every vertex's own position, with their shadows",
    )
    # The switch's name since lamps other than suns light too; files saved before keep
    # their setting, which lives on in use_sun_lamps.
    use_lamps: BoolProperty(
        name="Lamps", get=lambda self: self.use_sun_lamps,
        set=lambda self, value: setattr(self, "use_sun_lamps", value),
        description="Visible lamps light the baked objects too, as in Cycles: Sun lamps (W/m^2) and Point, Spot "
                    "and Area lamps (W), each at every vertex's own position, with their shadows",
    )
    max_lamps: IntProperty(
        name="Exact Lamps", default=8, min=0, soft_max=64, update=_relight,
        description="Point, Spot and Area lamps lit exactly per object, those giving it most light; the rest "
                    "go through SH light probes around it (soft shadows and bounces from the bake, no rays)",
    )
    bake_order: IntProperty(
        name="Order", default=5, min=1, max=MAX_BAKE_ORDER, soft_max=12,
        description="SH bands to bake: 3 captures diffuse light well, 5-8 sharper shadows",
    )
    bake_rays: IntProperty(name="Rays", default=256, min=1, soft_max=4096, description="Rays per vertex")
    bake_bounces: IntProperty(name="Bounces", default=1, min=0, soft_max=8,
                              description="Most interreflection bounces (Auto stops earlier when they stop mattering)")
    bake_effects: EnumProperty(name="Effects", items=EFFECT_ITEMS, default="AUTO",
                               description="Which light transport to simulate")
    bake_apply_modifiers: BoolProperty(
        name="Apply Modifiers", default=False,
        description="Apply the modifiers into the mesh first and bake every shown vertex (off: the base vertices get "
                    "the transfer of their points on the shown surface)",
    )
    bake_target: EnumProperty(name="Target", items=BAKE_TARGET_ITEMS, default="VERTICES",
                              description="Where the bake stores the light")
    bake_resolution: IntProperty(name="Resolution", default=512, min=8, max=8192, soft_max=4096,
                                 description="Texels a side of the lightmap")
    bake_adaptive: BoolProperty(name="Adaptive Texels", default=True, description=ADAPTIVE_DESCRIPTION)
    bake_uv_map: StringProperty(name="UV Map", default="",
                                description="The lightmap UV map ('' picks one named for lightmaps, e.g. Lightmap "
                                            "or UVMap_Lightmap, else the second, else the active)")
    bake_occluders: BoolProperty(
        name="Scene Occluders", default=False,
        description="Let the scene's other visible meshes cast shadows (they are not baked)",
    )
    bake_shape_keys: EnumProperty(name="Shape Keys", items=SHAPE_KEY_ITEMS, default="EACH",
                                  description="For meshes with shape keys: bake each key, so the light follows "
                                              "them, or only the shape shown")
    bake_frame_step: IntProperty(name="Frame Step", default=0, min=0, soft_max=50,
                                 description="Bake the surface shown every this many frames of the scene's range, "
                                             "so the light follows any animation between them (0: the frame shown)")


class PRT_BakeRecord(bpy.types.PropertyGroup):
    """What was baked into this mesh's ``_prt_`` attributes, and how."""

    order: IntProperty(name="Order", default=0, min=0, description="SH bands baked (0: not baked)")
    channels: IntProperty(name="Channels", default=1, min=1, max=3, description="1: grey transfer, 3: RGB transfer")
    rays: IntProperty(name="Rays", default=0, min=0, description="Rays per vertex that were shot (0: analytic)")
    bounces: IntProperty(name="Bounces", default=0, min=0, description="Interreflection bounces baked")
    effects: StringProperty(name="Effects", default="", description="What was simulated")
    reason: StringProperty(name="Why", default="", description="Why those effects were chosen")
    seed: IntProperty(name="Seed", default=0, description="Seed of the ray directions")
    ray_key: IntProperty(
        name="Ray Key", default=-1, min=-1,
        description="This mesh's part of its rays' seed: set from its object's name at its first bake and kept, so "
                    "a copy or a renamed object keeps its rays (-1: not baked yet)")
    seconds: FloatProperty(name="Seconds", default=0.0, description="Wall time of the bake")
    vertex_count: IntProperty(name="Vertices", default=0, description="Vertex count at bake time")
    geometry_hash: StringProperty(name="Geometry hash", default="",
                                  description="Hash of the baked geometry, to detect a stale bake")
    baked_at: StringProperty(name="Baked at", default="", description="When the bake was made (local time, ISO 8601)")
    summary: StringProperty(name="Summary", default="", description="One line on the bake, as reported")
    is_baked: BoolProperty(name="Baked", default=False, description="Whether this mesh holds a PRT bake")
    pose: StringProperty(name="Pose", default="",
                         description="The pose the bake saw (shape keys, armatures, frame), '' when none posed it")
    shown_signature: StringProperty(
        name="Shown Signature", default="",
        description="The modifiers' settings and shape keys at bake time (JSON), to say when the surface shown "
                    "has changed ('' for bakes before it was recorded)")
    shown_vertices: IntProperty(name="Shown Vertices", default=0, min=0,
                                description="Vertices of the surface the modifiers showed at bake time")
    shadowed: BoolProperty(name="Shadowed", default=False,
                           description="Shadows were traced: directional lights get per-vertex visibility")
    bake_matrix: FloatVectorProperty(
        name="Bake Matrix", size=16, default=(1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1),
        description="The baked object's world matrix at bake time (rows)")
    own_target: EnumProperty(name="Own Target", items=TARGET_ITEMS, default="VERTICES",
                             description="Where this mesh's light is stored when a bake's Target is Each Mesh's Own")
    target: StringProperty(name="Target", default="VERTICES",
                           description="Where the light is stored: VERTICES (the _prt_ attributes, the PRT colours) "
                                       "or TEXELS (the lightmap's texels, the light image)")
    resolution: IntProperty(name="Resolution", default=0, min=0,
                            description="Texels a side of a texel bake's lightmap (0: a vertex bake)")
    uv_map: StringProperty(name="UV Map", default="", description="The UV map a texel bake's lightmap uses")
    texel_count: IntProperty(name="Texels", default=0, min=0, description="Covered texels a texel bake holds")
    image: PointerProperty(name="Light Image", type=bpy.types.Image,
                           description="A texel bake's relit light per texel: float, linear, resolution square, in "
                                       "the Colours output's meaning, updated live")
    shapes: StringProperty(name="Shapes", default="",
                           description="The shapes baked besides the basis, as JSON: each shape key's name and "
                                       "fingerprint ('' : one shape baked)")
    group: StringProperty(name="Group", default="",
                          description="The bake's group as JSON: the objects baked together and the occluders, "
                                      "with their world matrices at bake time")


CLASSES = (PRT_SceneSettings, PRT_BakeRecord)


def register():
    for cls in CLASSES:
        bpy.utils.register_class(cls)
    bpy.types.Scene.prt = PointerProperty(type=PRT_SceneSettings)
    bpy.types.Mesh.prt = PointerProperty(type=PRT_BakeRecord)


def unregister():
    del bpy.types.Mesh.prt
    del bpy.types.Scene.prt
    for cls in reversed(CLASSES):
        bpy.utils.unregister_class(cls)
