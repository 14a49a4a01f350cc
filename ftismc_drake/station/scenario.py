"""Scenario dataclasses: every parameter of a study, with units, loadable from YAML.

Loaded with `pydrake.common.yaml.yaml_load_typed`, so unknown keys and wrong types are errors.
`Scenario.validate()` checks every range before anything is built.
"""

from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

from pydrake.common.yaml import yaml_dump_typed
from pydrake.systems.analysis import GetIntegrationSchemes, SimulatorConfig

from ftismc_drake.systems.controllers import Gains
from ftismc_drake.systems.controllers.base import MODES
from ftismc_drake.systems.sensing.faults import FAULT_KINDS, FAULT_POLICIES
from ftismc_drake.systems.stabilizers import STABILIZERS
from ftismc_drake.systems.stabilizers.instability_index import InstabilityIndexParams
from ftismc_drake.systems.stabilizers.lag_damping import LagDampingParams
from ftismc_drake.systems.stabilizers.passivity import PassivityParams
from ftismc_drake.systems.stabilizers.variable_admittance import AdaptiveParams, EnergyTankParams
from ftismc_drake.systems.task_space import AXIS_INDEX
from ftismc_drake.util.validation import (
    ConfigError,
    load_typed_yaml,
    require_choice,
    require_finite,
    require_length,
    require_nonnegative,
    require_positive,
)

SCENARIOS_DIR = Path(__file__).resolve().parents[1] / "scenarios"


@dataclass
class ArmConfig:
    """The arm and its task.

    model: model file shipped in ftismc_drake/arms/models (e.g. "two_link.sdf"), a model of
        the example-robot-data package as "example-robot-data:<path under its robots/>" (e.g.
        "example-robot-data:panda_description/urdf/panda.urdf"), or a path to an SDF or URDF
        file. URDFs go through the loader of `arms.urdf` (docs/arms.md).
    ee_frame: name of the end-effector frame in the model.
    ee_point: tracked point in that frame, m.
    task_axes: world axes of the task coordinates, e.g. ["x", "z"] for a vertical plane.
    task_origin: world position (m, per task axis) the task coordinates are measured from;
        empty means the initial end-effector position, so x(0) = 0 as in Section 4.
    q0: initial joint angles, rad.  v0: initial joint rates, rad/s (empty means zero).
    torque_limit: actuator limit per joint, N m; empty means the model's own (URDF <limit
        effort>, SDF <effort>; the shipped SDF arms have none: unlimited). What happens at the
        limit: safety.torque_limit_action.
    velocity_limit: joint rate limit per joint, rad/s, against which the summary reports
        peak_velocity_ratio; empty means the model's own (URDF <limit velocity>). Beyond it the
        run stops by reflex (safety.joint_limit_action). Joint position limits are the model's
        own (URDF <limit lower upper>, SDF <lower> <upper>; the shipped SDF arms have none).
    torque_rate_limit: the largest change of each joint's torque command, N m/s (one number for
        every joint or one per joint), applied per controller sample as libfranka's
        franka::limitRate (docs/arms.md, "The torque-rate limit"); empty means no limiter.
        Needs control.mode "discrete".
    command_delay: samples between the status a torque command answers and the period the arm
        applies it over: 0, over the same period (the loop as one diagram, an ideal link); 1, from
        the next tick, as drake-franka-driver does (it publishes a tick's status, then takes the
        newest command already received: the answer to the tick before; docs/robot.md); more, a
        controller that misses its deadline by that many samples (in process only). Needs
        control.mode "discrete". `ftismc sim-robot` (0 or 1) is then paced as that driver is.
    late_command_fraction: with command_delay 1, in process only: the share of ticks (0 <= p <
        1) whose answer comes after the next status, so that the tick applies the command the
        tick before applied (what `ftismc sim-robot` counts "with an older command"); drawn per
        sample with late_command_seed (systems/command_delay.py). 0: every answer in time.
    late_command_seed: the seed of those draws (integer >= 0).
    command_ages: with command_delay 1, in process only: a file (.npy, or text with one number
        per line) of the seconds from each sample's status to its command, as `ftismc serve
        --out` records them (`scripts/command_ages.py` takes them from serve.npz): the run
        replays that link's lateness, each tick applying the newest answer that has arrived
        (systems/command_delay.py `ReplayedCommandDelay`). Empty: every answer in time.
    """

    model: str = "two_link.sdf"
    ee_frame: str = "ee"
    ee_point: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    task_axes: list[str] = field(default_factory=lambda: ["x", "z"])
    task_origin: list[float] = field(default_factory=list)
    q0: list[float] = field(default_factory=lambda: [0.5236, 2.0944])
    v0: list[float] = field(default_factory=list)
    torque_limit: list[float] = field(default_factory=list)
    velocity_limit: list[float] = field(default_factory=list)
    torque_rate_limit: list[float] = field(default_factory=list)
    command_delay: int = 0
    late_command_fraction: float = 0.0
    late_command_seed: int = 0
    command_ages: str = ""


@dataclass
class MismatchConfig:
    """How the controller's model of the arm differs from the simulated arm.

    mass_error_percent: model masses = true masses * (1 + this/100).
    length_error_percent: model lengths = true lengths * (1 + this/100).
    payload_kg: point mass carried at the end effector by the simulated arm only, kg.
    payload_point: its position in the end-effector frame, m.
    joint_friction: viscous friction of the simulated arm only, N m s/rad per joint.
    """

    mass_error_percent: float = 0.0
    length_error_percent: float = 0.0
    payload_kg: float = 0.0
    payload_point: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    joint_friction: list[float] = field(default_factory=list)


