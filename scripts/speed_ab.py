"""Side-by-side speed of two source trees of ftismc_drake (e.g. before and after a change).

    python scripts/speed_ab.py OLD_TREE NEW_TREE [--runs ftismc_bsp:discrete:30,pid:continuous:2]
                               [--pairs 3] [--command-pairs 3] [--reproduce-pairs 2]

Each timed unit runs in a fresh subprocess (`python -P`, so the working directory cannot shadow
the tree) with PYTHONPATH pointing at one tree, old and new
alternating pair by pair so that drifts in the machine's load hit both. Per run it prints the
CPU seconds and wall seconds of Initialize + AdvanceTo (`simulate()`'s own cpu_s and wall_s),
steps, derivative evaluations and us per evaluation, and the RMSE after 1 s, so a speed-up that
changed the numbers shows; then the whole `ftismc run` command (`--command-pairs`) and
`ftismc reproduce --force` (`--reproduce-pairs`, six 30 s runs) timed from outside. The fastest
of the pairs and the median are reported. A benchmark: it prints figures and asserts nothing.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time

RUN = """
import json, sys
from ftismc_drake.station.scenario import load_scenario, apply_overrides
from ftismc_drake.runs.simulate import simulate
name, mode, duration = sys.argv[1], sys.argv[2], float(sys.argv[3])
s = apply_overrides(load_scenario(None), "{control: {mode: %s}}" % mode)
r = simulate(s, name, duration=duration).summary
print(json.dumps({k: r[k] for k in ("cpu_s", "wall_s", "steps", "derivative_evaluations", "rmse_after_1s", "status")}))
"""


def _env(tree: str) -> dict:
    return {**os.environ, "PYTHONPATH": os.path.abspath(tree)}


def time_run(tree: str, name: str, mode: str, duration: float) -> dict:
    out = subprocess.run([sys.executable, "-P", "-c", RUN, name, mode, str(duration)], env=_env(tree),
                         capture_output=True, text=True, check=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def time_command(tree: str, args: list[str]) -> float:
    start = time.perf_counter()
    subprocess.run([sys.executable, "-P", "-m", "ftismc_drake.cli", *args], env=_env(tree),
                   capture_output=True, text=True, check=True)
    return time.perf_counter() - start


def _summary(values: list[float]) -> str:
    return f"min {min(values):.2f}, median {statistics.median(values):.2f}"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1].strip())
    parser.add_argument("old")
    parser.add_argument("new")
    parser.add_argument("--runs", default="ftismc_bsp:discrete:30",
                        help="comma-separated controller:mode:duration_s")
    parser.add_argument("--pairs", type=int, default=3)
    parser.add_argument("--command-pairs", type=int, default=3,
                        help="pairs of whole `ftismc run --controller ftismc_bsp` commands (0: none)")
    parser.add_argument("--reproduce-pairs", type=int, default=0,
                        help="pairs of whole `ftismc reproduce --force` commands (0: none)")
    args = parser.parse_args()
    trees = {"old": args.old, "new": args.new}
    for spec in args.runs.split(","):
        name, mode, duration = spec.split(":")
        rows = {"old": [], "new": []}
        for _ in range(args.pairs):
            for label, tree in trees.items():
                rows[label].append(time_run(tree, name, mode, float(duration)))
        print(f"{name} {mode} {duration} s:")
        for label, runs in rows.items():
            r = runs[0]
            us = [x["cpu_s"] / x["derivative_evaluations"] * 1e6 for x in runs]
            print(f"  {label}: cpu s {_summary([x['cpu_s'] for x in runs])}; wall s {_summary([x['wall_s'] for x in runs])}; "
                  f"steps {r['steps']}, evaluations {r['derivative_evaluations']}, CPU us/eval {_summary(us)}; "
                  f"RMSE after 1 s {r['rmse_after_1s']}")
        best = {label: min(x["cpu_s"] for x in runs) for label, runs in rows.items()}
        print(f"  speed-up (fastest CPU s): {best['old'] / best['new']:.2f}x")
    with tempfile.TemporaryDirectory() as tmp:
        for label_args, pairs in ((["run", "--controller", "ftismc_bsp"], args.command_pairs),
                                  (["reproduce", "--force"], args.reproduce_pairs)):
            if not pairs:
                continue
            walls = {"old": [], "new": []}
            for _ in range(pairs):
                for label, tree in trees.items():
                    walls[label].append(time_command(tree, [*label_args, "--out", os.path.join(tmp, label)]))
            print(f"ftismc {' '.join(label_args)} (whole command, wall s):")
            for label, w in walls.items():
                print(f"  {label}: {_summary(w)}  {['%.2f' % x for x in w]}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
