"""The repository's own rules, read from its files (no Blender, no imports of the code):
the add-on's modules import each other without a cycle, the Blender layer's packages
import only down their floors, ``prt/`` never imports bpy, embreex is pinned once, and
nothing points outside the repository. Each check is shown to fail on a copy of the tree
that breaks its rule."""

import ast
import pathlib
import shutil

import pytest

import check_pins

ROOT = pathlib.Path(__file__).resolve().parents[2]
LAYERS = ("prt", "operators", "panels")


def _module_name(path: pathlib.Path, root: pathlib.Path) -> str:
    parts = list(path.relative_to(root).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts) or "<root>"


def _imports(path: pathlib.Path, root: pathlib.Path, modules: set) -> set:
    """The add-on modules ``path`` imports (relative imports resolved; a name imported
    from a package counts as its submodule when there is one)."""
    here = _module_name(path, root)
    package = here if path.name == "__init__.py" else here.rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names if a.name.split(".")[0] in LAYERS}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".") if package not in ("", "<root>") else []
                base = base[:len(base) - (node.level - 1)] if node.level > 1 else base
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if not target or target.split(".")[0] not in LAYERS:
                continue
            subs = {f"{target}.{a.name}" for a in node.names} & modules
            found |= subs or {target}
    return found & modules


def import_graph(root: pathlib.Path) -> dict:
    """module -> the add-on modules it imports, for prt/, operators/ and panels/. A
    package's ``__init__`` importing its submodules is how a package is made, not a
    cycle, so edges from a package to its own submodules are left out."""
    files = {_module_name(p, root): p for layer in LAYERS for p in (root / layer).rglob("*.py")}
    modules = set(files)
    graph = {}
    for name, path in files.items():
        edges = _imports(path, root, modules)
        if path.name == "__init__.py":
            edges = {e for e in edges if not e.startswith(name + ".")}
        graph[name] = edges - {name}
    return graph


def find_cycle(graph: dict) -> list:
    """One import cycle as [a, b, ..., a], or [] if there is none (depth-first search)."""
    state, stack = {}, []

    def visit(node):
        state[node] = "open"
        stack.append(node)
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == "open":
                return stack[stack.index(nxt):] + [nxt]
            if nxt not in state:
                cycle = visit(nxt)
                if cycle:
                    return cycle
        stack.pop()
        state[node] = "done"
        return []

    for node in sorted(graph):
        if node not in state:
            cycle = visit(node)
            if cycle:
                return cycle
    return []


@pytest.fixture
def tree(tmp_path):
    """A copy of the add-on's sources and the files the rules read, to break."""
    for layer in LAYERS:
        shutil.copytree(ROOT / layer, tmp_path / layer, ignore=shutil.ignore_patterns("__pycache__"))
    for name in ("blender_manifest.toml", *check_pins.REQUIREMENTS):
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(ROOT / name, tmp_path / name)
    return tmp_path


def test_the_graph_sees_the_layers_imports():
    graph = import_graph(ROOT)
    assert "operators.data.baked" in graph["operators.live.relight"]
    assert {"prt.relight", "prt.frames", "operators.data.lighting"} <= graph["operators.live.relight"]
    assert "operators.live.relight" in graph["operators.ops.relight_operator"]
    assert "operators.problems" in graph["panels.sidebar"]


def test_no_import_cycle():
    assert find_cycle(import_graph(ROOT)) == []


def test_a_cycle_is_found(tree):
    baked = tree / "operators" / "data" / "baked.py"
    upward = "from ..live import relight\nfrom . import mesh_io"
    baked.write_text(baked.read_text().replace("from . import mesh_io", upward))
    cycle = find_cycle(import_graph(tree))
    assert cycle[0] == cycle[-1] and "operators.data.baked" in cycle and "operators.live.relight" in cycle, cycle


def test_the_baked_module_is_a_leaf():
    """operators/data/baked.py imports no other operator module but the mesh glue (mesh_io,
    the shown surface and the shape keys under it, which import no operator module) and
    the words (operators/problems.py) and where Blender versions differ
    (operators/versions.py), which import nothing of ours."""
    graph = import_graph(ROOT)
    core = {"prt"} | {m for m in graph if m.startswith("prt.")}
    assert graph["operators.problems"] == set() and graph["operators.versions"] == set()
    core |= {"operators.versions"}
    assert graph["operators.data.shown"] <= core and graph["operators.data.shape_keys"] <= core
    glue = {"operators.data.mesh_io", "operators.data.shown", "operators.data.shape_keys", "operators.problems"}
    assert graph["operators.data.baked"] <= glue | core


