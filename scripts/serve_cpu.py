"""`ftismc serve`'s CPU time per 1 kHz cycle for two source trees in one run (before and after a
change), against the simulated robot in the same process over memq://.

    python scripts/serve_cpu.py OLD_TREE NEW_TREE [--controller ftismc_bsp] [--duration 2]
                                [--pairs 2] [--set-old YAML] [--set-new YAML] [--out serve_cpu.json]

e.g. OLD_TREE from `git archive main ftismc_drake | tar -x -C /tmp/before`. Each pair runs, in
fresh subprocesses with `PYTHONPATH` on one tree, old then new: each tree's own `runs.robot.serve`
on panda.yaml with `sensing.force: robot_estimate`, answered in lockstep by that tree's `SimRobot`
(its CPU is not counted). Per cycle it reports serve's own `cpu` column (status received ->
command published: the part of the loop the 1 ms deadline measures), its `cycle_cpu` where the
tree records it (the whole cycle: the command, then the update to the next sample and the
recording: what must fit in 1 ms at 1 kHz) and, per run, the loop's mean CPU per cycle (the
process's CPU less the robot's, over all cycles, waiting included). Statistics over the cycles after the first 0.1 s (start-up:
the caches, the first statuses). A benchmark: it prints figures and asserts nothing.
"""

from __future__ import annotations

import argparse
import json
import os
import sys

from tree_runner import run_in_tree

RUN = """
import json, sys, time
import numpy as np
from drake import lcmt_panda_command, lcmt_panda_status
from pydrake.lcm import DrakeLcm
from ftismc_drake.runs.robot import LinkConfig, Server, SimRobot, serve
from ftismc_drake.station.scenario import load_scenario

controller, duration, extra = sys.argv[1], float(sys.argv[2]), sys.argv[3:]
s = load_scenario("panda.yaml", ["sensing: {force: robot_estimate}", *extra], duration=duration)
lcm = DrakeLcm("memq://")
robot = SimRobot(s)
robot_cpu = [0.0]
statuses = []

def publish():
    msg = robot.status(lcmt_panda_status.kMove)
    msg.utime = int(time.time() * 1e6)
    statuses.append(msg.encode())
    lcm.Publish("PANDA_STATUS", statuses[-1])

def on_command(data):
    c = time.process_time()
    robot.step(lcmt_panda_command.decode(data).joint_torque)
    robot.settle()
    publish()
    robot_cpu[0] += time.process_time() - c

lcm.Subscribe("PANDA_COMMAND", on_command)

def on_ready():
    robot.settle()
    publish()

link = LinkConfig("memq://", first_timeout=5.0, timeout=5.0, command_timeout=60.0)
start = time.process_time()
result = serve(s, controller, link, lcm=lcm, on_ready=on_ready)
total = time.process_time() - start
skip = int(round(0.1 * s.control.rate_hz))

def stats(values):
    ms = np.asarray(values)[skip:] * 1e3
    return {"p50": float(np.percentile(ms, 50)), "p99": float(np.percentile(ms, 99)), "max": float(ms.max()),
            "mean": float(ms.mean())}

cycle = getattr(result, "cycle_cpu", None)  # recorded by serve since the change it measures
# The same statuses again, answered back to back by a fresh Server: serve's cost alone, as on a
# core of its own (no robot simulation between its cycles to evict its caches).
server = Server(s, controller)
advance = getattr(server, "advance", lambda: None)
replay, replay_cycle = [], []
for data in statuses:
    c = time.process_time()
    server.answer(data)
    replay.append(time.process_time() - c)
    advance()
    replay_cycle.append(time.process_time() - c)
print(json.dumps({"cycles": int(result.t.size), "stopped": result.stopped, "cpu_ms": stats(result.cpu),
                  "cycle_cpu_ms": stats(cycle) if cycle is not None else None,
                  "loop_cpu_ms_per_cycle": (total - robot_cpu[0]) / result.t.size * 1e3,
                  "replay_cpu_ms": stats(replay), "replay_cycle_cpu_ms": stats(replay_cycle)}))
"""


def run(tree: str, controller: str, duration: float, overrides: list[str]) -> dict:
    return run_in_tree(tree, RUN, controller, duration, *overrides)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("old")
    parser.add_argument("new")
    parser.add_argument("--controller", default="ftismc_bsp")
    parser.add_argument("--duration", type=float, default=2.0, help="robot time per run, s")
    parser.add_argument("--pairs", type=int, default=2)
    parser.add_argument("--set-old", action="append", default=[], metavar="YAML",
                        help="scenario override for the old tree's runs (repeatable), e.g. the same tree twice, "
                             "one with an option on")
    parser.add_argument("--set-new", action="append", default=[], metavar="YAML", help="the same, for the new tree's")
    parser.add_argument("--out", default=None, help="write every run's figures here (JSON)")
    args = parser.parse_args()
    results: dict[str, list] = {"old": [], "new": []}
    for k in range(args.pairs):
        for label, tree, overrides in (("old", args.old, args.set_old), ("new", args.new, args.set_new)):
            results[label].append(run(tree, args.controller, args.duration, overrides))
            print(f"pair {k + 1}/{args.pairs}: {label} done", file=sys.stderr, flush=True)
    print(f"serve CPU per cycle, {args.controller}, panda.yaml robot_estimate, {args.duration:g} s per run "
          f"(load average {os.getloadavg()[0]:.2f}):")
    print(f"{'':>4} {'tree':<5} {'cycles':>6} | status -> command: {'p50':>6} {'p99':>6} {'max':>6} ms "
          f"| whole cycle: {'p50':>6} {'p99':>6} {'max':>6} ms | loop mean {'ms':>6}")
    for k in range(args.pairs):
        for label in ("old", "new"):
            r = results[label][k]
            c, w = r["cpu_ms"], r["cycle_cpu_ms"]
            whole = f"{w['p50']:>6.3f} {w['p99']:>6.3f} {w['max']:>6.3f}" if w else f"{'-':>6} {'-':>6} {'-':>6}"
            print(f"{k + 1:>4} {label:<5} {r['cycles']:>6} | {'':>18}{c['p50']:>6.3f} {c['p99']:>6.3f} {c['max']:>6.3f}    "
                  f"| {'':>12} {whole}    | {'':>9} {r['loop_cpu_ms_per_cycle']:>6.3f}"
                  + (f"  stopped: {r['stopped']}" if r["stopped"] else ""))
    print("the same statuses replayed back to back (serve alone):")
    print(f"{'':>4} {'tree':<5} | status -> command: {'p50':>6} {'p99':>6} {'max':>6} ms | with the update: "
          f"{'p50':>6} {'p99':>6} {'max':>6} ms")
    for k in range(args.pairs):
        for label in ("old", "new"):
            c, w = results[label][k]["replay_cpu_ms"], results[label][k]["replay_cycle_cpu_ms"]
            print(f"{k + 1:>4} {label:<5} | {'':>18}{c['p50']:>6.3f} {c['p99']:>6.3f} {c['max']:>6.3f}    | {'':>16}"
                  f"{w['p50']:>6.3f} {w['p99']:>6.3f} {w['max']:>6.3f}")
    if args.out:
        with open(args.out, "w") as f:
            json.dump({"args": vars(args), "results": results}, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
