"""The damping the force read's lag asks for, from the coupled stiffness estimated online.

A force read that lags the true force by a first-order lag tau_l (the momentum observer's 1/K_O:
r_dot = K_O (f - r), De Luca and Mattone 2005) turns a stiff hand's spring f = -K_h x into
r ~ f - tau_l f_dot = -K_h x + tau_l K_h x_dot: a negative damping K_h tau_l at the port, so eq 10
coupled to the hand is unstable unless k_b exceeds about K_h tau_l (docs/sensing.md's linear
model; `studies.stability.linear_prediction`). Tsumugiwa, Yokogawa and Hara 2002 ("Variable
impedance control based on estimation of human arm stiffness for human-robot cooperative
calligraphic task", ICRA) set the admittance's damping in proportion to the human arm's
stiffness estimated online; here the estimate is the least-squares slope of the force read's
increments against the port's velocity, with exponential forgetting (time constant T_f):

    N_k = lambda N_{k-1} - (f_k - f_{k-1}) . v_k,   D_k = lambda D_{k-1} + h |v_k|^2,
    K_hat_k = max(0, N_k / D_k),                      lambda = exp(-h / T_f)

(f_dot = -K_h v for a spring, so N / D is K_h). With `estimate_drift` the regression has an
intercept per axis, f_k - f_{k-1} = -K h v_k + c (weighted least squares with a constant
regressor and exponential forgetting, as in Astrom and Wittenmark, "Adaptive Control", 1995),
so K_hat is the ratio of the weighted covariances of the increments and the velocity:

    K_hat_k = max(0, (N_k + S_df . S_v / S_1) / max(D_k - h |S_v|^2 / S_1, T_f v_c^2)),
    S_1 = lambda S_1 + 1,  S_df = lambda S_df + (f_k - f_{k-1}),  S_v = lambda S_v + v_k.

A hand whose grip tightens (or whose goal moves) while the arm yields adds increments that grow
with the motion but are not its spring; through zero they cancel the spring's (N falls while
the grip ramps in), with an intercept they are the slowly varying c; v_c (`drift_min_speed`)
floors the centred D as v_min floors D. With `hold_estimate`, while D (or the centred D) is
under its floor K_hat = max(K_hat_{k-1}, the floored ratio) (conditional updating of a
least-squares estimate without excitation, Astrom and Wittenmark 1995): at rest the floored
ratio decays to 0 within a few T_f, and an arm held still in a stiff hand would lose the lag
term it still needs.

The damping the admittance needs is b_req = gamma tau_l K_hat, gamma the safety factor. Only the
lag's share: with tau_l = 0 (the true force, a sensor) b_req is zero and the admittance keeps its
own damping.

With a damping ratio zeta_min > 0, b_req is also at least 2 zeta_min sqrt(k_m K_hat): the damping that
gives the admittance's mass k_m on the estimated spring K_hat that damping ratio (the same
estimate sets the damping, as in Tsumugiwa et al. 2002), whatever the force read's lag. A stiff
hand on a light admittance mass is a lightly damped mass-spring even with the true force (20 kg
on 10000 N/m with 20 N s/m: zeta = 0.022), whose first swing overshoots the hand's goal.

With a need-driven ratio zeta_n > 0 (`need_damping_ratio`), the ratio term is engaged only while a
measured sign of trouble is present, so the loops that never show one keep the damping they had:

    engaged_k = (max_i |qdot_i| / qdot_max_i > r_on) or (max_i |tau_i| / tau_max_i > s_on) or (W_k < -E_on)
    (the first only with r_on > 0, the second only with s_on > 0)
    zeta_k    = max(zeta_min, zeta_n if engaged_k else 0)

the first sign the arm's joint speeds against their limits, before the robot's own velocity
reflex stops it (Flacco, De Luca and Khatib 2015, IEEE T-RO 31(3), slow the task as a joint
nears its velocity bound; here the admittance's reference is slowed by its damping), the second
the controller's torque command against the actuators' limits (the inner loop can no longer
follow the reference it is given; with `need_torque_repeat` T_r > 0 only once the command passes
s_on again at least T_r after it first did: a limit reached in one swing is a transient the loop
may ride out, a limit reached swing after swing is an oscillation held against the actuators'
clip), the third the energy the port has given back, W_k the passivity observer's sum of the force read and the
port velocity (Hannaford and Ryu 2002, eq 7; with the lag term of passivity.py). Detection then
damping, as Dimeas and Aspragathos 2016 raise the damping on their index; the variable
admittance's fall time returns the damping once the sign is gone.

With `model_gate` the lag term counts only while the coupled loop's linear model is unstable at
the estimated stiffness: eq 10 (the admittance's own k_m, k_b, k_k) driven by the force read, a
first-order lag tau_l and one sample (first-order Pade) behind the hand's spring K_hat (its
damping B_h left out: it only helps), and the inner loop as the controller makes it. For exact
tracking (x = x_r: the sliding modes, which reject the hand's force) the characteristic
polynomial is that of `studies.stability.linear_prediction`,

    (k_m s^2 + k_b s + k_k)(1 + tau_l s)(1 + s h / 2) + K_hat (1 - s h / 2);

for computed torque, whose error e = x - x_r obeys e'' + k_d e' + k_p e = f / m (the hand's
force f = -K_hat x through the task mass m, which the law does not cancel), x_r = x - e gives

    (m S + K_hat)(k_m s^2 + k_b s + k_k)(1 + tau_l s)(1 + s h / 2) + m K_hat S (1 - s h / 2),
    S = s^2 + k_d s + k_p,

which tends to the first as k_p, k_d grow. A soft servo (k_p m below the hand's stiffness) puts
the arm's own passive impedance in series with the admittance, and the lag's negative damping
no longer reaches the port (docs/stability.md, fifth session: the Panda's and UR5's ctc).
With a hand damping B_lo > 0 (`hand_damping`) the model's hand is K_hat + B_lo s in both
polynomials (the hand's force -(K_h + B_h s) x with B_h >= B_lo): the robot does not know the
person's damping, but a lower bound of it is a property of the people who will hold the arm, as
the bounded human impedance of Buerger and Hogan's complementary stability (2007, IEEE T-RO
23(2)) is; it moves the model's boundary, not the estimate.

With `sensor_energy` (an F/T sensor read at the controller's samples, its filter y_{k+1} = a y_k +
(1 - a) u_k known: force_sensor.py) the energy sign's W is summed from the force the filter was
given, its recursion inverted one sample late, against the port velocity of that sample:

    W_k = W_{k-1} + h u_{k-1} . v_{k-1},   u_{k-1} = (y_k - a y_{k-1}) / (1 - a),

the true port's sum of Hannaford and Ryu's eq 7 up to the sensor's noise (whose differences
telescope in the sum), where the lag term tau_l (f_k - f_{k-1}) . v_k is a first-order
approximation that drifts by a few per cent of the energy exchanged.

With `need_stored_energy` the energy sign counts what the admittance holds: W_k - H_k < -E_on,
H = (k_m |xi'|^2 + k_k |xi|^2) / 2 eq 10's stored energy (Ferraguti et al. 2019's H). Eq 10 is
passive from the force read to xi' (its own damping dissipates, H stores), so a port that has
given back more than its admittance holds has had energy generated between the two: the inner
loop, the sample, a lag the force read leaves. W alone goes below zero only once the port has
given back everything the hand put in; W - H goes there as soon as what the loop generates
exceeds what eq 10's damping has dissipated. With `adaptive_law` false the adaptive law's index
no longer raises the damping (it is still computed and logged): b_req and the need-driven term
alone.

With `contact_observer` (station/diagram.py) the force the admittance reads gains what a
momentum observer of the whole external force sees beyond the force read: f_read + f_ext_hat -
L f_read, L the observer's own first-order lag 1/K_O. A tool on a table with the human's force
read alone leaves the table's reaction out of eq 10 (the reference runs into the table at
f / k_k); with it the contact's force is read, lagged by 1/K_O, and its stiffness enters K_hat
and b_req as the hand's does through the observer's lag.
"""

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import Context, DiscreteValues, LeafSystem

