"""Coupled stability of admittance control with a stiff human arm, observer in the loop.

Usage:  python analysis/coupled_stability.py [--out results/coupled_stability] [--workers N]
            [--scenario paper.yaml] [--duration T] [--controllers ctc,ismc_bsp,ftismc_bsp]

The human (human.source arm_model) takes hold at 0.5 s and pulls the end effector to a fixed
target 3 cm above a fixed reference (trajectory radius 0), with stiffness K_h and damping
B_h = 10 N s/m (the low end: the least help from the human's own damping), while the
admittance filter reads the momentum observer's estimate (sensing.force observer, K_O = 50 1/s,
1 kHz). Grid: K_h x admittance (mass k_m, damping k_b; stiffness k_k = 100 N/m as in the
paper). Each run is classed from the end effector's speed (x smoothed over 20 ms, then
differentiated), RMS over the last second against the second before:
  unstable    faster in the last second than in the one before (the coupled motion grows),
              or the run stopped (monitor: singular or non-finite);
  settled     not growing, and slower than 5 mm/s RMS in the last second;
  decaying    not growing, still faster than that (lightly damped: the 3.5 s run is short).
Writes DIR/coupled_stability.csv, DIR/coupled_stability.md and DIR/coupled_stability.png
(each finished run also to DIR/coupled_stability.partial.jsonl; --from-partial redraws from it).
A linear prediction for comparison: eq 10 coupled to the arm model with the estimate lagged
by the observer (first order, 1/K_O) plus one sample, the arm tracking x_r exactly; its
roots say stable or not (column "linear").
"""

from __future__ import annotations

import argparse
import csv
import itertools
import json
import sys
from pathlib import Path

import numpy as np

from ftismc_drake.runs.parallel import run_jobs
from ftismc_drake.runs.simulate import simulate
from ftismc_drake.station.scenario import apply_overrides, load_scenario

STIFFNESS = [300.0, 1000.0, 3000.0]  # K_h, N/m
ADMITTANCE = [(20.0, 20.0), (20.0, 80.0), (5.0, 20.0)]  # (k_m kg, k_b N s/m)
HUMAN_DAMPING = 10.0
OBSERVER_GAIN = 50.0
SETTLED_SPEED = 5e-3  # m/s, RMS over the last second
GROWTH = 1.0  # the motion grows when its last second is faster than the second before


def overrides(k_h: float, mass: float, damping: float, duration: float, d: int = 2) -> str:
    """The study's changes to a scenario with d task axes: the target 3 cm along the last axis."""
    def axes(v: float) -> list[float]:
        return [v] * d

    goal = [0.0] * (d - 1) + [0.03]
    return (
        "{duration: %g, trajectory: {radius: 0.0}, sensing: {force: observer}, "
        "admittance: {mass: %s, damping: %s}, "
        "human: {source: arm_model, t_on: 0.5, t_off: %g, ramp: 0.3, "
        "arm_model: {stiffness: %s, damping: %s, goal_times: [0.5], goal_points: [%s]}}}"
        % (duration, axes(mass), axes(damping), duration + 1.0, axes(k_h), axes(HUMAN_DAMPING), goal)
    )


def linear_prediction(k_h: float, mass: float, damping: float, stiffness: float = 100.0,
                      gain: float = OBSERVER_GAIN, period: float = 1e-3) -> bool:
    """Stable roots of m s^2 + b s + k + (K_h + B_h s) e^{-s T} / (1 + s / K_O), the one-sample
    delay T as a first-order Pade approximant (1 - sT/2) / (1 + sT/2)."""
    p = np.polynomial.polynomial
    plant = [stiffness, damping, mass]                 # k + b s + m s^2
    lag = [1.0, 1.0 / gain]                            # 1 + s / K_O
    pade_num, pade_den = [1.0, -period / 2], [1.0, period / 2]
    human = [k_h, HUMAN_DAMPING]
    char = p.polyadd(p.polymul(p.polymul(plant, lag), pade_den), p.polymul(human, pade_num))
    return bool(np.all(np.real(p.polyroots(char)) < 0))


def speed_rms(t: np.ndarray, x: np.ndarray, lo: float, hi: float) -> float:
    """RMS of |xdot| over [lo, hi), xdot from x smoothed over 20 ms (a 1 kHz switching
    controller's micro-chatter is not motion of the coupled loop)."""
    h = float(np.median(np.diff(t)))
    width = max(1, int(round(0.02 / h)))
    kernel = np.ones(width) / width
    smooth = np.array([np.convolve(row, kernel, mode="same") for row in x])
    xdot = np.gradient(smooth, h, axis=1)
    window = (t >= lo) & (t < hi)
    return float(np.sqrt(np.mean(np.sum(xdot[:, window] ** 2, axis=0))))


def classify(t: np.ndarray, x: np.ndarray, status: str, end: float) -> tuple[str, float, float]:
    """(verdict, speed RMS over the last second, the same over the second before), m/s."""
    if status != "ok" or t.size == 0 or t[-1] < end - 1e-6:
        return "unstable", float("nan"), float("nan")
    last = speed_rms(t, x, end - 1.0, end - 0.02)
    before = speed_rms(t, x, end - 2.0, end - 1.0)
    if last > GROWTH * before:
        return "unstable", last, before
    return ("settled" if last < SETTLED_SPEED else "decaying"), last, before


