"""Where `ftismc sim-robot`'s CPU goes per 1 kHz tick, and `ftismc serve`'s per cycle: their
parts in microseconds, for the tree on PYTHONPATH.

    python scripts/robot_profile.py [--duration 2] [--controller ftismc_bsp] [--out profile.json]
    python scripts/robot_profile.py --trees OLD_TREE NEW_TREE [--pairs 2]   # before / after
    python scripts/robot_profile.py --serve [--duration 2]                  # serve's cycle

panda.yaml with `sensing.force: robot_estimate`. First serve's commands are recorded against the
simulated robot in lockstep (in process). sim-robot: a fresh `SimRobot` replays the commands
tick by tick as `sim_robot`'s loop does (the sample's events, the status and its encoding, 1 ms
simulated, the reflex check). serve: a fresh `Server` answers the recorded statuses back to
back (as on a core of its own). `time.process_time` is taken around each part and around every
Python callback of the systems (the station's: the human's force, the rate limiter, the robot's
torque estimator and its C^T v; the controller side's: the task-space model, the laws, the map
to torque, f_hat), each callback's time *exclusive* of the callbacks it calls, so the rows add
up to the tick; "Drake" is the rest: C++ (the plant's dynamics, the integrator, events, port
evaluation and caching) and its calls into Python.

A tree whose `SimRobot` takes no `exchange` (before the link became a Drake system inside the
simulator's step) is replayed as its loop did: step, `AdvancePendingEvents`, status. There
`AdvancePendingEvents` is `AdvanceTo(now)`, which after the events takes one integrator step of
length zero (RK3: three derivative evaluations); its cost is measured by a second
`AdvancePendingEvents` with nothing pending, timed apart and left out of the tick (it changes no
state: the replay checks that q at the end equals the recording's, bit for bit). Statistics
over the ticks after the first 0.1 s. A benchmark: it prints figures and asserts nothing (the
wrappers add ~1 us per callback).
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

from ftismc_drake.runs.io import write_json
from ftismc_drake.runs.robot import Server, SimRobot
from ftismc_drake.station.scenario import load_scenario
from ftismc_drake.systems.controllers.bsp import FixedTimeBackstepping
from ftismc_drake.systems.controllers.ismc import IntegralSlidingModeLayer
from ftismc_drake.systems.controllers.torque import TaskForceToTorque
from ftismc_drake.systems.human_force import TaskForceToSpatialForces
from ftismc_drake.systems.sensing.external_torque import ExternalTorqueToForce
from ftismc_drake.systems.sensing.momentum_observer import MomentumObserver
from ftismc_drake.systems.task_space import TaskSpaceModel
from ftismc_drake.systems.torque_rate_limiter import TorqueRateLimiter

clock = time.process_time

ROBOT_CALLBACKS = (
    (TaskForceToSpatialForces, "_calc", "human force -> spatial force (Python)"),
    (TorqueRateLimiter, "_output", "rate limiter output (Python)"),
    (TorqueRateLimiter, "_update", "rate limiter update (Python)"),
    (MomentumObserver, "_sample_first", "robot's estimator sample, less the rows below (Python)"),
    (MomentumObserver, "coriolis_transpose_v", "  its C^T v (AutoDiffXd kinetic energy)"),
    (MomentumObserver, "force_from_residual", "  its f_hat = pinv(J^T) r"),
)
SERVE_CALLBACKS = (
    (TaskSpaceModel, "_calc", "task-space model: M, J, Jdot v, Xi, Gamma (Python)"),
    (IntegralSlidingModeLayer, "_calc_terms", "ISMC layer (Python)"),
    (FixedTimeBackstepping, "task_force", "backstepping law (Python)"),
    (TaskForceToTorque, "_calc", "J^T u + posture (Python)"),
    (ExternalTorqueToForce, "_calc", "f_hat = pinv(J^T) tau_ext (Python)"),
)


class Timers:
    """Exclusive CPU time per wrapped callable and per tick (`k`; the extra slot at the end
    collects what belongs to no tick)."""

    def __init__(self, ticks: int):
        self.spent: dict[str, np.ndarray] = collections.defaultdict(lambda: np.zeros(ticks + 1))
        self.k = 0
        self._children: list[float] = []

    def wrap(self, owner, name: str, label: str, static: bool = False) -> None:
        method = getattr(owner, name)

        def timed(*args):
            self._children.append(0.0)
            start = clock()
            try:
                return method(*args)
            finally:
                inclusive = clock() - start
                self.spent[label][self.k] += inclusive - self._children.pop()
                if self._children:
                    self._children[-1] += inclusive

        setattr(owner, name, staticmethod(timed) if static else timed)

    def inside(self, ticks: int) -> np.ndarray:
        """The wrapped callables' time per tick, all of them."""
        return sum((v[:ticks] for v in self.spent.values()), np.zeros(ticks))


