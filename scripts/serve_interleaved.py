"""serve's CPU per cycle for two scenario settings, interleaved in one process: the same
statuses answered by a Server with each setting, in alternating order, so that the machine's
drift (this VM's speed varies from minute to minute) falls on both alike.

    python scripts/serve_interleaved.py [--set-a YAML] [--set-b YAML] [--rounds 3] [--duration 1]

The statuses come from one lockstep run of SimRobot answered by a Server with setting A
(panda.yaml, robot_estimate, ftismc_bsp; `robot_profile.record`). Per round: fresh Servers; per status, each answers it (status ->
command: `answer`) and moves on to the next sample (`advance`, after the command in serve).
Prints p50 / p99 of both parts after the first 0.1 s. A benchmark: it asserts nothing.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np
from robot_profile import record

from ftismc_drake.runs.robot import Server
from ftismc_drake.station.scenario import load_scenario

BASE = ["sensing: {force: robot_estimate}", "{arm: {command_delay: 1}}"]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--set-a", action="append", default=[], metavar="YAML")
    parser.add_argument("--set-b", action="append", default=["{control: {delay_prediction: 1}}"], metavar="YAML")
    parser.add_argument("--controller", default="ftismc_bsp")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--duration", type=float, default=1.0, help="robot time, s")
    args = parser.parse_args(argv)
    settings = {"A": load_scenario("panda.yaml", BASE + args.set_a, duration=args.duration),
                "B": load_scenario("panda.yaml", BASE + args.set_b, duration=args.duration)}
    _, statuses, _ = record(settings["A"], args.controller)
    skip = int(round(0.1 * settings["A"].control.rate_hz))
    print(f"A: {BASE + args.set_a}\nB: {BASE + args.set_b}\n{len(statuses)} statuses; CPU us, p50 / p99")
    for r in range(args.rounds):
        servers = {k: Server(s, args.controller) for k, s in settings.items()}
        answer, update = {k: [] for k in servers}, {k: [] for k in servers}
        for i, data in enumerate(statuses):
            for name in (("A", "B") if i % 2 == 0 else ("B", "A")):
                c = time.process_time()
                servers[name].answer(data)
                a = time.process_time()
                servers[name].advance()
                answer[name].append(a - c)
                update[name].append(time.process_time() - a)
        line = []
        for name in servers:
            x, y = (np.asarray(v[skip:]) * 1e6 for v in (answer[name], update[name]))
            line.append(f"{name}: answer {np.median(x):.0f} / {np.percentile(x, 99):.0f}, update {np.median(y):.0f} / "
                        f"{np.percentile(y, 99):.0f}")
        print(f"round {r + 1}: " + " | ".join(line), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
