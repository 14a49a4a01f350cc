"""The fixed-time claims where sigma is off zero (docs/reproduction.md): the figures and verdicts
of docs/reproduction.md, by `ftismc reaching` (studies/reaching.py) on the paper's scenario at
1 kHz and 10 kHz.

Usage:  python analysis/fixed_time_reaching.py [--out results/fixed_time_reaching] [ftismc reaching's options ...]

The docs' study: `--rates 1000,10000 --n-fast 30` (200 starts and 50 pulses at 1 kHz, 30 of each
at 10 kHz, the remedy on 50); resumable from the command's run store.
"""

from __future__ import annotations

import sys

from ftismc_drake import cli


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    defaults = [*([] if "--rates" in argv else ["--rates", "1000,10000"]),
                *([] if "--n-fast" in argv else ["--n-fast", "30"]),
                *([] if "--out" in argv else ["--out", "results/fixed_time_reaching"])]
    return cli.main(["reaching", *defaults, *argv])


if __name__ == "__main__":
    sys.exit(main())
