"""How well a run renders the admittance and how well it knew the human's force.

The admittance filter (eq 10) turns the force it reads into the reference x_r; the human
feels the end effector x. Two gaps matter: the force the robot read against the true one
(sensing), and x against the response the ideal admittance would give to the TRUE force,
x_ideal = x_d + xi_true with k_m xi'' + k_b xi' + k_k xi = f_true (compliance).

Touching an environment (a table), the tool feels the table's force too, and the admittance
ought to render it as it renders the human's: x_total = x_d + xi with eq 10 driven by the true
human force plus the environment's force on the tool (compliance_rmse_total). Off contact the
two are the same; eq 10 on the human's force alone would go through the table.
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LinearSystem, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from ftismc_drake.runs.metrics import rmse
from ftismc_drake.systems.admittance import admittance_matrices

# Accuracy of the integration of eq 10 on the logged force (relative, Drake's RK3).
IDEAL_ACCURACY = 1e-9


def ideal_admittance_offset(t: np.ndarray, force: np.ndarray, mass, damping, stiffness) -> np.ndarray:
    """xi_true at the samples t (uniform or not): eq 10 from rest, driven by `force` (d x k)
    linear between samples, integrated by Drake's Simulator (error-controlled RK3)."""
    d, k = force.shape
    if k < 2:
        return np.zeros((d, k))
    A, B, C, D = admittance_matrices(mass, damping, stiffness)
    builder = DiagramBuilder()
    source = builder.AddSystem(TrajectorySource(PiecewisePolynomial.FirstOrderHold(t, force)))
    filt = builder.AddSystem(LinearSystem(A, B, C[:d], D[:d]))
    builder.Connect(source.get_output_port(), filt.get_input_port())
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    context.SetTime(float(t[0]))
    simulator.get_mutable_integrator().set_target_accuracy(IDEAL_ACCURACY)
    simulator.get_mutable_integrator().set_maximum_step_size(float(np.min(np.diff(t))))
    simulator.Initialize()
    out = np.empty((d, k))
    filt_context = filt.GetMyContextFromRoot(context)
    for j, tj in enumerate(t):
        simulator.AdvanceTo(float(tj))
        out[:, j] = filt.get_output_port().Eval(filt_context)
    return out


def contact_mask(force: np.ndarray) -> np.ndarray:
    """The samples in which the human touches the arm: a nonzero true force."""
    return np.any(force != 0.0, axis=0)


def estimate_delay(t: np.ndarray, truth: np.ndarray, estimate: np.ndarray, max_lag: float = 0.5) -> list[float | None]:
    """Per axis, the lag (s, >= 0: the estimate trails) at which the estimate correlates best
    with the truth (Pearson correlation of the overlapping samples, lags up to max_lag);
    None for an axis on which either signal is constant."""
    if t.size < 3:
        return [None] * truth.shape[0]
    h = float(np.median(np.diff(t)))
    lags = range(0, min(int(round(max_lag / h)), t.size - 3) + 1)
    delays = []
    for a, b in zip(truth, estimate):
        if np.ptp(a) == 0.0 or np.ptp(b) == 0.0:
            delays.append(None)
            continue
        with np.errstate(invalid="ignore", divide="ignore"):  # a constant overlap: NaN, skipped
            corr = [np.corrcoef(a[: a.size - lag], b[lag:])[0, 1] for lag in lags]
        delays.append(round(int(np.nanargmax(corr)) * h, 9))
    return delays


def force_scores(t: np.ndarray, truth: np.ndarray, read: np.ndarray) -> dict:
    """force_estimate_rmse (per axis, N) and force_estimate_delay_s over the contact samples;
    None when the human never touches the arm."""
    mask = contact_mask(truth)
    if not np.any(mask):
        return {"force_estimate_rmse": None, "force_estimate_delay_s": None, "contact_s": 0.0}
    # The contact window from its first to its last sample, so the delay sees the whole push.
    first, last = np.flatnonzero(mask)[[0, -1]]
    window = slice(first, last + 1)
    err = read[:, window] - truth[:, window]
    return {
        "force_estimate_rmse": [float(v) for v in rmse(err)],
        "force_estimate_delay_s": estimate_delay(t[window], truth[:, window], read[:, window]),
        "contact_s": float(t[last] - t[first]),
    }


def compliance_scores(t: np.ndarray, x: np.ndarray, x_r: np.ndarray, x_d: np.ndarray, truth: np.ndarray,
                      mass, damping, stiffness, window_start: float, environment: np.ndarray | None = None) -> dict:
    """compliance_rmse: RMSE of x - x_ideal per axis from window_start (m);
    reference_compliance_rmse: the same for x_r (what the sensing alone cost);
    compliance_rmse_contact: x - x_ideal over the contact samples;
    with `environment` (the environment's force on the tool in task coordinates, N, d x k),
    compliance_rmse_total: x - x_total from window_start, eq 10 on truth + environment."""
    x_ideal = x_d + ideal_admittance_offset(t, truth, mass, damping, stiffness)
    after = t >= window_start
    contact = contact_mask(truth)
    floats = lambda e: [None if np.isnan(v) else float(v) for v in rmse(e)]  # noqa: E731
    out = {
        "compliance_rmse": floats((x - x_ideal)[:, after]),
        "reference_compliance_rmse": floats((x_r - x_ideal)[:, after]),
        "compliance_rmse_contact": floats((x - x_ideal)[:, contact]) if np.any(contact) else None,
    }
    if environment is not None:
        x_total = x_d + ideal_admittance_offset(t, truth + environment, mass, damping, stiffness)
        out["compliance_rmse_total"] = floats((x - x_total)[:, after])
    return out
