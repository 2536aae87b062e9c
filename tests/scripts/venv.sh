#!/usr/bin/env bash
# A virtual environment with one Blender as a module: venv.sh BLENDER DIR
#   BLENDER   a minor version with a tests/requirements-BLENDER.txt (its first line
#             "# python: 3.X" names the CPython its bpy wheel needs)
#   DIR       where the venv goes (.venv for the newest Blender)
# The Python is found by running each candidate, since a pyenv shim on PATH can exist and
# fail: $PYTHON3_11 / $PYTHON3_13 (whichever the Blender needs), every python3.X on the PATH
# (not only the first: a shim can stand before the real one), every pyenv install of 3.X,
# /usr/bin and /usr/local/bin. None runs: exit 1 saying what to install.
set -euo pipefail
blender="$1"; dir="$2"
req="tests/requirements-$blender.txt"
[ -f "$req" ] || { echo "venv.sh: no $req: Blender $blender is not one the tests know" >&2; exit 1; }
want="$(sed -n '1s/^# python: *\([0-9.]*\).*/\1/p' "$req")"
[ -n "$want" ] || { echo "venv.sh: $req's first line must be '# python: 3.X'" >&2; exit 1; }

runs() {  # the path of $1 if it runs and is CPython $want
  [ -n "$1" ] && "$1" -c "import sys; sys.exit(0 if '%d.%d' % sys.version_info[:2] == '$want' else 1)" \
    >/dev/null 2>&1
}
python=""
if [ ! -x "$dir/bin/python" ]; then
  override_var="PYTHON${want/./_}"
  candidates=("${!override_var:-}")
  while IFS= read -r p; do candidates+=("$p"); done < <(type -ap "python$want" || true)
  if command -v pyenv >/dev/null 2>&1; then
    root="$(pyenv root 2>/dev/null || true)"
    for p in "$root"/versions/"$want"*/bin/python"$want"; do candidates+=("$p"); done
  fi
  for p in "${PYENV_ROOT:-$HOME/.pyenv}"/versions/"$want"*/bin/python"$want"; do candidates+=("$p"); done
  candidates+=("/usr/bin/python$want" "/usr/local/bin/python$want")
  for c in "${candidates[@]}"; do
    if runs "$c"; then python="$c"; break; fi
  done
  if [ -z "$python" ]; then
    echo "Blender $blender as a module (bpy) needs CPython $want, and none runs here (tried: ${candidates[*]})." >&2
    echo "Install Python $want (pyenv install $want, or the system's python$want package)," \
         "or name it: make ... PYTHON${want/./_}=/path/to/python$want" >&2
    exit 1
  fi
  if ! "$python" -m venv "$dir"; then  # e.g. Debian's python3.X without its venv package
    rm -rf "$dir"
    echo "venv.sh: $python could not make a venv in $dir (Debian: apt-get install python$want-venv)" >&2
    exit 1
  fi
fi
"$dir/bin/python" -c "import sys; sys.exit(0 if '%d.%d' % sys.version_info[:2] == '$want' else
  'venv.sh: $dir holds Python %d.%d, Blender $blender needs $want: remove $dir' % sys.version_info[:2])"
"$dir/bin/python" -m pip install -q --disable-pip-version-check -r "$req"
touch "$dir/.installed"
