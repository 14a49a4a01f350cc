"""`ftismc run`: one controller on one scenario."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from ftismc_drake.runs import store
from ftismc_drake.runs.io import write_json
from ftismc_drake.runs.log import RunLog
from ftismc_drake.runs.status import STATUS_INTERRUPTED
from ftismc_drake.runs.simulate import simulate
from ftismc_drake.station.scenario import dump_scenario
from ftismc_drake.util.formatting import vector_text
from ftismc_drake.studies.plotting import RUN_FIGURES, save_run_figures
from ftismc_drake.station.diagram import resolve_controller
from ftismc_drake.cli.common import add_out_argument, add_scenario_arguments, controllers_help, duration_help, scenario_from_args


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_scenario_arguments(parser)
    parser.add_argument("--controller", required=True, help=controllers_help())
    parser.add_argument("--duration", type=float, default=None, help=duration_help("simulated time"))
    add_out_argument(parser, "folder", default=None,
                     help="output folder (default: results/<scenario name>/<controller>)")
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
    out = Path(args.out or Path("results") / scenario.name / name)
    key = store.run_key(dump_scenario(scenario), name)
    s = result.summary
    # The earlier run in `out` goes only now, when this run can take its place, and before any
    # file of this run is written: the folder holds one run, never a mix of two.
    cleared = clear_earlier_run(out, key, s["status"])
    if cleared:
        print(cleared, file=sys.stderr)
    if recorder:
        page = recorder.write_html(args.animate, scenario, result.logs)
        print(f"animation: {page} (a standalone page: open it in a browser; no server stays up)")
    save_run_figures(result.logs, out, title=f"{name} on {scenario.name}", summary=s)
    # The folder is a run of the store: summary.json last marks it complete. A rerun with the
    # same results leaves it byte-identical; this run's own wall time goes to timing.json.
    store.save(out, result.logs, s, key)
    write_json(out / TIMING, {"wall_s": s["wall_s"]})
    if s["status"] == STATUS_INTERRUPTED:
        print(f"ftismc: {s['failure']} (logs up to there and a summary with status interrupted written to {out})",
              file=sys.stderr)
        return 130
    if s["status"] != "ok":
        # Exit status 1: the input was valid but the run failed; 2 is kept for bad input.
        what = "stopped by reflex" if s["status"] == "reflex" else "failed"
        print(f"ftismc: run {what}: {s['failure']} (logs up to t = {s['simulated_s']:.6g} s written to {out})",
              file=sys.stderr)
        print(certificate_line(s["certificate"]))
        return 1
    compliance = [v for v in s["compliance_rmse"] if v is not None]
    total = [v for v in s.get("compliance_rmse_total") or [] if v is not None]
    with_table = f" (with the table's force {vector_text(total, '.3e')} m)" if total else ""
    force = s["force_estimate_rmse"]
    sensed = f", force estimate rmse {vector_text(force, '.3g')} N" if force and s["sensing"] != "truth" else ""
    print(f"{name}: rmse {vector_text(s['rmse'], '.3e')} m, compliance rmse {vector_text(compliance, '.3e')} m"
          f"{with_table}{sensed}, "
          f"{settling_text(s['settling_time'], s['settling_band'])}, wall {s['wall_s']} s -> {out}")
    if s.get("torque_limit") is not None or "peak_velocity_ratio" in s or "min_position_margin" in s:
        print(limits_line(s, result.logs))
    print(certificate_line(s["certificate"]))
    warning = assumption1_warning(s, "sigma" in result.logs, args)
    if warning:
        print(warning, file=sys.stderr)
    return 0


def certificate_line(c: dict) -> str:
    """The run's stability certificate, one line (runs/certificate.py)."""
    def g(value) -> str:
        return "-" if value is None else format(value, ".3g")

    numbers = (f"{c['verdict']}, passivity margin {g(c['passivity_margin_J'])} J, peak speed "
               f"{g(c['peak_speed_m_s'])} m/s, peak force {g(c['peak_force_N'])} N, last second "
               f"{g(c['speed_last_m_s'])} m/s, oscillation index {g(c['oscillation_index'])}")
    if "tank_min_J" in c:
        numbers += f", tank min {c['tank_min_J']:.3g} J"
    return f"certificate: {'holds' if c['holds'] else 'FAILS'} ({numbers})"


