"""The quick start (README.md and docs/getting_started.md), step by step, as a new user
with only a release zip does it: each step is one of ``STEPS``, its words the page's,
done through the operators and properties the panel's buttons call, and its claim
checked before the next. tests/blender/test_quick_start.py runs it in a fresh Blender
(its own HOME) and holds the pages to these words.

    python tests/scripts/quick_start.py RELEASE_ZIP OUTPUT_DIR [--hold]

Prints ``STEP n ok: words`` for each step and writes OUTPUT_DIR/quick_start.json (what
the steps found: the viewer's URL among them); exits non-zero at the first claim that
fails. With ``--hold`` it then keeps the viewer served, the file also at
/files/0.glb (where the tests' browser driver asks for its first file), and says
``SERVING <url>`` until its stdin closes: the test opens the page in Chromium meanwhile.
"The viewport shows the colours" is checked on the 3D views of the startup file's
window (Blender as a module keeps one, undrawn).
"""

import json
import os
import pathlib
import sys
import urllib.request

import bpy
import numpy as np

MODULE = "bl_ext.user_default.prt_bake"
STEPS: list = []  # (the page's words, the function that does the step and checks its claim)


def step(words: str):
    def add(function):
        STEPS.append((words, function))
        return function
    return add


@step("Install: *Edit > Preferences > Get Extensions > Install from Disk*, pick your platform's zip "
      "(`prt_bake-0.1.0-linux_x64.zip` on Linux). The **PRT** tab appears in the 3D View's sidebar (N).")
def install(found: dict) -> None:
    result = bpy.ops.extensions.package_install_files(filepath=found["zip"], repo="user_default",
                                                      enable_on_install=True)
    assert result == {"FINISHED"} and MODULE in bpy.context.preferences.addons, "the extension did not install"
    panels = {getattr(bpy.types, name, None) for name in ("PRT_PT_main", "PRT_PT_lighting", "PRT_PT_bake")}
    assert None not in panels and all(p.bl_space_type == "VIEW_3D" and p.bl_region_type == "UI" and
                                      p.bl_category == "PRT" for p in panels), "no PRT tab in the sidebar"


@step("New scene: *File > New > General*, delete the Cube (X), *Add > Mesh > Monkey*.")
def monkey(found: dict) -> None:
    bpy.ops.wm.read_homefile(app_template="")
    bpy.data.objects.remove(bpy.data.objects["Cube"])
    bpy.ops.mesh.primitive_monkey_add()
    obj = bpy.context.active_object
    assert obj.name == "Suzanne" and obj.select_get() and len(obj.data.vertices) == 507
    found["object"] = obj.name


@step("Light: in the PRT tab's *Lighting*, *Blender's HDRIs > Forest*: the scene's flat World has nothing to "
      "turn, a bundled HDRI has.")
def light(found: dict) -> None:
    addon = sys.modules[MODULE]
    assert addon.operators.data.lighting.flat_world_note(bpy.context.scene), "the panel does not say the World is flat"
    assert bpy.ops.prt.bundled_hdri(hdri="forest") == {"FINISHED"}
    settings = bpy.context.scene.prt
    assert settings.light_source == "IMAGE" and pathlib.Path(settings.image.filepath).name == "forest.exr"


@step("Bake: *Bake > Bake PRT*. The bake says what it simulated and why, and the viewport shows the baked "
      "colours at once (Solid shading, Attribute colour); *Ctrl+Z* undoes the bake and the shading.")
def bake(found: dict) -> None:
    addon = sys.modules[MODULE]
    spaces = list(addon.operators.live.viewport.views(bpy.context))  # the 3D views of the window's screen
    before = [(s.shading.type, s.shading.color_type) for _, s in spaces]
    assert spaces and all(shading != ("SOLID", "VERTEX") for shading in before)
    obj = bpy.data.objects[found["object"]]
    for undone in (True, False):
        window = bpy.context.window_manager.windows[0]
        with bpy.context.temp_override(window=window):
            bpy.ops.ed.undo_push(message="Before the bake")
        # As the panel's button calls it (show_colours=True), with the operator's defaults.
        assert bpy.ops.prt.bake("INVOKE_DEFAULT", True, show_colours=True) == {"FINISHED"}
        assert obj.data.prt.is_baked, "no bake on the mesh"
        assert all((s.shading.type, s.shading.color_type) == ("SOLID", "VERTEX") for _, s in spaces), "not shown"
        if undone:
            with bpy.context.temp_override(window=window):
                assert bpy.ops.ed.undo() == {"FINISHED"}
            obj = bpy.data.objects[found["object"]]
            assert not obj.data.prt.is_baked, "Ctrl+Z left the bake"
            assert [(s.shading.type, s.shading.color_type) for _, s in spaces] == before, "the shading stayed"
    colours = _colours(obj)
    luminance = colours @ np.array([0.2126, 0.7152, 0.0722])
    assert np.ptp(luminance) > 0.2 * luminance.mean(), "the colours hardly vary: no shading to see"
    found["summary"] = obj.data.prt.summary
    found["colours"] = colours


