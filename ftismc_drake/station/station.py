"""The station: the world the controller acts on (the simulated arm, the person, the disturbance,
the arm's own sensors) with named ports, as in RussTedrake/manipulation's station.py.

The controller and the admittance filter, which run on the robot's computer, are wired outside
it, to these ports only. The hardware station (`station/hardware.py`) offers the same ports over
LCM for a real Panda (or `ftismc sim-robot`), so one controller diagram runs against either.

Ports, with `<arm>` the arm's model instance name (`panda` for the Panda):

| port | direction | size | meaning |
|---|---|---|---|
| `<arm>.torque_commanded` | input | n | the controller's joint torque, N m |
| `<arm>.state_estimated` | output | 2n | [q; v] measured, rad, rad/s |
| `<arm>.torque_measured` | output | n | the joint torque the actuators apply, N m |
| `<arm>.torque_external` | output | n | the robot's estimate of the external joint torque, N m (`sensing.force: robot_estimate`) |
| `<arm>.force_measured` | output | d | the wrist F/T sensor's reading on the task axes, N (`sensing.force: sensor`) |
| `<arm>.generalized_acceleration` | output | n | vdot, rad/s^2 (simulation only: scores Assumption 1) |
| `human.task_force` | output | d | the person's true force on the task axes, N (simulation only) |
| `human.goal` | output | d | the human-arm model's goal, m (human.source arm_model only) |
| `disturbance.torque` | output | n | the lumped disturbance, N m (disturbance.enabled only) |
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np
from pydrake.geometry import AddContactMaterial, Box, ProximityProperties, SceneGraph, Sphere
from pydrake.math import RigidTransform
from pydrake.multibody.plant import (
    AddMultibodyPlant,
    ContactModel,
    CoulombFriction,
    MultibodyPlant,
    MultibodyPlantConfig,
)
from pydrake.multibody.tree import BodyIndex, FrameIndex, ModelInstanceIndex
from pydrake.systems.framework import Diagram, DiagramBuilder, InputPort, OutputPort, System
from pydrake.systems.primitives import PassThrough, Saturation

from ftismc_drake.arms.plant import (
    JointLimits,
    add_arm,
    add_payload,
    check_fully_actuated,
    make_model_plant,
    model_limits,
    set_joint_damping,
)
from ftismc_drake.arms.urdf import ArmLoadReport, ModelError
from ftismc_drake.station.scenario import SCENARIOS_DIR, Scenario
from ftismc_drake.systems.command_delay import CommandDelay, ReplayedCommandDelay
from ftismc_drake.systems.contact import ContactForceReader
from ftismc_drake.systems.disturbance import LumpedDisturbance
from ftismc_drake.systems.human_force import HumanForce
from ftismc_drake.systems.human_sources import HumanArmModel, RecordedForce, read_force_csv
from ftismc_drake.systems.sensing.force_sensor import ForceTorqueSensor
from ftismc_drake.systems.sensing.momentum_observer import MomentumObserver
from ftismc_drake.systems.task_space import TaskKinematics, TaskSelection
from ftismc_drake.systems.torque_rate_limiter import TorqueRateLimiter
from ftismc_drake.util.validation import ConfigError

# Makes the human's force source for the simulated plant and the task, in place of the
# scenario's: a system with the outputs of `HumanForce` (`task_force`, d, N; `spatial_forces`,
# for the plant), e.g. `meshcat_live.SliderHumanForce` for `ftismc live`.
HumanSource = Callable[[MultibodyPlant, TaskSelection], System]

# The port names every station offers, after the `<arm>.` prefix.
STATE = "state_estimated"
TORQUE_COMMANDED = "torque_commanded"
TORQUE_MEASURED = "torque_measured"
TORQUE_EXTERNAL = "torque_external"
FORCE_MEASURED = "force_measured"
ACCELERATION = "generalized_acceleration"
HUMAN_FORCE = "human.task_force"
HUMAN_GOAL = "human.goal"
DISTURBANCE = "disturbance.torque"
CONTACT = "table.contact"


@dataclass
class Station:
    """The station's systems in a builder and its named ports (`outputs`, `inputs`: the full
    port names above, e.g. "panda.state_estimated"), for a caller to wire a controller to."""

    arm: str
    plant: MultibodyPlant
    scene_graph: SceneGraph
    task: TaskSelection
    kinematics: TaskKinematics
    limits: JointLimits
    load_report: ArmLoadReport | None
    outputs: dict[str, OutputPort] = field(default_factory=dict)
    inputs: dict[str, InputPort] = field(default_factory=dict)
    systems: dict = field(default_factory=dict)
    # Connections from torque_measured made once a controller's torque is wired (connect_command).
    _pending: list = field(default_factory=list)

    def output(self, name: str) -> OutputPort:
        return self.outputs[self.port_name(name)]

    def input(self, name: str) -> InputPort:
        return self.inputs[self.port_name(name)]

    def has_output(self, name: str) -> bool:
        return self.port_name(name) in self.outputs

    def connect_command(self, builder: DiagramBuilder, port: OutputPort) -> None:
        """Wires a controller's torque to `torque_commanded`. Without a torque limit (and without
        the PassThrough `make_station` adds) the actuators apply it as it is, so it is also
        `torque_measured`."""
        builder.Connect(port, self.input(TORQUE_COMMANDED))
        if not self.has_output(TORQUE_MEASURED):
            self.outputs[self.port_name(TORQUE_MEASURED)] = port
        for connect in self._pending:
            connect(self.output(TORQUE_MEASURED))
        self._pending.clear()

    def port_name(self, name: str) -> str:
        """"torque_measured" -> "panda.torque_measured"; names with a dot are taken whole."""
        return name if "." in name else f"{self.arm}.{name}"


def task_selection(scenario: Scenario, plant: MultibodyPlant) -> TaskSelection:
    """The task of the scenario; an empty task_origin is the initial end-effector position."""
    a = scenario.arm
    origin = tuple(a.task_origin)
    task = TaskSelection(a.ee_frame, tuple(a.ee_point), tuple(a.task_axes), (0.0,) * len(a.task_axes))
    if not origin:
        origin = tuple(TaskKinematics(plant, task).position(np.asarray(a.q0, dtype=float)))
    return TaskSelection(a.ee_frame, tuple(a.ee_point), tuple(a.task_axes), origin)


def load_arm(plant: MultibodyPlant, model: str, **scales) -> ArmLoadReport:
    """`add_arm`, with a model the loader cannot take reported as a ConfigError on arm.model."""
    try:
        return add_arm(plant, model, **scales)
    except (ModelError, FileNotFoundError) as err:
        raise ConfigError("arm.model", str(err)) from None


def joint_limits(scenario: Scenario, plant: MultibodyPlant) -> JointLimits:
    """The limits the run is held to and scored against: arm.torque_limit and
    arm.velocity_limit where given, the model's own where empty (finalised plant)."""
    a = scenario.arm
    try:
        check_fully_actuated(plant, a.model)
    except ModelError as err:
        raise ConfigError("arm.model", str(err)) from None
    model = model_limits(plant)
    n = plant.num_velocities()
    for name, given in (("torque_limit", a.torque_limit), ("velocity_limit", a.velocity_limit)):
        if given and len(given) != n:
            raise ConfigError(f"arm.{name}", f"must have {n} entries for {a.model} (or none), got {len(given)}")
    return JointLimits(tuple(float(v) for v in a.torque_limit) or model.torque,
                       tuple(float(v) for v in a.velocity_limit) or model.velocity, model.position)


