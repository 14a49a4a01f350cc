"""`ftismc tune`: rho and v0 proposed for a scenario on any arm, and checked against its limits."""

from __future__ import annotations

import argparse
from pathlib import Path

from ftismc_drake.cli.common import add_out_argument, add_scenario_arguments, duration_help, scenario_from_args
from ftismc_drake.runs.io import atomic_write_text, write_json
from ftismc_drake.studies.tune import RHO_MARGIN, RHO_STEP, tune
from ftismc_drake.systems.controllers import check_name


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_scenario_arguments(parser)
    parser.add_argument("--controller", default="ftismc_bsp",
                        help="the controller whose Psi is measured and whose torque is checked (default ftismc_bsp)")
    parser.add_argument("--duration", type=float, default=None, help=duration_help("simulated time of each of the two runs"))
    parser.add_argument("--margin", type=float, default=RHO_MARGIN,
                        help=f"rho = margin x max|Psi| (default {RHO_MARGIN:g})")
    parser.add_argument("--step", type=float, default=RHO_STEP,
                        help=f"rho is rounded up to a multiple of this, m/s^2 (default {RHO_STEP:g})")
    add_out_argument(parser, "folder", default=None,
                     help="folder for tune.yaml (the snippet), tune.json and its two runs (OUT/runs/: a rerun reuses them) "
                          "(default: results/<scenario name>/tune)")


def main(args: argparse.Namespace) -> int:
    controller = check_name(args.controller, "--controller")
    if not args.margin > 0 or not args.step > 0:
        raise ValueError(f"--margin and --step must be > 0, got {args.margin} and {args.step}")
    scenario = scenario_from_args(args)
    out = Path(args.out or Path("results") / scenario.name / "tune")
    result = tune(scenario, controller, margin=args.margin, step=args.step, progress=lambda line: print(line, flush=True),
                  runs=out / "runs")
    for line in result.lines():
        print(line)
    snippet = result.yaml()
    atomic_write_text(out / "tune.yaml", snippet)
    write_json(out / "tune.json", result.as_dict())
    print(f"\n# paste into the scenario, or run with --set \"$(cat {out / 'tune.yaml'})\"\n{snippet}", end="")
    print(f"wrote {out / 'tune.yaml'}, {out / 'tune.json'}")
    return 0