@step("Turn: *Lighting > Rotation Z*: the colours relight live as the light turns.")
def turn(found: dict) -> None:
    obj = bpy.data.objects[found["object"]]
    settings = bpy.context.scene.prt
    settings.rotation = (0.0, 0.0, 1.5)
    turned = _colours(obj)
    assert np.abs(turned - found["colours"]).max() > 0.05, "turning the light changed nothing"
    settings.rotation = (0.0, 0.0, 0.0)
    assert np.allclose(_colours(obj), found["colours"], atol=1e-6), "turning back did not give the first light"


@step("Export: *Display > Export glTF (.glb)* (*Include Transfer* comes ticked), save `suzanne.glb`.")
def export(found: dict) -> None:
    path = pathlib.Path(found["output"]) / "suzanne.glb"
    assert bpy.ops.prt.export_gltf(filepath=str(path), include_transfer=True) == {"FINISHED"}
    document = _glb_json(path.read_bytes())
    (mesh,) = document["meshes"]
    assert "COLOR_0" in mesh["primitives"][0]["attributes"], "no baked light in the file"
    (node,) = [n for n in document["nodes"] if n.get("name") == found["object"]]
    assert "prt" in node.get("extras", {}), "no transfer for a viewer to relight"
    found["glb"] = str(path)


@step("View: *Display > View in Browser* exports the selection with its transfer and opens it in your browser, "
      "relit as you turn it (served on 127.0.0.1 only, stopped when Blender quits or after 30 idle minutes).")
def view(found: dict) -> None:
    assert bpy.ops.prt.view(open_browser=False) == {"FINISHED"}  # as the panel's button calls it
    server = sys.modules[MODULE].operators.viewer.viewer_server.current()
    assert server.url.startswith("http://127.0.0.1:"), server.url
    with urllib.request.urlopen(server.url, timeout=10) as page:
        assert b"PRT Bake viewer" in page.read()
    with urllib.request.urlopen(server.url.split("?")[0] + "model.glb", timeout=10) as model:
        document = _glb_json(model.read())
    (node,) = [n for n in document["nodes"] if n.get("name") == found["object"]]
    assert "prt" in node.get("extras", {}), "the served file cannot be relit"
    found["url"], found["served"] = server.url, str(server.files["/model.glb"])


def _colours(obj) -> np.ndarray:
    """(n, 3) the PRT colour attribute's linear RGB."""
    attribute = obj.data.color_attributes["PRT"]
    rgba = np.empty(len(attribute.data) * 4, dtype=np.float64)
    attribute.data.foreach_get("color", rgba)
    return rgba.reshape(-1, 4)[:, :3]


def _glb_json(blob: bytes) -> dict:
    """The JSON chunk of a .glb."""
    length = int.from_bytes(blob[12:16], "little")
    return json.loads(blob[20:20 + length])


def main(argv: list) -> int:
    hold = "--hold" in argv
    zip_path, output = [a for a in argv if a != "--hold"]
    found: dict = {"zip": str(pathlib.Path(zip_path).resolve()), "output": str(pathlib.Path(output).resolve())}
    for n, (words, function) in enumerate(STEPS, start=1):
        function(found)
        print(f"STEP {n} ok: {words}", flush=True)
    found.pop("colours")
    (pathlib.Path(output) / "quick_start.json").write_text(json.dumps(found, indent=1))
    if hold:
        server = sys.modules[MODULE].operators.viewer.viewer_server.current()
        server.files["/files/0.glb"] = pathlib.Path(found["served"])
        print(f"SERVING {found['url']}", flush=True)
        sys.stdin.read()  # until the test is done with the page
    return 0


if __name__ == "__main__":
    status = main(sys.argv[1:])
    if bpy.app.version < (5, 0, 0):  # 4.2 and 4.5 as modules may crash or hang at exit (conftest.py)
        sys.stdout.flush()
        os._exit(status)
    sys.exit(status)
