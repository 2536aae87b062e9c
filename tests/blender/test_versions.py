"""Each difference between the Blenders supported (operators/versions.py), held under the
Blender running the tests: the add-on's answer is what that Blender's own API says, read
here without the add-on, and the same for callers on every version."""

import sys
import warnings

import bpy
import pytest

import scenes
from installed import MODULE

pytestmark = pytest.mark.smoke  # each difference, under every Blender tested


@pytest.fixture
def versions(addon):
    return sys.modules[MODULE].operators.versions


def _geometry_nodes_modifier():
    bpy.ops.mesh.primitive_cube_add()
    obj = bpy.context.active_object
    tree = bpy.data.node_groups.new("Inputs", "GeometryNodeTree")
    tree.interface.new_socket("Geometry", in_out="INPUT", socket_type="NodeSocketGeometry")
    tree.interface.new_socket("Geometry", in_out="OUTPUT", socket_type="NodeSocketGeometry")
    size = tree.interface.new_socket("Size", in_out="INPUT", socket_type="NodeSocketFloat")
    target = tree.interface.new_socket("Target", in_out="INPUT", socket_type="NodeSocketObject")
    modifier = obj.modifiers.new("GN", "NODES")
    modifier.node_group = tree
    return modifier, size.identifier, target.identifier


def test_a_world_and_a_material_use_their_nodes_as_this_blender_says(scene, versions):
    world, material = bpy.data.worlds.new("W"), bpy.data.materials.new("M")
    versions.use_nodes(world)
    versions.use_nodes(material)
    with warnings.catch_warnings():
        warnings.simplefilter("error", DeprecationWarning)  # the add-on's calls never warn
        assert versions.uses_nodes(world) and versions.uses_nodes(material)
        assert material.node_tree is not None and world.node_tree is not None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        world.use_nodes = material.use_nodes = False
        said = (world.use_nodes, material.use_nodes)  # before 5.0 False sticks; from 5.0 it is always True
    assert (versions.uses_nodes(world), versions.uses_nodes(material)) == said
    assert said == ((False, False) if bpy.app.version < (5, 0, 0) else (True, True))


def test_a_node_groups_inputs_read_by_their_old_names_on_every_version(scene, versions):
    modifier, size, target = _geometry_nodes_modifier()
    scenes.set_node_input(modifier, size, 0.25)
    got = versions.node_group_inputs(modifier)
    assert got == {size: pytest.approx(0.25), f"{size}_use_attribute": False, f"{size}_attribute_name": "",
                   target: None}
    rna = "properties" in modifier.bl_rna.properties
    assert rna == (bpy.app.version >= (5, 2, 0))  # the version the add-on switches at


def test_an_input_read_from_an_attribute_says_so_and_which(scene, versions):
    modifier, size, _ = _geometry_nodes_modifier()
    if "properties" in modifier.bl_rna.properties:  # 5.2 on: the input's own fields
        socket = getattr(modifier.properties.inputs, size)
        socket.type, socket.attribute_name = "ATTRIBUTE", "height"
    else:  # before: the modifier's ID properties
        modifier[f"{size}_use_attribute"], modifier[f"{size}_attribute_name"] = True, "height"
    got = versions.node_group_inputs(modifier)
    assert bool(got[f"{size}_use_attribute"]) is True and got[f"{size}_attribute_name"] == "height"


def test_the_principled_model_is_the_one_this_blenders_cycles_ships(scene, versions):
    """The Cycles kernel source every Blender ships says which model its Principled BSDF
    follows: the coat as one layer (``bsdf_coat_setup``) from 5.3, else the older one."""
    import os
    kernel = os.path.join(bpy.utils.system_resource("SCRIPTS"), "addons_core", "cycles", "source", "kernel")
    with open(os.path.join(kernel, "closure", "bsdf_microfacet.h"), encoding="utf-8") as source:
        one_layer_coat = "bsdf_coat_setup" in source.read()
    assert versions.principled_layers_per_channel() == one_layer_coat
    assert one_layer_coat == (bpy.app.version >= (5, 3, 0))