@dataclass
class TrajectoryConfig:
    """Desired path x_d = center + radius (cos(rate t + phase) e1 + sin(rate t + phase) e2).

    center: m, per task axis.  radius: m.  rate: rad/s.  phase: rad.
    e1, e2: orthonormal task-space directions spanning the circle's plane.
    """

    center: list[float] = field(default_factory=lambda: [0.0, 0.0])
    radius: float = 0.14
    rate: float = 0.5
    phase: float = 0.0
    e1: list[float] = field(default_factory=lambda: [1.0, 0.0])
    e2: list[float] = field(default_factory=lambda: [0.0, 1.0])


HUMAN_SOURCES = ("scripted", "recorded", "arm_model")


@dataclass
class RecordedForceConfig:
    """A recorded human force, played back (human.source "recorded"; docs/sensing.md).

    file: CSV with a header row and columns t (s), then one force column per task axis (N);
        a bare file name is looked up in ftismc_drake/scenarios/ when not found as given.
    time_offset: simulated time at which the recording's t = 0 plays, s.
    The force is linear between samples and holds the first/last sample outside the recording.
    """

    file: str = "recorded_push.csv"
    time_offset: float = 0.0


@dataclass
class HumanArmConfig:
    """A compliant human arm that guides the end effector (human.source "arm_model"):
    f_h = g(t) (K_h (x_goal(t) - x) - B_h xdot), g the contact gate (docs/sensing.md).

    stiffness: K_h per task axis, N/m.  damping: B_h per task axis, N s/m.
    goal_times: times of the intention targets, s (increasing).
    goal_points: the intention target x_goal at each goal time, task coordinates, m; linear in
        between, held before the first and after the last.
    The gate g(t) is eq 36's shape scaled to 1 with human.t_on, t_off and ramp: the human takes
    hold of the end effector at t_on and lets go at t_off.
    """

    stiffness: list[float] = field(default_factory=lambda: [300.0, 300.0])
    damping: list[float] = field(default_factory=lambda: [20.0, 20.0])
    goal_times: list[float] = field(default_factory=lambda: [10.0, 15.5, 21.0])
    goal_points: list[list[float]] = field(
        default_factory=lambda: [[0.04, -0.13], [0.0, 0.0], [-0.1, 0.0]]
    )


@dataclass
class HumanForceConfig:
    """The human's force on the end effector.

    source: "scripted" (eq 36: f_e = a (1 - cos) ramp, 2a hold, (1 + cos) release),
        "recorded" (human.recorded) or "arm_model" (human.arm_model). (`ftismc live`
        replaces the source with its sliders.)
    amplitudes: a_i per task axis, N (the scripted push peaks at 2 a_i); the paper gives none.
    t_on: push starts, s.  t_off: push has ended, s.  ramp: rise and fall time, s (also the
        arm model's contact gate).
    """

    amplitudes: list[float] = field(default_factory=lambda: [5.0, 5.0])
    t_on: float = 10.0
    t_off: float = 21.0
    ramp: float = 1.0
    source: str = "scripted"
    recorded: RecordedForceConfig = field(default_factory=RecordedForceConfig)
    arm_model: HumanArmConfig = field(default_factory=HumanArmConfig)

    def validate(self, prefix: str, d: int) -> None:
        require_choice(f"{prefix}.source", self.source, HUMAN_SOURCES)
        require_length(f"{prefix}.amplitudes", self.amplitudes, d)
        require_finite(f"{prefix}.amplitudes", self.amplitudes)
        require_positive(f"{prefix}.ramp", self.ramp)
        require_nonnegative(f"{prefix}.t_on", self.t_on)
        require_finite(f"{prefix}.t_off", [self.t_off])
        if not self.t_off >= self.t_on + 2 * self.ramp:
            raise ConfigError(f"{prefix}.t_off", f"must be >= t_on + 2 ramp = {self.t_on + 2 * self.ramp}, got {self.t_off}")
        require_finite(f"{prefix}.recorded.time_offset", [self.recorded.time_offset])
        m = self.arm_model
        # Ranges always; lengths (one entry per task axis) only for the chosen source, so a
        # scenario on another arm need not resize the settings of a source it does not use.
        chosen = self.source == "arm_model"
        for name in ("stiffness", "damping"):
            if chosen:
                require_length(f"{prefix}.arm_model.{name}", getattr(m, name), d)
            require_nonnegative(f"{prefix}.arm_model.{name}", getattr(m, name))
        if not m.goal_times:
            raise ConfigError(f"{prefix}.arm_model.goal_times", "must have at least one time")
        require_finite(f"{prefix}.arm_model.goal_times", m.goal_times)
        if any(b <= a for a, b in zip(m.goal_times, m.goal_times[1:])):
            raise ConfigError(f"{prefix}.arm_model.goal_times", f"must increase, got {m.goal_times}")
        require_length(f"{prefix}.arm_model.goal_points", m.goal_points, len(m.goal_times))
        for k, point in enumerate(m.goal_points):
            if chosen:
                require_length(f"{prefix}.arm_model.goal_points[{k}]", point, d)
            require_finite(f"{prefix}.arm_model.goal_points", point)


