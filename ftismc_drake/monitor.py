"""Watching a run: a `Simulator.set_monitor` callback that stops it with a plain diagnostic.

After every simulator step the monitor checks
  - the continuous state of the diagram (the arm, the admittance filter, continuous-mode
    controller states) for NaN/Inf;
  - with `arm.torque_limit` set and `safety.torque_limit_action: fail`, the commanded torque
    against the limit;
and, at most once per `safety.monitor_period` of simulated time (each costs microseconds that
add up over a run's tens of thousands of steps, and what they catch does not come and go
within one step),
  - every discrete state (a NaN there reaches the arm's continuous state through the held
    torque within one controller period anyway) and the commanded torque for NaN/Inf;
  - the smallest singular value of the simulated arm's task Jacobian against
    `safety.monitor_singularity_margin` (Xi = J M^-1 J^T, which every law inverts, becomes
    singular with J);
and returns EventStatus.Failed naming the time, the controller and the quantity. `simulate()`
turns that (and any integrator failure) into a run marked "failed" whose logs end there.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.systems.framework import Context, Diagram, EventStatus

from .preflight import smallest_singular_value
from .scenario import Scenario

# Errors that AdvanceTo raises for a run that went wrong (rather than for a bug in the caller):
# Drake's integrator and monitor failures (RuntimeError), and a law's own arithmetic on a
# diverged state (numpy raises LinAlgError from solve on a singular Xi, for one).
RUN_FAILURES = (RuntimeError, ArithmeticError, np.linalg.LinAlgError)


def _fmt(v) -> str:
    return "[" + ", ".join(f"{float(c):.4g}" for c in v) + "]"


def _nonfinite_states(system, root: Context) -> list[str]:
    """Path names (and which state) of the leaf systems whose state holds NaN or Inf."""
    if isinstance(system, Diagram):
        return [where for sub in system.GetSystems() for where in _nonfinite_states(sub, root)]
    found = []
    context = system.GetMyContextFromRoot(root)
    name = system.GetSystemPathname()
    if context.num_continuous_states() and not np.all(np.isfinite(context.get_continuous_state_vector().CopyToVector())):
        found.append(f"{name} (continuous state)")
    for group in range(context.num_discrete_state_groups()):
        if not np.all(np.isfinite(context.get_discrete_state(group).value())):
            found.append(f"{name} (discrete state {group})")
    return found


class RunMonitor:
    """The monitor of one run of a `BuiltDiagram`; `failure` holds the diagnostic once it fired.

    Usage: `simulator.set_monitor(RunMonitor(scenario, built))`.
    """

    def __init__(self, scenario: Scenario, built):
        self.failure: str | None = None
        self._built = built
        self._diagram = built.diagram
        self._plant = built.plant
        self._kin = built.kinematics
        self._tau_port = built.controller.GetOutputPort("generalized_force")
        self._sigma_floor = scenario.safety.monitor_singularity_margin
        limit = scenario.arm.torque_limit
        self._limit = (np.asarray(limit, dtype=float)
                       if limit and scenario.safety.torque_limit_action == "fail" else None)
        self._period = scenario.safety.monitor_period
        self._next_check = -np.inf
        self._contexts = None  # (root, plant, controller) contexts, found on the first call

    def _stop(self, context: Context, quantity: str) -> EventStatus:
        self.failure = f"t = {context.get_time():.6g} s, controller {self._built.controller_name}: {quantity}"
        return EventStatus.Failed(self._diagram, self.failure)

    def __call__(self, root: Context) -> EventStatus:
        if self._contexts is None or self._contexts[0] is not root:
            self._contexts = (root, self._plant.GetMyContextFromRoot(root),
                              self._built.controller.GetMyContextFromRoot(root))
        _, plant_context, ctrl_context = self._contexts
        # A sum is finite exactly when every entry is (barring an overflow, which the full
        # search tells apart).
        total = float(root.get_continuous_state_vector().CopyToVector().sum())
        periodic = root.get_time() >= self._next_check
        if periodic:
            for group in range(root.num_discrete_state_groups()):
                total += float(root.get_discrete_state(group).value().sum())
        if not math.isfinite(total):
            where = _nonfinite_states(self._diagram, root)
            if where:
                return self._stop(root, f"NaN or Inf in the state of {', '.join(where)}")
        tau = None
        if periodic:
            self._next_check = root.get_time() + self._period
            tau = self._tau_port.Eval(ctrl_context)
            if not np.all(np.isfinite(tau)):
                return self._stop(root, f"NaN or Inf in the commanded joint torque tau = {_fmt(tau)} N m")
            q = self._plant.GetPositions(plant_context)
            sigma = smallest_singular_value(self._kin.jacobian(q))
            if sigma < self._sigma_floor:
                return self._stop(
                    root,
                    f"the arm's task Jacobian is near singular at q = {_fmt(q)} rad: smallest singular value "
                    f"{sigma:.3g} m/rad < safety.monitor_singularity_margin = {self._sigma_floor:g}",
                )
        if self._limit is not None:
            tau = self._tau_port.Eval(ctrl_context) if tau is None else tau
            over = np.abs(tau) > self._limit
            if np.any(over):
                j = int(np.argmax(over))
                return self._stop(
                    root,
                    f"commanded torque of joint {j} is {tau[j]:.4g} N m, beyond arm.torque_limit = "
                    f"{self._limit[j]:g} N m (safety.torque_limit_action: fail)",
                )
        return EventStatus.Succeeded()

    def describe(self, context: Context, err: BaseException) -> str:
        """The diagnostic of a run that AdvanceTo ended with `err`."""
        if self.failure is not None:
            return self.failure
        return describe_failure(context, self._built.controller_name, err)


def describe_failure(context: Context, controller: str, err: BaseException) -> str:
    """One line for an error raised out of AdvanceTo: the integrator's or a law's."""
    text = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
    kind = "integration failed" if isinstance(err, RuntimeError) else f"{type(err).__name__} in a system"
    return f"t = {context.get_time():.6g} s, controller {controller}: {kind}: {text}"
