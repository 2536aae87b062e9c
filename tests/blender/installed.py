"""Where the extension under test comes from, and the module it installs as."""

import os
import pathlib

ROOT = pathlib.Path(__file__).resolve().parents[2]
MODULE = "bl_ext.user_default.prt_bake"


def zip_path() -> pathlib.Path:
    """The zip `make build` made, named by PRT_ZIP (set by `make test`)."""
    named = os.environ.get("PRT_ZIP")
    if not named:
        raise RuntimeError("PRT_ZIP is not set: run the Blender tests with `make test` (it builds the zip first)")
    path = pathlib.Path(named)
    if not path.is_file():
        raise RuntimeError(f"{path} does not exist: run `make build`")
    return path