from ftismc_drake.systems.sensing.force_sensor import low_pass_pole
from ftismc_drake.systems.stabilizers.passivity import observed_energy
from ftismc_drake.util.validation import ConfigError, require_nonnegative, require_positive


@dataclass
class LagDampingParams:
    """The lag-aware damping (admittance.stabilizer "lag_damping"; docs/stability.md).

    safety_factor: gamma, the damping asked for as a multiple of K_hat tau_l (>= 1: the linear
        model's boundary is 1 without the sample delay).
    forgetting_time: T_f, s, the estimate's memory.
    min_speed: port speed, m/s, whose square (times T_f) floors D: at rest the slope is not
        estimated from noise.
    max_damping: cap on b_req, N s/m (what the admittance may be asked for at most).
    damping_ratio: zeta_min (dimensionless, >= 0): b_req is at least 2 zeta_min sqrt(k_m K_hat)
        (module docstring); 0 (the default) leaves b_req the lag's share alone.
    contact_observer: with the true force or a sensor, also read the external force that a
        momentum observer (sensing.observer's gain and rate) sees beyond the force read, e.g. a
        table's (module docstring); tau_l is then the observer's 1/K_O.
    need_damping_ratio: zeta_n (dimensionless, >= 0): the damping ratio of the ratio term while a
        sign of need is present (module docstring); 0 (the default): no need-driven term.
    need_joint_speed: r_on, the share of a joint's velocity limit (0 <= r_on <= 1) above which the
        arm's joint speed is a sign of need; 0 (the default): not a sign (docs/stability.md: on
        the Panda it fires in loops that were stable without it).
    need_torque: s_on, the share of a joint's torque limit (0 <= s_on <= 1; 0: not a sign) above which the
        controller's torque command is a sign of need.
    need_energy: E_on, J (>= 0): the port's observed energy below -E_on is a sign of need.
    need_torque_repeat: T_r, s (>= 0): the torque sign counts only when the command passes s_on
        at least T_r after the first sample at which it did (module docstring); 0 (the default):
        from the first sample.
    model_gate: the lag term gamma tau_l K_hat counts only while the coupled linear model (module
        docstring) is unstable at K_hat; false (the default): always.
    sensor_lag: with sensing.force "sensor", tau_l is the F/T sensor's own lag (`sensor_lag`:
        its sampled low-pass and hold), so the lag term and the model gate count it as they count
        the observer's; false (the default): a sensor's force counts as unlagged (tau_l = 0).
    estimate_drift: the stiffness is the slope of a regression with an intercept per axis (the
        force's increments that the hand's own motion of its goal and grip adds, module
        docstring), so a grip that tightens while the arm yields does not hide the spring; false
        (the default): the slope through zero.
    drift_min_speed: with estimate_drift, the spread of the port speed about its weighted mean,
        m/s, whose square (times T_f) floors the centred D: a motion that does not vary within
        the memory does not tell a spring from a drift (0.1: the UR5's observer cells,
        docs/stability.md, seventh session; a slow swing's centred D stays below it and its
        estimate with it).
    hold_estimate: while the motion is below the floor (D, or with estimate_drift the centred D,
        under T_f times its floor speed squared) K_hat is the larger of its last value and the
        floored ratio (a lower bound of the slope), so it rises on evidence and does not decay at
        rest: an arm held still in a stiff hand is still in that hand, and a
        lag term that lapses at rest lets the loop grow until the motion shows the spring again
        (module docstring); false (the default): the floored ratio.
    hand_damping: B_lo, N s/m (>= 0): a lower bound of the damping of the hands that hold the arm,
        counted in the model gate's hand (module docstring); 0 (the default): a pure spring.
    sensor_energy: with sensing.force "sensor", the need-driven term's energy sign sums the force
        the sensor's filter was given (its recursion inverted, module docstring) in place of the
        lag term; needs the sensor sampled at the controller's rate; false (the default): the
        lag term.
    need_stored_energy: the energy sign is W - H below -E_on, H eq 10's stored energy (module
        docstring); false (the default): W below -E_on. Needs need_damping_ratio > 0.
    adaptive_law: the adaptive law's index (admittance.adaptive) raises the damping above b_req;
        false: it does not (the index is still computed and logged).
    """

    safety_factor: float = 2.0
    forgetting_time: float = 0.05
    min_speed: float = 0.01
    max_damping: float = 2000.0
    damping_ratio: float = 0.0
    contact_observer: bool = False
    need_damping_ratio: float = 0.0
    need_joint_speed: float = 0.0
    need_torque: float = 0.9
    need_torque_repeat: float = 0.0
    need_energy: float = 0.001
    model_gate: bool = False
    sensor_lag: bool = False
    estimate_drift: bool = False
    drift_min_speed: float = 0.1
    hold_estimate: bool = False
    hand_damping: float = 0.0
    sensor_energy: bool = False
    need_stored_energy: bool = False
    adaptive_law: bool = True

    def validate(self, prefix: str) -> None:
        require_positive(f"{prefix}.safety_factor", self.safety_factor)
        require_positive(f"{prefix}.forgetting_time", self.forgetting_time)
        require_positive(f"{prefix}.min_speed", self.min_speed)
        require_positive(f"{prefix}.max_damping", self.max_damping)
        require_positive(f"{prefix}.drift_min_speed", self.drift_min_speed)
        require_nonnegative(f"{prefix}.damping_ratio", self.damping_ratio)
        require_nonnegative(f"{prefix}.need_damping_ratio", self.need_damping_ratio)
        if not 0.0 <= self.need_joint_speed <= 1.0:
            raise ConfigError(f"{prefix}.need_joint_speed", f"must be in [0, 1] (a share of the velocity limit; "
                                                            f"0: off), got {self.need_joint_speed}")
        if not 0.0 <= self.need_torque <= 1.0:
            raise ConfigError(f"{prefix}.need_torque", f"must be in [0, 1] (a share of the torque limit; 0: off), "
                                                       f"got {self.need_torque}")
        require_nonnegative(f"{prefix}.need_energy", self.need_energy)
        require_nonnegative(f"{prefix}.need_torque_repeat", self.need_torque_repeat)
        require_nonnegative(f"{prefix}.hand_damping", self.hand_damping)
        if self.need_stored_energy and not self.need_damping_ratio > 0:
            raise ConfigError(f"{prefix}.need_stored_energy", "needs need_damping_ratio > 0 (it is the need-driven "
                                                               "term's energy sign)")


