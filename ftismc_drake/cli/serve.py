"""`ftismc serve`: a controller against a Panda over LCM, paced by its status messages."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from ftismc_drake.cli.common import add_out_argument, add_link_arguments, controllers_help, link_from_args, robot_scenario
from ftismc_drake.runs.io import write_json, write_npz
from ftismc_drake.runs.metrics import rmse_after
from ftismc_drake.runs.robot import BadMessage, serve
from ftismc_drake.station.diagram import resolve_controller

def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--controller", required=True, help=controllers_help())
    add_link_arguments(parser, 10.0, "seconds without a status after which the stream is lost and serve stops "
                                     "sending (default 0.1, drake-franka-driver's --expire_sec)")
    add_out_argument(parser, "folder", "write serve.npz and summary.json here", default=None)


def main(args: argparse.Namespace) -> int:
    controller = resolve_controller(args.controller)
    scenario = robot_scenario(args)
    link = link_from_args(args)
    try:
        result = serve(scenario, controller, link)
    except BadMessage as err:
        print(f"ftismc: serve: {err}", file=sys.stderr)
        return 2
    summary = serve_summary(result, scenario.metrics.rmse_after)
    if args.out:
        out = Path(args.out)
        write_npz(out / "serve.npz", result.arrays())
        write_json(out / "summary.json", summary)
    if result.stopped:
        print(f"ftismc: serve: {result.stopped} ({summary['cycles']} commands sent)", file=sys.stderr)
        return 1
    lat = summary["latency_ms"]
    after = scenario.metrics.rmse_after
    rmse = (f"rmse after {after:g} s {', '.join(f'{v:.3e}' for v in summary['rmse_after'])}" if summary["t_end"] > after
            else f"rmse {', '.join(f'{v:.3e}' for v in summary['rmse'])}")
    print(f"serve: {summary['cycles']} commands to t = {summary['t_end']:.3f} s, latency p50 {lat['p50']:.3f} "
          f"p99 {lat['p99']:.3f} max {lat['max']:.3f} ms, {summary['missed_1ms']} answered more than 1 ms after "
          f"their status, {summary['skipped_samples']} samples skipped, {rmse} m")
    return 0


def serve_summary(result, rmse_from: float) -> dict:
    """The run's figures: cycles, latencies (ms), missed 1 ms deadlines, tracking RMSE."""
    def pct(values):
        values = np.asarray(values) * 1e3
        if not values.size:
            return {"p50": float("nan"), "p99": float("nan"), "max": float("nan")}
        return {"p50": float(np.percentile(values, 50)), "p99": float(np.percentile(values, 99)), "max": float(values.max())}

    e = result.x - result.x_r if result.t.size else np.zeros((0, 0))
    return {
        "cycles": int(result.t.size),
        "t_end": float(result.t[-1]) if result.t.size else 0.0,
        "latency_ms": pct(result.latency),
        "age_ms": pct(result.age),
        "missed_1ms": int(np.sum(result.age > 1e-3)),
        "dropped_statuses": int(result.dropped),
        "skipped_samples": int(result.skipped),
        "rmse": [float(v) for v in rmse_after(result.t, e, 0.0)] if result.t.size else [],
        "rmse_after": [float(v) for v in rmse_after(result.t, e, rmse_from)] if result.t.size else [],
        "stopped": result.stopped,
    }