def one(scenario_name: str, controller: str, k_h: float, mass: float, damping: float, duration: float) -> dict:
    base = load_scenario(scenario_name)
    scenario = apply_overrides(base, overrides(k_h, mass, damping, duration, len(base.arm.task_axes)))
    result = simulate(scenario, controller)
    verdict, last, before = classify(result.logs["t"], result.logs["x"], result.summary["status"], duration)
    return {"controller": controller, "k_h": k_h, "mass": mass, "damping": damping, "verdict": verdict,
            "speed_last_mm_s": 1e3 * last, "speed_before_mm_s": 1e3 * before, "linear": "stable" if linear_prediction(k_h, mass, damping) else "unstable",
            "force_estimate_rmse_N": float(np.linalg.norm(result.summary["force_estimate_rmse"] or [np.nan])),
            "status": result.summary["status"], "failure": result.summary.get("failure", "")}


def plot(rows: list[dict], controllers: list[str], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    colours = {"settled": 0, "decaying": 1, "unstable": 2}
    fig, axes = plt.subplots(1, len(controllers), figsize=(4.2 * len(controllers), 3.6), sharey=True)
    axes = np.atleast_1d(axes)
    for ax, c in zip(axes, controllers):
        grid = np.full((len(ADMITTANCE), len(STIFFNESS)), np.nan)
        for r in rows:
            if r["controller"] == c:
                grid[ADMITTANCE.index((r["mass"], r["damping"])), STIFFNESS.index(r["k_h"])] = colours[r["verdict"]]
        ax.imshow(grid, cmap=matplotlib.colors.ListedColormap(["#4caf50", "#ffc107", "#e53935"]), vmin=0, vmax=2,
                  origin="lower", aspect="auto")
        for r in rows:
            if r["controller"] == c and r["linear"] == "unstable":
                ax.text(STIFFNESS.index(r["k_h"]), ADMITTANCE.index((r["mass"], r["damping"])), "x",
                        ha="center", va="center", fontsize=12)
        ax.set_xticks(range(len(STIFFNESS)), [f"{k:g}" for k in STIFFNESS])
        ax.set_yticks(range(len(ADMITTANCE)), [f"m={m:g}, b={b:g}" for m, b in ADMITTANCE])
        ax.set_xlabel("human stiffness K_h (N/m)")
        ax.set_title(c)
    fig.suptitle("Coupled stability, observer in the loop (green settled, amber decaying, red growing; "
                 "x: linear model unstable)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="results/coupled_stability")
    parser.add_argument("--scenario", default="paper.yaml")
    parser.add_argument("--duration", type=float, default=3.5)
    parser.add_argument("--workers", type=int, default=None)
    parser.add_argument("--controllers", default="ctc,ismc_bsp,ftismc_bsp")
    parser.add_argument("--from-partial", action="store_true",
                        help="only redraw the table and map from DIR/coupled_stability.partial.jsonl")
    args = parser.parse_args(argv)
    controllers = args.controllers.split(",")
    if args.from_partial:
        rows = [json.loads(line) for line in (Path(args.out) / "coupled_stability.partial.jsonl").read_text().splitlines()]
        write_outputs(rows, controllers, Path(args.out))
        return 0
    # The paper's admittance first, every controller at each point: a study stopped early
    # has compared the controllers where it matters most.
    jobs = [(args.scenario, c, k, m, b, args.duration)
            for (m, b), k, c in itertools.product(ADMITTANCE, STIFFNESS, controllers)]
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    partial = out / "coupled_stability.partial.jsonl"
    partial.write_text("")

    def done(i, row):
        print(row, flush=True)
        with partial.open("a") as handle:
            handle.write(json.dumps(row) + "\n")

    rows = run_jobs(one, jobs, workers=args.workers, on_done=done)
    with (out / "coupled_stability.csv").open("w", newline="") as handle:
        writer = csv.DictWriter(handle, list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    write_outputs(rows, controllers, out)
    return 0


def write_outputs(rows: list[dict], controllers: list[str], out: Path) -> None:
    """The table (markdown) and the map (PNG) of finished rows."""
    lines = ["| controller | K_h (N/m) | k_m (kg) | k_b (N s/m) | verdict | speed, second before (mm/s) | "
             "speed, last second (mm/s) | linear model | force RMSE (N) |", "|" + " --- |" * 9]
    lines += [f"| {r['controller']} | {r['k_h']:g} | {r['mass']:g} | {r['damping']:g} | {r['verdict']} | "
              f"{r['speed_before_mm_s']:.3g} | {r['speed_last_mm_s']:.3g} | {r['linear']} | "
              f"{r['force_estimate_rmse_N']:.3g} |" for r in rows]
    (out / "coupled_stability.md").write_text("\n".join(lines) + "\n")
    plot(rows, controllers, out / "coupled_stability.png")
    print("\n".join(lines))


if __name__ == "__main__":
    sys.exit(main())
