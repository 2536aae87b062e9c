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

LIGHT_SOURCES = [
    ("WORLD", "World", "Light with the scene World's Environment Texture, its Mapping rotation "
     "and Background strength (a plain Background colour lights uniformly)", "WORLD", 0),
    ("IMAGE", "Image", "Light with an equirectangular HDRI image chosen here", "IMAGE_DATA", 1),
]


class PRT_SceneSettings(bpy.types.PropertyGroup):
    """Lighting used to relight baked meshes (world space)."""

    light_source: EnumProperty(
        name="Source", items=LIGHT_SOURCES, default="WORLD",
        description="Where the environment lighting comes from",
    )
    image: PointerProperty(
        name="HDRI", type=bpy.types.Image,
        description="Equirectangular environment image (linear HDR, or 8-bit sRGB) used when the source is Image",
    )
    rotation: FloatVectorProperty(
        name="Rotation", size=3, subtype="EULER", unit="ROTATION", default=(0.0, 0.0, 0.0),
        description="Turns the environment, Euler XYZ, with the meaning of a World Mapping node's Rotation "
                    "(for the World source it applies on top of the World's own Mapping)",
    )
    strength: FloatProperty(
        name="Strength", default=1.0, min=0.0, soft_max=10.0,
        description="Multiplies the environment's radiance (on top of the World's Background strength)",
    )
    exposure: FloatProperty(
        name="Exposure", default=0.0, soft_min=-10.0, soft_max=10.0,
        description="Scales the relit colours by 2^exposure (stops)",
    )


class PRT_BakeRecord(bpy.types.PropertyGroup):
    """What was baked into this mesh's ``_prt_`` attributes, and how."""

    order: IntProperty(name="Order", default=0, min=0, description="SH bands baked (0: not baked)")
    channels: IntProperty(name="Channels", default=1, min=1, max=3, description="1: grey transfer, 3: RGB transfer")
    rays: IntProperty(name="Rays", default=0, min=0, description="Rays per vertex that were shot (0: analytic)")
    bounces: IntProperty(name="Bounces", default=0, min=0, description="Interreflection bounces baked")
    effects: StringProperty(name="Effects", default="", description="What was simulated")
    reason: StringProperty(name="Why", default="", description="Why those effects were chosen")
    seed: IntProperty(name="Seed", default=0, description="Seed of the ray directions")
    seconds: FloatProperty(name="Seconds", default=0.0, description="Wall time of the bake")
    vertex_count: IntProperty(name="Vertices", default=0, description="Vertex count at bake time")
    geometry_hash: StringProperty(name="Geometry hash", default="", description="Hash of the baked geometry, to detect a stale bake")
    baked_at: StringProperty(name="Baked at", default="", description="When the bake was made (local time, ISO 8601)")
    summary: StringProperty(name="Summary", default="", description="One line on the bake, as reported")
    is_baked: BoolProperty(name="Baked", default=False, description="Whether this mesh holds a PRT bake")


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