def record(scenario, controller: str) -> tuple[list, list, np.ndarray]:
    """serve's commands and the statuses they answered, against the simulated robot in
    lockstep, and q at the end."""
    robot, server = SimRobot(scenario), Server(scenario, controller)
    robot.settle()
    commands, statuses = [], []
    for _ in range(int(round(scenario.duration * scenario.control.rate_hz))):
        msg = robot.status(lcmt_panda_status.kMove)
        msg.utime = 0
        statuses.append(msg.encode())
        _, _, command = server.answer(statuses[-1])
        server.advance()
        commands.append(lcmt_panda_command.decode(command).joint_torque)
        robot.step(commands[-1])
        robot.settle()
    return commands, statuses, robot.positions() if hasattr(robot, "positions") else robot.task_position()


def stats(total: np.ndarray, skip: int) -> dict:
    us = total[skip:] * 1e6
    return {"mean": float(us.mean()), "p50": float(np.percentile(us, 50)), "p99": float(np.percentile(us, 99))}


def profile_robot(s, commands: list, q_end: np.ndarray, skip: int) -> dict:
    ticks = len(commands)
    timers = Timers(ticks)
    for owner, name, label in ROBOT_CALLBACKS:
        timers.wrap(owner, name, label)
    timers.wrap(lcmt_panda_status, "encode", "encode the status (Python LCM)")
    linked = "exchange" in inspect.signature(SimRobot).parameters
    status = np.zeros(ticks + 1)

    def make_status(k: int) -> None:
        c = clock()
        msg = robot.status(lcmt_panda_status.kMove)
        msg.utime = 0
        status[k] = clock() - c
        msg.encode()

    if linked:  # sim_robot's loop: the status and the command inside the simulator's step
        def exchange():
            make_status(timers.k)
            return np.asarray(commands[timers.k], dtype=float) if timers.k < ticks else None

        robot = SimRobot(s, exchange)
    else:  # by hand, as sim_robot's loop did: step, settle, then the status
        robot = SimRobot(s)
        robot.settle()
    integrator = robot.simulator.get_integrator()
    evaluations, zero_step = integrator.get_num_derivative_evaluations(), np.zeros(ticks)
    total, reflex = np.zeros(ticks), np.zeros(ticks)
    for k, tau in enumerate(commands):
        timers.k = k
        c0 = clock()
        if linked:
            robot.advance()
        else:
            robot.step(tau)
            robot.settle()
            make_status(k)
        c1 = clock()
        robot.reflex()
        c2 = clock()
        total[k], reflex[k] = c2 - c0, c2 - c1
        if not linked:
            timers.k = ticks  # not the tick's
            counted = integrator.get_num_derivative_evaluations()
            c = clock()
            robot.simulator.AdvancePendingEvents()  # nothing pending: the zero-length step alone
            zero_step[k] = clock() - c
            evaluations += integrator.get_num_derivative_evaluations() - counted
    evaluations = (integrator.get_num_derivative_evaluations() - evaluations) / ticks
    q = robot.positions() if hasattr(robot, "positions") else robot.task_position()
    mean = lambda v: float(np.mean(v[skip:ticks]) * 1e6)  # noqa: E731
    parts = {label: mean(v) for label, v in timers.spent.items()}
    parts["status message"] = mean(status)
    parts["reflex check"] = mean(reflex)
    parts["Drake: dynamics, integrator, events, ports, calls into Python"] = mean(
        total - timers.inside(ticks) - status[:ticks] - reflex)
    return {
        "sim_robot_loop": "link (CommandLink, one AdvanceTo per tick)" if linked else "by hand (step, settle, status)",
        "replay_bit_identical": bool(np.array_equal(q, q_end)),
        "derivative_evaluations_per_tick": evaluations,
        "tick_us": stats(total, skip), "parts_us": parts,
        "zero_length_step_us": None if linked else mean(zero_step),
    }


