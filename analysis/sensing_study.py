"""What each controller does with the force it would really have (docs/sensing.md): the table
of docs/sensing.md, by `ftismc sensing` (studies/sensing.py) on the paper's scenario.

Usage:  python analysis/sensing_study.py [--out results/sensing] [ftismc sensing's options ...]
"""

from __future__ import annotations

import sys

from ftismc_drake import cli


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    return cli.main(["sensing", *argv] if "--out" in argv else ["sensing", "--out", "results/sensing", *argv])


if __name__ == "__main__":
    sys.exit(main())