SENSING_MODES = ("truth", "sensor", "observer", "fixed_time_observer", "robot_estimate")


@dataclass
class ForceSensorConfig:
    """A wrist force/torque sensor (sensing.force "sensor"; docs/sensing.md).

    rate_hz: sample rate, Hz.  noise_std: standard deviation of the white Gaussian noise per
    task axis, N.  bias: constant offset per task axis, N.  cutoff_hz: corner frequency of the
    sensor's first-order digital low-pass filter, Hz.  seed: seed of the noise generator.
    """

    rate_hz: float = 1000.0
    noise_std: list[float] = field(default_factory=lambda: [0.2, 0.2])
    bias: list[float] = field(default_factory=lambda: [0.3, -0.2])
    cutoff_hz: float = 30.0
    seed: int = 1


@dataclass
class ObserverConfig:
    """The generalized-momentum observer (sensing.force "observer"; docs/sensing.md).

    gain: K_O per joint, 1/s (one number for all joints, or one per joint); the estimate is
        a first-order lag of the true external torque with time constant 1/K_O.
    subtract_disturbance: subtract the lumped disturbance of eq 35 from the observer's
        residual, as a cobot subtracts its identified friction model (here exact); false means
        the observer reports it as external force: it cannot tell it from the human, and on
        the paper's arm it is up to ~40 N in task space, which the admittance then follows.
    rate_hz: the observer's sample rate, Hz, as on a robot's controller (0: continuous).
    """

    gain: list[float] = field(default_factory=lambda: [50.0])
    subtract_disturbance: bool = True
    rate_hz: float = 1000.0


@dataclass
class FixedTimeObserverConfig:
    """The fixed-time force observer (sensing.force "fixed_time_observer"; docs/sensing.md): a
    uniform robust exact differentiator (Cruz-Zavala, Moreno and Fridman 2011) of the integral
    of the external joint torque, on the generalized momentum.

    rate_bound: L, the bound the estimate is exact under: |d tau_ext / dt| <= L per joint,
        N m/s. It sets lambda2 = 2.2 L (the discontinuous term lambda2 / 2 exceeds L by 10 %)
        and lambda1 = 2.5 sqrt(lambda2) (real error-dynamics roots, so a step is reached
        without overshoot of the momentum error).
    mu: weight of the fixed-time (super-linear) terms, 1/(N m s); the uniform bound on the
        convergence time after a step from rest is 13.3 / sqrt(lambda2 mu).
    subtract_disturbance: as sensing.observer.subtract_disturbance.
    rate_hz: sample rate, Hz (> 0: the observer is sampled, as on a robot).
    """

    rate_bound: float = 200.0
    mu: float = 10.0
    subtract_disturbance: bool = True
    rate_hz: float = 1000.0


@dataclass
class SensorFaultConfig:
    """A fault of the force signal the admittance filter reads (docs/sensing.md).

    kind: "none", "dropout" (no new samples), "saturation" (clipped at +-limit) or "nan".
    t_start, t_end: the fault's window, s.  limit: the sensor's range per task axis, N: the
        "saturation" fault clips the signal there, and the guard flags any sample at or beyond
        it as saturated.
    policy: what the robot does with missing or NaN samples: "hold" (the last good value),
        "decay" (the last good value decaying to zero with time constant decay_time, s) or
        "stop" (stop the run with a diagnostic; saturation stops it too).
    rate_hz: rate at which the guard reads the signal, Hz.
    """

    kind: str = "none"
    t_start: float = 12.0
    t_end: float = 13.0
    limit: list[float] = field(default_factory=lambda: [50.0, 50.0])
    policy: str = "hold"
    decay_time: float = 0.1
    rate_hz: float = 1000.0


