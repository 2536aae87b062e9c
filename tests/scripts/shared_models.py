"""Where the team's shared test meshes are (``shared/models``, see its README).

The workspace keeps ``shared/`` beside the repository; a clone elsewhere (CI's, a
temporary one) finds it through ``PRT_SHARED_MODELS``, then the folders above the clone,
then the workspace's own ``/work/shared/models``.
"""

import os
import pathlib

ROOT = pathlib.Path(__file__).resolve().parents[2]
WORKSPACE = pathlib.Path("/work/shared/models")


def folder() -> pathlib.Path:
    """The first candidate folder that holds the models (or the first candidate, so a
    message can name where they were expected)."""
    candidates = []
    if os.environ.get("PRT_SHARED_MODELS"):
        candidates.append(pathlib.Path(os.environ["PRT_SHARED_MODELS"]))
    candidates += [parent / "shared" / "models" for parent in ROOT.parents]
    candidates.append(WORKSPACE)
    for candidate in candidates:
        if (candidate / "README.md").is_file():
            return candidate
    return candidates[0]


def path(name: str) -> pathlib.Path:
    """The model file ``name`` (e.g. "spot.obj"); FileNotFoundError says where to put it."""
    found = folder() / name
    if not found.is_file():
        raise FileNotFoundError(f"{name} is not in {folder()}: the shared test models live in shared/models beside "
                                "the repository (or set PRT_SHARED_MODELS to their folder)")
    return found
