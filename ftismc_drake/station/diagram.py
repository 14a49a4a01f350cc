"""Builds the closed-loop diagram of a scenario and a controller (the bridge from a Scenario to
Drake systems: every system below is given parameters, never the scenario)."""

from __future__ import annotations

import dataclasses
import importlib
import importlib.util
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Protocol, Union

import numpy as np
from pydrake.geometry import SceneGraph
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import Diagram, DiagramBuilder, InputPort, OutputPort, System
from pydrake.systems.primitives import (Adder, FirstOrderLowPassFilter, Gain, LogVectorOutput, MatrixGain, Multiplexer,
                                        VectorLogSink)

from ftismc_drake.arms.plant import JointLimits, make_model_plant, model_limits
from ftismc_drake.arms.urdf import ArmLoadReport
from ftismc_drake.station.scenario import Scenario
# The station's pieces, re-exported here where callers have always found them.
from ftismc_drake.station.station import (  # noqa: F401
    ACCELERATION,
    CONTACT,
    DISTURBANCE,
    FORCE_MEASURED,
    HUMAN_FORCE,
    HUMAN_GOAL,
    STATE,
    TORQUE_COMMANDED,
    TORQUE_EXTERNAL,
    TORQUE_MEASURED,
    HumanSource,
    Station,
    add_station,
    add_world,
    check_start_within_limits,
    has_torque_limit,
    hold_torque,
    joint_limits,
    load_arm,
    recorded_force,
    scenario_momentum_observer,
    task_selection,
)
from ftismc_drake.systems.admittance import AdmittanceFilter
from ftismc_drake.systems.controllers import (
    ControllerFactory,
    ControllerSpec,
    Gains,
    check_controller_diagram,
    check_name,
    make_controller,
)
from ftismc_drake.systems.controllers.base import Execution
from ftismc_drake.systems.delay_predictor import DelayPredictor, reference_shift
from ftismc_drake.systems.monitor import MonitorLimits, RunMonitor
from ftismc_drake.systems.sensing.external_torque import ExternalTorqueToForce
from ftismc_drake.systems.sensing.faults import FaultGuard, SensorFault
from ftismc_drake.systems.sensing.force_sensor import low_pass_pole
from ftismc_drake.systems.sensing.fixed_time_observer import FixedTimeForceObserver
from ftismc_drake.systems.sensing.momentum_observer import MomentumObserver
from ftismc_drake.systems.stabilizers.anti_windup import TorqueShortfall
from ftismc_drake.systems.stabilizers.instability_index import InstabilityIndex
from ftismc_drake.systems.stabilizers.lag_damping import LagDamping, Servo, sensor_lag
from ftismc_drake.systems.stabilizers.passivity import PassivityController, PortVelocity
from ftismc_drake.systems.stabilizers.variable_admittance import VariableAdmittance
from ftismc_drake.systems.task_space import TaskKinematics, TaskSelection
from ftismc_drake.systems.trajectory import DesiredTrajectory
from ftismc_drake.util.formatting import first_line
from ftismc_drake.util.validation import ConfigError

# A registered controller name (controllers.CONTROLLER_NAMES) or a factory of the controller
# contract (controllers.contract.ControllerFactory).
Controller = Union[str, ControllerFactory]

# Called with (builder, plant, scene_graph) just before Build, to add systems that only watch
# the loop (a Meshcat visualizer, extra loggers) without changing it.
BeforeBuild = Callable[[DiagramBuilder, MultibodyPlant, SceneGraph], None]

# The logged rows of the controller model's terms (task_space.unpack_model_terms).
MODEL_TERMS = "model_terms"


@dataclass
class BuiltDiagram:
    """The pieces of a built scenario diagram that callers need to run and read it."""

    diagram: Diagram
    plant: MultibodyPlant
    model_plant: MultibodyPlant
    controller: Diagram
    controller_name: str
    task: TaskSelection
    kinematics: TaskKinematics
    log: VectorLogSink
    log_layout: dict[str, slice]
    limits: JointLimits | None = None
    load_report: ArmLoadReport | None = None
    # Named systems of the loop (trajectory, admittance, human, disturbance and the sensing).
    systems: dict = field(default_factory=dict)

    def seed(self, root_context) -> None:
        """Seeds the random sources in a root context of `diagram` (the F/T sensor's noise),
        so a run is the same in every process; call before simulating."""
        sensor = self.systems.get("force_sensor")
        if sensor is not None:
            sensor.seed_noise(root_context)


class StationPorts(Protocol):
    """What the controller side is wired to: a station's named ports (`station.station.Station`
    for the simulated world in the same builder, `ExportedPorts` for a station Diagram, such as
    the hardware station over LCM)."""

    def output(self, name: str) -> OutputPort: ...

    def input(self, name: str) -> InputPort: ...

    def has_output(self, name: str) -> bool: ...

    def connect_command(self, builder: DiagramBuilder, port: OutputPort) -> None: ...


