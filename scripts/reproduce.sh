#!/usr/bin/env bash
# Sets up a virtual environment in .venv (if missing) and reruns the paper's study into
# results/paper (Table 1, figures, Assumption-1 check). Extra arguments go to `ftismc reproduce`.
set -euo pipefail
cd "$(dirname "$0")/.."
if [ ! -x .venv/bin/python ]; then
  python3.11 -m venv .venv 2>/dev/null || python3 -m venv .venv
fi
.venv/bin/python -m pip install -q --upgrade pip
.venv/bin/python -m pip install -q -e .
exec .venv/bin/ftismc reproduce --out results/paper "$@"