def has_torque_limit(limits: JointLimits | None) -> bool:
    return limits is not None and any(np.isfinite(limits.torque))


def recorded_force(scenario: Scenario) -> tuple[np.ndarray, np.ndarray]:
    """(times, forces) of human.recorded.file: as given, else a file shipped in scenarios/."""
    from pathlib import Path

    name = scenario.human.recorded.file
    path = Path(name)
    if not path.is_file() and not path.is_absolute() and (SCENARIOS_DIR / path).is_file():
        path = SCENARIOS_DIR / path
    if not path.is_file():
        raise ConfigError("human.recorded.file", f"no such file: {name} (nor in {SCENARIOS_DIR})")
    try:
        return read_force_csv(path, scenario.task_dim)
    except ValueError as err:
        raise ConfigError("human.recorded.file", str(err)) from None


def add_arm_plant(builder: DiagramBuilder, scenario: Scenario
                  ) -> tuple[MultibodyPlant, SceneGraph, ArmLoadReport, BodyIndex | None]:
    """The simulated arm (with the scenario's payload, joint friction and environment.table),
    finalised and checked against the scenario's per-joint fields; the last value is the tool's
    body when there is a table."""
    a, mm = scenario.arm, scenario.mismatch
    plant, scene_graph = AddMultibodyPlant(MultibodyPlantConfig(time_step=0.0), builder)
    load_report = load_arm(plant, a.model)
    if mm.payload_kg > 0:
        add_payload(plant, a.ee_frame, mm.payload_kg, mm.payload_point)
    if mm.joint_friction:
        set_joint_damping(plant, mm.joint_friction)
    tool_body = add_table(plant, scenario) if scenario.environment.table.enabled else None
    plant.Finalize()
    n = plant.num_velocities()
    q0 = np.asarray(a.q0, dtype=float)
    if q0.size != plant.num_positions():
        raise ConfigError("arm.q0", f"must have {plant.num_positions()} entries for {a.model}, got {q0.size}")
    if a.v0 and len(a.v0) != n:
        raise ConfigError("arm.v0", f"must have {n} entries for {a.model} (or none), got {len(a.v0)}")
    if not plant.HasFrameNamed(a.ee_frame):
        frames = sorted({plant.get_frame(FrameIndex(i)).name() for i in range(plant.num_frames())} - {"world"})
        raise ConfigError("arm.ee_frame", f"no frame {a.ee_frame!r} in {a.model}; its frames: {', '.join(frames)}")
    if mm.joint_friction and len(mm.joint_friction) != n:
        raise ConfigError("mismatch.joint_friction", f"must have {n} entries for {a.model} (or none), got {len(mm.joint_friction)}")
    q_posture = scenario.gains.posture.q_posture
    if q_posture and len(q_posture) != n:
        raise ConfigError("gains.posture.q_posture", f"must have {n} entries for {a.model} (or none), got {len(q_posture)}")
    joints = scenario.disturbance.joints
    if scenario.disturbance.enabled and (len(set(joints)) != 2 or not all(0 <= j < n for j in joints)):
        raise ConfigError("disturbance.joints", f"must be two distinct joint indices 0..{n - 1} of {a.model}, got {joints}")
    return plant, scene_graph, load_report, tool_body


