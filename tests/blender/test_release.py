"""`make release`: one zip per platform, built by Blender's own builder, each with only
its platform's embreex and xatlas wheels (CPython 3.11 and 3.13), validated; the Linux one installs
and bakes here under each Blender tested (it is in the smoke tier), and Blender refuses
another platform's."""

import os
import pathlib
import re
import subprocess
import sys
import zipfile

import pytest

from installed import MODULE, ROOT

PLATFORMS = ("linux_x64", "macos_arm64", "macos_x64", "windows_x64")


def _version():
    import tomllib
    return tomllib.loads((ROOT / "blender_manifest.toml").read_text())["version"]


def test_a_zip_per_platform_each_with_its_own_wheel_and_their_sums(release):
    names = sorted(p.name for p in release.glob("*.zip"))
    assert names == [f"prt_bake-{_version()}-{p}.zip" for p in PLATFORMS]
    tags = {"linux_x64": r"-manylinux[\w.]*_x86_64\.whl$", "macos_arm64": r"-macosx_\d+_\d+_arm64\.whl$",
            "macos_x64": r"-macosx_\d+_\d+_x86_64\.whl$", "windows_x64": r"-win_amd64\.whl$"}
    for platform in PLATFORMS:
        wheels = [n for n in zipfile.ZipFile(release / f"prt_bake-{_version()}-{platform}.zip").namelist()
                  if n.endswith(".whl")]
        packages = sorted((pathlib.PurePosixPath(w).name.split("-")[0], w.split("-")[2]) for w in wheels)
        assert packages == [("embreex", "cp311"), ("embreex", "cp313"), ("xatlas", "cp311"), ("xatlas", "cp313")]
        assert all(re.search(tags[platform], w) for w in wheels), (platform, wheels)
    sums = (release / "SHA256SUMS").read_text().split("\n")
    assert sorted(line.split()[1] for line in sums if line) == names


def _install(package: pathlib.Path, home: pathlib.Path, then: str = "") -> subprocess.CompletedProcess:
    """Install ``package`` in a fresh Blender (a new process, HOME its own), then run ``then``.
    Unbuffered, so what it printed reaches the pipe even if the process dies at exit (stdout
    to a pipe is block-buffered: a module's Blender dying at exit loses every line), and
    with 900 s, not 300, for a loaded machine: the two ways this test could fail once in a
    loaded run and pass alone that could be found (not reproduced here). A failure now
    says the exit status and both streams."""
    script = (
        "import bpy\n"
        f"result = bpy.ops.extensions.package_install_files(filepath={str(package)!r}, repo='user_default', "
        "enable_on_install=True)\n"
        f"print('INSTALLED', {MODULE!r} in bpy.context.preferences.addons)\n" + then
    )
    env = dict(os.environ, HOME=str(home), PYTHONUNBUFFERED="1")
    return subprocess.run([sys.executable, "-u", "-c", script], capture_output=True, text=True, env=env, timeout=900)


@pytest.mark.smoke
def test_the_linux_zip_installs_and_bakes_and_another_platforms_is_refused(release, tmp_path):
    bake = ("bpy.ops.mesh.primitive_monkey_add()\n"
            "bpy.context.scene.world = bpy.data.worlds.new('W')\n"
            "print('BAKED', bpy.ops.prt.bake(order=3, rays=16, effects='SHADOWED'))\n")
    linux = _install(release / f"prt_bake-{_version()}-linux_x64.zip", tmp_path / "linux", bake)
    assert "INSTALLED True" in linux.stdout and "BAKED {'FINISHED'}" in linux.stdout, \
        f"exit {linux.returncode}\n{linux.stdout[-2000:]}\n{linux.stderr[-2000:]}"
    windows = _install(release / f"prt_bake-{_version()}-windows_x64.zip", tmp_path / "windows")
    said = windows.stdout + windows.stderr
    assert "INSTALLED False" in said and "isn't one of (windows-x64)" in said, said[-2000:]
