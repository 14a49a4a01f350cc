"""Runs a piece of code under another source tree of the package, for the A/B benchmark
scripts (`bench_ab.py`, `serve_cpu.py`): a fresh interpreter with that tree first on its path
(`-P`: not this folder), whose last printed line is a JSON object."""

from __future__ import annotations

import json
import os
import subprocess
import sys


def run_in_tree(tree: str, code: str, *args: object) -> dict:
    """The JSON object `code` prints last when run with `args` under the package in `tree`."""
    env = {**os.environ, "PYTHONPATH": os.path.abspath(tree)}
    out = subprocess.run([sys.executable, "-P", "-c", code, *map(str, args)], env=env,
                         capture_output=True, text=True, check=True).stdout
    return json.loads(out.strip().splitlines()[-1])
