"""Eq 10 with a damping (and mass) adapted online to the instability index, and, for the
energy-tank variant, every non-passive change of the admittance paid from a tank.

Adaptive (Dimeas and Aspragathos 2016, IEEE Trans. Haptics 9(2)): while the index I_s of
`instability_index.py` is above its critical value the damping rises towards max_damping, else
it returns to the nominal one; the mass follows the damping in proportion (the admittance keeps
its time constant k_m / k_b, as Dimeas and Aspragathos adapt both). Nothing bounds the energy
such changes inject: with xi_dot kept, a mass raised by dm adds dm |xi_dot|^2 / 2 to the filter's
kinetic energy.

Energy tank (Ferraguti, Talignani Landi, Sabattini, Bonfe, Fantuzzi and Secchi 2019, "A variable
admittance control strategy for stable physical human-robot interaction", IJRR 38(6)): a tank
of energy T, filled by what the admittance's damping dissipates (while T < T_max), pays for each
mass increase; a change that would take T below T_min is refused (the mass is held). Then
H + T, with H = (k_m |xi_dot|^2 + k_k |xi|^2) / 2 the filter's energy, never exceeds its initial
value plus the port's input: the variable filter stays passive.
"""

from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import BasicVector, Context, ContinuousState, DiscreteValues, LeafSystem

from ftismc_drake.util.validation import ConfigError, require_nonnegative, require_positive


@dataclass
class AdaptiveParams:
    """The adaptive admittance law (admittance.stabilizer "adaptive" or "energy_tank").

    critical_index: I_s above which the loop counts as oscillating (dimensionless).
    max_damping_ratio: the largest damping, as a multiple of admittance.damping (>= 1).
    rise_time: time constant of the damping's rise while oscillating, s.
    fall_time: time constant of its return to the nominal damping, s.
    scale_mass: the mass follows the damping (k_m / k_b kept) when true.
    """

    critical_index: float = 3.5
    max_damping_ratio: float = 10.0
    rise_time: float = 0.02
    fall_time: float = 2.0
    scale_mass: bool = True

    def validate(self, prefix: str) -> None:
        require_positive(f"{prefix}.critical_index", self.critical_index)
        require_positive(f"{prefix}.max_damping_ratio", self.max_damping_ratio)
        if self.max_damping_ratio < 1.0:
            raise ConfigError(f"{prefix}.max_damping_ratio", f"must be >= 1, got {self.max_damping_ratio}")
        require_positive(f"{prefix}.rise_time", self.rise_time)
        require_positive(f"{prefix}.fall_time", self.fall_time)


@dataclass
class EnergyTankParams:
    """The energy tank (admittance.stabilizer "energy_tank"), J.

    initial: T(0).  minimum: T_min, below which no change is paid.  maximum: T_max, above
    which the dissipated energy is no longer stored (a full tank cannot fund a large burst).
    """

    initial: float = 1.0
    minimum: float = 0.01
    maximum: float = 2.0

    def validate(self, prefix: str) -> None:
        for name in ("initial", "minimum", "maximum"):
            require_nonnegative(f"{prefix}.{name}", getattr(self, name))
        if not self.minimum < self.maximum:
            raise ConfigError(f"{prefix}.minimum", f"must be < maximum = {self.maximum}, got {self.minimum}")
        if not self.minimum <= self.initial <= self.maximum:
            raise ConfigError(f"{prefix}.initial", f"must be in [minimum, maximum] = [{self.minimum}, {self.maximum}], got {self.initial}")


def adapt_damping(damping: np.ndarray, nominal: np.ndarray, index: float, period: float,
                  params: AdaptiveParams, floor: float = 0.0) -> np.ndarray:
    """One sample of the damping law: first order towards max_damping_ratio * nominal while
    index > critical_index, towards nominal otherwise (exact for a held target); with `floor`
    (N s/m, lag_damping.py's b_req, capped there), the target is at least the floor, reached
    with rise_time while above the damping."""
    if index > params.critical_index:
        target, tau = params.max_damping_ratio * nominal, params.rise_time
    else:
        target, tau = nominal, params.fall_time
    if floor > 0.0:
        need = np.maximum(target, floor)
        tau = np.where(need > damping, params.rise_time, tau)
        target = need
    return target + (damping - target) * np.exp(-period / tau)


