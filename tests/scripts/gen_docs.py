"""Writes the manual's generated pages into docs/reference/ (gitignored), so they cannot drift:

* ``scripting.md``: every ``bpy.ops.prt.*`` operator and every property of ``Scene.prt`` and
  ``Mesh.prt`` (and the property groups they hold), walked from the registered RNA of the
  extension under Blender as a module;
* ``gltf_format.md``: every field of a node's ``extras.prt``, read from the dict literals
  of prt/gltf.py (``extras``, the lamps' entries), prt/gltf_texels.py (the texels block) and
  prt/gltf_shapes.py (the shapes block), with the meaning given here (FIELDS) and the
  file's own explanatory strings;
* ``api.md``: the core's modules (prt/), their public names (``__all__``) from their
  docstrings (Sphinx autodoc);
* ``troubleshooting.md``: every problem kind (operators/problems.py's ``Kind``) with its
  cause and what to do (TROUBLE), and every message the operators report (ast scan).

It exits 1, naming each, when an operator or property has no description, when a Kind
has no TROUBLE entry, or when a glTF field has no FIELDS entry (and when an entry names
nothing any more). ``make docs`` runs it before Sphinx:

    PYTHONPATH=... .venv/bin/python tests/scripts/gen_docs.py docs/reference
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import importlib
import os
import pathlib
import sys
import tempfile
from typing import Any, Iterable

ROOT = pathlib.Path(__file__).resolve().parents[2]
PACKAGE = "prt_bake"  # the name the checkout registers under here (the extension's id)
BIG = 1e30  # a bound at least this far out is "none" (RNA's defaults are +-3.4e38 and +-2^31)


# ------------------------------------------------------------------------------ the RNA

@dataclasses.dataclass
class Prop:
    """One property as the reference lists it."""

    identifier: str
    name: str
    kind: str
    default: str
    limits: str
    description: str
    items: list[tuple[str, str, str]]


def _number(value: float) -> str:
    return f"{value:g}" if isinstance(value, float) else str(value)


def _limits(p: Any) -> str:
    if p.type not in ("INT", "FLOAT"):
        return ""
    parts = []
    lo, hi = p.hard_min, p.hard_max
    if abs(lo) < BIG and lo > -2**31 or abs(hi) < BIG and hi < 2**31 - 1:
        parts.append(f"{_number(lo) if abs(lo) < BIG and lo > -2**31 else '-inf'} .. "
                     f"{_number(hi) if abs(hi) < BIG and hi < 2**31 - 1 else 'inf'}")
    if (p.soft_min, p.soft_max) != (lo, hi):
        soft = [_number(v) if abs(v) < BIG and -2**31 < v < 2**31 - 1 else "" for v in (p.soft_min, p.soft_max)]
        parts.append(f"soft {soft[0] or '-inf'} .. {soft[1] or 'inf'}")
    return "; ".join(parts)


def _default(p: Any) -> str:
    if p.type == "POINTER" or p.type == "COLLECTION":
        return ""
    if p.type == "ENUM" and not p.enum_items_static:
        return ""  # items made at run time (Blender's HDRIs): its default is whichever comes first
    if p.type == "ENUM":
        return ", ".join(sorted(p.default_flag)) if p.is_enum_flag else p.default
    if getattr(p, "is_array", False) or getattr(p, "array_length", 0) > 0:
        return "(" + ", ".join(_number(v) for v in p.default_array) + ")"
    return repr(p.default) if p.type == "STRING" else _number(p.default)


def _kind(p: Any) -> str:
    kind = p.type.lower()
    if p.type in ("POINTER", "COLLECTION"):
        kind += f" of {p.fixed_type.identifier}"
    if getattr(p, "array_length", 0) > 0:
        kind += f"[{p.array_length}]"
    subtype = getattr(p, "subtype", "NONE")
    return kind + (f" ({subtype.lower()})" if subtype not in ("NONE", "") else "")


def properties_of(struct: Any) -> list[Prop]:
    """The properties of an RNA struct (an operator's or a PropertyGroup's), as listed."""
    found = []
    for p in struct.properties:
        if p.identifier == "rna_type":
            continue
        items = [(i.identifier, i.name, i.description) for i in p.enum_items] if p.type == "ENUM" else []
        found.append(Prop(p.identifier, p.name, _kind(p), _default(p), _limits(p), p.description, items))
    return found


def nested_groups(struct: Any, prefix: str = "PRT_") -> list[Any]:
    """The add-on's own PropertyGroups a struct points to (``prefix`` names them), depth first."""
    found = []
    for p in struct.properties:
        target = getattr(p, "fixed_type", None) if p.type in ("POINTER", "COLLECTION") else None
        if target is not None and target.identifier.startswith(prefix) and target is not struct:
            found.append(target)
            found.extend(nested_groups(target, prefix))
    return found


