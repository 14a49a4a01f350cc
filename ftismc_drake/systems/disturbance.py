"""The lumped joint disturbance F(q) of eq 35, as a generalized force on the simulated arm."""

from __future__ import annotations

import math

import numpy as np
import pydrake.symbolic as sym
from pydrake.systems.framework import Diagram, DiagramBuilder

from ftismc_drake.systems.symbolic_system import output_function


def eq35_f(q1: float, q2: float) -> float:
    """f = 2 c1 s2 + 5 c1^2, the first entry of F(q) in eq 35, N m."""
    c1 = math.cos(q1)
    return 2.0 * c1 * math.sin(q2) + 5.0 * c1 * c1


def eq35(q1: float, q2: float) -> np.ndarray:
    """F(q) = [f, -f] with f = 2 c1 s2 + 5 c1^2, N m (eq 35)."""
    f = eq35_f(q1, q2)
    return np.array([f, -f])


def _eq35_f_expression(q1: sym.Variable, q2: sym.Variable) -> sym.Expression:
    """f of eq 35 as a Drake expression. It agrees with `eq35_f` to rounding, not bit for bit:
    Drake regroups (5 c1) c1 as 5 pow(c1, 2), and its pow(c1, 2) is 1 ulp off c1 c1 at about
    0.1 % of angles."""
    c1 = sym.cos(q1)
    return 2.0 * c1 * sym.sin(q2) + 5.0 * c1 * c1


class LumpedDisturbance(Diagram):
    """Applies -scale * F(q) to two joints of the arm.

    F stands on the left side of eq 1 (M qddot + C qdot + G + F = tau), and Drake's
    `applied_generalized_force` port adds to the right side, hence the minus sign.

    Input  `plant_state`: [q; v] (2n), rad and rad/s.
    Output `generalized_force`: (n), N m; nonzero only at `joints`.

    The simulator evaluates this at every derivative evaluation, so eq 35 is a Drake
    `SymbolicVectorSystem` (named "eq35") that evaluates in C++: about 1.3 us per derivative
    evaluation, its placeholder state included (`symbolic_system`), against 3.3 us for the
    former Python callback. `scale` and `joints` are fixed at construction.
    """

    def __init__(self, num_velocities: int, joints=(0, 1), scale: float = 1.0):
        super().__init__()
        self._n = int(num_velocities)
        self._joints = tuple(int(j) for j in joints)
        if len(self._joints) != 2 or len(set(self._joints)) != 2 or not all(0 <= j < self._n for j in self._joints):
            raise ValueError(f"LumpedDisturbance.joints: must be two distinct joint indices 0..{self._n - 1}, "
                             f"got {list(joints)}")
        self._scale = float(scale)
        i, j = self._joints
        x = sym.MakeVectorVariable(2 * self._n, "x")  # [q; v]
        scaled_f = self._scale * _eq35_f_expression(x[i], x[j])
        zero = sym.Expression(0.0)
        tau = [zero] * self._n
        tau[i], tau[j] = -scaled_f, scaled_f  # -scale F(q), F = [f, -f] (eq 35)
        builder = DiagramBuilder()
        eq35_system = builder.AddNamedSystem("eq35", output_function(tau, input=x))
        builder.ExportInput(eq35_system.get_input_port(), "plant_state")
        builder.ExportOutput(eq35_system.get_output_port(), "generalized_force")
        builder.BuildInto(self)

    @property
    def scale(self) -> float:
        """The factor on F(q); fixed when the system is built."""
        return self._scale

    @property
    def joints(self) -> tuple[int, int]:
        """(i, j): the joints that receive -scale f and +scale f."""
        return self._joints

    def evaluate(self, q: np.ndarray) -> np.ndarray:
        """The generalized force this system applies at configuration q, N m."""
        i, j = self._joints
        tau = np.zeros(self._n)
        tau[[i, j]] = -self._scale * eq35(float(q[i]), float(q[j]))
        return tau