@dataclass
class ExportedPorts:
    """The named ports of a station Diagram added to a builder (names as in `station.station`,
    `arm` their prefix)."""

    system: Diagram
    arm: str

    def port_name(self, name: str) -> str:
        return name if "." in name else f"{self.arm}.{name}"

    def output(self, name: str) -> OutputPort:
        return self.system.GetOutputPort(self.port_name(name))

    def input(self, name: str) -> InputPort:
        return self.system.GetInputPort(self.port_name(name))

    def has_output(self, name: str) -> bool:
        return self.system.HasOutputPort(self.port_name(name))

    def connect_command(self, builder: DiagramBuilder, port: OutputPort) -> None:
        builder.Connect(port, self.input(TORQUE_COMMANDED))


@dataclass
class ControllerSide:
    """What runs on the robot's computer: the desired path, the admittance filter, the sensing
    of the human's force and the controller, wired to a station's ports."""

    controller: Diagram
    controller_name: str
    model_plant: MultibodyPlant
    spec: ControllerSpec
    trajectory: DesiredTrajectory
    admittance: AdmittanceFilter
    force_port: OutputPort
    systems: dict


def wire_observer(builder: DiagramBuilder, station: StationPorts, name: str, observer: System) -> System:
    """Adds a momentum-based observer of the human's force and wires it to the station's
    measured state and torque (and to the known disturbance torque when it takes one)."""
    observer = builder.AddNamedSystem(name, observer)
    builder.Connect(station.output(STATE), observer.GetInputPort("plant_state"))
    builder.Connect(station.output(TORQUE_MEASURED), observer.GetInputPort("generalized_force"))
    if observer.HasInputPort("known_torque"):
        builder.Connect(station.output(DISTURBANCE), observer.GetInputPort("known_torque"))
    return observer


def momentum_observer(scenario: Scenario, station: StationPorts, model_plant: MultibodyPlant,
                      model_task: TaskSelection) -> MomentumObserver:
    """The momentum observer of sensing.observer (gain, rate, disturbance subtraction)."""
    known = scenario.sensing.observer.subtract_disturbance and station.has_output(DISTURBANCE)
    return scenario_momentum_observer(scenario, model_plant, model_task, with_known_torque=known)


def add_sensing(builder: DiagramBuilder, scenario: Scenario, station: StationPorts,
                model_plant: MultibodyPlant, model_task: TaskSelection) -> tuple[OutputPort, dict]:
    """The force the admittance filter reads (sensing.force) and the systems that make it on
    the robot's side: the true force, the station's F/T sensor reading, the momentum or
    fixed-time observer's estimate from the measured joint state and torque, or the robot's own
    external-torque estimate mapped to the task; then, with sensing.fault, the fault and its
    guard. Returns (the port, {name: system})."""
    sensing = scenario.sensing
    port = station.output(HUMAN_FORCE) if sensing.force == "truth" else None
    systems = {}
    if sensing.force == "sensor":
        port = station.output(FORCE_MEASURED)
    elif sensing.force == "observer":
        observer = wire_observer(builder, station, "momentum_observer",
                                 momentum_observer(scenario, station, model_plant, model_task))
        port, systems["momentum_observer"] = observer.GetOutputPort("force_estimate"), observer
    elif sensing.force == "fixed_time_observer":
        o = sensing.fixed_time
        known = o.subtract_disturbance and station.has_output(DISTURBANCE)
        observer = wire_observer(builder, station, "fixed_time_observer", FixedTimeForceObserver(
            model_plant, model_task, o.rate_bound, o.mu, 1.0 / o.rate_hz, with_known_torque=known))
        port, systems["fixed_time_observer"] = observer.GetOutputPort("force_estimate"), observer
    elif sensing.force == "robot_estimate":
        to_force = builder.AddNamedSystem("external_torque_to_force", ExternalTorqueToForce(model_plant, model_task))
        builder.Connect(station.output(STATE), to_force.GetInputPort("plant_state"))
        builder.Connect(station.output(TORQUE_EXTERNAL), to_force.GetInputPort("torque_external"))
        port, systems["external_torque_to_force"] = to_force.GetOutputPort("force_estimate"), to_force
    f = sensing.fault
    if f.kind != "none":
        d = scenario.task_dim
        fault = builder.AddNamedSystem("sensor_fault", SensorFault(d, f.kind, f.t_start, f.t_end, f.limit))
        guard = builder.AddNamedSystem("fault_guard", FaultGuard(d, 1.0 / f.rate_hz, f.policy, f.limit, f.decay_time))
        builder.Connect(port, fault.GetInputPort("force"))
        builder.Connect(fault.GetOutputPort("measured"), guard.GetInputPort("measured"))
        builder.Connect(fault.GetOutputPort("status"), guard.GetInputPort("status"))
        port = guard.GetOutputPort("force")
        systems.update(sensor_fault=fault, fault_guard=guard)
    return port, systems


