"""The damping the force read's lag asks for, from the coupled stiffness estimated online.

A force read that lags the true force by a first-order lag tau_l (the momentum observer's 1/K_O:
r_dot = K_O (f - r), De Luca and Mattone 2005) turns a stiff hand's spring f = -K_h x into
r ~ f - tau_l f_dot = -K_h x + tau_l K_h x_dot: a negative damping K_h tau_l at the port, so eq 10
coupled to the hand is unstable unless k_b exceeds about K_h tau_l (docs/sensing.md's linear
model; `studies.stability.linear_prediction`). Tsumugiwa, Yokogawa and Hara 2002 ("Variable
impedance control based on estimation of human arm stiffness for human-robot cooperative
calligraphic task", ICRA) set the admittance's damping in proportion to the human arm's
stiffness estimated online; here the estimate is the least-squares slope of the force read's
increments against the port's velocity, with exponential forgetting (time constant T_f):

    N_k = lambda N_{k-1} - (f_k - f_{k-1}) . v_k,   D_k = lambda D_{k-1} + h |v_k|^2,
    K_hat_k = max(0, N_k / D_k),                      lambda = exp(-h / T_f)

(f_dot = -K_h v for a spring, so N / D is K_h), and the damping the admittance needs is
b_req = gamma tau_l K_hat, gamma the safety factor. Only the lag's share: with tau_l = 0 (the
true force, a sensor) b_req is zero and the admittance keeps its own damping.

With a damping ratio zeta_min > 0, b_req is also at least 2 zeta_min sqrt(k_m K_hat): the damping that
gives the admittance's mass k_m on the estimated spring K_hat that damping ratio (the same
estimate sets the damping, as in Tsumugiwa et al. 2002), whatever the force read's lag. A stiff
hand on a light admittance mass is a lightly damped mass-spring even with the true force (20 kg
on 10000 N/m with 20 N s/m: zeta = 0.022), whose first swing overshoots the hand's goal.

With `contact_observer` (station/diagram.py) the force the admittance reads gains what a
momentum observer of the whole external force sees beyond the force read: f_read + f_ext_hat -
L f_read, L the observer's own first-order lag 1/K_O. A tool on a table with the human's force
read alone leaves the table's reaction out of eq 10 (the reference runs into the table at
f / k_k); with it the contact's force is read, lagged by 1/K_O, and its stiffness enters K_hat
and b_req as the hand's does through the observer's lag.
"""

from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import Context, DiscreteValues, LeafSystem

from ftismc_drake.util.validation import require_nonnegative, require_positive


@dataclass
class LagDampingParams:
    """The lag-aware damping (admittance.stabilizer "lag_damping"; docs/stability.md).

    safety_factor: gamma, the damping asked for as a multiple of K_hat tau_l (>= 1: the linear
        model's boundary is 1 without the sample delay).
    forgetting_time: T_f, s, the estimate's memory.
    min_speed: port speed, m/s, whose square (times T_f) floors D: at rest the slope is not
        estimated from noise.
    max_damping: cap on b_req, N s/m (what the admittance may be asked for at most).
    damping_ratio: zeta_min (dimensionless, >= 0): b_req is at least 2 zeta_min sqrt(k_m K_hat)
        (module docstring); 0 (the default) leaves b_req the lag's share alone.
    contact_observer: with the true force or a sensor, also read the external force that a
        momentum observer (sensing.observer's gain and rate) sees beyond the force read, e.g. a
        table's (module docstring); tau_l is then the observer's 1/K_O.
    """

    safety_factor: float = 2.0
    forgetting_time: float = 0.05
    min_speed: float = 0.01
    max_damping: float = 2000.0
    damping_ratio: float = 0.0
    contact_observer: bool = False

    def validate(self, prefix: str) -> None:
        require_positive(f"{prefix}.safety_factor", self.safety_factor)
        require_positive(f"{prefix}.forgetting_time", self.forgetting_time)
        require_positive(f"{prefix}.min_speed", self.min_speed)
        require_positive(f"{prefix}.max_damping", self.max_damping)
        require_nonnegative(f"{prefix}.damping_ratio", self.damping_ratio)


def stiffness_step(num: float, den: float, force: np.ndarray, previous: np.ndarray, velocity: np.ndarray,
                   period: float, params: LagDampingParams) -> tuple[float, float, float]:
    """(N_k, D_k, K_hat_k) of the module docstring after one sample."""
    keep = float(np.exp(-period / params.forgetting_time))
    num = keep * num - float((force - previous) @ velocity)
    den = keep * den + period * float(velocity @ velocity)
    floor = params.forgetting_time * params.min_speed ** 2
    return num, den, max(0.0, num / max(den, floor))


def required_damping(stiffness: float, lag: float, mass: float, params: LagDampingParams) -> float:
    """b_req of the module docstring for K_hat = `stiffness` (N/m), tau_l = `lag` (s) and the
    admittance mass k_m = `mass` (kg), capped at max_damping (N s/m)."""
    # Tsumugiwa et al. 2002: the damping from the estimated stiffness; the ratio term is the
    # mass-spring's 2 zeta sqrt(m k).
    ratio = 2.0 * params.damping_ratio * float(np.sqrt(mass * stiffness)) if params.damping_ratio > 0 else 0.0
    return min(params.max_damping, max(params.safety_factor * lag * stiffness, ratio))


class LagDamping(LeafSystem):
    """b_req = max(gamma tau_l K_hat, 2 zeta_min sqrt(k_m K_hat)) every `period` s (module docstring).

    Input  `force` (d), N: the force the admittance reads.  Input `velocity` (d), m/s: the port's.
    Output `damping` (1), N s/m: `required_damping`, held between samples.  Output `stiffness` (1), N/m: K_hat.
    Discrete state: [N; D; K_hat; f_{k-1} (d)], zero at the start.
    `mass`: k_m, kg, for the damping-ratio term (the heaviest axis's: the ratio is least there).
    """

    def __init__(self, d: int, period: float, lag: float, params: LagDampingParams, mass: float = 0.0):
        super().__init__()
        if not period > 0:
            raise ValueError(f"LagDamping.period: must be > 0 s, got {period}")
        if not lag >= 0:
            raise ValueError(f"LagDamping.lag: must be >= 0 s, got {lag}")
        if not mass >= 0:
            raise ValueError(f"LagDamping.mass: must be >= 0 kg, got {mass}")
        params.validate("LagDamping")
        self.period, self.lag, self.params, self.mass = float(period), float(lag), params, float(mass)
        self._force = self.DeclareVectorInputPort("force", d)
        self._velocity = self.DeclareVectorInputPort("velocity", d)
        self._state = self.DeclareDiscreteState(3 + d)
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._update)
        ticket = {self.discrete_state_ticket(self._state)}
        self.DeclareVectorOutputPort("damping", 1, lambda c, o: o.SetAtIndex(0, required_damping(
                                         c.get_discrete_state(self._state)[2], self.lag, self.mass, params)),
                                     prerequisites_of_calc=ticket)
        self.DeclareVectorOutputPort("stiffness", 1, lambda c, o: o.SetAtIndex(0, c.get_discrete_state(self._state)[2]),
                                     prerequisites_of_calc=ticket)

    def _update(self, context: Context, discrete_state: DiscreteValues) -> None:
        x = context.get_discrete_state(self._state).value()
        force = self._force.Eval(context)
        num, den, k = stiffness_step(x[0], x[1], force, x[3:], self._velocity.Eval(context), self.period, self.params)
        discrete_state.set_value(self._state, np.concatenate([[num, den, k], force]))
