"""The quick start as a new user does it, with only the Linux release zip: its steps are
tests/scripts/quick_start.py's, run in a fresh Blender with its own HOME, and the pages
give those steps, in that order, in those words."""

import os
import pathlib
import re
import subprocess
import sys

import pytest

import quick_start
from gltf_readers import browser_viewer
from installed import ROOT

PAGES = (ROOT / "README.md", ROOT / "docs" / "getting_started.md")


def quick_start_steps(page: pathlib.Path) -> list:
    """The numbered items of the page's "Quick start" section, each item's lines joined."""
    section = re.search(r"^## Quick start\n(.*?)(?=^## |\Z)", page.read_text(), re.S | re.M)
    assert section, f"{page.name} has no '## Quick start' section"
    items: list = []
    for line in section.group(1).splitlines():
        if re.match(r"\d+\. ", line):
            items.append(line.split(". ", 1)[1].strip())
        elif items and line.startswith("   ") and line.strip():
            items[-1] += " " + line.strip()
    return items


def test_the_pages_give_the_quick_starts_steps_in_order_in_its_words():
    words = [w for w, _ in quick_start.STEPS]
    for page in PAGES:
        assert quick_start_steps(page) == words, page.name


@pytest.mark.smoke
def test_the_quick_start_from_the_release_zip_does_what_each_step_says(release, tmp_path):
    """Install, a new scene with Suzanne, a bundled HDRI, the bake shown in the viewport
    and undone, the light turned, the export, the viewer served: each step's claim holds
    (quick_start.py checks each before the next); then the page it serves, in headless
    Chromium, relights the file as the light turns, with no error."""
    (package,) = release.glob("*-linux_x64.zip")
    env = dict(os.environ, HOME=str(tmp_path / "home"))
    for var in ("BLENDER_USER_RESOURCES", "BLENDER_USER_CONFIG", "BLENDER_USER_SCRIPTS", "BLENDER_USER_EXTENSIONS",
                "PYTHONPATH"):
        env.pop(var, None)
    script = [sys.executable, str(ROOT / "tests" / "scripts" / "quick_start.py"), str(package), str(tmp_path), "--hold"]
    with subprocess.Popen(script, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                          env=env) as run:
        said = []
        for line in run.stdout:
            said.append(line)
            if line.startswith("SERVING "):
                break
        try:
            assert said and said[-1].startswith("SERVING "), "".join(said)[-3000:]
            url = said[-1].split()[1]
            served = {"file": "the view's own export", "angles": [0.0, 1.5]}  # at /files/0.glb (--hold)
            report = browser_viewer({"loads": [served]}, tmp_path, served_at=url)
        finally:
            run.stdin.close()
            said += run.stdout.readlines()
        assert run.wait(timeout=60) == 0, "".join(said)[-3000:]
    ok = re.findall(r"^STEP (\d+) ok: ", "".join(said), re.M)
    assert ok == [str(n) for n in range(1, len(quick_start.STEPS) + 1)], "".join(said)[-3000:]
    (load,) = report["loads"]
    assert not load.get("error") and load["errors"] == [], (load.get("error"), load["errors"])
    (mesh,) = load["meshes"]
    first, turned = mesh["colors"]
    assert mesh["prt"] and len(first) == len(turned) > 0
    assert max(abs(a - b) for a, b in zip(first, turned, strict=True)) > 1e-3, "the page did not relight"