# The floors of operators/, top to bottom: a module imports from its own floor or the
# floors below it, never from one above. Each name is a package (ops/, ...) or a module
# at the top of operators/ ("__init__" is operators/__init__.py). viewer/ stands aside:
# only ops/ imports it, and it imports nothing of the layer.
FLOORS = (("ops", "__init__", "properties", "shape_bake"), ("export",), ("live",), ("data",), ("problems", "versions"))
ASIDE = {"viewer": ("ops",)}  # room -> the rooms that may import it


def _room(module: str) -> str | None:
    """The package or top module of operators/ that ``module`` is in (None outside operators/)."""
    parts = module.split(".")
    if parts[0] != "operators":
        return None
    return parts[1] if len(parts) > 1 else "__init__"


def floor_breaks(graph: dict) -> list:
    """Each import inside operators/ against the floors (up a floor, into viewer/ from
    outside ops/, out of viewer/ into the layer), and each module on no floor."""
    height = {room: len(FLOORS) - i for i, floor in enumerate(FLOORS) for room in floor}
    breaks = []
    for module in sorted(m for m in graph if _room(m)):
        room = _room(module)
        if room not in height and room not in ASIDE:
            breaks.append(f"{module}: on no floor (FLOORS in tests/core/test_repository.py)")
            continue
        for target in sorted(t for t in graph[module] if _room(t)):
            there = _room(target)
            if room in ASIDE:
                breaks.append(f"{module} imports {target}: {room}/ imports nothing of the layer")
            elif there in ASIDE:
                if room not in ASIDE[there]:
                    breaks.append(f"{module} imports {target}: only {', '.join(ASIDE[there])}/ imports {there}/")
            elif there in height and height[there] > height[room]:
                breaks.append(f"{module} imports {target}: up a floor, {there} is over {room}")
    return breaks


def test_every_import_in_the_blender_layer_goes_down_the_floors():
    graph = import_graph(ROOT)
    assert {_room(m) for m in graph if _room(m)} <= {room for floor in FLOORS for room in floor} | set(ASIDE)
    assert "operators.live.relight" in graph["operators.export.export_shapes"]  # a floor down: allowed
    assert "operators.data.mesh_io" in graph["operators.data.materials"]  # the same floor: allowed
    assert floor_breaks(graph) == []


def test_an_import_up_a_floor_is_found(tree):
    """data/ importing from ops/ (at the top, and inside a function), live/ from export/,
    a module that reaches viewer/ from outside ops/, viewer/ importing the layer, and a
    module placed on no floor: each named with what it imports."""
    def add(path, text):
        path.write_text(path.read_text() + text)

    operators = tree / "operators"
    add(operators / "data" / "lightmap.py", "\nfrom ..ops import view_operator\n")
    add(operators / "data" / "shown.py", "\n\ndef _late():\n    from ..ops import preview_operator\n")
    add(operators / "live" / "viewport.py", "\nfrom ..export import export_looks\n")
    add(operators / "live" / "shadows.py", "\nfrom ..viewer import viewer_server\n")
    add(operators / "viewer" / "viewer_server.py", "\nfrom ..problems import Kind\n")
    (operators / "stray.py").write_text("from .data import mesh_io\n")
    assert floor_breaks(import_graph(tree)) == [
        "operators.data.lightmap imports operators.ops.view_operator: up a floor, ops is over data",
        "operators.data.shown imports operators.ops.preview_operator: up a floor, ops is over data",
        "operators.live.shadows imports operators.viewer.viewer_server: only ops/ imports viewer/",
        "operators.live.viewport imports operators.export.export_looks: up a floor, export is over live",
        "operators.stray: on no floor (FLOORS in tests/core/test_repository.py)",
        "operators.viewer.viewer_server imports operators.problems: viewer/ imports nothing of the layer",
    ]


