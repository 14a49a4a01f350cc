"""`ftismc reaching`: the fixed-time claims where sigma is off zero on a scenario (a reaching
phase from random starts, torque pulses beyond rho), against the theorems' bounds
(studies/reaching.py), resumable from the run store."""

from __future__ import annotations

import argparse
from pathlib import Path

from ftismc_drake.cli.common import add_out_argument, add_scenario_arguments, controller_list, positive_workers
from ftismc_drake.station.scenario import load_scenario
from ftismc_drake.studies.reaching import (CONTROLLERS, PULSE_START, PULSE_WIDTH, STUDIES, check_controllers, plan,
                                           run_reaching, verdict_lines)
from ftismc_drake.util.validation import ConfigError


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_scenario_arguments(parser, mode=False)
    parser.add_argument("--studies", default=",".join(STUDIES), help=f"comma-separated, of {','.join(STUDIES)} "
                        "(default both)")
    parser.add_argument("--controllers", default=",".join(CONTROLLERS),
                        help=f"comma-separated controllers with a sliding-mode layer (default {','.join(CONTROLLERS)})")
    parser.add_argument("--rates", default=None, metavar="HZ,...",
                        help="controller rates, Hz (default: the scenario's control.rate_hz)")
    parser.add_argument("--n", type=int, default=200, help="reaching-phase starts (default 200)")
    parser.add_argument("--n-pulse", type=int, default=50, help="pulse cases (default 50)")
    parser.add_argument("--n-fast", type=int, default=12, help="cases per study run at rates above 1 kHz (default 12)")
    parser.add_argument("--n-remedy", type=int, default=50,
                        help="cases per study for the remedy ftismc_t1_bsp at 1 kHz and below (default 50)")
    parser.add_argument("--ics", default=None, metavar="START:STOP[:STEP]",
                        help="run only these reaching starts (a slice of the n starts)")
    parser.add_argument("--duration", type=float, default=0.8, help="reaching runs, s (default 0.8)")
    parser.add_argument("--pulse-duration", type=float, default=1.0,
                        help=f"pulse runs, s (default 1.0; more than the latest pulse end, "
                             f"{PULSE_START + PULSE_WIDTH[1]:g} s)")
    parser.add_argument("--workers", type=int, default=None, help="parallel simulation processes (default: one per core)")
    parser.add_argument("--force", action="store_true", help="rerun every run even where a saved one matches")
    parser.add_argument("--no-figures", dest="figures", action="store_false", help="write the tables only")
    add_out_argument(parser, "folder", default="results/fixed_time_reaching",
                     help="folder for cases.csv, summary.json, the figures and the runs "
                          "(default: results/fixed_time_reaching)")


def _slice(text: str | None) -> slice | None:
    if text is None:
        return None
    parts = text.split(":")
    try:
        if not 2 <= len(parts) <= 3:
            raise ValueError
        return slice(*[int(v) if v else None for v in parts])
    except ValueError:
        raise ConfigError("--ics", f"must be START:STOP[:STEP] with integers, got {text!r}") from None


def main(args: argparse.Namespace) -> int:
    studies = [s.strip() for s in args.studies.split(",") if s.strip()]
    bad = [s for s in studies if s not in STUDIES]
    if bad or not studies:
        raise ConfigError("--studies", f"unknown study {bad[0]!r}; valid: {', '.join(STUDIES)}" if bad
                          else "names no study")
    controllers = check_controllers(controller_list(args.controllers, "--controllers"))
    try:
        rates = None if args.rates is None else [float(r) for r in args.rates.split(",") if r.strip()]
    except ValueError:
        raise ConfigError("--rates", f"must be comma-separated numbers of Hz, got {args.rates!r}") from None
    if rates is not None and (not rates or min(rates) <= 0):
        raise ConfigError("--rates", f"must be > 0 Hz, got {args.rates!r}")
    for option, value in (("--n", args.n), ("--n-pulse", args.n_pulse), ("--n-fast", args.n_fast),
                          ("--n-remedy", args.n_remedy)):
        if value < 1:
            raise ConfigError(option, f"must be >= 1, got {value}")
    if not args.duration > 0:
        raise ConfigError("--duration", f"must be > 0 s, got {args.duration}")
    if "pulse" in studies and not args.pulse_duration > PULSE_START + PULSE_WIDTH[1]:
        raise ConfigError("--pulse-duration", f"must be > {PULSE_START + PULSE_WIDTH[1]:g} s (the latest pulse "
                                              f"end), got {args.pulse_duration}")
    ics = _slice(args.ics)
    workers = positive_workers(args.workers)
    base = load_scenario(args.scenario, args.overrides)
    out = Path(args.out)
    jobs = plan(base, out, studies=studies, controllers=controllers, rates=rates, n=args.n, n_pulse=args.n_pulse,
                n_fast=args.n_fast, n_remedy=args.n_remedy, duration=args.duration,
                pulse_duration=args.pulse_duration, ics=ics)
    print(f"{len(jobs)} runs (reaching {args.duration:g} s, pulses {args.pulse_duration:g} s)", flush=True)
    result = run_reaching(base, out, jobs, workers=workers, force=args.force, duration=args.duration,
                          pulse_duration=args.pulse_duration, figures=args.figures, say=lambda line: print(line, flush=True))
    for line in verdict_lines(result):
        print(line)
    print(f"wrote {', '.join(str(f) for f in result.files)} ({result.ran} run, {result.reused} reused)")
    return 0
