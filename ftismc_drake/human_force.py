"""The human's push (eq 36), applied to the arm's end effector and reported in task space."""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import ExternallyAppliedSpatialForce, MultibodyPlant
from pydrake.systems.framework import BasicVector, Context, LeafSystem


def push_profile(t: float, t_on: float, t_off: float, ramp: float) -> float:
    """The eq 36 shape, normalised to peak 2: 1 - cos ramp up, hold at 2, 1 + cos ramp down.

    With t_on = 10, t_off = 21, ramp = 1 this is exactly eq 36 divided by a_i.
    """
    if t < t_on or t >= t_off:
        return 0.0
    if t < t_on + ramp:
        return 1.0 - np.cos(np.pi * (t - t_on) / ramp)
    if t < t_off - ramp:
        return 2.0
    return 1.0 + np.cos(np.pi * (t - (t_off - ramp)) / ramp)


class HumanForce(LeafSystem):
    """f_e(t) = a * push_profile(t) per task axis (eq 36).

    Output `task_force`: f_e in task coordinates (d), newtons; drives the admittance filter.
    Output `spatial_forces`: the same force as a list with one `ExternallyAppliedSpatialForce`
        at the end-effector point, for the plant's `applied_spatial_force` input.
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
        self.amplitudes = np.asarray(amplitudes, dtype=float)
        self.t_on, self.t_off, self.ramp = float(t_on), float(t_off), float(ramp)
        self._S = np.asarray(selector, dtype=float)
        F = plant.GetFrameByName(frame)
        body = F.body()
        # The applied point, expressed in the body frame.
        X_BF = F.GetFixedPoseInBodyFrame()
        self._body_index = body.index()
        self._p_BoBq_B = X_BF.multiply(np.asarray(point, dtype=float))
        d = self.amplitudes.size
        time = {self.time_ticket()}
        self.DeclareVectorOutputPort("task_force", d, self._calc_task, prerequisites_of_calc=time)
        self.DeclareAbstractOutputPort(
            "spatial_forces",
            lambda: AbstractValue.Make([ExternallyAppliedSpatialForce()]),
            self._calc_spatial,
            prerequisites_of_calc=time,
        )

    def evaluate(self, t: float) -> np.ndarray:
        """f_e(t) in task coordinates, newtons."""
        return self.amplitudes * push_profile(t, self.t_on, self.t_off, self.ramp)

    def _calc_task(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(self.evaluate(context.get_time()))

    def _calc_spatial(self, context: Context, output) -> None:
        force = ExternallyAppliedSpatialForce()
        force.body_index = self._body_index
        force.p_BoBq_B = self._p_BoBq_B
        force.F_Bq_W = SpatialForce(np.zeros(3), self._S.T @ self.evaluate(context.get_time()))
        output.set_value([force])
