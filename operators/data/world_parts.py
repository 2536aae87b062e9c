"""A rendered World split into the parts that turn on their own, so that a turn of one
relights as a turn of an HDRI does: by an SH rotation of that part's projection, with
no new render.

A World's light is linear in its shaders: a Mix Shader whose factor is fixed gives
(1 - f) A + f B, an Add Shader A + B. So the shader tree from the World Output splits
into leaves (a Background, or a Mix Shader whose factor varies over the sky), each with
its weight. A leaf *turns* when the sky it gives is one function of the view direction
turned by a rotation we can read:

- every direction it reads passes through one Mapping node that only rotates the
  Generated coordinate (the lookup ``R d``), or
- it reads the direction only through one Sky Texture whose sun is placed by its
  ``sun_rotation`` (the sky turns about the zenith with it),
- or both: a Sky Texture fed by such a Mapping.

Each turning leaf is rendered alone, with its rotation at rest (zero), and weighted by
the caller; the leaves that do not turn are rendered together, as the World with the
turning leaves' links into it cut. A Light Path output feeding a Mix Shader's factor
has the diffuse ray's value (``world_render_job.DIFFUSE_RAY``): a Light Path World
splits into its diffuse branch. Node groups, and nodes that read more than the
direction (Geometry, Camera Data, an unlinked texture vector beside a Mapping), make a
leaf one that does not turn.
"""

import dataclasses

import numpy as np

from ...prt import frames
from . import world_render_job

# Nodes whose output is a function of their inputs alone (no geometry, camera or
# object read; Light Path's outputs are constants once the job replaces them), and
# the direction's own readers (Texture Coordinate, Mapping): a leaf made only of these
# and textures is a function of the view direction.
_PURE = {"ShaderNodeMath", "ShaderNodeVectorMath", "ShaderNodeMix", "ShaderNodeMixRGB", "ShaderNodeMapRange",
         "ShaderNodeClamp", "ShaderNodeValToRGB", "ShaderNodeRGBToBW", "ShaderNodeValue", "ShaderNodeRGB",
         "ShaderNodeCombineXYZ", "ShaderNodeCombineColor", "ShaderNodeCombineRGB", "ShaderNodeCombineHSV",
         "ShaderNodeSeparateXYZ", "ShaderNodeSeparateColor", "ShaderNodeSeparateRGB", "ShaderNodeSeparateHSV",
         "ShaderNodeRGBCurve", "ShaderNodeVectorCurve", "ShaderNodeFloatCurve", "ShaderNodeHueSaturation",
         "ShaderNodeBrightContrast", "ShaderNodeGamma", "ShaderNodeInvert", "ShaderNodeBlackbody",
         "ShaderNodeWavelength", "ShaderNodeVectorRotate", "ShaderNodeLightPath", "ShaderNodeBackground",
         "ShaderNodeEmission", "ShaderNodeNormal", "NodeReroute", "ShaderNodeMapping", "ShaderNodeTexCoord"}
# Sky types that place the sun by sun_elevation and sun_rotation (the rest by sun_direction).
_ROTATING_SKIES = {"NISHITA", "SINGLE_SCATTERING", "MULTIPLE_SCATTERING"}
ROTATION, SUN_ROTATION = "ROTATION", "SUN_ROTATION"  # what a rest sets to zero: a Mapping's, a sky's


@dataclasses.dataclass(frozen=True)
class Part:
    """One render of a split World. ``leaf`` (node name, output identifier) the shader
    rendered alone, or None for the World without its turning leaves (``Split.cuts``);
    ``weight`` its share of the World's light; ``lookup`` (3x3) the turn shown now: the
    part shows f(lookup d) where its render, at rest, shows f(d); ``rests`` the
    (node name, ROTATION or SUN_ROTATION) set to zero in its render; ``turned_by`` in
    words ('' for a part that does not turn)."""

    leaf: tuple | None
    weight: float
    lookup: np.ndarray
    rests: tuple = ()
    turned_by: str = ""


@dataclasses.dataclass(frozen=True)
class Split:
    """``parts`` of a World and the ``cuts`` (node name, input socket identifier: the
    sockets whose links the part that does not turn removes, taking the turning leaves
    out); ``output`` the World Output node's name."""

    parts: tuple
    cuts: tuple
    output: str

    def spec(self) -> dict:
        """What the render job needs to render each part (JSON-ready)."""
        return {"output": self.output, "cuts": [list(c) for c in self.cuts],
                "parts": [{"leaf": list(p.leaf) if p.leaf else None, "rests": [list(r) for r in p.rests]}
                          for p in self.parts]}

    def describe(self) -> str:
        """The turning parts, in words ('' if none turns)."""
        turning = [p.turned_by for p in self.parts if p.turned_by]
        return "; ".join(turning)


