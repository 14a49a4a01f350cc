"""Redraws every diagram in this folder, or checks that the committed drawings are current.

    python diagrams/render_all.py           # rewrites each <family>.dot / .svg (needs GraphViz)
    python diagrams/render_all.py --check   # exit 1 naming each stale drawing (no GraphViz needed)

Each family script builds its closed loop; its drawings are that diagram's GraphViz text
(canonical: system ids renumbered, edges sorted), committed as `.dot` with the SVG drawn from it.
`--check` (and tests/test_diagrams.py) compares the text the code builds now with the committed
`.dot`, and each SVG's stamp with the hash of its `.dot`. A family whose scenario YAML is not
shipped is skipped with a note.

The text includes the ports of Drake's own systems, which change between Drake versions
(MultibodyPlant gained ports in 1.58). On the Drake that drew the `.dot` (its first line) the
comparison is exact; on another it compares the structure: every system (type and name) and every
connection by port name, so that a system or a wire added in the code still shows as stale.
"""

from __future__ import annotations

import argparse
import difflib
import re
import runpy
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
if str(HERE) not in sys.path:
    sys.path.insert(0, str(HERE))  # the family scripts import `common` from this folder

from common import REDRAW, dot_file_text, dot_sha256, drake_version, drawings, svg_stamp

from ftismc_drake.station.scenario import SCENARIOS_DIR

FAMILIES = ("paper_two_link.py", "three_link.py", "seven_link.py")


def scenario_of(script: Path) -> str:
    """The SCENARIO constant of a family script, read without running it."""
    import ast

    for node in ast.parse(script.read_text()).body:
        if isinstance(node, ast.Assign) and any(getattr(t, "id", "") == "SCENARIO" for t in node.targets):
            return ast.literal_eval(node.value)
    raise ValueError(f"{script} defines no SCENARIO")


def shipped_families() -> list[Path]:
    scripts = []
    for name in FAMILIES:
        script = HERE / name
        if (SCENARIOS_DIR / scenario_of(script)).is_file():
            scripts.append(script)
        else:
            print(f"skip {name}: scenarios/{scenario_of(script)} is not shipped")
    return scripts


def built_drawings(script: Path) -> dict[Path, str]:
    """The family's drawings as the code builds them now (the script run in this process)."""
    return drawings(runpy.run_path(str(script), run_name="render_all")["built"], str(script))


_NODE = re.compile(r"^(s\d+) \[shape=none, border=0, label=<(.*?)^>\];", re.M | re.S)
_PORT = re.compile(r'<TD PORT="([uy]\d+)"[^>]*>([^<]*)</TD>')
_EDGE = re.compile(r"^(\w+)(?::(\w+))?(?::[nsew])? -> (\w+)(?::(\w+))?(?::[nsew])?", re.M)


def structure(dot: str) -> list[str]:
    """The systems (type, name) and the connections by port name, sorted: what a drawing shows
    apart from the unconnected ports of Drake's own systems."""
    names, ports, lines = {}, {}, []
    for node, label in _NODE.findall(dot):
        kind = re.search(r"<B>(.*?)</B>", label)
        name = re.search(r"name=(.*)", label)
        names[node] = f"{kind.group(1) if kind else '?'} {name.group(1).strip() if name else node}"
        ports[node] = dict(_PORT.findall(label))
        lines.append(f"system {names[node]}")

    def end(node: str, port: str | None) -> str:
        return f"{names.get(node, node)}:{ports.get(node, {}).get(port, port)}"

    lines += [f"wire {end(a, pa)} -> {end(b, pb)}" for a, pa, b, pb in _EDGE.findall(dot)]
    return sorted(lines)


def committed_version(dot_text: str) -> str | None:
    match = re.match(r"// drake (\S+);", dot_text)
    return match.group(1) if match else None


def stale(dot_path: Path, built: str) -> str | None:
    """Why the committed drawing at dot_path (its .dot and .svg) is stale, or None."""
    rel = dot_path.relative_to(HERE.parent)
    if not dot_path.is_file():
        return f"{rel} is missing"
    committed = dot_path.read_text()
    version = committed_version(committed)
    if version == drake_version():
        if committed != dot_file_text(built):
            old = committed.splitlines()[1:]
            new = built.splitlines()
            diff = list(difflib.unified_diff(old, new, "committed", "built now", n=0, lineterm=""))
            return f"{rel} differs from the diagram the code builds now:\n  " + "\n  ".join(diff[2:14])
    else:
        old, new = structure(committed), structure(built)
        if old != new:
            diff = [d for d in difflib.unified_diff(old, new, lineterm="", n=0) if d[:1] in "+-"][2:14]
            return (f"{rel} (drawn with drake {version}; this is {drake_version()}) differs in its "
                    f"systems or connections from the diagram the code builds now:\n  " + "\n  ".join(diff))
    svg = dot_path.with_suffix(".svg")
    if not svg.is_file() or svg_stamp(svg.read_text()) != dot_sha256(committed):
        return f"{svg.relative_to(HERE.parent)} was not drawn from {rel}"
    return None


def check() -> list[str]:
    """One message per stale drawing (empty when every drawing is current)."""
    problems = []
    for script in shipped_families():
        for dot_path, dot in built_drawings(script).items():
            why = stale(dot_path, dot)
            if why:
                problems.append(why)
    return problems


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="only report stale drawings (exit 1 if any)")
    args = parser.parse_args(argv)
    if args.check:
        problems = check()
        for why in problems:
            print(why)
        if problems:
            print(REDRAW)
        return 1 if problems else 0
    from common import write_svgs

    for script in shipped_families():
        write_svgs(runpy.run_path(str(script), run_name="render_all")["built"], str(script))
    return 0


if __name__ == "__main__":
    sys.exit(main())
