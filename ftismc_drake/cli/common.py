"""Arguments and steps shared by the subcommands."""

from __future__ import annotations

import argparse

from ftismc_drake.station.scenario import Scenario, apply_overrides, load_scenario


def add_scenario_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scenario", default=None,
                        help="scenario YAML (default: the paper's, ftismc_drake/scenarios/paper.yaml)")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="YAML",
                        help="YAML overriding scenario fields, e.g. --set 'control: {mode: continuous}'")
    parser.add_argument("--mode", choices=("continuous", "discrete"), default=None,
                        help="controller execution mode (overrides the scenario)")


def scenario_from_args(args: argparse.Namespace) -> Scenario:
    """The scenario of the command line, validated."""
    overrides = list(args.overrides)
    if getattr(args, "mode", None):
        overrides.append(f"control: {{mode: {args.mode}}}")
    if getattr(args, "duration", None) is not None:
        overrides.append(f"duration: {float(args.duration)!r}")
    scenario = load_scenario(args.scenario)
    for text in overrides:
        scenario = _apply(scenario, text)
    scenario.validate()
    return scenario


def _apply(scenario: Scenario, text: str) -> Scenario:
    return apply_overrides(scenario, text)