def sensor_lag(cutoff_hz: float, rate_hz: float) -> float:
    """The F/T sensor's lag behind the true force at low frequency, s: y[k+1] = a y[k] + (1 - a) u[k]
    (force_sensor.py, a = exp(-2 pi f_c h)) has the group delay h / (1 - a) as omega -> 0 (one
    sample of the recursion plus a h / (1 - a) of its pole), and the hold of its output h / 2 more."""
    h = 1.0 / rate_hz
    a = low_pass_pole(cutoff_hz, h)
    return float(h / (1.0 - a) + 0.5 * h)


def sensor_input(read: np.ndarray, previous: np.ndarray, pole: float) -> np.ndarray:
    """u_{k-1} = (y_k - a y_{k-1}) / (1 - a): the force the F/T sensor's low-pass (force_sensor.py,
    pole a) was given one sample before it read y_k (the module docstring's sensor_energy)."""
    return (read - pole * previous) / (1.0 - pole)


def stiffness_step(num: float, den: float, force: np.ndarray, previous: np.ndarray, velocity: np.ndarray,
                   period: float, params: LagDampingParams,
                   sums: np.ndarray | None = None, last: float = 0.0) -> tuple[float, float, float]:
    """(N_k, D_k, K_hat_k) of the module docstring after one sample. With `sums` ([S_1; S_df (d);
    S_v (d)], updated in place) the slope is that of the regression with an intercept per axis
    (params.estimate_drift): N and D with the weighted means taken out. `last`: K_hat_{k-1},
    kept below the floor with params.hold_estimate."""
    keep = float(np.exp(-period / params.forgetting_time))
    increment = force - previous
    num = keep * num - float(increment @ velocity)
    den = keep * den + period * float(velocity @ velocity)
    if sums is None:
        slope, spread, floor = num, den, params.forgetting_time * params.min_speed ** 2
    else:
        d = velocity.size
        sums *= keep
        sums += np.concatenate([[1.0], increment, velocity])
        weight, s_df, s_v = sums[0], sums[1: 1 + d], sums[1 + d:]
        # Weighted least squares of df = -K h v + c (c per axis): the covariances of df and v.
        slope = num + float(s_df @ s_v) / weight
        spread = den - period * float(s_v @ s_v) / weight
        floor = params.forgetting_time * params.drift_min_speed ** 2
    estimate = max(0.0, slope / max(spread, floor))
    if params.hold_estimate and spread < floor:
        # Below the floor the ratio is a lower bound of the slope: it may raise K_hat, not lower it.
        return num, den, max(last, estimate)
    return num, den, estimate


