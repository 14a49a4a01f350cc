"""The port contract and execution modes shared by every task-space control law.

A law reads the controller model's `task_state` (from `TaskSpaceModel`) and the admittance
`reference` [x_r; xdot_r; xddot_r], and writes a task force u on `task_force`. Laws with an
integral state declare it through `_declare_integral`, which makes it a continuous state (for
Drake's error-controlled integrators) or a discrete state advanced by a periodic update at the
controller rate (what a real robot computer runs); the two share one `_integrand`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import (
    Context,
    ContinuousState,
    DiscreteValues,
    LeafSystem,
)

from ..task_space import TaskState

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

    @property
    def discrete(self) -> bool:
        return self.mode == "discrete"


@dataclass(frozen=True)
class Tracking:
    """The tracking error of one instant: e = x - x_r and its derivatives' known parts."""

    ts: TaskState
    e: np.ndarray
    edot: np.ndarray
    x_r: np.ndarray
    xdot_r: np.ndarray
    xddot_r: np.ndarray


class TaskSpaceLaw(LeafSystem):
    """Base of every task-space law (nominal or ISMC layer).

    Inputs:  `task_state` (abstract `TaskState`), `reference` (3d).
    Output:  `task_force` (d), declared by the subclass through `_declare_task_force`.
    """

    def __init__(self, task_dim: int, num_velocities: int, execution: Execution):
        super().__init__()
        self._d = task_dim
        self._n = num_velocities
        self._execution = execution
        self._task_port = self.DeclareAbstractInputPort(
            "task_state", AbstractValue.Make(TaskState.zeros(task_dim, num_velocities))
        )
        self._ref_port = self.DeclareVectorInputPort("reference", 3 * task_dim)
        self._z_size = 0
        self._z_group = None

    # ---- integral state -------------------------------------------------------------------
    def _declare_integral(self, size: int) -> None:
        self._z_size = size
        if self._execution.discrete:
            self._z_group = self.DeclareDiscreteState(size)
            self.DeclarePeriodicDiscreteUpdateEvent(
                self._execution.period, 0.0, self._euler_update
            )
        else:
            self.DeclareContinuousState(size)

    def _integral(self, context: Context) -> np.ndarray:
        if self._z_size == 0:
            return np.zeros(0)
        if self._z_group is not None:
            return context.get_discrete_state(self._z_group).value()
        return context.get_continuous_state_vector().CopyToVector()

    def _integrand(self, context: Context) -> np.ndarray:
        """Time derivative of the integral state; overridden by laws that have one."""
        raise NotImplementedError

    def _state_ticket(self):
        return self.xd_ticket() if self._execution.discrete else self.xc_ticket()

    def DoCalcTimeDerivatives(self, context: Context, derivatives: ContinuousState) -> None:
        # pydrake calls this override even for laws without continuous state.
        if self._z_size and self._z_group is None:
            derivatives.get_mutable_vector().SetFromVector(self._integrand(context))

    def _euler_update(self, context: Context, discrete_state: DiscreteValues) -> None:
        # Sampled-data integral: z[k+1] = z[k] + h f(t_k), as the controller computer does it.
        z = context.get_discrete_state(self._z_group).value()
        discrete_state.get_mutable_vector(self._z_group).SetFromVector(
            z + self._execution.period * self._integrand(context)
        )

    # ---- inputs -------------------------------------------------------------------------
    def _tracking(self, context: Context) -> Tracking:
        ts: TaskState = self._task_port.Eval(context)
        ref = self._ref_port.Eval(context)
        d = self._d
        x_r, xdot_r, xddot_r = ref[:d], ref[d : 2 * d], ref[2 * d :]
        return Tracking(ts, ts.x - x_r, ts.xdot - xdot_r, x_r, xdot_r, xddot_r)

    def _input_tickets(self) -> set:
        return {self._task_port.ticket(), self._ref_port.ticket()}

    def _declare_task_force(self, calc, extra_tickets: set = frozenset()) -> None:
        tickets = self._input_tickets() | set(extra_tickets)
        if self._z_size:
            tickets.add(self._state_ticket())
        self.DeclareVectorOutputPort(
            "task_force", self._d, lambda c, out: out.SetFromVector(calc(c)),
            prerequisites_of_calc=tickets,
        )

    @property
    def task_dim(self) -> int:
        return self._d


class NominalController(TaskSpaceLaw):
    """A nominal law u0 = f(task state, reference[, integral]); subclasses define `task_force`.

    Any system with this contract can sit under the ISMC layer (section 3.4, remark).
    """

    def __init__(self, task_dim: int, num_velocities: int, execution: Execution, integral: int = 0):
        super().__init__(task_dim, num_velocities, execution)
        if integral:
            self._declare_integral(integral)
        self._declare_task_force(self.task_force)

    def task_force(self, context: Context) -> np.ndarray:
        raise NotImplementedError

