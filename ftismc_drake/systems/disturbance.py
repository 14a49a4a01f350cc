"""The lumped joint disturbance F(q) of eq 35, as a generalized force on the simulated arm,
optionally with rectangular torque pulses in time added to it (beyond the paper)."""

from __future__ import annotations

import math
from typing import NamedTuple, Sequence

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


class TorquePulse(NamedTuple):
    """A rectangular generalized-force pulse added to F(q) of eq 35 on the disturbed joints:
    `torque` (N m, one entry per disturbed joint, in the order of `joints`) for start <= t < end (s)."""

    start: float
    end: float
    torque: tuple[float, float]


def _pulse_expression(t: sym.Variable, pulses: Sequence[TorquePulse], k: int) -> sym.Expression:
    """Sum of the pulses' k-th torque entries active at time t, as a Drake expression."""
    total = sym.Expression(0.0)
    for p in pulses:
        total = total + sym.if_then_else(sym.logical_and(t >= p.start, t < p.end), p.torque[k], 0.0)
    return total


class LumpedDisturbance(Diagram):
    """Applies -(scale * F(q) + P(t)) to two joints of the arm, P the sum of `pulses` (none by
    default: then exactly -scale * F(q)).

    F stands on the left side of eq 1 (M qddot + C qdot + G + F = tau), and Drake's
    `applied_generalized_force` port adds to the right side, hence the minus sign.

    Input  `plant_state`: [q; v] (2n), rad and rad/s.
    Output `generalized_force`: (n), N m; nonzero only at `joints`.

    The simulator evaluates this at every derivative evaluation, so eq 35 is a Drake
    `SymbolicVectorSystem` (named "eq35") that evaluates in C++: about 1.3 us per derivative
    evaluation, its placeholder state included (`symbolic_system`), against 3.3 us for the
    former Python callback. With pulses the context's time enters the same C++ expression.
    `scale`, `joints` and `pulses` are fixed at construction.
    """

    def __init__(self, num_velocities: int, joints=(0, 1), scale: float = 1.0,
                 pulses: Sequence[TorquePulse] = ()):
        super().__init__()
        self._n = int(num_velocities)
        self._joints = tuple(int(j) for j in joints)
        if len(self._joints) != 2 or len(set(self._joints)) != 2 or not all(0 <= j < self._n for j in self._joints):
            raise ValueError(f"LumpedDisturbance.joints: must be two distinct joint indices 0..{self._n - 1}, "
                             f"got {list(joints)}")
        self._scale = float(scale)
        self._pulses = tuple(TorquePulse(float(p[0]), float(p[1]), tuple(float(v) for v in p[2]))
                             for p in pulses)
        for p in self._pulses:
            if not (math.isfinite(p.start) and math.isfinite(p.end) and p.end > p.start >= 0.0):
                raise ValueError(f"pulse needs 0 <= start < end, got start {p.start}, end {p.end}")
            if len(p.torque) != 2 or not all(math.isfinite(v) for v in p.torque):
                raise ValueError(f"pulse torque needs 2 finite entries, got {list(p.torque)}")
        i, j = self._joints
        x = sym.MakeVectorVariable(2 * self._n, "x")  # [q; v]
        scaled_f = self._scale * _eq35_f_expression(x[i], x[j])
        zero = sym.Expression(0.0)
        tau = [zero] * self._n
        tau[i], tau[j] = -scaled_f, scaled_f  # -scale F(q), F = [f, -f] (eq 35)
        t = None
        if self._pulses:
            t = sym.Variable("t")
            tau[i] = tau[i] - _pulse_expression(t, self._pulses, 0)
            tau[j] = tau[j] - _pulse_expression(t, self._pulses, 1)
        builder = DiagramBuilder()
        eq35_system = builder.AddNamedSystem("eq35", output_function(tau, input=x, time=t))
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

    @property
    def pulses(self) -> tuple[TorquePulse, ...]:
        return self._pulses

    def pulse_torque(self, t: float) -> np.ndarray:
        """P(t) on the disturbed joints (2,), N m."""
        return np.array([sum(p.torque[k] for p in self._pulses if p.start <= t < p.end) for k in (0, 1)])

    def evaluate(self, q: np.ndarray, t: float = 0.0) -> np.ndarray:
        """The generalized force this system applies at configuration q and time t, N m."""
        i, j = self._joints
        tau = np.zeros(self._n)
        tau[[i, j]] = -self._scale * eq35(float(q[i]), float(q[j])) - self.pulse_torque(t)
        return tau
