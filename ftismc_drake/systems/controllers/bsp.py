"""Fixed-time backstepping (BSP), the nominal controller of Section 3.4."""


from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import Context

from ftismc_drake.systems.switching import sig, sig_c1, sig_c1_derivative
from ftismc_drake.util.validation import require_greater, require_open_interval, require_positive
from ftismc_drake.systems.controllers.base import NominalController


@dataclass
class BspGains:
    """Fixed-time backstepping gains (Section 4: lambda1 = 3, lambda2 = 20, lambda3 = 50,
    alpha = 5/7, beta = 5/3).

    lambda1, lambda2, lambda3: linear, fractional and super-linear gains, 1/s.
    alpha: fractional exponent, 0 < alpha < 1.  beta: super-linear exponent, beta > 1.
    singularity_band: half-width delta (m) of the band |s1| <= delta inside which [s1]^alpha in
        the stabilising function is replaced by its C1 quadratic extension, so alpha_s_dot stays
        bounded at s1 = 0 (erratum 7 in docs/assumptions.md).
    """

    lambda1: float = 3.0
    lambda2: float = 20.0
    lambda3: float = 50.0
    alpha: float = 5.0 / 7.0
    beta: float = 5.0 / 3.0
    singularity_band: float = 1e-5

    def validate(self, prefix: str) -> None:
        for name in ("lambda1", "lambda2", "lambda3", "singularity_band"):
            require_positive(f"{prefix}.{name}", getattr(self, name))
        require_open_interval(f"{prefix}.alpha", self.alpha, 0.0, 1.0)
        require_greater(f"{prefix}.beta", self.beta, 1.0)

    def settling_bound(self) -> float:
        """T_n of Section 3.4, seconds."""
        a, b = self.alpha, self.beta
        return 2.0 / (self.lambda2 * 2 ** ((a + 1) / 2) * (1 - a)) + 2.0 / (
            self.lambda3 * 2 ** ((b + 1) / 2) * (b - 1)
        )


def stabilizing_function(g: BspGains, s1, xdot_r):
    """alpha_s = -(l1 s1 + l2 [s1]^a + l3 [s1]^b) + xdot_r (Section 3.4), with [s1]^a replaced by
    its C1 extension inside the singularity band (erratum 7); floats or arrays."""
    return -(g.lambda1 * s1 + g.lambda2 * sig_c1(s1, g.alpha, g.singularity_band) + g.lambda3 * sig(s1, g.beta)) + xdot_r


def backstepping_rhs(g: BspGains, s1, s1_dot, xdot, xdot_r, xddot_r, Gamma):
    """Xi u0 of eq 30 (erratum 8), elementwise over the task axes (floats or arrays):

    alpha_s = -(l1 s1 + l2 [s1]^a + l3 [s1]^b) + xdot_r,  s2 = xdot - alpha_s,
    Xi u0 = -Gamma + alpha_s_dot - l1 s2 - l2 [s2]^a - l3 [s2]^b,
    with [s1]^a in alpha_s replaced by its C1 extension inside the singularity band.
    """
    a, b, delta = g.alpha, g.beta, g.singularity_band
    alpha_s = stabilizing_function(g, s1, xdot_r)
    # d[s1]^b/ds1 = b |s1|^(b-1) is regular for b > 1; the alpha part uses the C1 extension.
    slope = g.lambda1 + g.lambda2 * sig_c1_derivative(s1, a, delta) + g.lambda3 * b * abs(s1) ** (b - 1)
    alpha_s_dot = -slope * s1_dot + xddot_r
    s2 = xdot - alpha_s
    return -Gamma + alpha_s_dot - g.lambda1 * s2 - g.lambda2 * sig(s2, a) - g.lambda3 * sig(s2, b)


class FixedTimeBackstepping(NominalController):
    """s1 = x - x_r, alpha_s = -(l1 s1 + l2 [s1]^a + l3 [s1]^b) + xdot_r, s2 = xdot - alpha_s,
    u0 = Xi^-1 (-Gamma + alpha_s_dot - l1 s2 - l2 [s2]^a - l3 [s2]^b)   (eq 30, erratum 8).
    """

    def __init__(self, gains: BspGains, task_dim: int, num_velocities: int):
        self.gains = gains
        super().__init__(task_dim, num_velocities)

    def task_force(self, context: Context) -> np.ndarray:
        g, tr = self.gains, self._axis_tracking(context)
        rhs = [backstepping_rhs(g, *axis) for axis in zip(tr.e, tr.edot, tr.xdot, tr.xdot_r, tr.xddot_r, tr.Gamma)]
        return tr.ts.Xi_inv @ rhs  # eq 30
