"""Benchmark of the controller over LCM: `ftismc sim-robot` and `ftismc serve` as two processes
talking UDP multicast inside a private network namespace (nothing leaves loopback), beside the
in-process simulation of the same scenario.

    python scripts/robot_latency.py [--scenario panda_robot.yaml] [--set YAML] [--controller ftismc_bsp] [--duration 30]
                                    [--command-delay 1] [--pin] [--lockstep] [--out results/robot_latency]

Prints, and writes to OUT/robot_latency.json: serve's latency per cycle (status received ->
command published; and the status's age when its command left: the deadline, from the status's
publication, so it is the controller's even when sim-robot's own tick takes longer than 1 ms),
serve's CPU per cycle (to the command, and the whole cycle), the number of 1 ms deadlines missed, sim-robot's counts (ticks answered in time, with an older command, late),
the tracking RMSE after metrics.rmse_after of both runs and their ratio (against the in-process
run with the same arm.command_delay, with the other one, and with this run's own lateness
replayed: `arm.command_ages` from sim-robot's record of the command each tick applied,
OUT/ages.npy), and the load average before and
after (the machine is shared: the figures depend on it). Linux, root (unshare; --pin: taskset).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shlex
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from command_ages import ages_from_lags  # scripts/, beside this one
from ftismc_drake.runs.io import write_json
from ftismc_drake.runs.metrics import rmse_after
from ftismc_drake.runs.simulate import simulate
from ftismc_drake.station.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]
URL = "udpm://239.255.76.67:7667?ttl=0"
ROBOT = "sensing: {force: robot_estimate}"
LINK = "{arm: {command_delay: %d}, control: {delay_prediction: %d}}"  # the robot commands' delay default is 1 (cli/common.py)


def percentiles(values_s: np.ndarray) -> dict:
    ms = np.asarray(values_s) * 1e3
    return {"p50": float(np.percentile(ms, 50)), "p99": float(np.percentile(ms, 99)), "max": float(ms.max())}


def two_process_run(scenario: str, controller: str, duration: float, out: Path, timeout: float,
                    lockstep: bool = False, delay: int = 1, pin: bool = False, prediction: int = 0,
                    overrides: tuple[str, ...] = ()) -> dict:
    py = sys.executable
    sets = "".join(f" --set {shlex.quote(o)}" for o in overrides)
    # --pin: each process on a core of its own at a real-time priority (SCHED_FIFO), as
    # libfranka's control thread runs (its RealtimeConfig::kEnforce); root only.
    # serve then also polls for its statuses (--spin) on its core.
    sim_cpu, serve_cpu = ("taskset -c 0 ", "taskset -c 1 ") if pin else ("", "")
    spin = "--spin" if pin else ""
    script = f"""
set -e
ip link set lo up
ip route add 224.0.0.0/4 dev lo
{sim_cpu}{py} -m ftismc_drake.cli sim-robot --scenario '{scenario}' --set '{LINK % (delay, prediction)}'{sets} --lcm-url '{URL}' --duration {duration} \
    --first-timeout 120 --timeout {timeout} {'--lockstep' if lockstep else ''} --out {out}/sim > {out}/sim.out 2> {out}/sim.err &
sim=$!
{serve_cpu}{py} -m ftismc_drake.cli serve --controller {controller} --scenario '{scenario}' --set '{LINK % (delay, prediction)}'{sets} --lcm-url '{URL}' \
    --duration {duration} --first-timeout 120 --timeout {timeout} --command-timeout {timeout} {spin} --out {out}/serve > {out}/serve.out 2> {out}/serve.err \
    || echo "serve exit $?" >> {out}/rc
