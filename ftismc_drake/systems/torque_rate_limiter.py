"""A per-joint torque-rate limiter between a sampled controller and the arm, as libfranka's.

libfranka limits every torque command it sends by default: `franka::limitRate(kMaxTorqueRate,
tau_J, robot_state.tau_J_d)` in `ControlLoop::spinControl` (src/control_loop.cpp), with
`kMaxTorqueRate` = 1000 N m/s per joint (include/franka/rate_limiting.h) and the sample time
`kDeltaT` = 1 ms:

    tau_k = tau_{k-1} + clamp((tau_cmd_k - tau_{k-1}) / T, -r, r) T          (src/command_saturation.cpp)

i.e. |tau_k - tau_{k-1}| <= r T per joint, tau_{k-1} the last torque sent (not the last one
asked for). `TorqueRateLimiter` is that map at the controller's period T. Its discrete state is
tau_{k-1}; its output, with direct feedthrough, is tau_k = clamp(tau_cmd, tau_{k-1} - r T,
tau_{k-1} + r T), so a command within the limit passes through bit for bit and in the same
sample (no added delay). The state update at t_k takes the value the output held over the
sample just ended: Drake updates every discrete state at t_k from the values before the update,
when a zero-order hold upstream (the controllers') still outputs sample k-1. The update is
declared exactly as a `ZeroOrderHold`'s (period T, offset 0), so both fall at bit-identical
times: an offset of T would put k T + T one ulp off (k + 1) T for some k, and the limiter would
then read the new sample's command in its update. The first update (at the start, when the
hold still outputs its initial zero) therefore only marks the start and keeps tau_{-1}.

Before the first sample, tau_{-1} is `initial` (the station passes the arm's gravity torque at
q0, the torque that holds it still: libfranka's reference is robot_state.tau_J_d, the last
desired torque without gravity, which is zero when the loop starts, and the robot adds its own
gravity compensation; see docs/arms.md, "The torque-rate limit").

The state also counts, per joint, the samples whose command was limited and the peak of
|tau_cmd_k - tau_{k-1}| / (r T) (the requested rate over the limit), over the samples that have
ended; `statistics` reads them from a context.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
from pydrake.systems.framework import BasicVector, Context, DiscreteValues, LeafSystem


def limit_rate(command: np.ndarray, last: np.ndarray, step: np.ndarray) -> np.ndarray:
    """libfranka's limitRate: clamp(tau_cmd, tau_{k-1} - r T, tau_{k-1} + r T), step = r T (N m)."""
    # min(max(.)) is np.clip's own arithmetic, without its Python dispatch (called per sample).
    return np.minimum(np.maximum(command, last - step), last + step)


@dataclass(frozen=True)
class RateStatistics:
    """What a limiter saw over the samples that ended: per joint, the peak requested rate over
    the limit (|tau_cmd_k - tau_{k-1}| / (r T)) and the fraction of samples it limited (ratio > 1)."""

    samples: int
    peak_ratio: tuple[float, ...]
    limited_fraction: tuple[float, ...]


class TorqueRateLimiter(LeafSystem):
    """|tau_k - tau_{k-1}| <= rate_limit T per joint, at period T (module docstring).

    Input  `commanded`: the controller's torque, held over each sample (n), N m.
    Output `limited`: the torque sent on to the arm (n), N m.

    rate_limit: per joint, N m/s (> 0; inf: that joint is not limited).
    period: the controller's sample period T, s (> 0).
    initial: tau_{-1}, the torque before the first sample (n), N m.
    """

    def __init__(self, rate_limit: Sequence[float], period: float, initial: Sequence[float]):
        super().__init__()
        rate = np.asarray(rate_limit, dtype=float)
        start = np.asarray(initial, dtype=float)
        n = rate.size
        if n == 0 or not np.all(rate > 0.0):
            raise ValueError(f"TorqueRateLimiter: rate_limit must be > 0 N m/s per joint, got {list(rate)}")
        if not (np.isfinite(period) and period > 0.0):
            raise ValueError(f"TorqueRateLimiter: period must be > 0 s, got {period}")
        if start.size != n or not np.all(np.isfinite(start)):
            raise ValueError(f"TorqueRateLimiter: initial must be {n} finite torques, got {list(start)}")
        self._n = n
        self._step = rate * period  # r T: the largest change per sample, N m
        self.period = float(period)
        self._input = self.DeclareVectorInputPort("commanded", n)
        # [tau_{k-1} (n); limited-sample count (n); peak ratio (n); update count (1)]
        self._state = self.DeclareDiscreteState(np.concatenate([start, np.zeros(2 * n + 1)]))
        self.DeclareVectorOutputPort("limited", n, self._output, {self.discrete_state_ticket(self._state),
                                                                   self.input_port_ticket(self._input.get_index())})
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._update)

    def _limit(self, context: Context) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(tau_cmd, tau_{k-1}, the limited torque) of the sample the context is in."""
        u = self._input.Eval(context)
        last = context.get_discrete_state(self._state).value()[: self._n]
        return u, last, limit_rate(u, last, self._step)

    def _output(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(self._limit(context)[2])

    def _update(self, context: Context, discrete_state: DiscreteValues) -> None:
        n = self._n
        x = context.get_discrete_state(self._state).value()
        if x[3 * n] == 0.0:  # the start: no sample has ended yet
            discrete_state.get_mutable_vector(self._state).SetFromVector(np.concatenate([x[:3 * n], [1.0]]))
            return
        u, last, tau = self._limit(context)
        ratio = np.abs(u - last) / self._step
        new = np.concatenate([tau, x[n:2 * n] + (ratio > 1.0), np.maximum(x[2 * n:3 * n], ratio), x[3 * n:] + 1.0])
        discrete_state.get_mutable_vector(self._state).SetFromVector(new)

    def statistics(self, context: Context) -> RateStatistics:
        """The counts in this system's `context` (module docstring)."""
        n = self._n
        x = context.get_discrete_state(self._state).value()
        samples = max(0, int(x[3 * n]) - 1)
        fraction = x[n:2 * n] / samples if samples else np.zeros(n)
        return RateStatistics(samples, tuple(float(v) for v in x[2 * n:3 * n]), tuple(float(v) for v in fraction))
