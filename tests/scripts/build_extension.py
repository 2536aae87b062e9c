"""Build dist/prt_bake-<version>.zip with Blender's own extension builder, then validate
it. Tests, CI files and benchmark output are excluded by the manifest's [build] table."""

import argparse
import pathlib
import subprocess
import sys

from blender_tools import extension_cli

ROOT = pathlib.Path(__file__).resolve().parents[2]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--output", required=True, help="path of the .zip to write")
    args = parser.parse_args()
    out = pathlib.Path(args.output).resolve()
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_suffix(".zip.part")
    cli = [sys.executable, str(extension_cli())]
    subprocess.run(cli + ["build", "--source-dir", str(ROOT), "--output-filepath", str(tmp)], check=True)
    subprocess.run(cli + ["validate", str(tmp)], check=True)
    tmp.replace(out)  # only a validated package takes the final name
    print(f"built {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
