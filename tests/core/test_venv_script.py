"""tests/scripts/venv.sh, which the Makefile sets up every Blender's venv with: it finds
the CPython a requirements file's first line names by running each candidate (a pyenv
shim on the PATH can exist and fail), and where none runs it stops, naming what to
install, before making anything."""

import os
import pathlib
import subprocess

ROOT = pathlib.Path(__file__).resolve().parents[2]


def _run(tmp_path, first_line, path_dirs=(), **env):
    (tmp_path / "tests").mkdir(exist_ok=True)
    (tmp_path / "tests" / "requirements-9.9.txt").write_text(first_line + "\nbpy==9.9.0\n")
    clean = {"PATH": os.pathsep.join([*map(str, path_dirs), "/usr/bin", "/bin"]), "HOME": str(tmp_path),
             "PYENV_ROOT": str(tmp_path / "no-pyenv"), **env}
    return subprocess.run(["bash", str(ROOT / "tests" / "scripts" / "venv.sh"), "9.9", ".venv99"], cwd=tmp_path,
                          capture_output=True, text=True, env=clean, timeout=60)


def test_a_python_that_fails_when_run_is_not_taken_and_the_message_names_what_to_install(tmp_path):
    shims = tmp_path / "shims"
    shims.mkdir()
    shim = shims / "python3.99"
    shim.write_text("#!/bin/sh\necho 'pyenv: python3.99: command not found' >&2\nexit 127\n")
    shim.chmod(0o755)
    done = _run(tmp_path, "# python: 3.99", [shims])
    assert done.returncode == 1
    assert "Blender 9.9 as a module (bpy) needs CPython 3.99, and none runs here" in done.stderr
    assert "pyenv install 3.99" in done.stderr and "PYTHON3_99=/path/to/python3.99" in done.stderr
    assert not (tmp_path / ".venv99").exists()


def test_a_python_of_another_version_is_not_taken(tmp_path):
    """A PYTHON3_99 that runs but is some other CPython is refused, as a missing one is."""
    done = _run(tmp_path, "# python: 3.99", PYTHON3_99="/usr/bin/python3")
    assert done.returncode == 1 and "needs CPython 3.99" in done.stderr


def test_a_requirements_file_without_its_python_line_is_refused(tmp_path):
    done = _run(tmp_path, "# Blender 9.9")
    assert done.returncode == 1 and "first line must be '# python: 3.X'" in done.stderr


def test_an_unknown_blender_is_refused(tmp_path):
    done = subprocess.run(["bash", str(ROOT / "tests" / "scripts" / "venv.sh"), "0.1", ".venv01"], cwd=tmp_path,
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 1 and "no tests/requirements-0.1.txt" in done.stderr
