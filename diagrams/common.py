"""Shared by the diagram scripts: draws a built closed loop with GraphViz and writes SVGs.

Two drawings per family: the closed loop one level deep (`<family>.svg`), and the controller
diagram fully expanded (`<family>_controller.svg`: the task-space model, the nominal law and,
for the ISMC names, the sliding-mode layer wrapping it). Each SVG is drawn from the GraphViz text
committed beside it (`<family>.dot`, `<family>_controller.dot`); tests/test_diagrams.py compares
that text with what the code builds now, so a stale drawing fails the suite without GraphViz.
Drawing needs GraphViz's `dot` on PATH (Debian/Ubuntu: apt-get install graphviz; macOS: brew
install graphviz).
"""

from __future__ import annotations

import hashlib
import importlib.metadata
import re
import shutil
import subprocess
import sys
from pathlib import Path

from ftismc_drake.station.diagram import BuiltDiagram
from ftismc_drake.runs.io import atomic_write_text


REDRAW = "redraw every diagram with: python diagrams/render_all.py (needs GraphViz: apt-get install graphviz)"


def dot_to_svg(dot: str) -> str:
    if shutil.which("dot") is None:
        sys.exit("GraphViz's dot is not on PATH (Debian/Ubuntu: apt-get install graphviz; macOS: brew install graphviz)")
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


def drawings(built: BuiltDiagram, script: str) -> dict[Path, str]:
    """The family's two drawings as canonical GraphViz text, keyed by their .dot path beside
    `script` (the family script's __file__)."""
    stem = Path(script).resolve().with_suffix("")
    return {
        stem.with_suffix(".dot"): canonical_dot(built.diagram.GetGraphvizString(max_depth=1)),
        stem.with_name(f"{stem.name}_controller.dot"): canonical_dot(built.controller.GetGraphvizString()),
    }


def drake_version() -> str:
    return importlib.metadata.version("drake")


def dot_file_text(dot: str) -> str:
    """What a committed .dot holds: a header naming the Drake that drew it, then the drawing."""
    return f"// drake {drake_version()}; {REDRAW}\n{dot}"


def svg_text(dot_text: str) -> str:
    """The SVG of a committed .dot's text, stamped with that text's hash so that a test can tell,
    without GraphViz, whether the SVG was drawn from the .dot beside it."""
    svg = dot_to_svg(dot_text)
    head, _, rest = svg.partition("<svg")
    return f"{head}<!-- drawn from dot text sha256 {dot_sha256(dot_text)} -->\n<svg{rest}"


def dot_sha256(dot_text: str) -> str:
    return hashlib.sha256(dot_text.encode()).hexdigest()


_SVG_STAMP = re.compile(r"<!-- drawn from dot text sha256 ([0-9a-f]{64}) -->")


def svg_stamp(svg: str) -> str | None:
    """The hash of the .dot text an SVG was drawn from (None for an unstamped SVG)."""
    match = _SVG_STAMP.search(svg)
    return match.group(1) if match else None


def write_svgs(built: BuiltDiagram, script: str) -> list[Path]:
    """Writes each drawing's .dot and .svg beside `script`; returns the .svg paths."""
    written = []
    for dot_path, dot in drawings(built, script).items():
        text = dot_file_text(dot)
        svg = svg_text(text)  # first: without GraphViz nothing is written
        atomic_write_text(dot_path, text)
        atomic_write_text(dot_path.with_suffix(".svg"), svg)
        written.append(dot_path.with_suffix(".svg"))
        print(dot_path.with_suffix(".svg"))
    return written
