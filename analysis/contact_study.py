"""Stiff contact: the tool pressed onto a table by the person's push, per controller and
environment stiffness (docs/contact.md).

Usage:  python analysis/contact_study.py [--scenario paper_table.yaml] [--stiffness 1e4,1e5]
            [--controllers ctc,ismc_bsp,ftismc_bsp] [--set YAML] [--out results/contact]

Each run is the scenario (a table under the tool, a push down) at one stiffness. Reported: the
run's status, peak contact force and penetration, the first contact's time and the number of
contact onsets after it (bounces: the tool left the table and came back), the contact force's RMS oscillation over
the held push (its standard deviation over the samples in the push's hold window, after 20 ms
smoothing: the controller's per-sample switching is not a bounce), the end effector's speed
RMS over the hold window's last second against the second before (growing: unstable), and the
largest joint torque. Each run is saved in the run store under DIR/runs/<scenario>/ (a rerun
reuses every run whose scenario and code are unchanged, and an interrupted study resumes where it
stopped); the rows are computed from the saved logs into DIR/contact_<scenario>.md, written
atomically.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from ftismc_drake.runs import store
from ftismc_drake.runs.io import atomic_write_text
from ftismc_drake.station.scenario import Scenario, apply_overrides, dump_scenario, load_scenario


def smooth(x: np.ndarray, width: int = 20) -> np.ndarray:
    kernel = np.ones(width) / width
    return np.array([np.convolve(row, kernel, mode="same") for row in np.atleast_2d(x)])


def speed_rms(t: np.ndarray, x: np.ndarray, lo: float, hi: float) -> float:
    xdot = np.gradient(smooth(x), t, axis=1)
    w = (t >= lo) & (t < hi)
    return float(np.sqrt(np.mean(np.sum(xdot[:, w] ** 2, axis=0)))) if w.any() else float("nan")


def cell_scenario(scenario_name: str, stiffness: float, extra: str) -> Scenario:
    s = apply_overrides(load_scenario(scenario_name), "{environment: {table: {stiffness: %g}}}" % stiffness)
    return apply_overrides(s, extra) if extra else s


def row(s: Scenario, controller: str, stiffness: float, saved: store.Saved) -> dict:
    out, logs = saved.summary, saved.log()
    t = logs["t"]
    h = s.human
    hold = (h.t_on + h.ramp, h.t_off - h.ramp)  # the push at its peak
    w = (t >= hold[0]) & (t < hold[1])
    fz = smooth(logs["contact"][2])[0]
    onsets = out.get("contact_onsets", [])
    return {
        "scenario": s.name, "controller": controller, "stiffness": stiffness, "status": out["status"],
        "failure": out.get("failure", ""), "simulated_s": out["simulated_s"], "cpu_s": out["cpu_s"],
        "peak_contact_force_N": out.get("peak_contact_force"), "peak_penetration_mm": 1e3 * out.get("peak_penetration", 0.0),
        "first_contact_s": onsets[0] if onsets else None, "bounces": max(len(onsets) - 1, 0), "onsets": onsets[:10],
        "force_mean_hold_N": float(np.mean(fz[w])) if w.any() else None,
        "force_std_hold_N": float(np.std(fz[w])) if w.any() else None,
        "speed_last_mm_s": 1e3 * speed_rms(t, logs["x"], hold[1] - 1.0, hold[1]),
        "speed_before_mm_s": 1e3 * speed_rms(t, logs["x"], hold[1] - 2.0, hold[1] - 1.0),
        "peak_tau_Nm": float(np.max(np.abs(logs["tau"]))),
        "measured_contact_stiffness": out.get("measured_contact_stiffness"),
    }


COLUMNS = ("controller", "stiffness", "status", "peak_contact_force_N", "peak_penetration_mm", "first_contact_s", "bounces",
           "force_mean_hold_N", "force_std_hold_N", "speed_before_mm_s", "speed_last_mm_s", "peak_tau_Nm",
           "measured_contact_stiffness", "cpu_s")


def table(rows: list[dict]) -> str:
    def cell(v):
        return f"{v:.4g}" if isinstance(v, float) else str(v)

    lines = ["| " + " | ".join(COLUMNS) + " |", "|" + " --- |" * len(COLUMNS)]
    lines += ["| " + " | ".join(cell(r.get(c)) for c in COLUMNS) + " |" for r in rows]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenario", default="paper_table.yaml")
    p.add_argument("--stiffness", default="1e4,1e5")
    p.add_argument("--controllers", default="ctc,ismc_bsp,ftismc_bsp")
    p.add_argument("--set", default="", help="YAML overrides applied after the stiffness")
    p.add_argument("--workers", type=int, default=1, help="parallel simulation processes")
    p.add_argument("--out", type=Path, default=Path("results/contact"))
    a = p.parse_args(argv)
    stem = Path(a.scenario).stem
    cells = [(c, k, cell_scenario(a.scenario, k, a.set))
             for k in [float(v) for v in a.stiffness.split(",")] for c in a.controllers.split(",")]
    runs = [store.Run(dump_scenario(s), c, a.out / "runs" / stem / f"{c}_{k:g}") for c, k, s in cells]
    where = {run.key: f"{c} at {k:g} N/m" for run, (c, k, _s) in zip(runs, cells)}
    saved = store.run_all(runs, workers=a.workers, say=lambda line: print(line, file=sys.stderr, flush=True),
                          label=lambda run: where[run.key])
    text = table([row(s, c, k, one) for (c, k, s), one in zip(cells, saved)])
    atomic_write_text(a.out / f"contact_{stem}.md", text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
