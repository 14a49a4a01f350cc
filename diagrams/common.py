"""Shared by the diagram scripts: draws a built closed loop with GraphViz and writes SVGs.

Two drawings per family: the closed loop one level deep (`<family>.svg`), and the controller
diagram fully expanded (`<family>_controller.svg`: the task-space model, the nominal law and,
for the ISMC names, the sliding-mode layer wrapping it). GraphViz's `dot` must be on PATH
(Debian: apt-get install graphviz).
"""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path

from ftismc_drake.station.diagram import BuiltDiagram
from ftismc_drake.runs.io import atomic_write_text


def dot_to_svg(dot: str) -> str:
    if shutil.which("dot") is None:
        sys.exit("GraphViz's dot is not on PATH (Debian: apt-get install graphviz)")
    return subprocess.run(["dot", "-Tsvg"], input=dot, capture_output=True, text=True, check=True).stdout


# Where Drake writes a system's id: node names (s12, in nodes and edges), subgraph clusters
# (cluster12diagram, clusters12in), a diagram's port nodes (s12in) and the graph name (_12).
_SYSTEM_ID = re.compile(r"(?<![\w\"=])(clusters|cluster|s|_)(\d+)(?=diagram\b|subsystems\b|in\b|out\b|[ :\[{]|$)",
                        re.M)


def canonical_dot(dot: str) -> str:
    """The GraphViz text with system ids renumbered in order of appearance and each run of edge
    lines sorted: Drake numbers systems per process and lists connections in no fixed order, and
    a stable text keeps the committed SVGs from changing when nothing drawn has changed."""
    ids: dict[str, int] = {}
    dot = _SYSTEM_ID.sub(lambda m: f"{m.group(1)}{ids.setdefault(m.group(2), len(ids) + 1)}", dot)
    lines, out, edges = dot.splitlines(), [], []
    for line in lines + [""]:
        if "->" in line:
            edges.append(line)
            continue
        out.extend(sorted(edges, key=_natural))
        edges = []
        out.append(line)
    return "\n".join(out[:-1]) + "\n"


def _natural(text: str) -> list:
    return [int(part) if part.isdigit() else part for part in re.split(r"(\d+)", text)]


def write_svgs(built: BuiltDiagram, script: str) -> list[Path]:
    """Writes the two SVGs beside `script` (the family script's __file__); returns their paths."""
    stem = Path(script).resolve().with_suffix("")
    drawings = {
        stem.with_suffix(".svg"): built.diagram.GetGraphvizString(max_depth=1),
        stem.with_name(f"{stem.name}_controller.svg"): built.controller.GetGraphvizString(),
    }
    for path, dot in drawings.items():
        atomic_write_text(path, dot_to_svg(canonical_dot(dot)))
        print(path)
    return list(drawings)