def assumption1_warning(s: dict, switching: bool, args: argparse.Namespace) -> str | None:
    """One line when a controller with a switching term ran with rho below the max|Psi| it met
    (Assumption 1, eq 6): the results are true, but the layer's guarantee did not apply. Psi is
    measured along the run, so no preflight can know it; `ftismc tune` measures it first."""
    if not switching or s.get("assumption1_holds", True) or not s.get("max_abs_psi"):
        return None
    psi = max(s["max_abs_psi"])
    axis = s["max_abs_psi"].index(psi) + 1
    scenario = f" --scenario {args.scenario}" if args.scenario else ""
    return (f"ftismc: warning: Assumption 1 does not hold: max|Psi| {psi:.3g} m/s^2 (task axis {axis}) > rho "
            f"{s['rho']:g} m/s^2 ({psi / s['rho']:.3g}x), so the switching term does not cover the uncertainty; "
            f"`ftismc tune{scenario} --controller {args.controller}` proposes rho")


# The files `ftismc run` writes into its folder besides the run store's log.npz and summary.json.
TIMING = "timing.json"


def clear_earlier_run(out: Path, key: str, status: str) -> str | None:
    """Removes the outputs of an earlier run in `out` (log.npz, summary.json, timing.json and the
    run figures; nothing else) unless it is this same run with the same status, whose files this
    run rewrites identically; returns the one line that says what went, or None."""
    earlier = store.earlier_run(out)
    if earlier is None or (earlier.get(store.KEY) == key and earlier.get("status") == status):
        return None
    removed = store.clear(out, also=(TIMING, *(f"{figure}.png" for figure in RUN_FIGURES)))
    what = (f"{earlier.get('controller', '?')} on {earlier.get('scenario', '?')}, status "
            f"{earlier.get('status', '?')}" if earlier else "incomplete, no summary")
    return f"ftismc: {out} held an earlier run ({what}); removed its {', '.join(removed)}"


def settling_text(settling_time: float | None, band: float) -> str:
    """The settling time in the run line; None is a run that never settled into the band (before
    the push, or the end of the run)."""
    into = f"into {band * 1e3:g} mm"
    return f"never settled {into}" if settling_time is None else f"settled {into} in {settling_time:.3g} s"


UNITS = {"torque": "N m", "velocity": "rad/s"}


def limits_line(s: dict, logs: RunLog | None = None) -> str:
    """The run against the joint limits, one line: within them, the worst peak ratios; beyond
    them, each joint and quantity that exceeded, its peak against the limit and how long it was
    beyond (from the logs; from the saturated fraction when no logs are given)."""
    beyond, worst = [], []
    checks = [("torque", "peak_torque_ratio", "torque_limit", "tau_cmd"),
              ("velocity", "peak_velocity_ratio", "velocity_limit", "v")]
    for what, ratio_key, limit_key, signal in checks:
        ratios = s.get(ratio_key) if s.get(limit_key) is not None else None
        if not ratios:
            continue
        finite = [r for r in ratios if r is not None]
        if finite:
            worst.append(f"{what} {max(finite):.3g}x")
        for j, r in enumerate(ratios):
            if r is None or r <= 1.0:
                continue
            ms = beyond_ms(s, logs, j, what, signal)
            length = "" if ms is None else f", {ms:.4g} ms beyond"
            limit, unit = s[limit_key][j], UNITS[what]
            beyond.append(f"joint {j + 1} {what} {r * limit:.4g} {unit} against its limit {limit:.4g} {unit} "
                          f"({r:.3g}x){length}")
    extra = []
    if s.get("torque_rate_limit") is not None and s.get("peak_torque_rate_ratio"):
        fraction = max(s["rate_limited_fraction"])
        extra.append(f"torque rate {max(s['peak_torque_rate_ratio']):.3g}x (limited in {100 * fraction:.3g} % of "
                     "samples)")
    if s.get("min_position_margin"):
        margins = [m for m in s["min_position_margin"] if m is not None]
        if margins:
            extra.append(f"position margin {min(margins):.3g} rad")
    action = f" (torque limit action: {s['torque_limit_action']})" if s.get("torque_limit") is not None else ""
    if not beyond:
        return f"limits: within the limits, worst peak {', '.join(worst)} of the limit{action}" + "".join(
            f"; {e}" for e in extra)
    return f"limits: BEYOND the limits: {'; '.join(beyond)}{action}" + "".join(f"; {e}" for e in extra)


def beyond_ms(s: dict, logs: RunLog | None, joint: int, what: str, signal: str) -> float | None:
    """Milliseconds of the run in which `joint`'s commanded torque or velocity was beyond its limit,
    counted in logged samples."""
    limit = s["torque_limit" if what == "torque" else "velocity_limit"][joint]
    if logs is not None:
        values = logs.get(signal, logs["tau"]) if what == "torque" else logs[signal]
        t = logs["t"]
        if t.size < 2:
            return 0.0
        return 1e3 * float(np.sum(np.abs(values[joint]) > limit)) * float(np.median(np.diff(t)))
    if what == "torque":
        return 1e3 * s["saturated_fraction"][joint] * s["simulated_s"]
    return None