@dataclass
class SensingConfig:
    """Which force the admittance filter reads; the arm always feels the true one.

    force: "truth" (the exact human force; the paper), "sensor" (sensing.sensor),
        "observer" (estimated from joint signals on the controller's model, sensing.observer),
        "fixed_time_observer" (estimated from joint signals in fixed time, sensing.fixed_time;
        the paper's future work) or "robot_estimate" (the robot's own external joint torque
        estimate, the status message's joint_torque_external on a real Panda, mapped to the
        task by pinv(J^T); in simulation a momentum observer on the maker's model with
        sensing.observer's gain and rate; docs/robot.md).
    """

    force: str = "truth"
    sensor: ForceSensorConfig = field(default_factory=ForceSensorConfig)
    observer: ObserverConfig = field(default_factory=ObserverConfig)
    fixed_time: FixedTimeObserverConfig = field(default_factory=FixedTimeObserverConfig)
    fault: SensorFaultConfig = field(default_factory=SensorFaultConfig)

    def validate(self, prefix: str, d: int) -> None:
        # Ranges always; lengths (one entry per task axis) only where the setting is used.
        require_choice(f"{prefix}.force", self.force, SENSING_MODES)
        self._validate_sensor(prefix, d if self.force == "sensor" else None)
        require_positive(f"{prefix}.observer.gain", self.observer.gain)
        require_nonnegative(f"{prefix}.observer.rate_hz", self.observer.rate_hz)
        if self.observer.rate_hz > 0 and max(self.observer.gain) >= 2.0 * self.observer.rate_hz:
            raise ConfigError(f"{prefix}.observer.gain", f"must be < 2 rate_hz = {2 * self.observer.rate_hz} (sampled observer), got {self.observer.gain}")
        require_positive(f"{prefix}.fixed_time.rate_bound", self.fixed_time.rate_bound)
        require_positive(f"{prefix}.fixed_time.mu", self.fixed_time.mu)
        require_positive(f"{prefix}.fixed_time.rate_hz", self.fixed_time.rate_hz)
        f = self.fault
        require_choice(f"{prefix}.fault.kind", f.kind, FAULT_KINDS)
        require_choice(f"{prefix}.fault.policy", f.policy, FAULT_POLICIES)
        require_nonnegative(f"{prefix}.fault.t_start", f.t_start)
        require_finite(f"{prefix}.fault.t_end", [f.t_end])
        if not f.t_end > f.t_start:
            raise ConfigError(f"{prefix}.fault.t_end", f"must be > t_start = {f.t_start}, got {f.t_end}")
        if f.kind != "none":
            require_length(f"{prefix}.fault.limit", f.limit, d)
        require_positive(f"{prefix}.fault.limit", f.limit)
        require_positive(f"{prefix}.fault.decay_time", f.decay_time)
        require_positive(f"{prefix}.fault.rate_hz", f.rate_hz)

    def _validate_sensor(self, prefix: str, d: int | None) -> None:
        s = self.sensor
        require_positive(f"{prefix}.sensor.rate_hz", s.rate_hz)
        if d is not None:
            require_length(f"{prefix}.sensor.noise_std", s.noise_std, d)
            require_length(f"{prefix}.sensor.bias", s.bias, d)
        require_nonnegative(f"{prefix}.sensor.noise_std", s.noise_std)
        require_finite(f"{prefix}.sensor.bias", s.bias)
        require_positive(f"{prefix}.sensor.cutoff_hz", s.cutoff_hz)
        if not s.cutoff_hz < s.rate_hz / 2:
            raise ConfigError(f"{prefix}.sensor.cutoff_hz", f"must be below the Nyquist rate {s.rate_hz / 2} Hz, got {s.cutoff_hz}")
        if s.seed < 0:
            raise ConfigError(f"{prefix}.sensor.seed", f"must be >= 0, got {s.seed}")


@dataclass
class AdmittanceConfig:
    """Admittance of eq 10 per task axis: k_m mass (kg), k_b damping (N s/m), k_k stiffness (N/m).

    stabilizer: what keeps the coupled human-admittance loop stable (docs/stability.md):
        "none" (eq 10 as the paper has it), "passivity" (time-domain passivity observer and
        controller at the port, `passivity`), "adaptive" (damping and mass raised while the
        force's instability index is high: `index`, `adaptive`) or "energy_tank" (the same,
        every non-passive change paid from an energy tank: `index`, `adaptive`, `tank`) or
        "lag_damping" (as "adaptive" with the mass held, and the damping at least what the force
        read's lag needs against the human's stiffness estimated online: `lag_damping`).
    """

    mass: list[float] = field(default_factory=lambda: [20.0, 20.0])
    damping: list[float] = field(default_factory=lambda: [20.0, 20.0])
    stiffness: list[float] = field(default_factory=lambda: [100.0, 100.0])
    stabilizer: str = "none"
    passivity: PassivityParams = field(default_factory=PassivityParams)
    index: InstabilityIndexParams = field(default_factory=InstabilityIndexParams)
    adaptive: AdaptiveParams = field(default_factory=AdaptiveParams)
    tank: EnergyTankParams = field(default_factory=EnergyTankParams)
    lag_damping: LagDampingParams = field(default_factory=LagDampingParams)

    def validate(self, prefix: str, d: int, rate_hz: float) -> None:
        for name in ("mass", "damping", "stiffness"):
            value = getattr(self, name)
            require_length(f"{prefix}.{name}", value, d)
            require_positive(f"{prefix}.{name}", value)
        require_choice(f"{prefix}.stabilizer", self.stabilizer, STABILIZERS)
        self.passivity.validate(f"{prefix}.passivity")
        # control.rate_hz is checked on its own; a bad one must not blame the crossover.
        self.index.validate(f"{prefix}.index", rate_hz if rate_hz > 0 and rate_hz < float("inf") else None)
        self.adaptive.validate(f"{prefix}.adaptive")
        self.tank.validate(f"{prefix}.tank")
        self.lag_damping.validate(f"{prefix}.lag_damping")


@dataclass
class PulseConfig:
    """A rectangular torque pulse added to F(q) of eq 35 (beyond the paper).

    start, end: the pulse acts for start <= t < end, s.
    torque: added to F on each disturbed joint, in the order of disturbance.joints, N m (F
        stands on the left of eq 1, so the arm receives -torque).
    """

    start: float = 0.0
    end: float = 0.0
    torque: list[float] = field(default_factory=lambda: [0.0, 0.0])


@dataclass
class DisturbanceConfig:
    """The lumped disturbance F(q) of eq 35 on two joints of the simulated arm.

    enabled: apply it.  joints: the two joint indices (q1, q2 of eq 35).  scale: multiplier.
    pulses: torque pulses added to scale * F(q) (beyond the paper: large enough, they push
        |Psi| beyond rho for a while, so Assumption 1 fails and sigma leaves zero); empty by
        default. Needs enabled (use scale: 0 for the pulses alone).
    """

    enabled: bool = True
    joints: list[int] = field(default_factory=lambda: [0, 1])
    scale: float = 1.0
    pulses: list[PulseConfig] = field(default_factory=list)


