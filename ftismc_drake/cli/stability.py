"""`ftismc stability`: the coupled-stability map of a scenario (studies/stability.py)."""

from __future__ import annotations

from ftismc_drake.cli.common import add_out_argument

import argparse
from pathlib import Path

from ftismc_drake.studies.stability import ADMITTANCE, CONTROLLERS, STIFFNESS, StudySpec, markdown, run_study
from ftismc_drake.util.validation import ConfigError


def _floats(option: str, text: str) -> list[float]:
    try:
        return [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise ConfigError(option, f"must be comma-separated numbers, got {text!r}") from None


def _pairs(text: str) -> list[tuple[float, float]]:
    pairs = []
    for item in text.split(","):
        parts = item.split(":")
        if len(parts) != 2:
            raise ConfigError("--admittance", f"must be mass:damping pairs, e.g. 20:20,20:80, got {text!r}")
        pairs.append(tuple(_floats("--admittance", ",".join(parts))))
    return pairs


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scenario", default=None, help="scenario YAML (default: the paper's)")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="YAML",
                        help="YAML overriding scenario fields in every run, e.g. --set 'control: {anti_windup: true}'")
    parser.add_argument("--set-stabilized", dest="stabilized_overrides", action="append", default=[], metavar="YAML",
                        help="YAML overriding scenario fields in the runs with a stabilizer only, "
                             "e.g. --set-stabilized 'control: {anti_windup: true}'")
    parser.add_argument("--controllers", default=",".join(CONTROLLERS), help="comma-separated controller names")
    parser.add_argument("--stiffness", default=",".join(f"{k:g}" for k in STIFFNESS),
                        help="the human's stiffness K_h, N/m, comma-separated")
    parser.add_argument("--admittance", default=",".join(f"{m:g}:{b:g}" for m, b in ADMITTANCE),
                        help="admittance mass:damping pairs (kg:N s/m), comma-separated")
    parser.add_argument("--sensing", default="observer", help="truth, sensor, observer, fixed_time_observer (comma-separated)")
    parser.add_argument("--stabilizer", default="none",
                        help="none, passivity, energy_tank, adaptive (comma-separated: one map each)")
    parser.add_argument("--duration", type=float, default=3.5, help="simulated time of each run, s")
    parser.add_argument("--human-damping", type=float, default=10.0, help="the human's damping B_h, N s/m")
    parser.add_argument("--pull", type=float, default=0.03,
                        help="the human's goal offset along the last task axis, m (negative: down, e.g. into a table)")
    parser.add_argument("--workers", type=int, default=None, help="worker processes (default: one per core)")
    parser.add_argument("--stored-only", action="store_true",
                        help="run nothing: write the tables from the runs already in the store, naming the cells not run")
    add_out_argument(parser, "folder", required=True, help="output folder: runs/, stability.csv, stability.md, stability.png")


def main(args: argparse.Namespace) -> int:
    spec = StudySpec(controllers=[c for c in args.controllers.split(",") if c],
                     stiffness=_floats("--stiffness", args.stiffness), admittance=_pairs(args.admittance),
                     sensing=[s for s in args.sensing.split(",") if s],
                     stabilizers=[s for s in args.stabilizer.split(",") if s], duration=args.duration,
                     overrides=list(args.overrides), human_damping=args.human_damping, pull=args.pull,
                     stabilized_overrides=list(args.stabilized_overrides))
    rows = run_study(args.scenario, spec, Path(args.out), workers=args.workers, say=lambda line: print(line, flush=True),
                     stored_only=args.stored_only)
    print(markdown(rows), end="")
    failed = sum(not r["certified"] for r in rows)
    print(f"stability: {len(rows)} cells, {failed} without a certificate -> {args.out}/stability.md")
    return 0
