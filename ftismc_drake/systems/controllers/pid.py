"""Task-space PID, the paper's first baseline (Section 4)."""


from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import Context

from ftismc_drake.util.validation import require_nonnegative, require_positive
from ftismc_drake.systems.controllers.base import NominalController


@dataclass
class PidGains:
    """Task-space PID gains (Section 4: kp = 300, kd = 400, ki = 10).

    kp: proportional gain, N/m.  kd: derivative gain, N s/m.  ki: integral gain, N/(m s).
    """

    kp: float = 300.0
    kd: float = 400.0
    ki: float = 10.0

    def validate(self, prefix: str) -> None:
        require_positive(f"{prefix}.kp", self.kp)
        require_positive(f"{prefix}.kd", self.kd)
        require_nonnegative(f"{prefix}.ki", self.ki)


class TaskPid(NominalController):
    """u0 = -(kp e + kd edot + ki int e); model-free, so gravity is left to the integral."""

    def __init__(self, gains: PidGains, task_dim: int, num_velocities: int):
        self.gains = gains
        super().__init__(task_dim, num_velocities, integral=task_dim)

    def integrand(self, context: Context) -> np.ndarray:
        return np.array(self._axis_tracking(context).e)

    def task_force(self, context: Context) -> np.ndarray:
        g, tr = self.gains, self._axis_tracking(context)
        kp, kd, ki = g.kp, g.kd, g.ki
        return np.array([-(kp * e + kd * edot + ki * z)
                         for e, edot, z in zip(tr.e, tr.edot, self.integral(context).tolist())])