@dataclass
class TableConfig:
    """A rigid table under the tool (docs/contact.md): a box of Drake collision geometry whose
    top face is horizontal, touched by a sphere at the end-effector point, with Drake's
    compliant point contact (continuous plant: Hunt-Crossley, f_n = k x (1 + d xdot)).

    enabled: add the table (false: no contact geometry at all, the diagram as before).
    height: world z of the table's top face, m.
    stiffness: the contact's normal stiffness k, N/m (the environment stiffness; static force
        over penetration).
    dissipation: Hunt-Crossley dissipation d, s/m.
    friction: Coulomb friction coefficient (static = dynamic).
    stiction_tolerance: the slip speed below which Drake's regularized friction is sticking,
        m/s; the continuous plant's friction is a damper of slope friction f_n / this, so a
        small value makes the ODE stiff (Drake's default 1e-4 m/s costs ~30 us steps).
    tool_radius: radius of the tool's collision sphere, centred at arm.ee_point, m.
    """

    enabled: bool = False
    height: float = 0.0
    stiffness: float = 1.0e4
    dissipation: float = 1.0
    friction: float = 0.5
    stiction_tolerance: float = 0.01
    tool_radius: float = 0.01


@dataclass
class EnvironmentConfig:
    """What the arm can touch besides the human: table (a rigid surface)."""

    table: TableConfig = field(default_factory=TableConfig)

    def validate(self, prefix: str) -> None:
        t = self.table
        require_finite(f"{prefix}.table.height", [t.height])
        require_positive(f"{prefix}.table.stiffness", t.stiffness)
        require_nonnegative(f"{prefix}.table.dissipation", t.dissipation)
        require_nonnegative(f"{prefix}.table.friction", t.friction)
        require_positive(f"{prefix}.table.stiction_tolerance", t.stiction_tolerance)
        require_positive(f"{prefix}.table.tool_radius", t.tool_radius)


@dataclass
class ControlConfig:
    """Execution of the controller.

    mode: "discrete" (sampled at rate_hz, zero-order hold: the sign function is simulated as a
        real controller computer applies it) or "continuous" (integral states integrated by the
        error-controlled integrator).
    rate_hz: controller sample rate in discrete mode, Hz.
    continuous_switching: what gains.switching.kind "sign" becomes in continuous mode:
        "saturation" (boundary layer of width gains.switching.phi) or "sign". An
        error-controlled integrator cannot step across a discontinuity that the sliding variable
        crosses continuously, so "sign" in continuous mode shrinks the step to the integrator's
        floor and a 30 s run takes hours; discrete mode simulates sign faithfully.
    capture_s0: the sliding-mode layer subtracts s(0), captured at t = 0, so sigma(0) = 0 and
        there is no reaching phase (eq 14 / eq 25, the paper). false (beyond the paper): s(0) is
        not subtracted, sigma(0) = s(e(0), edot(0)), and the reaching law of eq 17 must bring
        sigma to zero first (the phase Theorem 1/2's T_r bounds). Ignored by controllers
        without a layer and by controller factories.
    anti_windup: an ISMC layer's integral z counts only the acceleration the clipped torque
        can give (back-calculation, stabilizers/anti_windup.py; docs/stability.md), with the
        joint torque limits the run is held to. false (the paper): z integrates as if every
        commanded torque were applied, and winds up while the actuators clip.
    admittance_anti_windup: the admittance's reference is the realizable one (Hanus et al.
        1987's conditioning; stabilizers/anti_windup.py `TorqueShortfall`): an offset c added to
        eq 10's reference takes up the task acceleration the arm's torque-rate limit and clip
        took from the command, so the reference follows what the arm could do instead of
        running away from it, and returns to eq 10's (critically damped at
        admittance_return_rate) once they let go (docs/stability.md, sixth session). Replaces anti_windup: e = x - x_r then has the
        error dynamics of an unlimited loop, and the layer's integral must not count the
        shortfall again. Needs anti_windup false, mode "discrete" and an
        admittance.stabilizer with a variable admittance (adaptive, energy_tank, lag_damping).
        false: eq 10's reference, whatever the arm can follow.
    admittance_return_rate: w, rad/s (> 0): c'' = delta - 2 w c' - w^2 c, the offset's return
        to eq 10's reference (20: the Panda's and UR5's ctc servo, docs/arms.md "Gains").
    delay_prediction: samples of command delay the controller predicts across (0: none). With
        N > 0 the laws read the state the arm is predicted to reach N samples on, from the
        controller's model and the commands in flight (through arm.torque_rate_limit), and the
        reference advanced as far (systems/delay_predictor.py): 1 undoes drake-franka-driver's
        one-sample delay (arm.command_delay 1; `ftismc serve` on a robot). Needs mode
        "discrete".
    """

    mode: str = "discrete"
    rate_hz: float = 1000.0
    continuous_switching: str = "saturation"
    capture_s0: bool = True
    anti_windup: bool = False
    admittance_anti_windup: bool = False
    admittance_return_rate: float = 20.0
    delay_prediction: int = 0

    def switching_kind(self, configured: str) -> str:
        """The switching function actually simulated for a configured gains.switching.kind."""
        if self.mode == "continuous" and configured == "sign":
            return self.continuous_switching
        return configured


