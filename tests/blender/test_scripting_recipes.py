"""docs/scripting.md's Python recipes, run as written: each in a scene holding a selected
Suzanne under forest.exr (baked first for a recipe that does not bake), from a temporary
folder, so a recipe the add-on no longer supports fails here rather than in a user's
pipeline."""

import re

import bpy
import pytest

import scenes
from installed import ROOT

PAGE = ROOT / "docs" / "scripting.md"


def recipes() -> list:
    """(the heading above it, its code) of each ```python block of the page."""
    found, heading = [], ""
    for part in re.split(r"(^#{1,6} [^\n]*$|^```python\n.*?^```$)", PAGE.read_text(), flags=re.M | re.S):
        if part.startswith("#"):
            heading = part.lstrip("# ").strip()
        elif part.startswith("```python"):
            found.append((heading, part.removeprefix("```python\n").removesuffix("```")))
    return found


def test_the_page_has_its_recipes():
    assert len(recipes()) >= 5


@pytest.mark.parametrize("heading, code", recipes(), ids=[h for h, _ in recipes()])
def test_a_recipe_runs_as_written(scene, tmp_path, monkeypatch, heading, code):
    scenes.world_with_hdri(scene, "forest")
    bpy.ops.mesh.primitive_monkey_add()
    suzanne = bpy.context.active_object
    if "prt.bake(" not in code:  # a recipe for what follows a bake
        assert bpy.ops.prt.bake(order=3, rays=16) == {"FINISHED"}
    monkeypatch.chdir(tmp_path)
    exec(compile(code, f"{PAGE.name}: {heading}", "exec"), {"__name__": "__main__"})
    assert suzanne.data.prt.is_baked
    if "export_gltf" in code:
        assert (tmp_path / "out.glb").is_file()