def missing_descriptions(operators: Iterable[tuple[str, Any]], groups: Iterable[tuple[str, Any]]) -> list[str]:
    """Every operator or property (``where.identifier``) without a description."""
    missing = []
    for where, struct in list(operators) + list(groups):
        if not struct.description.strip() and where.startswith("bpy.ops."):
            missing.append(f"{where}: the operator has no description")
        missing.extend(f"{where}.{p.identifier}: no description"
                       for p in properties_of(struct) if not p.description.strip())
    return missing


def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def _props_table(props: list[Prop]) -> list[str]:
    lines = ["| property | type | default | range | description |", "|---|---|---|---|---|"]
    for p in props:
        about = _cell(p.description)
        if p.items:
            about += "<br>" + "<br>".join(f"`{i}` ({_cell(n)}): {_cell(d)}" for i, n, d in p.items)
        default = f"`{_cell(p.default)}`" if p.default else ""
        lines.append(f"| `{p.identifier}` ({_cell(p.name)}) | {p.kind} | {default} | {p.limits} | {about} |")
    return lines


def scripting_page(operators: list[tuple[str, Any]], groups: list[tuple[str, Any]], version: str) -> str:
    out = ["# Scripting reference: operators and properties", "",
           f"Generated by `tests/scripts/gen_docs.py` from the registered RNA of the extension under Blender "
           f"{version} (as a module), so it is what Blender itself knows: every `bpy.ops.prt.*` operator with "
           "its properties, and every property of `Scene.prt` and `Mesh.prt`. Ranges read `hard` (Blender "
           "refuses more) then `soft` (the slider's reach; typing goes further). How to call them headless: "
           "[Scripting](../scripting.md).", "", "## Operators", ""]
    for where, rna in operators:
        out += [f"### `{where}`", "", f"**{_cell(rna.name)}**: {rna.description}", ""]
        props = properties_of(rna)
        out += (_props_table(props) if props else ["No properties."]) + [""]
    out += ["## Properties", ""]
    for where, struct in groups:
        out += [f"### `{where}` ({struct.identifier})", "", struct.description, ""] + _props_table(
            properties_of(struct)) + [""]
    return "\n".join(out)


def register_extension():
    """Register the checkout as the extension ``prt_bake`` (a symlink on sys.path, in a
    temporary HOME so no user configuration is touched); returns bpy."""
    os.environ["HOME"] = tempfile.mkdtemp(prefix="prt-docs-home-")
    import bpy

    holder = pathlib.Path(tempfile.mkdtemp(prefix="prt-docs-"))
    (holder / PACKAGE).symlink_to(ROOT, target_is_directory=True)
    sys.path.insert(0, str(holder))
    importlib.import_module(PACKAGE).register()
    return bpy


def rna_tables(bpy) -> tuple[list[tuple[str, Any]], list[tuple[str, Any]]]:
    names = sorted(dir(bpy.ops.prt))
    operators = [(f"bpy.ops.prt.{name}", getattr(bpy.ops.prt, name).get_rna_type()) for name in names]
    groups: list[tuple[str, Any]] = []
    for owner in ("Scene", "Mesh"):
        struct = getattr(bpy.types, owner).bl_rna.properties["prt"].fixed_type
        groups.append((f"{owner}.prt", struct))
        groups.extend((f"{owner}.prt (holds) {g.identifier}", g) for g in nested_groups(struct))
    return operators, groups


# ---------------------------------------------------------------------- troubleshooting

