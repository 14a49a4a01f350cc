"""Where `ftismc sim-robot`'s CPU goes per 1 kHz tick: its parts in microseconds, for the tree
on PYTHONPATH.

    python scripts/sim_robot_profile.py [--duration 2] [--controller ftismc_bsp] [--out profile.json]
    python scripts/sim_robot_profile.py --trees OLD_TREE NEW_TREE [--pairs 2]   # before / after

panda.yaml with `sensing.force: robot_estimate`. First serve's commands are recorded against the
simulated robot in lockstep (in process); then a fresh `SimRobot` replays them, tick by tick as
`sim_robot` does (simulate 1 ms, the events at the new sample, the status, its encoding, the
reflex), with `time.process_time` around each part and around every Python callback of the
station (the human's force, the rate limiter, the robot's torque estimator and its C^T v),
which the parts contain. What is left of a part after its callbacks is Drake's own (C++, and
the calls into Python). The zero-length step: `Simulator.AdvancePendingEvents` is
`AdvanceTo(now)`, which takes one integrator step of length 0 after the events (RK3: three
derivative evaluations); its cost is measured by a second `AdvancePendingEvents` with nothing
pending, timed apart (it changes no state: the replay checks that q at the end equals the
recording's, bit for bit). A tree whose `SimRobot` takes an `exchange` (the link inside the
simulator's step, sim_robot's loop since the change) is replayed that way: one `AdvanceTo` per
tick, the status built and encoded inside it (timed apart), no zero-length step. Statistics over the ticks after the first 0.1 s. A benchmark: it
prints figures and asserts nothing (the wrappers add ~1 us per callback).
"""

from __future__ import annotations

import argparse
import collections
import inspect
import json
import os
import sys
import time

import numpy as np
from drake import lcmt_panda_command, lcmt_panda_status

from ftismc_drake.runs.robot import Server, SimRobot
from ftismc_drake.station.scenario import load_scenario
from ftismc_drake.systems.human_force import TaskForceToSpatialForces
from ftismc_drake.systems.sensing.momentum_observer import MomentumObserver
from ftismc_drake.systems.torque_rate_limiter import TorqueRateLimiter

CALLBACKS = (
    (TaskForceToSpatialForces, "_calc", "human force -> spatial force (Python)"),
    (TorqueRateLimiter, "_output", "rate limiter output (Python)"),
    (TorqueRateLimiter, "_update", "rate limiter update (Python)"),
    (MomentumObserver, "_sample_first", "robot's estimator sample (Python)"),
    (MomentumObserver, "coriolis_transpose_v", "  of which C^T v (AutoDiffXd kinetic energy)"),
    (MomentumObserver, "force_from_residual", "  of which f_hat = pinv(J^T) r"),
)


def record(scenario, controller: str) -> tuple[list, np.ndarray]:
    """serve's commands against the simulated robot in lockstep, and q at the end."""
    robot, server = SimRobot(scenario), Server(scenario, controller)
    robot.settle()
    commands = []
    msg = robot.status(lcmt_panda_status.kMove)
    for _ in range(int(round(scenario.duration * scenario.control.rate_hz))):
        msg.utime = 0
        _, _, command = server.answer(msg.encode())
        server.advance()
        commands.append(lcmt_panda_command.decode(command).joint_torque)
        robot.step(commands[-1])
        robot.settle()
        msg = robot.status(lcmt_panda_status.kMove)
    return commands, robot.positions() if hasattr(robot, "positions") else robot.task_position()


