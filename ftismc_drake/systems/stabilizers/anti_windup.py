"""Anti-windup of the ISMC layer's integral while the actuators clip (docs/stability.md).

The layer's z integrates the surface's rate under the nominal law (eq 14 / eq 25) as if the
torque it commands were applied. When the actuators clip, the arm's acceleration falls short by

    delta = J M^-1 (clip(tau_cmd) - tau_cmd)        (eq 3: xddot = J M^-1 tau + ...)

and sigma = s - s(0) - z winds up by the integral of that shortfall: the linear reaching term
then asks for ever more torque, which is clipped again (on the Panda, sigma reached 2.8e5 in a
3.5 s run). Back-calculation (Astrom and Rundqwist 1989, "Integrator windup and how to avoid
it", ACC) feeds the shortfall into the integrand, z_dot = rate(e, edot, eddot_nominal + delta),
so sigma only integrates what the applied torque could have done: sigma_dot = T1 (Xi u_s + Psi)
as in eq 16 / eq 27 with u_s the part of the switching law that reached the arm.

A robot that also limits the torque's rate (libfranka's limitRate: |tau_k - tau_{k-1}| <= r T,
systems/torque_rate_limiter.py) takes more away than the clip: on the Panda at rest, eq 35's
disturbance alone makes ismc_bsp's integral wind up against the 1 N m per sample the limiter
lets through, and the arm reaches joint 6's velocity limit at 0.12 s (docs/stability.md). With
`rate_limit`, the controller runs its own copy of that deterministic limiter (the state tau_{k-1},
the torque sent over the last sample, from `initial`: the torque that holds the model still at
q0, as the robot's limiter starts) and delta counts what both take away.
"""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, Context, DiscreteValues, LeafSystem

from ftismc_drake.systems.task_space import TaskState, model_terms_size, unpack_model_terms
from ftismc_drake.systems.torque_rate_limiter import limit_rate


class ClippedAcceleration(LeafSystem):
    """delta = J M^-1 (clip(tau, -limit, limit) - tau), the task acceleration the clip takes away.

    Input  `task_state` (abstract `TaskState` of the controller's model: J, M).
    Input  `generalized_force` (n): the commanded tau, N m.
    Output `lost_acceleration` (d), m/s^2 (zero while no joint clips).

    With `rate_limit` (N m/s per joint) and `period` T (s): delta = J M^-1 (clip(tau_k) - tau) with
    tau_k = clamp(tau, tau_{k-1} - r T, tau_{k-1} + r T), the rate limiter's output; the
    discrete state tau_{k-1} starts at `initial` (N m) and is updated every T as the robot's
    limiter is (TorqueRateLimiter).
    """

    def __init__(self, task_dim: int, num_velocities: int, limit, rate_limit=None, period: float = 0.0,
                 initial=None):
        super().__init__()
        n = num_velocities
        self.limit = np.asarray(limit, dtype=float)
        if self.limit.shape != (n,) or not np.all(self.limit > 0):
            raise ValueError(f"ClippedAcceleration.limit: must be {n} positive torques (N m), got {self.limit.tolist()}")
        self._ts = self.DeclareAbstractInputPort("task_state", AbstractValue.Make(TaskState.zeros(task_dim, n)))
        self._tau = self.DeclareVectorInputPort("generalized_force", n)
        self._step = None
        if rate_limit is not None:
            rate = np.broadcast_to(np.asarray(rate_limit, dtype=float), (n,))
            start = np.asarray(initial if initial is not None else np.zeros(n), dtype=float)
            if not np.all(rate > 0) or not period > 0 or start.shape != (n,):
                raise ValueError(f"ClippedAcceleration: rate_limit must be > 0 N m/s per joint with period > 0 s and "
                                 f"{n} initial torques, got {rate.tolist()}, {period}, {start.tolist()}")
            self._step = rate * period
            self._last = self.DeclareDiscreteState(start)
            self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
        self.DeclareVectorOutputPort("lost_acceleration", task_dim, self._calc)

    def sent(self, context: Context) -> np.ndarray:
        """The torque the actuators apply this sample: rate-limited (when modelled), then clipped."""
        tau = self._tau.Eval(context)
        if self._step is not None:
            last = context.get_discrete_state(self._last).value()
            tau = limit_rate(tau, last, self._step)
        return np.clip(tau, -self.limit, self.limit)

    def _update(self, context: Context, discrete_state: DiscreteValues) -> None:
        tau, last = self._tau.Eval(context), context.get_discrete_state(self._last).value()
        discrete_state.set_value(self._last, limit_rate(tau, last, self._step))

    def _calc(self, context: Context, output: BasicVector) -> None:
        tau = self._tau.Eval(context)
        lost = self.sent(context) - tau
        if not np.any(lost):
            output.SetFromVector(np.zeros(output.size()))
            return
        ts = self._ts.Eval(context)
        output.SetFromVector(ts.J @ np.linalg.solve(ts.M, lost))


class TorqueShortfall(LeafSystem):
    """delta = J M^-1 (tau_applied - tau_cmd): the task acceleration the robot's limits (its
    rate limiter and clip, as the arm applies them) took from the command, for the admittance's
    anti-windup (control.admittance_anti_windup; docs/stability.md, sixth session).

    The conditioning technique (Hanus, Kinnaert and Henrotte 1987, "Conditioning technique, a
    general anti-windup and bumpless transfer method", Automatica 23(6)) replaces a saturated
    loop's reference by the "realizable" one, the reference under which the controller would have
    asked for what the actuators gave. Here an offset c of the admittance's reference takes up
    what the limits took, c'' = delta - 2 w c' - w^2 c (variable_admittance.py), while the
    reference's xddot_r, which the laws feed forward, leaves delta out: then e_ddot = xddot -
    (xddot_r + delta) = Xi u_cmd + Gamma + Psi - xddot_r, the error dynamics of an unlimited loop,
    so e = x - x_r does not grow while the torque is limited and the ISMC integral needs no
    anti-windup of its own (it would count delta twice); the arm's own motion under the limited
    torque is what the reference then follows, and c returns to zero once the limits let go.

    Input  `model_terms`: the controller model's J, M, ... (task_space.unpack_model_terms layout).
    Input  `commanded` (n): the controller's torque, N m.  Input `applied` (n): the torque the
    arm applies (the plant's net actuation), N m.
    Output `lost_acceleration` (d), m/s^2: zero while nothing is limited.
    """

    def __init__(self, task_dim: int, num_velocities: int):
        super().__init__()
        if task_dim < 1 or num_velocities < task_dim:
            raise ValueError(f"TorqueShortfall: needs 1 <= task_dim <= num_velocities, got {task_dim}, {num_velocities}")
        self._d, self._n = task_dim, num_velocities
        self._terms = self.DeclareVectorInputPort("model_terms", model_terms_size(task_dim, num_velocities))
        self._cmd = self.DeclareVectorInputPort("commanded", num_velocities)
        self._applied = self.DeclareVectorInputPort("applied", num_velocities)
        self.DeclareVectorOutputPort("lost_acceleration", task_dim, self._calc)

    def _calc(self, context: Context, output: BasicVector) -> None:
        lost = self._applied.Eval(context) - self._cmd.Eval(context)
        if not np.any(lost):
            output.SetFromVector(np.zeros(self._d))
            return
        terms = unpack_model_terms(self._terms.Eval(context)[:, None], self._d, self._n)
        output.SetFromVector(terms["J"][0] @ np.linalg.solve(terms["M"][0], lost))