def whole(output: str = "") -> Split:
    """The World rendered as one part that does not turn."""
    return Split((Part(None, 1.0, np.eye(3)),), (), output)


@dataclasses.dataclass
class _Leaf:
    """A leaf shader of the World: its ``node`` and ``output``, its ``weight``, the
    sockets it feeds (``into``: (node name, socket identifier), cut from the part that
    does not turn), the nodes it reads (``reads``, names) and its turn (None, or
    (lookup, rests, words))."""

    node: object
    output: object
    weight: float
    into: list
    reads: set
    turn: tuple | None


def split(world, output_node, mapping_lookup=None) -> Split:
    """``world``'s parts (``Split``); ``output_node`` its active World Output;
    ``mapping_lookup(node)`` the lookup rotation of a Mapping node that only rotates the
    Generated coordinate, else None (without it no Mapping turns). A World with a linked
    Volume renders whole (its volume is one, not one per part)."""
    if output_node is None or _source(output_node.inputs["Volume"]) is not None:
        return whole(output_node.name if output_node is not None else "")
    socket = output_node.inputs["Surface"]
    found: list = []
    _leaves(_source(socket), 1.0, socket, found)
    leaves: dict = {}
    for node, output, weight, into in found:  # a leaf reached twice is one part, its weights summed
        key = (node.name, output.identifier)
        if key in leaves:
            leaves[key].weight += weight
            leaves[key].into.append(into)
        else:
            leaves[key] = _Leaf(node, output, weight, [into], {n.name for n in upstream(node)},
                                _turn(node, mapping_lookup))
    _demote_shared_rests(list(leaves.values()))
    turning = [leaf for leaf in leaves.values() if leaf.turn is not None and leaf.weight != 0.0]
    if not turning:
        return whole(output_node.name)
    parts = [Part((leaf.node.name, leaf.output.identifier), leaf.weight, *leaf.turn) for leaf in turning]
    if any(leaf.turn is None and leaf.weight != 0.0 for leaf in leaves.values()):
        parts.append(Part(None, 1.0, np.eye(3)))
    cuts = tuple(into for leaf in turning for into in leaf.into)
    return Split(tuple(parts), cuts, output_node.name)


def _demote_shared_rests(leaves: list) -> None:
    """A turning leaf whose rest another leaf reads without resting it (a fixed leaf, or
    one turned by something else) would leave that leaf's light stale when it turns:
    it turns no more, until no such rest is left. In place."""
    changed = True
    while changed:
        changed = False
        for leaf in leaves:
            if leaf.turn is None:
                continue
            for other in leaves:
                rests = set(other.turn[1]) if other.turn is not None else set()
                if other is not leaf and any(name in other.reads and (name, what) not in rests
                                             for name, what in leaf.turn[1]):
                    leaf.turn, changed = None, True
                    break


def _source(socket):
    """(node, output socket) feeding ``socket`` through reroutes and live links, or None."""
    while socket.is_linked and socket.links:
        link = socket.links[0]
        if getattr(link, "is_muted", False) or not link.is_valid:
            return None
        if link.from_node.bl_idname != "NodeReroute":
            return link.from_node, link.from_socket
        socket = link.from_node.inputs[0]
    return None


def _leaves(fed, weight: float, into_socket, found: list) -> None:
    """Append (node, output, weight, the socket it feeds) for each leaf of the shader fed
    by ``fed`` (``_source``), ``weight`` its share; the socket (node name, identifier)
    is where the part that does not turn cuts that leaf out, reroutes and all."""
    if fed is None or weight == 0.0:
        return
    node, output = fed
    into = (into_socket.node.name, into_socket.identifier)
    if node.mute:
        found.append((node, output, weight, into))
    elif node.bl_idname == "ShaderNodeAddShader":
        for socket in node.inputs[:2]:
            _leaves(_source(socket), weight, socket, found)
    elif node.bl_idname == "ShaderNodeMixShader" and (factor := _fixed_factor(node.inputs[0])) is not None:
        for socket, share in ((node.inputs[1], 1.0 - factor), (node.inputs[2], factor)):
            _leaves(_source(socket), weight * share, socket, found)
    else:
        found.append((node, output, weight, into))


