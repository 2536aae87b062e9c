"""A stand-in for Blender's UILayout that records what a panel's ``draw()`` asks for.

Headless Blender has no UI to draw into, so the tests (and tests/scripts/draw_panels.py,
which pictures the panels for the manual) call a panel's ``draw()`` with a recorder as
its ``layout``. The recorder keeps a tree (rows, columns, boxes, splits, separators and
the items in them), checks that every property and operator property named exists in
the RNA (a typo would otherwise only show in the UI), and notes for each property what
Blender would show: its name, its value as text (an enum item's name, a number at the
RNA's precision and unit) and whether it is greyed out (``active``/``enabled`` off on it
or a layout around it, as Blender decides when it lays the panel out).

    tree = draw(bpy.types.PRT_PT_bake)       # the panel's draw() with bpy.context
    tree.log()                               # [("prop", "bake_order"), ("operator", "prt.bake"), ("set", "order"), ...]
    tree.labels()                            # the label texts, in order
"""

import inspect
import math

import bpy

_CONTAINERS = ("row", "column", "box", "split", "grid_flow", "column_flow")
_AXES = {"EULER": "XYZ", "XYZ": "XYZ", "TRANSLATION": "XYZ", "DIRECTION": "XYZ", "COLOR": "RGBA",
         "COLOR_GAMMA": "RGBA", "QUATERNION": "WXYZ", "AXISANGLE": "WXYZ"}


class Node:
    """One thing a panel drew: a layout (``kind`` in row, column, box, split... with
    ``children``) or an item (``prop``, ``operator``, ``label``, ``template_ID``,
    ``operator_menu_enum``, ``menu``, ``popover``, ``separator``); ``options`` are the
    keyword arguments it was called with."""

    def __init__(self, kind, parent=None, **options):
        self.kind, self.parent, self.options, self.children = kind, parent, options, []
        self.text, self.icon = options.get("text"), options.get("icon", "NONE")

    @property
    def greyed(self) -> bool:
        """Drawn greyed out: ``active`` or ``enabled`` off here or on a layout around it."""
        node = self if isinstance(self, Layout) else self.parent
        while node is not None:
            if not (node.active and node.enabled):
                return True
            node = node.parent
        return False

    @property
    def split(self) -> bool:
        """Whether the layout it is in splits properties into label and field."""
        node = self if isinstance(self, Layout) else self.parent
        return bool(node.use_property_split)

    def walk(self):
        """This node and every node below it, in the order they are drawn."""
        yield self
        for child in self.children:
            yield from child.walk()

    def log(self) -> list:
        """The items as (kind, name) tuples in drawing order: ("prop", identifier),
        ("operator", idname) followed by a ("set", property) per property set on it,
        ("template_ID", identifier), ("menu", idname), ("label", text)."""
        out = []
        for node in self.walk():
            if node.kind in ("prop", "template_ID"):
                out.append((node.kind, node.identifier))
            elif node.kind == "operator":
                out.append(("operator", node.idname))
                out.extend(("set", key) for key in node.properties)
            elif node.kind in ("operator_menu_enum", "menu", "popover"):
                out.append(("menu", node.idname))
            elif node.kind == "label":
                out.append(("label", node.text))
        return out

    def labels(self) -> list:
        return [text for kind, text in self.log() if kind == "label"]

    def items(self, kind) -> list:
        return [node for node in self.walk() if node.kind == kind]


def _operator_rna(idname):
    module, name = idname.split(".")
    return getattr(getattr(bpy.ops, module), name).get_rna_type()


def _number(prop, value) -> str:
    """A number as Blender's field shows it: ints as they are, floats at the RNA's
    precision, rotations in degrees (trailing zeros dropped, as the unit system does)."""
    if prop.type == "INT":
        return str(int(value))
    if prop.unit == "ROTATION":
        text = f"{math.degrees(value):.{max(prop.precision, 1)}f}".rstrip("0").rstrip(".")
        return ("0" if text == "-0" else text) + "\N{DEGREE SIGN}"
    if prop.subtype == "PERCENTAGE":
        return f"{value:.{prop.precision}f} %"
    return f"{value:.{prop.precision}f}"


def _value(data, prop):
    """What the field shows: (text, checked) where checked is the boolean's state (None
    for other kinds); arrays give a tuple of texts, one per component."""
    value = getattr(data, prop.identifier)
    if prop.type == "BOOLEAN":
        return (tuple("" for _ in value), tuple(value)) if prop.array_length > 0 else ("", bool(value))
    if prop.type in ("INT", "FLOAT"):
        if prop.array_length > 0:
            return tuple(_number(prop, v) for v in value), None
        return _number(prop, value), None
    if prop.type == "ENUM":
        items = {item.identifier: item.name for item in prop.enum_items}
        if prop.is_enum_flag:
            return ", ".join(items.get(v, v) for v in sorted(value)), None
        return items.get(value, value), None
    if prop.type == "POINTER":
        return (value.name if value is not None else ""), None
    if prop.type == "STRING":
        return str(value), None
    return str(value), None


