"""Pictures of the PRT sidebar panels for the manual, drawn from the panels' own draw().

No GUI Blender runs headless, so each panel's ``draw()`` is called with a recording
layout (tests/blender/layout_recorder.py) and the rows, labels and values it asks for
are drawn as SVG in the look of Blender's dark theme: a panel header with its label, the
property-split rows (label right-aligned on the left, the field on the right),
checkboxes, dropdowns, number fields, buttons and boxes. Every picture says in its
corner that it is drawn, not a screenshot. Icons are a neutral glyph, never Blender's.

    PYTHONPATH=.:tests/core:tests/blender:tests/scripts:tests/bench \\
        .venv/bin/python tests/scripts/draw_panels.py docs/images/panel

writes OUTDIR/PRT_PT_main.svg, PRT_PT_lighting.svg, PRT_PT_bake.svg, PRT_PT_display.svg
from a small scene that shows each panel in use: Suzanne (one subdivision) lit by
Blender's bundled forest.exr and a point lamp, baked at low settings. The same scene
gives the same bytes: the bake's wall time and time stamp, the only values that change
from run to run, are set to fixed ones before the drawing (tests/blender/
test_panel_pictures.py checks the committed pictures against a fresh drawing).
"""

import os
import pathlib
import sys
import tempfile

if __name__ == "__main__":  # a user folder of its own: no preferences of the user's read
    os.environ["HOME"] = tempfile.mkdtemp(prefix="prt-draw-panels-")
    for _var in ("BLENDER_USER_RESOURCES", "BLENDER_USER_CONFIG", "BLENDER_USER_SCRIPTS", "BLENDER_USER_EXTENSIONS"):
        os.environ.pop(_var, None)

import bpy

import layout_recorder
import scenes

PANELS = ("PRT_PT_main", "PRT_PT_lighting", "PRT_PT_bake", "PRT_PT_display")
NOTE = ("Drawn from the panel's draw() by", "tests/scripts/draw_panels.py \N{EM DASH} not a screenshot")
SECONDS, BAKED_AT = 0.5, "2026-01-01T12:00:00"  # fixed for the drawing: the real ones change every run
BAKE = {"bake_effects": "AUTO", "bake_order": 3, "bake_rays": 32, "bake_bounces": 1}

# Geometry (pixels) and the colours of Blender's default dark theme.
PANEL_W, MARGIN, PAD, HEADER_H = 300, 6, 10, 26
ROW_H, GAP, SPLIT = 20, 2, 0.4
FONT = "'DejaVu Sans', Inter, 'Helvetica Neue', Arial, sans-serif"
SIZE = 11
C = {"region": "#232323", "header": "#3d3d3d", "panel": "#303030", "text": "#e6e6e6", "label": "#c8c8c8",
     "widget": "#545454", "outline": "#3d3d3d", "field": "#1d1d1d", "menu": "#282828", "selected": "#4772b3",
     "box": "#282828", "box_outline": "#1f1f1f", "glyph": "#a0a0a0", "note": "#9a9a9a"}

# Helvetica's advance widths (1/1000 em) for ASCII 32-126: to wrap and align text
# without a font at hand; the widest of the fonts named above runs ~8 % wider.
_WIDTHS = [278, 278, 355, 556, 556, 889, 667, 191, 333, 333, 389, 584, 278, 333, 278, 278, *[556] * 10, 278, 278,
           584, 584, 584, 556, 1015, 667, 667, 722, 722, 667, 611, 778, 722, 278, 500, 667, 556, 833, 722, 778, 667,
           778, 722, 667, 611, 722, 667, 944, 667, 667, 611, 278, 278, 278, 469, 556, 333, 556, 556, 500, 556, 556,
           278, 556, 556, 222, 222, 500, 222, 833, 556, 556, 556, 556, 333, 500, 278, 556, 500, 722, 500, 500, 500,
           334, 260, 334, 584]


def text_width(text: str, size: float = SIZE) -> float:
    return 1.08 * size * sum(_WIDTHS[ord(c) - 32] if 32 <= ord(c) < 127 else 600 for c in text) / 1000


def wrap(text: str, width: float, size: float = SIZE) -> list:
    """``text`` in lines no wider than ``width`` (broken at spaces)."""
    lines, line = [], ""
    for word in text.split(" "):
        trial = f"{line} {word}" if line else word
        if line and text_width(trial, size) > width:
            lines.append(line)
            line = word
        else:
            line = trial
    return [*lines, line]


def _n(value: float) -> str:
    return f"{value:.1f}".rstrip("0").rstrip(".")


def _esc(text: str) -> str:
    return text.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;").replace('"', "&quot;")


