"""The manifest's minimum, as Blender enforces it: a Blender older than
``blender_version_min`` refuses the extension with its own message and loads nothing of
it; one at the minimum or later installs it. `make test-4.2` runs this file under Blender
4.2 LTS (the last LTS below the minimum, 4.5); the other tiers run it too, where it
checks the other side."""

import os
import subprocess
import sys
import tomllib

import bpy
import pytest

from installed import MODULE, ROOT, zip_path


def _minimum() -> tuple[int, ...]:
    manifest = tomllib.loads((ROOT / "blender_manifest.toml").read_text())
    return tuple(int(p) for p in manifest["blender_version_min"].split("."))


@pytest.mark.smoke
def test_blender_refuses_the_extension_below_the_minimum_and_installs_it_from_there(tmp_path):
    script = (
        "import bpy\n"
        f"bpy.ops.extensions.package_install_files(filepath={str(zip_path())!r}, repo='user_default', "
        "enable_on_install=True)\n"
        f"print('INSTALLED', {MODULE!r} in bpy.context.preferences.addons, hasattr(bpy.types, 'PRT_OT_bake'))\n"
    )
    env = dict(os.environ, HOME=str(tmp_path), PYTHONUNBUFFERED="1")
    done = subprocess.run([sys.executable, "-u", "-c", script], capture_output=True, text=True, env=env, timeout=900)
    said = done.stdout + done.stderr
    minimum = _minimum()
    if bpy.app.version < minimum:
        running = ".".join(map(str, bpy.app.version))
        wanted = ".".join(map(str, minimum))
        assert "INSTALLED False False" in said, said[-2000:]
        assert (f"This Blender version ({running}) doesn't meet the minimum supported version ({wanted})"
                in said), said[-2000:]
    else:
        assert "INSTALLED True True" in said, said[-2000:]
