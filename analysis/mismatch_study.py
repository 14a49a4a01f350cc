"""Tracking error against model mismatch, and the Table 1 controllers on the other arms: the
tables and figure of docs/arms.md, by `ftismc mismatch` (studies/mismatch.py).

Usage:  python analysis/mismatch_study.py [--scenario seven_link.yaml] [--out results/mismatch]
            [--skip-arms] [ftismc mismatch's options ...]

Runs `ftismc mismatch --scenario seven_link.yaml --arms three_link.yaml,seven_link.yaml` (the
shipped seven_link arm and the no-mismatch baseline share their runs); --skip-arms leaves the
arms table out; any other option goes to the command as it is.
"""

from __future__ import annotations

import sys

from ftismc_drake import cli
from ftismc_drake.studies.mismatch import ARMS


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    arms = [] if "--skip-arms" in argv else ["--arms", ",".join(ARMS)]
    argv = [a for a in argv if a != "--skip-arms"]
    defaults = [*([] if "--scenario" in argv else ["--scenario", "seven_link.yaml"]),
                *([] if "--out" in argv else ["--out", "results/mismatch"])]
    return cli.main(["mismatch", *defaults, *arms, *argv])


if __name__ == "__main__":
    sys.exit(main())