def reads_sampled_status(scenario: Scenario) -> bool:
    """Whether the controller side reads the robot's sampled status (sensing.force
    robot_estimate with a discrete controller): a robot's controller sees q and tau_ext only as
    sampled at each status and held, so the in-process loop reads them so too, and is the same
    sampled system as `ftismc serve` against `ftismc sim-robot` (docs/robot.md)."""
    return scenario.sensing.force == "robot_estimate" and scenario.control.mode == "discrete"


def admittance_filter(scenario: Scenario, sampled: bool = False) -> System:
    """Eq 10 as the paper has it (`AdmittanceFilter`), or, with admittance.stabilizer
    "adaptive" or "energy_tank", eq 10 with adapted damping and mass (`VariableAdmittance`).
    `sampled`: the force it reads is sampled at the controller's rate and held (a status), so
    eq 10 is discretized exactly under that hold (`AdmittanceFilter`'s period)."""
    adm = scenario.admittance
    period = 1.0 / scenario.control.rate_hz
    # The realizable reference's return rate (0: no shortfall input, eq 10's reference).
    shortfall = scenario.control.admittance_return_rate if scenario.control.admittance_anti_windup else 0.0
    if adm.stabilizer in ("adaptive", "energy_tank"):
        tank = adm.tank if adm.stabilizer == "energy_tank" else None
        return VariableAdmittance(adm.mass, adm.damping, adm.stiffness, period, adm.adaptive, tank, return_rate=shortfall)
    if adm.stabilizer == "lag_damping":
        # The mass held: raising the damping alone is passive (no tank to pay from).
        lag = adm.lag_damping
        return VariableAdmittance(adm.mass, adm.damping, adm.stiffness, period,
                                  dataclasses.replace(adm.adaptive, scale_mass=False), damping_floor=True,
                                  return_rate=shortfall, use_index=lag.adaptive_law,
                                  stored_energy=lag.need_stored_energy)
    return AdmittanceFilter(adm.mass, adm.damping, adm.stiffness, period if sampled else 0.0)


def add_stabilizer(builder: DiagramBuilder, scenario: Scenario, force_port: OutputPort, admittance: System,
                   station: StationPorts, model_plant: MultibodyPlant, model_task: TaskSelection,
                   controller_torque: OutputPort | None = None, controller: str | None = None) -> tuple[OutputPort, dict]:
    """What sits between the force read and the admittance filter (admittance.stabilizer):
    the passivity controller, whose port velocity the robot measures through its own model; or,
    for the variable admittance, the instability index of the force read. Sampled at the
    controller's rate. `controller_torque`: the controller's command, which lag_damping's
    need-driven term reads; `controller`: its name, for lag_damping's model gate (`lag_model`).
    Returns (the force the admittance filter reads, {name: system})."""
    adm, d = scenario.admittance, scenario.task_dim
    period = 1.0 / scenario.control.rate_hz
    if adm.stabilizer == "passivity":
        velocity = builder.AddNamedSystem("port_velocity", PortVelocity(model_plant, model_task))
        pc = builder.AddNamedSystem("passivity_controller", PassivityController(d, period, adm.passivity,
                                                                                read_lag(scenario)))
        builder.Connect(station.output(STATE), velocity.GetInputPort("plant_state"))
        builder.Connect(force_port, pc.GetInputPort("force"))
        builder.Connect(velocity.GetOutputPort("velocity"), pc.GetInputPort("velocity"))
        return pc.GetOutputPort("force"), {"port_velocity": velocity, "passivity_controller": pc}
    if adm.stabilizer in ("adaptive", "energy_tank", "lag_damping"):
        contact = {}
        if adm.stabilizer == "lag_damping" and adm.lag_damping.contact_observer:
            force_port = add_contact_observer(builder, scenario, force_port, station, model_plant, model_task, contact)
        index = builder.AddNamedSystem("instability_index", InstabilityIndex(d, period, adm.index))
        builder.Connect(force_port, index.GetInputPort("force"))
        builder.Connect(index.GetOutputPort("index"), admittance.GetInputPort("index"))
        systems = {"instability_index": index, **contact}
        if adm.stabilizer == "lag_damping":
            velocity = builder.AddNamedSystem("port_velocity", PortVelocity(model_plant, model_task))
            lag = builder.AddNamedSystem("lag_damping", LagDamping(d, period, read_lag(scenario, True), adm.lag_damping,
                                                                    max(adm.mass), **need_limits(scenario, model_plant),
                                                                    **lag_model(scenario, model_plant, model_task, controller),
                                                                    sensor_pole=sensor_pole(scenario)))
            builder.Connect(station.output(STATE), velocity.GetInputPort("plant_state"))
            if lag.HasInputPort("plant_state"):
                builder.Connect(station.output(STATE), lag.GetInputPort("plant_state"))
            if lag.HasInputPort("torque"):
                builder.Connect(controller_torque, lag.GetInputPort("torque"))
            if lag.HasInputPort("stored_energy"):
                builder.Connect(admittance.GetOutputPort("stored_energy"), lag.GetInputPort("stored_energy"))
            builder.Connect(force_port, lag.GetInputPort("force"))
            builder.Connect(velocity.GetOutputPort("velocity"), lag.GetInputPort("velocity"))
            builder.Connect(lag.GetOutputPort("damping"), admittance.GetInputPort("damping_floor"))
            systems.update(port_velocity=velocity, lag_damping=lag)
        return force_port, systems
    return force_port, {}


