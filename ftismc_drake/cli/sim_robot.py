"""`ftismc sim-robot`: a simulated Panda over LCM, in place of drake-franka-driver."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from ftismc_drake.cli.common import add_link_arguments, add_out_argument, link_from_args, robot_scenario
from ftismc_drake.runs.io import write_npz
from ftismc_drake.runs.robot import BadMessage, sim_robot


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_link_arguments(parser, 30.0, "seconds without a command after which the robot holds the arm (gravity "
                                     "compensation and damping) and stops (default 0.1)")
    parser.add_argument("--lockstep", action="store_true",
                        help="wait for each status's command (up to --timeout) instead of 1 ms, unpaced: the "
                             "two-process loop without deadlines, for a machine too loaded for 1 kHz")
    add_out_argument(parser, "folder", "write sim_robot.npz here: per tick, the end of its period t, q and x there, and "
                                       "the lag of the command applied over it (samples since the status it answers; -1: none)",
                     default=None)


def main(args: argparse.Namespace) -> int:
    scenario = robot_scenario(args)
    try:
        result = sim_robot(scenario, link_from_args(args), lockstep=args.lockstep)
    except BadMessage as err:
        print(f"ftismc: sim-robot: {err}", file=sys.stderr)
        return 2
    if args.out:
        write_npz(Path(args.out) / "sim_robot.npz", {
            "t": np.asarray(result.t, dtype=float), "q": np.asarray(result.q, dtype=float).T.reshape(-1, len(result.t)),
            "x": np.asarray(result.x, dtype=float).T.reshape(-1, len(result.t)),
            "lag": np.asarray(result.lag[: len(result.t)], dtype=int)})
    counts = (f"{result.steps} ticks in {result.wall_s:.2f} s wall: {result.commanded} answered in time, {result.late_commands} with an older "
              f"command, {result.held} held, {result.late_ticks} published late")
    if result.stopped:
        print(f"ftismc: sim-robot: {result.stopped} ({counts})", file=sys.stderr)
        return 1
    print(f"sim-robot: {counts}")
    return 0
