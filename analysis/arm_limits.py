"""The Table 1 controllers on real arms (Panda, UR5) at their real joint limits: the table of
docs/arms.md, by `ftismc limits` (studies/limits.py), and the gain rules by `ftismc tune`.

Usage:  python analysis/arm_limits.py [--out docs/figures/arms] [--runs results/arm_limits]
            [--duration T] [--workers N] [--rate-limit R] [--chatter] [--rho]

Runs `ftismc limits --scenario panda.yaml --scenario ur5.yaml` into RUNS (resumable: its run
store) and copies limits.csv and limits.md into OUT. --rate-limit and --chatter are the
command's. --rho: `ftismc tune` on each arm instead (its rules for v0 and rho, measured with
nothing clipped, and the check against the limits), into RUNS/tune/<arm>/.
"""

from __future__ import annotations

import argparse
import shutil
import sys
from pathlib import Path

from ftismc_drake import cli

ARMS = ("panda.yaml", "ur5.yaml")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default="docs/figures/arms")
    p.add_argument("--runs", default="results/arm_limits")
    p.add_argument("--duration", default=None)
    p.add_argument("--workers", default=None)
    p.add_argument("--rate-limit", default=None)
    p.add_argument("--chatter", action="store_true")
    p.add_argument("--rho", action="store_true", help="ftismc tune on each arm instead of the table")
    args = p.parse_args(argv)
    common = [*(["--duration", args.duration] if args.duration else [])]
    if args.rho:
        for arm in ARMS:
            status = cli.main(["tune", "--scenario", arm, *common, "--out", str(Path(args.runs) / "tune" / Path(arm).stem)])
            if status:
                return status
        return 0
    argv = ["limits", *[a for arm in ARMS for a in ("--scenario", arm)], *common, "--out", args.runs,
            *(["--workers", args.workers] if args.workers else []),
            *(["--rate-limit", args.rate_limit] if args.rate_limit else []), *(["--chatter"] if args.chatter else [])]
    status = cli.main(argv)
    if status == 0:
        Path(args.out).mkdir(parents=True, exist_ok=True)
        for name in ("limits.csv", "limits.md"):
            shutil.copyfile(Path(args.runs) / name, Path(args.out) / name)
        print(f"copied limits.csv, limits.md to {args.out}")
    return status


if __name__ == "__main__":
    sys.exit(main())
