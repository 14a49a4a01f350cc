"""Time-domain passivity observer and controller at the human-robot port.

Hannaford and Ryu 2002 ("Time-domain passivity control of haptic interfaces", IEEE Trans.
Robot. Autom. 18(1)); Ryu, Kwon and Hannaford 2004 ("Stable teleoperation with time-domain
passivity control", IEEE Trans. Robot. Autom. 20(2)). The observer sums the energy that the
port (the force the admittance reads, the end effector's measured velocity) has absorbed; while
that sum is negative (the robot has given out more energy than it took in), the controller
injects the damping that dissipates the deficit within one sample, by taking alpha v off the
force the admittance filter reads.

The force read may lag the true one by a known first-order lag tau_l: the momentum observer's
estimate obeys r_dot = K_O (f - r) (De Luca and Mattone 2005), so f = r + r_dot / K_O, and the
port's true power is f . v = r . v + (r_dot / K_O) . v. The observer of the force read alone
sees r . v, which stays near zero while the lag's negative damping (about K_h / K_O against a
stiff hand) gives the person energy; with `lag` = tau_l it sums h (r_k + tau_l (r_k - r_{k-1}) / h) . v_k,
the power of the force the read lags behind (the difference enters the energy sum only, where
its noise averages out, never the force path).
"""

from dataclasses import dataclass

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import BasicVector, Context, DiscreteValues, LeafSystem

from ftismc_drake.systems.task_space import TaskKinematics, TaskSelection
from ftismc_drake.util.validation import require_nonnegative, require_positive


@dataclass
class PassivityParams:
    """The passivity controller (admittance.stabilizer "passivity"; docs/stability.md).

    max_damping: cap on the injected damping alpha, N s/m (alpha = -W / (h |v|^2) is unbounded
        as |v| -> 0; the cap is what a real actuator can render).
    min_speed: port speed below which no damping is injected, m/s (the same division by ~0).
    lag_compensation: with the momentum observer's estimate, the observed energy counts the
        observer's lag 1/K_O (module docstring); false: the force read as it is (Hannaford and Ryu).
    """

    max_damping: float = 500.0
    min_speed: float = 1e-4
    lag_compensation: bool = True

    def validate(self, prefix: str) -> None:
        require_positive(f"{prefix}.max_damping", self.max_damping)
        require_nonnegative(f"{prefix}.min_speed", self.min_speed)


def observed_energy(energy: float, force: np.ndarray, velocity: np.ndarray, period: float, lag: float = 0.0,
                    previous: np.ndarray | None = None) -> float:
    """W_k of the observer alone (Hannaford and Ryu 2002, eq 7, with the lag term of
    `passivity_step`), J."""
    energy = energy + period * float(force @ velocity)
    if lag and previous is not None:
        energy += lag * float((force - previous) @ velocity)
    return energy


def passivity_step(energy: float, force: np.ndarray, velocity: np.ndarray, period: float,
                   max_damping: float, min_speed: float, lag: float = 0.0,
                   previous: np.ndarray | None = None) -> tuple[float, float]:
    """One sample of the observer and controller: (energy after the sample, alpha).

    Observer (Hannaford and Ryu 2002, eq 7): W_k = W_{k-1} + h f_k . v_k; with `lag` tau_l and
    the previous sample's force, W_k = W_{k-1} + h f_k . v_k + tau_l (f_k - f_{k-1}) . v_k
    (the power of f + tau_l f_dot, the force a first-order lag tau_l turned into f).
    Controller (eq 9, Ryu et al. 2004 eq 10): alpha_k = -W_k / (h |v_k|^2) while W_k < 0, capped
    at max_damping; the energy it dissipates, h alpha_k |v_k|^2, is added back to W_k.
    """
    energy = observed_energy(energy, force, velocity, period, lag, previous)
    speed2 = float(velocity @ velocity)
    alpha = 0.0
    if energy < 0.0 and speed2 > min_speed * min_speed:
        alpha = min(max_damping, -energy / (period * speed2))
        energy += period * alpha * speed2
    return energy, alpha


class PortVelocity(LeafSystem):
    """xdot = J(q) v of the task point, from the measured joint state.

    Input `plant_state` ([q; v], 2n).  Output `velocity` (d), m/s.
    """

    def __init__(self, plant: MultibodyPlant, task: TaskSelection):
        super().__init__()
        self._kin = TaskKinematics(plant, task)
        self._n = plant.num_positions()
        self._state = self.DeclareVectorInputPort("plant_state", plant.num_positions() + plant.num_velocities())
        self.DeclareVectorOutputPort("velocity", task.dim, self._calc)

    def _calc(self, context: Context, output: BasicVector) -> None:
        qv = self._state.Eval(context)
        output.SetFromVector(self._kin.jacobian(qv[: self._n]) @ qv[self._n:])


class PassivityController(LeafSystem):
    """The observer and controller, sampled every `period` s, as a robot's controller runs it.

    Input  `force` (d), N: the force the admittance would read (sensed or estimated).
    Input  `velocity` (d), m/s: the port velocity (`PortVelocity`).
    Output `force` (d), N: f - alpha_k v (alpha held between samples, f and v read live, so the
        force path gains no delay).
    Output `energy` (1), J: W_k, the observed energy (zero or positive after the controller).
    Output `damping` (1), N s/m: alpha_k.
    Discrete state: [W; alpha; f_{k-1} (d)], zero at the start (the port at rest holds no
    energy, and the force read is zero before the human takes hold).
    lag: tau_l, s, the first-order lag of the force read behind the true force (0: none).
    """

    def __init__(self, d: int, period: float, params: PassivityParams, lag: float = 0.0):
        super().__init__()
        if not period > 0:
            raise ValueError(f"PassivityController.period: must be > 0 s, got {period}")
        if not lag >= 0:
            raise ValueError(f"PassivityController.lag: must be >= 0 s, got {lag}")
        params.validate("PassivityController")
        self.period, self.params, self.lag = float(period), params, float(lag)
        self._force = self.DeclareVectorInputPort("force", d)
        self._velocity = self.DeclareVectorInputPort("velocity", d)
        self._state = self.DeclareDiscreteState(2 + d)
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._update)
        ticket = {self.discrete_state_ticket(self._state)}
        self.DeclareVectorOutputPort("force", d, self._output)
        self.DeclareVectorOutputPort("energy", 1, lambda c, o: o.SetAtIndex(0, c.get_discrete_state(self._state)[0]),
                                     prerequisites_of_calc=ticket)
        self.DeclareVectorOutputPort("damping", 1, lambda c, o: o.SetAtIndex(0, c.get_discrete_state(self._state)[1]),
                                     prerequisites_of_calc=ticket)

    def _update(self, context: Context, discrete_state: DiscreteValues) -> None:
        p = self.params
        x = context.get_discrete_state(self._state).value()
        force = self._force.Eval(context)
        energy, alpha = passivity_step(x[0], force, self._velocity.Eval(context), self.period, p.max_damping,
                                       p.min_speed, self.lag, x[2:])
        discrete_state.set_value(self._state, np.concatenate([[energy, alpha], force]))

    def _output(self, context: Context, output: BasicVector) -> None:
        alpha = context.get_discrete_state(self._state)[1]
        output.SetFromVector(self._force.Eval(context) - alpha * self._velocity.Eval(context))
