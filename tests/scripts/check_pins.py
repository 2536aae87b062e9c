"""The pins, one source each, read by `make lint`:

- the bundled wheels (embreex, xatlas: ``BUNDLED``): the wheels blender_manifest.toml lists
  are the source; every requirements file that installs them must pin that version of
  each (the Makefile reads it from the manifest).
- bpy and numpy, one pin per Blender: tests/requirements-<minor>.txt pins exactly one bpy of
  that minor and one numpy inside the range that bpy wheel declares (its Requires-Dist,
  NUMPY_RANGES below), since a numpy outside it is not the numpy that Blender runs; its
  first line names the CPython that wheel requires (Requires-Python, PYTHONS below), which
  tests/scripts/venv.sh finds; and no requirements file is of a Blender not listed here.

Prints each mismatch and exits 1 if there is any.

    .venv/bin/python tests/scripts/check_pins.py      (make lint runs it)
"""

import pathlib
import re
import sys
import tomllib

ROOT = pathlib.Path(__file__).resolve().parents[2]
# Every Blender the tests know; 4.2 only checks that it refuses the release (no embreex).
BLENDERS = ("4.2", "4.5", "5.0", "5.1", "5.2", "5.3")
REQUIREMENTS = tuple(f"tests/requirements-{b}.txt" for b in BLENDERS)
NO_EMBREEX = ("tests/requirements-4.2.txt",)  # nor any other bundled wheel
# The wheels the extension bundles: Embree's ray queries, and xatlas for Make Lightmap UV.
BUNDLED = ("embreex", "xatlas")
# numpy's range in each bpy wheel's METADATA (Requires-Dist), [low, high): 4.5 and 5.0 on
# CPython 3.11 want numpy 1.26, 5.1-5.3 on 3.13 want numpy 2.2 or later (4.2's wheel names
# no range; it bundles 1.26).
NUMPY_RANGES = {"4.2": ((1, 26), (2, 0)), "4.5": ((1, 26), (2, 0)), "5.0": ((1, 26), (2, 0)),
                "5.1": ((2, 2), (3, 0)), "5.2": ((2, 2), (3, 0)), "5.3": ((2, 2), (3, 0))}
# Each bpy wheel's Requires-Python.
PYTHONS = {"4.2": "3.11", "4.5": "3.11", "5.0": "3.11", "5.1": "3.13", "5.2": "3.13", "5.3": "3.13"}


def manifest_version(root: pathlib.Path = ROOT, package: str = "embreex") -> str:
    """The version of ``package`` in the manifest's wheels; ValueError unless they all share one."""
    manifest = tomllib.loads((root / "blender_manifest.toml").read_text())
    wheel = re.compile(rf"^{re.escape(package)}-(?P<version>[^-]+)-")
    versions = {m["version"] for w in manifest.get("wheels", [])
                if (m := wheel.match(pathlib.PurePosixPath(w).name))}
    if len(versions) != 1:
        raise ValueError(f"blender_manifest.toml's {package} wheels must share one version, found {sorted(versions)}")
    return versions.pop()


def pins(text: str, package: str) -> list[str]:
    """Every version ``package==`` is pinned to in a requirements file's text."""
    line = re.compile(rf"^{re.escape(package)}==(?P<version>\S+)\s*(#.*)?$")
    return [m["version"] for raw in text.splitlines() if (m := line.match(raw.strip()))]


def _release(version: str) -> tuple[int, ...]:
    return tuple(int(p) for p in re.findall(r"\d+", version)[:2])


def blender_mismatches(name: str, blender: str, text: str) -> list[str]:
    """What is wrong with one Blender's bpy and numpy pins, in words."""
    found = []
    bpy = pins(text, "bpy")
    if len(bpy) != 1 or not bpy[0].startswith(blender + "."):
        found.append(f"{name} pins bpy {bpy or 'nowhere'}; it must pin one bpy {blender}.x")
    numpy = pins(text, "numpy")
    low, high = NUMPY_RANGES[blender]
    if len(numpy) != 1 or not low <= _release(numpy[0]) < high:
        want = f">={'.'.join(map(str, low))},<{'.'.join(map(str, high))}"
        found.append(f"{name} pins numpy {numpy or 'nowhere'}; bpy {blender} requires numpy{want}")
    first = text.splitlines()[0] if text else ""
    if first != f"# python: {PYTHONS[blender]}":
        found.append(f"{name}'s first line is {first!r}; bpy {blender} requires CPython {PYTHONS[blender]}: "
                     f"'# python: {PYTHONS[blender]}'")
    return found


def mismatches(root: pathlib.Path = ROOT) -> list[str]:
    """Every requirements file whose bundled wheels', bpy or numpy pin is wrong, in words."""
    try:
        wanted = {package: manifest_version(root, package) for package in BUNDLED}
    except ValueError as err:
        return [str(err)]
    found = [f"{p.relative_to(root)}: Blender {p.stem.removeprefix('requirements-')} is not one check_pins.py knows "
             "(add it to BLENDERS, NUMPY_RANGES and PYTHONS)"
             for p in sorted((root / "tests").glob("requirements-*.txt"))
             if str(p.relative_to(root)) not in REQUIREMENTS]
    for blender, name in zip(BLENDERS, REQUIREMENTS, strict=True):
        text = (root / name).read_text()
        for package, want in wanted.items():
            pinned = pins(text, package)
            if name not in NO_EMBREEX and pinned != [want]:
                found.append(f"{name} pins {package} {pinned or 'nowhere'}; blender_manifest.toml's wheels are {want}")
        found += blender_mismatches(name, blender, text)
    return found


def main() -> int:
    problems = mismatches()
    for p in problems:
        print(p)
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