@dataclass
class CertificateConfig:
    """The stability certificate of a run (runs/certificate.py; docs/stability.md).

    peak_speed: bound on the end effector's peak speed, m/s (the Panda's Cartesian limit is
        1.7 m/s; a hand-guided arm moving faster than this bound is not a stable coupled loop).
    final_speed: bound on its RMS speed over the last second, m/s.
    settled_speed: below this RMS speed over the last second the run is "settled", m/s.
    growth: the motion grows when the last second's RMS speed exceeds the second before's
        times this factor (dimensionless, >= 1).
    energy_tolerance: how far below zero the energy the port absorbed may dip and still count
        as passive, J (the sampled sum's rounding, and the arm's own start-up motion).
    """

    peak_speed: float = 1.0
    final_speed: float = 0.2
    settled_speed: float = 5e-3
    growth: float = 1.0
    energy_tolerance: float = 1e-2

    def validate(self, prefix: str) -> None:
        for name in ("peak_speed", "final_speed", "settled_speed"):
            require_positive(f"{prefix}.{name}", getattr(self, name))
        require_finite(f"{prefix}.growth", self.growth)
        if not self.growth >= 1.0:
            raise ConfigError(f"{prefix}.growth", f"must be >= 1, got {self.growth}")
        require_nonnegative(f"{prefix}.energy_tolerance", self.energy_tolerance)


@dataclass
class MetricsConfig:
    """How results are scored.

    settling_band: half-width of the band the task error must settle into, m.
    rmse_after: start of the windowed RMSE, s (the transient before it is excluded).
    log_period: sample period of every logged signal, s.
    certificate: the bounds of each run's stability certificate (docs/stability.md).
    """

    settling_band: float = 1e-3
    rmse_after: float = 1.0
    log_period: float = 1e-3
    certificate: CertificateConfig = field(default_factory=CertificateConfig)


TORQUE_LIMIT_ACTIONS = ("saturate", "fail", "report")
JOINT_LIMIT_ACTIONS = ("reflex", "report")


@dataclass
class SafetyConfig:
    """Checks before and while simulating (ftismc_drake/preflight.py, monitor.py;
    docs/robustness.md).

    preflight: check before simulating that the reference path x_r = x_d + xi (the desired
        path plus the admittance offset the scripted push causes) is reachable, inside the
        workspace margin and away from singular configurations, and that q0 is not singular.
    workspace_margin: every reference point must lie at least this far inside the arm's reach
        (distance from the first joint, on the task axes), m.
    singularity_margin: least allowed smallest singular value of the task Jacobian, at q0 and
        at the inverse-kinematics solution of every checked reference point, m/rad.
    check_period: time between checked reference points, s.
    monitor: watch the run (a `monitor.RunMonitor` system in the diagram): stop it on NaN/Inf in
        the arm's state or the torque, a near-singular Jacobian, or (with torque_limit_action
        "fail") a torque beyond the limit.
    monitor_singularity_margin: the run stops when the smallest singular value of the arm's task
        Jacobian falls below this, m/rad.
    monitor_period: simulated time between two checks, s; rounded up to a multiple of
        metrics.log_period (the log period itself with torque_limit_action "fail"). Between
        checks a non-finite state stops the run where the controller or the integrator meets it.
    torque_limit_action: with a torque limit (arm.torque_limit or the model's), "saturate" (the
        actuators clip the commanded torque; the summary reports the fraction of time each joint
        saturated), "fail" (the run stops the first time a commanded torque exceeds its limit) or
        "report" (nothing clips: the run shows what the controller would ask for, and the
        summary how far beyond the limits that is).
    joint_limit_action: with joint velocity or position limits (arm.velocity_limit or the
        model's; the model's position range), "reflex" (as on a Panda: the first logged sample
        with a joint rate beyond its limit or a joint outside its range stops the run, status
        "reflex", naming the joint and the value; the logs up to there are kept) or "report"
        (the run goes on; the summary says how far beyond).
    """

    preflight: bool = True
    workspace_margin: float = 0.02
    singularity_margin: float = 0.03
    check_period: float = 0.05
    monitor: bool = True
    monitor_singularity_margin: float = 0.005
    monitor_period: float = 0.01
    torque_limit_action: str = "saturate"
    joint_limit_action: str = "reflex"

    def validate(self, prefix: str) -> None:
        require_nonnegative(f"{prefix}.workspace_margin", self.workspace_margin)
        require_nonnegative(f"{prefix}.singularity_margin", self.singularity_margin)
        require_positive(f"{prefix}.check_period", self.check_period)
        require_nonnegative(f"{prefix}.monitor_singularity_margin", self.monitor_singularity_margin)
        require_positive(f"{prefix}.monitor_period", self.monitor_period)
        require_choice(f"{prefix}.torque_limit_action", self.torque_limit_action, TORQUE_LIMIT_ACTIONS)
        require_choice(f"{prefix}.joint_limit_action", self.joint_limit_action, JOINT_LIMIT_ACTIONS)