def add_world(builder: DiagramBuilder, scenario: Scenario, plant: MultibodyPlant, task: TaskSelection,
              human_source: HumanSource | None = None) -> dict:
    """Adds what acts on the simulated arm besides its controller and connects it to `plant`:
    the human's force (human.source: the eq 36 push, a recording or a human-arm model; or what
    `human_source` makes, e.g. the live sliders; as a spatial force at the end effector) and,
    when enabled, the lumped disturbance (eq 35). Returns {"human": the source[, "disturbance":
    LumpedDisturbance]}; the source's `task_force` output is left for the caller."""
    a, h = scenario.arm, scenario.human
    if human_source is not None:
        source = human_source(plant, task)
    elif h.source == "recorded":
        times, forces = recorded_force(scenario)
        source = RecordedForce(plant, a.ee_frame, a.ee_point, task.selector(), times, forces, h.recorded.time_offset)
    elif h.source == "arm_model":
        m = h.arm_model
        source = HumanArmModel(plant, task, m.stiffness, m.damping, m.goal_times, m.goal_points, h.t_on, h.t_off, h.ramp)
    else:
        source = HumanForce(plant, a.ee_frame, a.ee_point, task.selector(), h.amplitudes, h.t_on, h.t_off, h.ramp)
    human = builder.AddNamedSystem("human_force", source)
    if human.HasInputPort("plant_state"):
        builder.Connect(plant.get_state_output_port(), human.GetInputPort("plant_state"))
    builder.Connect(human.GetOutputPort("spatial_forces"), plant.get_applied_spatial_force_input_port())
    world = {"human": human}
    if scenario.disturbance.enabled:
        d = scenario.disturbance
        dist = builder.AddNamedSystem(
            "lumped_disturbance",
            LumpedDisturbance(plant.num_velocities(), d.joints, d.scale,
                              [(p.start, p.end, p.torque) for p in d.pulses]),
        )
        builder.Connect(plant.get_state_output_port(), dist.get_input_port())
        builder.Connect(dist.get_output_port(), plant.get_applied_generalized_force_input_port())
        world["disturbance"] = dist
    return world


