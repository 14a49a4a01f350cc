"""The generalized-momentum observer of external joint torques (De Luca and Mattone 2003;
Haddadin, De Luca and Albu-Schaeffer 2017), and the task-space force it implies."""

from __future__ import annotations

import numpy as np
from pydrake.autodiffutils import AutoDiffXd, InitializeAutoDiff
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import BasicVector, Context, DiscreteValues, LeafSystem, State

from ftismc_drake.systems.task_space import TaskKinematics, TaskSelection


class ArmMomentumModel:
    """The model terms of a momentum-based observer of external joint torques, shared by the
    observers here: p = M(q) v, C^T v, and the momentum rate the model explains,
    pdot - tau_ext = tau + tau_known + tau_g + C^T v (Drake's convention M vdot + C v = tau_g
    + tau + tau_ext with Mdot = C + C^T). A subclass calls `_init_model` and declares the
    `_tau` and `_known` (or None) input ports."""

    def _init_model(self, plant: MultibodyPlant, task: TaskSelection) -> int:
        n = plant.num_velocities()
        if plant.num_positions() != n:
            raise ValueError("the momentum observer needs qdot = v (revolute or prismatic joints only)")
        self._plant, self._n = plant, n
        self._context = plant.CreateDefaultContext()
        self._plant_ad = plant.ToAutoDiffXd()
        self._context_ad = self._plant_ad.CreateDefaultContext()
        self._kin = TaskKinematics(plant, task)
        return n

    def momentum(self, qv: np.ndarray) -> np.ndarray:
        """p = M(q) v of the model."""
        self._plant.SetPositionsAndVelocities(self._context, qv)
        return self._plant.CalcMassMatrix(self._context) @ qv[self._n:]

    def coriolis_transpose_v(self, qv: np.ndarray) -> np.ndarray:
        """C(q, v)^T v = dT/dq at fixed v, T = v^T M(q) v / 2."""
        n = self._n
        self._plant_ad.SetPositions(self._context_ad, InitializeAutoDiff(qv[:n]))
        self._plant_ad.SetVelocities(self._context_ad, np.array([AutoDiffXd(float(v)) for v in qv[n:]]))
        return np.asarray(self._plant_ad.EvalKineticEnergy(self._context_ad).derivatives(), dtype=float)

    def momentum_rate(self, context: Context, qv: np.ndarray, r: np.ndarray) -> np.ndarray:
        """zdot = tau + tau_known + tau_g + C^T v + r (the model's pdot less tau_ext, plus r)."""
        self._plant.SetPositionsAndVelocities(self._context, qv)
        zdot = self._tau.Eval(context) + self._plant.CalcGravityGeneralizedForces(self._context)
        zdot = zdot + self.coriolis_transpose_v(qv) + r
        if self._known is not None:
            zdot = zdot + self._known.Eval(context)
        return zdot

    def force_from_residual(self, q: np.ndarray, r: np.ndarray) -> np.ndarray:
        """f_hat = pinv(J^T) r, N."""
        return np.linalg.pinv(self._kin.jacobian(q).T) @ r

    def _declare_sampled(self, n: int, d: int, sample_first: bool = False) -> None:
        """A sampled observer's state [z; r; f_hat; t of the last sample], its events and its two
        held outputs, `residual` (n) and `force_estimate` (d; none for d = 0, and no f_hat in
        the state). The subclass defines `_sample` (a discrete update) and, for `sample_first`,
        `_sample_first` (an unrestricted update, which Drake runs before the discrete updates of
        the same instant)."""
        self._discrete = self.DeclareDiscreteState(2 * n + d + 1)
        # Offset 0, as the controller's samples: event times computed from another offset
        # can differ from them by a rounding error, and a torque that changes exactly at
        # the sample would then be read on the wrong side of the change. The sample at
        # the start time integrates nothing (no period has ended; see `_sample`).
        if sample_first:
            self.DeclarePeriodicUnrestrictedUpdateEvent(self.period, 0.0, self._sample_first)
        else:
            self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._sample)
        self.DeclareInitializationDiscreteUpdateEvent(self._start_sampled)
        ticket = {self.discrete_state_ticket(self._discrete)}
        held = lambda lo, hi: lambda c, o: o.SetFromVector(c.get_discrete_state(self._discrete).value()[lo:hi])  # noqa: E731
        self.DeclareVectorOutputPort("residual", n, held(n, 2 * n), prerequisites_of_calc=ticket)
        if d:
            self.DeclareVectorOutputPort("force_estimate", d, held(2 * n, 2 * n + d), prerequisites_of_calc=ticket)

    def _start_sampled(self, context: Context, discrete_state: DiscreteValues) -> None:
        """A sampled observer's state at initialization: [p(0) = M(q0) v0; zeros; t0] (its
        subclass reads the measured state from the `_state` port)."""
        n = self._n
        value = np.zeros(discrete_state.get_vector(0).size())
        value[:n] = self.momentum(self._state.Eval(context))
        value[-1] = context.get_time()
        discrete_state.set_value(0, value)


