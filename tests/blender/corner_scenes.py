"""Meshes whose shading splits, and Cycles' light per face corner: shared by the tests
of light per corner (``test_hard_edges``, ``test_hard_edges_shapes``)."""

import bpy
import numpy as np

import scenes


def flat_box(levels=3):
    """The default cube, subdivided (simple) ``levels`` times, flat-shaded: 386 vertices
    at three, each on an edge or corner with two or three normals."""
    bpy.ops.mesh.primitive_cube_add()
    obj = bpy.context.active_object
    mod = obj.modifiers.new("Subdivision", "SUBSURF")
    mod.subdivision_type, mod.levels = "SIMPLE", levels
    bpy.ops.object.modifier_apply(modifier=mod.name)
    obj.data.shade_flat()
    scenes.white_diffuse(obj, (0.8, 0.8, 0.8))
    return obj


def cylinder(segments=16):
    """Smooth sides and flat caps: the side's vertices split (side and cap), no other."""
    bpy.ops.mesh.primitive_cylinder_add(vertices=segments)
    obj = bpy.context.active_object
    obj.data.shade_smooth()
    for edge in obj.data.edges:  # the rims are sharp
        a, b = (obj.data.vertices[i].co for i in edge.vertices)
        edge.use_edge_sharp = abs(a.z - b.z) < 1e-6
    scenes.white_diffuse(obj, (0.8, 0.8, 0.8))
    return obj


def turned_forest(scene):
    scenes.world_with_hdri(scene, "forest", rotation=(0.3, 0.2, 1.0))
    scene.prt.light_source = "WORLD"


def bake(obj, **settings):
    scenes.select_only(obj)
    assert bpy.ops.prt.bake(**settings) == {"FINISHED"}


def corner_colors(mesh, name="PRT") -> np.ndarray:
    attr = mesh.color_attributes[name]
    assert attr.domain == "CORNER"
    out = np.empty(len(attr.data) * 4, dtype=np.float32)
    attr.data.foreach_get("color", out)
    return out.reshape(-1, 4)[:, :3].astype(np.float64)


def cycles_corners(scene, obj, samples=512) -> np.ndarray:
    """Cycles' diffuse bake (direct, colour) of ``obj`` into a CORNER colour attribute."""
    mesh = obj.data
    previous = mesh.color_attributes.active_color_name
    attr = mesh.color_attributes.new("CYCLES", "FLOAT_COLOR", "CORNER")
    mesh.color_attributes.active_color = attr
    scene.render.engine = "CYCLES"
    scene.cycles.device, scene.cycles.samples, scene.cycles.use_adaptive_sampling = "CPU", samples, False
    scene.render.bake.target = "VERTEX_COLORS"
    scenes.select_only(obj)
    bpy.ops.object.bake(type="DIFFUSE", pass_filter={"DIRECT", "COLOR"})
    result = corner_colors(mesh, "CYCLES")
    mesh.color_attributes.remove(mesh.color_attributes["CYCLES"])
    mesh.color_attributes.active_color = mesh.color_attributes[previous]
    return result