def _bpy_importers(root):
    return sorted(str(p.relative_to(root)) for p in (root / "prt").rglob("*.py")
                  if any(isinstance(n, (ast.Import, ast.ImportFrom)) and
                         any((a.name if isinstance(n, ast.Import) else (n.module or "")).split(".")[0]
                             in ("bpy", "mathutils", "bpy_extras") for a in n.names)
                         for n in ast.walk(ast.parse(p.read_text()))))


def test_the_core_never_imports_blender(tree):
    assert _bpy_importers(ROOT) == []
    (tree / "prt" / "gltf.py").write_text("import bpy\n" + (tree / "prt" / "gltf.py").read_text())
    assert _bpy_importers(tree) == ["prt/gltf.py"]


def test_embreex_is_pinned_once(tree):
    assert check_pins.mismatches(ROOT) == []
    version = check_pins.manifest_version(ROOT)
    requirements = tree / check_pins.REQUIREMENTS[1]
    requirements.write_text(requirements.read_text().replace(f"embreex=={version}", "embreex==4.3.0"))
    assert check_pins.mismatches(tree) == [
        f"{check_pins.REQUIREMENTS[1]} pins embreex ['4.3.0']; blender_manifest.toml's wheels are {version}"]


def test_each_blender_pins_its_own_bpy_and_a_numpy_it_accepts(tree):
    """bpy 5.3 wants numpy 2 (1.26 has no CPython 3.13 wheel), 4.5 wants 1.26: one pin per Blender."""
    assert check_pins.mismatches(ROOT) == []
    newest = tree / "tests/requirements-5.3.txt"
    newest.write_text(newest.read_text().replace("numpy==2.3.5", "numpy==1.26.4"))
    lts = tree / "tests/requirements-4.5.txt"
    lts.write_text(lts.read_text().replace("bpy==4.5.18", "bpy==5.0.1"))
    (tree / "tests/requirements-5.4.txt").write_text("# python: 3.13\nbpy==5.4.0\n")
    text = (tree / "tests/requirements-5.2.txt").read_text()
    (tree / "tests/requirements-5.2.txt").write_text(text.replace("# python: 3.13", "# python: 3.11"))
    assert check_pins.mismatches(tree) == [
        "tests/requirements-5.4.txt: Blender 5.4 is not one check_pins.py knows (add it to BLENDERS, NUMPY_RANGES "
        "and PYTHONS)",
        "tests/requirements-4.5.txt pins bpy ['5.0.1']; it must pin one bpy 4.5.x",
        "tests/requirements-5.2.txt's first line is '# python: 3.11'; bpy 5.2 requires CPython 3.13: "
        "'# python: 3.13'",
        "tests/requirements-5.3.txt pins numpy ['1.26.4']; bpy 5.3 requires numpy>=2.2,<3.0"]


# Spelled in pieces, so that this file is not a hit itself (nor a grep's).
OUTSIDE = ("/" + "work/", ".." + "/shared", "shared" + "/models", "PRT_SHARED" + "_MODELS")
_SKIP = {"node_modules", ".git", "dist", "out", "wheels", "__pycache__"}  # and every venv, .venv*


def outside_hits(root: pathlib.Path) -> list:
    """Each text file of the tree naming a place outside it, with what it names."""
    files = [p for p in root.rglob("*") if p.is_file() and p.suffix in {".py", ".md", ".toml", ".ini", ".txt", ".mjs",
                                                                        ".json", ".cfg"}
             and not _SKIP & set(p.relative_to(root).parts)
             and not any(part.startswith(".venv") for part in p.relative_to(root).parts)]
    files += [f for f in (root / "Makefile", root / ".ci" / "run") if f.is_file()]
    return sorted(f"{p.relative_to(root)}: {word}" for p in files for word in OUTSIDE
                  if word in p.read_text(errors="replace"))


def test_nothing_points_outside_the_repository(tree):
    """No workspace path, shared folder or variable naming one: a clone from anywhere
    finds everything it needs inside itself."""
    assert outside_hits(ROOT) == []
    (tree / "README.md").write_text(f"models in {OUTSIDE[1]}/models\n")
    assert outside_hits(tree) == [f"README.md: {OUTSIDE[1]}", f"README.md: {OUTSIDE[2]}"]
