"""The lumped uncertainty Psi of eq 5-6, measured along a run, for checking Assumption 1.

eq 5 reads xddot = Xi u + Gamma + Psi, where u is the task force the arm receives. In
continuous mode that is the controller's u(t). In discrete mode the arm receives the held
torque tau_k = J(q_k)^T u_k (plus a null-space posture torque on redundant arms) over the
sample, and at q(t) != q_k no task force u gives Xi(q(t)) u = J M^-1 tau_k. So Psi is measured
from the applied joint torque:

    Psi(t) = xddot(t) - J M^-1 tau(t) - Gamma,

xddot = J vdot + Jdot v from the *simulated* arm (vdot is its logged generalized acceleration:
its own forward dynamics under tau, the true disturbance and the true human force), and J, M,
Jdot v, Gamma from the controller's model at the logged q(t), in the model's task coordinates.
With no model mismatch this is eq 6 exactly, Psi = J M^-1 (J^T f_e - F(q)) = Mx^-1 (-F_x + f_e),
whatever the sample rate. With mismatch it adds (J M^-1)_true tau - (J M^-1)_model tau and the
difference of the true and model Gamma: the model errors as eq 5 defines them, for the torque
actually applied. The null-space part of tau has no task effect in the model
(J M^-1 (I - J^T Jbar^T) = 0), so it enters only through model errors, as it should.

tau is the commanded torque (`tau_cmd` when arm.torque_limit clips it, else `tau`): clipping is
something the layer has to reject like F(q), so it stays in Psi.

`held_force_residual` is the former discrete-mode measure, xddot - Xi(q(t)) u_k - Gamma: it adds
the drift of J within a sample, (J M^-1)(q(t)) (J(q_k) - J(q(t)))^T u_k, which is a sampling
error of the controller rather than an uncertainty eq 6 bounds; it is kept for comparison.
"""

from __future__ import annotations

import numpy as np

from ftismc_drake.runs.log import RunLog
from ftismc_drake.station.diagram import BuiltDiagram
from ftismc_drake.systems.task_space import TaskKinematics, unpack_model_terms


def _model_terms(built: BuiltDiagram, logs: RunLog, idx: np.ndarray, terms: np.ndarray | None = None
                 ) -> dict[str, np.ndarray]:
    """xddot of the true arm and the model's Xi, J M^-1 and Gamma at the samples idx; from the
    controller's logged `terms` (the same TaskKinematics at the same q, v) when given, else
    from one model evaluation per sample."""
    d = built.task.dim
    vdot = logs["vdot"][:, idx]
    n = vdot.shape[0]
    if terms is not None:
        m = unpack_model_terms(terms[:, idx], d, n)
        J, Xi = np.ascontiguousarray(m["J"]), np.ascontiguousarray(m["Xi"])
        Jdot_v, Gamma = np.ascontiguousarray(m["Jdot_v"]), np.ascontiguousarray(m["Gamma"])
        # J M^-1 (M symmetric), every sample in one call: numpy's stacked solve runs the same
        # LAPACK gesv per matrix as a call per sample, so the digits are the same.
        JMinv = np.linalg.solve(m["M"], J.transpose(0, 2, 1)).transpose(0, 2, 1)
    else:
        model = TaskKinematics(built.model_plant, built.task)
        qv = np.vstack([logs["q"], logs["v"]])[:, idx]
        J = np.empty((idx.size, d, n))
        JMinv = np.empty((idx.size, d, n))
        Xi = np.empty((idx.size, d, d))
        Jdot_v, Gamma = np.empty((d, idx.size)), np.empty((d, idx.size))
        for col in range(idx.size):
            ts = model.evaluate(qv[:, col])
            J[col], Xi[col], Jdot_v[:, col], Gamma[:, col] = ts.J, ts.Xi, ts.Jdot_v, ts.Gamma
            JMinv[col] = np.linalg.solve(ts.M, ts.J.T).T  # J M^-1 (M symmetric)
    xddot = np.einsum("kij,jk->ik", J, vdot) + Jdot_v
    return {"xddot": xddot, "Xi": Xi, "JMinv": JMinv, "Gamma": Gamma}


def uncertainty_and_residual(built: BuiltDiagram, logs: RunLog, stride: int = 1,
                             terms: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(t, Psi, held-force residual) from one pass over the model (or over the controller's
    logged model `terms`, `simulate.collect_model_terms`): see the two functions below."""
    idx = np.arange(0, logs["t"].size, stride)
    m = _model_terms(built, logs, idx, terms)
    tau = logs["tau_cmd"] if "tau_cmd" in logs else logs["tau"]
    base = m["xddot"] - m["Gamma"]
    psi = base - np.einsum("kij,jk->ik", m["JMinv"], tau[:, idx])
    held = base - np.einsum("kij,jk->ik", m["Xi"], logs["u"][:, idx])
    return logs["t"][idx], psi, held


def lumped_uncertainty(built: BuiltDiagram, logs: RunLog, stride: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """(t, Psi) of eq 5-6 at every `stride`-th logged sample, from the applied torque; Psi is
    (d x samples), m/s^2.

    Needs logs q, v, vdot, u and tau [, tau_cmd] (as `simulate.collect_logs` returns them).
    """
    t, psi, _ = uncertainty_and_residual(built, logs, stride)
    return t, psi


def held_force_residual(built: BuiltDiagram, logs: RunLog, stride: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """(t, xddot - Xi(q(t)) u - Gamma): the former measure of Psi, with u the logged (held)
    task force; equal to `lumped_uncertainty` in continuous mode, larger in discrete mode by
    the Jacobian's drift within a sample."""
    t, _, held = uncertainty_and_residual(built, logs, stride)
    return t, held
