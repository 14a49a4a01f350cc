"""A one-sample delay of the torque command, as drake-franka-driver applies it.

drake-franka-driver's torque callback (franka_driver.cc, `DoTorqueControl`) publishes the
status of tick k and then polls LCM without waiting (`handleTimeout(0)`): the command that
answers status k cannot be there yet, so the tick applies the newest command that arrived
before, the answer to status k-1. A controller that answers every status within a period
therefore acts one sample late. `CommandDelay` is that delay inside one diagram: a
zero-order hold at the controller's period whose output is the command sampled at the tick
before. It is Drake's `ZeroOrderHold` with a nonzero initial value (pydrake's starts from
zero; a robot without a command yet holds itself, so `initial` is the torque that holds the
arm at its start).
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np
from pydrake.systems.framework import Context, DiscreteValues, LeafSystem


def checked_link(system: str, n: int, period: float, initial: Sequence[float]) -> np.ndarray:
    """`initial` as an array, after a link system's one-line checks of its period and initial."""
    start = np.asarray(initial, dtype=float)
    if not (math.isfinite(period) and period > 0.0):
        raise ValueError(f"{system}: period must be > 0 s, got {period}")
    if start.shape != (n,) or not np.all(np.isfinite(start)):
        raise ValueError(f"{system}: initial must be {n} finite torques, got {start.tolist()}")
    return start


class CommandDelay(LeafSystem):
    """tau_applied over [t_k, t_k+1) = tau_cmd sampled at t_k (the value held over [t_k-1, t_k));
    with `samples` N, the value held over [t_k-N, t_k-N+1).

    Drake updates every discrete state at t_k from the values before the update, when the
    controller's zero-order hold still outputs sample k-1: this hold's update takes that value,
    so what the arm feels over sample k is the command the controller computed at k-1. The
    update is declared as a `ZeroOrderHold`'s (period, offset 0), so it falls at bit-identical
    times with the controller's samples.

    n: the number of joints.  period: the controller's sample period, s (> 0).
    initial: the torque over the first `samples` periods, before any command (n), N m.
    samples: the delay in periods (>= 1): 1 is the driver's; more, a controller that misses
        its deadline by that many periods (a study of latency, not a driver's behaviour).
    late_fraction: with `samples` 1, the share of samples (0 <= p < 1) whose command comes too late for its tick:
        the sample keeps applying what it applied before (the driver's newest command is then
        the older one), and the late command is never applied (the next sample takes the newest).
        Drawn per sample k from numpy's default generator seeded with [seed, k], so a sample's
        draw does not depend on how the run got there.
    seed: the draws' seed (>= 0).

    Input  `commanded`: the controller's torque, held over each sample (n), N m.
    Output `delayed`: the torque applied (n), N m.
    State: [the torques of the last `samples` periods, oldest first (samples n); 1 once a
        sample ended].
    """

    def __init__(self, n: int, period: float, initial: Sequence[float], samples: int = 1,
                 late_fraction: float = 0.0, seed: int = 0):
        super().__init__()
        start = checked_link("CommandDelay", n, period, initial)
        if isinstance(samples, bool) or int(samples) != samples or samples < 1:
            raise ValueError(f"CommandDelay: samples must be an integer >= 1, got {samples!r}")
        if not 0.0 <= late_fraction < 1.0 or (late_fraction > 0.0 and samples != 1):
            raise ValueError(f"CommandDelay: late_fraction must be in [0, 1), with samples 1, got {late_fraction!r}")
        if isinstance(seed, bool) or int(seed) != seed or seed < 0:
            raise ValueError(f"CommandDelay: seed must be an integer >= 0, got {seed!r}")
        self.period, self._n, self.samples = float(period), n, int(samples)
        self.late_fraction, self.seed = float(late_fraction), int(seed)
        self._input = self.DeclareVectorInputPort("commanded", n)
        self._state = self.DeclareDiscreteState(np.concatenate([np.tile(start, self.samples), [0.0]]))
        self.DeclareVectorOutputPort("delayed", n, lambda c, o: o.SetFromVector(c.get_discrete_state(self._state).value()[:n]),
                                     {self.discrete_state_ticket(self._state)})
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._update)

    def _update(self, context: Context, discrete_state: DiscreteValues) -> None:
        x = context.get_discrete_state(self._state).value()
        # The update at the start (no sample has ended: the controller's hold still outputs its
        # initial zero) keeps `initial`, as a robot without a command holds itself.
        if x[-1] == 0.0:
            discrete_state.get_mutable_vector(self._state).SetFromVector(np.concatenate([x[:-1], [1.0]]))
            return
        if self.late_fraction > 0.0 and self.is_late(round(context.get_time() / self.period)):
            return  # the command for this tick is late: the tick applies what the last one did
        discrete_state.get_mutable_vector(self._state).SetFromVector(
            np.concatenate([x[self._n:-1], self._input.Eval(context), [1.0]]))

    def is_late(self, k: int) -> bool:
        """Whether sample k's command comes too late (`late_fraction`)."""
        return bool(np.random.default_rng([self.seed, k]).random() < self.late_fraction)


