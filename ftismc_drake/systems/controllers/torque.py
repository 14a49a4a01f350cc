"""From task force to joint torque: tau = J^T u + N^T tau_posture (null-space posture term)."""


from dataclasses import dataclass, field

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, Context, LeafSystem

from ftismc_drake.systems.task_space import TaskState
from ftismc_drake.util.validation import require_finite, require_nonnegative


@dataclass
class PostureGains:
    """Null-space posture term for redundant arms (docs/arms.md, "Redundancy").

    tau = J^T u + N^T tau_posture,  tau_posture = -kp (q - q_posture) - D v - tau_g,
    D = diag(kd + 2 zeta sqrt(kp M_ii)), with N^T = I - J^T Jbar^T and the dynamically
    consistent Jbar = M^-1 J^T Xi^-1 (M, tau_g of the controller's model). J M^-1 N^T = 0, so
    the term cannot accelerate the task. The stiffness is the same on every joint, so the
    posture the arm settles to is the one nearest q_posture in plain joint distance; the
    damping follows each joint's own inertia, so each joint is near critically damped whether
    it is a shoulder of 1.5 kg m^2 or a wrist of 4e-4 kg m^2 (a fixed damping that suits the
    shoulder is unstable on that wrist at a 1 kHz sample rate).
    kp: posture stiffness, N m/rad.  kd: damping added on every joint, N m s/rad.
    damping_ratio: zeta, the inertia-scaled damping (dimensionless).
    q_posture: rad, one per joint; empty means the initial configuration.
    """

    kp: float = 20.0
    kd: float = 0.0
    damping_ratio: float = 1.0
    q_posture: list[float] = field(default_factory=list)

    def validate(self, prefix: str) -> None:
        require_nonnegative(f"{prefix}.kp", self.kp)
        require_nonnegative(f"{prefix}.kd", self.kd)
        require_nonnegative(f"{prefix}.damping_ratio", self.damping_ratio)
        require_finite(f"{prefix}.q_posture", self.q_posture)


class TaskForceToTorque(LeafSystem):
    """Inputs `task_state`, `task_force` (d); output `generalized_force` (n), N m."""

    def __init__(self, task_dim: int, num_velocities: int, posture: PostureGains, q_posture):
        super().__init__()
        self._kp, self._kd, self._zeta = posture.kp, posture.kd, posture.damping_ratio
        self._q_posture = np.asarray(q_posture, dtype=float)
        if self._q_posture.shape != (num_velocities,):
            raise ValueError(f"TaskForceToTorque: q_posture must have {num_velocities} entries (one per joint), "
                             f"got {self._q_posture.size}")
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
            damping = self._kd + 2.0 * self._zeta * np.sqrt(self._kp * np.diag(ts.M))
            posture = -self._kp * (ts.q - self._q_posture) - damping * ts.v - ts.tau_g
            tau = tau + ts.null_projector @ posture
        output.SetFromVector(tau)
