"""A fixed-time observer of the external joint torque (the paper's future work: "a fixed-time
force observer of external human forces"): the uniform robust exact differentiator (URED) of
Cruz-Zavala, Moreno and Fridman (2011, IEEE TAC 56(11), 2727-2733) run on the generalized
momentum, with the convergence-time bounds of a step derived in docs/sensing.md."""

from __future__ import annotations

import math

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import Context, DiscreteValues, LeafSystem
from scipy.integrate import quad

from ftismc_drake.systems.sensing.momentum_observer import ArmMomentumModel
from ftismc_drake.systems.task_space import TaskSelection


def ured_gains(rate_bound: float) -> tuple[float, float]:
    """(lambda1, lambda2) for |d tau_ext/dt| <= L: lambda2 / 2 = 1.1 L (the discontinuous term
    of phi2 must exceed L, Cruz-Zavala et al. 2011), lambda1 = 2.5 sqrt(lambda2) (the error
    dynamics' matrix [[-l1, 1], [-l2, 0]] then has the real roots -sqrt(l2)/2 and -2 sqrt(l2))."""
    lambda2 = 2.2 * rate_bound
    return 2.5 * math.sqrt(lambda2), lambda2


def phi1(e: np.ndarray, mu: float) -> np.ndarray:
    """|e|^(1/2) sign(e) + mu |e|^(3/2) sign(e) (Cruz-Zavala et al. 2011, eq 3)."""
    a = np.abs(e)
    return np.sign(e) * np.sqrt(a) * (1.0 + mu * a)


def phi2(e: np.ndarray, mu: float) -> np.ndarray:
    """phi1'(e) phi1(e) = sign(e) / 2 + 2 mu e + 3/2 mu^2 |e|^2 sign(e) (ibid., eq 3)."""
    return 0.5 * np.sign(e) + 2.0 * mu * e + 1.5 * mu**2 * np.abs(e) * e


def step_time_bound(step: float, lambda2: float) -> float:
    """Closed-form bound on the convergence time after a step `step` (N m) of the external
    torque from rest, small-step form: T <= 2 |step| / lambda2, s (docs/sensing.md)."""
    return 2.0 * abs(step) / lambda2


def uniform_step_time_bound(lambda2: float, mu: float) -> float:
    """Closed-form bound, uniform in the step's size: T <= (2 pi + ln 7 / (3 sqrt 3)) / (a
    sqrt(mu)), a = sqrt(lambda2) / 2 the slower root (docs/sensing.md), s."""
    a = math.sqrt(lambda2) / 2.0
    return (2.0 * math.pi + math.log(7.0) / (3.0 * math.sqrt(3.0))) / (a * math.sqrt(mu))


def step_convergence_time(step: float, lambda2: float, mu: float) -> float:
    """The exact convergence time of the continuous-time observer after a step from rest:
    T = int_0^inf dtau / phi1'(e(tau)) along the closed-form trajectory of zeta = (phi1(e),
    tau_ext - d_hat) in the rescaled time d tau = phi1'(e) dt, where zeta' = A zeta is linear
    and |zeta_1| = |step| (exp(-a tau) - exp(-b tau)) / (b - a) (docs/sensing.md), s."""
    a, b = math.sqrt(lambda2) / 2.0, 2.0 * math.sqrt(lambda2)

    def inverse_sqrt_rate(tau: float) -> float:  # 1 / phi1'(e) = 2 sqrt|e| / (1 + 3 mu |e|)
        y = abs(step) * (math.exp(-a * tau) - math.exp(-b * tau)) / (b - a)
        s = _sqrt_abs_e(y, mu)
        return 2.0 * s / (1.0 + 3.0 * mu * s * s)

    return quad(inverse_sqrt_rate, 0.0, math.inf, limit=200)[0]


def _sqrt_abs_e(y: float, mu: float) -> float:
    """s = sqrt|e| from y = |phi1(e)| = s + mu s^3 (the real root, Cardano)."""
    p, q = 1.0 / mu, -y / mu
    root = math.sqrt(q * q / 4.0 + p**3 / 27.0)
    return math.copysign(abs(-q / 2 + root) ** (1 / 3), -q / 2 + root) + math.copysign(abs(-q / 2 - root) ** (1 / 3), -q / 2 - root)


