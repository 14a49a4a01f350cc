# Sourced by test.sh and reproduce.sh: makes the virtual environment $VENV (default .venv) with
# $PYTHON, or else with the newest Python on PATH that has a Drake wheel pinned in pyproject.toml
# (3.12: drake 1.58.0; 3.11: drake 1.51.1), and installs the package into it with extras "$1".
#   PYTHON=python3.11 bash scripts/test.sh            # choose the interpreter
#   PYTHON=python3.12 VENV=.venv312 bash scripts/test.sh   # a second environment beside .venv
VENV="${VENV:-.venv}"

supported() {  # the interpreter runs and is one that pyproject.toml's requires-python admits
  "$1" -c 'import sys; sys.exit(not (3, 11) <= sys.version_info[:2] <= (3, 12))' >/dev/null 2>&1
}

if [ ! -x "$VENV/bin/python" ]; then
  if [ -n "${PYTHON:-}" ]; then
    supported "$PYTHON" || { echo "PYTHON=$PYTHON is not a working Python 3.11 or 3.12" >&2; exit 2; }
    chosen="$PYTHON"
  else
    chosen=""
    for candidate in python3.12 python3.11 python3; do
      if supported "$candidate"; then chosen="$candidate"; break; fi
    done
    [ -n "$chosen" ] || { echo "no Python 3.11 or 3.12 on PATH; set PYTHON=/path/to/python" >&2; exit 2; }
  fi
  "$chosen" -m venv "$VENV"
elif [ -n "${PYTHON:-}" ] && [ "$("$PYTHON" -c 'import sys; print(sys.version_info[:2])' 2>/dev/null)" \
       != "$("$VENV/bin/python" -c 'import sys; print(sys.version_info[:2])')" ]; then
  echo "$VENV was made with another Python than PYTHON=$PYTHON: remove it, or set VENV=<another folder>" >&2
  exit 2
fi
"$VENV/bin/python" -m pip install -q --upgrade pip
"$VENV/bin/python" -m pip install -q -e ".${1:-}"
"$VENV/bin/python" -c "import importlib.metadata as m, platform
print('Python', platform.python_version() + ', drake', m.version('drake'))"
