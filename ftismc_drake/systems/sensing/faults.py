"""Faults of the force signal the admittance filter reads, and the guard that handles them."""

from __future__ import annotations

import math

import numpy as np
from pydrake.systems.framework import BasicVector, Context, DiscreteValues, LeafSystem

from ftismc_drake.systems.monitor import RunStopped

FAULT_KINDS = ("none", "dropout", "saturation", "nan")
FAULT_POLICIES = ("hold", "decay", "stop")
# Status codes the guard outputs and the run's log keeps.
OK, DROPOUT, NAN, SATURATED = 0, 1, 2, 3
STATUS_NAMES = {DROPOUT: "dropout", NAN: "nan", SATURATED: "saturation"}


class SensorFault(LeafSystem):
    """Injects one fault into a force signal during [t_start, t_end) (what the sensor does).

    kind: "none"; "dropout" (no new sample arrives: `status` is 1); "saturation" (the
        signal is clipped at +-limit); "nan" (the signal is NaN).
    Input  `force` (d), N.  Output `measured` (d), N.  Output `status` (1): 1 while no new
    sample arrives, else 0 (a NaN or a clipped sample is not flagged by the sensor itself).
    """

    def __init__(self, d: int, kind: str, t_start: float, t_end: float, limit):
        super().__init__()
        if kind not in FAULT_KINDS:
            raise ValueError(f"kind must be one of {FAULT_KINDS}, got {kind!r}")
        if not t_end > t_start:
            raise ValueError(f"need t_end > t_start, got {t_start}, {t_end}")
        self.kind, self.t_start, self.t_end = kind, float(t_start), float(t_end)
        self.limit = np.asarray(limit, dtype=float)
        if self.limit.shape != (d,) or np.any(self.limit <= 0):
            raise ValueError(f"limit needs {d} positive entries, got {self.limit}")
        self._force = self.DeclareVectorInputPort("force", d)
        self.DeclareVectorOutputPort("measured", d, self._measured)
        self.DeclareVectorOutputPort("status", 1, self._status)

    def active(self, t: float) -> bool:
        return self.kind != "none" and self.t_start <= t < self.t_end

    def _measured(self, context: Context, output: BasicVector) -> None:
        f = self._force.Eval(context)
        if self.active(context.get_time()):
            if self.kind == "saturation":
                f = np.clip(f, -self.limit, self.limit)
            elif self.kind == "nan":
                f = np.full(f.size, np.nan)
        output.SetFromVector(f)

    def _status(self, context: Context, output: BasicVector) -> None:
        output.SetAtIndex(0, float(self.kind == "dropout" and self.active(context.get_time())))


class FaultGuard(LeafSystem):
    """Reads a force signal every `period` and passes it on, or applies `policy` to a sample
    that is missing (status 1) or not finite:

      hold:  keep the last good value;
      decay: the last good value times exp(-period / decay_time) per sample;
      stop:  stop the run (monitor.RunStopped) with a diagnostic; a saturated sample
             (|f_i| >= limit_i) stops it too (under hold and decay it passes, flagged).

    Input  `measured` (d), N; Input `status` (1).
    Output `force` (d), N: the guarded value, held between samples (zero until the first).
    Output `status` (1): 0 ok, 1 dropout, 2 NaN, 3 saturated, of the last sample.
    Discrete state: [force (d); status].
    """

    def __init__(self, d: int, period: float, policy: str, limit, decay_time: float):
        super().__init__()
        if policy not in FAULT_POLICIES:
            raise ValueError(f"policy must be one of {FAULT_POLICIES}, got {policy!r}")
        if not period > 0 or not decay_time > 0:
            raise ValueError(f"need period > 0 and decay_time > 0, got {period}, {decay_time}")
        self.policy, self.period = policy, float(period)
        self.limit = np.asarray(limit, dtype=float)
        self._decay = math.exp(-self.period / float(decay_time))
        self._d = d
        self._measured = self.DeclareVectorInputPort("measured", d)
        self._status_in = self.DeclareVectorInputPort("status", 1)
        state = self.DeclareDiscreteState(d + 1)
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._update)
        self.DeclareVectorOutputPort("force", d, lambda c, o: o.SetFromVector(c.get_discrete_state(state).value()[:d]),
                                     prerequisites_of_calc={self.discrete_state_ticket(state)})
        self.DeclareVectorOutputPort("status", 1, lambda c, o: o.SetAtIndex(0, c.get_discrete_state(state).value()[d]),
                                     prerequisites_of_calc={self.discrete_state_ticket(state)})

    def classify(self, f: np.ndarray, status: float) -> int:
        if status != 0.0:
            return DROPOUT
        if not np.all(np.isfinite(f)):
            return NAN
        if self.limit.size and np.any(np.abs(f) >= self.limit):
            return SATURATED
        return OK

    def _update(self, context: Context, discrete_state: DiscreteValues) -> None:
        d = self._d
        held = context.get_discrete_state(0).value()[:d]
        f = self._measured.Eval(context)
        code = self.classify(f, self._status_in.Eval(context)[0])
        if code != OK and self.policy == "stop":
            raise RunStopped(f"t = {context.get_time():.6g} s: force signal {STATUS_NAMES[code]}; "
                             "sensing.fault.policy stop ended the run")
        if code in (OK, SATURATED):
            value = f
        elif self.policy == "decay":
            value = self._decay * held
        else:
            value = held
        discrete_state.set_value(0, np.concatenate([value, [float(code)]]))