def robot_observer(scenario: Scenario, task: TaskSelection) -> MomentumObserver:
    """The robot's own external-torque estimator (sensing.force robot_estimate): on a real Panda
    the robot's tau_ext_hat_filtered; here a momentum observer on the maker's model of the arm
    (no mass or length error: those are the controller's model's), with sensing.observer's
    gains and rate. Sampled, it forms r_k at t_k before the controller samples (`sample_first`):
    a robot's status carries the estimate of its own instant. It reports the residual only (as
    the status does), so it forms no task force."""
    return scenario_momentum_observer(scenario, make_model_plant(scenario.arm.model), task,
                                      sample_first=True, force_estimate=False)


def scenario_momentum_observer(scenario: Scenario, plant: MultibodyPlant, task: TaskSelection,
                               **options) -> MomentumObserver:
    """A momentum observer on `plant` with sensing.observer's gains (one, or one per joint) and
    rate; `options` are MomentumObserver's own (sample_first, with_known_torque, ...)."""
    o = scenario.sensing.observer
    n = plant.num_velocities()
    if len(o.gain) not in (1, n):
        raise ConfigError("sensing.observer.gain", f"must have 1 or {n} entries for {scenario.arm.model}, got {len(o.gain)}")
    return MomentumObserver(plant, task, o.gain, period=1.0 / o.rate_hz if o.rate_hz > 0 else 0.0, **options)


def hold_torque(scenario: Scenario, plant: MultibodyPlant) -> np.ndarray:
    """The torque that holds `plant` still at arm.q0 (its gravity torque): what the robot applies
    before the first command, and, from the controller's model, what its copies of the link see."""
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, np.asarray(scenario.arm.q0, dtype=float))
    return -plant.CalcGravityGeneralizedForces(context)


def read_command_ages(path: str) -> np.ndarray:
    """arm.command_ages: seconds per sample, from a .npy file or text with one number per line."""
    try:
        ages = np.load(path) if path.endswith(".npy") else np.loadtxt(path, ndmin=1)
    except (OSError, ValueError) as err:
        raise ConfigError("arm.command_ages", f"cannot read {path}: {err}") from err
    ages = np.asarray(ages, dtype=float)
    if ages.ndim != 1 or np.any(ages[~np.isnan(ages)] < 0.0):
        raise ConfigError("arm.command_ages", f"{path} must hold one list of seconds >= 0 (NaN: in time, inf: never)")
    return ages


def add_actuation(builder: DiagramBuilder, scenario: Scenario, plant: MultibodyPlant,
                  limits: JointLimits) -> tuple[InputPort, dict]:
    """The chain from the commanded torque to the arm's actuation input, as the robot applies
    it: with arm.command_delay, a `CommandDelay` (the driver's one sample); with
    arm.torque_rate_limit, a `TorqueRateLimiter` at the controller's period (libfranka's
    limitRate); with a torque limit and safety.torque_limit_action other than "report", a
    `Saturation` at it (the actuators clip). The plant's own effort limits (which the URDF
    loader set from <limit effort>, and which Drake enforces) are set to the same limits, or
    removed for "report", so the arm feels the torque the chain passes and nothing else clips.
    Returns (the port the commanded torque enters, {name: the systems added})."""
    action = scenario.safety.torque_limit_action
    limit = np.asarray(limits.torque, dtype=float)
    for index in plant.GetJointActuatorIndices():
        actuator = plant.get_joint_actuator(index)
        actuator.set_effort_limit(np.inf if action == "report" else float(limit[actuator.joint().velocity_start()]))
    systems, first, last = {}, None, None
    n = plant.num_velocities()
    rate, period = scenario.arm.torque_rate_limit, 1.0 / scenario.control.rate_hz
    if rate or scenario.arm.command_delay:
        # The rate limit's tau_{-1} and the delay's first period (a Panda's loop starts from
        # zero torque on top of the robot's own gravity compensation, which uses its model).
        hold = hold_torque(scenario, plant)
    if scenario.arm.command_delay:
        a = scenario.arm
        delay = builder.AddNamedSystem("command_delay", ReplayedCommandDelay(n, period, hold, read_command_ages(a.command_ages))
                                       if a.command_ages else CommandDelay(n, period, hold, a.command_delay,
                                                                           a.late_command_fraction, a.late_command_seed))
        first, last, systems["command_delay"] = delay.get_input_port(), delay.get_output_port(), delay
    if rate:
        if len(rate) not in (1, n):
            raise ConfigError("arm.torque_rate_limit", f"must have 1 or {n} entries for {scenario.arm.model}, got {len(rate)}")
        limiter = builder.AddNamedSystem("torque_rate_limiter", TorqueRateLimiter(
            np.broadcast_to(np.asarray(rate, dtype=float), (n,)), period, hold))
        if last is not None:
            builder.Connect(last, limiter.get_input_port())
        first, last, systems["torque_rate_limiter"] = first or limiter.get_input_port(), limiter.get_output_port(), limiter
    if has_torque_limit(limits) and action != "report":
        sat = builder.AddNamedSystem("torque_limit", Saturation(-limit, limit))
        if last is not None:
            builder.Connect(last, sat.get_input_port())
        first, last = first or sat.get_input_port(), sat.get_output_port()
    if last is None:
        return plant.get_actuation_input_port(), systems
    builder.Connect(last, plant.get_actuation_input_port())
    return first, systems