# Kind name -> (cause, what to do). A Kind of operators/problems.py without an entry fails the build.
TROUBLE = {
    "EDIT_MODE": ("The mesh is in Edit Mode: Blender keeps its data in the edit mesh, where the colours "
                  "cannot be written.", "Switch to Object Mode (Tab); the relight runs again."),
    "LINKED": ("The mesh or object comes from a linked library, which this file cannot change.",
               "Make it local (Object > Relations > Make Local) or bake in the library's own file."),
    "COLOR_TARGET": ("A colour attribute of yours has the name the PRT colours use (`PRT`) but another type "
                     "or domain.", "Rename or remove that attribute; PRT Bake never overwrites yours."),
    "UNBAKED": ("The mesh holds no bake (no `_prt_` attributes).", "Select it and Bake PRT."),
    "STALE": ("The mesh changed since its bake (vertices added or moved, shape keys edited): the stored "
              "transfer no longer fits it.", "Re-bake. Edit first, bake last."),
    "MISSING_TRANSFER": ("A `_prt_` attribute of the bake is gone (deleted, or lost by an operation that "
                         "rebuilds attributes).", "Re-bake."),
    "BAD_MATRIX": ("The object's matrix is singular (a scale of 0 on some axis): no rotation frame to "
                   "relight in.", "Give the object a non-zero scale on every axis."),
    "SHARED_MESH": ("Objects sharing one mesh are turned differently, but a mesh holds one set of colours: "
                    "they are lit for the first one (a warning).",
                    "Make Single User and Bake Each (the Bake panel's button), or accept one lighting."),
    "RESHAPED": ("Modifiers, shape keys, the pose, the frame or a non-uniform scale changed since the bake: the "
                 "colours relight, but for the surface as baked (a warning).", "Re-bake to light what is shown."),
    "MOVED": ("Meshes baked together stand otherwise against each other than at the bake, and this bake "
              "does not follow moves (texels, several shapes, or the file reopened): "
              "the shadows between them are still the bake's (a warning).",
              "Select them all and bake again where they stand; see Objects that move (docs/moves.md)."),
    "HIDDEN": ("A mesh baked together with this one is hidden (in the viewport or from renders), but its "
               "shadow is still in this one's light (a warning).", "Bake again without it, or show it."),
    "AMONG": ("A visible mesh that was not baked with this group (and did not stand among it at the bake) "
              "now stands among it: its shadow is not in the group's light (a warning).",
              "Select them all and bake, or move it away."),
    "PROPERTY_CLASH": ("A custom property of yours has a name the glTF export writes itself (`prt` in "
                       "extras).", "Rename the custom property, or export without the transfer."),
    "BAD_PIXELS": ("The lighting image holds NaN, infinite or negative pixels where they matter; they were "
                   "mended (a warning).", "Fix or replace the HDRI if the light looks wrong."),
    "LIGHTING": ("The scene's lighting cannot be read: no World, no Environment Texture, a missing or "
                 "unreadable image, or an Image source with no image.",
                 "Pick an HDRI (Lighting > Blender's HDRIs, or Source Image with a file); the message names what "
                 "is missing."),
    "NO_SHADOWS": ("The objects baked together with this one are gone, so the bright lights extracted from "
                   "the HDRI cannot trace their shadows.", "Re-bake the objects that remain."),
    "LAMP_BOUNCE": ("The file was reopened: the bake's bounce paths are not saved, so the lamps' bounced light "
                    "is estimated from the SH.", "Re-bake to measure the lamps' bounces again."),
    "FAILED": ("A relight raised an exception: a bug in PRT Bake. The message is the traceback.",
               "Report it with the traceback and the file; Relight retries."),
}


def kinds(path: pathlib.Path) -> list[tuple[str, str, str]]:
    """(name, value, comment) of each member of the ``Kind`` enum in ``path`` (ast and the lines' comments)."""
    source = path.read_text()
    lines = source.splitlines()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.ClassDef) and node.name == "Kind":
            found = []
            for item in node.body:
                if isinstance(item, ast.Assign) and isinstance(item.targets[0], ast.Name):
                    line = lines[item.lineno - 1]
                    comment = line.split("#", 1)[1].strip() if "#" in line else ""
                    found.append((item.targets[0].id, ast.literal_eval(item.value), comment))
            return found
    raise ValueError(f"{path}: no class Kind")


