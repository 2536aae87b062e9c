"""Bake what is shown: the transfer is computed on the surface the modifiers show, and the
base vertices get the transfer of their points on it (or, with apply_modifiers, every
shown vertex is baked)."""

import json
import sys

import bpy
import numpy as np
import pytest

import scenes
from installed import MODULE


def _transfer(mesh, order):
    out = np.empty((len(mesh.vertices), order * order), dtype=np.float32)
    for j in range(order * order):
        mesh.attributes[f"_prt_{j:03d}"].data.foreach_get("value", out[:, j])
    return out


def _geometry_nodes(kind):
    """A geometry-nodes group: Group Input -> ``kind`` -> Group Output."""
    tree = bpy.data.node_groups.new(kind, "GeometryNodeTree")
    tree.interface.new_socket("Geometry", in_out="INPUT", socket_type="NodeSocketGeometry")
    tree.interface.new_socket("Geometry", in_out="OUTPUT", socket_type="NodeSocketGeometry")
    source, sink = tree.nodes.new("NodeGroupInput"), tree.nodes.new("NodeGroupOutput")
    node = tree.nodes.new(kind)
    tree.links.new(source.outputs[0], node.inputs[0])
    tree.links.new(node.outputs[0], sink.inputs[0])
    return tree


def _add(obj, kind):
    if kind == "NODES":
        obj.modifiers.new("GN", "NODES").node_group = _geometry_nodes("GeometryNodeSubdivideMesh")
        return
    mod = obj.modifiers.new(kind.title(), kind)
    if kind == "SUBSURF":
        mod.levels = 2
    if kind == "SOLIDIFY":
        mod.thickness = 0.05


def _suzanne(*modifiers, name="Suzanne"):
    obj = scenes.suzanne(levels=0, albedo=0.8)
    obj.name = name
    for kind in modifiers:
        _add(obj, kind)
    return obj


@pytest.mark.parametrize("modifiers", [("SUBSURF",), ("MIRROR",), ("SOLIDIFY",), ("ARRAY",), ("NODES",),
                                       ("SUBSURF", "SOLIDIFY")])
def test_base_vertices_get_the_shown_surfaces_transfer(scene, modifiers):
    """A base vertex's transfer is, to the bit, what a bake of the applied mesh gives at
    the vertex it became (the same rays: a vertex's rays depend on its place on the
    shown surface, its object's ray key and its id, not on which vertices bake with it).
    The applied one is a copy of the kept one after its bake, so it keeps its ray key."""
    scenes.world_with_hdri(scene, "forest")
    kept = _suzanne(*modifiers, name="Kept")
    count = len(kept.data.vertices)
    settings = dict(order=3, effects="SHADOWED", rays=64)
    scenes.select_only(kept)
    assert bpy.ops.prt.bake(**settings) == {"FINISHED"}
    applied = kept.copy()  # in the same place: the same rays
    applied.data, applied.name = kept.data.copy(), "Applied"
    scene.collection.objects.link(applied)
    shown = len(kept.evaluated_get(bpy.context.evaluated_depsgraph_get()).data.vertices)
    assert kept.modifiers and len(kept.data.vertices) == count and kept.data.prt.shown_vertices == shown
    scenes.select_only(applied)
    assert bpy.ops.prt.bake(apply_modifiers=True, **settings) == {"FINISHED"}
    assert not applied.modifiers and len(applied.data.vertices) == shown == applied.data.prt.shown_vertices
    # these modifiers put the original vertices first, in order
    np.testing.assert_array_equal(_transfer(kept.data, 3), _transfer(applied.data, 3)[:count])
    assert "_prt_key" not in kept.data.attributes  # the bake's temporary keys are gone


def test_a_modifier_that_keeps_no_base_vertex_bakes_the_base_mesh_and_says_so(scene, capfd):
    scenes.uniform_world(scene)
    obj = _suzanne()
    obj.modifiers.new("GN", "NODES").node_group = _geometry_nodes("GeometryNodeDualMesh")
    scenes.select_only(obj)
    assert bpy.ops.prt.bake(order=2, effects="SHADOWED", rays=16) == {"FINISHED"}
    assert "keep none of the base mesh's vertices" in capfd.readouterr().out
    assert np.all(np.isfinite(scenes.colors(obj.data)))


