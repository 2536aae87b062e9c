"""One side of a .blend carried between two Blenders (tests/blender/test_across_versions.py):

    python across_versions.py ZIP bake OUT.blend OUT.json   install ZIP, bake Suzanne (a
                                                            Subdivision and a geometry-nodes
                                                            modifier with an input set), save
    python across_versions.py ZIP open IN.blend OUT.json    install ZIP, open, relight

Either way OUT.json holds what the file carries as this Blender reads it: the sha256 of
every ``_prt_`` attribute's float32 bytes, the bake record, the colours as stored and
after a relight (under the same light: the same colours), whether the bake is called
stale or its surface reshaped (the modifiers' settings as this Blender reads them against
those recorded by the other: from 5.2 a geometry-nodes modifier's inputs are RNA, not ID
properties), and the Blender version. Runs in a Blender of its own (HOME its own), as a user's
would.
"""

import hashlib
import json
import os
import sys
import tempfile

os.environ["HOME"] = tempfile.mkdtemp(prefix="prt-across-")
import bpy  # after HOME: the install touches no user configuration
import numpy as np

MODULE = "bl_ext.user_default.prt_bake"
WIDTHS = {"FLOAT": 1, "FLOAT_VECTOR": 3, "FLOAT_COLOR": 4}


def _hdri(name: str) -> str:
    return os.path.join(bpy.utils.system_resource("DATAFILES"), "studiolights", "world", name + ".exr")


def bake(path: str) -> None:
    bpy.ops.wm.read_homefile(use_empty=True)
    scene = bpy.context.scene
    world = bpy.data.worlds.new("Forest")
    scene.world = world
    scene.prt.light_source = "IMAGE"
    scene.prt.image = bpy.data.images.load(_hdri("forest"))
    bpy.ops.mesh.primitive_monkey_add()
    bpy.ops.object.shade_smooth()
    _modifiers(bpy.context.active_object)
    assert bpy.ops.prt.bake(order=4, rays=64, bounces=1, effects="INTERREFLECTED") == {"FINISHED"}
    bpy.ops.wm.save_as_mainfile(filepath=path)


def _modifiers(obj) -> None:
    """A Subdivision, then a geometry-nodes Transform whose Translation is a group input
    set to (0, 0, 0.25), as the running Blender keeps it (an RNA input from 5.2, an ID
    property before)."""
    obj.modifiers.new("Subdivision", "SUBSURF").levels = 1
    tree = bpy.data.node_groups.new("Lift", "GeometryNodeTree")
    tree.interface.new_socket("Geometry", in_out="INPUT", socket_type="NodeSocketGeometry")
    tree.interface.new_socket("Geometry", in_out="OUTPUT", socket_type="NodeSocketGeometry")
    lift = tree.interface.new_socket("Lift", in_out="INPUT", socket_type="NodeSocketVector")
    group_in, group_out = tree.nodes.new("NodeGroupInput"), tree.nodes.new("NodeGroupOutput")
    move = tree.nodes.new("GeometryNodeTransform")
    tree.links.new(group_in.outputs["Geometry"], move.inputs["Geometry"])
    tree.links.new(group_in.outputs["Lift"], move.inputs["Translation"])
    tree.links.new(move.outputs["Geometry"], group_out.inputs["Geometry"])
    nodes = obj.modifiers.new("Lift", "NODES")
    nodes.node_group = tree
    if "properties" in nodes.bl_rna.properties:
        getattr(nodes.properties.inputs, lift.identifier).value = (0.0, 0.0, 0.25)
    else:
        nodes[lift.identifier] = (0.0, 0.0, 0.25)


def _attribute(attr) -> np.ndarray:
    width = WIDTHS[attr.data_type]
    values = np.empty(len(attr.data) * width, np.float32)
    attr.data.foreach_get({1: "value", 3: "vector", 4: "color"}[width], values)
    return values


def carried(obj) -> dict:
    """What ``obj``'s mesh carries, as this Blender reads it."""
    mesh, rec = obj.data, obj.data.prt
    package = sys.modules[MODULE]
    prt = {a.name: a for a in mesh.attributes if a.name.startswith("_prt_")}
    return {
        "blender": bpy.app.version_string,
        "hashes": {name: hashlib.sha256(_attribute(a).tobytes()).hexdigest() for name, a in sorted(prt.items())},
        "record": {"is_baked": rec.is_baked, "order": rec.order, "channels": rec.channels, "bounces": rec.bounces,
                   "vertex_count": rec.vertex_count, "geometry_hash": rec.geometry_hash},
        "stale": str(package.operators.data.baked.stale_problem(obj) or ""),
        "reshaped": str(package.operators.data.baked.reshaped_problem(obj) or ""),
        "modifiers": [m.type for m in obj.modifiers],
        "colours": _attribute(mesh.attributes["PRT"]).tolist(),
    }


def main() -> int:
    zip_file, mode, blend, out = sys.argv[1:5]
    result = bpy.ops.extensions.package_install_files(filepath=zip_file, repo="user_default", enable_on_install=True)
    assert result == {"FINISHED"} and MODULE in bpy.context.preferences.addons, "the extension did not install"
    if mode == "bake":
        bake(blend)
    else:
        bpy.ops.wm.open_mainfile(filepath=blend)
    obj = bpy.data.objects["Suzanne"]
    stored = carried(obj)
    bpy.context.view_layer.objects.active = obj
    relit = sorted(bpy.ops.prt.relight())
    found = dict(stored, relight=relit, relit=_attribute(obj.data.attributes["PRT"]).tolist())
    with open(out, "w") as f:
        json.dump(found, f)
    print("CARRIED", out, flush=True)
    sys.stdout.flush()
    os._exit(0)  # past a module's crash at exit once its threads ran (conftest.py)


if __name__ == "__main__":
    sys.exit(main())