def profile_serve(s, controller: str, statuses: list, skip: int) -> dict:
    cycles = len(statuses)
    timers = Timers(cycles)
    for owner, name, label in SERVE_CALLBACKS:
        timers.wrap(owner, name, label)
    timers.wrap(lcmt_panda_status, "decode", "decode the status (Python LCM)", static=True)
    timers.wrap(lcmt_panda_command, "encode", "encode the command (Python LCM)")
    server = Server(s, controller)
    to_command, total = np.zeros(cycles), np.zeros(cycles)
    after = Timers(cycles)  # what comes after the command: the update to the next sample
    for k, data in enumerate(statuses):
        timers.k = k
        c0 = clock()
        server.answer(data)
        c1 = clock()
        server.advance()
        c2 = clock()
        to_command[k], total[k] = c1 - c0, c2 - c0
        after.spent["update to the next sample (EvalUniquePeriodicDiscreteUpdate)"][k] = c2 - c1
    mean = lambda v: float(np.mean(v[skip:cycles]) * 1e6)  # noqa: E731
    parts = {label: mean(v) for label, v in timers.spent.items()}
    parts["Drake: port evaluation, caching, C++ systems, calls into Python"] = mean(
        to_command - timers.inside(cycles))
    parts.update({label: mean(v) for label, v in after.spent.items()})
    return {"to_command_us": stats(to_command, skip), "cycle_us": stats(total, skip),
            "parts_us (to the command, then the update)": parts}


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
            for name, value in r["parts_us"].items():
                print(f"    {name:<62} {value:7.1f}")
            if r["zero_length_step_us"] is not None:
                print(f"    {'(apart: the zero-length step of AdvancePendingEvents)':<62} {r['zero_length_step_us']:7.1f}")
    if out:
        write_json(out, {"trees": trees, "duration_s": duration, "runs": runs})
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=2.0, help="robot time, s")
    parser.add_argument("--controller", default="ftismc_bsp")
    parser.add_argument("--serve", action="store_true", help="serve's cycle instead of sim-robot's tick")
    parser.add_argument("--trees", nargs="+", default=None,
                        help="source trees to compare (e.g. OLD NEW), each run in its own interpreter")
    parser.add_argument("--pairs", type=int, default=2, help="with --trees: rounds over the trees")
    parser.add_argument("--compact", action="store_true", help="print the JSON on one line")
    parser.add_argument("--out", default=None, help="write the figures here (JSON)")
    args = parser.parse_args(argv)
    if args.trees:
        return compare(args.trees, args.pairs, args.duration, args.controller, args.out)
    s = load_scenario("panda.yaml", ["sensing: {force: robot_estimate}"], duration=args.duration)
    commands, statuses, q_end = record(s, args.controller)
    skip = int(round(0.1 * s.control.rate_hz))
    report = {"command": "python scripts/robot_profile.py " + " ".join(argv if argv is not None else sys.argv[1:]),
              "ticks": len(commands), "load_average": os.getloadavg()}
    report.update(profile_serve(s, args.controller, statuses, skip) if args.serve
                  else profile_robot(s, commands, q_end, skip))
    print(json.dumps(report, indent=None if args.compact else 1))
    if args.out:
        write_json(args.out, report)
    return 0


if __name__ == "__main__":
    sys.exit(main())
