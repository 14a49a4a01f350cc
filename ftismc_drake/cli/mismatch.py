"""`ftismc mismatch`: tracking error against model mismatch on a scenario, and optionally the
Table 1 controllers on other arms (studies/mismatch.py), resumable from the run store."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from ftismc_drake.cli.common import (add_out_argument, add_scenario_arguments, controller_list, positive_workers,
                                     scenario_from_args)
from ftismc_drake.station.scenario import load_scenario
from ftismc_drake.studies.mismatch import KINDS, MISMATCH_CONTROLLERS, kinds_named, run_mismatch


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_scenario_arguments(parser)
    parser.add_argument("--duration", type=float, default=None, help="simulated time of each run, s "
                        "(default: the scenario's)")
    parser.add_argument("--kinds", default=",".join(k.name for k in KINDS),
                        help=f"comma-separated kinds of mismatch (default {','.join(k.name for k in KINDS)})")
    parser.add_argument("--controllers", default=",".join(MISMATCH_CONTROLLERS),
                        help=f"comma-separated controllers (default {','.join(MISMATCH_CONTROLLERS)})")
    parser.add_argument("--arms", default="", metavar="FILE,...",
                        help="also the arms table: Table 1's six controllers on each of these scenarios "
                             "(e.g. three_link.yaml,seven_link.yaml), with --set and --duration applied")
    parser.add_argument("--skip-mismatch", action="store_true", help="only the arms table of --arms")
    parser.add_argument("--workers", type=int, default=None, help="parallel simulation processes (default: one per core)")
    parser.add_argument("--force", action="store_true", help="rerun every run even where a saved one matches")
    add_out_argument(parser, "folder", default="results/mismatch",
                     help="folder for mismatch.csv/.md/.png (arms.csv/.md with --arms) and the runs "
                          "(default: results/mismatch)")


def main(args: argparse.Namespace) -> int:
    start = time.perf_counter()
    kinds = kinds_named([k.strip() for k in args.kinds.split(",") if k.strip()])
    controllers = controller_list(args.controllers, "--controllers")
    workers = positive_workers(args.workers)
    arm_files = [a.strip() for a in args.arms.split(",") if a.strip()]
    if args.skip_mismatch and not arm_files:
        raise ValueError("--skip-mismatch leaves nothing to run without --arms")
    overrides = list(args.overrides) + ([f"control: {{mode: {args.mode}}}"] if args.mode else [])
    arms = [load_scenario(f, overrides, duration=args.duration) for f in arm_files]
    base = None if args.skip_mismatch else scenario_from_args(args)
    study = run_mismatch(base, Path(args.out), kinds=kinds, controllers=controllers, arms=arms, workers=workers,
                         force=args.force, say=lambda line: print(line, flush=True))
    print(study.tables, end="")
    print(f"wrote {', '.join(str(f) for f in study.files)} in {time.perf_counter() - start:.0f} s")
    return 0