def trouble_problems(names: Iterable[str], trouble: dict = TROUBLE) -> list[str]:
    names = list(names)
    return ([f"Kind.{n}: no troubleshooting entry (TROUBLE in tests/scripts/gen_docs.py)" for n in names
             if n not in trouble]
            + [f"TROUBLE['{n}']: no such Kind any more" for n in trouble if n not in names])


def _message(node: ast.expr) -> str:
    if isinstance(node, ast.Constant) and isinstance(node.value, str):
        return node.value
    if isinstance(node, ast.JoinedStr):
        return "".join(v.value if isinstance(v, ast.Constant) else "{" + ast.unparse(v.value) + "}"  # type: ignore[attr-defined]
                       for v in node.values)
    return "(computed: `" + ast.unparse(node) + "`)"


def reports(folder: pathlib.Path) -> list[tuple[str, int, str, str]]:
    """(file, line, level, message) of every ``self.report({...}, message)`` and
    ``poll_message_set(message)`` in the operators' source."""
    found = []
    for path in sorted(folder.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if not isinstance(node, ast.Call) or not isinstance(node.func, ast.Attribute):
                continue
            if node.func.attr == "report" and len(node.args) == 2 and isinstance(node.args[0], ast.Set):
                level = "/".join(str(ast.literal_eval(e)) for e in node.args[0].elts)
                found.append((path.relative_to(folder).as_posix(), node.lineno, level, _message(node.args[1])))
            elif node.func.attr == "poll_message_set" and node.args:
                found.append((path.relative_to(folder).as_posix(), node.lineno, "POLL", _message(node.args[0])))
    return found


def troubleshooting_page(kind_rows: list[tuple[str, str, str]], messages: list[tuple[str, int, str, str]]) -> str:
    out = ["# Troubleshooting: every message, its cause and what to do", "",
           "Generated by `tests/scripts/gen_docs.py`. A problem the add-on finds is a *kind* "
           "(`operators/problems.py`'s `Kind`), shown in the panel, the status bar or the operator's report with a "
           "sentence naming the object. The table gives each kind's cause and what to do; the list after it "
           "is every message the operators report, as written in their source (`{...}` is filled in).", "",
           "## Problem kinds", "", "| kind | in the code | cause | what to do |", "|---|---|---|---|"]
    for name, value, comment in kind_rows:
        cause, action = TROUBLE[name]
        out.append(f"| **{value}** (`Kind.{name}`) | {_cell(comment)} | {_cell(cause)} | {_cell(action)} |")
    out += ["", "## The operators' messages", "",
            "ERROR stops the operator (nothing changed); WARNING reports and goes on; INFO is a result; "
            "POLL is the status bar's reason a button is greyed out. `(computed: ...)` is a message built "
            "elsewhere, most often a problem's sentence from the kinds above.", "",
            "| file | line | level | message |", "|---|---|---|---|"]
    for name, line, level, text in messages:
        out.append(f"| `operators/{name}` | {line} | {level} | {_cell(text)} |")
    return "\n".join(out) + "\n"


# ---------------------------------------------------------------------- the glTF format

# Field of extras.prt -> (JSON type, meaning, schema version it arrived in). Every key the
# writers' dict literals hold needs one; the generator fails on a key without one.
FIELDS = {
    "format": ("string", "Always `prt-bake`: this is PRT Bake's block.", 1),
    "version": ("integer", "The schema version (`prt.gltf.FORMAT_VERSION`); `changes` says what each changed.", 1),
    "order": ("integer", "SH order n (bands): the transfer has n² coefficients.", 1),
    "coefficients": ("integer", "n², the coefficients per vertex (or texel).", 1),
    "channels": ("integer", "1: one grey transfer for R, G and B; 3: a transfer per channel (RGB, bounces).", 1),
    "attributes": ("array of string", "The glTF names of the transfer attributes, coefficient j first "
                   "(`_PRT_000`, ...); empty for a texel bake.", 1),
    "target": ("string", "`vertices` (the attributes) or `texels` (the `texels` block).", 3),
    "texels": ("object or null", "A texel bake's lightmap: where its transfer and light image are.", 3),
    "texels.resolution": ("integer", "Texels a side of the square lightmap.", 3),
    "texels.texcoord": ("integer", "n of the `TEXCOORD_n` holding the lightmap's UVs.", 3),
    "texels.image": ("integer", "Index of the light image (PNG) in `images`.", 3),
    "texels.layout": ("string", "How a bufferView's float16 layers hold the texels (the text below).", 3),
    "packing": ("string", "In words: which attribute holds which coefficient, and its type.", 1),
    "sh": ("object", "The SH convention (`prt.sh.CONVENTION`, docs/conventions.md), plus `frame`.", 1),
    "sh.basis": ("string", "Which SH basis: real, orthonormal (the text below).", 1),
    "sh.index": ("string", "How (l, m) maps to the coefficient index j (the text below).", 1),
    "sh.definition": ("string", "The basis functions' definition, Condon-Shortley phase included (the text below).",
                      1),
    "sh.first_nine": ("array of string", "The first nine basis functions as formulas, to check a runtime's.", 1),
    "sh.rotation": ("string", "How the SH rotate (the text below).", 1),
    "sh.statement": ("string", "Where the convention is written out in full.", 1),
    "sh.frame": ("string", "The frame the transfer and `light.local` live in (the text below).", 1),
    "light": ("object", "The environment's SH radiance, in three frames.", 1),
    "light.local": ("array of [R, G, B]", "SH radiance in this node's frame: what the transfer dots with.", 1),
    "light.world": ("array of [R, G, B]", "SH radiance in Blender's world axes after PRT's rotation.", 1),
    "light.environment": ("array of [R, G, B]", "SH radiance before PRT's rotation.", 1),
    "light.rotation_euler_xyz": ("[a, b, c]", "PRT's rotation of the environment, radians (Scene.prt.rotation).", 1),
    "light.object_rotation": ("3x3 rows", "The node's world rotation in Blender's axes.", 1),
    "light.strength": ("number", "The PRT strength (already in the rows).", 1),
    "light.source": ("string", "`WORLD` or `IMAGE`: where the lighting came from.", 1),
    "light.about": ("string", "What the rows mean (the text below).", 1),
    "lights": ("array of object", "The bright lights taken out of the HDRI, and Sun lamps; each is also a "
               "KHR_lights_punctual directional light.", 2),
    "lights[].direction_local": ("[x, y, z]", "Unit direction toward the light, in this node's frame.", 2),
    "lights[].direction_world": ("[x, y, z]", "The same in Blender's world axes.", 2),
    "lights[].direction_environment": ("[x, y, z] or null", "The same before PRT's rotation (null for a lamp).", 2),
    "lights[].turns_with_environment": ("boolean", "True for a light of the HDRI: it turns with `light.environment`.",
                                        2),
    "lights[].irradiance": ("[R, G, B]", "Irradiance it gives a surface facing it, W/m².", 2),
    "lights[].angle": ("number", "Its angular diameter, radians.", 2),
    "lights[].source": ("string", "Where it came from, in words.", 2),
    "lights[].node": ("string", "The name of its KHR_lights_punctual node.", 2),
    "lamps": ("array of object", "The Point, Spot and Area lamps whose light COLOR_0 holds (`lamps_radiance`).", 3),
    "lamps[].kind": ("string", "`POINT`, `SPOT` or `AREA`.", 3),
    "lamps[].name": ("string", "The lamp object's name.", 3),
    "lamps[].node": ("string or null", "Its KHR_lights_punctual node (none for Area lamps).", 3),
    "lamps[].position_world": ("[x, y, z]", "Position, Blender's world axes.", 3),
    "lamps[].direction_world": ("[x, y, z]", "Where it points (its -Z), unit.", 3),
    "lamps[].axes_world": ("3x3 rows", "Its X, Y, Z axes in the world, scale included.", 3),
    "lamps[].power": ("[R, G, B]", "Power, W, times its colour.", 3),
    "lamps[].intensity": ("[R, G, B] or null", "Point and Spot: W/sr as Cycles makes it.", 3),
    "lamps[].radiance": ("[R, G, B] or null", "A lamp with extent: its surface's radiance.", 3),
    "lamps[].radius": ("number or null", "Point and Spot: radius, m.", 3),
    "lamps[].soft_falloff": ("boolean or null", "Point and Spot: Cycles' soft falloff.", 3),
    "lamps[].spot_size": ("number or null", "Spot: cone angle, radians.", 3),
    "lamps[].spot_blend": ("number or null", "Spot: blend, 0 to 1.", 3),
    "lamps[].shape": ("string or null", "Area: `SQUARE`, `RECTANGLE`, `DISK` or `ELLIPSE`.", 3),
    "lamps[].size": ("number or null", "Area: size along X, m.", 3),
    "lamps[].size_y": ("number or null", "Area: size along Y, m.", 3),
    "lamps[].area": ("number or null", "Area: the surface's area, m², scale included.", 3),
    "lamps[].spread": ("number or null", "Area: spread, radians.", 3),
    "lamps[].normalize": ("boolean", "Whether the power is per the lamp's size (Blender's Normalize).", 3),
    "lamps[].cast_shadow": ("boolean", "Whether it casts shadows.", 3),
    "albedo_attribute": ("string", "glTF name of the albedo attribute (VEC3), for the lights; '' without.", 2),
    "normal_attribute": ("string", "glTF name of the normal the bake used (VEC3), for the lights; '' without.", 2),
    "bounce_attributes": ("array of string", "glTF names of the part bounces add to the transfer; empty without.", 2),
    "lamp_bounce_attribute": ("string", "glTF name of the lamps' bounced light as measured (VEC3); '' without.", 3),
    "shapes": ("object or null", "A mesh baked at every shape key: how to blend its shapes' transfer.", 3),
    "shapes.kind": ("string", "`keys`.", 3),
    "shapes.keys": ("array of string", "The shape keys' names, the basis first.", 3),
    "shapes.targets": ("array of integer", "The morph target index of each key.", 3),
    "shapes.samples": ("array of object", "One row per baked shape.", 3),
    "shapes.samples[].shape": ("integer", "The shape's index (its attributes' `SJJ`).", 3),
    "shapes.samples[].key": ("integer or null", "The key baked alone at `value` (null for a pair).", 3),
    "shapes.samples[].name": ("string or null", "That key's name.", 3),
    "shapes.samples[].value": ("number or null", "The key's value in this shape.", 3),
    "shapes.samples[].target": ("integer or null", "The key's morph target.", 3),
    "shapes.samples[].together": ("array of object", "Two keys baked together: each one's key, name, value and "
                                  "target, as a row of one key has them.", 3),
    "shapes.samples[].attributes": ("array of string", "This shape's transfer attributes (`_PRT_SJJ_*`).", 3),
    "shapes.samples[].bounce_attributes": ("array of string", "This shape's bounce attributes.", 3),
    "shapes.samples[].normal_attribute": ("string", "This shape's normal attribute.", 3),
    "shapes.samples[].edge_attribute": ("string", "This shape's edge attribute (see `shapes.blend`).", 3),
    "shapes.together": ("array of object", "The pairs of keys baked together.", 3),
    "shapes.together[].keys": ("[integer, integer]", "The two keys' indices.", 3),
    "shapes.together[].names": ("[string, string]", "Their names.", 3),
    "shapes.together[].diagonal": ("string", "How their grid's cells split.", 3),
    "shapes.frames": ("string", "The text below.", 3),
    "shapes.coefficients": ("string", "The text below.", 3),
    "shapes.blend": ("string", "The text below.", 3),
    "shapes.color_0": ("string", "The text below.", 3),
    "shapes.positions": ("string", "The text below.", 3),
    "backdrop": ("object or null", "The HDRI the light was read from, for a viewer's backdrop (*Include HDRI "
                 "Backdrop*; null without): `bufferView` (a Radiance RGBE .hdr file, flat scanlines), `mimeType` "
                 "`image/vnd.radiance`, `width`, `height`, `rotation` (the light's Euler, radians: it turns with "
                 "the light), `mapping_rotation` (the World Mapping's, rows) and `note` (`prt.gltf.BACKDROP_NOTE`: "
                 "how to read and turn it).", 3),
    "exposure": ("number", "Stops; in none of the light rows.", 1),
    "gain": ("number", "2^exposure: multiplies the radiance.", 1),
    "radiance": ("string", "The relight formula (the text below).", 1),
    "lights_radiance": ("string", "How the `lights` add to it (the text below).", 2),
    "lamps_radiance": ("string", "How the `lamps` add to it (the text below).", 3),
    "color_0": ("string", "What COLOR_0 holds (the text below).", 1),
    "changes": ("string", "What each schema version changed (the text below).", 1),
}

# (file, function, variable, path prefix): the dict literals that write extras.prt's fields,
# those the function returns ("return") or assigns to (or appends to) the variable
WRITERS = (("prt/gltf.py", "extras", "return", ""), ("prt/gltf.py", "_lamp_entry", "return", "lamps[]."),
           ("prt/gltf_texels.py", "add_texel_bake", "block", "texels."),
           ("prt/gltf_shapes.py", "shapes_block", "return", "shapes."),
           ("prt/gltf_shapes.py", "shapes_block", "rows", "shapes.samples[]."),
           ("prt/gltf_shapes.py", "shapes_block", "together", "shapes.together[]."),
           ("prt/gltf_shapes.py", "_key_row", "return", "shapes.samples[]."))
# Fields a writer spreads in from its arguments (``**names[j]``): shapes_block's docstring names them.
SPREAD = ("shapes.samples[].attributes", "shapes.samples[].bounce_attributes", "shapes.samples[].normal_attribute",
          "shapes.samples[].edge_attribute")


def _dict_fields(node: ast.AST, prefix: str, texts: dict, module: Any) -> list[str]:
    """Keys of a dict literal (nested dicts and list comprehensions of dicts as paths);
    ``texts`` gets path -> the value of each key whose value is a module's string."""
    if isinstance(node, ast.ListComp):
        return _dict_fields(node.elt, prefix, texts, module)
    if not isinstance(node, ast.Dict):
        return []
    found: list[str] = []
    for key, value in zip(node.keys, node.values, strict=True):
        if key is None:  # {**sh.CONVENTION, ...}; a runtime spread (**names[j]) evaluates to None: SPREAD
            found += [prefix + k for k in (_evaluate(value, module) or ())]
            continue
        name = prefix + ast.literal_eval(key)
        found.append(name)
        if isinstance(value, (ast.Name, ast.Attribute)) and isinstance(_evaluate(value, module), str):
            texts[name] = _evaluate(value, module)
        found += _dict_fields(value, name + ("[]." if isinstance(value, ast.ListComp) else "."), texts, module)
    return found


def _evaluate(node: ast.expr, module: Any) -> Any:
    try:
        return eval(compile(ast.Expression(node), "<field>", "eval"), vars(module))  # the core's constants
    except Exception:  # noqa: BLE001 (a runtime value, not a constant: no text)
        return None


def _literals(function: ast.FunctionDef, variable: str) -> list[ast.expr]:
    """The dicts (or comprehensions of dicts) ``function`` returns, or assigns or appends to ``variable``."""
    found: list[ast.expr] = []
    for node in ast.walk(function):
        if variable == "return" and isinstance(node, ast.Return) and node.value is not None:
            found.append(node.value)
        elif isinstance(node, (ast.Assign, ast.AnnAssign)) and node.value is not None:
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            if any(isinstance(t, ast.Name) and t.id == variable for t in targets):
                found += node.value.elts if isinstance(node.value, ast.List) else [node.value]
        elif (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and node.func.attr == "append"
              and isinstance(node.func.value, ast.Name) and node.func.value.id == variable):
            found += node.args
    return found


def gltf_fields() -> tuple[list[str], dict]:
    """Every extras.prt path the writers' dict literals hold (in order), and the module strings they hold."""
    fields: list[str] = []
    texts: dict = {}
    for file, function, variable, prefix in WRITERS:
        module = importlib.import_module(file[:-3].replace("/", "."))
        tree = ast.parse((ROOT / file).read_text())
        funcs = [n for n in ast.walk(tree) if isinstance(n, ast.FunctionDef) and n.name == function]
        if not funcs:
            raise ValueError(f"{file}: no function {function}")
        for node in _literals(funcs[0], variable):
            fields += [k for k in _dict_fields(node, prefix, texts, module) if k not in fields]
    return fields + [f for f in SPREAD if f not in fields], texts


def field_problems(fields: Iterable[str], known: dict = FIELDS) -> list[str]:
    fields = list(fields)
    return ([f"extras.prt.{f}: no meaning (FIELDS in tests/scripts/gen_docs.py)" for f in fields if f not in known]
            + [f"FIELDS['{f}']: the export writes no such field any more" for f in known if f not in fields])


def gltf_page(fields: list[str], texts: dict) -> str:
    from prt import gltf, gltf_texels, sh

    out = ["# The glTF format for runtime writers: `extras.prt`", "",
           f"Generated by `tests/scripts/gen_docs.py` from the writers of the block (`prt/gltf.py`'s `extras`, "
           f"`prt/gltf_texels.py`, `prt/gltf_shapes.py`): schema version **{gltf.FORMAT_VERSION}**, format "
           f"`{gltf.FORMAT}`, under each exported node's `extras.{gltf.EXTRAS_KEY}` (with *Include Transfer*). "
           "*Since* is the schema version a field arrived in. How the export writes it: [glTF export](../gltf.md); "
           "the SH convention: [Conventions](../conventions.md).", "",
           "| field | type | since | meaning |", "|---|---|---|---|"]
    for f in fields:
        kind, meaning, since = FIELDS[f]
        out.append(f"| `{f}` | {_cell(kind)} | {since} | {_cell(meaning)} |")
    out += ["", "A texel bake's `texels` block also holds, per transfer array (`transfer`, and the others the "
            "bake stores), `{\"bufferView\": index, \"layers\": count}`: float16 layers laid out as "
            "`texels.layout` says.", "", "## What the file says", "",
            "The block's explanatory strings, as every exported file carries them:", ""]
    constants = dict(texts)
    constants.update({"sh." + k: v for k, v in sh.CONVENTION.items() if isinstance(v, str)})
    constants["texels.layout"] = gltf_texels.LAYOUT
    for name in sorted(constants):
        out += [f"`{name}`", "", ": " + _cell(str(constants[name])), ""]
    return "\n".join(out)


# ----------------------------------------------------------------------------- the API

def api_page() -> str:
    import prt

    modules = sorted(p.stem for p in (ROOT / "prt").glob("*.py") if p.stem != "__init__")
    out = ["# The core's Python API (`prt/`)", "",
           "Generated from the docstrings by Sphinx autodoc (`tests/scripts/gen_docs.py` lists the modules): the "
           "public names of each module (its `__all__`). The core is numpy only, no bpy: "
           "`import prt` works in any CPython 3.11 or 3.13 with numpy (embreex only when a bake traces rays). "
           f"`prt` itself exports {', '.join(f'`{m}`' for m in prt.__all__)}; how the modules fit: "
           "[Architecture](../architecture.md).", ""]
    for name in modules:
        out += [f"## `prt.{name}`", "", "```{eval-rst}", f".. automodule:: prt.{name}", "```", ""]
    return "\n".join(out)


# ------------------------------------------------------------------------------- main

def write(folder: pathlib.Path, name: str, text: str) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / name).write_text(text if text.endswith("\n") else text + "\n")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("output", type=pathlib.Path, nargs="?", default=ROOT / "docs" / "reference")
    args = parser.parse_args(argv)
    sys.path.insert(0, str(ROOT))
    problems: list[str] = []

    kind_rows = kinds(ROOT / "operators" / "problems.py")
    problems += trouble_problems(name for name, _, _ in kind_rows)
    fields, texts = gltf_fields()
    problems += field_problems(fields)

    bpy = register_extension()
    operators, groups = rna_tables(bpy)
    problems += missing_descriptions(operators, groups)
    if problems:
        print("gen_docs.py: the reference cannot be written:\n  " + "\n  ".join(problems), file=sys.stderr)
        return 1
    write(args.output, "scripting.md", scripting_page(operators, groups, bpy.app.version_string))
    write(args.output, "troubleshooting.md", troubleshooting_page(kind_rows, reports(ROOT / "operators")))
    write(args.output, "gltf_format.md", gltf_page(fields, texts))
    write(args.output, "api.md", api_page())
    print(f"gen_docs.py: {len(operators)} operators, {sum(len(properties_of(g)) for _, g in groups)} properties, "
          f"{len(kind_rows)} problem kinds, {len(fields)} glTF fields -> {args.output}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
