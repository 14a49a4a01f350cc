"""Per-system costs of two source trees side by side (`ftismc bench --systems`, before and after).

    python scripts/systems_ab.py OLD_TREE NEW_TREE [--controllers ftismc_bsp,pid] [--modes discrete]
                                 [--pairs 5] [--samples 2000]

This tree's `ftismc_drake/studies/systems_bench.py` is run against each tree's package (fresh
subprocesses, `PYTHONPATH` on the tree, old and new alternating pair by pair so that drifts in
the machine's load hit both), and each piece's figure is the median over the pairs of the
per-run medians, with the minimum over all the pairs' minima beside it. A benchmark: it prints
figures and asserts nothing.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys

BENCH = os.path.join(os.path.dirname(os.path.abspath(__file__)), os.pardir, "ftismc_drake", "studies",
                     "systems_bench.py")
RUN = """
import json, runpy, sys
from ftismc_drake.station.scenario import load_scenario
bench = runpy.run_path(sys.argv[1])
result = bench["run_systems_bench"](load_scenario(None), sys.argv[2].split(","), sys.argv[3].split(","),
                                    samples=int(sys.argv[4]))
print(json.dumps(result))
"""


def run(tree: str, controllers: str, modes: str, samples: int) -> dict:
    env = {**os.environ, "PYTHONPATH": os.path.abspath(tree)}
    out = subprocess.run([sys.executable, "-P", "-c", RUN, os.path.abspath(BENCH), controllers, modes, str(samples)],
                         env=env, capture_output=True, text=True, check=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def flatten(result: dict) -> dict:
    rows = {f"floor: {k}": v for k, v in result["floor"].items()}
    rows.update({f"plant: {k}": v for k, v in result["plant_queries"].items()})
    for key, entries in result["controllers"].items():
        rows.update({f"{key}: {k}": v for k, v in entries.items()})
    return rows


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("old")
    parser.add_argument("new")
    parser.add_argument("--controllers", default="ftismc_bsp,pid")
    parser.add_argument("--modes", default="discrete,continuous")
    parser.add_argument("--pairs", type=int, default=5)
    parser.add_argument("--samples", type=int, default=2000)
    args = parser.parse_args()
    runs = {"old": [], "new": []}
    for k in range(args.pairs):
        for label, tree in (("old", args.old), ("new", args.new)):
            runs[label].append(flatten(run(tree, args.controllers, args.modes, args.samples)))
        print(f"pair {k + 1}/{args.pairs} done", file=sys.stderr, flush=True)
    print("| piece | old median us | new median us | new/old | old min us | new min us |")
    print("|---|---|---|---|---|---|")
    for name in runs["new"][0]:
        if name not in runs["old"][0]:
            continue
        old_med = statistics.median(r[name]["median_us"] for r in runs["old"])
        new_med = statistics.median(r[name]["median_us"] for r in runs["new"])
        old_min = min(r[name]["min_us"] for r in runs["old"])
        new_min = min(r[name]["min_us"] for r in runs["new"])
        print(f"| {name} | {old_med:.2f} | {new_med:.2f} | {new_med / old_med:.2f} | {old_min:.2f} | {new_min:.2f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