def lag_model(scenario: Scenario, model_plant: MultibodyPlant, model_task: TaskSelection,
              controller: str | None) -> dict:
    """With lag_damping.model_gate, the coupled model's axes (k_m, k_b, k_k) and inner loop:
    computed torque's kp, kd through the heaviest task mass at arm.q0 (the largest eigenvalue of
    Xi^-1 in the controller's model), every other controller exact tracking (lag_damping.py)."""
    adm = scenario.admittance
    if not adm.lag_damping.model_gate:
        return {}
    axes = tuple(zip(adm.mass, adm.damping, adm.stiffness))
    if controller != "ctc":
        return {"model_axes": axes}
    q0 = np.asarray(scenario.arm.q0, dtype=float)
    ts = TaskKinematics(model_plant, model_task).evaluate(np.concatenate([q0, np.zeros(model_plant.num_velocities())]))
    gains = scenario.gains.ctc
    return {"model_axes": axes, "servo": Servo(gains.kp, gains.kd, float(np.max(np.linalg.eigvalsh(ts.Xi_inv))))}


def need_limits(scenario: Scenario, model_plant: MultibodyPlant) -> dict:
    """With lag_damping.need_damping_ratio, the joint velocity and torque limits its signs read:
    arm.velocity_limit and arm.torque_limit, else the controller's model's own (a robot's
    controller knows its arm's); a limit infinite on every joint, or a sign set to 0, is no sign."""
    if not scenario.admittance.lag_damping.need_damping_ratio > 0:
        return {}
    a, model = scenario.arm, model_limits(model_plant)
    velocity = tuple(float(v) for v in a.velocity_limit) or tuple(model.velocity)
    torque = tuple(float(v) for v in a.torque_limit) or tuple(model.torque)
    lag = scenario.admittance.lag_damping
    speed_sign = lag.need_joint_speed > 0 and np.any(np.isfinite(velocity))
    return {"velocity_limit": velocity if speed_sign else (),
            "num_positions": model_plant.num_positions(),
            "torque_limit": torque if np.any(np.isfinite(torque)) and lag.need_torque > 0 else ()}


def add_contact_observer(builder: DiagramBuilder, scenario: Scenario, force_port: OutputPort, station: StationPorts,
                         model_plant: MultibodyPlant, model_task: TaskSelection, systems: dict) -> OutputPort:
    """f_read + f_ext_hat - L f_read (lag_damping.py's `contact_observer`): a momentum observer
    of the whole external force (sensing.observer's gain, rate and disturbance subtraction),
    less the force read through the observer's own lag L (Drake's first-order low-pass, time
    constant 1/K_O), added to the force read. Returns the sum's port; fills `systems`."""
    o, d = scenario.sensing.observer, scenario.task_dim
    observer = wire_observer(builder, station, "contact_observer",
                             momentum_observer(scenario, station, model_plant, model_task))
    lagged = builder.AddNamedSystem("read_lagged", FirstOrderLowPassFilter(1.0 / float(np.min(o.gain)), d))
    negate = builder.AddNamedSystem("read_lagged_negated", Gain(-1.0, d))
    total = builder.AddNamedSystem("contact_force_read", Adder(3, d))
    builder.Connect(force_port, lagged.get_input_port())
    builder.Connect(lagged.get_output_port(), negate.get_input_port())
    builder.Connect(force_port, total.get_input_port(0))
    builder.Connect(observer.GetOutputPort("force_estimate"), total.get_input_port(1))
    builder.Connect(negate.get_output_port(), total.get_input_port(2))
    systems.update(contact_observer=observer, read_lagged=lagged, contact_force_read=total)
    return total.get_output_port()


def sensor_pole(scenario: Scenario) -> float | None:
    """With lag_damping.sensor_energy and an F/T sensor, the pole of its low-pass at its rate (the
    energy sign inverts it, lag_damping.py); else None."""
    s = scenario.sensing
    if not (scenario.admittance.lag_damping.sensor_energy and s.force == "sensor"):
        return None
    return low_pass_pole(s.sensor.cutoff_hz, 1.0 / s.sensor.rate_hz)


def read_lag(scenario: Scenario, always: bool = False) -> float:
    """The first-order lag (s) of the force read behind the true force that the stabilizer
    counts: 1 / K_O for the momentum observer (one gain on every joint: the lag of the task
    force is the joints' lag), for the passivity observer only with passivity.lag_compensation
    (or `always`); with lag_damping.sensor_lag and `always`, the F/T sensor's own lag (the larger
    of the two beside a contact observer); else 0."""
    s, p = scenario.sensing, scenario.admittance.passivity
    lag_damping = scenario.admittance.stabilizer == "lag_damping"
    sensor = (sensor_lag(s.sensor.cutoff_hz, s.sensor.rate_hz)
              if always and lag_damping and scenario.admittance.lag_damping.sensor_lag and s.force == "sensor" else 0.0)
    contact = lag_damping and scenario.admittance.lag_damping.contact_observer
    if not ((always or p.lag_compensation) and (s.force == "observer" or contact)):
        return sensor
    return max(sensor, 1.0 / float(np.min(s.observer.gain)))  # the slowest joint's lag


