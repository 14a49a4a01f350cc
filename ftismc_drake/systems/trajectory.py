"""The desired task-space path: a circle (eq 11), in any plane of the task space."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import Adder, ConstantVectorSource, Multiplexer, Sine


class DesiredTrajectory(Diagram):
    """x_d(t) = c + r (cos(w t + phi) e1 + sin(w t + phi) e2), with its first two derivatives.

    With c = 0, r = 0.14 m, w = 0.5 rad/s, phi = 0, e1 = [1, 0], e2 = [0, 1] this is eq 11.

    Output `desired`: [x_d; xdot_d; xddot_d], 3d (m, m/s, m/s^2).

    Built from Drake primitives, so the simulator evaluates it in C++: axis i of the circle is
    e1_i cos(th) + e2_i sin(th) = A_i sin(th + phi_i) with A_i = |(e1_i, e2_i)| and
    phi_i = atan2(e1_i, e2_i), which Drake's `Sine` outputs with both derivatives.
    """

    def __init__(self, center, radius: float, rate: float, e1, e2, phase: float = 0.0):
        super().__init__()
        self.center = np.asarray(center, dtype=float)
        self.e1 = np.asarray(e1, dtype=float)
        self.e2 = np.asarray(e2, dtype=float)
        self.radius, self.rate, self.phase = float(radius), float(rate), float(phase)
        d = self.center.size
        for name in ("e1", "e2"):
            if getattr(self, name).shape != (d,):
                raise ValueError(f"DesiredTrajectory.{name}: must have {d} entries (as center), "
                                 f"got {getattr(self, name).size}")
        if not (np.all(np.isfinite(self.center)) and np.isfinite([self.radius, self.rate, self.phase]).all()):
            raise ValueError("DesiredTrajectory: center, radius, rate and phase must be finite")
        builder = DiagramBuilder()
        sine = builder.AddNamedSystem("sine", Sine(
            self.radius * np.hypot(self.e1, self.e2),
            np.full(d, self.rate),
            self.phase + np.arctan2(self.e1, self.e2),
        ))
        center_source = builder.AddNamedSystem("center", ConstantVectorSource(self.center))
        position = builder.AddNamedSystem("position", Adder(2, d))
        stack = builder.AddNamedSystem("stack", Multiplexer([d, d, d]))
        builder.Connect(center_source.get_output_port(), position.get_input_port(0))
        builder.Connect(sine.get_output_port(0), position.get_input_port(1))
        builder.Connect(position.get_output_port(), stack.get_input_port(0))
        builder.Connect(sine.get_output_port(1), stack.get_input_port(1))
        builder.Connect(sine.get_output_port(2), stack.get_input_port(2))
        builder.ExportOutput(stack.get_output_port(), "desired")
        builder.BuildInto(self)
        self._scratch = self.CreateDefaultContext()

    def evaluate(self, t: float) -> np.ndarray:
        """[x_d; xdot_d; xddot_d] at time t (seconds), from the system itself."""
        self._scratch.SetTime(float(t))
        return self.get_output_port().Eval(self._scratch)
