"""`ftismc limits`: the controllers of one or more scenarios against the arm's joint limits, per
switching kind (studies/limits.py), resumable from the run store."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from ftismc_drake.cli.common import add_out_argument, controller_list, positive_workers
from ftismc_drake.station.scenario import SCENARIOS_DIR, load_scenario
from ftismc_drake.studies.limits import SWITCHED, rate_override, run_limits, chatter_lines, markdown
from ftismc_drake.systems.controllers import TABLE1_CONTROLLERS
from ftismc_drake.systems.switching import SWITCHING_KINDS
from ftismc_drake.util.validation import ConfigError

DEFAULT_SCENARIO = str(SCENARIOS_DIR / "panda.yaml")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scenario", action="append", default=None, metavar="FILE",
                        help="scenario YAML; repeat for several arms in one table (default: "
                             "ftismc_drake/scenarios/panda.yaml)")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="YAML",
                        help="YAML overriding fields of every scenario, e.g. --set 'duration: 5'")
    parser.add_argument("--duration", type=float, default=None, help="simulated time of each run, s "
                        "(default: each scenario's)")
    parser.add_argument("--rate-limit", default=None, metavar="R",
                        help="arm.torque_rate_limit of every arm, N m/s per joint, or 'none' (default: each scenario's)")
    parser.add_argument("--controllers", default=",".join(TABLE1_CONTROLLERS),
                        help="comma-separated controllers run with the scenario's switching (default: Table 1's six)")
    parser.add_argument("--switched", default=",".join(SWITCHED),
                        help="comma-separated controllers also run with each other switching kind of --kinds "
                             f"(default {','.join(SWITCHED)}; '' for none)")
    parser.add_argument("--kinds", default=",".join(SWITCHING_KINDS),
                        help=f"switching kinds for --switched (default {','.join(SWITCHING_KINDS)})")
    parser.add_argument("--chatter", action="store_true",
                        help="after the table, the sign runs' torque steps and switching amplitudes, asked and applied")
    parser.add_argument("--workers", type=int, default=None, help="parallel simulation processes (default: one per core)")
    parser.add_argument("--force", action="store_true", help="rerun every run even where a saved one matches")
    add_out_argument(parser, "folder", default="results/limits",
                     help="folder for limits.csv, limits.md and the runs (OUT/runs/) (default: results/limits)")


def main(args: argparse.Namespace) -> int:
    start = time.perf_counter()
    controllers = controller_list(args.controllers, "--controllers")
    switched = controller_list(args.switched, "--switched", allow_empty=True)
    kinds = [k.strip() for k in args.kinds.split(",") if k.strip()]
    bad = [k for k in kinds if k not in SWITCHING_KINDS]
    if bad:
        raise ConfigError("--kinds", f"unknown switching kind {bad[0]!r}; valid: {', '.join(SWITCHING_KINDS)}")
    workers = positive_workers(args.workers)
    overrides = list(args.overrides)
    rate = rate_override(args.rate_limit)
    if rate:
        overrides.append(rate)
    scenarios = [load_scenario(path, overrides, duration=args.duration) for path in args.scenario or [DEFAULT_SCENARIO]]
    out = Path(args.out)
    todo, rows = run_limits(scenarios, out, controllers=controllers, switched=switched, kinds=kinds,
                            workers=workers, force=args.force, say=lambda line: print(line, flush=True))
    print(markdown(rows))
    if args.chatter:
        for line in chatter_lines(todo, out / "runs"):
            print(line)
    print(f"wrote {out / 'limits.csv'}, {out / 'limits.md'} in {time.perf_counter() - start:.0f} s")
    return 0
