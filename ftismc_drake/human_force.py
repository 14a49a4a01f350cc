"""The human's push (eq 36), applied to the arm's end effector and reported in task space."""

from __future__ import annotations

import math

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
        return 1.0 - math.cos(math.pi * (t - t_on) / ramp)
    if t < t_off - ramp:
        return 2.0
    return 1.0 + math.cos(math.pi * (t - (t_off - ramp)) / ramp)


class HumanForce(LeafSystem):
    """f_e(t) = a * push_profile(t) per task axis (eq 36).

    Output `task_force`: f_e in task coordinates (d), newtons; drives the admittance filter.
    Output `spatial_forces`: the same force as a list with one `ExternallyAppliedSpatialForce`
        at the end-effector point, for the plant's `applied_spatial_force` input.

    Both outputs are evaluated at every derivative evaluation (the plant and the admittance
    filter need them), so the calcs reuse preallocated objects. No Drake primitive produces
    the plant's abstract spatial-force list, and Drake's `SymbolicVectorSystem` cannot be
    stateless in a continuous diagram (it rejects CalcTimeDerivatives), hence Python here.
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
        self._ST_a = self._S.T @ self.amplitudes  # world force per unit profile
        F = plant.GetFrameByName(frame)
        # The applied point, expressed in the body frame. One force object serves every calc:
        # set_value copies it into the port's value.
        self._force = ExternallyAppliedSpatialForce()
        self._force.body_index = F.body().index()
        self._force.p_BoBq_B = F.GetFixedPoseInBodyFrame().multiply(np.asarray(point, dtype=float))
        self._zero3 = np.zeros(3)
        self._force.F_Bq_W = SpatialForce(self._zero3, self._zero3)
        self._forces = [self._force]
        # The last profile value each output was built for (values depend on p only).
        self._task_p, self._task_f = 0.0, self.amplitudes * 0.0
        self._spatial_p = 0.0
        d = self.amplitudes.size
        time = {self.time_ticket()}
        self.DeclareVectorOutputPort("task_force", d, self._calc_task, prerequisites_of_calc=time)
        self.DeclareAbstractOutputPort(
            "spatial_forces",
            lambda: AbstractValue.Make([self._force]),
            self._calc_spatial,
            prerequisites_of_calc=time,
        )

    def _profile(self, t: float) -> float:
        return push_profile(t, self.t_on, self.t_off, self.ramp)

    def evaluate(self, t: float) -> np.ndarray:
        """f_e(t) in task coordinates, newtons."""
        return self.amplitudes * self._profile(t)

    def _calc_task(self, context: Context, output: BasicVector) -> None:
        p = self._profile(context.get_time())
        if p != self._task_p:  # the profile is constant for 28 of the paper's 30 s
            self._task_p, self._task_f = p, self.amplitudes * p
        output.SetFromVector(self._task_f)

    def _calc_spatial(self, context: Context, output) -> None:
        p = self._profile(context.get_time())
        if p != self._spatial_p:
            # S^T (a p) = (S^T a) p: the same force from one small product.
            self._spatial_p = p
            self._force.F_Bq_W = SpatialForce(self._zero3, self._ST_a * p)
        output.set_value(self._forces)
