"""How Table 1 and its ranking depend on the parameters the paper leaves open.

Usage:  python analysis/sensitivity.py [--out results/sensitivity] [--baseline results/paper]
            [--duration T] [--workers N]

One parameter is changed at a time from the paper's scenario (paper.yaml):
  a_i        human-force amplitudes a_1/a_2 (eq 36; baseline 5/5 N): 0/0, 2.5/2.5 N, and pushes
             in other directions, -10/-10 and 10/-10 N; larger pushes towards +x2 take the reference out of the
             workspace (the preflight check rejects them), so they are not in the grid;
  rho        switching gain of Assumption 1: 20 (below the measured max |Psi| = 34.6 m/s^2,
             so Assumption 1 fails) and 80 m/s^2 (baseline 40);
  ctc gains  kp, kd of CTC (and of ISMC+CTC's nominal): 100/20 (10 rad/s) and 1600/80 (40 rad/s),
             baseline 400/40 (20 rad/s), all critically damped;
  switching  the sign function of eq 17 (baseline), a saturation boundary layer (phi 0.01),
             super-twisting;
  window     the RMSE window starts at 0, 0.5, 1, 2, 5 s (no new runs: the baseline's logs).
Only the controllers a parameter acts on are rerun (a_i: all six; rho and switching: the four
ISMC controllers; CTC gains: ctc and ismc_ctc); the others keep the baseline's numbers, which
are the same by construction. Each run is saved in the run store like `ftismc reproduce` saves it
(resumable, keyed by scenario, controller and code), and the baseline is taken from --baseline
when its saved runs match.

Writes DIR/sensitivity.csv (one row per variant and controller), DIR/sensitivity_claims.csv
(one row per variant, ranking claim, metric and axis), DIR/sensitivity_rmse.png and
DIR/sensitivity_claims.png.
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ftismc_drake.systems.controllers import TABLE1_CONTROLLERS
from ftismc_drake.runs.io import atomic_write_text, save_figure
from ftismc_drake.runs.metrics import rmse_after
from ftismc_drake.runs.store import STATUS_REJECTED, Run, run_all
from ftismc_drake.studies.reproduce import (
    RANKING_CLAIMS, RANKING_METRICS, claim_verdicts, ranking, table1_runs, table_rows,
)
from ftismc_drake.station.scenario import Scenario, apply_overrides, dump_scenario, load_scenario
from ftismc_drake.util.formatting import csv_text

ISMC = ("ismc_pid", "ismc_ctc", "ismc_bsp", "ftismc_bsp")


@dataclass(frozen=True)
class Variant:
    """One change from the baseline: the parameter, its value as shown, the YAML override and
    the controllers it acts on."""

    parameter: str
    value: str
    override: str
    controllers: tuple[str, ...]

    @property
    def key(self) -> str:
        return f"{self.parameter}={self.value}".replace(" ", "_").replace("/", "-")


VARIANTS = (
    Variant("a_i", "0/0 N", "human: {amplitudes: [0.0, 0.0]}", TABLE1_CONTROLLERS),
    Variant("a_i", "2.5/2.5 N", "human: {amplitudes: [2.5, 2.5]}", TABLE1_CONTROLLERS),
    Variant("a_i", "-10/-10 N", "human: {amplitudes: [-10.0, -10.0]}", TABLE1_CONTROLLERS),
    Variant("a_i", "10/-10 N", "human: {amplitudes: [10.0, -10.0]}", TABLE1_CONTROLLERS),
    Variant("rho", "20", "gains: {switching: {rho: 20.0}}", ISMC),
    Variant("rho", "80", "gains: {switching: {rho: 80.0}}", ISMC),
    Variant("ctc gains", "100/20", "gains: {ctc: {kp: 100.0, kd: 20.0}}", ("ctc", "ismc_ctc")),
    Variant("ctc gains", "1600/80", "gains: {ctc: {kp: 1600.0, kd: 80.0}}", ("ctc", "ismc_ctc")),
    Variant("switching", "saturation", "gains: {switching: {kind: saturation}}", ISMC),
    Variant("switching", "super_twisting", "gains: {switching: {kind: super_twisting}}", ISMC),
)
BASELINE_LABELS = {"a_i": "5/5 N", "rho": "40", "ctc gains": "400/40", "switching": "sign"}
WINDOWS = (0.0, 0.5, 1.0, 2.0, 5.0)


def plan(base: Scenario, out: Path, baseline_dir: Path) -> dict[str, list[Run]]:
    """The store's runs of every variant (the baseline's also found under --baseline)."""
    runs = {"baseline": table1_runs(dump_scenario(base), out / "baseline", also=(baseline_dir,))}
    for v in VARIANTS:
        text = dump_scenario(apply_overrides(base, v.override, source=f"variant {v.key}"))
        runs[v.key] = table1_runs(text, out / v.key, v.controllers)
    return runs


def window_summaries(logs: dict[str, dict[str, np.ndarray]], t0: float) -> dict[str, dict]:
    return {name: {"rmse_window": [float(v) for v in rmse_after(run["t"], run["x"] - run["x_r"], t0)]}
            for name, run in logs.items()}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenario", default=None)
    p.add_argument("--out", default="results/sensitivity")
    p.add_argument("--baseline", default="results/paper",
                   help="folder of a `ftismc reproduce` run to take the baseline runs from")
    p.add_argument("--duration", type=float, default=None,
                   help="simulated seconds (default: the scenario's 30 s)")
    p.add_argument("--workers", type=int, default=None)
    args = p.parse_args(argv)
    start = time.perf_counter()
    base = load_scenario(args.scenario, duration=args.duration)
    out, baseline_dir = Path(args.out), Path(args.baseline)
    runs = plan(base, out, baseline_dir)
    variant_of = {run.key: key for key, mine in runs.items() for run in mine}
    saved = iter(run_all([r for mine in runs.values() for r in mine], workers=args.workers, keep_going=True,
                         say=lambda line: print(line, flush=True), label=lambda r: f"{variant_of[r.key]} {r.controller}"))
    found = {key: {run.controller: next(saved) for run in mine} for key, mine in runs.items()}
    summaries = {key: {name: s.summary for name, s in mine.items()} for key, mine in found.items()}

    # A variant's table: its own runs, and the baseline's for the controllers it does not touch.
    tables = {"baseline": summaries["baseline"]}
    for v in VARIANTS:
        tables[v.key] = {n: summaries[v.key].get(n, summaries["baseline"][n]) for n in TABLE1_CONTROLLERS}
    labels = {"baseline": ("baseline", "paper.yaml")} | {v.key: (v.parameter, v.value) for v in VARIANTS}

    rows, claims = [], []
    for key, table in tables.items():
        parameter, value = labels[key]
        ok = {n: s for n, s in table.items() if s.get("status") != STATUS_REJECTED}
        for row in table_rows(ok):
            rows.append({"variant": key, "parameter": parameter, "value": value, **row, "failure": ""})
        for n, s in table.items():
            if n not in ok:
                rows.append({"variant": key, "parameter": parameter, "value": value, "controller": n,
                             "status": "rejected", "failure": s["failure"]})
        complete = len(ok) == len(TABLE1_CONTROLLERS)
        for verdict in claim_verdicts(ranking(ok, RANKING_METRICS)):
            claims.append({"variant": key, "parameter": parameter, "value": value,
                           "complete": complete, **verdict, "failing": "; ".join(verdict["failing"])})
    logs = {n: found["baseline"][n].log() for n in TABLE1_CONTROLLERS}
    for t0 in WINDOWS:
        key = f"window={t0:g}s"
        for verdict in claim_verdicts(ranking(window_summaries(logs, t0), ("rmse_window",))):
            claims.append({"variant": key, "parameter": "window", "value": f"from {t0:g} s",
                           "complete": True, **verdict, "failing": "; ".join(verdict["failing"])})
        for name, s in window_summaries(logs, t0).items():
            rows.append({"variant": key, "parameter": "window", "value": f"from {t0:g} s",
                         "controller": name, "rmse_x1": s["rmse_window"][0],
                         "rmse_x2": s["rmse_window"][1], "status": "ok", "failure": ""})

    columns = ("variant", "parameter", "value", "controller", "rmse_x1", "rmse_x2",
               "rmse_after_1s_x1", "rmse_after_1s_x2", "settling_time", "max_abs_tau",
               "max_abs_psi", "rho", "assumption1_holds", "status", "failure")
    atomic_write_text(out / "sensitivity.csv", csv_text(columns, rows))
    atomic_write_text(out / "sensitivity_claims.csv", csv_text(
        ("variant", "parameter", "value", "claim", "metric", "axis", "holds", "complete", "failing"), claims))
    save_figure(out / "sensitivity_rmse.png", rmse_figure(rows))
    save_figure(out / "sensitivity_claims.png", claims_figure(claims))
    robust = robustness(claims)
    for claim, (held, total) in robust.items():
        print(f"{claim}: holds in {held} of {total} variant checks")
    print(f"wrote {out} in {time.perf_counter() - start:.0f} s")
    return 0


def robustness(claims: list[dict]) -> dict[str, tuple[int, int]]:
    """Per claim: in how many (variant, metric, axis) checks it holds, over all checks."""
    out: dict[str, tuple[int, int]] = {}
    for c in claims:
        held, total = out.get(c["claim"], (0, 0))
        out[c["claim"]] = (held + bool(c["holds"]), total + 1)
    return out


def rmse_figure(rows: list[dict]):
    """RMSE after 1 s (window panel: RMSE from the window start) per controller and variant,
    one column per parameter, one row per task axis; the baseline is the first point."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    parameters = ["a_i", "rho", "ctc gains", "switching", "window"]
    fig, axes = plt.subplots(2, len(parameters), figsize=(4.2 * len(parameters), 7.5), sharey="row")
    base = {r["controller"]: r for r in rows if r["variant"] == "baseline"}
    for col, parameter in enumerate(parameters):
        mine = [r for r in rows if r["parameter"] == parameter and r.get("status") != "rejected"]
        values = list(dict.fromkeys(r["value"] for r in mine))
        if parameter != "window":
            values = [BASELINE_LABELS[parameter]] + values
        for axis in (1, 2):
            ax = axes[axis - 1, col]
            key = f"rmse_x{axis}" if parameter == "window" else f"rmse_after_1s_x{axis}"
            for k, name in enumerate(TABLE1_CONTROLLERS):
                ys = []
                for value in values:
                    if parameter != "window" and value == BASELINE_LABELS[parameter]:
                        row = base.get(name)
                    else:
                        row = next((r for r in mine if r["value"] == value and r["controller"] == name), None)
                    ys.append(np.nan if row is None or row.get(key) is None else row[key])
                ax.semilogy(range(len(values)), ys, f"C{k}o-", ms=4, lw=1, label=name)
            ax.set_xticks(range(len(values)))
            ax.set_xticklabels(values, rotation=30, fontsize=8)
            ax.grid(alpha=0.3, which="both")
            if col == 0:
                what = "RMSE after 1 s" if parameter != "window" else "RMSE"
                ax.set_ylabel(f"{what}, axis x{axis} [m]")
            if axis == 1:
                ax.set_title(parameter + (" (first point: baseline)" if parameter != "window" else
                                          " (RMSE from t0)"), fontsize=10)
    axes[0, 0].legend(fontsize=7)
    fig.suptitle("Sensitivity of Table 1 to the open parameters (one change at a time)")
    fig.tight_layout()
    return fig


