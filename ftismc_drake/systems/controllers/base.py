"""The port contract and execution modes shared by every task-space control law.

A law reads the controller model's `task_state` (from `TaskSpaceModel`) and the admittance
`reference` [x_r; xdot_r; xddot_r], and writes a task force u on `task_force`. A law with an
integral state z declares it through `_declare_integral`: the law reads z on an `integral`
input and writes z_dot on an `integrand` output, and `controllers.build_controller` closes the
pair through a Drake integrator: `Integrator` (continuous state, for Drake's error-controlled
integrators) or `DiscreteTimeIntegrator` (forward Euler at the controller period, what a real
robot computer runs). The state therefore lives in Drake's C++ systems, and the laws themselves
are stateless output computations: no Python callback runs for derivatives or updates.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, NamedTuple

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import Context, LeafSystem, System
from pydrake.systems.primitives import DiscreteTimeIntegrator, Integrator

from ftismc_drake.systems.task_space import TaskState

MODES = ("continuous", "discrete")


@dataclass(frozen=True)
class Execution:
    """How a controller runs.

    mode: "continuous" (integral states are continuous states) or "discrete" (integral states
        are discrete states updated by forward Euler at `period`, outputs held in between).
    period: the controller's sample period in seconds (used in discrete mode).
    """

    mode: str = "continuous"
    period: float = 1e-3

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ValueError(f"Execution.mode: must be one of {', '.join(MODES)}, got {self.mode!r}")
        if not self.period > 0.0:
            raise ValueError(f"Execution.period: must be > 0 s, got {self.period}")

    @property
    def discrete(self) -> bool:
        return self.mode == "discrete"

    def integrator(self, size: int) -> System:
        """The Drake system that integrates a law's `integrand` into its `integral` in this mode:
        z[k+1] = z[k] + period * z_dot(t_k) in discrete mode (updated at t_k = k * period, as the
        controller computer does it), z_dot integrated by the simulator's integrator otherwise."""
        if self.discrete:
            return DiscreteTimeIntegrator(size, self.period)
        return Integrator(size)


class Tracking(NamedTuple):
    """The tracking error of one instant: e = x - x_r and its derivatives' known parts (arrays,
    one entry per task axis).

    For laws written with numpy; the shipped laws, elementwise except for Xi and Xi^-1, read
    the same quantities as `AxisTracking` (lists of floats) instead.
    """

    ts: TaskState
    e: np.ndarray
    edot: np.ndarray
    x_r: np.ndarray
    xdot_r: np.ndarray
    xddot_r: np.ndarray


class AxisTracking(NamedTuple):
    """`Tracking` as lists of Python floats, one entry per task axis: what the shipped laws
    read on their per-axis hot path (a float operation costs a fraction of a numpy call on a
    two- or three-element array)."""

    ts: TaskState
    e: list
    edot: list
    xdot: list
    Gamma: list
    x_r: list
    xdot_r: list
    xddot_r: list


