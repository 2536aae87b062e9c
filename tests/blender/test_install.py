"""The extension as users get it: the built zip, Blender's installer, clean (un)register."""

import os
import subprocess
import sys
import tomllib
import zipfile

import addon_utils
import bpy

import bundle_viewer
from installed import MODULE, ROOT, zip_path


def test_zip_holds_exactly_the_addon_and_its_wheels(tmp_path):
    package = zipfile.ZipFile(zip_path())
    names = [n for n in package.namelist() if not n.endswith("/")]
    manifest = tomllib.loads((ROOT / "blender_manifest.toml").read_text())
    wheels = {w.removeprefix("./") for w in manifest["wheels"]}
    allowed_files = {"blender_manifest.toml", "__init__.py", "LICENSE", "README.md"} | wheels
    package.extractall(tmp_path, members=[n for n in names if n.startswith("viewer/site/")])
    page = {f"viewer/site/{f}" for f in bundle_viewer.page_files(tmp_path / "viewer" / "site")}  # as its page loads
    unexpected = [n for n in names if n not in allowed_files | page
                  and not (n.startswith(("prt/", "operators/", "panels/")) and n.endswith(".py"))]
    assert not unexpected, f"the zip carries files that are not the add-on: {unexpected}"
    assert wheels <= set(names) and {"blender_manifest.toml", "__init__.py"} <= set(names)
    assert any(n.startswith("prt/") for n in names) and any(n.startswith("operators/") for n in names)
    assert page <= set(names), f"the viewer's files missing from the zip: {sorted(page - set(names))}"


def test_manifest_promises():
    manifest = tomllib.loads((ROOT / "blender_manifest.toml").read_text())
    assert manifest["id"] == "prt_bake" and manifest["name"] == "PRT Bake"
    assert manifest["schema_version"] == "1.0.0" and manifest["blender_version_min"] == "4.5.0"
    assert manifest["license"] == ["SPDX:GPL-3.0-or-later"]
    assert "files" in manifest["permissions"]
    for platform in ("manylinux", "macosx_13_0_arm64", "macosx_13_0_x86_64", "win_amd64"):
        for python in ("cp311", "cp313"):  # Blender 4.5-5.0 run 3.11, 5.1-5.3 run 3.13
            assert [w for w in manifest["wheels"] if platform in w and f"-{python}-" in w], (platform, python)


def test_installed_extension_exposes_operators_and_settings(addon):
    assert MODULE in bpy.context.preferences.addons
    assert hasattr(bpy.ops.prt, "bake") and hasattr(bpy.ops.prt, "relight")
    props = bpy.ops.prt.bake.get_rna_type().properties
    assert {"order", "rays", "bounces", "effects"} <= set(props.keys())
    assert props["order"].default == 5 and props["rays"].default == 256 and props["bounces"].default == 1
    assert props["effects"].default == "AUTO"
    settings = bpy.types.Scene.bl_rna.properties["prt"].fixed_type.properties.keys()
    assert {"light_source", "image", "rotation", "strength", "exposure"} <= set(settings)


PANELS = ("PRT_PT_main", "PRT_PT_lighting", "PRT_PT_bake", "PRT_PT_display")
OPERATORS = ("PRT_OT_bake", "PRT_OT_relight", "PRT_OT_preview", "PRT_OT_material", "PRT_OT_export_gltf",
             "PRT_OT_view", "PRT_OT_bundled_hdri", "PRT_OT_lightmap_uv")


def live_handlers():
    lists = (bpy.app.handlers.depsgraph_update_post, bpy.app.handlers.frame_change_post, bpy.app.handlers.load_post)
    return sum(1 for handlers in lists for fn in handlers if fn.__module__.startswith(MODULE))


def test_disable_and_enable_twice(addon):
    for _ in range(2):
        addon_utils.disable(MODULE, default_set=True)
        assert not hasattr(bpy.types.Scene, "prt") and not hasattr(bpy.types, "PRT_OT_bake")
        assert not any(hasattr(bpy.types, name) for name in PANELS + OPERATORS)
        assert live_handlers() == 0
        addon_utils.enable(MODULE, default_set=True)
        assert hasattr(bpy.types.Scene, "prt") and hasattr(bpy.types.Mesh, "prt")
        assert all(hasattr(bpy.types, name) for name in PANELS + OPERATORS)
        assert live_handlers() == 3


def test_enabling_does_not_import_embreex(tmp_path):
    """Importing the add-on is cheap: embreex loads only when a bake needs rays."""
    script = (
        "import os, sys, tempfile\n"
        f"os.environ['HOME'] = {str(tmp_path)!r}\n"
        "import bpy\n"
        f"bpy.ops.extensions.package_install_files(filepath={str(zip_path())!r}, repo='user_default', "
        "enable_on_install=True)\n"
        f"assert {MODULE!r} in bpy.context.preferences.addons\n"
        "print('EMBREEX', 'embreex' in sys.modules)\n"
    )
    env = dict(os.environ, HOME=str(tmp_path))
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, env=env, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    assert "EMBREEX False" in out.stdout


def test_pipeline_enables_it_after_factory_startup(addon):
    """`blender -b --factory-startup` loads no user extensions: the README's pipeline
    line enables the installed one by module name, which must work."""
    bpy.ops.wm.read_factory_settings(use_empty=True)
    assert not hasattr(bpy.types.Scene, "prt")
    addon_utils.enable(MODULE, default_set=True)
    assert hasattr(bpy.types.Scene, "prt") and hasattr(bpy.types, "PRT_OT_bake")
    bpy.ops.mesh.primitive_ico_sphere_add()
    world = bpy.data.worlds.new("W")
    bpy.context.scene.world = world
    assert bpy.ops.prt.bake(order=2) == {"FINISHED"}