class Canvas:
    """SVG elements in drawing order."""

    def __init__(self):
        self.parts = []

    def rect(self, x, y, w, h, fill, stroke=None, r=3):
        edge = f' stroke="{stroke}"' if stroke else ""
        self.parts.append(f'<rect x="{_n(x)}" y="{_n(y)}" width="{_n(w)}" height="{_n(h)}" rx="{r}" '
                          f'fill="{fill}"{edge}/>')

    def text(self, x, y, text, fill=C["text"], anchor="start", size=SIZE, weight=None):
        bold = f' font-weight="{weight}"' if weight else ""
        self.parts.append(f'<text x="{_n(x)}" y="{_n(y)}" fill="{fill}" font-size="{size}" '
                          f'text-anchor="{anchor}"{bold}>{_esc(text)}</text>')

    def path(self, d, fill="none", stroke=None, width=1.2):
        edge = f' stroke="{stroke}" stroke-width="{width}" stroke-linecap="round"' if stroke else ""
        self.parts.append(f'<path d="{d}" fill="{fill}"{edge}/>')

    def glyph(self, x, y, icon):
        """A neutral 10 px mark where Blender draws an icon (centred at x, y)."""
        if icon == "ERROR":
            self.path(f"M{_n(x)} {_n(y - 5)}L{_n(x + 5)} {_n(y + 4)}H{_n(x - 5)}Z", stroke=C["glyph"])
        elif icon == "CHECKMARK":
            self.path(f"M{_n(x - 4)} {_n(y)}L{_n(x - 1)} {_n(y + 3)}L{_n(x + 4)} {_n(y - 3)}", stroke=C["glyph"],
                      width=1.6)
        else:
            self.parts.append(f'<circle cx="{_n(x)}" cy="{_n(y)}" r="4" fill="none" stroke="{C["glyph"]}"/>')

    def chevron(self, x, y):
        self.path(f"M{_n(x - 3)} {_n(y - 1.5)}L{_n(x)} {_n(y + 1.5)}L{_n(x + 3)} {_n(y - 1.5)}", stroke=C["text"])

    def grouped(self, greyed: bool, start: int):
        """Wrap what was drawn since ``start`` in a half-opaque group when greyed out."""
        if greyed and len(self.parts) > start:
            self.parts[start:] = ['<g opacity="0.45">', *self.parts[start:], "</g>"]


def _baseline(y, h=ROW_H):
    return y + h / 2 + SIZE * 0.36


def _field_label(canvas, node, x, y, w, text):
    """A property-split row's label (right-aligned in the left column); the field's x, w."""
    if not node.split:
        return x, w
    left = w * SPLIT
    if text:
        canvas.text(x + left - 6, _baseline(y), text, fill=C["label"], anchor="end")
    return x + left, w - left


def _button(canvas, x, y, w, text, icon="NONE", fill=C["widget"], align="middle", chevron=False):
    canvas.rect(x, y, w, ROW_H, fill, C["outline"])
    has_icon = icon not in ("NONE", None, "")
    if align == "middle":
        width = text_width(text) + (14 if has_icon else 0)
        left = x + (w - width) / 2
    else:
        left = x + 6
    if has_icon:
        canvas.glyph(left + 5, y + ROW_H / 2, icon)
        left += 14
    canvas.text(left, _baseline(y), text)
    if chevron:
        canvas.chevron(x + w - 10, y + ROW_H / 2)