class TaskSpaceLaw(LeafSystem):
    """Base of every task-space law (nominal or ISMC layer).

    Inputs:  `task_state` (abstract `TaskState`), `reference` (3d)[, `integral` (z)].
    Outputs: `task_force` (d), declared by the subclass through `_declare_task_force`
             [, `integrand` (z_dot), through `_declare_integrand`].
    """

    def __init__(self, task_dim: int, num_velocities: int):
        super().__init__()
        if not 1 <= task_dim <= num_velocities:
            raise ValueError(f"{type(self).__name__}: task_dim must be 1..num_velocities = {num_velocities}, "
                             f"got {task_dim}")
        self._d = task_dim
        self._n = num_velocities
        self._task_port = self.DeclareAbstractInputPort(
            "task_state", AbstractValue.Make(TaskState.zeros(task_dim, num_velocities))
        )
        self._ref_port = self.DeclareVectorInputPort("reference", 3 * task_dim)
        self._z_size = 0
        self._z_port = None
        self._memoize = True

    # ---- integral state -------------------------------------------------------------------
    def _declare_integral(self, size: int) -> None:
        """Declares the `integral` input z (size entries); pair it with `_declare_integrand`."""
        self._z_size = size
        self._z_port = self.DeclareVectorInputPort("integral", size)

    def _declare_integrand(self, calc: Callable[[Context], np.ndarray], tickets: set) -> None:
        """Declares the `integrand` output z_dot = calc(context), computed from `tickets` only."""
        self.DeclareVectorOutputPort(
            "integrand", self._z_size, lambda c, out: out.SetFromVector(calc(c)),
            prerequisites_of_calc=set(tickets),
        )

    def integral(self, context: Context) -> np.ndarray:
        """z, this law's integral state (empty for a law without one)."""
        if self._z_port is None:
            return np.zeros(0)
        return self._z_port.Eval(context)

    @property
    def integral_size(self) -> int:
        """Entries of the integral state z (0 for a law without one)."""
        return self._z_size

    # ---- inputs -------------------------------------------------------------------------
    def tracking(self, context: Context) -> Tracking:
        """The tracking error e = x - x_r and what a law needs with it, as numpy arrays."""
        ts: TaskState = self._task_port.Eval(context)
        ref = self._ref_port.Eval(context)
        d = self._d
        x_r, xdot_r = ref[:d], ref[d : 2 * d]
        return Tracking(ts, ts.x - x_r, ts.xdot - xdot_r, x_r, xdot_r, ref[2 * d :])

    def _axis_tracking(self, context: Context) -> AxisTracking:
        ts: TaskState = self._task_port.Eval(context)
        ref = self._ref_port.Eval(context).tolist()
        d = self._d
        x_r, xdot_r = ref[:d], ref[d : 2 * d]
        x, xdot, gamma = ts.axes
        return AxisTracking(ts, [a - b for a, b in zip(x, x_r)], [a - b for a, b in zip(xdot, xdot_r)],
                            xdot, gamma, x_r, xdot_r, ref[2 * d :])

    def _input_key(self, context: Context) -> tuple:
        """What this law's outputs are computed from, bit for bit: the TaskState (one object per
        state, `TaskSpaceModel` reuses it for the same state), the reference and z."""
        z = self._z_port.Eval(context).tobytes() if self._z_port is not None else b""
        return (self._task_port.Eval(context), self._ref_port.Eval(context).tobytes(), z)

    def _memoized(self, calc: Callable[[Context], np.ndarray], key: Callable[[Context], tuple]
                  ) -> Callable[[Context], np.ndarray]:
        """calc, reusing its last result while key(context) is unchanged: in continuous mode the
        error-controlled integrator invalidates Drake's cache between the log's evaluation at a
        step's end and the next step's first one, at the same state (docs/performance.md)."""
        last = [None, None]

        def cached(context: Context) -> np.ndarray:
            if not self._memoize:
                return calc(context)
            k = key(context)
            if last[0] is None or k != last[0]:
                last[1], last[0] = calc(context), k
            return last[1]

        return cached

    def set_memoize(self, memoize: bool) -> None:
        """Whether outputs reuse their last result for the same inputs (default True). Off under
        discrete execution (`build_controller`): the law is evaluated at the samples only, where
        Drake's cache computes each output once, and the key would cost a few input
        evaluations per sample for nothing. Either way the outputs are the same, bit for bit."""
        self._memoize = bool(memoize)

    def _input_tickets(self) -> set:
        return {self._task_port.ticket(), self._ref_port.ticket()}

    def _integral_tickets(self) -> set:
        return {self._z_port.ticket()} if self._z_port is not None else set()

    def _declare_task_force(self, calc, extra_tickets: set = frozenset()) -> None:
        tickets = self._input_tickets() | self._integral_tickets() | set(extra_tickets)
        self.DeclareVectorOutputPort(
            "task_force", self._d, lambda c, out: out.SetFromVector(calc(c)),
            prerequisites_of_calc=tickets,
        )

    @property
    def task_dim(self) -> int:
        return self._d


class NominalController(TaskSpaceLaw):
    """A nominal law u0 = f(task state, reference[, integral]); subclasses define `task_force`
    (reading `tracking(context)`) and, with an integral of `integral` entries, `integrand`
    (its z_dot; `task_force` reads z from `integral(context)`).

    Any system with this contract can sit under the ISMC layer (section 3.4, remark).
    """

    def __init__(self, task_dim: int, num_velocities: int, integral: int = 0):
        super().__init__(task_dim, num_velocities)
        if integral:
            self._declare_integral(integral)
            self._declare_integrand(self._memoized(self.integrand, self._input_key),
                                    self._input_tickets() | self._integral_tickets())
        self._declare_task_force(self._memoized(self.task_force, self._input_key))

    def integrand(self, context: Context) -> np.ndarray:
        """Time derivative of the integral state; overridden by laws that have one."""
        raise NotImplementedError

    def task_force(self, context: Context) -> np.ndarray:
        raise NotImplementedError
