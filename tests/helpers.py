"""Shared test helpers: running a built diagram and recomputing quantities from its logs."""

import csv

import numpy as np

from ftismc_drake.station.diagram import build_diagram
from ftismc_drake.runs.simulate import collect_logs, start_simulator
from ftismc_drake.systems.disturbance import eq35


def run_built(scenario, controller, duration):
    """Builds and simulates; returns (built, simulator, logs)."""
    built = build_diagram(scenario, controller)
    sim = start_simulator(scenario, built)
    ctx = sim.get_mutable_context()
    sim.Initialize()
    sim.AdvanceTo(duration)
    return built, sim, collect_logs(built, ctx)


def run_map_cell(scenario_file, cell, settings, duration):
    """A stability-map cell (studies.stability.cell_scenario: the arm at rest, the human model)
    of `scenario_file` with `settings` as its --set-stabilized YAML, simulated for `duration` s."""
    from ftismc_drake.runs.simulate import simulate
    from ftismc_drake.station.scenario import load_scenario
    from ftismc_drake.studies.stability import StudySpec, cell_scenario

    spec = StudySpec(duration=duration, stabilized_overrides=(settings,))
    return simulate(cell_scenario(load_scenario(scenario_file), cell, spec), cell.controller)


def task_errors(built, logs):
    """e = x - x_r and edot = J v - xdot_r at every logged sample (true arm)."""
    kin = built.kinematics
    xdot = np.column_stack([kin.evaluate(np.concatenate([q, v])).xdot for q, v in zip(logs["q"].T, logs["v"].T)])
    return logs["x"] - logs["x_r"], xdot - logs["xdot_r"]


def psi_from_truth(built, logs):
    """Psi = J M^-1 (J^T f_e - F(q)) from the true disturbance (eq 35) and the logged push."""
    plant, kin = built.plant, built.kinematics
    ctx = plant.CreateDefaultContext()
    out = np.zeros_like(logs["f_e"])
    for k in range(logs["t"].size):
        q = logs["q"][:, k]
        plant.SetPositions(ctx, q)
        J = kin.jacobian(q)
        M = plant.CalcMassMatrix(ctx)
        out[:, k] = J @ np.linalg.solve(M, J.T @ logs["f_e"][:, k] - eq35(q[0], q[1]))
    return out


def write_rows(path, fields, rows) -> str:
    """A stability.csv-like table of `rows` with columns `fields` at `path`; returns the path."""
    with path.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fields)
        writer.writeheader()
        writer.writerows(rows)
    return str(path)
