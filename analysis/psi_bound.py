"""The bound rho of Assumption 1 derived from eq 6: Psi = J M^-1 (J^T f_e - F(q)).

Usage:  python analysis/psi_bound.py [--scenario paper.yaml] [--out results/psi_bound]

With the model exact, Psi depends only on q and f_e, not on the controller or the sample rate
(runs/uncertainty.py). Two bounds are computed from the scenario's parameters:
  path: along the reference path x_r(t) = x_d(t) + xi(t) that the controller is asked to follow
      (the preflight's admittance offset xi under the scripted push of eq 36), each point's
      configuration by inverse kinematics carried along from arm.q0, f_e(t) of eq 36;
  workspace: max over a grid of configurations (the arm's elbow branch of q0, sigma_min(J) >=
      safety.singularity_margin) of |J M^-1 F(q)| + |Xi| |f_e|_max per axis: what a start
      anywhere in that workspace can meet (the fixed-time study's starts).
Writes DIR/psi_bound.json and DIR/psi_bound.png (Psi along the path, per axis, against rho).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from ftismc_drake.arms.plant import make_model_plant
from ftismc_drake.runs.io import save_figure, write_json
from ftismc_drake.station import preflight
from ftismc_drake.station.diagram import task_selection
from ftismc_drake.station.scenario import Scenario, load_scenario
from ftismc_drake.systems.disturbance import LumpedDisturbance
from ftismc_drake.systems.human_force import push_profile
from ftismc_drake.systems.task_space import TaskKinematics, smallest_singular_value


def psi_at(plant, kin: TaskKinematics, dist: LumpedDisturbance, q: np.ndarray, f_e: np.ndarray) -> np.ndarray:
    """eq 6: J M^-1 (J^T f_e + tau_dist(q)), tau_dist = -F(q) as the disturbance applies it."""
    ctx = plant.CreateDefaultContext()
    plant.SetPositions(ctx, q)
    J = kin.jacobian(q)
    M = plant.CalcMassMatrix(ctx)
    return J @ np.linalg.solve(M, J.T @ f_e + dist.evaluate(q))


def path_bound(scenario: Scenario, dt: float = 0.01) -> dict:
    plant = make_model_plant(scenario.arm.model)
    kin = TaskKinematics(plant, task_selection(scenario, plant))
    d = scenario.disturbance
    dist = LumpedDisturbance(plant.num_velocities(), d.joints, d.scale)
    times = np.arange(0.0, scenario.duration + 0.5 * dt, dt)
    xi, _ = preflight.admittance_offset(scenario, times)
    x_r = preflight.desired_path(scenario, times) + xi
    h = scenario.human
    lower, upper = (np.nan_to_num(plant.GetPositionLowerLimits(), neginf=-np.inf),
                    np.nan_to_num(plant.GetPositionUpperLimits(), posinf=np.inf))
    q = np.asarray(scenario.arm.q0, dtype=float)
    psi = np.empty((scenario.task_dim, times.size))
    for k, t in enumerate(times):
        q, residual = preflight.solve_ik(kin, x_r[:, k], q, lower, upper)
        if residual > 1e-6:
            raise RuntimeError(f"reference point at t = {t:g} s not reached by IK ({residual:.3g} m)")
        f_e = np.asarray(h.amplitudes) * push_profile(float(t), h.t_on, h.t_off, h.ramp)
        psi[:, k] = psi_at(plant, kin, dist, q, f_e)
    return {"times": times, "psi": psi}


def workspace_bound(scenario: Scenario, n_grid: int = 241) -> np.ndarray:
    plant = make_model_plant(scenario.arm.model)
    kin = TaskKinematics(plant, task_selection(scenario, plant))
    d = scenario.disturbance
    dist = LumpedDisturbance(plant.num_velocities(), d.joints, d.scale)
    f_max = 2.0 * np.abs(np.asarray(scenario.human.amplitudes, dtype=float))  # eq 36 peaks at 2a
    q0 = np.asarray(scenario.arm.q0, dtype=float)
    best = np.zeros(scenario.task_dim)
    ctx = plant.CreateDefaultContext()
    elbow = np.sign(q0[1]) if q0.size == 2 else 1.0
    for q1 in np.linspace(-np.pi, np.pi, n_grid):
        for q2 in elbow * np.linspace(1e-3, np.pi, n_grid // 2):
            q = np.array([q1, q2])
            J = kin.jacobian(q)
            if smallest_singular_value(J) < scenario.safety.singularity_margin:
                continue
            plant.SetPositions(ctx, q)
            Minv = np.linalg.inv(plant.CalcMassMatrix(ctx))
            Xi = J @ Minv @ J.T
            best = np.maximum(best, np.abs(J @ Minv @ dist.evaluate(q)) + np.abs(Xi) @ f_max)
    return best


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenario", default=None)
    p.add_argument("--out", default="results/psi_bound")
    args = p.parse_args(argv)
    start = time.perf_counter()
    scenario = load_scenario(args.scenario)
    path = path_bound(scenario)
    peak = np.max(np.abs(path["psi"]), axis=1)
    at = path["times"][np.argmax(np.abs(path["psi"]), axis=1)]
    ws = workspace_bound(scenario) if scenario.arm.model == "two_link.sdf" else None
    rho = scenario.gains.switching.rho
    out = Path(args.out)
    summary = {"path_max_abs_psi": peak.tolist(), "path_peak_time_s": at.tolist(),
               "workspace_max_abs_psi": None if ws is None else ws.tolist(), "rho": rho,
               "wall_s": round(time.perf_counter() - start, 1)}
    write_json(out / "psi_bound.json", summary)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 4))
    for i in range(path["psi"].shape[0]):
        ax.plot(path["times"], path["psi"][i], label=f"Psi_{i + 1} on the reference path (max |.| {peak[i]:.1f})")
    ax.axhline(rho, color="k", ls="--", label=f"rho = {rho:g}")
    ax.axhline(-rho, color="k", ls="--")
    if ws is not None:
        ax.axhline(max(ws), color="C3", ls=":", label=f"workspace bound {max(ws):.1f}")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("Psi [m/s$^2$]")
    ax.set_title("eq 6: Psi = J M$^{-1}$ (J$^T$ f$_e$ - F(q)) along the reference path")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    save_figure(out / "psi_bound.png", fig)
    print(summary)
    return 0


if __name__ == "__main__":
    sys.exit(main())
