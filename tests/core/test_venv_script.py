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
    assert f" {shim} " in done.stderr  # tried, and passed over
    assert "pyenv install 3.99" in done.stderr and "PYTHON3_99=/path/to/python3.99" in done.stderr
    assert not (tmp_path / ".venv99").exists()


def test_a_python_of_another_version_is_not_taken(tmp_path):
    """A PYTHON3_99 that runs but is some other CPython is refused, as a missing one is."""
    done = _run(tmp_path, "# python: 3.99", PYTHON3_99="/usr/bin/python3")
    assert done.returncode == 1 and "needs CPython 3.99" in done.stderr
    assert "(tried: /usr/bin/python3 " in done.stderr  # the named one first


def test_the_first_python_that_runs_as_that_version_makes_the_venv_and_another_pythons_venv_is_refused(tmp_path):
    """A failing shim on the PATH is passed over for the interpreter that runs (this one's
    CPython, named through the PATH); the venv is made with it; a venv of another version
    already in the folder is refused with what to do. No package index is reached: the
    requirements file names nothing to install."""
    import sys
    want = "%d.%d" % sys.version_info[:2]
    shims, real = tmp_path / "shims", tmp_path / "real"
    shims.mkdir(), real.mkdir()
    (shims / f"python{want}").write_text("#!/bin/sh\nexit 127\n")
    (shims / f"python{want}").chmod(0o755)
    (real / f"python{want}").symlink_to(sys.executable if not hasattr(sys, "_base_executable")
                                        else sys._base_executable)
    (tmp_path / "tests").mkdir()
    (tmp_path / "tests" / "requirements-9.9.txt").write_text(f"# python: {want}\n")
    env = {"PATH": os.pathsep.join([str(shims), str(real), "/usr/bin", "/bin"]), "HOME": str(tmp_path),
           "PYENV_ROOT": str(tmp_path / "no-pyenv")}
    venv = ["bash", str(ROOT / "tests" / "scripts" / "venv.sh"), "9.9", ".venv99"]
    done = subprocess.run(venv, cwd=tmp_path, capture_output=True, text=True, env=env, timeout=300)
    assert done.returncode == 0, done.stderr
    assert (tmp_path / ".venv99" / ".installed").is_file() and (tmp_path / ".venv99" / "bin" / "python").exists()
    (tmp_path / "tests" / "requirements-9.9.txt").write_text("# python: 3.99\n")  # the folder's venv is 3.x, not 3.99
    done = subprocess.run(venv, cwd=tmp_path, capture_output=True, text=True, env=env, timeout=60)
    assert done.returncode != 0 and f"holds Python {want}, Blender 9.9 needs 3.99: remove .venv99" in done.stderr


def test_a_requirements_file_without_its_python_line_is_refused(tmp_path):
    done = _run(tmp_path, "# Blender 9.9")
    assert done.returncode == 1 and "first line must be '# python: 3.X'" in done.stderr


def test_an_unknown_blender_is_refused(tmp_path):
    done = subprocess.run(["bash", str(ROOT / "tests" / "scripts" / "venv.sh"), "0.1", ".venv01"], cwd=tmp_path,
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 1 and "no tests/requirements-0.1.txt" in done.stderr