def test_the_report_says_how_many_shown_vertices_each_baked_one_stands_for(scene, capfd):
    scenes.uniform_world(scene)
    obj = _suzanne("SUBSURF")
    scenes.select_only(obj)
    assert bpy.ops.prt.bake(order=2, effects="SHADOWED", rays=16) == {"FINISHED"}
    out = capfd.readouterr().out
    assert "the modifiers show 7,958 vertices; baked at its 507 base vertices" in out and "apply_modifiers" in out


def test_apply_modifiers_refuses_a_shared_mesh_and_leaves_it_alone(scene):
    scenes.uniform_world(scene)
    obj = _suzanne("SUBSURF")
    twin = bpy.data.objects.new("Twin", obj.data)
    scene.collection.objects.link(twin)
    scenes.select_only(obj)
    with pytest.raises(RuntimeError, match="make it single-user"):
        bpy.ops.prt.bake(order=2, apply_modifiers=True)
    assert obj.modifiers and len(obj.data.vertices) == 507 and not obj.data.prt.is_baked


def test_shape_keys_bake_the_pose_shown(scene, capfd):
    """A shape key at full value moves the shown surface: the bake sees it moved (the
    normals and the shadows of the pose), not the rest mesh, and its record says so."""
    scenes.uniform_world(scene)
    obj = _suzanne()
    obj.shape_key_add(name="Basis")
    key = obj.shape_key_add(name="Squash")
    co = np.empty(len(obj.data.vertices) * 3, np.float32)
    key.data.foreach_get("co", co)
    key.data.foreach_set("co", (co.reshape(-1, 3) * np.array([1.0, 1.0, 0.2], np.float32)).ravel())
    key.value = 1.0
    scenes.select_only(obj)
    assert bpy.ops.prt.bake(order=2, effects="UNSHADOWED", shape_keys="SHOWN") == {"FINISHED"}
    squashed = _transfer(obj.data, 2)
    assert obj.data.prt.pose == "the pose at frame 1: shape keys 'Squash' 1.00"
    assert "baked in the pose at frame 1: shape keys 'Squash' 1.00 (re-bake for another pose)" in capfd.readouterr().out
    key.value = 0.0
    assert bpy.ops.prt.bake(order=2, effects="UNSHADOWED", shape_keys="SHOWN") == {"FINISHED"}
    assert np.abs(_transfer(obj.data, 2) - squashed).max() > 0.05  # the pose changed the normals
    assert obj.data.prt.pose == ""


def _reshaped(scene, obj):
    """The RESHAPED warning of a relight of ``obj`` (None without one); the colours are
    relit either way."""
    operators = sys.modules[MODULE].operators
    bpy.context.view_layer.update()  # the object's matrix, as Blender evaluates it before a relight
    done, problems = operators.live.relight.relight_objects(scene, [obj])
    assert done == [obj.name], problems
    found = [p for p in problems if p.kind is operators.problems.Kind.RESHAPED]
    return found[0].text if found else None


def test_a_changed_modifier_shape_key_or_stretch_is_reported_and_undoing_it_clears_it(scene):
    """The base mesh stays as baked, but the surface shown does not: a modifier's setting,
    one turned off, a shape key's value, a non-uniform scale each bring a RESHAPED
    warning (the colours still relight); putting it back clears it, and turning, moving
    or scaling the object uniformly never raises it."""
    scenes.uniform_world(scene)
    obj = _suzanne("SUBSURF")
    obj.shape_key_add(name="Basis")
    key = obj.shape_key_add(name="Smile")
    key.value = 1.0
    scenes.select_only(obj)
    assert bpy.ops.prt.bake(order=2, effects="UNSHADOWED", shape_keys="SHOWN") == {"FINISHED"}
    assert _reshaped(scene, obj) is None
    obj.rotation_euler = (0.3, 0.2, 1.0)
    obj.location = (1.0, 2.0, 3.0)
    obj.scale = (2.0, 2.0, 2.0)
    assert _reshaped(scene, obj) is None
    subsurf = obj.modifiers["Subsurf"]
    for owner, setting, changed, baked in ((subsurf, "levels", 1, 2), (subsurf, "show_viewport", False, True),
                                           (key, "value", 0.5, 1.0)):
        setattr(owner, setting, changed)
        assert "its modifiers or shape keys changed since the bake" in (_reshaped(scene, obj) or ""), setting
        setattr(owner, setting, baked)
        assert _reshaped(scene, obj) is None, setting
    subsurf.show_expanded = False  # how the stack is drawn is not the surface
    assert _reshaped(scene, obj) is None
    obj.scale = (2.0, 2.0, 3.0)
    assert "its non-uniform scale changed since the bake" in (_reshaped(scene, obj) or "")
    obj.scale = (4.0, 4.0, 4.0)
    assert _reshaped(scene, obj) is None