class ReplayedCommandDelay(LeafSystem):
    """The driver's link with each answer's lateness replayed: tick k applies the newest command
    c_j (k - window <= j <= k - 1) whose answer came back within (k - j) periods of its status
    (age a_j < (k - j) h), as drake-franka-driver applies the newest command it has received;
    with none, what tick k-1 applied. Ages in time (a_j < h) give `CommandDelay`'s one sample.

    `ages` are the seconds from status j to its command, per controller sample j (as `ftismc
    serve --out` records them: serve.npz's `age`); a sample beyond them, or NaN, is answered in
    time, and inf is never answered (a status serve dropped). A command older than `window`
    samples is never applied (the driver's expiry is 100 ms; the window is the state's size).

    n, period, initial: as `CommandDelay`'s (samples 1).
    ages: seconds per sample (>= 0, NaN or inf).  window: the commands kept, samples (>= 1).

    Input  `commanded`: the controller's torque, held over each sample (n), N m.
    Output `delayed`: the torque applied (n), N m.
    State: [c_(k-window) ... c_(k-1) (window n); the torque applied (n); the sample index of
        that command, -1 for `initial`; 1 once a sample ended].
    """

    def __init__(self, n: int, period: float, initial: Sequence[float], ages: Sequence[float], window: int = 32):
        super().__init__()
        start = checked_link("ReplayedCommandDelay", n, period, initial)
        age = np.asarray(ages, dtype=float)
        if age.ndim != 1 or np.any(age[~np.isnan(age)] < 0.0):
            raise ValueError("ReplayedCommandDelay: ages must be one list of seconds >= 0 (NaN: in time, inf: never)")
        if isinstance(window, bool) or int(window) != window or window < 1:
            raise ValueError(f"ReplayedCommandDelay: window must be an integer >= 1, got {window!r}")
        self.period, self._n, self.window = float(period), n, int(window)
        # Samples to wait per status: the answer to j is there at tick k when a_j < (k - j) h
        # (inf stays inf: never).
        self._wait = np.floor(age / self.period) + 1.0
        self._wait[np.isnan(age)] = 1.0
        self._input = self.DeclareVectorInputPort("commanded", n)
        self._state = self.DeclareDiscreteState(np.concatenate([np.zeros(self.window * n), start, [-1.0, 0.0]]))
        self.DeclareVectorOutputPort("delayed", n, self._output, {self.discrete_state_ticket(self._state)})
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._update)

    def _output(self, context: Context, output) -> None:
        w, n = self.window, self._n
        output.SetFromVector(context.get_discrete_state(self._state).value()[w * n:(w + 1) * n])

    def wait(self, j: int) -> float:
        """The ticks status j's answer takes to arrive (1: in time), inf if never."""
        return float(self._wait[j]) if j < self._wait.size else 1.0

    def _update(self, context: Context, discrete_state: DiscreteValues) -> None:
        w, n = self.window, self._n
        x = context.get_discrete_state(self._state).value()
        if x[-1] == 0.0:  # the start: `initial` over the first period, as CommandDelay
            discrete_state.get_mutable_vector(self._state).SetFromVector(np.concatenate([x[:-1], [1.0]]))
            return
        k = round(context.get_time() / self.period)
        buffer = np.concatenate([x[n:w * n], self._input.Eval(context)])  # c_(k-w) ... c_(k-1)
        applied, index = x[w * n:(w + 1) * n], x[(w + 1) * n]
        for j in range(k - 1, max(k - w, 0) - 1, -1):  # newest first
            if j <= index:
                break  # nothing newer than what is applied has arrived
            if self.wait(j) <= k - j:
                applied, index = buffer[(j - k + w) * n:(j - k + w + 1) * n], float(j)
                break
        discrete_state.get_mutable_vector(self._state).SetFromVector(np.concatenate([buffer, applied, [index, 1.0]]))
