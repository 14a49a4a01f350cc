"""The controller against a robot over LCM (`ftismc serve`) and a simulated Panda that stands in
for drake-franka-driver (`ftismc sim-robot`); docs/robot.md.

Protocol (RobotLocomotion/drake-franka-driver, torque mode): the robot publishes
`lcmt_panda_status` on PANDA_STATUS at 1 kHz (`utime`: its wall clock, us; `robot_utime`: the
robot's own clock, us); the controller answers each status with one `lcmt_panda_command` on
PANDA_COMMAND (`control_mode_expected` torque, 7 torques, no positions or velocities). The
driver drops a command older than its `--expire_sec` (now - utime) and then holds the arm with
gravity compensation and joint damping. `serve` stamps each command with the `utime` of the
status it answers, so its age at the driver is the loop's whole latency.
"""

from __future__ import annotations

import collections
import dataclasses
import math
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
from drake import lcmt_panda_command, lcmt_panda_status
from pydrake.lcm import DrakeLcm
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator
from pydrake.systems.framework import Context, DiagramBuilder, DiscreteValues, EventStatus, LeafSystem
from pydrake.systems.lcm import _Serializer_

from ftismc_drake.runs.simulate import initial_state
from ftismc_drake.station.diagram import Controller, ExportedPorts, add_controller_side
from ftismc_drake.station.hardware import (
    COMMAND_CHANNEL,
    COMMAND_MESSAGE,
    STATUS_CHANNEL,
    STATUS_MESSAGE,
    make_hardware_station,
)
from ftismc_drake.station.scenario import Scenario
from ftismc_drake.station.station import (
    STATE,
    TORQUE_COMMANDED,
    TORQUE_EXTERNAL,
    TORQUE_MEASURED,
    make_station,
)
from ftismc_drake.systems.task_space import TaskKinematics
from ftismc_drake.util.validation import ConfigError

# drake-franka-driver's joint damping while it holds the arm (SetGainsForJointStiffnessErrorToTorque's
# kd, N m s/rad), used by sim-robot the same way when commands expire.
HOLD_DAMPING = (37.5, 50.0, 37.5, 25.0, 5.0, 3.75, 2.5)


class LinkLost(RuntimeError):
    """The other end stopped talking (no status, or no command, within its timeout)."""


class BadMessage(ValueError):
    """A message the protocol does not allow (wrong joint count, wrong control mode)."""