def test_the_warning_is_read_once_while_only_the_light_turns(scene, monkeypatch):
    """The relight's own colour writes are geometry updates too: they keep the object's
    RESHAPED answer, so turning the light does not read the stack again; a change of a
    modifier does."""
    live = sys.modules[MODULE].operators.live.relight
    calls = []
    real = live.reshaped_problem
    monkeypatch.setattr(live, "reshaped_problem", lambda obj: calls.append(obj.name) or real(obj))
    scenes.uniform_world(scene)
    obj = _suzanne("SUBSURF")
    scenes.select_only(obj)
    assert bpy.ops.prt.bake(order=2, effects="UNSHADOWED") == {"FINISHED"}
    for angle in (0.1, 0.2, 0.3, 0.4, 0.5):
        scene.prt.rotation = (0.0, 0.0, angle)  # relights live
        bpy.context.view_layer.update()
    assert len(calls) == 1, calls
    obj.modifiers["Subsurf"].levels = 1
    assert "modifiers or shape keys" in (_reshaped(scene, obj) or "")
    assert len(calls) == 2


def test_what_the_viewport_does_not_show_is_not_a_change_and_node_inputs_are(scene):
    """Render levels and panel states are not the viewport's surface; a geometry-nodes
    input vector is; and settings one Blender version lists and the other does not are
    compared only where both have them."""
    scenes.uniform_world(scene)
    obj = _suzanne("SUBSURF")
    tree = _geometry_nodes("GeometryNodeTransform")
    socket = tree.interface.new_socket("Offset", in_out="INPUT", socket_type="NodeSocketVector")
    group_input = next(n for n in tree.nodes if n.bl_idname == "NodeGroupInput")
    transform = next(n for n in tree.nodes if n.bl_idname == "GeometryNodeTransform")
    tree.links.new(group_input.outputs[socket.name], transform.inputs["Translation"])
    nodes = obj.modifiers.new("GN", "NODES")
    nodes.node_group = tree
    scenes.select_only(obj)
    assert bpy.ops.prt.bake(order=2, effects="UNSHADOWED") == {"FINISHED"}
    assert _reshaped(scene, obj) is None
    obj.modifiers["Subsurf"].render_levels = 4
    assert _reshaped(scene, obj) is None
    scenes.set_node_input(nodes, socket.identifier, (0.0, 0.0, 0.5))
    assert "modifiers or shape keys" in (_reshaped(scene, obj) or "")
    shown = sys.modules[MODULE].operators.data.shown
    baked = obj.data.prt.shown_signature
    record = json.loads(baked)
    record["modifiers"][0]["settings"]["a setting only another version has"] = 1
    assert shown.same_surface(json.dumps(record), baked) is True
    record["modifiers"][0]["settings"]["levels"] = 7
    assert shown.same_surface(json.dumps(record), baked) is False
    assert shown.same_surface("0a1b2c", baked) is None  # not a signature: no opinion


def test_an_applied_bake_is_not_reshaped_and_a_bake_without_a_signature_never_is(scene):
    scenes.uniform_world(scene)
    obj = _suzanne("SUBSURF", "SOLIDIFY")
    scenes.select_only(obj)
    assert bpy.ops.prt.bake(order=2, effects="UNSHADOWED", apply_modifiers=True) == {"FINISHED"}
    assert not obj.modifiers and _reshaped(scene, obj) is None
    obj.modifiers.new("Later", "SUBSURF")
    assert "modifiers or shape keys" in (_reshaped(scene, obj) or "")
    obj.data.prt.shown_signature = ""  # as a bake from before the signature was recorded
    assert _reshaped(scene, obj) is None


