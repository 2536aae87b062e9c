"""Where the Blender versions the extension supports differ, in one place: each function
reads or writes one thing whose API changed, says which versions differ and how, and
gives every caller the same answer on each (tests/blender/test_versions.py, a test per
difference, run under every Blender tested).

Supported: Blender 4.5 LTS (the manifest's minimum) to 5.3. What differs:

- ``World.use_nodes`` and ``Material.use_nodes``: before 5.0 they may be False (the plain
  colour is used); from 5.0 every World and Material uses its nodes, and the property is
  deprecated (gone in 6.0). ``uses_nodes``, ``use_nodes``.
- A geometry-nodes modifier's inputs: before 5.2 the modifier's ID properties
  (``mod["Socket_2"]``, ``Socket_2_use_attribute``, ``Socket_2_attribute_name``); from 5.2
  RNA structs (``mod.properties.inputs.Socket_2`` with ``value``, ``type``,
  ``attribute_name``) and the modifier has no ID properties. ``node_group_inputs``.
- Cycles' Principled BSDF: before 5.3 a tinted layer takes the same share of every
  channel (its largest ratio), the coat's tint filters after it, and the Fresnel table is
  on a 16-node grid; from 5.3 each channel keeps its own share, the coat is one layer
  (``bsdf_coat_setup``) and the grid has 32 nodes. ``principled_layers_per_channel``.
- Python: 3.11 up to 5.0, 3.13 from 5.1, so embreex's wheel differs; not code: the
  manifest lists both wheels per platform and Blender installs its own.
"""

import warnings

import bpy

NODES_ALWAYS = (5, 0, 0)  # from here every World and Material uses its node tree
MODIFIER_INPUTS_RNA = (5, 2, 0)  # from here a geometry-nodes modifier's inputs are RNA, not ID properties
PRINCIPLED_LAYERS = (5, 3, 0)  # from here Cycles layers a Principled BSDF per channel, its coat as one layer


def principled_layers_per_channel() -> bool:
    """Whether this Blender's Cycles layers a Principled BSDF as 5.3 does (each channel
    its own share, the coat one layer, 32-node tables: ``prt.principled.CYCLES_5_3``),
    else as 4.5 to 5.2 do (``CYCLES_4_5``)."""
    return bpy.app.version >= PRINCIPLED_LAYERS


def uses_nodes(owner) -> bool:
    """Whether a World or Material shades with its node tree (else its plain colour):
    before 5.0 its ``use_nodes``; from 5.0 always (read without the deprecation warning)."""
    if bpy.app.version >= NODES_ALWAYS:
        return True
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        return bool(getattr(owner, "use_nodes", True))


def use_nodes(owner) -> None:
    """Make a World or Material shade with its node tree: ``use_nodes = True`` where it
    still means something (before 5.0) or is still there (5.x, deprecated: it creates the
    default tree a new one lacks), without the deprecation warning."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        if hasattr(owner, "use_nodes"):
            owner.use_nodes = True


def node_group_inputs(modifier) -> dict:
    """A geometry-nodes modifier's input values by the names Blender before 5.2 kept them
    under (its ID properties): ``Socket_2`` its value, ``Socket_2_use_attribute`` whether
    it reads an attribute, ``Socket_2_attribute_name`` which; from 5.2 read from the RNA
    inputs, so that a record made under one version compares under the other. Values as
    Blender gives them (numbers, arrays, IDs, None); sockets without a value (geometry) none."""
    if bpy.app.version < MODIFIER_INPUTS_RNA:
        return {k: modifier[k] for k in modifier.keys()}
    inputs = modifier.properties.inputs
    found = {}
    for prop in inputs.bl_rna.properties:
        if prop.type != "POINTER" or prop.identifier == "rna_type":
            continue
        socket = getattr(inputs, prop.identifier)
        fields = socket.bl_rna.properties
        if "value" not in fields:
            continue
        found[prop.identifier] = socket.value
        if "attribute_name" in fields:
            found[f"{prop.identifier}_use_attribute"] = socket.type == "ATTRIBUTE"
            found[f"{prop.identifier}_attribute_name"] = socket.attribute_name
    return found

