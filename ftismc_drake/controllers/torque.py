"""From task force to joint torque: tau = J^T u + N^T tau_posture (null-space posture term)."""


from dataclasses import dataclass, field

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, Context, LeafSystem

from ..task_space import TaskState
from ..validation import require_nonnegative


@dataclass
class PostureGains:
    """Null-space posture term for redundant arms (docs/assumptions.md, "Redundancy").

    tau_posture = -kp (q - q_posture) - kd v - tau_g, projected by N^T = I - J^T Jbar^T with the
    dynamically consistent Jbar = M^-1 J^T Xi^-1, so J M^-1 N^T = 0: it cannot accelerate the task.
    kp: posture stiffness, N m/rad.  kd: posture damping, N m s/rad.
    q_posture: rad, one per joint; empty means the initial configuration.
    """

    kp: float = 20.0
    kd: float = 5.0
    q_posture: list[float] = field(default_factory=list)

    def validate(self, prefix: str) -> None:
        require_nonnegative(f"{prefix}.kp", self.kp)
        require_nonnegative(f"{prefix}.kd", self.kd)


class TaskForceToTorque(LeafSystem):
    """Inputs `task_state`, `task_force` (d); output `generalized_force` (n), N m."""

    def __init__(self, task_dim: int, num_velocities: int, posture: PostureGains, q_posture):
        super().__init__()
        self._kp, self._kd = posture.kp, posture.kd
        self._q_posture = np.asarray(q_posture, dtype=float)
        self._redundant = num_velocities > task_dim
        self._task_port = self.DeclareAbstractInputPort(
            "task_state", AbstractValue.Make(TaskState.zeros(task_dim, num_velocities))
        )
        self._u_port = self.DeclareVectorInputPort("task_force", task_dim)
        self.DeclareVectorOutputPort(
            "generalized_force", num_velocities, self._calc,
            prerequisites_of_calc={self._task_port.ticket(), self._u_port.ticket()},
        )

    def _calc(self, context: Context, output: BasicVector) -> None:
        ts: TaskState = self._task_port.Eval(context)
        tau = ts.J.T @ self._u_port.Eval(context)
        if self._redundant:
            posture = -self._kp * (ts.q - self._q_posture) - self._kd * ts.v - ts.tau_g
            tau = tau + ts.null_projector @ posture
        output.SetFromVector(tau)
