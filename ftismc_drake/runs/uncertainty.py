"""The lumped uncertainty Psi of eq 5, measured along a run, for checking Assumption 1.

Psi(t) = xddot(t) - Xi u(t) - Gamma, where xddot = J vdot + Jdot v is the task acceleration of
the *simulated* arm (vdot is its logged generalized acceleration: its own forward dynamics under
the applied torque, the true disturbance and the true human force) and J, Jdot v, Xi, Gamma come
from the controller's model, all in the model's task coordinates. With no model mismatch this
is J M^-1 (J^T f_e - F(q)) exactly.
"""

from __future__ import annotations

import numpy as np

from ftismc_drake.runs.log import RunLog
from ftismc_drake.station.diagram import BuiltDiagram
from ftismc_drake.systems.task_space import TaskKinematics


def lumped_uncertainty(built: BuiltDiagram, logs: RunLog, stride: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """(t, Psi) at every `stride`-th logged sample; Psi is (d x samples), m/s^2.

    Needs logs q, v, vdot and u (as `builder.collect_logs` returns them).
    """
    model = TaskKinematics(built.model_plant, built.task)
    idx = np.arange(0, logs["t"].size, stride)
    d = built.task.dim
    qv = np.vstack([logs["q"], logs["v"]])[:, idx]
    vdot, u = logs["vdot"][:, idx], logs["u"][:, idx]
    # The model's quantities need one plant evaluation per sample; the arithmetic is batched.
    J = np.empty((idx.size, d, vdot.shape[0]))
    Xi = np.empty((idx.size, d, d))
    Jdot_v, Gamma = np.empty((d, idx.size)), np.empty((d, idx.size))
    for col in range(idx.size):
        ts = model.evaluate(qv[:, col])
        J[col], Xi[col], Jdot_v[:, col], Gamma[:, col] = ts.J, ts.Xi, ts.Jdot_v, ts.Gamma
    xddot = np.einsum("kij,jk->ik", J, vdot) + Jdot_v
    return logs["t"][idx], xddot - np.einsum("kij,jk->ik", Xi, u) - Gamma
