"""What the fixed-time observer's shorter lag buys (docs/sensing.md, "Fixed-time force observer"):
the two package commands with this study's options.

Usage:  python analysis/fixed_time_observer_study.py paper [--controllers ctc,ismc_bsp,ftismc_bsp]
            [--sensing observer,fixed_time_observer] [--set YAML] [--out results/fixed_time]
        python analysis/fixed_time_observer_study.py coupled [--controllers ismc_bsp,ftismc_bsp]
            [--sensing truth,observer,fixed_time_observer] [--k-h 3000] [--duration 3.5] [--set YAML]

`paper`: `ftismc sensing` on the paper's scenario (30 s) with each sensing mode: the force
estimate's RMSE and delay while the human touches, the tracking and compliance RMSE.
`coupled`: `ftismc stability` at K_h (B_h = 10 N s/m, pulling 3 cm; the paper's admittance
k_m = k_b = 20), classified by the run's certificate. Both resume from their run store
(DIR/paper, DIR/coupled).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from ftismc_drake.cli import main as ftismc


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("kind", choices=("paper", "coupled"))
    p.add_argument("--controllers", default=None)
    p.add_argument("--sensing", default=None)
    p.add_argument("--k-h", type=float, default=3000.0)
    p.add_argument("--duration", type=float, default=3.5)
    p.add_argument("--set", default="")
    p.add_argument("--out", type=Path, default=Path("results/fixed_time"))
    a = p.parse_args(argv)
    extra = ["--set", a.set] if a.set else []
    if a.kind == "paper":
        return ftismc(["sensing", "--controllers", a.controllers or "ctc,ismc_bsp,ftismc_bsp",
                       "--modes", a.sensing or "observer,fixed_time_observer", *extra, "--out", str(a.out / "paper")])
    return ftismc(["stability", "--controllers", a.controllers or "ismc_bsp,ftismc_bsp",
                   "--sensing", a.sensing or "truth,observer,fixed_time_observer", "--stiffness", f"{a.k_h:g}",
                   "--admittance", "20:20", "--duration", f"{a.duration:g}", *extra, "--out", str(a.out / "coupled")])


if __name__ == "__main__":
    raise SystemExit(main())
