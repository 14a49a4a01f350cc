#!/usr/bin/env bash
# Sets up a virtual environment (scripts/venv.sh: which Python, which folder) and runs the suite
# on two processes (pytest-xdist; a test file stays on one process, so its module fixtures are
# built once). Arguments go to pytest after these: `bash scripts/test.sh -n 0` runs in one.
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/venv.sh
source scripts/cpu_paths.sh
exec "$VENV/bin/python" -m pytest -q -n 2 --dist loadfile "$@"
