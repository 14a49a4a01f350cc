"""The human's push (eq 36), applied to the arm's end effector and reported in task space."""

from __future__ import annotations

import math

import numpy as np
import pydrake.symbolic as sym
from pydrake.common.value import AbstractValue
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import ExternallyAppliedSpatialForce, MultibodyPlant
from pydrake.systems.framework import Context, Diagram, DiagramBuilder, LeafSystem

from ftismc_drake.systems.symbolic_system import output_function


def push_profile(t: float, t_on: float, t_off: float, ramp: float) -> float:
    """The eq 36 shape, normalised to peak 2: 1 - cos ramp up, hold at 2, 1 + cos ramp down.

    With t_on = 10, t_off = 21, ramp = 1 this is exactly eq 36 divided by a_i.
    """
    if t < t_on or t >= t_off:
        return 0.0
    if t < t_on + ramp:
        return 1.0 - math.cos(math.pi * (t - t_on) / ramp)
    if t < t_off - ramp:
        return 2.0
    return 1.0 + math.cos(math.pi * (t - (t_off - ramp)) / ramp)


def push_profile_expression(t: sym.Variable, t_on: float, t_off: float, ramp: float) -> sym.Expression:
    """`push_profile` as a Drake expression of the time variable t (eq 36 / a_i).

    Same branch conditions and the same floating-point operations in the same order: Drake keeps
    (pi (t - t_on)) / ramp as written and t - t_on as -t_on + t, so it evaluates to the same
    double as `push_profile`.
    """
    t_on, t_off, ramp = float(t_on), float(t_off), float(ramp)
    up_end, down_start = t_on + ramp, t_off - ramp
    up = 1.0 - sym.cos(math.pi * (t - t_on) / ramp)
    down = 1.0 + sym.cos(math.pi * (t - down_start) / ramp)
    hold_or_down = sym.if_then_else(t < down_start, sym.Expression(2.0), down)
    up_or_rest = sym.if_then_else(t < up_end, up, hold_or_down)
    return sym.if_then_else(sym.logical_or(t < t_on, t >= t_off), sym.Expression(0.0), up_or_rest)


class TaskForceToSpatialForces(LeafSystem):
    """A task-space force as the plant's list of externally applied spatial forces.

    Input  `task_force`: f (d), newtons, along the task axes that `selector` picks.
    Output `spatial_forces`: a list with one `ExternallyAppliedSpatialForce`, force S^T f (world
        frame, N) and no torque, at `point` (m, in `frame`) of the plant's body.

    Evaluated at every derivative evaluation (the plant needs it). No C++ Drake system produces
    that abstract list, so this is the one Python callback of the human force; it rebuilds the
    force only when f changes (f is constant for 28 of the paper's 30 s).
    """

    def __init__(self, plant: MultibodyPlant, frame: str, point, selector: np.ndarray):
        super().__init__()
        self._ST = np.asarray(selector, dtype=float).T
        d = self._ST.shape[1]
        F = plant.GetFrameByName(frame)
        # The applied point, expressed in the body frame. One force object serves every calc:
        # set_value copies it into the port's value.
        self._force = ExternallyAppliedSpatialForce()
        self._force.body_index = F.body().index()
        self._force.p_BoBq_B = F.GetFixedPoseInBodyFrame().multiply(np.asarray(point, dtype=float))
        self._zero3 = np.zeros(3)
        self._force.F_Bq_W = SpatialForce(self._zero3, self._zero3)
        self._forces = [self._force]
        self._last = np.zeros(d).tobytes()  # the f the force object holds, as bytes: a cheap compare
        self._f_port = self.DeclareVectorInputPort("task_force", d)
        self.DeclareAbstractOutputPort(
            "spatial_forces",
            lambda: AbstractValue.Make([self._force]),
            self._calc,
            prerequisites_of_calc={self._f_port.ticket()},
        )

    def _calc(self, context: Context, output) -> None:
        f = self._f_port.Eval(context)
        key = f.tobytes()
        if key != self._last:
            self._last = key
            self._force.F_Bq_W = SpatialForce(self._zero3, self._ST @ f)
        output.set_value(self._forces)


class HumanForce(Diagram):
    """f_e(t) = a * push_profile(t) per task axis (eq 36).

    Output `task_force`: f_e in task coordinates (d), newtons; drives the admittance filter.
    Output `spatial_forces`: the same force as a list with one `ExternallyAppliedSpatialForce`
        at the end-effector point, for the plant's `applied_spatial_force` input.

    Both outputs are evaluated at every derivative evaluation (the plant and the admittance
    filter need them). f_e(t) is a Drake `SymbolicVectorSystem` (named "eq36") that evaluates
    in C++; a `TaskForceToSpatialForces` (named "to_spatial_force") turns it into the plant's
    list ("eq36" carries the placeholder state of `symbolic_system`). The amplitudes and times
    are fixed at construction.
    """

    def __init__(
        self,
        plant: MultibodyPlant,
        frame: str,
        point,
        selector: np.ndarray,
        amplitudes,
        t_on: float,
        t_off: float,
        ramp: float,
    ):
        super().__init__()
        rows = np.asarray(selector).shape[0]
        if np.size(amplitudes) != rows:
            raise ValueError(f"HumanForce.amplitudes: must have {rows} entries (one per task axis), "
                             f"got {np.size(amplitudes)}")
        if not plant.HasFrameNamed(frame):
            raise ValueError(f"HumanForce.frame: no frame {frame!r} in the plant")
        if not (ramp > 0.0 and t_off >= t_on + 2.0 * ramp):
            raise ValueError(f"HumanForce: needs ramp > 0 and t_off >= t_on + 2 ramp, got t_on = {t_on}, "
                             f"t_off = {t_off}, ramp = {ramp}")
        self._amplitudes = np.array(amplitudes, dtype=float)
        self._amplitudes.flags.writeable = False  # the expression below was built from these
        self._t_on, self._t_off, self._ramp = float(t_on), float(t_off), float(ramp)
        t = sym.Variable("t")
        profile = push_profile_expression(t, self._t_on, self._t_off, self._ramp)
        builder = DiagramBuilder()
        f_e = [a * profile for a in self._amplitudes]  # eq 36
        eq36 = builder.AddNamedSystem("eq36", output_function(f_e, time=t))
        spatial = builder.AddNamedSystem(
            "to_spatial_force", TaskForceToSpatialForces(plant, frame, point, selector)
        )
        builder.Connect(eq36.get_output_port(), spatial.GetInputPort("task_force"))
        builder.ExportOutput(eq36.get_output_port(), "task_force")
        builder.ExportOutput(spatial.GetOutputPort("spatial_forces"), "spatial_forces")
        builder.BuildInto(self)

    @property
    def amplitudes(self) -> np.ndarray:
        """a per task axis, newtons (read-only)."""
        return self._amplitudes

    @property
    def t_on(self) -> float:
        """Start of the push, s."""
        return self._t_on

    @property
    def t_off(self) -> float:
        """End of the push, s."""
        return self._t_off

    @property
    def ramp(self) -> float:
        """Duration of each cosine ramp, s."""
        return self._ramp

    def evaluate(self, t: float) -> np.ndarray:
        """f_e(t) in task coordinates, newtons."""
        return self._amplitudes * push_profile(t, self._t_on, self._t_off, self._ramp)
