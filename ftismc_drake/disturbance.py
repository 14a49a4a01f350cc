"""The lumped joint disturbance F(q) of eq 35, as a generalized force on the simulated arm."""

from __future__ import annotations

import math

import numpy as np
from pydrake.systems.framework import BasicVector, Context, LeafSystem


def eq35_f(q1: float, q2: float) -> float:
    """f = 2 c1 s2 + 5 c1^2, the first entry of F(q) in eq 35, N m."""
    c1 = math.cos(q1)
    return 2.0 * c1 * math.sin(q2) + 5.0 * c1 * c1


def eq35(q1: float, q2: float) -> np.ndarray:
    """F(q) = [f, -f] with f = 2 c1 s2 + 5 c1^2, N m (eq 35)."""
    f = eq35_f(q1, q2)
    return np.array([f, -f])


class LumpedDisturbance(LeafSystem):
    """Applies -scale * F(q) to two joints of the arm.

    F stands on the left side of eq 1 (M qddot + C qdot + G + F = tau), and Drake's
    `applied_generalized_force` port adds to the right side, hence the minus sign.

    Input  `plant_state`: [q; v] (2n).
    Output `generalized_force`: (n), N m; nonzero only at `joints`.
    """

    def __init__(self, num_velocities: int, joints=(0, 1), scale: float = 1.0):
        super().__init__()
        self._n = num_velocities
        self._joints = tuple(int(j) for j in joints)
        self.scale = float(scale)
        # -scale F(q) = pattern * (scale f), pattern = -1 at joint i, +1 at joint j (eq 35).
        self._pattern = np.zeros(num_velocities)
        self._pattern[self._joints[0]], self._pattern[self._joints[1]] = -1.0, 1.0
        self._state = self.DeclareVectorInputPort("plant_state", 2 * num_velocities)
        self.DeclareVectorOutputPort(
            "generalized_force", num_velocities, self._calc,
            prerequisites_of_calc={self._state.ticket()},
        )

    def evaluate(self, q: np.ndarray) -> np.ndarray:
        """The generalized force this system applies at configuration q."""
        i, j = self._joints
        tau = np.zeros(self._n)
        tau[[i, j]] = -self.scale * eq35(float(q[i]), float(q[j]))
        return tau

    def _calc(self, context: Context, output: BasicVector) -> None:
        # Evaluated at every derivative evaluation: scalar math and one vector write.
        x = self._state.Eval(context)
        i, j = self._joints
        output.SetFromVector(self._pattern * (self.scale * eq35_f(x[i], x[j])))
