"""`ftismc run`: one controller on one scenario."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ftismc_drake.runs.simulate import simulate
from ftismc_drake.runs.io import write_json, write_npz, write_summary
from ftismc_drake.studies.plotting import save_run_figures
from ftismc_drake.station.diagram import resolve_controller
from ftismc_drake.cli.common import add_scenario_arguments, scenario_from_args


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_scenario_arguments(parser)
    parser.add_argument("--controller", required=True,
                        help="a controller name, e.g. ftismc_bsp, or your own factory as module.path:factory "
                             "(a module on PYTHONPATH) or path/to/file.py:factory (diagrams/custom_nominal.py)")
    parser.add_argument("--duration", type=float, default=None, help="simulated time, s")
    parser.add_argument("--out", default=None, help="output folder (default: results/<controller>)")
    parser.add_argument("--animate", default=None, metavar="FILE.html",
                        help="also record the run with Meshcat into a standalone HTML page")


def main(args: argparse.Namespace) -> int:
    controller = resolve_controller(args.controller)
    scenario = scenario_from_args(args)
    recorder = None
    if args.animate:
        from ftismc_drake.studies.animation import MeshcatRecorder

        recorder = MeshcatRecorder()
    result = simulate(scenario, controller, before_build=recorder.add if recorder else None)
    name = result.summary["controller"]
    out = Path(args.out or Path("results") / name)
    if recorder:
        recorder.write_html(args.animate, scenario, result.logs)
    write_npz(out / "log.npz", result.logs)
    save_run_figures(result.logs, out, title=f"{name} on {scenario.name}")
    # summary.json last: its presence marks a complete output folder. A rerun with the same
    # results leaves it byte-identical; this run's own wall time goes to timing.json.
    write_summary(out / "summary.json", result.summary)
    write_json(out / "timing.json", {"wall_s": result.summary["wall_s"]})
    s = result.summary
    if s["status"] != "ok":
        # Exit status 1: the input was valid but the run failed; 2 is kept for bad input.
        print(f"ftismc: run failed: {s['failure']} (logs up to t = {s['simulated_s']:.6g} s written to {out})",
              file=sys.stderr)
        return 1
    rmse = ", ".join(f"{v:.3e}" for v in s["rmse"])
    compliance = ", ".join(f"{v:.3e}" for v in s["compliance_rmse"] if v is not None)
    force = s["force_estimate_rmse"]
    sensed = f", force estimate rmse [{', '.join(f'{v:.3g}' for v in force)}] N" if force and s["sensing"] != "truth" else ""
    print(f"{name}: rmse [{rmse}] m, compliance rmse [{compliance}] m{sensed}, settling {s['settling_time']} s, "
          f"wall {s['wall_s']} s -> {out}")
    return 0