def check_start_within_limits(scenario: Scenario, limits: JointLimits, q0: np.ndarray) -> None:
    """With the joint-limit reflex on, a start outside a joint's range or beyond its velocity
    limit would stop the run at t = 0: a ConfigError on arm.q0 / arm.v0 instead."""
    if scenario.safety.joint_limit_action != "reflex" or not scenario.safety.monitor:
        return
    for j, ((lower, upper), q) in enumerate(zip(limits.position, q0)):
        if not lower <= q <= upper:
            raise ConfigError("arm.q0", f"joint {j} is at {q:g} rad, outside its range [{lower:g}, {upper:g}] rad "
                              "(safety.joint_limit_action: report runs it anyway)")
    for j, (limit, v) in enumerate(zip(limits.velocity, scenario.arm.v0)):
        if abs(v) > limit:
            raise ConfigError("arm.v0", f"joint {j} starts at {v:g} rad/s, beyond its velocity limit {limit:g} rad/s "
                              "(safety.joint_limit_action: report runs it anyway)")


def add_table(plant: MultibodyPlant, scenario: Scenario) -> BodyIndex:
    """Adds environment.table to the (not finalised) plant: a box welded to the world with its
    top face at `height`, and a collision sphere at the end-effector point (the arm's own
    collision geometry is not loaded), both with Drake's compliant point contact. Returns the
    tool's body index. Each side gets stiffness 2 k: Drake combines the two in series
    (k1 k2 / (k1 + k2)), so the contact's stiffness is k (docs/contact.md)."""
    t, a = scenario.environment.table, scenario.arm
    if not plant.HasFrameNamed(a.ee_frame):
        raise ConfigError("arm.ee_frame", f"no frame {a.ee_frame!r} in {a.model}")
    plant.set_contact_model(ContactModel.kPoint)
    plant.set_stiction_tolerance(t.stiction_tolerance)
    properties = ProximityProperties()
    AddContactMaterial(dissipation=t.dissipation, point_stiffness=2.0 * t.stiffness,
                       friction=CoulombFriction(t.friction, t.friction), properties=properties)
    thickness = 1.0  # thick, so a deep press cannot pass through it (point contact sees the nearest face)
    X_WT = RigidTransform([0.0, 0.0, t.height - thickness / 2])
    box = Box(4.0, 4.0, thickness)
    plant.RegisterCollisionGeometry(plant.world_body(), X_WT, box, "table", properties)
    plant.RegisterVisualGeometry(plant.world_body(), X_WT, box, "table", [0.6, 0.45, 0.3, 0.5])
    frame = plant.GetFrameByName(a.ee_frame)
    X_BT = frame.GetFixedPoseInBodyFrame() @ RigidTransform(np.asarray(a.ee_point, dtype=float))
    plant.RegisterCollisionGeometry(frame.body(), X_BT, Sphere(t.tool_radius), "tool", properties)
    plant.RegisterVisualGeometry(frame.body(), X_BT, Sphere(t.tool_radius), "tool", [0.2, 0.2, 0.2, 1.0])
    return frame.body().index()


