"""Regenerates every diagram SVG in this folder: `python diagrams/render_all.py`.

Each family script runs in its own process, so the SVG is the same as running that script alone
(Drake numbers systems per process, and the numbers appear in the GraphViz text). A family
whose scenario YAML is not shipped is skipped with a note.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

from ftismc_drake.station.scenario import SCENARIOS_DIR

HERE = Path(__file__).resolve().parent
FAMILIES = ("paper_two_link.py", "three_link.py", "seven_link.py")


def scenario_of(script: Path) -> str:
    """The SCENARIO constant of a family script, read without running it."""
    for node in ast.parse(script.read_text()).body:
        if isinstance(node, ast.Assign) and any(getattr(t, "id", "") == "SCENARIO" for t in node.targets):
            return ast.literal_eval(node.value)
    raise ValueError(f"{script} defines no SCENARIO")


def main() -> int:
    failed = 0
    for name in FAMILIES:
        script = HERE / name
        if not (SCENARIOS_DIR / scenario_of(script)).is_file():
            print(f"skip {name}: scenarios/{scenario_of(script)} is not shipped")
            continue
        failed += subprocess.run([sys.executable, str(script)], cwd=HERE).returncode != 0
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