def test_an_armature_bakes_the_pose_shown_and_the_record_names_it(scene):
    """A bone turned 90 degrees bends a column's top ring: the shown surface, not the rest
    mesh, is baked (its normals turn with the bone), and the record names the rig."""
    scenes.uniform_world(scene)
    bpy.ops.mesh.primitive_cylinder_add(vertices=16, depth=2.0, location=(0.0, 0.0, 1.0))
    column = bpy.context.active_object
    rig_data = bpy.data.armatures.new("Rig")
    rig = bpy.data.objects.new("Rig", rig_data)
    scene.collection.objects.link(rig)
    bpy.context.view_layer.objects.active = rig
    bpy.ops.object.mode_set(mode="EDIT")
    bone = rig_data.edit_bones.new("Top")
    bone.head, bone.tail = (0.0, 0.0, 1.0), (0.0, 0.0, 2.0)
    bpy.ops.object.mode_set(mode="OBJECT")
    group = column.vertex_groups.new(name="Top")
    top = [v.index for v in column.data.vertices if v.co.z > 0.5]
    group.add(top, 1.0, "REPLACE")
    column.modifiers.new("Armature", "ARMATURE").object = rig
    rig.pose.bones["Top"].rotation_mode = "XYZ"
    rig.pose.bones["Top"].rotation_euler = (np.pi / 2, 0.0, 0.0)
    bpy.context.view_layer.update()
    scenes.select_only(column)
    assert bpy.ops.prt.bake(order=2, effects="UNSHADOWED") == {"FINISHED"}
    assert column.data.prt.pose == "the pose at frame 1: armature 'Rig'"
    bent = _transfer(column.data, 2)
    rig.pose.bones["Top"].rotation_euler = (0.0, 0.0, 0.0)
    bpy.context.view_layer.update()
    assert bpy.ops.prt.bake(order=2, effects="UNSHADOWED") == {"FINISHED"}
    rest = _transfer(column.data, 2)
    assert np.abs(bent[top] - rest[top]).max() > 0.1  # the bent top's normals turned with the bone
    assert column.data.prt.pose == "the pose at frame 1: armature 'Rig'"  # a rest pose is still the rig's
    # A new pose, or the rig moved against the column, is another surface: RESHAPED; the
    # two moved together is not.
    assert _reshaped(scene, column) is None
    rig.pose.bones["Top"].rotation_euler = (0.5, 0.0, 0.0)
    assert "its modifiers or shape keys changed" in (_reshaped(scene, column) or "")
    rig.pose.bones["Top"].rotation_euler = (0.0, 0.0, 0.0)
    assert _reshaped(scene, column) is None
    rig.location = (0.3, 0.0, 0.0)
    assert "its modifiers or shape keys changed" in (_reshaped(scene, column) or "")
    column.location = (0.3, 0.0, 1.0)  # where the rig went: together again
    assert _reshaped(scene, column) is None


@pytest.mark.skipif(bpy.app.version < (5, 0, 0), reason="the aims were measured with Blender 5.0")
def test_subdivided_suzanne_against_cycles_on_the_shown_surface(scene):
    """Issue 12's aims, Suzanne with an unapplied Subdivision (level 2) under forest.exr,
    order 5, 512 rays, shadows, against Cycles' bake of the same surface (the modifier
    applied on a copy): at the base vertices median <= 3 %, p95 <= 12 %; with
    apply_modifiers, over every shown vertex, median <= 2.5 %, p95 <= 10 %."""
    scenes.world_with_hdri(scene, "forest")
    reference = _suzanne("SUBSURF", name="Reference")
    with bpy.context.temp_override(object=reference, active_object=reference):
        bpy.ops.object.modifier_apply(modifier=reference.modifiers[0].name)
    cycles = scenes.cycles_diffuse_bake(scene, reference, samples=512)
    reference.hide_render = True
    reference.hide_set(True)
    kept, applied = _suzanne("SUBSURF", name="Kept"), _suzanne("SUBSURF", name="Applied")
    figures = {}
    for obj, apply in ((kept, False), (applied, True)):
        scenes.select_only(obj)
        assert bpy.ops.prt.bake(order=5, rays=512, effects="SHADOWED", apply_modifiers=apply) == {"FINISHED"}
        colours = scenes.colors(obj.data)
        err = scenes.relative_error(colours, cycles[:len(colours)])
        figures[apply] = float(np.median(err)), float(np.percentile(err, 95))
    print(f"Suzanne + Subdivision 2 under forest: base vertices median {figures[False][0]:.2%}, p95 "
          f"{figures[False][1]:.2%}; applied, every shown vertex: median {figures[True][0]:.2%}, p95 "
          f"{figures[True][1]:.2%}")
    assert figures[False][0] <= 0.03 and figures[False][1] <= 0.12, figures
    assert figures[True][0] <= 0.025 and figures[True][1] <= 0.10, figures
    assert sys.modules[MODULE]  # the installed extension did the bakes