def _prop(canvas, node, x, y, w) -> float:
    rna, value = node.rna, node.value
    if rna.type == "BOOLEAN":
        x, w = (x + w * SPLIT, w - w * SPLIT) if node.split else (x, w)
        canvas.rect(x + 2, y + 3, 14, 14, C["selected"] if node.checked else C["widget"], C["outline"])
        if node.checked:
            canvas.path(f"M{_n(x + 5)} {_n(y + 10)}L{_n(x + 8)} {_n(y + 13)}L{_n(x + 13)} {_n(y + 7)}",
                        stroke="#ffffff", width=1.6)
        canvas.text(x + 22, _baseline(y), node.name)
        return ROW_H
    if isinstance(value, tuple):  # a vector: one field a component, the first labelled with the name
        axes = layout_recorder._AXES.get(rna.subtype, "XYZW")
        for k, component in enumerate(value):
            fx, fw = _field_label(canvas, node, x, y + k * ROW_H, w, f"{node.name} {axes[k]}" if k == 0 else axes[k])
            canvas.rect(fx, y + k * ROW_H, fw, ROW_H, C["widget"], C["outline"], r=3 if k in (0, len(value) - 1) else 0)
            canvas.text(fx + fw / 2, _baseline(y + k * ROW_H), component if node.split else f"{axes[k]}: {component}",
                        anchor="middle")
        return len(value) * ROW_H
    if rna.type == "ENUM" and node.options.get("expand"):
        fx, fw = _field_label(canvas, node, x, y, w, node.name)
        each = fw / len(node.enum_items)
        for k, (identifier, name) in enumerate(node.enum_items):
            canvas.rect(fx + k * each, y, each, ROW_H, C["selected"] if identifier == node.current else C["widget"],
                        C["outline"], r=3 if k in (0, len(node.enum_items) - 1) else 0)
            canvas.text(fx + k * each + each / 2, _baseline(y), name, anchor="middle")
        return ROW_H
    fx, fw = _field_label(canvas, node, x, y, w, node.name)
    shown = value if node.split else f"{node.name}: {value}"
    if rna.type == "ENUM":
        _button(canvas, fx, y, fw, value, fill=C["menu"], align="start", chevron=True)
    elif rna.type in ("STRING", "POINTER"):
        canvas.rect(fx, y, fw, ROW_H, C["field"], C["outline"])
        canvas.text(fx + 6, _baseline(y), shown)
    else:  # a number; a slider fills to its value
        canvas.rect(fx, y, fw, ROW_H, C["widget"], C["outline"])
        if node.options.get("slider") or rna.subtype == "FACTOR":
            low, high = rna.hard_min, rna.hard_max
            share = min(max((getattr(node.data, node.identifier) - low) / (high - low), 0.0), 1.0) if high > low else 0
            if share > 0:
                canvas.rect(fx, y, fw * share, ROW_H, C["selected"])
        canvas.text(fx + fw / 2, _baseline(y), shown, anchor="middle")
    return ROW_H


def _template_id(canvas, node, x, y, w) -> float:
    """Blender's ID block template: a browse button, the name field, and Open when empty."""
    canvas.rect(x, y, 26, ROW_H, C["widget"], C["outline"])
    canvas.glyph(x + 10, y + ROW_H / 2, "IMAGE")
    canvas.chevron(x + 20, y + ROW_H / 2 + 1)
    if node.name:
        canvas.rect(x + 26, y, w - 26 - ROW_H, ROW_H, C["field"], C["outline"])
        canvas.text(x + 32, _baseline(y), node.name)
        canvas.rect(x + w - ROW_H, y, ROW_H, ROW_H, C["widget"], C["outline"])
        canvas.path(f"M{_n(x + w - 14)} {_n(y + 6)}L{_n(x + w - 6)} {_n(y + 14)}M{_n(x + w - 6)} {_n(y + 6)}"
                    f"L{_n(x + w - 14)} {_n(y + 14)}", stroke=C["text"])
    else:
        opener = "Open" if node.options.get("open") else "New"
        _button(canvas, x + 26, y, w - 26, opener)
    return ROW_H


def _label(canvas, node, x, y, w) -> float:
    has_icon = node.icon not in ("NONE", None, "")
    indent = 16 if has_icon else 2
    if has_icon:
        canvas.glyph(x + 7, y + ROW_H / 2, node.icon)
    lines = wrap(node.text, w - indent - 2)
    for k, line in enumerate(lines):
        canvas.text(x + indent, _baseline(y) + 14 * k, line)
    return ROW_H + 14 * (len(lines) - 1)


def place(canvas, node, x, y, w) -> float:
    """Draw ``node`` with its top left at (x, y), ``w`` wide; the height it took."""
    start = len(canvas.parts)
    if node.kind == "prop":
        h = _prop(canvas, node, x, y, w)
    elif node.kind == "template_ID":
        h = _template_id(canvas, node, x, y, w)
    elif node.kind == "label":
        h = _label(canvas, node, x, y, w)
    elif node.kind == "operator":
        _button(canvas, x, y, w, node.name, node.icon)
        h = ROW_H
    elif node.kind in ("operator_menu_enum", "menu", "popover"):
        _button(canvas, x, y, w, node.name, node.icon, fill=C["menu"], align="start", chevron=True)
        h = ROW_H
    elif node.kind == "separator":
        h = 8 * node.options.get("factor", 1.0) - GAP
    elif node.kind in ("row", "split") and node.children:
        factor = node.options.get("factor", 0.0) if node.kind == "split" else 0.0
        n = len(node.children)
        widths = [w * factor] + [w * (1 - factor) / (n - 1)] * (n - 1) if factor and n > 1 else [w / n] * n
        h, left = 0.0, x
        for child, cw in zip(node.children, widths, strict=True):
            h = max(h, place(canvas, child, left, y, cw - (GAP if child is not node.children[-1] else 0)))
            left += cw
    elif node.kind == "box":
        body = Canvas()
        inner = _stack(body, node.children, x + 6, y + 6, w - 12)
        h = inner + 12
        canvas.rect(x, y, w, h, C["box"], C["box_outline"], r=4)
        canvas.parts.extend(body.parts)
    else:  # layout, column and the flows: one under another
        h = _stack(canvas, node.children, x, y, w)
    canvas.grouped(node.kind not in _LAYOUTS and node.greyed, start)
    return h


