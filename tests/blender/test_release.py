"""`make release`: one zip per platform, built by Blender's own builder, each with only
its platform's embreex wheel, validated; the Linux one installs and bakes here, and
Blender refuses another platform's."""

import os
import pathlib
import subprocess
import sys
import zipfile

from installed import MODULE, ROOT

PLATFORMS = ("linux_x64", "macos_arm64", "macos_x64", "windows_x64")


def _version():
    import tomllib
    return tomllib.loads((ROOT / "blender_manifest.toml").read_text())["version"]


def test_a_zip_per_platform_each_with_its_own_wheel_and_their_sums(release):
    names = sorted(p.name for p in release.glob("*.zip"))
    assert names == [f"prt_bake-{_version()}-{p}.zip" for p in PLATFORMS]
    tags = {"linux_x64": "manylinux", "macos_arm64": "macosx_13_0_arm64", "macos_x64": "macosx_13_0_x86_64",
            "windows_x64": "win_amd64"}
    for platform in PLATFORMS:
        wheels = [n for n in zipfile.ZipFile(release / f"prt_bake-{_version()}-{platform}.zip").namelist()
                  if n.endswith(".whl")]
        assert len(wheels) == 1 and tags[platform] in wheels[0], (platform, wheels)
    sums = (release / "SHA256SUMS").read_text().split("\n")
    assert sorted(line.split()[1] for line in sums if line) == names


def _install(package: pathlib.Path, home: pathlib.Path, then: str = "") -> subprocess.CompletedProcess:
    script = (
        "import bpy\n"
        f"result = bpy.ops.extensions.package_install_files(filepath={str(package)!r}, repo='user_default', "
        "enable_on_install=True)\n"
        f"print('INSTALLED', {MODULE!r} in bpy.context.preferences.addons)\n" + then
    )
    env = dict(os.environ, HOME=str(home))
    return subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, env=env, timeout=300)


def test_the_linux_zip_installs_and_bakes_and_another_platforms_is_refused(release, tmp_path):
    bake = ("bpy.ops.mesh.primitive_monkey_add()\n"
            "bpy.context.scene.world = bpy.data.worlds.new('W')\n"
            "print('BAKED', bpy.ops.prt.bake(order=3, rays=16, effects='SHADOWED'))\n")
    linux = _install(release / f"prt_bake-{_version()}-linux_x64.zip", tmp_path / "linux", bake)
    assert "INSTALLED True" in linux.stdout and "BAKED {'FINISHED'}" in linux.stdout, linux.stderr[-2000:]
    windows = _install(release / f"prt_bake-{_version()}-windows_x64.zip", tmp_path / "windows")
    said = windows.stdout + windows.stderr
    assert "INSTALLED False" in said and "isn't one of (windows-x64)" in said, said[-2000:]
