"""What each controller does with the force it would really have (docs/sensing.md).

Usage:  python analysis/sensing_study.py [--out results/sensing] [--duration T] [--workers N]
            [--controllers ctc,ismc_bsp,ftismc_bsp]

Runs every controller on the paper's scenario with sensing.force truth, sensor and observer
(and the observer that does not subtract the eq 35 disturbance, "observer_raw"), then writes
DIR/sensing.csv and DIR/sensing.md: tracking RMSE |x - x_r| and compliance RMSE |x - x_ideal|
(x_ideal: eq 10 integrated on the TRUE force) after metrics.rmse_after, the reference's own
compliance error |x_r - x_ideal|, and force_estimate_rmse and delay while the human touches.
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

import numpy as np

from ftismc_drake.runs.parallel import run_jobs
from ftismc_drake.runs.simulate import simulate
from ftismc_drake.station.scenario import apply_overrides, load_scenario

MODES = {
    "truth": "{sensing: {force: truth}}",
    "sensor": "{sensing: {force: sensor}}",
    "observer": "{sensing: {force: observer}}",
    "observer_raw": "{sensing: {force: observer, observer: {subtract_disturbance: false}}}",
}
COLUMNS = ["controller", "sensing", "status", "tracking_rmse_mm", "compliance_rmse_mm",
           "reference_compliance_rmse_mm", "force_estimate_rmse_N", "force_delay_ms", "cpu_s"]


def norm(values) -> float:
    """The Euclidean norm of per-axis RMSEs (the RMSE of the error vector's length)."""
    return float(np.linalg.norm([np.nan if v is None else v for v in values])) if values is not None else float("nan")


def one(controller: str, mode: str, duration: float | None) -> dict:
    scenario = apply_overrides(load_scenario(), MODES[mode])
    s = simulate(scenario, controller, duration=duration).summary
    delay = s["force_estimate_delay_s"]
    return {
        "controller": controller, "sensing": mode, "status": s["status"],
        "tracking_rmse_mm": 1e3 * norm(s["rmse_windowed"]),
        "compliance_rmse_mm": 1e3 * norm(s["compliance_rmse"]),
        "reference_compliance_rmse_mm": 1e3 * norm(s["reference_compliance_rmse"]),
        "force_estimate_rmse_N": norm(s["force_estimate_rmse"]),
        "force_delay_ms": 1e3 * max(d for d in delay if d is not None) if delay and any(d is not None for d in delay) else float("nan"),
        "cpu_s": s["cpu_s"],
    }


def markdown(rows: list[dict]) -> str:
    head = "| controller | sensing | status | tracking RMSE (mm) | compliance RMSE (mm) | x_r vs ideal (mm) | force RMSE (N) | delay (ms) |"
    lines = [head, "|" + " --- |" * 8]
    for r in rows:
        lines.append(f"| {r['controller']} | {r['sensing']} | {r['status']} | {r['tracking_rmse_mm']:.4g} | "
                     f"{r['compliance_rmse_mm']:.4g} | {r['reference_compliance_rmse_mm']:.3g} | "
                     f"{r['force_estimate_rmse_N']:.3g} | {r['force_delay_ms']:.3g} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="results/sensing")
    parser.add_argument("--duration", type=float, default=None)
    parser.add_argument("--workers", type=int, default=None)
    parser.add_argument("--controllers", default="ctc,ismc_bsp,ftismc_bsp")
    parser.add_argument("--modes", default=",".join(MODES))
    parser.add_argument("--pairs", default=None, metavar="CTRL:MODE,...",
                        help="run only these (controller, sensing) pairs instead of the grid")
    args = parser.parse_args(argv)
    if args.pairs:
        jobs = [(*pair.split(":"), args.duration) for pair in args.pairs.split(",")]
    else:
        jobs = [(c, m, args.duration) for c in args.controllers.split(",") for m in args.modes.split(",")]
    rows = run_jobs(one, jobs, workers=args.workers,
                    on_done=lambda i, r: print(f"{r['controller']:>10} {r['sensing']:>12}: {r}", flush=True))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    with (out / "sensing.csv").open("w", newline="") as handle:
        writer = csv.DictWriter(handle, COLUMNS)
        writer.writeheader()
        writer.writerows(rows)
    (out / "sensing.md").write_text(markdown(rows))
    print(markdown(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
