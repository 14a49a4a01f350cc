"""Arguments and steps shared by the subcommands."""

from __future__ import annotations

import argparse

from ftismc_drake.station.scenario import Scenario, load_scenario

SCENARIO_HELP = "scenario YAML (default: the paper's, ftismc_drake/scenarios/paper.yaml)"


def add_scenario_arguments(parser: argparse.ArgumentParser, *, mode: bool = True,
                           scenario_help: str = SCENARIO_HELP) -> None:
    """--scenario and --set (and --mode unless `mode` is False)."""
    parser.add_argument("--scenario", default=None, help=scenario_help)
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="YAML",
                        help="YAML overriding scenario fields, e.g. --set 'control: {mode: continuous}'")
    if mode:
        parser.add_argument("--mode", choices=("continuous", "discrete"), default=None,
                            help="controller execution mode (overrides the scenario)")


def scenario_from_args(args: argparse.Namespace) -> Scenario:
    """The scenario of the command line, validated."""
    overrides = list(args.overrides)
    if getattr(args, "mode", None):
        overrides.append(f"control: {{mode: {args.mode}}}")
    return load_scenario(args.scenario, overrides, duration=getattr(args, "duration", None))