def stabilizer_signals(stabilizer: dict, admittance: System) -> dict:
    """The stabilizer's signals to log (none without one, so default runs log what they did)."""
    if "passivity_controller" in stabilizer:
        pc = stabilizer["passivity_controller"]
        return {"port_energy": pc.GetOutputPort("energy"), "injected_damping": pc.GetOutputPort("damping")}
    if "instability_index" in stabilizer:
        signals = {"instability_index": stabilizer["instability_index"].GetOutputPort("index"),
                   "admittance_gains": admittance.GetOutputPort("gains"), "tank": admittance.GetOutputPort("tank")}
        if "lag_damping" in stabilizer:
            signals["lag_stiffness"] = stabilizer["lag_damping"].GetOutputPort("stiffness")
            if stabilizer["lag_damping"].HasOutputPort("lag_counts"):
                signals["lag_model"] = stabilizer["lag_damping"].GetOutputPort("lag_counts")
            if stabilizer["lag_damping"].HasOutputPort("need"):
                signals["lag_need"] = stabilizer["lag_damping"].GetOutputPort("need")
        if "torque_shortfall" in stabilizer:
            signals["admittance_shortfall"] = stabilizer["torque_shortfall"].GetOutputPort("lost_acceleration")
        return signals
    return {}


def make_controller_side(scenario: Scenario, controller: Controller, sampled: bool | None = None) -> ControllerSide:
    """The robot computer's systems, not yet in a builder: the controller (from its own model
    plant, with the scenario's mass and length errors), the desired path x_d and the
    admittance filter (eq 10). `sampled`: the station's outputs are samples held over each
    period (a hardware station; default `reads_sampled_status(scenario)`)."""
    a, mm = scenario.arm, scenario.mismatch
    model_plant = make_model_plant(
        a.model,
        mass_scale=1.0 + mm.mass_error_percent / 100.0,
        length_scale=1.0 + mm.length_error_percent / 100.0,
    )
    spec = controller_spec(scenario, model_plant)
    ctrl = make_scenario_controller(controller, spec)
    return ControllerSide(ctrl, ctrl.get_name(), model_plant, spec, desired_trajectory(scenario),
                          admittance_filter(scenario, reads_sampled_status(scenario) if sampled is None else sampled),
                          None, {})


def add_controller_systems(builder: DiagramBuilder, side: ControllerSide, *, admittance: bool = True) -> None:
    """Adds the controller and the desired path (and the admittance filter) to `builder`."""
    builder.AddNamedSystem("controller", side.controller)
    builder.AddNamedSystem("desired_trajectory", side.trajectory)
    if admittance:
        builder.AddNamedSystem("admittance", side.admittance)


def wire_controller_side(builder: DiagramBuilder, scenario: Scenario, side: ControllerSide,
                         station: StationPorts) -> ControllerSide:
    """Connects the robot computer's systems (in `builder`) to each other and to `station`'s
    ports, with the sensing of the human's force and the stabilizer (admittance.stabilizer);
    fills `side.force_port` (the force read, before any stabilizer) and `side.systems`."""
    ctrl, traj, admittance = side.controller, side.trajectory, side.admittance
    builder.Connect(traj.get_output_port(), admittance.GetInputPort("desired"))
    if not scenario.control.delay_prediction:
        builder.Connect(admittance.GetOutputPort("reference"), ctrl.GetInputPort("reference"))
        builder.Connect(station.output(STATE), ctrl.GetInputPort("plant_state"))
    station.connect_command(builder, ctrl.GetOutputPort("generalized_force"))
    side.force_port, side.systems = add_sensing(builder, scenario, station, side.model_plant, side.spec.task)
    if scenario.control.delay_prediction:
        add_delay_prediction(builder, scenario, side, station, admittance.GetOutputPort("reference"))
    stabilized, stabilizer = add_stabilizer(builder, scenario, side.force_port, admittance, station,
                                            side.model_plant, side.spec.task, ctrl.GetOutputPort("generalized_force"),
                                            side.controller_name)
    side.systems.update(stabilizer)
    builder.Connect(stabilized, admittance.GetInputPort("force"))
    if scenario.control.admittance_anti_windup:
        add_admittance_anti_windup(builder, side, station)
    return side