@dataclass(frozen=True)
class Servo:
    """The inner loop of the coupled model (module docstring): computed torque's error dynamics
    e'' + kd e' + kp e = f / mass; kp 1/s^2, kd 1/s, mass the task mass along the port, kg."""

    kp: float
    kd: float
    mass: float


def coupled_loop_unstable(k_h: float, mass: float, damping: float, stiffness: float, lag: float, period: float,
                          servo: Servo | None = None, hand_damping: float = 0.0) -> bool:
    """Whether the module docstring's characteristic polynomial has a root with Re >= 0: eq 10
    (k_m = `mass` kg, k_b = `damping` N s/m, k_k = `stiffness` N/m) read through the lag tau_l
    = `lag` s and one sample (`period` s), the hand K_hat = `k_h` N/m (with `hand_damping` B_lo
    N s/m: K_hat + B_lo s), exact tracking or `servo`."""
    p = np.polynomial.polynomial
    hand = [k_h, hand_damping] if hand_damping > 0 else [k_h]
    # linear_prediction's loop (first-order Pade of the sample), with the servo's series compliance.
    admittance = p.polymul(p.polymul([stiffness, damping, mass], [1.0, lag]), [1.0, period / 2])
    delayed = [1.0, -period / 2]
    if servo is None:
        char = p.polyadd(admittance, p.polymul(hand, delayed))
    else:
        s_poly = [servo.kp, servo.kd, 1.0]
        char = p.polyadd(p.polymul(p.polyadd(p.polymul([servo.mass], s_poly), hand), admittance),
                         p.polymul(p.polymul(p.polymul([servo.mass], hand), s_poly), delayed))
    return bool(np.any(np.real(p.polyroots(char)) >= 0))


