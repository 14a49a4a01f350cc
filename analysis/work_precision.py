"""Regenerates docs/performance.md's work-precision figures and tables by calling the package's
command, `ftismc work-precision`, on the paper's arm and on the Panda, one case (mode and
controller) at a time over the command's whole grid (3 s runs, resumable: rerunning reuses every
saved run). The figures and tables go to docs/figures/performance/wp_grid_<case>.{png,md}.

    python analysis/work_precision.py [--workers N] [--out results/work_precision] [--cases a,b]
"""

from __future__ import annotations

import argparse
import shutil
from pathlib import Path

from ftismc_drake.cli import main as ftismc

DOCS = Path(__file__).resolve().parents[1] / "docs" / "figures" / "performance"
# Each case of docs/performance.md over the command's whole default grid (runge_kutta3,
# runge_kutta5 and bogacki_shampine3 at 1e-3 to 1e-10, radau3 and velocity_implicit_euler at 1e-3
# and 1e-6, fixed-step runge_kutta2/3/5 at 1 and 0.5 ms): (name, scenario, mode, controller).
CASES = (("paper_discrete_ctc", "paper.yaml", "discrete", "ctc"),
         ("paper_discrete_ftismc_bsp", "paper.yaml", "discrete", "ftismc_bsp"),
         ("paper_continuous_ctc", "paper.yaml", "continuous", "ctc"),
         ("paper_continuous_ftismc_bsp", "paper.yaml", "continuous", "ftismc_bsp"),
         ("panda_discrete_ftismc_bsp", "panda.yaml", "discrete", "ftismc_bsp"),
         ("panda_continuous_ftismc_bsp", "panda.yaml", "continuous", "ftismc_bsp"))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--workers", default="2")
    parser.add_argument("--out", default="results/work_precision")
    parser.add_argument("--cases", default=",".join(c[0] for c in CASES), help="comma-separated case names")
    args = parser.parse_args()
    DOCS.mkdir(parents=True, exist_ok=True)
    wanted = args.cases.split(",")
    for name, scenario, mode, controller in CASES:
        if name not in wanted:
            continue
        out = Path(args.out) / name
        ftismc(["work-precision", "--scenario", scenario, "--out", str(out), "--modes", mode,
                "--controllers", controller, "--workers", args.workers])
        for suffix in ("png", "md"):
            shutil.copyfile(out / f"work_precision.{suffix}", DOCS / f"wp_grid_{name}.{suffix}")


if __name__ == "__main__":
    main()
