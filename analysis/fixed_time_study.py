"""The fixed-time claim, tested: settling time against initial error, with Theorem 1 and 2 bounds.

Usage:  python analysis/fixed_time_study.py [--n 200] [--duration 2] [--out results/fixed_time]
            [--controllers ftismc_bsp,ismc_bsp] [--workers N]

Initial conditions. For each of `n` initial task-error norms, log-spaced from 1e-3 m up to the
arm's reach (l1 + l2 = 0.6 m, the workspace size), a direction in the task plane is drawn at
random (seeded) and the arm is placed there by Drake's `InverseKinematics`: the end effector at
x(0) = x_r(0) + e0, the configuration nearest the paper's q(0) (the same elbow branch). A draw
is rejected and redrawn when IK fails or the configuration is close to singular (smallest
singular value of J below --min-singular, m/rad; default the scenario's
safety.singularity_margin, the bound the preflight check applies to q0). The initial task velocity is a random
direction with a norm drawn log-uniformly in [1e-3, 1] m/s, mapped to joint rates by J^-1. The
task origin is pinned at the paper's initial end-effector position, so x_d and x_r are the
paper's path whatever q(0) is.

Each run is the paper's scenario with no human force (a_i = 0; the lumped disturbance F(q) stays
on, it is the Psi the layer must reject) for `duration` seconds. Measured per run:
  settling_e: first time after which max_i |e_i| stays within --band (m) to the end;
  settling_s: the same for the sliding surface s(e, edot) of the controller's layer, computed
      from the logged state with the layer's own surface, into --s-band-position (m, eq 23)
      or --s-band-velocity (m/s: s = edot + c e and eq 12). The defaults sit about twice above the floor
      that the 1 kHz sign function leaves in steady state (measured: |e| 7e-5 m, |edot| 0.05 m/s,
      so |s| 2.4e-4 m for eq 23 and 0.055 m/s for the linear surface);
  max_abs_psi, assumption1_holds: Assumption 1 along the run (the theorems assume it);
  max_abs_sigma: max |sigma| over the run (sigma(0) = 0 by construction: the ISMC has no
      reaching phase, so T_r bounds a phase that never starts).
Bounds from the scenario's gains: T_n (BSP, Section 3.4), T_s1 (eq 12_2), T_s2 (eq 23_1), T_r
(eq 22 / 28_5, N = 2); Theorem 1: T_s1 + T_r1 + T_n; Theorem 2: T_s2 + T_r2 + T_n (+ eps(tau),
which the paper does not quantify).

Writes DIR/fixed_time.csv, DIR/bounds.json and DIR/fixed_time.png.
"""

from __future__ import annotations

import argparse
import csv
import sys
import time
from pathlib import Path

import numpy as np

from ftismc_drake.arms.plant import make_model_plant
from ftismc_drake.station.diagram import task_selection
from ftismc_drake.systems.controllers.surfaces import make_surface
from ftismc_drake.systems.controllers import LAYERS, split_name
from ftismc_drake.runs.io import atomic_write_text, save_figure, write_json
from ftismc_drake.runs.metrics import settling_time
from ftismc_drake.runs.parallel import run_jobs
from ftismc_drake.station.scenario import Scenario, dump_scenario, load_scenario
from ftismc_drake.systems.task_space import TaskKinematics
from ftismc_drake.util.formatting import csv_text, first_line
# The starts, the study scenario and the bounds are `ftismc reaching`'s (studies/reaching.py).
from ftismc_drake.studies.reaching import bounds_of, initial_conditions, study_scenario


def run_one(scenario_yaml: str, controller: str, q0: list[float], v0: list[float], band: float,
            s_bands: dict[str, float]) -> dict:
    """One closed-loop run from (q0, v0); returns the settling times (worker job)."""
    from pydrake.common.yaml import yaml_load_typed

    from ftismc_drake.runs.simulate import simulate

    scenario = yaml_load_typed(schema=Scenario, data=scenario_yaml)
    scenario.arm.q0, scenario.arm.v0 = list(q0), list(v0)
    row = {"controller": controller}
    try:
        result = simulate(scenario, controller)
    except Exception as err:  # a run that fails is reported, not hidden
        row.update(failed=f"{type(err).__name__}: {first_line(err)}")
        return row
    logs = result.logs
    plant = make_model_plant(scenario.arm.model)
    kin = TaskKinematics(plant, task_selection(scenario, plant))
    xdot = np.column_stack([kin.jacobian(q) @ v for q, v in zip(logs["q"].T, logs["v"].T)])
    e, edot = logs["x"] - logs["x_r"], xdot - logs["xdot_r"]
    layer, _ = split_name(controller)
    kind = LAYERS[layer]
    s = make_surface(kind, scenario.gains.surface).value(e, edot)
    s_band = s_bands[kind]
    finite = bool(np.all(np.isfinite(e)))
    failure = result.summary.get("failure") or ("" if finite else "non-finite state")
    row.update(
        failed=failure,
        e0_norm=float(np.linalg.norm(e[:, 0])), edot0_norm=float(np.linalg.norm(edot[:, 0])),
        settling_e=settling_time(logs["t"], e, band) if not failure else None,
        settling_s=settling_time(logs["t"], s, s_band) if not failure else None,
        s_band=s_band,
        max_abs_sigma=float(np.max(np.abs(logs["sigma"]))),
        max_abs_psi=max(result.summary["max_abs_psi"], default=None),
        assumption1_holds=result.summary["assumption1_holds"],
        final_abs_e=float(np.max(np.abs(e[:, -1]))),
        max_abs_tau=float(np.max(np.abs(logs["tau"]))),
    )
    return row