def required_damping(stiffness: float, lag: float, mass: float, params: LagDampingParams,
                     engaged: bool = False, lag_counts: bool = True) -> float:
    """b_req of the module docstring for K_hat = `stiffness` (N/m), tau_l = `lag` (s) and the
    admittance mass k_m = `mass` (kg), capped at max_damping (N s/m); `engaged`: a sign of need
    is present (the need-driven ratio counts); `lag_counts`: the lag term counts (with
    model_gate, the coupled model is unstable)."""
    # Tsumugiwa et al. 2002: the damping from the estimated stiffness; the ratio term is the
    # mass-spring's 2 zeta sqrt(m k).
    zeta = max(params.damping_ratio, params.need_damping_ratio) if engaged else params.damping_ratio
    ratio = 2.0 * zeta * float(np.sqrt(mass * stiffness)) if zeta > 0 else 0.0
    lag_share = params.safety_factor * lag * stiffness if lag_counts else 0.0
    return min(params.max_damping, max(lag_share, ratio))


def need_signs(joint_velocity: np.ndarray, velocity_limit: np.ndarray, torque: np.ndarray, torque_limit: np.ndarray,
               energy: float, params: LagDampingParams) -> tuple[bool, bool, bool]:
    """(a joint's speed above r_on of its limit, a joint's torque command above s_on of its
    limit, the observed energy below -E_on): the module docstring's signs of need. An infinite
    limit is never approached; empty arrays show no sign."""
    fast = params.need_joint_speed > 0 and bool(np.any(np.abs(joint_velocity) / velocity_limit > params.need_joint_speed))
    clipped = params.need_torque > 0 and bool(np.any(np.abs(torque) / torque_limit > params.need_torque))
    return fast, clipped, bool(energy < -params.need_energy)