def add_station(builder: DiagramBuilder, scenario: Scenario, *,
                human_source: HumanSource | None = None, passthrough: bool = False,
                after_arm: Callable[[], None] | None = None,
                after_world: Callable[[], None] | None = None) -> Station:
    """Adds the station's systems to `builder` (the arm, the person, the disturbance, the
    actuators' torque limit, the arm's sensors) and returns them with their named ports. The
    torque enters at `torque_commanded`: the torque limit's input (or the plant's actuation
    input when nothing clips), or with `passthrough` a PassThrough's, so that a Diagram can
    export it as one port (`make_station`). Wire a controller with `Station.connect_command`.
    `after_arm`, `after_world`: called once the arm, then the person and the disturbance, are
    in `builder` (build_diagram adds the controller side's systems there)."""
    plant, scene_graph, load_report, tool_body = add_arm_plant(builder, scenario)
    arm = plant.GetModelInstanceName(ModelInstanceIndex(plant.num_model_instances() - 1))
    limits = joint_limits(scenario, plant)
    check_start_within_limits(scenario, limits, np.asarray(scenario.arm.q0, dtype=float))
    task = task_selection(scenario, plant)
    station = Station(arm, plant, scene_graph, task, TaskKinematics(plant, task), limits, load_report)
    if after_arm is not None:
        after_arm()
    world = add_world(builder, scenario, plant, task, human_source)
    station.systems.update(world)
    if after_world is not None:
        after_world()
    p = station.port_name
    command_in, actuation = add_actuation(builder, scenario, plant, limits)
    station.systems.update(actuation)
    # What the plant applies: its own account (net actuation, after every limit) when something
    # can change the command; otherwise the command itself (connect_command), which keeps the
    # drawings of diagrams/ as they are.
    tau_port = plant.get_net_actuation_output_port() if has_torque_limit(limits) or actuation else None
    if passthrough:
        commanded = builder.AddNamedSystem(f"{arm}_torque_commanded", PassThrough(plant.num_velocities()))
        builder.Connect(commanded.get_output_port(), command_in)
        command_in, tau_port = commanded.get_input_port(), tau_port or commanded.get_output_port()
    station.inputs[p(TORQUE_COMMANDED)] = command_in
    if tau_port is not None:
        station.outputs[p(TORQUE_MEASURED)] = tau_port
    human = world["human"]
    station.outputs.update({
        p(STATE): plant.get_state_output_port(),
        p(ACCELERATION): plant.get_generalized_acceleration_output_port(),
        HUMAN_FORCE: human.GetOutputPort("task_force"),
    })
    if human.HasOutputPort("goal"):
        station.outputs[HUMAN_GOAL] = human.GetOutputPort("goal")
    if "disturbance" in world:
        station.outputs[DISTURBANCE] = world["disturbance"].get_output_port()
    if tool_body is not None:  # the table's force on the tool and the penetration
        reader = builder.AddNamedSystem("contact_reader", ContactForceReader(tool_body))
        builder.Connect(plant.get_contact_results_output_port(), reader.get_input_port())
        station.outputs[CONTACT], station.systems["contact"] = reader.get_output_port(), reader
    sensing = scenario.sensing
    if sensing.force == "sensor":
        s = sensing.sensor
        sensor = builder.AddNamedSystem(
            "force_sensor", ForceTorqueSensor(s.rate_hz, s.noise_std, s.bias, s.cutoff_hz, s.seed)
        )
        builder.Connect(human.GetOutputPort("task_force"), sensor.GetInputPort("true_force"))
        station.outputs[p(FORCE_MEASURED)] = sensor.GetOutputPort("measured_force")
        station.systems["force_sensor"] = sensor
    elif sensing.force == "robot_estimate":
        observer = builder.AddNamedSystem("robot_torque_estimator", robot_observer(scenario, task))
        builder.Connect(plant.get_state_output_port(), observer.GetInputPort("plant_state"))
        station.outputs[p(TORQUE_EXTERNAL)] = observer.GetOutputPort("residual")
        station.systems["robot_torque_estimator"] = observer
        applied = lambda port: builder.Connect(port, observer.GetInputPort("generalized_force"))  # noqa: E731
        if tau_port is not None:
            applied(tau_port)
        else:
            station._pending.append(applied)
    return station


def make_station(scenario: Scenario, *, human_source: HumanSource | None = None) -> tuple[Diagram, Station]:
    """The station alone, as one Diagram whose exported ports carry the names above (what
    `ftismc sim-robot` simulates). The returned `Station`'s ports are those of the inner
    systems; use the diagram's `GetInputPort(name)` / `GetOutputPort(name)` from outside."""
    scenario.validate()
    builder = DiagramBuilder()
    station = add_station(builder, scenario, human_source=human_source, passthrough=True)
    for name, port in station.inputs.items():
        builder.ExportInput(port, name)
    for name, port in station.outputs.items():
        builder.ExportOutput(port, name)
    diagram = builder.Build()
    diagram.set_name(f"station_{scenario.name}")
    return diagram, station
