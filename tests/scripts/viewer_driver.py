"""The browser viewer driven from a script: tests/gltf/viewer.mjs (headless Chromium)
on a job, its report back (see that file for both). The tests use
gltf_readers.browser_viewer, which fails a test with what to install instead."""

import json
import pathlib
import subprocess

ROOT = pathlib.Path(__file__).resolve().parents[2]


def run(job: dict, folder: pathlib.Path) -> dict:
    """Write ``job`` into ``folder``, run the driver, return its report; raises
    CalledProcessError when it fails (its stderr says why)."""
    job_path, out = folder / "viewer-job.json", folder / "viewer-out.json"
    job_path.write_text(json.dumps(job, default=str))
    subprocess.run(["node", str(ROOT / "tests/gltf/viewer.mjs"), str(job_path), str(out)], check=True)
    return json.loads(out.read_text())