class MomentumObserver(LeafSystem, ArmMomentumModel):
    """r = K_O (p - z), zdot = tau + tau_known + tau_g + C^T v + r, z(0) = p(0), p = M(q) v.

    With Drake's convention M vdot + C v = tau_g + tau + tau_ext, pdot = tau + tau_g + C^T v
    + tau_ext (Mdot = C + C^T), so rdot = K_O (tau_ext - tau_known - r): r is tau_ext -
    tau_known through a first-order lag of time constant 1/K_O per joint. C^T v is the
    gradient of the kinetic energy in q at fixed v (Lagrange: pdot = dT/dq + tau + tau_g +
    tau_ext), taken with Drake's AutoDiffXd plant. The estimated task force is
    f_hat = pinv(J^T) r (least squares on a redundant arm).

    With `period` h > 0 the observer runs as a robot's does, sampled: at t_k = k h (k >= 1)
    it first integrates the period just ended, z_k = z_{k-1} + h (tau_[k-1,k) + tau_known +
    tau_g + C^T v_k + r_{k-1}), with tau_[k-1,k) the torque the actuators held over it (its
    input at t_k, exact for a zero-order-hold controller), then forms r_k = K_O (p_k - z_k) and
    f_hat_k (stable for K_O h < 2). Integrating the next period with the last torque instead
    would be one sample late, and a switching controller's torque changes sign every sample:
    with ismc_bsp that alone costs ~8 N of error. The outputs hold r_k and f_hat_k until the
    next sample. With period 0 the integral state is continuous and the outputs are live.

    plant: the controller's model of the arm (a robot's observer has no other).
    gain: K_O per joint, 1/s (one value for all joints, or n).
    period: sample period, s (0: continuous).
    with_known_torque: declare Input `known_torque` (n), a modelled joint torque (e.g. a
        friction model) that is not to be reported as external.
    force_estimate: False: no `force_estimate` output, and f_hat is never computed (the
        robot's own estimator, whose status carries the residual only: f_hat's pseudo-inverse
        was ~40 % of its sample's CPU, docs/robot.md).
    sample_first: sampled only: take the sample at t_k before every other discrete update at
        t_k (a Drake unrestricted update, which the simulator handles first), so a sampled
        controller reads r_k at t_k, as a robot's controller reads the status the robot formed
        at t_k (the robot's own estimator, `sensing.force: robot_estimate`). False: with the
        other updates, which then read r_{k-1}, as a controller reads its own observer.

    Input  `plant_state`: [q; v] measured.
    Input  `generalized_force`: tau (n), the joint torque the actuators apply, N m.
    Output `residual`: r (n), N m.
    Output `force_estimate`: f_hat (d), N (unless `force_estimate` is False).
    State: z (n), N m s (continuous); sampled: [z; r_k; f_hat_k; t_k] (discrete; [z; r_k; t_k]
        without the force estimate).
    """

    def __init__(self, plant: MultibodyPlant, task: TaskSelection, gain, with_known_torque: bool = False,
                 period: float = 0.0, sample_first: bool = False, force_estimate: bool = True):
        super().__init__()
        n = self._init_model(plant, task)
        gain = np.asarray(gain, dtype=float).ravel()
        if gain.size == 1:
            gain = np.full(n, gain[0])
        if gain.size != n or np.any(gain <= 0) or not np.all(np.isfinite(gain)):
            raise ValueError(f"gain needs 1 or {n} positive entries, got {gain.tolist()}")
        if not period >= 0 or (period > 0 and np.any(gain * period >= 2.0)):
            raise ValueError(f"period must be >= 0 with K_O period < 2, got {period} for gains {gain.tolist()}")
        self.gain, self.period = gain, float(period)
        self._state = self.DeclareVectorInputPort("plant_state", 2 * n)
        self._tau = self.DeclareVectorInputPort("generalized_force", n)
        self._known = self.DeclareVectorInputPort("known_torque", n) if with_known_torque else None
        d = task.dim if force_estimate else 0
        self._with_force = bool(force_estimate)
        if self.period > 0:
            self._declare_sampled(n, d, sample_first)
            return
        self.DeclareContinuousState(n)
        prerequisites = {self.xc_ticket(), self._state.ticket()}
        self.DeclareVectorOutputPort("residual", n, self._calc_residual, prerequisites_of_calc=prerequisites)
        if d:
            self.DeclareVectorOutputPort("force_estimate", d, self._calc_force, prerequisites_of_calc=prerequisites)
        self.DeclareInitializationUnrestrictedUpdateEvent(self._start)

    def _start(self, context: Context, state: State) -> None:
        state.get_mutable_continuous_state().SetFromVector(self.momentum(self._state.Eval(context)))

    def _sample(self, context: Context, discrete_state: DiscreteValues) -> None:
        discrete_state.set_value(0, self._sampled(context))

    def _sample_first(self, context: Context, state: State) -> None:
        state.get_mutable_discrete_state(self._discrete).SetFromVector(self._sampled(context))

    def _sampled(self, context: Context) -> np.ndarray:
        """[z_k; r_k; f_hat_k; t_k] at the sample t_k (the class docstring)."""
        n = self._n
        qv = self._state.Eval(context)
        held = context.get_discrete_state(self._discrete).value()
        t = context.get_time()
        z = held[:n] + (t - held[-1]) * self.momentum_rate(context, qv, held[n : 2 * n])
        r = self.gain * (self.momentum(qv) - z)
        if not self._with_force:
            return np.concatenate([z, r, [t]])
        return np.concatenate([z, r, self.force_from_residual(qv[:n], r), [t]])

    def _residual(self, context: Context) -> np.ndarray:
        qv = self._state.Eval(context)
        return self.gain * (self.momentum(qv) - context.get_continuous_state_vector().CopyToVector())

    def _calc_residual(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(self._residual(context))

    def _calc_force(self, context: Context, output: BasicVector) -> None:
        q = self._state.Eval(context)[: self._n]
        output.SetFromVector(self.force_from_residual(q, self._residual(context)))

    def DoCalcTimeDerivatives(self, context: Context, derivatives) -> None:
        if self.period > 0:
            return
        qv = self._state.Eval(context)
        derivatives.get_mutable_vector().SetFromVector(self.momentum_rate(context, qv, self._residual(context)))