def add_admittance_anti_windup(builder: DiagramBuilder, side: ControllerSide, station: StationPorts) -> None:
    """control.admittance_anti_windup: the shortfall J M^-1 (tau_applied - tau_cmd) of the
    controller's model (`TorqueShortfall`), from the controller's (held) torque and the torque
    the station's arm applies, into the variable admittance's acceleration."""
    spec = side.spec
    if not side.controller.HasOutputPort(MODEL_TERMS):
        raise ConfigError("control.admittance_anti_windup", f"needs the controller's {MODEL_TERMS!r} output (J, M of its "
                          f"model); {side.controller_name!r} has none")
    shortfall = builder.AddNamedSystem("torque_shortfall", TorqueShortfall(spec.task_dim, spec.num_velocities))
    builder.Connect(side.controller.GetOutputPort(MODEL_TERMS), shortfall.GetInputPort("model_terms"))
    builder.Connect(side.controller.GetOutputPort("generalized_force"), shortfall.GetInputPort("commanded"))
    builder.Connect(station.output(TORQUE_MEASURED), shortfall.GetInputPort("applied"))
    builder.Connect(shortfall.GetOutputPort("lost_acceleration"), side.admittance.GetInputPort("lost_acceleration"))
    side.systems["torque_shortfall"] = shortfall


def add_delay_prediction(builder: DiagramBuilder, scenario: Scenario, side: ControllerSide,
                         station: StationPorts, reference: OutputPort) -> None:
    """control.delay_prediction N: the laws read the state N samples on (`DelayPredictor`, from
    the controller's model, its torque commands and the station's external-torque estimate
    where it has one) and the reference advanced N h (`reference_shift`, a C++ MatrixGain)."""
    ctrl, plant, n_pred = side.controller, side.model_plant, scenario.control.delay_prediction
    period = 1.0 / scenario.control.rate_hz
    n = plant.num_velocities()
    rate = scenario.arm.torque_rate_limit
    predictor = builder.AddNamedSystem("delay_predictor", DelayPredictor(
        plant, period, n_pred, hold_torque(scenario, plant),
        np.broadcast_to(np.asarray(rate, dtype=float), (n,)) if rate else None,
        external=station.has_output(TORQUE_EXTERNAL)))
    builder.Connect(station.output(STATE), predictor.GetInputPort("plant_state"))
    builder.Connect(ctrl.GetOutputPort("generalized_force"), predictor.GetInputPort("commanded"))
    if station.has_output(TORQUE_EXTERNAL):
        builder.Connect(station.output(TORQUE_EXTERNAL), predictor.GetInputPort("torque_external"))
    builder.Connect(predictor.GetOutputPort("state_predicted"), ctrl.GetInputPort("plant_state"))
    shift = builder.AddNamedSystem("reference_shift", MatrixGain(reference_shift(scenario.task_dim, n_pred * period)))
    builder.Connect(reference, shift.get_input_port())
    builder.Connect(shift.get_output_port(), ctrl.GetInputPort("reference"))
    side.systems.update(delay_predictor=predictor, reference_shift=shift)


def add_controller_side(builder: DiagramBuilder, scenario: Scenario, controller: Controller,
                        station: StationPorts, sampled: bool | None = None) -> ControllerSide:
    """Adds the robot computer's side to `builder` and wires it to `station`: the controller,
    the desired path x_d, the admittance filter (eq 10) and the force it reads. `sampled`: as
    `make_controller_side`'s (True for a hardware station, whose outputs hold each status)."""
    side = make_controller_side(scenario, controller, sampled)
    add_controller_systems(builder, side)
    return wire_controller_side(builder, scenario, side, station)


def execution_of(scenario: Scenario) -> Execution:
    return Execution(scenario.control.mode, 1.0 / scenario.control.rate_hz)


def effective_gains(scenario: Scenario) -> Gains:
    """The scenario's gains with the switching function that the execution mode simulates."""
    kind = scenario.control.switching_kind(scenario.gains.switching.kind)
    if kind == scenario.gains.switching.kind:
        return scenario.gains
    switching = dataclasses.replace(scenario.gains.switching, kind=kind)
    return dataclasses.replace(scenario.gains, switching=switching)


def desired_trajectory(scenario: Scenario) -> DesiredTrajectory:
    """The desired path x_d of the scenario (eq 11 for the paper's): the one place it is made,
    for the diagram, the preflight check and the studies alike."""
    t = scenario.trajectory
    return DesiredTrajectory(t.center, t.radius, t.rate, t.e1, t.e2, t.phase)


def controller_spec(scenario: Scenario, model_plant: MultibodyPlant) -> ControllerSpec:
    """What the scenario's controller is built from: its own model plant, the task as that model
    measures it, the execution mode, the posture target and the gains it runs with."""
    # The controller measures x from where its own model puts the initial end effector, as a
    # robot computes it from its encoders (docs/arms.md, "Model mismatch"); the same task
    # unless the model's lengths are wrong.
    return ControllerSpec(
        model_plant=model_plant,
        task=task_selection(scenario, model_plant),
        execution=execution_of(scenario),
        q_posture=tuple(scenario.gains.posture.q_posture or scenario.arm.q0),
        gains=effective_gains(scenario),
        capture_s0=scenario.control.capture_s0,
        anti_windup_limit=anti_windup_limit(scenario, model_plant),
        **anti_windup_rate(scenario, model_plant),
    )