def compare(trees: list[str], pairs: int, duration: float, controller: str, out: str | None) -> int:
    """This profile under each tree in turn (fresh interpreters, old then new, `pairs` times)."""
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    from tree_runner import run_in_tree

    code = (f"import runpy, sys; sys.argv = [{__file__!r}, *sys.argv[1:]]; "
            f"runpy.run_path({__file__!r}, run_name='__main__')")
    runs = {tree: [] for tree in trees}
    for k in range(pairs):
        for tree in trees:
            runs[tree].append(run_in_tree(tree, code, "--duration", duration, "--controller", controller, "--compact"))
            print(f"pair {k + 1}/{pairs}: {tree} done", file=sys.stderr, flush=True)
    print(f"sim-robot's CPU per tick, us (mean over the ticks after 0.1 s; {duration:g} s of robot time per run; "
          f"load average {os.getloadavg()[0]:.2f}):")
    for k in range(pairs):
        for tree in trees:
            r = runs[tree][k]
            t = r["tick_us"]
            print(f"pair {k + 1} {tree}: {r['sim_robot_loop']}; tick p50 {t['p50']:.0f} p99 {t['p99']:.0f} mean {t['mean']:.0f}; "
                  f"derivative evaluations per tick {r['derivative_evaluations_per_tick']:g}; "
                  f"bit-identical replay {r['replay_bit_identical']}")
            for name, value in {**r["parts_us"], **r["callbacks_us"]}.items():
                print(f"    {name:<58} {value:7.1f}")
            zero = r["zero_length_step_us (a second AdvancePendingEvents; by hand only)"]
            if zero is not None:
                print(f"    {'the zero-length step inside AdvancePendingEvents':<58} {zero:7.1f}")
    if out:
        with open(out, "w") as f:
            json.dump({"trees": trees, "duration_s": duration, "runs": runs}, f, indent=1)
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=2.0, help="robot time, s")
    parser.add_argument("--controller", default="ftismc_bsp")
    parser.add_argument("--out", default=None, help="write the figures here (JSON)")
    parser.add_argument("--trees", nargs="+", default=None,
                        help="source trees to compare (e.g. OLD NEW), each run in its own interpreter")
    parser.add_argument("--pairs", type=int, default=2, help="with --trees: rounds over the trees")
    parser.add_argument("--compact", action="store_true", help="print the JSON on one line")
    args = parser.parse_args(argv)
    if args.trees:
        return compare(args.trees, args.pairs, args.duration, args.controller, args.out)
    s = load_scenario("panda.yaml", ["sensing: {force: robot_estimate}"], duration=args.duration)
    commands, q_end = record(s, args.controller)

    clock = time.process_time
    spent: dict[str, np.ndarray] = collections.defaultdict(lambda: np.zeros(len(commands)))
    tick = [0]
    for cls, name, label in CALLBACKS:
        method = getattr(cls, name)

        def timed(self, *a, _method=method, _label=label):
            c = clock()
            out = _method(self, *a)
            spent[_label][tick[0]] += clock() - c
            return out
        setattr(cls, name, timed)

    linked = "exchange" in inspect.signature(SimRobot).parameters
    parts = {k: np.zeros(len(commands)) for k in (
        "simulate: the sample's events and 1 ms (AdvanceTo)" if linked else "simulate 1 ms (AdvanceTo)",
        "-" if linked else "the sample's events (AdvancePendingEvents)",
        "status message", "encode (Python LCM)", "reflex check")}
    keys = list(parts)
    zero_step = np.zeros(len(commands))
    if linked:  # sim_robot's loop: the status and the command inside the simulator's step
        def exchange():
            k = tick[0]
            c = clock()
            msg = robot.status(lcmt_panda_status.kMove)
            msg.utime = 0
            c1 = clock()
            msg.encode()
            c2 = clock()
            parts[keys[2]][k], parts[keys[3]][k] = c1 - c, c2 - c1
            return np.asarray(commands[k], dtype=float) if k < len(commands) else None

        robot = SimRobot(s, exchange)
    else:  # by hand, as sim_robot's loop did: step, settle, then the status
        robot = SimRobot(s)
        robot.settle()
    integrator = robot.simulator.get_integrator()
    evaluations = integrator.get_num_derivative_evaluations()
    for k, tau in enumerate(commands):
        tick[0] = k
        c0 = clock()
        if linked:
            robot.advance()
            c1 = c2 = c4 = clock()
            c3 = c2
        else:
            robot.step(tau)
            c1 = clock()
            robot.settle()
            c2 = clock()
            msg = robot.status(lcmt_panda_status.kMove)
            msg.utime = 0
            c3 = clock()
            msg.encode()
            c4 = clock()
        robot.reflex()
        c5 = clock()
        if linked:  # AdvanceTo's time less the exchange's status and encoding, which are apart
            parts[keys[0]][k] = c1 - c0 - parts[keys[2]][k] - parts[keys[3]][k]
        else:
            for key, value in zip(keys[:4], (c1 - c0, c2 - c1, c3 - c2, c4 - c3)):
                parts[key][k] = value
        parts[keys[4]][k] = c5 - c4
        if not linked:
            before = dict((label, spent[label][k]) for _, _, label in CALLBACKS)
            counted = integrator.get_num_derivative_evaluations()
            c6 = clock()
            robot.simulator.AdvancePendingEvents()  # nothing pending: the zero-length step alone
            zero_step[k] = clock() - c6
            evaluations += integrator.get_num_derivative_evaluations() - counted  # not the tick's
            for label, value in before.items():  # its callbacks belong to it, not to the tick
                spent[label][k] = value
    parts.pop("-", None)
    evaluations = (integrator.get_num_derivative_evaluations() - evaluations) / len(commands)
    q = robot.positions() if hasattr(robot, "positions") else robot.task_position()
    skip = int(round(0.1 * s.control.rate_hz))

    def us(values: np.ndarray) -> float:
        return float(np.mean(values[skip:]) * 1e6)

    total = sum(parts.values())
    report = {
        "command": "python scripts/sim_robot_profile.py " + " ".join(argv if argv is not None else sys.argv[1:]),
        "ticks": len(commands), "load_average": os.getloadavg(),
        "replay_bit_identical": bool(np.array_equal(q, q_end)),
        "derivative_evaluations_per_tick": evaluations,
        "tick_us": {"mean": us(total), "p50": float(np.percentile(total[skip:], 50) * 1e6),
                    "p99": float(np.percentile(total[skip:], 99) * 1e6)},
        "parts_us": {k: us(v) for k, v in parts.items()},
        "callbacks_us": {label: us(spent[label]) for _, _, label in CALLBACKS if label in spent},
        "sim_robot_loop": "link (CommandLink, one AdvanceTo per tick)" if linked else "by hand (step, settle, status)",
        "zero_length_step_us (a second AdvancePendingEvents; by hand only)": us(zero_step) if not linked else None,
    }
    print(json.dumps(report, indent=None if args.compact else 1))
    if args.out:
        with open(args.out, "w") as f:
            json.dump(report, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
