"""Build dist/prt_bake-<version>.zip with Blender's own extension builder, then validate
it. The browser viewer's run-time files are bundled into viewer/site/ first
(bundle_viewer.py); tests, CI files, benchmark output and the rest of viewer/ are
excluded by the manifest's [build] table."""

import argparse
import pathlib
import subprocess
import sys

import bundle_viewer
from blender_tools import extension_cli

ROOT = pathlib.Path(__file__).resolve().parents[2]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--output", required=True, help="path of the .zip to write")
    args = parser.parse_args()
    out = pathlib.Path(args.output).resolve()
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_suffix(".zip.part")
    try:
        bundle_viewer.bundle()  # afresh: never a stale copy of the page in the zip
    except bundle_viewer.BundleError as err:
        raise SystemExit(f"build_extension: {err}") from None
    cli = [sys.executable, str(extension_cli())]
    subprocess.run(cli + ["build", "--source-dir", str(ROOT), "--output-filepath", str(tmp)], check=True)
    subprocess.run(cli + ["validate", str(tmp)], check=True)
    tmp.replace(out)  # only a validated package takes the final name
    print(f"built {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