def anti_windup_limit(scenario: Scenario, model_plant: MultibodyPlant) -> tuple[float, ...]:
    """The torque limits the ISMC integral respects (control.anti_windup): arm.torque_limit, else
    the model's own; none when anti-windup is off or no joint has a finite limit."""
    if not scenario.control.anti_windup:
        return ()
    limit = tuple(float(v) for v in scenario.arm.torque_limit) or model_limits(model_plant).torque
    if not all(np.isfinite(limit)):
        raise ConfigError("control.anti_windup", "needs a finite torque limit on every joint (arm.torque_limit or the model's)")
    return tuple(limit)


def anti_windup_rate(scenario: Scenario, model_plant: MultibodyPlant) -> dict:
    """With control.anti_windup and arm.torque_rate_limit in discrete mode, the rate limit the
    ISMC integral also respects and the torque its copy of the limiter starts from: the gravity
    torque of the controller's model at q0 (the station's limiter starts from the arm's)."""
    rate = scenario.arm.torque_rate_limit
    if not (scenario.control.anti_windup and rate and scenario.control.mode == "discrete"):
        return {}
    n = model_plant.num_velocities()
    return {"anti_windup_rate": tuple(float(v) for v in np.broadcast_to(np.asarray(rate, dtype=float), (n,))),
            "anti_windup_start": tuple(float(v) for v in hold_torque(scenario, model_plant))}


def make_scenario_controller(controller: Controller, spec: ControllerSpec) -> Diagram:
    """The controller diagram of a registered name or a factory, checked against the contract."""
    if isinstance(controller, str):
        return make_controller(controller, spec)
    factory_name = getattr(controller, "__name__", type(controller).__name__)
    ctrl = controller(spec)
    check_controller_diagram(ctrl, spec, f"controller factory {factory_name!r}")
    if not ctrl.get_name():  # the name keys the run's logs and summary
        ctrl.set_name(factory_name)
    return ctrl


def resolve_controller(text: str, field: str = "--controller") -> Controller:
    """The controller a user names: a registered name, or `module.path:factory` (a module on
    the import path) or `path/to/file.py:factory` naming a `ControllerFactory`. A bad name, an
    import that fails or a missing factory is a one-line ConfigError naming `field`."""
    if ":" not in text:
        return check_name(text, field)
    module_name, _, attr = text.rpartition(":")
    try:
        if module_name.endswith(".py"):
            path = Path(module_name)
            if not path.is_file():
                raise FileNotFoundError(f"no file {module_name}")
            spec = importlib.util.spec_from_file_location(f"ftismc_user_{path.stem}", path)
            module = importlib.util.module_from_spec(spec)
            sys.modules[spec.name] = module  # so dataclasses and pickling in it find their module
            spec.loader.exec_module(module)
        else:
            module = importlib.import_module(module_name)
    except Exception as err:  # any failure of the user's module is reported as bad input
        hint = (" (put its folder on PYTHONPATH, or give its file: path/to/module.py:factory)"
                if isinstance(err, ModuleNotFoundError) else "")
        raise ConfigError(field, f"cannot import {module_name!r}: {type(err).__name__}: {first_line(err)}{hint}") from err
    factory = getattr(module, attr, None)
    if factory is None:
        raise ConfigError(field, f"{module_name!r} has no {attr!r}")
    if not callable(factory):
        raise ConfigError(field, f"{text!r} is a {type(factory).__name__}, not a controller factory")
    return factory


