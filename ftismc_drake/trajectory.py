"""The desired task-space path: a circle (eq 11), in any plane of the task space."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import BasicVector, Context, LeafSystem


class DesiredTrajectory(LeafSystem):
    """x_d(t) = c + r (cos(w t + phi) e1 + sin(w t + phi) e2), with its first two derivatives.

    With c = 0, r = 0.14 m, w = 0.5 rad/s, phi = 0, e1 = [1, 0], e2 = [0, 1] this is eq 11.

    Output `desired`: [x_d; xdot_d; xddot_d], 3d (m, m/s, m/s^2).
    """

    def __init__(self, center, radius: float, rate: float, e1, e2, phase: float = 0.0):
        super().__init__()
        self.center = np.asarray(center, dtype=float)
        self.e1 = np.asarray(e1, dtype=float)
        self.e2 = np.asarray(e2, dtype=float)
        self.radius, self.rate, self.phase = float(radius), float(rate), float(phase)
        d = self.center.size
        self.DeclareVectorOutputPort(
            "desired", 3 * d, self._calc, prerequisites_of_calc={self.time_ticket()}
        )

    def evaluate(self, t: float) -> np.ndarray:
        """[x_d; xdot_d; xddot_d] at time t (seconds)."""
        th = self.rate * t + self.phase
        c, s = np.cos(th), np.sin(th)
        r, w = self.radius, self.rate
        pos = self.center + r * (c * self.e1 + s * self.e2)
        vel = r * w * (-s * self.e1 + c * self.e2)
        acc = -(w * w) * (pos - self.center)
        return np.concatenate([pos, vel, acc])

    def _calc(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(self.evaluate(context.get_time()))
