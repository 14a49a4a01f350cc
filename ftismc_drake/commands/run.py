"""`ftismc run`: one controller on one scenario."""

from __future__ import annotations

import argparse
from pathlib import Path

from ..builder import simulate
from ..io import write_json, write_npz
from ..plotting import save_run_figures
from .common import add_scenario_arguments, check_controller, scenario_from_args


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_scenario_arguments(parser)
    parser.add_argument("--controller", required=True, help="controller name, e.g. ftismc_bsp")
    parser.add_argument("--duration", type=float, default=None, help="simulated time, s")
    parser.add_argument("--out", default=None, help="output folder (default: results/<controller>)")


def main(args: argparse.Namespace) -> int:
    name = check_controller(args.controller)
    scenario = scenario_from_args(args)
    out = Path(args.out or Path("results") / name)
    result = simulate(scenario, name)
    write_npz(out / "log.npz", result.logs)
    save_run_figures(result.logs, out, title=f"{name} on {scenario.name}")
    write_json(out / "summary.json", result.summary)
    s = result.summary
    rmse = ", ".join(f"{v:.3e}" for v in s["rmse"])
    print(f"{name}: rmse [{rmse}] m, settling {s['settling_time']} s, wall {s['wall_s']} s -> {out}")
    return 0