@dataclass
class LinkConfig:
    """The LCM link of `serve` and `sim-robot`.

    lcm_url: LCM URL ("" is LCM's default, udpm://239.255.76.67:7667?ttl=0; tests use memq://
        in one process, or UDP multicast inside a private network namespace).
    status_channel, command_channel: drake-franka-driver's defaults.
    first_timeout: how long to wait for the other end's first message, s.
    timeout: longest silence of a running link before it is lost, s (serve: statuses; sim-robot:
        commands). drake-franka-driver's --expire_sec defaults to 0.1 s.
    command_timeout: serve only: the oldest status a command may answer, s (its age when it is
        ready to send, wall clock); a later command would be dropped by the driver's
        --expire_sec, so serve stops instead of sending it.
    spin: serve only: wait for each status by polling LCM without sleeping, as a real-time
        control loop on a core of its own does (`taskset`), instead of sleeping in the kernel:
        no wake-up per cycle and a core whose caches stay warm (docs/robot.md measures both).
    """

    lcm_url: str = ""
    status_channel: str = STATUS_CHANNEL
    command_channel: str = COMMAND_CHANNEL
    first_timeout: float = 10.0
    timeout: float = 0.1
    command_timeout: float = 0.1
    spin: bool = False

    def __post_init__(self):
        for name in ("first_timeout", "timeout", "command_timeout"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ConfigError(f"--{name.replace('_', '-')}", f"must be a positive number of seconds, got {value}")


@dataclass
class ServeResult:
    """What `serve` recorded, one row per status answered.

    t: controller time of the status, s (robot_utime from the first status).
    latency: status received -> command published, s (this process's clock: decoding, the
        controller's update, encoding and publishing).
    cpu: this process's CPU time over the same span, s (the latency on a core of its own).
    cycle_cpu: CPU time of the whole cycle, s: `cpu`, then the update that moves the controller
        on to the next sample and the recording (what must fit in a period at 1 kHz).
    age: the status's utime -> command published, s (wall clock; robot and controller on one
        host): latency plus the transport and the wake-up of this process.
    q, v: the measured state; x: the task position the controller's model computes from q, m.
    x_r, x_d: the admittance reference and the desired path, m.  tau_cmd: the torque sent, N m.
    dropped: statuses that arrived while an older one was being answered (answered only newest);
        LCM itself discards most of those queued during a stall, so it undercounts.
    skipped: samples with no status answered (dropped or never received), stepped on the last
        status held (`Server.answer`): what a stall costs the controller.
    stopped: None when the run reached its duration, else why it stopped (one line).
    """

    t: np.ndarray
    latency: np.ndarray
    cpu: np.ndarray
    age: np.ndarray
    q: np.ndarray
    v: np.ndarray
    x: np.ndarray
    x_r: np.ndarray
    x_d: np.ndarray
    tau_cmd: np.ndarray
    cycle_cpu: np.ndarray
    dropped: int = 0
    skipped: int = 0
    stopped: str | None = None

    def arrays(self) -> dict[str, np.ndarray]:
        return {k: getattr(self, k) for k in ("t", "latency", "cpu", "cycle_cpu", "age", "q", "v", "x", "x_r", "x_d", "tau_cmd")}


class _Inbox:
    """The newest message of one channel (older ones are counted, not kept)."""

    def __init__(self, lcm: DrakeLcm, channel: str):
        self.data: bytes | None = None
        self.count = 0
        lcm.Subscribe(channel, self._handle)

    def _handle(self, data: bytes) -> None:
        self.data = data
        self.count += 1

    def take(self) -> bytes | None:
        data, self.data = self.data, None
        return data


class _Queue(_Inbox):
    """Every message of one channel, in order (sim-robot: each command is looked at)."""

    def __init__(self, lcm: DrakeLcm, channel: str):
        self._queue: collections.deque[bytes] = collections.deque()
        super().__init__(lcm, channel)

    @property
    def data(self) -> bytes | None:
        return self._queue[0] if self._queue else None

    @data.setter
    def data(self, value: bytes | None) -> None:
        if value is not None:
            self._queue.append(value)

    def take(self) -> bytes | None:
        return self._queue.popleft() if self._queue else None


def _wait(lcm: DrakeLcm, inbox: _Inbox, timeout: float, spin: bool = False) -> bytes | None:
    """The next message of `inbox` within `timeout` s, else None. `spin`: poll without
    sleeping (LinkConfig.spin)."""
    deadline = time.perf_counter() + timeout
    while inbox.data is None:
        left = deadline - time.perf_counter()
        if left <= 0:
            return None
        lcm.HandleSubscriptions(0 if spin else max(1, int(left * 1000)))
    return inbox.take()


def check_status(msg: lcmt_panda_status, n: int) -> None:
    sizes = {f: len(getattr(msg, f)) for f in ("joint_position", "joint_velocity", "joint_torque", "joint_torque_external")}
    if msg.num_joints != n or any(size != n for size in sizes.values()):
        raise BadMessage(f"lcmt_panda_status has {msg.num_joints} joints ({', '.join(f'{k} {v}' for k, v in sizes.items())}), "
                         f"the scenario's arm has {n}")


def check_command(msg: lcmt_panda_command, n: int) -> None:
    if msg.control_mode_expected != lcmt_panda_status.CONTROL_MODE_TORQUE:
        raise BadMessage(f"lcmt_panda_command control_mode_expected is {msg.control_mode_expected}, "
                         f"sim-robot runs in torque mode ({lcmt_panda_status.CONTROL_MODE_TORQUE})")
    if msg.num_joint_torque != n or len(msg.joint_torque) != n or msg.num_joint_position or msg.num_joint_velocity:
        raise BadMessage(f"lcmt_panda_command has {msg.num_joint_torque} torques, {msg.num_joint_position} positions and "
                         f"{msg.num_joint_velocity} velocities; torque mode needs {n}, 0 and 0")


class Server:
    """The controller side of a scenario against the hardware station, advanced one status at a
    time: `answer(status)` returns the command for it.

    The served diagram is discrete at the controller's period h (its admittance filter exact
    under the status's hold), so it is stepped as Drake's discrete systems are: for the status
    of sample k, time k h, the status fixed on the hardware station's input, then the unique
    periodic update applied (`EvalUniquePeriodicDiscreteUpdate`), what a Simulator's AdvanceTo
    does at each sample without its event search and integrator. The command is the torque the
    controller's output hold samples at k (the robot holds it itself), sent before that update
    (`advance`), which only moves the states on to the next sample.
    """

    def __init__(self, scenario: Scenario, controller: Controller, arm: str = "panda",
                 start_tolerance: float = 0.05):
        scenario.validate()
        # The task's origin and the path's start are where arm.q0 puts the tool: a robot
        # elsewhere would be pulled there at full gain by the first command.
        self.q0, self.start_tolerance = np.asarray(scenario.arm.q0, dtype=float), float(start_tolerance)
        if scenario.sensing.force not in ("robot_estimate", "observer"):
            raise ConfigError("sensing.force", f"a robot cannot report the {scenario.sensing.force!r} force over "
                              "lcmt_panda_status; use robot_estimate (the robot's joint_torque_external) or observer")
        if scenario.sensing.force == "observer" and scenario.sensing.observer.subtract_disturbance and scenario.disturbance.enabled:
            raise ConfigError("sensing.observer.subtract_disturbance", "a robot does not know the simulated disturbance; set it false")
        if scenario.control.mode != "discrete":
            raise ConfigError("control.mode", "serve runs the controller as a robot's computer does, one sample per status: use discrete")
        self.n = len(scenario.arm.q0)
        builder = DiagramBuilder()
        hw = builder.AddNamedSystem("hardware_station", make_hardware_station(self.n, arm))
        side = add_controller_side(builder, scenario, controller, ExportedPorts(hw, arm), sampled=True)
        builder.ExportInput(hw.GetInputPort(f"{arm}.{STATUS_MESSAGE}"), STATUS_MESSAGE)
        builder.ExportOutput(hw.GetOutputPort(f"{arm}.{COMMAND_MESSAGE}"), COMMAND_MESSAGE)
        builder.ExportOutput(side.admittance.GetOutputPort("reference"), "reference")
        builder.ExportOutput(side.trajectory.get_output_port(), "desired")
        builder.ExportOutput(side.controller.GetOutputPort("generalized_force"), "generalized_force")
        self.diagram = builder.Build()
        self.diagram.set_name(f"serve_{scenario.name}_{side.controller_name}")
        self.controller_name = side.controller_name
        self.kinematics = TaskKinematics(side.model_plant, side.spec.task)
        self.d = side.spec.task_dim
        self.period = 1.0 / scenario.control.rate_hz
        self.context = self.diagram.CreateDefaultContext()
        timing = self.diagram.GetUniquePeriodicDiscreteUpdateAttribute()
        if (self.context.num_continuous_states() or timing is None
                or (timing.period_sec(), timing.offset_sec()) != (self.period, 0.0)):
            raise ConfigError("control.rate_hz", "serve steps the controller side once per status: every sampled system "
                              "on it (observer, fault guard, stabilizer) must run at control.rate_hz")
        self._status_in = self.diagram.GetInputPort(STATUS_MESSAGE)
        self._torque_out = self.diagram.GetOutputPort("generalized_force")
        self._status_serializer = _Serializer_[lcmt_panda_status]()
        self._status_value = self._status_serializer.CreateDefaultValue()
        self._reference, self._desired = self.diagram.GetOutputPort("reference"), self.diagram.GetOutputPort("desired")
        self._signals = (np.zeros(self.d), np.zeros(self.d))
        self._t0: int | None = None
        self._k = -1  # the last sample taken
        self._pending = False  # sample k's update is still to apply
        # The torque at the sample, before the controller's zero-order hold (build_controller's
        # `hold_generalized_force`): what the hold takes at k and outputs after the update.
        ctrl = side.controller
        hold = ctrl.GetSubsystemByName("hold_generalized_force") if ctrl.HasSubsystemNamed("hold_generalized_force") else None
        self._held_torque = (hold.get_input_port(), hold.GetMyContextFromRoot(self.context)) if hold is not None else None
        self._command = lcmt_panda_command()
        self._command.control_mode_expected = lcmt_panda_status.CONTROL_MODE_TORQUE
        self._command.num_joint_torque = self.n
        self._torque = np.zeros(self.n)

    def answer(self, data: bytes) -> tuple[lcmt_panda_status, float, bytes]:
        """(the status, its controller time, the encoded command answering it). Call `advance`
        once the command is sent (the next `answer` does it otherwise)."""
        self.advance()
        msg = lcmt_panda_status.decode(data)
        check_status(msg, self.n)
        if self._t0 is None:
            off = np.abs(np.asarray(msg.joint_position) - self.q0)
            if off.max() > self.start_tolerance:
                raise BadMessage(f"the robot starts {off.max():.3g} rad from arm.q0 at joint {int(off.argmax()) + 1} "
                                 f"(tolerance {self.start_tolerance:g} rad): move it to arm.q0 first")
            self._t0 = msg.robot_utime
        # The controller's sample nearest the robot's clock; its time is k h exactly, where
        # Drake's periodic events fall in the in-process loop ((robot_utime - t0) 1e-6 is one
        # ulp off k h for some k).
        elapsed = (msg.robot_utime - self._t0) * 1e-6
        k = round(elapsed / self.period)
        if k < self._k:
            raise BadMessage(f"lcmt_panda_status robot_utime went back by {self._k * self.period - elapsed:.6g} s")
        if k > self._k:
            context = self.context
            self._status_serializer.Deserialize(data, self._status_value)
            if self._k < 0:  # the first status: the run starts from it
                self._status_in.FixValue(context, self._status_value)
                context.SetTime(k * self.period)
                self.diagram.ExecuteInitializationEvents(context)
            else:
                # Samples without a status of their own (dropped) see the last one held, as a
                # sampled controller holds its inputs; sample k then reads this one. The torque
                # they compute is never sent: the output hold goes back to the last one sent,
                # which is what the robot applies meanwhile and what the controller's copies of
                # the link (the delay prediction, the anti-windup's rate limit) must follow.
                for j in range(self._k + 1, k):
                    context.SetTime(j * self.period)
                    context.SetDiscreteState(self.diagram.EvalUniquePeriodicDiscreteUpdate(context))
                    if self._held_torque is not None:
                        self._held_torque[1].SetDiscreteState(0, self._torque)
                self._status_in.FixValue(context, self._status_value)
                context.SetTime(k * self.period)
            # What the controller samples at k (before the update moves the admittance's state
            # on to the next sample); cached, so the update reuses it.
            d = self.d
            self._signals = (self._reference.Eval(context)[:d], self._desired.Eval(context)[:d])
            self._k, self._pending = k, True
            if self._held_torque is not None:
                port, hold_context = self._held_torque
                self._torque = port.Eval(hold_context)
            else:  # a controller without that hold: its output after the update
                self.advance()
                self._torque = self._torque_out.Eval(context)
        command = self._command
        command.utime = msg.utime  # its age at the driver is this loop's latency
        command.joint_torque = self._torque.tolist()
        return msg, k * self.period, command.encode()

    def advance(self) -> None:
        """Applies the update of the last sample answered (moves the states on to the next)."""
        if self._pending:
            self.context.SetDiscreteState(self.diagram.EvalUniquePeriodicDiscreteUpdate(self.context))
            self._pending = False

    def signals(self) -> tuple[np.ndarray, np.ndarray]:
        """(x_r, x_d) that the last command was computed from."""
        return self._signals

    def torque(self) -> np.ndarray:
        """The torque the last command carries, N m."""
        return self._torque


def serve(scenario: Scenario, controller: Controller, link: LinkConfig | None = None,
          duration: float | None = None, lcm: DrakeLcm | None = None,
          on_ready: Callable[[], None] | None = None) -> ServeResult:
    """Runs the controller against whatever publishes lcmt_panda_status on the link (a real
    Panda through drake-franka-driver, or `sim-robot`) until `duration` s of robot time (default
    the scenario's). Stops sending at once when the statuses stop (`LinkLost`, in `stopped`) or
    a status is malformed or the robot does not start at arm.q0 (`BadMessage`, raised). `lcm`: the link's DrakeLcm (default: one on
    `link.lcm_url`); `on_ready`: called once serve listens (a robot in the same process, on
    memq://, starts publishing from it)."""
    link = link or LinkConfig()
    duration = scenario.duration if duration is None else float(duration)
    server = Server(scenario, controller)
    lcm = lcm or DrakeLcm(link.lcm_url)
    inbox = _Inbox(lcm, link.status_channel)
    if on_ready is not None:
        on_ready()
    # One tuple per cycle, turned into arrays (and x computed) after the loop: the loop does
    # only what the next status needs.
    keys = ("t", "latency", "cpu", "age", "q", "v", "x_r", "x_d", "tau_cmd")
    rows: list[tuple] = []
    cycle_cpu: list[float] = []
    stopped, dropped, timeout = None, 0, link.first_timeout
    while True:
        count = inbox.count
        data = _wait(lcm, inbox, timeout, link.spin)
        received, cpu = time.perf_counter(), time.process_time()
        if data is None:
            t_last = rows[-1][0] if rows else None
            stopped = (f"no {STATUS_MESSAGE} on {link.status_channel} for {timeout:g} s"
                       + (f" after t = {t_last:.3f} s: stopped sending commands" if t_last is not None
                          else f" (is the robot's driver or `ftismc sim-robot` running on {lcm.get_lcm_url()!r}?)"))
            break
        dropped += inbox.count - count - 1
        msg, t, command = server.answer(data)
        late = time.time() - msg.utime * 1e-6
        if late > link.command_timeout:
            stopped = (f"the command answering the status at t = {t:.3f} s was ready {late * 1e3:.1f} ms after it, "
                       f"beyond --command-timeout {link.command_timeout:g} s (the driver would drop it): not sent, stopped")
            break
        lcm.Publish(link.command_channel, command)
        sent, wall, cpu_sent = time.perf_counter(), time.time(), time.process_time()
        if msg.robot_mode in (lcmt_panda_status.kReflex, lcmt_panda_status.kUserStopped):
            stopped = f"the robot reports mode {'reflex' if msg.robot_mode == lcmt_panda_status.kReflex else 'user stopped'} at t = {t:.3f} s"
            break
        server.advance()
        rows.append((t, sent - received, cpu_sent - cpu, wall - msg.utime * 1e-6, msg.joint_position, msg.joint_velocity,
                     *server.signals(), server.torque()))
        cycle_cpu.append(time.process_time() - cpu)
        timeout = link.timeout
        if t >= duration - 0.5 * server.period:
            break
    columns = dict(zip(keys, zip(*rows))) if rows else {}
    arrays = {k: (np.column_stack(columns[k]) if k in ("q", "v", "x_r", "x_d", "tau_cmd") else np.asarray(columns[k], dtype=float))
              if rows else np.zeros(0) for k in keys}
    arrays["x"] = (np.column_stack([server.kinematics.position(q) for q in arrays["q"].T]) if rows
                   else np.zeros(0))
    arrays["cycle_cpu"] = np.asarray(cycle_cpu[: len(rows)], dtype=float)
    return ServeResult(**arrays, dropped=max(0, dropped), skipped=skipped_samples(arrays["t"], server.period),
                       stopped=stopped)


def skipped_samples(t: np.ndarray, period: float) -> int:
    """The samples between consecutive answered ones (times `t`, s) that had no answer."""
    k = np.rint(np.asarray(t, dtype=float) / period)
    return int(np.sum(np.maximum(np.diff(k) - 1, 0))) if k.size else 0


@dataclass
class SimRobotResult:
    """What `sim-robot` did. steps: 1 kHz ticks simulated; commanded: ticks with the command that
    answered their status, received within the tick's deadline; late_commands: ticks whose
    answer came later (or not at all), which applied the newest command received; held: ticks at gravity compensation and damping (no valid
    command); late_ticks: ticks published more than one period late (the simulation fell behind
    real time); wall_s: the loop's wall time, s; stopped: None at the duration, else why (one
    line). t, q, x: the time, the joint positions and the simulated task position (truth) at
    each tick (x computed from q after the loop). lag: per tick, how many samples before it
    the status was that the applied command answers (1: in time with arm.command_delay 1; 0
    with the ideal link's answer in time; -1: no command, the gravity hold or the timeout's)."""

    steps: int = 0
    wall_s: float = 0.0
    commanded: int = 0
    late_commands: int = 0
    held: int = 0
    late_ticks: int = 0
    stopped: str | None = None
    t: list = field(default_factory=list)
    q: list = field(default_factory=list)
    x: list = field(default_factory=list)
    lag: list = field(default_factory=list)


class CommandLink(LeafSystem):
    """The robot's end of the LCM link as a sampled Drake system: at each sample t_k = k h (a
    periodic discrete update, period h, offset 0, as the station's own samples), `exchange()`
    publishes the status of t_k and returns the command that answers it, which the output holds
    over [t_k, t_{k+1}) (a zero-order hold of the commands; drake-franka-driver holds each
    command until the next).

    Drake handles the station's unrestricted update (the robot's estimate r_k) before the
    discrete ones, and the discrete ones of an instant from the values before any of them: the
    status sees r_k, and the rate limiter's update the command of the period just ended. So one
    `AdvanceTo(t_{k+1})` takes the sample, the exchange and the integration over the period in
    order, where a status between `AdvancePendingEvents` and `AdvanceTo` cost one integrator step
    of length zero per tick (three derivative evaluations, docs/robot.md).

    exchange: returns the torque to hold (n), N m, or None to stop there (the simulator returns
        before integrating, reached termination; the output keeps the last command).
    Output `torque`: the command held (n), N m.  State: that command; `initial` before the first.
    """

    def __init__(self, n: int, period: float, initial: np.ndarray, exchange: Callable[[], np.ndarray | None]):
        super().__init__()
        if not (math.isfinite(period) and period > 0):
            raise ValueError(f"CommandLink: period must be > 0 s, got {period}")
        start = np.asarray(initial, dtype=float)
        if start.shape != (n,):
            raise ValueError(f"CommandLink: initial must have {n} torques, got {start.shape}")
        self._exchange = exchange
        self._held = self.DeclareDiscreteState(start)
        self.DeclareVectorOutputPort("torque", n, lambda c, o: o.SetFromVector(c.get_discrete_state(self._held).value()),
                                     {self.discrete_state_ticket(self._held)})
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)

    def _update(self, context: Context, discrete_state: DiscreteValues) -> EventStatus | None:
        tau = self._exchange()
        if tau is None:
            return EventStatus.ReachedTermination(self, "the link stopped")
        discrete_state.get_mutable_vector(self._held).SetFromVector(tau)
        return None


