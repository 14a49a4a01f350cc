"""The lumped uncertainty Psi of eq 5, measured along a run, for checking Assumption 1.

Psi(t) = xddot(t) - Xi u(t) - Gamma, where xddot is the task acceleration of the *simulated*
arm (its forward dynamics under the logged torque, the true disturbance and the true human
force) and Xi, Gamma come from the controller's model, both in the model's task coordinates.
With no model mismatch this is J M^-1 (J^T f_e - F(q)) exactly.
"""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue

from .builder import BuiltDiagram
from .task_space import TaskKinematics


def lumped_uncertainty(built: BuiltDiagram, logs: dict[str, np.ndarray], stride: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """(t, Psi) at every `stride`-th logged sample; Psi is (d x samples), m/s^2."""
    plant = built.plant
    ctx = plant.CreateDefaultContext()
    human = built.systems["human"]
    disturbance = built.systems.get("disturbance")
    model = TaskKinematics(built.model_plant, built.task)
    n = plant.num_velocities()
    idx = np.arange(0, logs["t"].size, stride)
    psi = np.zeros((built.task.dim, idx.size))
    spatial = human.GetOutputPort("spatial_forces")
    human_ctx = human.CreateDefaultContext()
    for col, k in enumerate(idx):
        q, v = logs["q"][:, k], logs["v"][:, k]
        qv = np.concatenate([q, v])
        plant.SetPositionsAndVelocities(ctx, qv)
        plant.get_actuation_input_port().FixValue(ctx, logs["tau"][:, k])
        applied = disturbance.evaluate(q) if disturbance is not None else np.zeros(n)
        plant.get_applied_generalized_force_input_port().FixValue(ctx, applied)
        human_ctx.SetTime(logs["t"][k])
        plant.get_applied_spatial_force_input_port().FixValue(
            ctx, AbstractValue.Make(spatial.Eval(human_ctx))
        )
        vdot = plant.EvalTimeDerivatives(ctx).CopyToVector()[n:]
        ts = model.evaluate(qv)
        xddot = ts.J @ vdot + ts.Jdot_v
        psi[:, col] = xddot - ts.Xi @ logs["u"][:, k] - ts.Gamma
    return logs["t"][idx], psi
