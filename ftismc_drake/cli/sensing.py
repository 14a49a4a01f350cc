"""`ftismc sensing`: every controller with each force-sensing mode on a scenario
(studies/sensing.py), resumable from the run store."""

from __future__ import annotations

import argparse
from pathlib import Path

from ftismc_drake.cli.common import (add_out_argument, add_scenario_arguments, controller_list, positive_workers,
                                     scenario_from_args)
from ftismc_drake.studies.sensing import CONTROLLERS, DEFAULT_MODES, MODES, markdown, modes_named, run_sensing
from ftismc_drake.systems.controllers import check_name
from ftismc_drake.util.validation import ConfigError


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_scenario_arguments(parser)
    parser.add_argument("--duration", type=float, default=None, help="simulated time of each run, s "
                        "(default: the scenario's)")
    parser.add_argument("--controllers", default=",".join(CONTROLLERS),
                        help=f"comma-separated controllers (default {','.join(CONTROLLERS)})")
    parser.add_argument("--modes", default=",".join(DEFAULT_MODES),
                        help=f"comma-separated sensing modes of {', '.join(MODES)} (default {','.join(DEFAULT_MODES)})")
    parser.add_argument("--pairs", default=None, metavar="CTRL:MODE,...",
                        help="run only these (controller, sensing mode) pairs instead of the grid")
    parser.add_argument("--workers", type=int, default=None, help="parallel simulation processes (default: one per core)")
    parser.add_argument("--force", action="store_true", help="rerun every run even where a saved one matches")
    add_out_argument(parser, "folder", default="results/sensing",
                     help="folder for sensing.csv, sensing.md and the runs (default: results/sensing)")


def pairs_of(args: argparse.Namespace) -> list[tuple[str, str]]:
    if not args.pairs:
        modes = modes_named([m.strip() for m in args.modes.split(",") if m.strip()])
        return [(c, m) for c in controller_list(args.controllers, "--controllers") for m in modes]
    pairs = []
    for item in (p.strip() for p in args.pairs.split(",") if p.strip()):
        if item.count(":") != 1:
            raise ConfigError("--pairs", f"each pair is CONTROLLER:MODE, got {item!r}")
        name, mode = item.split(":")
        pairs.append((check_name(name, "--pairs"), modes_named([mode], "--pairs")[0]))
    return pairs


def main(args: argparse.Namespace) -> int:
    pairs = pairs_of(args)
    workers = positive_workers(args.workers)
    scenario = scenario_from_args(args)
    out = Path(args.out)
    rows = run_sensing(scenario, out, pairs, workers=workers, force=args.force, say=lambda line: print(line, flush=True))
    print(markdown(rows), end="")
    print(f"wrote {out / 'sensing.csv'}, {out / 'sensing.md'}")
    return 0
