"""The admittance filter of eq 10: the reference x_r = x_d + xi complies with the human force."""

from __future__ import annotations

import numpy as np
from pydrake.systems.analysis import DiscreteTimeApproximation
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import Adder, LinearSystem


def admittance_matrices(mass, damping, stiffness) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(A, B, C, D) of eq 10 per task axis, state [xi; xi_dot], input f_e, output
    [xi; xi_dot; xi_ddot] with xi_ddot = (f_e - k_b xi_dot - k_k xi) / k_m."""
    m, b, k = (np.asarray(a, dtype=float) for a in (mass, damping, stiffness))
    d = m.size
    I, Z = np.eye(d), np.zeros((d, d))
    accel_x = np.hstack([np.diag(-k / m), np.diag(-b / m)])  # xi_ddot from [xi; xi_dot]
    accel_f = np.diag(1.0 / m)  # xi_ddot from f_e
    A = np.vstack([np.hstack([Z, I]), accel_x])
    B = np.vstack([Z, accel_f])
    C = np.vstack([np.eye(2 * d), accel_x])
    D = np.vstack([np.zeros((2 * d, d)), accel_f])
    return A, B, C, D


class AdmittanceFilter(Diagram):
    """k_m xi'' + k_b xi' + k_k xi = f_e per task axis (eq 10; k_m mass, k_b damping,
    k_k stiffness: see erratum 3), with xi = x_r - x_d.

    Input  `desired`: [x_d; xdot_d; xddot_d] (3d).
    Input  `force`: f_e (d), newtons.
    Output `reference`: [x_r; xdot_r; xddot_r] (3d).
    State: [xi; xi_dot] (2d), zero by default: continuous, or discrete with `period`.

    Eq 10 is linear, so it is Drake's `LinearSystem` (named "eq10") plus an `Adder` for x_d:
    the simulator evaluates both in C++.

    period: 0, or h > 0 for a force that is sampled at t_k = k h and held (a robot's status):
    then eq 10 is its exact zero-order-hold discretization (Drake's DiscreteTimeApproximation,
    a matrix exponential), a discrete state [xi; xi_dot] updated at t_k from f_e(t_k). At t_k it
    is what the continuous filter reaches with f_e held over each period, to rounding, and the
    output reads the current f_e through xi_ddot as the continuous one does.
    """

    def __init__(self, mass, damping, stiffness, period: float = 0.0):
        super().__init__()
        self.mass = np.asarray(mass, dtype=float)
        self.damping = np.asarray(damping, dtype=float)
        self.stiffness = np.asarray(stiffness, dtype=float)
        d = self.mass.size
        for name in ("damping", "stiffness"):
            if getattr(self, name).shape != (d,):
                raise ValueError(f"AdmittanceFilter.{name}: must have {d} entries (as mass), got {getattr(self, name).size}")
        if not np.all(self.mass > 0.0):
            raise ValueError(f"AdmittanceFilter.mass: must be > 0 on every axis, got {self.mass.tolist()}")
        if not (np.isfinite(period) and period >= 0.0):
            raise ValueError(f"AdmittanceFilter.period: must be >= 0 s, got {period}")
        self.period = float(period)
        builder = DiagramBuilder()
        eq10 = LinearSystem(*admittance_matrices(self.mass, self.damping, self.stiffness))
        if self.period > 0.0:
            eq10 = DiscreteTimeApproximation(eq10, self.period)
        filt = builder.AddNamedSystem("eq10", eq10)
        add = builder.AddNamedSystem("x_d_plus_xi", Adder(2, 3 * d))
        builder.Connect(filt.get_output_port(), add.get_input_port(1))
        builder.ExportInput(add.get_input_port(0), "desired")
        builder.ExportInput(filt.get_input_port(), "force")
        builder.ExportOutput(add.get_output_port(), "reference")
        builder.BuildInto(self)