class FixedTimeForceObserver(LeafSystem, ArmMomentumModel):
    """The URED on the generalized momentum, sampled (Cruz-Zavala, Moreno and Fridman 2011):

        p_hat' = tau + tau_known + tau_g + C^T v + d_hat + lambda1 phi1(p - p_hat),
        d_hat' = lambda2 phi2(p - p_hat),

    so with e = p - p_hat and eps = tau_ext - tau_known - d_hat, e' = eps - lambda1 phi1(e)
    and eps' = d(tau_ext)/dt - lambda2 phi2(e): d_hat equals the external torque exactly after
    a time bounded uniformly in the initial error, for |d tau_ext/dt| <= L < lambda2 / 2 (the
    differentiator's assumption; a faster force is tracked with an error, not exactly). The
    estimated task force is f_hat = pinv(J^T) d_hat. Unlike the momentum observer's
    first-order lag, there is no steady lag under a ramp slower than L.

    Sampled at t_k = k h like `MomentumObserver`: it first predicts the momentum over the period
    just ended with the torque held over it, p_bar = p_hat + h (tau_[k-1,k) + tau_known + tau_g
    + C^T v_k + d_hat), then corrects with the error e_k = p_k - p_bar (explicit Euler of the
    correction terms). The outputs hold d_hat_k and f_hat_k until the next sample.

    plant: the controller's model of the arm.  task: the task whose force is estimated.
    rate_bound: L per joint, N m/s (gains: `ured_gains`).  mu: the fixed-time terms' weight,
        1/(N m s).  period: sample period h, s (> 0).
    with_known_torque: declare Input `known_torque` (n), a modelled joint torque (e.g. eq 35)
        not to be reported as external.

    Input  `plant_state`: [q; v] measured.  Input `generalized_force`: tau (n), N m.
    Output `residual`: d_hat (n), N m.  Output `force_estimate`: f_hat (d), N.
    State (discrete): [p_hat; d_hat; f_hat; t_k].
    """

    def __init__(self, plant: MultibodyPlant, task: TaskSelection, rate_bound: float, mu: float, period: float,
                 with_known_torque: bool = False):
        super().__init__()
        n = self._init_model(plant, task)
        if not (rate_bound > 0 and math.isfinite(rate_bound)):
            raise ValueError(f"rate_bound must be positive and finite, got {rate_bound}")
        if not (mu > 0 and math.isfinite(mu)):
            raise ValueError(f"mu must be positive and finite, got {mu}")
        if not (period > 0 and math.isfinite(period)):
            raise ValueError(f"period must be positive (the observer is sampled), got {period}")
        self.lambda1, self.lambda2 = ured_gains(rate_bound)
        self.rate_bound, self.mu, self.period = float(rate_bound), float(mu), float(period)
        self._state = self.DeclareVectorInputPort("plant_state", 2 * n)
        self._tau = self.DeclareVectorInputPort("generalized_force", n)
        self._known = self.DeclareVectorInputPort("known_torque", n) if with_known_torque else None
        self._declare_sampled(n, task.dim)

    def _sample(self, context: Context, discrete_state: DiscreteValues) -> None:
        n = self._n
        qv = self._state.Eval(context)
        held = context.get_discrete_state(self._discrete).value()
        t = context.get_time()
        h = t - held[-1]
        p_hat, d_hat = held[:n], held[n : 2 * n]
        p_bar = p_hat + h * self.momentum_rate(context, qv, d_hat)
        e = self.momentum(qv) - p_bar
        p_hat = p_bar + h * self.lambda1 * phi1(e, self.mu)
        d_hat = d_hat + h * self.lambda2 * phi2(e, self.mu)
        discrete_state.set_value(0, np.concatenate([p_hat, d_hat, self.force_from_residual(qv[:n], d_hat), [t]]))
