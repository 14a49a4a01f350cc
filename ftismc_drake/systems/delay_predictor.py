"""Prediction across the command's delay: the state the arm will be in when the command acts.

A controller behind drake-franka-driver acts one sample late (`command_delay.py`): the torque
it computes from status k is applied over [t_k+1, t_k+2), while over [t_k, t_k+1) the arm feels
the command it sent before. The classic remedy for a known input delay is to feed the law the
state predicted over the delay, from the model and the commands already in flight, so that the
delayed loop sees what an undelayed one would (the predictor of Smith 1957 for a known plant,
in the state-prediction form of Artstein 1982 and Manitius and Olbrot 1979, "Finite spectrum
assignment for systems with delays", IEEE TAC 24(4)). `DelayPredictor` is that prediction for
an arm: N steps of semi-implicit Euler at the sample period of the controller's own model,
each with the torque the robot will apply in that sample (the command in flight, through the
copy of libfranka's rate limit the robot applies) and the external torque held. The reference
is advanced over the same N h by its own derivatives (`reference_shift`).
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import BasicVector, Context, DiscreteValues, LeafSystem

from ftismc_drake.systems.torque_rate_limiter import limit_rate


def reference_shift(task_dim: int, horizon: float) -> np.ndarray:
    """The matrix that takes [x_r; xdot_r; xddot_r] (3d) at t to its second-order Taylor
    prediction at t + horizon: [x_r + T xdot_r + T^2/2 xddot_r; xdot_r + T xddot_r; xddot_r]."""
    if not (math.isfinite(horizon) and horizon >= 0.0):
        raise ValueError(f"reference_shift: horizon must be >= 0 s, got {horizon}")
    I, Z = np.eye(task_dim), np.zeros((task_dim, task_dim))
    T = float(horizon)
    return np.block([[I, T * I, 0.5 * T * T * I], [Z, I, T * I], [Z, Z, I]])


class DelayPredictor(LeafSystem):
    """x_hat(t_k + N h) from x(t_k) and the N commands in flight (module docstring).

    Over [t_j, t_j+1) the robot applies c_(j-N), the command computed at t_(j-N) (`initial` for
    j < N, before any command, as `CommandDelay` holds), through libfranka's rate limit when
    `rate_limit` is given (its state a_(j-1) starting at `initial`, as `TorqueRateLimiter`).
    At t_k the commands c_(k-N), ..., c_(k-2) are this system's state and c_(k-1) is the
    controller's held output (its zero-order hold still outputs sample k-1 then; Drake updates
    every discrete state from the values before the update). Each of the N steps is

        a = limit_rate(c, a, r h);  vdot = f(q, v, a, tau_ext);  v += h vdot;  q += h qdot(q, v)

    with f the model plant's forward dynamics (its time derivatives: the mass matrix, bias,
    gravity, joint damping and its actuators' effort limits), tau_ext held at its value at t_k.

    plant: the controller's finalised continuous model of the arm (an actuation input and an
        applied generalized force input, as `make_model_plant` makes).
    period: h, the controller's sample period, s (> 0).
    samples: N, the delay predicted across, in periods (>= 1).
    initial: the torque applied before any command (n), N m: the gravity torque at q0.
    rate_limit: the robot's torque-rate limit per joint, N m/s (n, > 0), or None for none.
    external: whether the `torque_external` input is declared (the robot's estimate of the
        external joint torque, held over the prediction); without it the prediction leaves
        external forces out.

    Input  `plant_state`: [q; v] measured at t_k.
    Input  `commanded`: the controller's held torque output (n), N m.
    Input  `torque_external`: (with `external`) the external joint torque (n), N m.
    Output `state_predicted`: [q; v] predicted at t_k + N h.
    State: [c_(k-N) ... c_(k-2) ((N - 1) n); a_(k-1) (n); 1 once a sample ended]; with N = 1 on
        an arm whose q-dot is v, a second group [vdot_0 (n); M^-1 (n n); a_0 (n); tau_ext,0 (n);
        1 once set]: the model's step taken ahead (below).

    With N = 1 (an arm whose q-dot is v) the model's forward dynamics are evaluated in the
    update, not in the output: the update at t_k takes x_hat(t_k+1) (this output) and keeps
    vdot_0 = f(x_hat, a_k, tau_ext(t_k)) and M(x_hat)^-1; the output at t_k+1 is then
    vdot = vdot_0 + M^-1 (a_k+1 - a_k + tau_ext(t_k+1) - tau_ext(t_k)), exact in the torques (vdot
    is affine in them below the effort limits) and evaluated at the predicted state instead of
    the measured one (they differ by the prediction's own error). serve computes the update
    after sending its command, so the model's cost leaves the path from status to command.
    """

    def __init__(self, plant: MultibodyPlant, period: float, samples: int, initial: Sequence[float],
                 rate_limit: Sequence[float] | None = None, external: bool = False):
        super().__init__()
        n, nq = plant.num_velocities(), plant.num_positions()
        start = np.asarray(initial, dtype=float)
        if not (math.isfinite(period) and period > 0.0):
            raise ValueError(f"DelayPredictor: period must be > 0 s, got {period}")
        if isinstance(samples, bool) or int(samples) != samples or samples < 1:
            raise ValueError(f"DelayPredictor: samples must be an integer >= 1, got {samples!r}")
        if start.shape != (n,) or not np.all(np.isfinite(start)):
            raise ValueError(f"DelayPredictor: initial must be {n} finite torques, got {start.tolist()}")
        if plant.num_actuated_dofs() != n:
            raise ValueError(f"DelayPredictor: the plant must actuate all {n} joints, it actuates {plant.num_actuated_dofs()}")
        self._step = None
        if rate_limit is not None:
            rate = np.asarray(rate_limit, dtype=float)
            if rate.shape != (n,) or not np.all(rate > 0.0):
                raise ValueError(f"DelayPredictor: rate_limit must be {n} rates > 0 N m/s, got {rate.tolist()}")
            self._step = rate * period
        self.period, self.samples, self._n, self._nq = float(period), int(samples), n, nq
        self._plant = plant
        self._qdot_is_v = plant.IsVelocityEqualToQDot()  # revolute arms: skip the map per step
        self._model = plant.CreateDefaultContext()
        self._actuation = plant.get_actuation_input_port().FixValue(self._model, np.zeros(n))
        self._applied = plant.get_applied_generalized_force_input_port().FixValue(self._model, np.zeros(n))
        self._state_in = self.DeclareVectorInputPort("plant_state", nq + n)
        self._command = self.DeclareVectorInputPort("commanded", n)
        self._external = self.DeclareVectorInputPort("torque_external", n) if external else None
        queue = np.tile(start, self.samples - 1)
        self._state = self.DeclareDiscreteState(np.concatenate([queue, start, [0.0]]))
        self._ahead = self.samples == 1 and self._qdot_is_v
        tickets = {self.all_input_ports_ticket(), self.discrete_state_ticket(self._state)}
        if self._ahead:
            self._lin = self.DeclareDiscreteState(np.zeros(n * n + 3 * n + 1))
            tickets.add(self.discrete_state_ticket(self._lin))
        self._predicted = self.DeclareVectorOutputPort("state_predicted", nq + n, self._output, tickets)
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._update)

    def _in_flight(self, context: Context) -> tuple[np.ndarray, np.ndarray]:
        """(the commands applied over the next N samples, oldest first (N, n); a_(k-1))."""
        n = self._n
        x = context.get_discrete_state(self._state).value()
        applied = x[-1 - n:-1]
        newest = self._command.Eval(context) if x[-1] != 0.0 else applied
        if self.samples == 1:
            return newest[np.newaxis], applied
        return np.vstack([x[: (self.samples - 1) * n].reshape(self.samples - 1, n), newest]), applied

    def _output(self, context: Context, output: BasicVector) -> None:
        state, (commands, applied) = self._state_in.Eval(context), self._in_flight(context)
        external = self._external.Eval(context) if self._external is not None else None
        if self._ahead:
            lin = context.get_discrete_state(self._lin).value()
            if lin[-1] != 0.0:
                n, nq, h = self._n, self._nq, self.period
                vdot0, minv = lin[:n], lin[n:n + n * n].reshape(n, n)
                a0, ext0 = lin[n + n * n:2 * n + n * n], lin[2 * n + n * n:3 * n + n * n]
                a = self._next_applied(commands[0], applied)
                change = a - a0 + (external - ext0 if external is not None else 0.0)
                v = state[nq:] + h * (vdot0 + minv @ change)
                output.SetFromVector(np.concatenate([state[:nq] + h * v, v]))  # semi-implicit Euler
                return
        output.SetFromVector(self.predict(state, commands, applied, external))

    def predict(self, state: np.ndarray, commands: np.ndarray, applied: np.ndarray,
                torque_external: np.ndarray | None = None) -> np.ndarray:
        """[q; v] after len(commands) samples from `state`, the robot applying each command in
        turn through the rate limit from `applied` (the class docstring's step)."""
        external = np.zeros(self._n) if torque_external is None else torque_external
        h, nq = self.period, self._nq
        x, a = state, applied
        for c in commands:
            a = self._next_applied(c, a)
            v = x[nq:] + h * self._acceleration(x, a, external)
            qdot = v if self._qdot_is_v else self._plant.MapVelocityToQDot(self._model, v)
            x = np.concatenate([x[:nq] + h * qdot, v])  # semi-implicit Euler
        return x

    def _next_applied(self, command: np.ndarray, applied: np.ndarray) -> np.ndarray:
        """The torque the robot applies for `command` after `applied`: libfranka's rate limit."""
        return command if self._step is None else limit_rate(command, applied, self._step)

    def _acceleration(self, state: np.ndarray, torque: np.ndarray, external: np.ndarray) -> np.ndarray:
        """vdot of the model at [q; v] = `state` under `torque` and `external` (N m); the model's
        context is left at that state."""
        self._applied.GetMutableData().get_mutable_value().SetFromVector(external)
        self._actuation.GetMutableData().get_mutable_value().SetFromVector(torque)
        self._plant.SetPositionsAndVelocities(self._model, state)
        return self._plant.EvalTimeDerivatives(self._model).CopyToVector()[self._nq:]

    def _update(self, context: Context, discrete_state: DiscreteValues) -> None:
        n = self._n
        x = context.get_discrete_state(self._state).value()
        if x[-1] == 0.0:  # the start: the hold still outputs its initial zero; `initial` stays in flight
            discrete_state.get_mutable_vector(self._state).SetFromVector(np.concatenate([x[:-1], [1.0]]))
            return
        commands, applied = self._in_flight(context)
        # The sample that begins now applies c_(k-N): the limiter's state moves on by it.
        a = self._next_applied(commands[0], applied)
        discrete_state.get_mutable_vector(self._state).SetFromVector(np.concatenate([commands[1:].ravel(), a, [1.0]]))
        if self._ahead:  # the model's step for the next output, at the state this one predicts
            external = self._external.Eval(context) if self._external is not None else np.zeros(self._n)
            vdot0 = self._acceleration(self._predicted.Eval(context), a, external)
            minv = np.linalg.inv(self._plant.CalcMassMatrix(self._model))
            discrete_state.get_mutable_vector(self._lin).SetFromVector(np.concatenate([vdot0, minv.ravel(), a, external, [1.0]]))