@dataclass
class Scenario:
    """One study: arm, signals, controller gains, execution, simulator and scoring."""

    name: str = "paper"
    duration: float = 30.0
    arm: ArmConfig = field(default_factory=ArmConfig)
    mismatch: MismatchConfig = field(default_factory=MismatchConfig)
    trajectory: TrajectoryConfig = field(default_factory=TrajectoryConfig)
    human: HumanForceConfig = field(default_factory=HumanForceConfig)
    sensing: SensingConfig = field(default_factory=SensingConfig)
    admittance: AdmittanceConfig = field(default_factory=AdmittanceConfig)
    disturbance: DisturbanceConfig = field(default_factory=DisturbanceConfig)
    environment: EnvironmentConfig = field(default_factory=EnvironmentConfig)
    gains: Gains = field(default_factory=Gains)
    control: ControlConfig = field(default_factory=ControlConfig)
    metrics: MetricsConfig = field(default_factory=MetricsConfig)
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    simulator: SimulatorConfig = field(
        default_factory=lambda: SimulatorConfig(
            integration_scheme="runge_kutta3", max_step_size=0.01, accuracy=1e-4,
            use_error_control=True,
        )
    )

    @property
    def task_dim(self) -> int:
        return len(self.arm.task_axes)

    def validate(self) -> None:
        """Checks every field against the range its equation needs; raises ConfigError."""
        require_positive("duration", self.duration)
        a = self.arm
        for axis in a.task_axes:
            require_choice("arm.task_axes", axis, AXIS_INDEX)
        if len(set(a.task_axes)) != len(a.task_axes) or not a.task_axes:
            raise ConfigError("arm.task_axes", f"must be distinct world axes, got {a.task_axes}")
        d = self.task_dim
        require_length("arm.ee_point", a.ee_point, 3)
        if a.task_origin:
            require_length("arm.task_origin", a.task_origin, d)
        if a.torque_limit:
            require_positive("arm.torque_limit", a.torque_limit)
        if a.velocity_limit:
            require_positive("arm.velocity_limit", a.velocity_limit)
        if a.torque_rate_limit:
            require_positive("arm.torque_rate_limit", a.torque_rate_limit)
            if self.control.mode != "discrete":
                raise ConfigError("arm.torque_rate_limit", "needs control.mode: discrete (the limit is per controller "
                                  "sample, as libfranka's at 1 kHz); give [] for a continuous run")
        if isinstance(a.command_delay, bool) or not isinstance(a.command_delay, int) or a.command_delay < 0:
            raise ConfigError("arm.command_delay", f"must be a whole number of samples >= 0, got {a.command_delay!r}")
        if not 0.0 <= a.late_command_fraction < 1.0:
            raise ConfigError("arm.late_command_fraction", f"must be in [0, 1), got {a.late_command_fraction!r}")
        if a.late_command_fraction and a.command_delay != 1:
            raise ConfigError("arm.late_command_fraction", "needs arm.command_delay: 1 (late answers of the driver's link)")
        if isinstance(a.late_command_seed, bool) or not isinstance(a.late_command_seed, int) or a.late_command_seed < 0:
            raise ConfigError("arm.late_command_seed", f"must be an integer >= 0, got {a.late_command_seed!r}")
        if a.command_delay and self.control.mode != "discrete":
            raise ConfigError("arm.command_delay", "needs control.mode: discrete (the delay is one controller sample)")
        if a.command_ages:
            if a.command_delay != 1 or a.late_command_fraction:
                raise ConfigError("arm.command_ages", "needs arm.command_delay: 1 and no late_command_fraction (it replays the driver's link)")
            if not Path(a.command_ages).is_file():
                raise ConfigError("arm.command_ages", f"no file {a.command_ages}")
        p = self.control.delay_prediction
        if isinstance(p, bool) or not isinstance(p, int) or p < 0:
            raise ConfigError("control.delay_prediction", f"must be a whole number of samples >= 0, got {p!r}")
        if p and self.control.mode != "discrete":
            raise ConfigError("control.delay_prediction", "needs control.mode: discrete (it predicts over controller samples)")
        require_positive("control.admittance_return_rate", self.control.admittance_return_rate)
        require_finite("control.admittance_return_rate", [self.control.admittance_return_rate])
        if self.control.admittance_anti_windup:
            if self.control.anti_windup or self.control.mode != "discrete":
                raise ConfigError("control.admittance_anti_windup", "needs control.anti_windup: false (the reference "
                                  "takes the shortfall the layer's integral would count: both count it twice) and "
                                  "control.mode: discrete")
            if self.admittance.stabilizer not in ("adaptive", "energy_tank", "lag_damping"):
                raise ConfigError("control.admittance_anti_windup", f"needs admittance.stabilizer adaptive, energy_tank "
                                  f"or lag_damping (a variable admittance), got {self.admittance.stabilizer!r}")
        m = self.mismatch
        for name in ("mass_error_percent", "length_error_percent"):
            require_finite(f"mismatch.{name}", getattr(m, name))
            if not getattr(m, name) > -100.0:
                raise ConfigError(f"mismatch.{name}", f"must be > -100, got {getattr(m, name)}")
        require_nonnegative("mismatch.payload_kg", m.payload_kg)
        require_length("mismatch.payload_point", m.payload_point, 3)
        require_nonnegative("mismatch.joint_friction", m.joint_friction)
        t = self.trajectory
        for name in ("center", "e1", "e2"):
            require_length(f"trajectory.{name}", getattr(t, name), d)
        require_nonnegative("trajectory.radius", t.radius)
        require_nonnegative("trajectory.rate", t.rate)
        self.human.validate("human", d)
        self.sensing.validate("sensing", d)
        self.admittance.validate("admittance", d, self.control.rate_hz)
        if self.admittance.lag_damping.contact_observer and self.sensing.force not in ("truth", "sensor"):
            raise ConfigError("admittance.lag_damping.contact_observer", f"needs sensing.force truth or sensor (the "
                              f"{self.sensing.force!r} estimate already holds the whole external force)")
        lag_damping, sensor = self.admittance.lag_damping, self.sensing.sensor
        if lag_damping.sensor_energy and lag_damping.contact_observer and self.sensing.force == "sensor":
            raise ConfigError("admittance.lag_damping.sensor_energy", "cannot go with contact_observer (the force read "
                              "is then the sensor's plus the contact observer's, which the sensor's inverse does not undo)")
        if lag_damping.sensor_energy and self.sensing.force == "sensor" and sensor.rate_hz != self.control.rate_hz:
            raise ConfigError("admittance.lag_damping.sensor_energy", f"needs sensing.sensor.rate_hz equal to "
                              f"control.rate_hz (the inverse pairs their samples), got {sensor.rate_hz} and "
                              f"{self.control.rate_hz}")
        require_length("disturbance.joints", self.disturbance.joints, 2)
        for k, pulse in enumerate(self.disturbance.pulses):
            name = f"disturbance.pulses[{k}]"
            if not self.disturbance.enabled:
                raise ConfigError("disturbance.pulses", "needs disturbance.enabled: true (use scale: 0 for pulses alone)")
            require_finite(f"{name}.start", [pulse.start])
            require_finite(f"{name}.end", [pulse.end])
            require_nonnegative(f"{name}.start", pulse.start)
            if not pulse.end > pulse.start:
                raise ConfigError(f"{name}.end", f"must be > start = {pulse.start}, got {pulse.end}")
            require_length(f"{name}.torque", pulse.torque, 2)
            require_finite(f"{name}.torque", pulse.torque)
        require_choice("control.mode", self.control.mode, MODES)
        require_choice("control.continuous_switching", self.control.continuous_switching, ("saturation", "sign"))
        require_positive("control.rate_hz", self.control.rate_hz)
        require_positive("metrics.settling_band", self.metrics.settling_band)
        require_nonnegative("metrics.rmse_after", self.metrics.rmse_after)
        require_positive("metrics.log_period", self.metrics.log_period)
        self.metrics.certificate.validate("metrics.certificate")
        require_positive("simulator.accuracy", self.simulator.accuracy)
        require_positive("simulator.max_step_size", self.simulator.max_step_size)
        require_choice("simulator.integration_scheme", self.simulator.integration_scheme, GetIntegrationSchemes())
        require_finite("arm.q0", a.q0)
        require_finite("arm.v0", a.v0)
        require_finite("disturbance.scale", self.disturbance.scale)
        for name, value in (("arm.ee_point", a.ee_point), ("arm.task_origin", a.task_origin),
                            ("mismatch.payload_point", m.payload_point), ("trajectory.center", t.center),
                            ("trajectory.phase", t.phase), ("trajectory.e1", t.e1), ("trajectory.e2", t.e2)):
            require_finite(name, value)
        joints = self.disturbance.joints
        require_nonnegative("disturbance.joints", joints)
        if len(set(joints)) != len(joints):
            raise ConfigError("disturbance.joints", f"must be two different joints, got {joints}")
        require_nonnegative("simulator.start_time", self.simulator.start_time)
        require_nonnegative("simulator.target_realtime_rate", self.simulator.target_realtime_rate)
        self.safety.validate("safety")
        self.environment.validate("environment")
        self.gains.validate("gains")


