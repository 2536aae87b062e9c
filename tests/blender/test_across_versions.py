"""A .blend carried between the minimum Blender (4.5 LTS) and the one running the tests (the
newest): baked in one, opened and relit in the other, the transfer read back bit for bit,
the bake not called stale, and the relight under the same light the colours it was saved
with (within float32 rounding: the two Blenders' numpy differ, 1.26 and 2.3). Each side
is tests/scripts/across_versions.py in a Blender of its own. ``PRT_MINIMUM_PYTHON`` names
the minimum's Python (`make test` sets it to .venv45's)."""

import json
import os
import pathlib
import subprocess
import sys
import tomllib

import bpy
import numpy as np
import pytest

from installed import ROOT, zip_path

SCRIPT = ROOT / "tests" / "scripts" / "across_versions.py"
MINIMUM = tuple(int(p) for p in tomllib.loads((ROOT / "blender_manifest.toml").read_text())["blender_version_min"]
                .split("."))
# Under the minimum itself (`make test-4.5`) there is no other side to carry a file to.
pytestmark = pytest.mark.skipif(bpy.app.version[:2] == MINIMUM[:2], reason="this Blender is the minimum: no other side")


def _minimum_python() -> str:
    named = os.environ.get("PRT_MINIMUM_PYTHON")
    if not named or not pathlib.Path(named).is_file():
        pytest.fail("PRT_MINIMUM_PYTHON names no Python: run the tests with `make test` (it sets up .venv45)")
    return named


def _side(python: str, mode: str, blend: pathlib.Path, out: pathlib.Path) -> dict:
    done = subprocess.run([python, "-u", str(SCRIPT), str(zip_path()), mode, str(blend), str(out)],
                          capture_output=True, text=True, timeout=900, env=dict(os.environ, PYTHONUNBUFFERED="1"))
    assert done.returncode == 0 and out.is_file(), f"{mode} in {python}: exit {done.returncode}\n" \
        f"{done.stdout[-2000:]}\n{done.stderr[-2000:]}"
    return json.loads(out.read_text())


def _carried_across(baker: str, opener: str, tmp_path: pathlib.Path):
    blend = tmp_path / "baked.blend"
    baked = _side(baker, "bake", blend, tmp_path / "baked.json")
    opened = _side(opener, "open", blend, tmp_path / "opened.json")
    return baked, opened


def _check(baked: dict, opened: dict):
    assert baked["blender"] != opened["blender"], "both sides ran the same Blender"
    assert baked["hashes"] and opened["hashes"] == baked["hashes"]  # every _prt_ attribute, bit for bit
    assert opened["record"] == baked["record"] and opened["record"]["is_baked"]
    assert opened["stale"] == "" and baked["stale"] == ""
    # the modifiers' settings, the geometry-nodes input among them, read as the other recorded them
    assert opened["modifiers"] == baked["modifiers"] == ["SUBSURF", "NODES"]
    assert opened["reshaped"] == "" and baked["reshaped"] == ""
    assert opened["colours"] == baked["colours"]  # the saved colours, as saved
    assert opened["relight"] == ["FINISHED"]
    relit = np.array(opened["relit"])
    assert relit.shape == np.array(baked["colours"]).shape and np.isfinite(relit).all()
    # under the light it was saved with: the colours it was saved with, and the baker's own relight
    np.testing.assert_allclose(relit, np.array(baked["colours"]), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(relit, np.array(baked["relit"]), rtol=1e-5, atol=1e-6)


def test_a_file_baked_under_the_minimum_opens_and_relights_under_this_blender(tmp_path):
    baked, opened = _carried_across(_minimum_python(), sys.executable, tmp_path)
    assert opened["blender"] == bpy.app.version_string
    _check(baked, opened)


def test_a_file_baked_under_this_blender_opens_and_relights_under_the_minimum(tmp_path):
    baked, opened = _carried_across(sys.executable, _minimum_python(), tmp_path)
    _check(baked, opened)
