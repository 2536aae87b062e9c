"""docs/panel.md against the panel it describes: every setting and button the panels
draw has a row in its tables, and each row's default, range and choices are the RNA's
(so the page cannot drift when a property changes)."""

import math
import re

import bpy
import pytest

import draw_panels
import layout_recorder
from installed import ROOT

PAGE = ROOT / "docs" / "panel.md"


def _rows() -> dict:
    """{property identifier or operator idname: (default, range) cells} of the page's tables."""
    rows = {}
    for line in PAGE.read_text().splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 5 and cells[1].startswith("`"):
            name = cells[1].strip("`").removeprefix("bpy.ops.").removeprefix("Mesh.prt.")
            rows[name] = (cells[2], cells[3])
    return rows


def _drawn() -> dict:
    """{identifier: (data, RNA property)} of every property, and {idname: None} of every
    operator and menu, the panels draw (the pictures' scene: a baked Suzanne)."""
    drawn: dict = {}
    for panel in draw_panels.PANELS:
        tree = layout_recorder.draw(panel)
        for node in tree.items("prop"):
            drawn[node.identifier] = (node.data, node.rna)
        for node in tree.items("operator") + tree.items("operator_menu_enum"):
            drawn[node.idname] = None
    return drawn


@pytest.fixture(scope="module")
def drawn(addon):
    draw_panels.build_scene()
    return _drawn()


def test_every_setting_and_button_the_panels_draw_has_a_row(drawn):
    missing = sorted(set(drawn) - set(_rows()))
    assert not missing, f"docs/panel.md has no row for {missing}"


def test_each_rows_default_range_and_choices_are_the_rnas(drawn):
    """Defaults as a new scene (or mesh) has them (a property with a getter has no RNA
    default of its own), the ranges and choices from the RNA."""
    rows = _rows()
    fresh = {"Scene": bpy.data.scenes.new("Fresh").prt, "Mesh": bpy.data.meshes.new("Fresh").prt}
    for name, found in drawn.items():
        if found is None:
            continue
        data, rna = found
        default, span = rows[name]
        value = getattr(fresh["Mesh" if isinstance(data.id_data, bpy.types.Mesh) else "Scene"], name)
        if rna.type == "ENUM":
            assert default == next(i.name for i in rna.enum_items if i.identifier == value), (name, default, value)
            assert [s.strip() for s in span.split(",")] == [i.name for i in rna.enum_items], (name, span)
        elif rna.type == "BOOLEAN":
            assert default == ("on" if value else "off"), (name, default, value)
        elif rna.type in ("INT", "FLOAT") and rna.array_length == 0:
            assert float(default) == pytest.approx(value), (name, default, value)
            _check_span(name, span, rna)
        elif rna.type == "FLOAT":
            shown = [float(v) for v in re.findall(r"-?\d+(?:\.\d+)?", default)]
            expected = [math.degrees(v) if rna.unit == "ROTATION" else v for v in value]
            assert shown == pytest.approx(expected), (name, default)
        elif rna.type == "STRING":
            assert default.strip("'") == value, (name, default, value)
        else:
            assert (rna.type, default, value) == ("POINTER", "none", None), name


def _check_span(name: str, span: str, rna) -> None:
    """The range cell states the RNA's limits: 'lo .. hi' (hard and soft alike) or
    'hard lo .. hi; soft lo .. hi', an end left out where the page does not state it."""
    for part in span.split(";"):
        part, kinds = part.strip(), ("hard", "soft")
        for kind in ("hard", "soft"):
            if part.startswith(kind + " "):
                part, kinds = part.removeprefix(kind).strip(), (kind,)
        lo, _, hi = (end.strip() for end in part.partition(".."))
        for kind in kinds:
            if lo:
                assert float(lo) == pytest.approx(getattr(rna, f"{kind}_min")), (name, kind, "min", lo)
            if hi:
                assert float(hi) == pytest.approx(getattr(rna, f"{kind}_max")), (name, kind, "max", hi)


def test_the_pages_rows_name_only_what_exists(drawn):
    """A row for a property or operator the add-on no longer has is a stale row."""
    scene_props = bpy.types.Scene.bl_rna.properties["prt"].fixed_type.properties
    mesh_props = bpy.types.Mesh.bl_rna.properties["prt"].fixed_type.properties
    for name in _rows():
        if name.startswith("prt."):
            module, op = name.split(".")
            assert hasattr(getattr(bpy.ops, module), op), name
        else:
            assert name in scene_props or name in mesh_props, name