def tank_step(tank: float, mass: np.ndarray, new_mass: np.ndarray, damping: np.ndarray,
              xi_dot: np.ndarray, period: float, params: EnergyTankParams) -> tuple[float, np.ndarray]:
    """(tank, mass) after one sample: the change to new_mass costs dm |xi_dot|^2 / 2 per axis
    (a mass decrease refunds it); paid if the tank stays >= minimum, else the mass is held.
    Then the damping's dissipation over the sample, h k_b |xi_dot|^2, fills the tank up to maximum."""
    cost = 0.5 * float(np.sum((new_mass - mass) * xi_dot ** 2))
    if tank - cost >= params.minimum:
        tank, mass = tank - cost, new_mass
    fill = period * float(np.sum(damping * xi_dot ** 2))
    return min(params.maximum, tank + fill) if tank < params.maximum else tank, mass


class VariableAdmittance(LeafSystem):
    """k_m(t) xi'' + k_b(t) xi' + k_k xi = f_e per task axis, k_m and k_b adapted every
    `period` s from the instability index (and paid from the tank when `tank` is given).

    Input  `desired`: [x_d; xdot_d; xddot_d] (3d).  Input `force`: f_e (d), N.
    Input  `index`: I_s (1), from `InstabilityIndex`.
    Input  `damping_floor` (1), N s/m, with damping_floor=True: b_req of `LagDamping`.
    Input  `lost_acceleration` (d), m/s^2, with `return_rate` w > 0: delta of `TorqueShortfall`.
        The reference then carries an offset c (the realizable reference: anti_windup.py),
        c'' = delta - 2 w c' - w^2 c, which takes up what the torque limits took from the command
        and returns to zero, critically damped at w, once they let go; x_r = x_d + xi + c, with
        xddot_r = xddot_d + xi'' - 2 w c' - w^2 c (delta not fed forward). xi is eq 10's as before.
    Output `reference`: [x_r; xdot_r; xddot_r] (3d), as `AdmittanceFilter`'s.
    Output `gains`: [k_m (d); k_b (d)], kg and N s/m.  Output `tank`: T (1), J (0 without tank).
    Output `stored_energy` (1), J, with stored_energy=True: eq 10's H = (k_m |xi'|^2 + k_k |xi|^2) / 2
        per axis, summed (the offset c not counted: it is not eq 10's).
    With use_index=False the index is not read (the law's damping target stays the nominal one,
    as below the critical index): lag_damping without the adaptive law.
    Continuous state [xi; xi_dot] (2d) [; c; c_dot (2d) with return_rate], zero; discrete
    state [k_m (d); k_b (d); T].
    """

    def __init__(self, mass, damping, stiffness, period: float, params: AdaptiveParams,
                 tank: EnergyTankParams | None = None, damping_floor: bool = False, return_rate: float = 0.0,
                 stored_energy: bool = False, use_index: bool = True):
        super().__init__()
        self.mass0, self.damping0, self.stiffness = (np.asarray(a, dtype=float) for a in (mass, damping, stiffness))
        d = self.mass0.size
        for name in ("damping0", "stiffness"):
            if getattr(self, name).shape != (d,):
                raise ValueError(f"VariableAdmittance.{name}: must have {d} entries (as mass)")
        if not (np.all(self.mass0 > 0) and np.all(self.damping0 > 0)):
            raise ValueError("VariableAdmittance.mass, damping: must be > 0 on every axis")
        if not period > 0:
            raise ValueError(f"VariableAdmittance.period: must be > 0 s, got {period}")
        params.validate("VariableAdmittance.params")
        if tank is not None:
            tank.validate("VariableAdmittance.tank")
        self.period, self.params, self.tank = float(period), params, tank
        self._d = d
        self.use_index = bool(use_index)
        self._desired = self.DeclareVectorInputPort("desired", 3 * d)
        self._force = self.DeclareVectorInputPort("force", d)
        self._index = self.DeclareVectorInputPort("index", 1)
        self._floor = self.DeclareVectorInputPort("damping_floor", 1) if damping_floor else None
        if not (np.isfinite(return_rate) and return_rate >= 0):
            raise ValueError(f"VariableAdmittance.return_rate: must be >= 0 rad/s (0: no shortfall input), got {return_rate}")
        self.return_rate = float(return_rate)
        self._lost = self.DeclareVectorInputPort("lost_acceleration", d) if return_rate > 0 else None
        self.DeclareContinuousState(4 * d if self._lost is not None else 2 * d)
        self._gains = self.DeclareDiscreteState(
            np.concatenate([self.mass0, self.damping0, [tank.initial if tank else 0.0]]))
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._update)
        self.DeclareVectorOutputPort("reference", 3 * d, self._reference)
        ticket = {self.discrete_state_ticket(self._gains)}
        self.DeclareVectorOutputPort("gains", 2 * d, lambda c, o: o.SetFromVector(c.get_discrete_state(self._gains).value()[: 2 * d]),
                                     prerequisites_of_calc=ticket)
        self.DeclareVectorOutputPort("tank", 1, lambda c, o: o.SetAtIndex(0, c.get_discrete_state(self._gains)[2 * d]),
                                     prerequisites_of_calc=ticket)
        if stored_energy:
            self.DeclareVectorOutputPort("stored_energy", 1, lambda c, o: o.SetAtIndex(0, self.stored_energy(c)),
                                         prerequisites_of_calc={self.all_state_ticket()})

    def stored_energy(self, context: Context) -> float:
        """Eq 10's H = sum over the axes of (k_m xi'^2 + k_k xi^2) / 2, J (Ferraguti et al. 2019's H)."""
        d = self._d
        x = context.get_continuous_state_vector().CopyToVector()
        mass = context.get_discrete_state(self._gains).value()[:d]
        return 0.5 * float(mass @ x[d: 2 * d] ** 2 + self.stiffness @ x[:d] ** 2)

    def _accel(self, context: Context) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        d = self._d
        x = context.get_continuous_state_vector().CopyToVector()
        g = context.get_discrete_state(self._gains).value()
        xi, xi_dot = x[:d], x[d: 2 * d]
        # eq 10 with the held k_m(t_k), k_b(t_k).
        xi_ddot = (self._force.Eval(context) - g[d: 2 * d] * xi_dot - self.stiffness * xi) / g[:d]
        return xi, xi_dot, xi_ddot

    def _offset(self, context: Context) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(c, c_dot, the return's acceleration -2 w c_dot - w^2 c), the realizable reference's offset."""
        d, w = self._d, self.return_rate
        x = context.get_continuous_state_vector().CopyToVector()
        c, c_dot = x[2 * d: 3 * d], x[3 * d:]
        return c, c_dot, -2.0 * w * c_dot - w * w * c

    def DoCalcTimeDerivatives(self, context: Context, derivatives: ContinuousState) -> None:
        _, xi_dot, xi_ddot = self._accel(context)
        rates = [xi_dot, xi_ddot]
        if self._lost is not None:
            # Hanus et al. 1987's realizable reference: the offset moves as the limited arm could. delta is
            # not in the output's xddot_r, which the laws feed forward: through it the shortfall would come
            # back in the next command (a loop of gain -1 under the clip).
            _, c_dot, back = self._offset(context)
            rates += [c_dot, back + self._lost.Eval(context)]
        derivatives.get_mutable_vector().SetFromVector(np.concatenate(rates))

    def _reference(self, context: Context, output: BasicVector) -> None:
        xi, xi_dot, xi_ddot = self._accel(context)
        if self._lost is not None:
            c, c_dot, back = self._offset(context)
            xi, xi_dot, xi_ddot = xi + c, xi_dot + c_dot, xi_ddot + back
        output.SetFromVector(self._desired.Eval(context) + np.concatenate([xi, xi_dot, xi_ddot]))

    def _update(self, context: Context, discrete_state: DiscreteValues) -> None:
        d = self._d
        g = context.get_discrete_state(self._gains).value()
        mass, damping, tank = g[:d], g[d: 2 * d], g[2 * d]
        xi_dot = context.get_continuous_state_vector().CopyToVector()[d: 2 * d]
        floor = float(self._floor.Eval(context)[0]) if self._floor is not None else 0.0
        index = float(self._index.Eval(context)[0]) if self.use_index else 0.0
        damping = adapt_damping(damping, self.damping0, index, self.period, self.params, floor)
        new_mass = self.mass0 * damping / self.damping0 if self.params.scale_mass else self.mass0
        if self.tank is not None:
            tank, mass = tank_step(tank, mass, new_mass, damping, xi_dot, self.period, self.tank)
        else:
            mass = new_mass
        discrete_state.set_value(self._gains, np.concatenate([mass, damping, [tank]]))