class LagDamping(LeafSystem):
    """b_req = max(gamma tau_l K_hat, 2 zeta sqrt(k_m K_hat)) every `period` s (module docstring).

    Input  `force` (d), N: the force the admittance reads.  Input `velocity` (d), m/s: the port's.
    Output `damping` (1), N s/m: `required_damping`, held between samples.  Output `stiffness` (1), N/m: K_hat.
    Discrete state: [N; D; K_hat; f_{k-1} (d)], zero at the start.
    `mass`: k_m, kg, for the damping-ratio term (the heaviest axis's: the ratio is least there).
    With params.need_damping_ratio > 0 also output `need` (1: 1 while engaged, else 0), and the
    state gains [W; engaged], zero at the start; with a `velocity_limit` (the n joints' rate
    limits, rad/s; inf: none) input `plant_state` ([q; v], `num_positions` + n), with a
    `torque_limit` (N m per joint) input `torque` (the controller's command). Without them the
    sign is not read. With params.model_gate (and a lag) `model_axes` gives each
    axis's (k_m, k_b, k_k) and `servo` the inner loop (None: exact tracking); the state gains
    the gate (1 while the model is unstable at K_hat), output `lag_counts`. With a `sensor_pole`
    (the F/T sensor's a, params.sensor_energy) and the need-driven term the energy sign sums the
    sensor's inverted filter and the state gains v_{k-1} (d). With params.need_stored_energy (and
    the need-driven term) input `stored_energy` (1), J: eq 10's H (VariableAdmittance's output).
    With params.need_torque_repeat > 0 (and the torque read) the state gains [passed; t_first]:
    whether and when the command first passed s_on.
    """

    def __init__(self, d: int, period: float, lag: float, params: LagDampingParams, mass: float = 0.0,
                 velocity_limit=(), num_positions: int | None = None, torque_limit=(),
                 model_axes: Sequence[tuple[float, float, float]] = (), servo: Servo | None = None,
                 sensor_pole: float | None = None):
        super().__init__()
        if not period > 0:
            raise ValueError(f"LagDamping.period: must be > 0 s, got {period}")
        if not lag >= 0:
            raise ValueError(f"LagDamping.lag: must be >= 0 s, got {lag}")
        if not mass >= 0:
            raise ValueError(f"LagDamping.mass: must be >= 0 kg, got {mass}")
        params.validate("LagDamping")
        if sensor_pole is not None and not 0.0 <= sensor_pole < 1.0:
            raise ValueError(f"LagDamping.sensor_pole: must be in [0, 1) (the sensor's low-pass pole), got {sensor_pole}")
        self.period, self.lag, self.params, self.mass = float(period), float(lag), params, float(mass)
        self._d = d
        self._need = params.need_damping_ratio > 0
        self._gate = params.model_gate and lag > 0
        self._axes, self._servo = tuple(dict.fromkeys(tuple(float(v) for v in a) for a in model_axes)), servo
        if self._gate and not self._axes:
            raise ValueError("LagDamping.model_axes: model_gate needs the admittance's (k_m, k_b, k_k) of each axis")
        self._gate_index = 3 + d + (2 if self._need else 0)
        self._limit, self._torque_limit = (np.asarray(a, dtype=float) for a in (velocity_limit, torque_limit))
        for name, limit in (("velocity_limit", self._limit), ("torque_limit", self._torque_limit)):
            if limit.size and not np.all(limit > 0):
                raise ValueError(f"LagDamping.{name}: must be > 0 on every joint, got {list(limit)}")
        self._force = self.DeclareVectorInputPort("force", d)
        self._velocity = self.DeclareVectorInputPort("velocity", d)
        self._drift_index = self._gate_index + (1 if self._gate else 0)
        self._pole = sensor_pole if self._need else None
        self._velocity_index = self._drift_index + (1 + 2 * d if params.estimate_drift else 0)
        self._repeat_index = self._velocity_index + (d if self._pole is not None else 0)
        self._repeat = params.need_torque_repeat if self._need and self._torque_limit.size and params.need_torque > 0 else 0.0
        self._state = self.DeclareDiscreteState(self._repeat_index + (2 if self._repeat > 0 else 0))
        if self._need:
            n = self._limit.size
            if n and num_positions is None:
                raise ValueError("LagDamping.num_positions: needed with a velocity_limit")
            self._nq = int(num_positions or 0)
            self._plant_state = self.DeclareVectorInputPort("plant_state", self._nq + n) if n else None
            m = self._torque_limit.size
            self._torque = self.DeclareVectorInputPort("torque", m) if m else None
            self._stored = self.DeclareVectorInputPort("stored_energy", 1) if params.need_stored_energy else None
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._update)
        ticket = {self.discrete_state_ticket(self._state)}
        self.DeclareVectorOutputPort("damping", 1, lambda c, o: o.SetAtIndex(0, self._damping(c)),
                                     prerequisites_of_calc=ticket)
        self.DeclareVectorOutputPort("stiffness", 1, lambda c, o: o.SetAtIndex(0, c.get_discrete_state(self._state)[2]),
                                     prerequisites_of_calc=ticket)
        if self._gate:
            self.DeclareVectorOutputPort("lag_counts", 1,
                                         lambda c, o: o.SetAtIndex(0, c.get_discrete_state(self._state)[self._gate_index]),
                                         prerequisites_of_calc=ticket)
        if self._need:
            self.DeclareVectorOutputPort("need", 1, lambda c, o: o.SetAtIndex(0, c.get_discrete_state(self._state)[4 + d]),
                                         prerequisites_of_calc=ticket)

    def _damping(self, context: Context) -> float:
        x = context.get_discrete_state(self._state)
        return required_damping(x[2], self.lag, self.mass, self.params, self._need and x[4 + self._d] > 0.5,
                                not self._gate or x[self._gate_index] > 0.5)

    def model_unstable(self, stiffness: float) -> bool:
        """The coupled model (module docstring) unstable at K_hat = `stiffness` on any axis."""
        return stiffness > 0 and any(coupled_loop_unstable(stiffness, m, b, k, self.lag, self.period, self._servo,
                                                                     self.params.hand_damping)
                                     for m, b, k in self._axes)

    def _update(self, context: Context, discrete_state: DiscreteValues) -> None:
        d = self._d
        x = context.get_discrete_state(self._state).value()
        force, velocity = self._force.Eval(context), self._velocity.Eval(context)
        previous = x[3: 3 + d]
        sums = x[self._drift_index: self._drift_index + 1 + 2 * d].copy() if self.params.estimate_drift else None
        num, den, k = stiffness_step(x[0], x[1], force, previous, velocity, self.period, self.params, sums, x[2])
        state = [[num, den, k], force]
        if self._need:
            if self._pole is None:
                energy = observed_energy(x[3 + d], force, velocity, self.period, self.lag, previous)
            else:
                # The force the sensor was given one sample ago, with that sample's velocity.
                energy = observed_energy(x[3 + d], sensor_input(force, previous, self._pole),
                                         x[self._velocity_index: self._velocity_index + d], self.period)
            joints = self._plant_state.Eval(context)[self._nq:] if self._plant_state is not None else np.zeros(0)
            torque = self._torque.Eval(context) if self._torque is not None else np.zeros(0)
            held = float(self._stored.Eval(context)[0]) if self._stored is not None else 0.0
            fast, clipped, low = need_signs(joints, self._limit, torque, self._torque_limit, energy - held, self.params)
            if self._repeat > 0:  # [passed once; time of the first passing]: the limit reached again T_r later
                passed, first = x[self._repeat_index: self._repeat_index + 2]
                now = context.get_time()
                if clipped and not passed > 0.5:
                    passed, first = 1.0, now
                clipped = clipped and now - first >= self._repeat
                repeat_state = [passed, first]
            state.append([energy, 1.0 if (fast or clipped or low) else 0.0])
        if self._gate:
            state.append([1.0 if self.model_unstable(k) else 0.0])
        if sums is not None:
            state.append(sums)
        if self._pole is not None:
            state.append(velocity)
        if self._repeat > 0:
            state.append(repeat_state)
        discrete_state.set_value(self._state, np.concatenate(state))
