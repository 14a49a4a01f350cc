"""The admittance filter of eq 10: the reference x_r = x_d + xi complies with the human force."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import BasicVector, Context, ContinuousState, LeafSystem


class AdmittanceFilter(LeafSystem):
    """k_m xi'' + k_b xi' + k_k xi = f_e per task axis (eq 10; k_m mass, k_b damping,
    k_k stiffness: see erratum 3), with xi = x_r - x_d.

    Input  `desired`: [x_d; xdot_d; xddot_d] (3d).
    Input  `force`: f_e (d), newtons.
    Output `reference`: [x_r; xdot_r; xddot_r] (3d).
    Continuous state: [xi; xi_dot] (2d), zero by default.
    """

    def __init__(self, mass, damping, stiffness):
        super().__init__()
        self.mass = np.asarray(mass, dtype=float)
        self.damping = np.asarray(damping, dtype=float)
        self.stiffness = np.asarray(stiffness, dtype=float)
        d = self.mass.size
        self._d = d
        self._desired = self.DeclareVectorInputPort("desired", 3 * d)
        self._force = self.DeclareVectorInputPort("force", d)
        self.DeclareContinuousState(d, d, 0)  # xi as q, xi_dot as v
        self.DeclareVectorOutputPort(
            "reference", 3 * d, self._calc_reference,
            prerequisites_of_calc={
                self.xc_ticket(), self._desired.ticket(), self._force.ticket()
            },
        )

    def _xi_ddot(self, xi: np.ndarray, xi_dot: np.ndarray, f: np.ndarray) -> np.ndarray:
        return (f - self.damping * xi_dot - self.stiffness * xi) / self.mass  # eq 10

    def DoCalcTimeDerivatives(self, context: Context, derivatives: ContinuousState) -> None:
        z = context.get_continuous_state_vector().CopyToVector()
        d = self._d
        xi, xi_dot = z[:d], z[d:]
        derivatives.get_mutable_vector().SetFromVector(
            np.concatenate([xi_dot, self._xi_ddot(xi, xi_dot, self._force.Eval(context))])
        )

    def _calc_reference(self, context: Context, output: BasicVector) -> None:
        z = context.get_continuous_state_vector().CopyToVector()
        d = self._d
        xi, xi_dot = z[:d], z[d:]
        xi_ddot = self._xi_ddot(xi, xi_dot, self._force.Eval(context))
        output.SetFromVector(self._desired.Eval(context) + np.concatenate([xi, xi_dot, xi_ddot]))