class SimRobot:
    """The station of a scenario (arm, person, disturbance, the robot's torque estimate) as a
    torque-controlled Panda: `status(mode)` is the lcmt_panda_status now.

    Driven by hand (`exchange` None): `step(tau)` applies tau for one period, `settle()` then
    takes the sample's events (the station alone, its torque input fixed; for a loop in which
    another end drives, e.g. serve's over memq:// in one process). Driven by its link
    (`exchange` given, `sim_robot`'s loop): a `CommandLink` feeds the torque, and `advance()`
    takes the sample, the exchange and the period in one `AdvanceTo`; `finish()` takes the last
    sample (its exchange returns None)."""

    def __init__(self, scenario: Scenario, exchange: Callable[[], np.ndarray | None] | None = None):
        scenario.validate()
        if scenario.control.mode != "discrete":
            raise ConfigError("control.mode", "sim-robot runs a sampled robot: use discrete")
        if scenario.arm.command_delay > 1:
            raise ConfigError("arm.command_delay", f"sim-robot is paced as drake-franka-driver (1) or an ideal link (0), "
                              f"got {scenario.arm.command_delay}: a longer delay is a study in process (`ftismc run`)")
        if scenario.arm.late_command_fraction:
            raise ConfigError("arm.late_command_fraction", "sim-robot's late answers are the link's own: set it 0")
        if scenario.arm.command_ages:
            raise ConfigError("arm.command_ages", "sim-robot's late answers are the link's own: leave it empty")
        self.scenario = scenario
        self.period = 1.0 / scenario.control.rate_hz
        self.exchange = exchange
        # Driven by its link with arm.command_delay 1, the link is the delay (sim_robot applies
        # the answer to the tick before, as drake-franka-driver does): the station has none.
        world = dataclasses.replace(scenario, arm=dataclasses.replace(scenario.arm, command_delay=0)) if exchange else scenario
        station_diagram, self.station = make_station(world)
        self.plant = self.station.plant
        self.n = self.plant.num_velocities()
        commanded = self.station.port_name(TORQUE_COMMANDED)
        link = None
        if exchange is None:
            self.diagram = station_diagram
        else:
            builder = DiagramBuilder()
            builder.AddNamedSystem("station", station_diagram)
            link = builder.AddNamedSystem("command_link", CommandLink(self.n, self.period, np.zeros(self.n), exchange))
            builder.Connect(link.get_output_port(), station_diagram.GetInputPort(commanded))
            for i in range(station_diagram.num_output_ports()):
                port = station_diagram.get_output_port(i)
                builder.ExportOutput(port, port.get_name())
            builder.ExportOutput(link.get_output_port(), commanded)
            self.diagram = builder.Build()
            self.diagram.set_name(f"sim_robot_{scenario.name}")
        self.simulator = Simulator(self.diagram)
        ApplySimulatorConfig(scenario.simulator, self.simulator)
        self.simulator.set_target_realtime_rate(0.0)  # sim-robot's own loop keeps the time
        self.context = self.simulator.get_mutable_context()
        sensor = self.station.systems.get("force_sensor")
        if sensor is not None:
            sensor.seed_noise(self.context)
        self.plant_context = self.plant.GetMyMutableContextFromRoot(self.context)
        self.plant.SetPositionsAndVelocities(self.plant_context, initial_state(scenario, self.n))
        # The torque commanded now: the fixed input, or the link's hold.
        self._tau_in = self.diagram.GetInputPort(commanded) if link is None else self.diagram.GetOutputPort(commanded)
        self._state = self.diagram.GetOutputPort(self.station.port_name(STATE))
        self._measured = self.diagram.GetOutputPort(self.station.port_name(TORQUE_MEASURED))
        ext = self.station.port_name(TORQUE_EXTERNAL)
        self._external = self.diagram.GetOutputPort(ext) if self.diagram.HasOutputPort(ext) else None
        # drake-franka-driver's damping on the Panda; on another arm (never driven over this
        # protocol) 10 N m s/rad per joint.
        self.damping = np.asarray(HOLD_DAMPING if self.n == len(HOLD_DAMPING) else [10.0] * self.n)
        self._velocity_limit = np.asarray(self.station.limits.velocity, dtype=float)
        if link is None:
            self._tau_in.FixValue(self.context, self.hold_torque())
        else:
            link.GetMyMutableContextFromRoot(self.context).SetDiscreteState(self.hold_torque())
        self.simulator.Initialize()

    def hold_torque(self) -> np.ndarray:
        """drake-franka-driver's torque without a valid command: gravity compensation (the
        Panda's own) and joint damping, -g(q) - kd v."""
        qv = self._state.Eval(self.context)
        return -self.plant.CalcGravityGeneralizedForces(self.plant_context) - self.damping * qv[self.n:]

    def status(self, mode: int) -> lcmt_panda_status:
        """The status now (call `settle` first: the estimate of the period just ended)."""
        n = self.n
        qv = self._state.Eval(self.context)
        msg = lcmt_panda_status()
        msg.num_joints = n
        msg.joint_position, msg.joint_velocity = qv[:n].tolist(), qv[n:].tolist()
        msg.joint_position_desired = msg.joint_position
        msg.joint_velocity_desired = [0.0] * n
        msg.joint_acceleration_desired = [0.0] * n
        msg.joint_torque = self._measured.Eval(self.context).tolist()
        msg.joint_torque_desired = self._tau_in.Eval(self.context).tolist()
        msg.joint_torque_external = (self._external.Eval(self.context).tolist() if self._external is not None
                                     else [0.0] * n)
        msg.control_command_success_rate = 1.0
        msg.robot_mode = mode
        msg.robot_utime = int(round(self.context.get_time() * 1e6))
        msg.control_mode = lcmt_panda_status.CONTROL_MODE_TORQUE
        return msg

    def settle(self) -> None:
        """Handles the updates due now, with the torque of the period just ended."""
        self.simulator.AdvancePendingEvents()

    def step(self, tau: np.ndarray) -> None:
        """Driven by hand: tau over the period from now (then `settle`)."""
        self._tau_in.FixValue(self.context, np.asarray(tau, dtype=float))
        self._to_next_tick()

    def advance(self) -> None:
        """Driven by its link: the sample now (the estimate, the exchange), then the period."""
        self._to_next_tick()

    def finish(self) -> None:
        """Driven by its link: the last sample (its exchange publishes the last status)."""
        self.simulator.AdvancePendingEvents()

    def _to_next_tick(self) -> None:
        # To the next tick at exactly k h, where Drake's periodic events fall (t + h is an ulp
        # off for some k, which adds a step of an ulp and moves the integration off the
        # in-process run's).
        self.simulator.AdvanceTo((round(self.context.get_time() / self.period) + 1) * self.period)

    def reflex(self) -> str | None:
        """The Panda's velocity reflex: a joint beyond its velocity limit stops the robot (the
        model's limits, or arm.velocity_limit)."""
        v = np.abs(self._state.Eval(self.context)[self.n:])
        over = v / self._velocity_limit
        if not (over > 1.0).any():
            return None
        j = int(np.argmax(over))
        return f"joint {j + 1} at {v[j]:.3g} rad/s beyond its limit {self.station.limits.velocity[j]:g} rad/s"

    def positions(self) -> np.ndarray:
        """q now (a copy)."""
        return self._state.Eval(self.context)[: self.n].copy()

    def task_position(self) -> np.ndarray:
        return self.station.kinematics.position(self._state.Eval(self.context)[: self.n])