wait $sim || echo "sim-robot exit $?" >> {out}/rc
"""
    (out / "rc").write_text("")
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    cpu = os.times()
    start = time.perf_counter()
    subprocess.run(["unshare", "--net", "sh", "-c", script], env=env, check=True)
    wall = time.perf_counter() - start
    after = os.times()
    texts = {name: (out / name).read_text().strip() for name in ("rc", "sim.out", "sim.err", "serve.out", "serve.err")}
    # sim-robot ran to the end and serve only missed the very last status (LCM can lose one
    # while serve is busy; it then waits for it and stops on the lost stream): a whole run.
    lost = re.search(r"no lcmt_panda_status on \S+ for [\d.]+ s after t = ([\d.]+) s", texts["serve.err"])
    last_lost = (texts["rc"] == "serve exit 1" and lost is not None and float(lost.group(1)) >= duration - 0.0105
                 and re.search(rf"^sim-robot: {round(duration * 1000)} ticks", texts["sim.out"]) is not None)
    if texts["rc"] and not last_lost:
        raise SystemExit(f"two-process run failed: {texts}")
    data = np.load(out / "serve" / "serve.npz")
    t = data["t"]
    started = int(np.argmax(t > 0)) - 1  # the last idle status at t = 0 is the run's first sample
    ticks = slice(max(started, 0), None)
    sim = re.search(r"(\d+) ticks in ([\d.]+) s wall: (\d+) answered in time, (\d+) with an older command, "
                    r"(\d+) held, (\d+) published late", texts["sim.out"])
    return {
        "serve_line": texts["serve.out"] or texts["serve.err"], "sim_robot_line": texts["sim.out"],
        "serve_missed_its_last_statuses": last_lost,
        "cycles": int(t[ticks].size),
        "latency_ms": percentiles(data["latency"][ticks]),
        "cpu_ms": percentiles(data["cpu"][ticks]),
        "cycle_cpu_ms": percentiles(data["cycle_cpu"][ticks]),
        "age_ms": percentiles(data["age"][ticks]),
        "missed_1ms_deadlines": int(np.sum(data["age"][ticks] > 1e-3)),
        "sim_robot": dict(zip(("ticks", "wall_s", "answered_in_time", "older_command", "held", "published_late"),
                              [int(sim.group(1)), float(sim.group(2)), *map(int, sim.groups()[2:])])),
        "t": t[ticks], "e": (data["x"] - data["x_r"])[:, ticks],
        "wall_s": wall, "children_cpu_s": (after.children_user + after.children_system) - (cpu.children_user + cpu.children_system),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default=str(ROOT / "ftismc_drake" / "scenarios" / "panda_robot.yaml"))
    parser.add_argument("--controller", default="ftismc_bsp")
    parser.add_argument("--duration", type=float, default=30.0, help="robot time, s")
    parser.add_argument("--timeout", type=float, default=2.0,
                        help="both ends' link timeout, s (a loaded machine stalls a process for tenths of a second)")
    parser.add_argument("--lockstep", action="store_true",
                        help="sim-robot waits for each command (no deadlines): the transport and the loop alone")
    parser.add_argument("--command-delay", type=int, default=1, choices=(0, 1),
                        help="arm.command_delay of both runs: 1 (default, drake-franka-driver's: a command acts from "
                             "the tick after its status) or 0 (the ideal link: sim-robot waits up to 1 ms for it)")
    parser.add_argument("--delay-prediction", type=int, default=0, choices=(0, 1),
                        help="control.delay_prediction of serve and of the in-process runs: 1, the controller predicts "
                             "its state across the driver's delay (systems/delay_predictor.py); 0 (default), it does not")
    parser.add_argument("--pin", action="store_true",
                        help="sim-robot on CPU 0 and serve on CPU 1, both SCHED_FIFO priority 80 (root), serve --spin")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="YAML",
                        help="YAML overriding scenario fields of both processes and the in-process runs, "
                             "e.g. --set '{gains: {switching: {phi: 0.05}}}'")
    parser.add_argument("--out", default="results/robot_latency")
    args = parser.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    load_before = os.getloadavg()
    two = two_process_run(args.scenario, args.controller, args.duration, out, args.timeout, args.lockstep,
                          args.command_delay, args.pin, args.delay_prediction, tuple(args.overrides))
    load_between = os.getloadavg()
    rmse_in, in_cpu, status = {}, {}, {}
    # The in-process run of the same scenario, and of the other delay (what the link's model costs).
    for delay in (args.command_delay, 1 - args.command_delay):
        scenario = load_scenario(args.scenario, [ROBOT, LINK % (delay, min(delay, args.delay_prediction)), *args.overrides],
                                 duration=args.duration)
        cpu = time.process_time()
        ref = simulate(scenario, args.controller)
        in_cpu[delay] = time.process_time() - cpu
        logs = ref.logs
        rmse_in[delay] = rmse_after(logs["t"], logs["x"] - logs["x_r"], scenario.metrics.rmse_after)
        status[delay] = ref.summary["status"]
    after = scenario.metrics.rmse_after
    rmse_two = rmse_after(two.pop("t"), two.pop("e"), after)
    # The in-process run with this run's own lateness (the command each tick applied, from
    # sim-robot's record): what is left between it and the two processes is the link itself.
    replay = {}
    lags = out / "sim" / "sim_robot.npz"
    if not args.lockstep and args.command_delay == 1 and lags.is_file():
        try:
            ages = ages_from_lags(np.load(lags)["lag"], 1.0 / scenario.control.rate_hz)
        except SystemExit as error:  # lags that go back to an older status: no driver applies those
            replay = {"replay_skipped": str(error)}
        else:
            np.save(out / "ages.npy", ages)
            scenario = load_scenario(args.scenario, [ROBOT, LINK % (1, args.delay_prediction), *args.overrides,
                                                     f"arm: {{command_ages: '{out / 'ages.npy'}'}}"], duration=args.duration)
            ref = simulate(scenario, args.controller)
            rmse_replay = rmse_after(ref.logs["t"], ref.logs["x"] - ref.logs["x_r"], after)
            replay = {"rmse_replay_m": [float(v) for v in rmse_replay], "replay_status": ref.summary["status"],
                      "rmse_ratio_to_replay": [float(a / b) for a, b in zip(rmse_two, rmse_replay)]}
    other = 1 - args.command_delay
    report = {
        "command": "python scripts/robot_latency.py " + " ".join(argv if argv is not None else sys.argv[1:]),
        "scenario": args.scenario, "controller": args.controller, "duration_s": args.duration,
        "overrides": args.overrides, "lockstep": args.lockstep, "command_delay": args.command_delay, "pin": args.pin, "delay_prediction": args.delay_prediction,
        "load_average_before": load_before, "load_average_after_two_process": load_between,
        "load_average_end": os.getloadavg(), "cpus": os.cpu_count(),
        **two,
        "rmse_after_s": after,
        "rmse_two_process_m": [float(v) for v in rmse_two],
        "rmse_in_process_m": [float(v) for v in rmse_in[args.command_delay]],
        "rmse_ratio": [float(a / b) for a, b in zip(rmse_two, rmse_in[args.command_delay])],
        "in_process_status": status[args.command_delay], "in_process_cpu_s": in_cpu[args.command_delay],
        f"rmse_in_process_command_delay_{other}_m": [float(v) for v in rmse_in[other]],
        f"rmse_ratio_to_command_delay_{other}": [float(a / b) for a, b in zip(rmse_two, rmse_in[other])],
        **replay,
    }
    write_json(out / "robot_latency.json", report)
    print(json.dumps(report, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
