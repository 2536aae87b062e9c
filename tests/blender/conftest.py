"""Blender-side tests: the built extension, installed with Blender's own installer.

HOME points at a fresh temporary folder before bpy starts, so the install touches no
user configuration. The zip comes from ``make build`` (``PRT_ZIP`` names it).
"""

import os
import subprocess
import sys
import tempfile

os.environ["HOME"] = tempfile.mkdtemp(prefix="prt-home-")
for var in ("BLENDER_USER_RESOURCES", "BLENDER_USER_CONFIG", "BLENDER_USER_SCRIPTS", "BLENDER_USER_EXTENSIONS"):
    os.environ.pop(var, None)

import bpy  # noqa: E402  (must start after HOME is set)
import pytest  # noqa: E402

from installed import MODULE, ROOT, zip_path  # noqa: E402


@pytest.fixture(scope="session")
def addon():
    """The installed, enabled extension's package."""
    try:
        path = zip_path()
    except RuntimeError as err:
        pytest.fail(str(err))
    result = bpy.ops.extensions.package_install_files(
        filepath=str(path), repo="user_default", enable_on_install=True)
    assert result == {"FINISHED"}
    assert MODULE in bpy.context.preferences.addons, "the extension did not enable"
    return sys.modules[MODULE]


@pytest.fixture(scope="session")
def release(tmp_path_factory):
    """The folder `make release` writes (tests/scripts/release.py), made once for the
    tests that install a release zip as an artist does."""
    out = tmp_path_factory.mktemp("release") / "release"
    env = dict(os.environ, PYTHONPATH=str(ROOT / "tests" / "scripts"))
    done = subprocess.run([sys.executable, str(ROOT / "tests" / "scripts" / "release.py"), "--output-dir", str(out)],
                          capture_output=True, text=True, env=env, timeout=600)
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
    return out


@pytest.fixture
def scene(addon):
    """An empty scene with the extension enabled."""
    bpy.ops.wm.read_homefile(use_empty=True)
    assert hasattr(bpy.types.Scene, "prt")
    return bpy.context.scene


# Blender 4.2 as a Python module crashes at process exit once its glTF exporter has run
# (a destructor calls into the finalised interpreter), and 4.5's can hang there once an
# add-on property has an update callback (a background bake's script did, for 10 minutes);
# 5.0 and later and the Blender program are unaffected. Below 5.0 the session ends with
# os._exit after pytest has reported everything, keeping its status.
_MODULE_4_2 = not bpy.app.binary_path and bpy.app.version < (5, 0, 0)
_exit_status = [0]


def pytest_sessionfinish(session, exitstatus):
    _exit_status[0] = int(exitstatus)


@pytest.hookimpl(trylast=True)
def pytest_unconfigure(config):
    if _MODULE_4_2:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(_exit_status[0])
