"""Where a benchmark's figures came from: the command, commit, date, CPU and Blender.

Every benchmark prints ``line()`` under its table and stores ``record()`` in its JSON,
so a figure quoted in the README can be traced to the run that made it.
"""

import datetime
import os
import pathlib
import platform
import subprocess
import sys

ROOT = pathlib.Path(__file__).resolve().parents[2]


def _cpu() -> str:
    try:
        for line in pathlib.Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _commit() -> str:
    try:
        sha = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"], capture_output=True,
                             text=True, check=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(ROOT), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, check=True).stdout.strip()
        return sha + ("+changes" if dirty else "")
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def _blender() -> str:
    try:
        import bpy
        return bpy.app.version_string
    except ImportError:
        return "none"


def record() -> dict:
    """The run's provenance, for the benchmark's JSON."""
    return {"command": " ".join([pathlib.Path(sys.executable).name] + sys.argv), "commit": _commit(),
            "date": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
            "cpu": _cpu(), "cores": os.cpu_count(), "blender": _blender()}


def line() -> str:
    """The provenance in one printed line."""
    r = record()
    return (f"({r['command']}; commit {r['commit']}; {r['date']}; {r['cpu']}, {r['cores']} cores; "
            f"Blender {r['blender']})")


def write(name: str, figures: dict) -> None:
    """Print the provenance line, then write ``figures`` with it to
    tests/bench/results/``name``.json."""
    import json
    print(line())
    figures["provenance"] = record()
    out = ROOT / "tests" / "bench" / "results"
    out.mkdir(parents=True, exist_ok=True)
    (out / f"{name}.json").write_text(json.dumps(figures, indent=1))
