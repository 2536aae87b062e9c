"""Check that every wheel the manifest lists was downloaded, and nothing else is there."""

import pathlib
import sys
import tomllib

ROOT = pathlib.Path(__file__).resolve().parents[2]


def main() -> int:
    manifest = tomllib.loads((ROOT / "blender_manifest.toml").read_text())
    listed = {pathlib.Path(w).name for w in manifest.get("wheels", [])}
    present = {p.name for p in (ROOT / "wheels").glob("*.whl")}
    missing, extra = listed - present, present - listed
    for name in sorted(missing):
        print(f"missing wheel (listed in blender_manifest.toml, not downloaded): {name}")
    for name in sorted(extra):
        print(f"unlisted wheel in wheels/ (fix the manifest's wheels or WHEEL_PLATFORMS): {name}")
    return 1 if missing or extra else 0


if __name__ == "__main__":
    sys.exit(main())