def build_diagram(
    scenario: Scenario,
    controller: Controller,
    *,
    builder: DiagramBuilder | None = None,
    before_build: BeforeBuild | None = None,
    human_source: HumanSource | None = None,
) -> BuiltDiagram:
    """The full closed loop: trajectory -> admittance -> controller -> arm, with the human push,
    the lumped disturbance, the run monitor and one logger for every signal. `controller` is a
    registered name (see `controllers.CONTROLLER_NAMES`) or a `ControllerFactory`;
    `human_source`, when given, replaces the scenario's push (see `HumanSource`).
    """
    scenario.validate()
    if isinstance(controller, str):
        check_name(controller)  # unknown names fail before anything is built
    builder = builder or DiagramBuilder()
    made = []

    def controller_after_arm():  # the controller's errors come after the arm's, as they always have
        made.append(make_controller_side(scenario, controller))
        add_controller_systems(builder, made[0], admittance=False)

    # The station and the controller side interleaved: the systems keep the order they had
    # before the split, which the committed drawings in diagrams/ show.
    station = add_station(builder, scenario, human_source=human_source, after_arm=controller_after_arm,
                          after_world=lambda: builder.AddNamedSystem("admittance", made[0].admittance))
    plant, limits = station.plant, station.limits
    side = wire_controller_side(builder, scenario, made[0], station)
    ctrl, name, force_port = side.controller, side.controller_name, side.force_port
    human = station.systems["human"]
    systems = {"trajectory": side.trajectory, "admittance": side.admittance, **station.systems, **side.systems}

    period = scenario.metrics.log_period
    sources = {
        "state": station.output(STATE),
        "desired": side.trajectory.get_output_port(),
        "reference": side.admittance.GetOutputPort("reference"),
        "f_e": station.output(HUMAN_FORCE),
        "u": ctrl.GetOutputPort("task_force"),
        "tau": station.output(TORQUE_MEASURED),
        # The arm's own forward dynamics, so Psi (uncertainty.py) needs no re-simulation.
        "vdot": station.output(ACCELERATION),
    }
    sensed = scenario.sensing.force != "truth" or scenario.sensing.fault.kind != "none"
    if sensed:  # the force the admittance filter reads, when it is not the true one
        sources["f_sensed"] = force_port
    sources.update(stabilizer_signals(side.systems, side.admittance))
    if "fault_guard" in side.systems:
        sources["sensor_status"] = side.systems["fault_guard"].GetOutputPort("status")
    if station.has_output(CONTACT):  # the table's force on the tool and the penetration
        sources["contact"] = station.output(CONTACT)
    if station.has_output(HUMAN_GOAL):
        sources["x_goal"] = station.output(HUMAN_GOAL)
    if has_torque_limit(limits) or "torque_rate_limiter" in station.systems:  # the controller's torque, before any limit
        sources["tau_cmd"] = ctrl.GetOutputPort("generalized_force")
    # Scoring only (collect_logs leaves it out of the RunLog). Not with delay_prediction: the
    # model would be at the predicted state, and Psi's terms must be at the logged one (scoring
    # then evaluates the model at the logged q, v).
    if ctrl.HasOutputPort("model_terms") and not scenario.control.delay_prediction:
        sources[MODEL_TERMS] = ctrl.GetOutputPort("model_terms")
    if ctrl.HasOutputPort("sliding_variable"):
        sources["sigma"] = ctrl.GetOutputPort("sliding_variable")
        sources["u0"] = ctrl.GetOutputPort("nominal_task_force")
    # One logger on the stacked signals: Drake publishes it once per sample, where a logger
    # per signal cost one publish event each (~2 us apiece at 1 kHz).
    sizes = [port.size() for port in sources.values()]
    stack = builder.AddNamedSystem("logged_signals", Multiplexer(sizes))
    for k, port in enumerate(sources.values()):
        builder.Connect(port, stack.get_input_port(k))
    log = LogVectorOutput(stack.get_output_port(), builder, period)
    log.set_name("log")
    offsets = np.cumsum([0] + sizes)
    layout = {key: slice(int(a), int(b)) for key, a, b in zip(sources, offsets[:-1], offsets[1:])}
    if scenario.safety.monitor:
        monitor = builder.AddNamedSystem("run_monitor", RunMonitor(station.kinematics, name,
                                                                   monitor_limits(scenario, limits, plant)))
        builder.Connect(station.output(STATE), monitor.GetInputPort("plant_state"))
        builder.Connect(ctrl.GetOutputPort("generalized_force"), monitor.GetInputPort("commanded_torque"))
    if before_build is not None:
        before_build(builder, plant, station.scene_graph)
    diagram = builder.Build()
    diagram.set_name(f"ftismc_{scenario.name}_{name}")
    return BuiltDiagram(diagram, plant, side.model_plant, ctrl, name, station.task, station.kinematics, log, layout,
                        limits, station.load_report, systems)


def monitor_limits(scenario: Scenario, limits: JointLimits | None = None,
                   plant: MultibodyPlant | None = None) -> MonitorLimits:
    """What the run monitor checks for this scenario (`safety`, and the torque limits: `limits`,
    or arm.torque_limit when not given; with `limits` and the finalised `plant`, the joint-limit
    reflex of safety.joint_limit_action)."""
    s = scenario.safety
    limit = limits.torque if has_torque_limit(limits) else tuple(scenario.arm.torque_limit)
    stop_on_torque = bool(limit) and s.torque_limit_action == "fail"
    reflex = {}
    if limits is not None and plant is not None and s.joint_limit_action == "reflex":
        if any(np.isfinite(limits.velocity)):
            reflex["velocity_limit"] = tuple(limits.velocity)
        if any(np.isfinite(bound) for pair in limits.position for bound in pair):
            reflex["position_range"] = tuple(limits.position)
        if reflex:
            reflex["joint_names"] = joint_names(plant)
    return MonitorLimits(
        log_period=scenario.metrics.log_period,
        check_period=s.monitor_period,
        singularity_margin=s.monitor_singularity_margin,
        torque_limit=tuple(float(v) for v in limit) if stop_on_torque else None,
        margin_name="safety.monitor_singularity_margin",
        limit_name="arm.torque_limit",
        **reflex,
    )


def joint_names(plant: MultibodyPlant) -> tuple[str, ...]:
    """The names of the finalised `plant`'s 1-dof joints, in velocity order."""
    names = [""] * plant.num_velocities()
    for j in plant.GetJointIndices():
        joint = plant.get_joint(j)
        if joint.num_velocities() == 1:
            names[joint.velocity_start()] = joint.name()
    return tuple(names)
