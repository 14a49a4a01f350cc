"""`ftismc bench` for two source trees in one run (before and after a change), with its targets.

    python scripts/bench_ab.py OLD_TREE NEW_TREE [--pairs 3] [--discrete-duration 30]
                               [--continuous-duration 5] [--controllers ...] [--out ab.json]

Each pair runs, in fresh subprocesses with `PYTHONPATH` on one tree, old then new, each tree's
own `studies.bench.run_bench` once (its two anchors, then every controller) in discrete mode
over `--discrete-duration` and in continuous mode over `--continuous-duration`. A controller's
ratio is taken against the anchors of the same subprocess, so the pairing cancels the drift of a
shared machine's load; reported are the median over the pairs and the best (minimum). The
targets (studies.bench.Targets) are judged on the medians. A benchmark: it prints figures and
asserts nothing.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys

from tree_runner import run_in_tree

RUN = """
import json, sys
from ftismc_drake.station.scenario import load_scenario
from ftismc_drake.studies.bench import run_bench
controllers, mode, duration = sys.argv[1].split(","), sys.argv[2], float(sys.argv[3])
print(json.dumps(run_bench(load_scenario(None), controllers=controllers, modes=[mode], duration=duration, repeats=1)))
"""

DEFAULT_CONTROLLERS = "pid,ctc,ismc_pid,ismc_ctc,ismc_bsp,ftismc_bsp,bsp,ftismc_singular_bsp"


def bench(tree: str, controllers: str, mode: str, duration: float) -> dict:
    return run_in_tree(tree, RUN, controllers, mode, duration)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("old")
    parser.add_argument("new")
    parser.add_argument("--pairs", type=int, default=3)
    parser.add_argument("--controllers", default=DEFAULT_CONTROLLERS)
    parser.add_argument("--discrete-duration", type=float, default=30.0)
    parser.add_argument("--continuous-duration", type=float, default=5.0)
    parser.add_argument("--out", default=None, help="write every run's JSON here")
    args = parser.parse_args()
    trees = {"old": args.old, "new": args.new}
    durations = {"discrete": args.discrete_duration, "continuous": args.continuous_duration}
    results = {label: {mode: [] for mode in durations} for label in trees}
    for k in range(args.pairs):
        for mode, duration in durations.items():
            for label, tree in trees.items():
                results[label][mode].append(bench(tree, args.controllers, mode, duration))
                print(f"pair {k + 1}/{args.pairs}: {label} {mode} done", file=sys.stderr, flush=True)
    if args.out:
        with open(args.out, "w") as f:
            json.dump(results, f, indent=1)

    def rows(label, mode):
        """{controller: (us/eval per pair, ratio to the anchor+env per pair, wall s per pair)}."""
        out = {}
        for result in results[label][mode]:
            for r in result["runs"]:
                us, ratio, wall = out.setdefault(r["controller"], ([], [], []))
                us.append(r["us_per_eval"])
                ratio.append(r["ratio_to_anchor_with_environment"])
                wall.append(r["wall_s"])
        return out

    med = statistics.median
    print("| controller | mode | s simulated | us/eval before | us/eval after | after/before "
          "| x anchor+env before | x anchor+env after (best) |")
    print("|---|---|---|---|---|---|---|---|")
    for mode, duration in durations.items():
        for label in trees:
            env = [r["anchor_with_environment"]["us_per_eval"] for r in results[label][mode]]
            bare = [r["anchor"]["us_per_eval"] for r in results[label][mode]]
            print(f"| (anchor, {label} run; bare / with the world) | {mode} | {duration:g} "
                  f"| {med(bare):.1f} / {med(env):.1f} | | | | |")
        old, new = rows("old", mode), rows("new", mode)
        for name in new:
            ou, orat, _ = old[name]
            nu, nrat, _ = new[name]
            print(f"| {name} | {mode} | {duration:g} | {med(ou):.1f} | {med(nu):.1f} | {med(nu) / med(ou):.2f} "
                  f"| {med(orat):.2f} | {med(nrat):.2f} ({min(nrat):.2f}) |")
    print()
    print("| target | before | after | met after? |")
    print("|---|---|---|---|")
    bounds = {"discrete": 2.0, "continuous": 4.0}
    for mode, bound in bounds.items():
        before = {c: med(v[1]) for c, v in rows("old", mode).items()}
        after = {c: med(v[1]) for c, v in rows("new", mode).items()}
        print(f"| {mode}: every controller <= {bound:g}x the anchor with the same world "
              f"| {min(before.values()):.2f}-{max(before.values()):.2f}x "
              f"| {min(after.values()):.2f}-{max(after.values()):.2f}x (worst {max(after, key=after.get)}) "
              f"| {'yes' if max(after.values()) <= bound else 'no'} |")
    if "ftismc_bsp" in rows("new", "discrete"):
        ob, nb = rows("old", "discrete")["ftismc_bsp"][2], rows("new", "discrete")["ftismc_bsp"][2]
        print(f"| {args.discrete_duration:g} s discrete sign ftismc_bsp, the simulation loop <= 5 s "
              f"| {med(ob):.2f} s (best {min(ob):.2f}) | {med(nb):.2f} s (best {min(nb):.2f}) "
              f"| {'yes' if med(nb) <= 5.0 else 'no'} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