def _fixed_factor(socket):
    """A Mix Shader's factor, clamped to [0, 1] as Cycles does, where it is one number
    for the rays that light the scene (unlinked, or a Light Path output); else None."""
    if not socket.is_linked:
        value = socket.default_value
    else:
        fed = _source(socket)
        if fed is None or fed[0].bl_idname != "ShaderNodeLightPath" or fed[0].mute:
            return None
        value = world_render_job.DIFFUSE_RAY.get(fed[1].name, 0.0)
    return min(max(float(value), 0.0), 1.0)


def upstream(node) -> list:
    """``node`` and every node feeding it, through live links."""
    seen, order, stack = set(), [], [node]
    while stack:
        here = stack.pop()
        if here.name in seen:
            continue
        seen.add(here.name)
        order.append(here)
        for socket in here.inputs:
            if not socket.enabled:
                continue  # Cycles reads no link into an unavailable socket
            for link in socket.links:
                if not getattr(link, "is_muted", False) and link.is_valid:
                    stack.append(link.from_node)
    return order


def _turn(leaf, mapping_lookup):
    """(lookup, rests, words) where ``leaf``'s sky is one function of the direction turned
    by a Mapping's rotation or a sky's sun rotation; None where it is not."""
    nodes = upstream(leaf)
    if any(n.mute or not (n.bl_idname in _PURE or n.bl_idname.startswith("ShaderNodeTex")) for n in nodes):
        return None
    maps = [n for n in nodes if n.bl_idname == "ShaderNodeMapping"]
    coords = [n for n in nodes if n.bl_idname == "ShaderNodeTexCoord"]
    skies = [n for n in nodes if n.bl_idname == "ShaderNodeTexSky"]
    implicit = [n for n in nodes if n.bl_idname.startswith("ShaderNodeTex") and n.bl_idname != "ShaderNodeTexCoord"
                and _reads_direction_itself(n)]
    if len(maps) == 1 and not implicit and _only_into(coords, maps[0], nodes) and mapping_lookup is not None:
        lookup = mapping_lookup(maps[0])
        if lookup is None:
            return None
        rests, words = [(maps[0].name, ROTATION)], [f"Mapping '{maps[0].name}' rotation"]
        if len(skies) == 1 and skies[0].sky_type in _ROTATING_SKIES and _only_into_sky(maps[0], skies[0], nodes):
            lookup = _sky_lookup(skies[0]) @ lookup
            rests.append((skies[0].name, SUN_ROTATION))
            words.append(f"Sky Texture '{skies[0].name}' sun rotation")
        return lookup, tuple(rests), " and ".join(words)
    if not maps and not coords and implicit == skies and len(skies) == 1 and skies[0].sky_type in _ROTATING_SKIES:
        return _sky_lookup(skies[0]), ((skies[0].name, SUN_ROTATION),), f"Sky Texture '{skies[0].name}' sun rotation"
    return None


def _reads_direction_itself(texture) -> bool:
    """A texture with no live Vector input looks up the view direction itself (a sky
    of Blender 5, whose Vector input is unavailable, always does)."""
    vector = next((s for s in texture.inputs if s.identifier == "Vector"), None)
    return vector is None or not vector.enabled or _source(vector) is None


def _only_into_sky(mapping, sky, nodes) -> bool:
    """The Mapping's turned direction reaches the leaf only as the sky's own Vector: then
    the sky's sun rotation composes with the Mapping's turn (anything between them, or
    another reader of the Mapping, would not turn with the sun)."""
    names = {n.name for n in nodes}
    links = [link for out in mapping.outputs for link in out.links if link.to_node.name in names]
    return bool(links) and all(link.to_node.name == sky.name and link.to_socket.identifier == "Vector"
                               for link in links)


def _only_into(coords, mapping, nodes) -> bool:
    """Every Texture Coordinate among ``nodes`` feeds the leaf only through ``mapping``."""
    names = {n.name for n in nodes}
    return all(link.to_node.name == mapping.name for c in coords for out in c.outputs for link in out.links
               if link.to_node.name in names)


def _sky_lookup(sky) -> np.ndarray:
    """A sky with its sun turned by ``sun_rotation`` about the zenith shows, at d, what
    the sky at rest shows at Rz(rotation) d (the sun goes clockwise seen from above:
    measured, ``tests/blender/test_world_turns.py``)."""
    return frames.euler_xyz((0.0, 0.0, float(sky.sun_rotation)))
