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


class CommandDelay(LeafSystem):
    """tau_applied over [t_k, t_k+1) = tau_cmd sampled at t_k (the value held over [t_k-1, t_k)).

    Drake updates every discrete state at t_k from the values before the update, when the
    controller's zero-order hold still outputs sample k-1: this hold's update takes that value,
    so what the arm feels over sample k is the command the controller computed at k-1. The
    update is declared as a `ZeroOrderHold`'s (period, offset 0), so it falls at bit-identical
    times with the controller's samples.

    n: the number of joints.  period: the controller's sample period, s (> 0).
    initial: the torque over the first sample, before any command (n), N m.

    Input  `commanded`: the controller's torque, held over each sample (n), N m.
    Output `delayed`: the torque applied (n), N m.  State: [that torque; 1 once a sample ended].
    """

    def __init__(self, n: int, period: float, initial: Sequence[float]):
        super().__init__()
        start = np.asarray(initial, dtype=float)
        if not (math.isfinite(period) and period > 0.0):
            raise ValueError(f"CommandDelay: period must be > 0 s, got {period}")
        if start.shape != (n,) or not np.all(np.isfinite(start)):
            raise ValueError(f"CommandDelay: initial must be {n} finite torques, got {start.tolist()}")
        self.period, self._n = float(period), n
        self._input = self.DeclareVectorInputPort("commanded", n)
        # [the torque held (n); 1 once the first sample has ended]
        self._state = self.DeclareDiscreteState(np.concatenate([start, [0.0]]))
        self.DeclareVectorOutputPort("delayed", n, lambda c, o: o.SetFromVector(c.get_discrete_state(self._state).value()[:n]),
                                     {self.discrete_state_ticket(self._state)})
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._update)

    def _update(self, context: Context, discrete_state: DiscreteValues) -> None:
        # The update at the start (no sample has ended: the controller's hold still outputs its
        # initial zero) keeps `initial` for the first period, as a robot without a command holds itself.
        started = context.get_discrete_state(self._state).value()[self._n] != 0.0
        held = self._input.Eval(context) if started else context.get_discrete_state(self._state).value()[: self._n]
        discrete_state.get_mutable_vector(self._state).SetFromVector(np.concatenate([held, [1.0]]))