def claims_figure(claims: list[dict]):
    """Which ranking claim holds (green) or fails (red) in which variant, per metric and axis."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap

    variants = list(dict.fromkeys(c["variant"] for c in claims))
    checks = list(dict.fromkeys((c["claim"], c["metric"], c["axis"]) for c in claims
                                if c["metric"] != "rmse_window"))
    window_checks = [(claim, "rmse_window", axis) for claim, _ in RANKING_CLAIMS for axis in (1, 2)]
    grid = np.full((len(checks) + len(window_checks), len(variants)), np.nan)
    index = {c: i for i, c in enumerate(checks + window_checks)}
    for c in claims:
        key = (c["claim"], c["metric"], c["axis"])
        if key in index:
            grid[index[key], variants.index(c["variant"])] = 1.0 if c["holds"] else 0.0
    fig, ax = plt.subplots(figsize=(1.0 + 0.55 * len(variants), 0.8 + 0.3 * grid.shape[0]))
    ax.imshow(np.ma.masked_invalid(grid), cmap=ListedColormap(["#d9534f", "#5cb85c"]), vmin=0, vmax=1,
              aspect="auto")
    ax.set_xticks(range(len(variants)))
    ax.set_xticklabels(variants, rotation=60, ha="right", fontsize=8)
    ax.set_yticks(range(grid.shape[0]))
    ax.set_yticklabels([f"{c} | {m} | x{a}" for c, m, a in checks + window_checks], fontsize=7)
    ax.set_title("Ranking claims per variant: green holds, red fails, blank not applicable")
    fig.tight_layout()
    return fig


if __name__ == "__main__":
    sys.exit(main())
