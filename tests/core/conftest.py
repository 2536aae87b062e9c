"""pytest setup for the pure-numpy core tests: make ``prt`` (at the repository root) and
the independent reference helpers in this folder importable. No bpy anywhere here."""

import sys
from pathlib import Path

_HERE = Path(__file__).resolve().parent
_ROOT = Path(__file__).resolve().parents[2]  # tests/core/conftest.py -> repository root

for _p in (str(_ROOT), str(_HERE)):
    if _p not in sys.path:
        sys.path.insert(0, _p)
