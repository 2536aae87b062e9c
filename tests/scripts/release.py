"""`make release`: one extension zip per platform with Blender's own builder
(``--split-platforms``), each carrying only its platform's wheels of each bundled package
(embreex, xatlas; one per CPython Blender bundles: 3.11 for 4.5-5.0, 3.13 for 5.1-5.3), each validated, with
their SHA-256 sums, in dist/release/ (replaced whole, only once every zip is built and
checked).

    python tests/scripts/release.py [--output-dir dist/release]
"""

import argparse
import hashlib
import pathlib
import re
import shutil
import subprocess
import sys
import tomllib
import zipfile

import bundle_viewer
from blender_tools import extension_cli

ROOT = pathlib.Path(__file__).resolve().parents[2]
# Blender's platform names, and the platform tag each one's wheels carry (embreex's macOS
# wheels are for macOS 13, xatlas's for 10.14 and 11: any macosx_* of the machine).
WHEEL_TAGS = {"linux-x64": re.compile(r"-manylinux[\w.]*_x86_64\.whl$"),
              "macos-arm64": re.compile(r"-macosx_\d+_\d+_arm64\.whl$"),
              "macos-x64": re.compile(r"-macosx_\d+_\d+_x86_64\.whl$"), "windows-x64": re.compile(r"-win_amd64\.whl$")}
# The packages a zip bundles, and the CPython ABI of each one's wheels, one of each: Blender installs its own.
PACKAGES = ("embreex", "xatlas")
PYTHON_TAGS = ("cp311", "cp313")


def wheel_pythons(wheels: list[str]) -> list[str]:
    """The (package, CPython tag) of each wheel name, in order: ("embreex", "cp311"), ..."""
    return [tuple(pathlib.PurePosixPath(w).name.split("-")[i] for i in (0, 2)) for w in wheels]


def checked(package: pathlib.Path) -> str:
    """The platform ``package`` is for, after checking that its manifest (the builder's
    ``[build.generated]`` table, which overrides the source's lists) names that one
    platform and exactly that platform's wheels (one per package of PACKAGES and CPython
    of PYTHON_TAGS), that they are inside and no other is; SystemExit with what is wrong
    otherwise."""
    with zipfile.ZipFile(package) as z:
        manifest = tomllib.loads(z.read("blender_manifest.toml").decode())
        names = set(z.namelist())
    manifest = manifest.get("build", {}).get("generated", manifest)
    platforms = manifest.get("platforms", [])
    if len(platforms) != 1 or platforms[0] not in WHEEL_TAGS:
        raise SystemExit(f"{package.name}: its manifest names platforms {platforms}, not one of {list(WHEEL_TAGS)}")
    wheels = sorted(w.removeprefix("./") for w in manifest.get("wheels", []))
    tag = WHEEL_TAGS[platforms[0]]
    inside = sorted(n for n in names if n.endswith(".whl"))
    want = sorted((p, py) for p in PACKAGES for py in PYTHON_TAGS)
    if not all(tag.search(w) for w in wheels) or sorted(wheel_pythons(wheels)) != want or inside != wheels:
        raise SystemExit(f"{package.name}: for {platforms[0]} it should carry one {tag.pattern} wheel of each of "
                         f"{PACKAGES} for each of {PYTHON_TAGS}; its manifest names {wheels}, it holds {inside}")
    return platforms[0]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--output-dir", default=str(ROOT / "dist" / "release"), help="where the zips go")
    args = parser.parse_args()
    out = pathlib.Path(args.output_dir).resolve()
    part = out.with_name(out.name + ".part")
    shutil.rmtree(part, ignore_errors=True)
    part.mkdir(parents=True)
    try:
        bundle_viewer.bundle()  # afresh, as `make build` does: never a stale copy of the page in a zip
    except bundle_viewer.BundleError as err:
        raise SystemExit(f"release: {err}") from None
    cli = [sys.executable, str(extension_cli())]
    subprocess.run(cli + ["build", "--split-platforms", "--source-dir", str(ROOT), "--output-dir", str(part)],
                   check=True)
    packages = sorted(part.glob("*.zip"))
    built = {checked(p): p for p in packages}
    if sorted(built) != sorted(WHEEL_TAGS):
        raise SystemExit(f"built packages for {sorted(built)}, expected {sorted(WHEEL_TAGS)}")
    for package in packages:
        subprocess.run(cli + ["validate", str(package)], check=True)
    sums = [f"{hashlib.sha256(p.read_bytes()).hexdigest()}  {p.name}" for p in packages]
    (part / "SHA256SUMS").write_text("\n".join(sums) + "\n")
    shutil.rmtree(out, ignore_errors=True)
    part.replace(out)  # only a release whose every zip is checked takes the final name
    for p in packages:
        print(f"released {out / p.name} ({(out / p.name).stat().st_size / 2**20:.1f} MiB)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