class Layout(Node):
    """The recording UILayout: every method Blender's layout has that the panels call."""

    def __init__(self, kind="layout", parent=None, **options):
        super().__init__(kind, parent, **options)
        self.active = self.enabled = True
        self.use_property_split = parent.use_property_split if parent is not None else False
        self.use_property_decorate = parent.use_property_decorate if parent is not None else True
        self.alignment, self.scale_x, self.scale_y, self.alert = "EXPAND", 1.0, 1.0, False
        self.emboss, self.operator_context = "NORMAL", "INVOKE_DEFAULT"

    def _add(self, node):
        self.children.append(node)
        return node

    def _sub(self, kind, **options):
        return self._add(Layout(kind, self, **options))

    def row(self, **options):
        return self._sub("row", **options)

    def column(self, **options):
        return self._sub("column", **options)

    def box(self):
        return self._sub("box")

    def split(self, **options):
        return self._sub("split", **options)

    def grid_flow(self, **options):
        return self._sub("grid_flow", **options)

    def column_flow(self, **options):
        return self._sub("column_flow", **options)

    def separator(self, **options):
        self._add(Node("separator", self, **options))

    def prop(self, data, property, **options):
        assert property in data.bl_rna.properties, f"{type(data).__name__} has no property {property!r}"
        node = self._add(Node("prop", self, **options))
        node.identifier, node.data = property, data
        node.rna = data.bl_rna.properties[property]
        node.name = node.text if node.text is not None else node.rna.name
        node.value, node.checked = _value(data, node.rna)
        if node.rna.type == "ENUM":
            node.enum_items = [(item.identifier, item.name) for item in node.rna.enum_items]
            node.current = getattr(data, property)

    def operator(self, operator, **options):
        rna = _operator_rna(operator)
        node = self._add(Node("operator", self, **options))
        node.idname, node.properties = operator, {}
        node.name = node.text if node.text is not None else rna.name

        class _Properties:
            """The operator's properties as the panel sets them on the button."""

            def __setattr__(self, key, value):
                assert key in rna.properties, f"{operator} has no property {key!r}"
                node.properties[key] = value

        return _Properties()

    def operator_menu_enum(self, operator, property, **options):
        assert property in _operator_rna(operator).properties, (operator, property)
        node = self._add(Node("operator_menu_enum", self, **options))
        node.idname, node.identifier = operator, property
        node.name = node.text if node.text is not None else _operator_rna(operator).name

    def menu(self, menu, **options):
        node = self._add(Node("menu", self, **options))
        node.idname = menu
        node.name = node.text if node.text is not None else getattr(bpy.types, menu).bl_label

    def popover(self, panel, **options):
        node = self._add(Node("popover", self, **options))
        node.idname = panel
        node.name = node.text if node.text is not None else getattr(bpy.types, panel).bl_label

    def label(self, text="", **options):
        node = self._add(Node("label", self, **options))
        node.text = node.name = text

    def template_ID(self, data, property, **options):
        assert property in data.bl_rna.properties, f"{type(data).__name__} has no property {property!r}"
        node = self._add(Node("template_ID", self, **options))
        node.identifier, node.data = property, data
        node.rna = data.bl_rna.properties[property]
        node.name, _ = _value(data, node.rna)


def holder(panel, layout):
    """An object to call ``panel.draw`` on: the recorder as its ``layout``, and the
    panel class's own helpers (its staticmethods: ``_split``, ``_record``, ``_shared``)."""
    helpers = {}
    for cls in reversed(panel.__mro__):
        for name, attr in vars(cls).items():
            if isinstance(attr, staticmethod) and not name.startswith("__"):
                helpers[name] = attr
    helpers |= {name: getattr(panel, name) for name in ("bl_idname", "bl_label") if hasattr(panel, name)}
    return type("Holder", (), helpers | {"layout": layout})()


def draw(panel, context=None) -> Layout:
    """The tree ``panel`` (a Panel class or its bl_idname) draws in ``context``
    (bpy.context unless told)."""
    if isinstance(panel, str):
        panel = getattr(bpy.types, panel)
    assert inspect.isclass(panel), panel
    root = Layout()
    panel.draw(holder(panel, root), context if context is not None else bpy.context)
    return root