def load_scenario(path: str | Path | None = None, overrides: str | Sequence[str] = (), *,
                  duration: float | None = None, source: str = "--set") -> Scenario:
    """Loads a scenario YAML (default: the paper's; a bare name is looked up among the shipped
    ones), applies YAML `overrides` in order and an optional `duration` (s), and validates it."""
    path = Path(path) if path is not None else SCENARIOS_DIR / "paper.yaml"
    if not path.is_file() and (SCENARIOS_DIR / path.name).is_file() and not path.parent.name:
        path = SCENARIOS_DIR / path.name
    if not path.is_file():
        shipped = ", ".join(sorted(p.name for p in SCENARIOS_DIR.glob("*.yaml")))
        raise FileNotFoundError(f"scenario file not found: {path} (shipped scenarios: {shipped})")
    scenario = load_typed_yaml(Scenario, filename=str(path), source=str(path))
    for text in [overrides] if isinstance(overrides, str) else overrides:
        scenario = apply_overrides(scenario, text, source)
    if duration is not None:
        scenario.duration = float(duration)
    scenario.validate()
    return scenario


def apply_overrides(scenario: Scenario, text: str, source: str = "--set") -> Scenario:
    """`scenario` with the fields given in the YAML `text` replaced; errors name the key."""
    return load_typed_yaml(Scenario, data=text, defaults=scenario, source=f"{source} {text!r}")


def dump_scenario(scenario: Scenario) -> str:
    return yaml_dump_typed(scenario)
