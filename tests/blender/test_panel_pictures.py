"""The manual's pictures of the panels (tests/scripts/draw_panels.py): drawn from each
panel's own draw(), so they name what the panel shows, follow its settings, say that
they are drawn, and the committed ones in docs/images/panel/ are what the panels draw
today."""

import difflib
import os
import shutil
import subprocess
import xml.etree.ElementTree as ET

import bpy
import numpy as np
import pytest

import draw_panels
import layout_recorder
from installed import ROOT

COMMITTED = ROOT / "docs" / "images" / "panel"
SVG = "{http://www.w3.org/2000/svg}"


def _texts(svg: str) -> list:
    """Every <text>'s words, in drawing order (a wrapped label: one a line)."""
    return ["".join(e.itertext()) for e in ET.fromstring(svg).iter(f"{SVG}text")]


def _greyed_texts(svg: str) -> list:
    """The texts inside a half-opaque group (drawn greyed out)."""
    root = ET.fromstring(svg)
    return ["".join(t.itertext()) for g in root.iter(f"{SVG}g") if g.get("opacity") for t in g.iter(f"{SVG}text")]


def _operator_label(idname: str) -> str:
    module, name = idname.split(".")
    return getattr(getattr(bpy.ops, module), name).get_rna_type().name


@pytest.fixture
def drawn(addon):
    draw_panels.build_scene()
    return draw_panels.drawings()


def test_each_picture_names_every_setting_button_and_line_its_panel_draws(drawn):
    assert sorted(drawn) == sorted(draw_panels.PANELS)
    for name, svg in drawn.items():
        texts = _texts(svg)
        words = " ".join(texts)
        tree = layout_recorder.draw(name)
        for node in tree.items("prop"):
            shown = node.options.get("text") or node.data.bl_rna.properties[node.identifier].name
            assert any(shown in t for t in texts), (name, node.identifier, shown)
        for node in tree.items("operator"):
            shown = node.options.get("text") or _operator_label(node.idname)
            assert shown in texts, (name, node.idname, shown)
        for node in tree.items("operator_menu_enum"):
            assert node.options["text"] in texts, (name, node.idname)
        for node in tree.items("template_ID"):
            assert getattr(node.data, node.identifier).name in texts, (name, node.identifier)
        for text in tree.labels():
            assert text in words, (name, text)
        assert getattr(bpy.types, name).bl_label in texts


def test_the_pictures_show_the_baked_scene(drawn):
    """The scene the pictures are drawn from shows each panel in use: the bake's record,
    the HDRI picked from Blender's own, the lamp counted."""
    lighting, bake = " ".join(_texts(drawn["PRT_PT_lighting"])), " ".join(_texts(drawn["PRT_PT_bake"]))
    assert "forest.exr" in lighting and "Lamps: 1 lamp exact" in lighting and "Bright lights: 'forest.exr'" in lighting
    assert "order 3" in bake and "32 rays" in bake and "needs a bake" not in bake
    assert "Bake PRT" in _texts(drawn["PRT_PT_bake"])


def test_each_picture_says_it_is_drawn_not_a_screenshot(drawn):
    for name, svg in drawn.items():
        notes = [e for e in ET.fromstring(svg).iter(f"{SVG}text") if e.get("id") == "note"]
        assert len(notes) == 1, name
        said = " ".join(t.text for t in notes[0])
        assert said == "Drawn from the panel's draw() by tests/scripts/draw_panels.py \N{EM DASH} not a screenshot"


def test_a_changed_setting_changes_the_picture(drawn):
    """Not a frozen image: a value, a checkbox and a greyed row follow the settings."""
    settings = bpy.context.scene.prt
    lighting = drawn["PRT_PT_lighting"]
    assert "1.00" in _texts(lighting) and "Window Strength" in _greyed_texts(lighting)
    assert "Exact Lamps" not in _greyed_texts(lighting)
    settings.strength = 2.5
    stronger = draw_panels.drawings()["PRT_PT_lighting"]
    assert stronger != lighting and "2.50" in _texts(stronger) and "1.00" in _texts(stronger)  # window strength
    settings.use_lamps = False
    settings.window = next(i.identifier for i in settings.bl_rna.properties["window"].enum_items
                           if i.identifier != "NONE")
    changed = draw_panels.drawings()["PRT_PT_lighting"]
    assert "Exact Lamps" in _greyed_texts(changed) and "Window Strength" not in _greyed_texts(changed)
    settings.bake_order = 7
    assert "7" in _texts(draw_panels.drawings()["PRT_PT_bake"])


def test_the_pictures_are_svg_and_the_same_each_time(drawn):
    for svg in drawn.values():
        root = ET.fromstring(svg)
        assert root.tag == f"{SVG}svg" and float(root.get("width")) == draw_panels.PANEL_W + 2 * draw_panels.MARGIN
    draw_panels.build_scene()
    assert draw_panels.drawings() == drawn


def _texts(svg: str) -> list:
    """The words a picture shows, a line each, to say what differs."""
    return [t.text or "" for t in ET.fromstring(svg).iter(f"{SVG}text")]


def test_the_committed_pictures_are_what_the_panels_draw(drawn):
    """docs/images/panel/ holds a fresh drawing: the manual cannot drift from the panel
    (after a panel change: run tests/scripts/draw_panels.py docs/images/panel). Blender
    4.2 and 5.0 draw the same bytes."""
    for name, svg in drawn.items():
        path = COMMITTED / f"{name}.svg"
        assert path.is_file(), f"{path} is missing: run tests/scripts/draw_panels.py docs/images/panel"
        committed = path.read_bytes().decode("utf-8")
        assert committed == svg, (
            f"{path} is not what {name} draws now: run tests/scripts/draw_panels.py docs/images/panel\n"
            + "\n".join(difflib.unified_diff(_texts(committed), _texts(svg), "committed", "drawn now", lineterm="")))


def test_a_picture_renders_in_chromium(drawn, tmp_path):
    """The Lighting panel's SVG in headless Chromium (its own --screenshot, no driver):
    not blank, the region's and the panel's greys, the selected blue and text in it."""
    browser = os.environ.get("PRT_CHROMIUM") or next(
        (p for p in map(shutil.which, ("chromium", "chromium-browser", "google-chrome")) if p), None)
    if browser is None:
        pytest.skip("no Chromium: install it (Debian: apt-get install chromium) or set PRT_CHROMIUM")
    svg_path, png = tmp_path / "PRT_PT_lighting.svg", tmp_path / "shot.png"
    svg_path.write_text(drawn["PRT_PT_lighting"], encoding="utf-8")
    height = int(float(ET.fromstring(drawn["PRT_PT_lighting"]).get("height")))
    subprocess.run([browser, "--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars",
                    f"--screenshot={png}", f"--window-size={draw_panels.PANEL_W + 2 * draw_panels.MARGIN},{height}",
                    svg_path.as_uri()], check=True, timeout=120, capture_output=True)
    from matplotlib import image as mpimg
    rgb = (mpimg.imread(str(png))[:, :, :3] * 255).round().astype(np.int32)
    colours = {tuple(c) for c in rgb.reshape(-1, 3)}
    assert (0x23, 0x23, 0x23) in colours and (0x30, 0x30, 0x30) in colours  # the region and the panel
    assert (0x47, 0x72, 0xB3) in colours  # the selected light source and the checked Lamps box
    bright = (rgb.min(axis=2) > 200).mean()  # the text
    assert 0.002 < bright < 0.2, bright
