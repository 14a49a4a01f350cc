"""Task-space computed-torque control (CTC), the paper's second baseline."""


from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import Context

from ftismc_drake.util.validation import require_positive
from ftismc_drake.systems.controllers.base import NominalController


@dataclass
class CtcGains:
    """Task-space CTC gains; the paper gives none (docs/assumptions.md, "CTC gains").

    kp: stiffness of the error dynamics, 1/s^2.  kd: damping of the error dynamics, 1/s.
    The default (kp = 400, kd = 40) is critically damped at 20 rad/s.
    """

    kp: float = 400.0
    kd: float = 40.0

    def validate(self, prefix: str) -> None:
        require_positive(f"{prefix}.kp", self.kp)
        require_positive(f"{prefix}.kd", self.kd)


class TaskCtc(NominalController):
    """u0 = Xi^-1 (xddot_r - Gamma - kd edot - kp e): exact linearisation of eq 5 without Psi."""

    def __init__(self, gains: CtcGains, task_dim: int, num_velocities: int):
        self.gains = gains
        super().__init__(task_dim, num_velocities)

    def task_force(self, context: Context) -> np.ndarray:
        kp, kd = self.gains.kp, self.gains.kd
        tr = self._axis_tracking(context)
        a = [xddot_r - gamma - kd * edot - kp * e
             for xddot_r, gamma, e, edot in zip(tr.xddot_r, tr.Gamma, tr.e, tr.edot)]
        return tr.ts.Xi_inv @ a