_LAYOUTS = ("layout", *layout_recorder._CONTAINERS)


def _stack(canvas, children, x, y, w) -> float:
    h = 0.0
    for k, child in enumerate(children):
        h += place(canvas, child, x, y + h, w) + (GAP if k < len(children) - 1 else 0)
    return h


def svg(panel, tree) -> str:
    """The SVG of ``panel`` (its class) drawing ``tree`` (layout_recorder.draw's)."""
    body = Canvas()
    height = _stack(body, [tree], MARGIN + PAD, MARGIN + HEADER_H + 8, PANEL_W - 2 * PAD)
    panel_h = HEADER_H + 8 + height + 10
    width, total = PANEL_W + 2 * MARGIN, MARGIN + panel_h + 8 + 14 * len(NOTE) + 6
    out = Canvas()
    out.rect(0, 0, width, total, C["region"], r=0)
    out.rect(MARGIN, MARGIN, PANEL_W, panel_h, C["panel"], r=4)
    out.rect(MARGIN, MARGIN, PANEL_W, HEADER_H, C["header"], r=4)
    out.rect(MARGIN, MARGIN + HEADER_H - 4, PANEL_W, 4, C["header"], r=0)
    top = MARGIN + HEADER_H / 2
    out.path(f"M{_n(MARGIN + 8)} {_n(top - 3)}H{_n(MARGIN + 16)}L{_n(MARGIN + 12)} {_n(top + 3)}Z", fill=C["text"])
    out.text(MARGIN + 24, top + SIZE * 0.36, panel.bl_label, size=12)
    out.parts.extend(body.parts)
    note_y = MARGIN + panel_h + 8
    lines = "".join(f'<tspan x="{_n(width - MARGIN)}" y="{_n(note_y + 10 + 14 * k)}">{_esc(line)}</tspan>'
                    for k, line in enumerate(NOTE))
    out.parts.append(f'<text id="note" fill="{C["note"]}" font-size="10" font-style="italic" '
                     f'text-anchor="end">{lines}</text>')
    return (f'<svg xmlns="http://www.w3.org/2000/svg" width="{_n(width)}" height="{_n(total)}" '
            f'viewBox="0 0 {_n(width)} {_n(total)}" font-family="{_esc(FONT)}">\n'
            f"<title>{_esc(panel.bl_label)} panel ({panel.bl_idname}), drawn from its draw()</title>\n"
            + "\n".join(out.parts) + "\n</svg>\n")


def build_scene():
    """Suzanne under forest.exr (Blender's HDRIs, as the panel picks it) and a point lamp,
    baked at the panel's settings (low, so it takes seconds); the bake's time fixed."""
    bpy.ops.wm.read_homefile(use_empty=True)
    scene = bpy.context.scene
    settings = scene.prt
    assert bpy.ops.prt.bundled_hdri(hdri="forest") == {"FINISHED"}
    scenes.lamp(scene, "POINT", (1.5, -1.5, 1.5), energy=40.0, shadow_soft_size=0.1)
    obj = scenes.suzanne(levels=1, albedo=0.8)
    obj.name = obj.data.name = "Suzanne"
    scenes.select_only(obj)
    for name, value in BAKE.items():
        setattr(settings, name, value)
    assert bpy.ops.prt.bake(order=settings.bake_order, rays=settings.bake_rays, bounces=settings.bake_bounces,
                            effects=settings.bake_effects) == {"FINISHED"}
    obj.data.prt.seconds, obj.data.prt.baked_at = SECONDS, BAKED_AT
    return scene


def drawings() -> dict:
    """{bl_idname: SVG text} of the panels as they draw in the current context."""
    return {name: svg(getattr(bpy.types, name), layout_recorder.draw(name)) for name in PANELS}


def write(folder: pathlib.Path) -> list:
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, text in drawings().items():
        path = folder / f"{name}.svg"
        path.write_bytes(text.encode("utf-8"))
        paths.append(path)
    return paths


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) != 1:
        raise SystemExit(f"usage: {pathlib.Path(__file__).name} OUTDIR")
    from demo import ensure_addon  # this checkout registered, as make demo does
    ensure_addon()
    build_scene()
    for path in write(pathlib.Path(argv[0])):
        print(path)


if __name__ == "__main__":
    main()