COLUMNS = ("ic", "controller", "target_norm", "e0_norm", "edot0_norm", "settling_e", "settling_s",
           "s_band", "max_abs_sigma", "max_abs_psi", "assumption1_holds", "final_abs_e", "max_abs_tau", "failed")


def plot(rows: list[dict], bounds: dict, controllers: list[str], band: float, duration: float):
    """Settling time of e (left) and of s (right) against |e(0)|, with the theorems' bounds.
    Filled markers: Assumption 1 held along the run; open markers: it failed (the theorems do
    not apply); crosses at the run length: not settled by the end."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(13, 5.5), sharey=True)
    for ax, key, title in ((axes[0], "settling_e", f"tracking error: max$_i$ |e$_i$| <= {band:g} m"),
                           (axes[1], "settling_s", "sliding surface s into its band")):
        for k, name in enumerate(controllers):
            ok = [r for r in rows if r["controller"] == name and not r["failed"]]
            for holds, face, tag in ((True, f"C{k}", "A1 holds"), (False, "none", "A1 fails")):
                group = [r for r in ok if bool(r["assumption1_holds"]) == holds]
                settled = [r for r in group if r[key] is not None]
                if settled:
                    ax.semilogx([r["e0_norm"] for r in settled], [r[key] for r in settled], "o",
                                mfc=face, mec=f"C{k}", ms=4, alpha=0.75,
                                label=f"{name}, {tag} ({len(settled)})")
                late = [r["e0_norm"] for r in group if r[key] is None]
                if late:
                    ax.semilogx(late, [duration] * len(late), "x", color=f"C{k}", ms=6,
                                alpha=1.0 if holds else 0.5,
                                label=f"{name}, {tag}: not settled in {duration:g} s ({len(late)})")
        styles = (("T_n", "C2", ":"), ("theorem1", "C3", "--"), ("theorem2", "k", "-"))
        for label, color, style in styles:
            ax.axhline(bounds[label], color=color, ls=style, lw=1.2,
                       label=f"{label.replace('theorem', 'Theorem ')} bound = {bounds[label]:.3f} s")
        ax.set_xlabel("initial task error norm $|e(0)|$ [m]")
        ax.set_title(title)
        ax.set_yscale("log")
        ax.set_ylim(top=duration * 1.3)
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=6.5, loc="upper left")
    axes[0].set_ylabel("settling time [s]")
    fig.suptitle("Fixed-time claim: settling time against initial error (no human force, F(q) on)")
    fig.tight_layout()
    return fig


def summarize(rows: list[dict], controllers: list[str], bounds: dict) -> dict:
    """Per controller: failures, Assumption 1, and settling statistics against the bounds,
    over all runs and over the runs in which Assumption 1 held."""
    out = {}
    for name in controllers:
        mine = [r for r in rows if r["controller"] == name]
        ok = [r for r in mine if not r["failed"]]
        entry = {"runs": len(mine), "failed": len(mine) - len(ok),
                 "assumption1_fails": sum(not r["assumption1_holds"] for r in ok),
                 "max_abs_sigma": max((r["max_abs_sigma"] for r in ok), default=None)}
        for subset, group in (("all", ok), ("assumption1", [r for r in ok if r["assumption1_holds"]])):
            for key in ("settling_e", "settling_s"):
                values = [r[key] for r in group]
                settled = [v for v in values if v is not None]
                entry[f"{key}_{subset}"] = {
                    "runs": len(values), "settled": len(settled),
                    "not_settled": len(values) - len(settled),
                    "max": max(settled) if settled else None,
                    "median": float(np.median(settled)) if settled else None,
                    "within_theorem2": int(sum(v <= bounds["theorem2"] for v in settled)),
                    "within_T_n": int(sum(v <= bounds["T_n"] for v in settled)),
                    "max_over_theorem2": max(settled) / bounds["theorem2"] if settled else None,
                }
        out[name] = entry
    return out


def read_csv(path: Path) -> list[dict]:
    """fixed_time.csv back as rows with numbers, None for empty cells and booleans."""
    rows = []
    with open(path, newline="") as f:
        for raw in csv.DictReader(f):
            row = {}
            for key, value in raw.items():
                if key in ("controller", "failed"):
                    row[key] = value
                elif key == "assumption1_holds":
                    row[key] = value.lower() == "true"
                else:
                    row[key] = float(value) if value != "" else None
            rows.append(row)
    return rows


def replot(out: Path) -> int:
    import json

    summary = json.loads((out / "bounds.json").read_text())
    rows = read_csv(out / "fixed_time.csv")
    controllers = list(summary["controllers"])
    save_figure(out / "fixed_time.png",
                plot(rows, summary["bounds"], controllers, summary["band_m"], summary["duration_s"]))
    print(f"redrew {out / 'fixed_time.png'}")
    return 0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenario", default=None)
    p.add_argument("--n", type=int, default=200, help="initial conditions")
    p.add_argument("--duration", type=float, default=2.0, help="simulated seconds per run")
    p.add_argument("--band", type=float, default=2e-4, help="settling band of e, m")
    p.add_argument("--s-band-position", type=float, default=5e-4,
                   help="settling band of the eq 23 surface s (units of e), m")
    p.add_argument("--s-band-velocity", type=float, default=0.1,
                   help="settling band of the linear and eq 12 surfaces (units of edot), m/s")
    p.add_argument("--min-singular", type=float, default=None,
                   help="smallest singular value of J(q0) accepted, m/rad "
                        "(default: safety.singularity_margin)")
    p.add_argument("--controllers", default="ftismc_bsp,ismc_bsp")
    p.add_argument("--workers", type=int, default=None)
    p.add_argument("--out", default="results/fixed_time")
    p.add_argument("--replot", action="store_true",
                   help="redraw fixed_time.png from the saved CSV and bounds.json, no runs")
    args = p.parse_args(argv)
    start = time.perf_counter()
    if args.replot:
        return replot(Path(args.out))
    scenario = study_scenario(load_scenario(args.scenario), args.duration)
    controllers = [c.strip() for c in args.controllers.split(",") if c.strip()]
    for name in controllers:
        if split_name(name)[0] is None:
            raise SystemExit(f"{name} has no sliding-mode layer; give ISMC controllers only")
    min_singular = scenario.safety.singularity_margin if args.min_singular is None else args.min_singular
    ics = initial_conditions(scenario, args.n, min_singular)
    print(f"{len(ics)} initial conditions in {time.perf_counter() - start:.1f} s; "
          f"{len(ics) * len(controllers)} runs of {args.duration:g} s", flush=True)
    text = dump_scenario(scenario)
    s_bands = {"nonsingular": args.s_band_position, "linear": args.s_band_velocity,
               "fixed_time": args.s_band_velocity}
    jobs = [(text, name, ic["q0"], ic["v0"], args.band, s_bands) for ic in ics for name in controllers]
    done = [0]

    def on_done(i: int, row: dict) -> None:
        done[0] += 1
        if done[0] % 20 == 0 or done[0] == len(jobs):
            print(f"[{done[0]}/{len(jobs)}] elapsed {time.perf_counter() - start:.0f} s", flush=True)

    results = run_jobs(run_one, jobs, workers=args.workers, on_done=on_done)
    rows = []
    for i, row in enumerate(results):
        ic = ics[i // len(controllers)]
        rows.append(dict(row, ic=i // len(controllers), target_norm=ic["target_norm"]))
    out = Path(args.out)
    bounds = bounds_of(scenario)
    atomic_write_text(out / "fixed_time.csv", csv_text(COLUMNS, rows, float_spec=None))
    summary = {"bounds": bounds, "band_m": args.band, "s_bands": s_bands,
               "duration_s": args.duration, "initial_conditions": len(ics),
               "controllers": summarize(rows, controllers, bounds)}
    summary["wall_s"] = round(time.perf_counter() - start, 1)
    write_json(out / "bounds.json", summary)
    save_figure(out / "fixed_time.png", plot(rows, bounds, controllers, args.band, args.duration))
    print(f"bounds: {', '.join(f'{k} {v:.3f} s' for k, v in bounds.items())}")
    for name, entry in summary["controllers"].items():
        print(f"{name}: {entry['failed']} failed, Assumption 1 fails in {entry['assumption1_fails']}, "
              f"max |sigma| {entry['max_abs_sigma']:.3g}")
        for key in ("settling_e_all", "settling_e_assumption1", "settling_s_all", "settling_s_assumption1"):
            v = entry[key]
            print(f"  {key}: settled {v['settled']}/{v['runs']}, max {v['max']}, median {v['median']}, "
                  f"within Theorem 2 {v['within_theorem2']}, within T_n {v['within_T_n']}")
    print(f"wrote {out} in {summary['wall_s']} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