def sim_robot(scenario: Scenario, link: LinkConfig | None = None, duration: float | None = None,
              lcm: DrakeLcm | None = None, realtime: bool = True, lockstep: bool = False) -> SimRobotResult:
    """Publishes the simulated arm's lcmt_panda_status every period (1 kHz at control.rate_hz
    1000) in real time and applies the commands that answer them, as drake-franka-driver in
    torque mode with --remove_gravity_compensation would (the command is the whole torque).
    The world waits at t = 0 (mode idle) until the first command; a command older than the
    link's timeout is dropped for gravity compensation and damping, and a silence of `timeout`
    stops the robot (`stopped`), as does a joint beyond its velocity limit (the Panda's reflex:
    a last status in reflex mode).

    Which command a tick applies (arm.command_delay):
    - 1, as drake-franka-driver: tick k publishes its status and applies the newest command
      already received, in time when it is the answer to status k-1 (its controller had the
      period between the two statuses, while this process simulated it). The first period
      holds the arm (gravity compensation), as the in-process `CommandDelay` does.
    - 0, an ideal link: tick k waits up to h after its status for the answer to it, and
      applies an older command when it comes later (the controller's time then adds to the
      simulation's in every tick).

    Pacing: tick k's status goes out at its wall time (k h after the first), or, when the
    simulation of the ticks before it took longer, as soon as they are done, and the clock
    restarts from there (no burst of backlogged ticks; the robot's time runs slower than the
    wall's). Ends at `duration` s (default the scenario's). `lockstep` waits for each answer
    (up to the link's timeout) and does not pace: the two-process loop without deadlines, for
    a machine too slow or too loaded for 1 kHz. The exchange of each tick runs inside the
    simulator's step (`CommandLink`): one AdvanceTo per tick."""
    realtime = realtime and not lockstep
    pipelined = scenario.arm.command_delay == 1
    link = link or LinkConfig()
    duration = scenario.duration if duration is None else float(duration)
    lcm = lcm or DrakeLcm(link.lcm_url)
    inbox = _Queue(lcm, link.command_channel)
    result = SimRobotResult()
    h = 1.0 / scenario.control.rate_hz
    started, ended, last, last_time = False, False, None, None
    # pipelined: the utime of the status the next tick's command answers, and that command
    # once received (the first one answers an idle status at t = 0, before the first period).
    waiting_for, answered = None, None
    begin = tick_wall = 0.0

    def receive(until: float, utime: int | None, early: int | None = None) -> lcmt_panda_command | None:
        """Every command received until `until` (perf_counter; none waited for when it has
        passed), the answer to `utime` as soon as it comes (None if it did not). An answer to
        `early` (the status just published) is kept for the next tick, never applied now."""
        nonlocal last, last_time, answered
        while True:
            data = inbox.take()
            if data is None and until > time.perf_counter():
                data = _wait(lcm, inbox, until - time.perf_counter())
            if data is None:
                while lcm.HandleSubscriptions(0) > 0:  # what is already there, without waiting
                    pass
                data = inbox.take()
                if data is None:
                    return None
            command = lcmt_panda_command.decode(data)
            check_command(command, robot.n)
            if early is not None and command.utime == early:
                answered, last_time = command, time.perf_counter()
                continue
            last, last_time = command, time.perf_counter()
            if command.utime == utime:
                return command

    sample_of = {}  # status utime -> its sample, for the lag of the command answering it

    def publish(msg: lcmt_panda_status) -> float:
        """Stamps `msg` with the wall clock and publishes it; returns when (perf_counter)."""
        stamp = time.perf_counter()
        msg.utime = int(time.time() * 1e6)
        sample_of[msg.utime] = round(robot.context.get_time() / h)
        lcm.Publish(link.status_channel, msg.encode())
        return stamp

    def applied(command: lcmt_panda_command | None) -> None:
        k = round(robot.context.get_time() / h)
        result.lag.append(k - sample_of[command.utime] if command is not None and command.utime in sample_of else -1)

    def pace() -> float:
        """Sleeps to the tick's wall time; a tick more than a period behind its clock (one that
        took longer than h to simulate, or a stall) goes now and paces the next from here."""
        nonlocal tick_wall
        now = time.perf_counter()
        if realtime and now < tick_wall:
            time.sleep(tick_wall - now)
            now = time.perf_counter()
        if realtime and now - tick_wall > h:
            result.late_ticks += started
            tick_wall = now
        return now

    def exchange() -> np.ndarray | None:
        """At each sample, inside the simulator's step (`CommandLink`): this sample's status
        out, paced, and the torque for the period back; None: stop here."""
        nonlocal started, ended, tick_wall, waiting_for, answered, last
        while not started:  # at t = 0, idle statuses until the first command
            now = pace()
            if now - begin > link.first_timeout:
                result.stopped = f"no {COMMAND_MESSAGE} on {link.command_channel} within {link.first_timeout:g} s: stopped"
                return None
            msg = robot.status(lcmt_panda_status.kIdle)
            first = receive(publish(msg) + h, msg.utime)
            if first is not None:
                started = True
                if pipelined:  # its answer acts from the next tick; this period holds the arm
                    answered = first  # against gravity, the in-process CommandDelay's first period
                    applied(None)
                    return -robot.plant.CalcGravityGeneralizedForces(robot.plant_context)
                result.commanded += 1
                applied(first)
                return np.asarray(first.joint_torque, dtype=float)
            tick_wall = max(tick_wall + h, time.perf_counter())
        answer = None
        if pipelined:
            # This tick's status out at its wall time (formed before: it does not depend on the
            # command to come), then the newest command, which acts over this period: the answer
            # to the last status, received while this process simulated that period (lockstep:
            # waited for, before the status goes out).
            msg = robot.status(lcmt_panda_status.kMove)
            prior, answered = answered, None  # an answer to the last status kept from before
            if lockstep and prior is None:
                answer = receive(time.perf_counter() + link.timeout, waiting_for)
            pace()
            publish(msg)
            if not lockstep:
                answer = receive(0.0, waiting_for, early=msg.utime)
            if prior is not None:
                # The answer kept from the tick before is the newest command received: a late
                # tick after this one applies it, not the command before it (the driver's rule).
                answer = last = prior
            waiting_for = msg.utime
            if robot.context.get_time() >= duration - 0.5 * h:
                ended = True  # the last status, at the duration: the controller ends on it
                return None
        else:
            pace()
            msg = robot.status(lcmt_panda_status.kMove)
            stamp = publish(msg)
            if robot.context.get_time() >= duration - 0.5 * h:
                ended = True
                return None
            # From the stamp serve's `age` also starts at, not from whenever this process runs next.
            deadline = stamp + (link.timeout if lockstep else h)
            answer = receive(deadline, msg.utime)
            if answer is not None and last_time > deadline:
                # Received after its deadline (this process woke late: LCM does not say when it
                # arrived): applied now, counted as late, never as in time.
                answer = None
        silent = time.perf_counter() - last_time
        if silent > link.timeout:
            result.held += 1
            result.stopped = (f"no {COMMAND_MESSAGE} on {link.command_channel} for {silent:.3g} s at "
                              f"t = {robot.context.get_time():.3f} s: torque held at gravity compensation and damping, stopped")
            applied(None)
            return robot.hold_torque()  # over this period, then the loop stops
        if answer is not None:
            result.commanded += 1
            applied(answer)
            return np.asarray(answer.joint_torque, dtype=float)
        result.late_commands += 1
        applied(last)
        return np.asarray(last.joint_torque, dtype=float)

    robot = SimRobot(scenario, exchange)
    begin = tick_wall = time.perf_counter()
    while True:
        robot.advance()  # the sample's estimate, its status and command (exchange), then 1 ms
        if ended or result.stopped:
            break
        result.steps += 1
        reflex = robot.reflex()
        if reflex:
            result.stopped = f"reflex at t = {robot.context.get_time():.3f} s: {reflex}"
            publish(robot.status(lcmt_panda_status.kReflex))
            break
        result.t.append(robot.context.get_time())
        result.q.append(robot.positions())  # x after the loop: the tick does only what the next needs
        tick_wall += h
        if robot.context.get_time() >= duration - 0.5 * h:
            robot.finish()  # the last sample: its status
            break
    result.wall_s = time.perf_counter() - begin
    result.x = [robot.station.kinematics.position(q) for q in result.q]
    return result
