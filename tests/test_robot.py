"""The station's ports, the hardware station over LCM, `serve` and `sim-robot` (docs/robot.md).

In-process tests use memq:// (one DrakeLcm, nothing on any network); the end-to-end test runs the
two commands as processes over UDP multicast inside a network namespace of its own.
"""

import json
import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from drake import lcmt_panda_command, lcmt_panda_status
from pydrake.lcm import DrakeLcm
from pydrake.systems.lcm import _Serializer_

from ftismc_drake.arms.plant import make_model_plant
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ZeroOrderHold
from scipy.linalg import expm

from ftismc_drake.runs.robot import BadMessage, LinkConfig, Server, SimRobot, check_command, serve
from ftismc_drake.runs.simulate import simulate
from ftismc_drake.station.hardware import make_hardware_station
from ftismc_drake.station.scenario import load_scenario
from ftismc_drake.station.station import make_station, task_selection
from ftismc_drake.systems.admittance import AdmittanceFilter, admittance_matrices
from ftismc_drake.systems.sensing.external_torque import ExternalTorqueToForce
from ftismc_drake.systems.sensing.momentum_observer import MomentumObserver
from ftismc_drake.systems.task_space import TaskKinematics, TaskSelection
from ftismc_drake.util.validation import ConfigError

ROOT = Path(__file__).resolve().parents[1]
ROBOT = ["sensing: {force: robot_estimate}"]


def panda(duration=0.2, extra=()):
    return load_scenario("panda.yaml", [*ROBOT, *extra], duration=duration)


def test_station_exports_the_named_ports_with_their_sizes():
    diagram, station = make_station(panda())
    n, d = 7, 3
    sizes = {"panda.torque_commanded": n}
    assert {diagram.get_input_port(i).get_name(): diagram.get_input_port(i).size()
            for i in range(diagram.num_input_ports())} == sizes
    outputs = {diagram.get_output_port(i).get_name(): diagram.get_output_port(i).size()
               for i in range(diagram.num_output_ports())}
    assert outputs == {"panda.state_estimated": 2 * n, "panda.torque_measured": n, "panda.torque_external": n,
                       "panda.generalized_acceleration": n, "human.task_force": d, "disturbance.torque": n}
    # Without robot_estimate there is no torque estimate to offer; the sensor's reading is offered instead.
    diagram, _ = make_station(load_scenario("paper.yaml", ["sensing: {force: sensor}"]))
    names = {diagram.get_output_port(i).get_name() for i in range(diagram.num_output_ports())}
    assert "two_link.force_measured" in names and "two_link.torque_external" not in names


def test_station_torque_measured_is_the_clipped_command():
    """Without the rate limiter: the actuators clip at the URDF's effort limits, and
    torque_measured is what the plant applies."""
    scenario = panda(extra=["arm: {torque_rate_limit: []}"])
    diagram, station = make_station(scenario)
    context = diagram.CreateDefaultContext()
    station.plant.SetPositions(station.plant.GetMyMutableContextFromRoot(context), scenario.arm.q0)
    tau = np.array([100.0, -100.0, 5.0, 0.0, 20.0, -20.0, 1.0])
    diagram.GetInputPort("panda.torque_commanded").FixValue(context, tau)
    limit = np.array([87.0] * 4 + [12.0] * 3)  # the URDF's effort limits
    measured = diagram.GetOutputPort("panda.torque_measured").Eval(context)
    np.testing.assert_array_equal(measured, np.clip(tau, -limit, limit))


def test_station_torque_measured_is_rate_limited_from_the_gravity_hold():
    """panda.yaml's 1000 N m/s at 1 kHz: before the first sample, torque_measured moves at most
    1 N m from the torque that holds the arm at q0 (libfranka's limitRate from its start)."""
    scenario = panda()
    diagram, station = make_station(scenario)
    context = diagram.CreateDefaultContext()
    plant_context = station.plant.GetMyMutableContextFromRoot(context)
    station.plant.SetPositions(plant_context, scenario.arm.q0)
    hold = -station.plant.CalcGravityGeneralizedForces(plant_context)
    tau = np.array([100.0, -100.0, 5.0, 0.0, 20.0, -20.0, 1.0])
    diagram.GetInputPort("panda.torque_commanded").FixValue(context, tau)
    measured = diagram.GetOutputPort("panda.torque_measured").Eval(context)
    np.testing.assert_allclose(measured, np.clip(tau, hold - 1.0, hold + 1.0), rtol=0, atol=1e-12)


def test_external_torque_to_force_is_the_pseudo_inverse_and_recovers_a_task_force():
    s = panda()
    model = make_model_plant(s.arm.model)
    task = task_selection(s, model)
    system = ExternalTorqueToForce(model, task)
    kin = TaskKinematics(model, task)
    rng = np.random.default_rng(3)
    for _ in range(5):
        q = np.asarray(s.arm.q0) + rng.uniform(-0.3, 0.3, 7)
        J = kin.jacobian(q)
        f = rng.uniform(-20, 20, 3)
        null = (np.eye(7) - np.linalg.pinv(J) @ J) @ rng.uniform(-5, 5, 7)  # J^T f + a null-space torque
        tau = J.T @ f + null
        context = system.CreateDefaultContext()
        system.GetInputPort("plant_state").FixValue(context, np.concatenate([q, np.zeros(7)]))
        system.GetInputPort("torque_external").FixValue(context, tau)
        got = system.GetOutputPort("force_estimate").Eval(context)
        np.testing.assert_allclose(got, f, rtol=0, atol=1e-9)
        np.testing.assert_allclose(got, np.linalg.pinv(J.T) @ tau, rtol=0, atol=1e-9)


def status_message(n=7, t_us=0, q=None):
    msg = lcmt_panda_status()
    msg.num_joints = n
    q = list(q) if q is not None else [0.1 * (i + 1) for i in range(n)]
    msg.joint_position, msg.joint_position_desired = q, q
    for name, scale in (("joint_velocity", 0.01), ("joint_velocity_desired", 0.0), ("joint_acceleration_desired", 0.0),
                        ("joint_torque", 1.0), ("joint_torque_desired", 0.0), ("joint_torque_external", -2.0)):
        setattr(msg, name, [scale * (i + 1) for i in range(n)])
    msg.robot_utime, msg.utime = t_us, int(time.time() * 1e6)
    msg.robot_mode = lcmt_panda_status.kMove
    return msg


def test_hardware_station_reads_the_status_and_writes_a_torque_command():
    hw = make_hardware_station(7, "panda")
    context = hw.CreateDefaultContext()
    serializer = _Serializer_[lcmt_panda_status]()
    value = serializer.CreateDefaultValue()
    serializer.Deserialize(status_message().encode(), value)
    hw.GetInputPort("panda.lcmt_panda_status").FixValue(context, value)
    k = np.arange(1, 8)
    np.testing.assert_array_equal(hw.GetOutputPort("panda.state_estimated").Eval(context), np.concatenate([0.1 * k, 0.01 * k]))
    np.testing.assert_array_equal(hw.GetOutputPort("panda.torque_measured").Eval(context), 1.0 * k)
    np.testing.assert_array_equal(hw.GetOutputPort("panda.torque_external").Eval(context), -2.0 * k)
    hw.GetInputPort("panda.torque_commanded").FixValue(context, 3.0 * k)
    data = _Serializer_[lcmt_panda_command]().Serialize(hw.GetOutputPort("panda.lcmt_panda_command").EvalAbstract(context))
    command = lcmt_panda_command.decode(data)
    assert command.control_mode_expected == lcmt_panda_status.CONTROL_MODE_TORQUE
    assert (command.num_joint_torque, command.num_joint_position, command.num_joint_velocity) == (7, 0, 0)
    np.testing.assert_array_equal(command.joint_torque, 3.0 * k)


def loopback_robot(lcm, scenario, stop_after=None, make_status=None):
    """A SimRobot answering each command with the next status, on the same memq:// DrakeLcm;
    returns (on_ready, record). Tests that are not about deadlines give serve a command timeout
    of seconds: on a loaded machine one cycle can take more than the driver's 0.1 s."""
    robot = SimRobot(scenario)
    record = {"commands": 0, "x": [], "utime": []}

    def publish():
        if make_status:
            msg = make_status()
        else:
            msg = robot.status(lcmt_panda_status.kMove)
            msg.utime = int(time.time() * 1e6) + record["commands"]  # distinct even within a microsecond
        record["utime"].append(msg.utime)
        lcm.Publish("PANDA_STATUS", msg.encode())

    def on_command(data):
        command = lcmt_panda_command.decode(data)
        check_command(command, 7)
        assert command.utime == record["utime"][-1]  # it answers the status just sent
        record["commands"] += 1
        if stop_after is not None and record["commands"] >= stop_after:
            return
        robot.step(command.joint_torque)
        robot.settle()
        record["x"].append(robot.task_position())
        publish()

    lcm.Subscribe("PANDA_COMMAND", on_command)

    def on_ready():
        robot.settle()
        publish()

    return on_ready, record


def serve_beside_in_process(s, controller, spin=False):
    """(serve over memq:// answered in lockstep by the simulated robot, the in-process run)."""
    reference = simulate(s, controller)
    lcm = DrakeLcm("memq://")
    on_ready, record = loopback_robot(lcm, s)
    result = serve(s, controller, LinkConfig("memq://", first_timeout=1.0, timeout=1.0, command_timeout=10.0, spin=spin), lcm=lcm,
                   on_ready=on_ready)
    assert result.stopped is None
    # One command per status, t = 0 .. duration; the last is published as serve ends, undelivered.
    k = int(round(s.duration * 1000)) + 1
    assert result.t.size == k and record["commands"] == k - 1
    return result, reference.logs


@pytest.mark.parametrize("controller, extra", [("ctc", ["gains: {switching: {kind: saturation}}"]), ("ftismc_bsp", [])])
def test_serve_over_memq_is_the_in_process_run_bit_for_bit(controller, extra):
    """sensing.force robot_estimate: the in-process controller side reads the sampled status as
    serve does (the admittance exact under the hold, the robot's estimate of sample k at k), and
    serve and sim-robot take their samples at Drake's k h: the two loops are one sampled system,
    to the last bit, even for the chattering-prone ftismc_bsp (panda.yaml's, 0.3 s). Before,
    ctc differed by 7.3e-6 m over 0.3 s; with only the robot's estimate one sample late again,
    ftismc_bsp's RMSE differs by 2.6e-4 of itself, and with sim-robot's ticks at t + h instead
    of k h, q differs by up to 4e-15 rad (rounding, which chattering amplifies over seconds)."""
    s = panda(0.3, extra)
    result, logs = serve_beside_in_process(s, controller)
    k = result.t.size
    np.testing.assert_array_equal(result.t, logs["t"][:k])
    for key in ("q", "v", "x", "x_r", "x_d"):
        np.testing.assert_array_equal(getattr(result, key), logs[key][:, :k], err_msg=key)
    # The log at t_k shows the hold before its update there: the torque of sample k - 1.
    np.testing.assert_array_equal(result.tau_cmd[:, :-1], logs["tau_cmd"][:, 1:k])
    x = logs["x"][:, :k]
    assert np.max(np.abs(x[:, -1] - x[:, 0])) > 1e-3  # it did move


def test_serve_spinning_for_its_statuses_computes_the_same_run():
    """`--spin` (LinkConfig.spin) changes how serve waits, not what it answers."""
    s = panda(0.05, ["gains: {switching: {kind: saturation}}"])
    result, logs = serve_beside_in_process(s, "ctc", spin=True)
    k = result.t.size
    np.testing.assert_array_equal(result.q, logs["q"][:, :k])
    np.testing.assert_array_equal(result.tau_cmd[:, :-1], logs["tau_cmd"][:, 1:k])


def test_sampled_admittance_is_eq10_exact_under_a_held_force():
    """AdmittanceFilter(period h): at t_k the state is exp(A h) x_{k-1} + int_0^h exp(A s) ds B f_{k-1}
    (scipy's expm of the augmented matrix, an independent statement of the hold), and it is what
    the continuous filter integrates with the same force held, from the first sample."""
    m, b, k, h = np.array([20.0, 2.0]), np.array([20.0, 3.0]), np.array([100.0, 50.0]), 1e-3
    A, B, _, _ = admittance_matrices(m, b, k)
    aug = np.zeros((6, 6))
    aug[:4, :4], aug[:4, 4:] = A * h, B * h
    E = expm(aug)
    Ad, Bd = E[:4, :4], E[:4, 4:]
    forces = [np.array([5.0, -2.0]), np.array([7.0, 1.0]), np.array([-3.0, 4.0]), np.array([0.0, 0.5])]
    sampled, continuous = AdmittanceFilter(m, b, k, period=h), AdmittanceFilter(m, b, k)
    sims = {}
    for name, system in (("sampled", sampled), ("continuous", continuous)):
        sim = Simulator(system)
        sim.get_mutable_integrator().set_target_accuracy(1e-12)
        system.GetInputPort("desired").FixValue(sim.get_mutable_context(), np.zeros(6))
        sims[name] = sim
    x = np.zeros(4)
    for j, f in enumerate(forces):
        for name, system in (("sampled", sampled), ("continuous", continuous)):
            ctx = sims[name].get_mutable_context()
            system.GetInputPort("force").FixValue(ctx, f)
            ref = system.GetOutputPort("reference").Eval(ctx)
            # xi_ddot reads the force of this instant in both (the output's feedthrough).
            np.testing.assert_allclose(ref[4:], (f - b * x[2:] - k * x[:2]) / m, rtol=1e-9, atol=1e-12)
            np.testing.assert_allclose(ref[:4], x, rtol=1e-9, atol=1e-15, err_msg=f"{name} at sample {j}")
        if j == 0:
            np.testing.assert_array_equal(sims["sampled"].get_context().get_discrete_state_vector().CopyToVector(), np.zeros(4))
        x = Ad @ x + Bd @ f
        for sim in sims.values():
            sim.AdvanceTo((j + 1) * h)
    assert np.max(np.abs(x[:2])) > 1e-6  # it moved
    with pytest.raises(ValueError, match="period: must be >= 0"):
        AdmittanceFilter(m, b, k, period=-1e-3)


@pytest.mark.parametrize("first", [True, False])
def test_robot_estimator_samples_before_the_controller(first):
    """sample_first: a zero-order hold at the same period reads the observer's r_k at t_k (a
    robot's status carries the estimate of its own instant); without it, r_{k-1}."""
    plant = make_model_plant("two_link.sdf")
    task = TaskSelection("ee", (0.0, 0.0, 0.0), ("x", "z"), (0.0, 0.0))
    h = 1e-3
    builder = DiagramBuilder()
    obs = builder.AddSystem(MomentumObserver(plant, task, [200.0], period=h, sample_first=first))
    hold = builder.AddSystem(ZeroOrderHold(h, 2))
    builder.Connect(obs.GetOutputPort("residual"), hold.get_input_port())
    builder.ExportInput(obs.GetInputPort("plant_state"), "state")
    builder.ExportInput(obs.GetInputPort("generalized_force"), "tau")
    diagram = builder.Build()
    sim = Simulator(diagram)
    ctx = sim.get_mutable_context()
    diagram.GetInputPort("state").FixValue(ctx, [0.4, 1.9, 1.2, -0.7])
    diagram.GetInputPort("tau").FixValue(ctx, [3.0, -1.5])
    sim.Initialize()
    residuals = []
    for k in range(1, 5):
        sim.AdvanceTo((k + 0.5) * h)
        r = obs.GetOutputPort("residual").Eval(obs.GetMyContextFromRoot(ctx)).copy()
        held = hold.get_output_port().Eval(hold.GetMyContextFromRoot(ctx))
        np.testing.assert_array_equal(held, r if first else residuals[-1] if residuals else np.zeros(2))
        residuals.append(r)
    assert not np.array_equal(residuals[-1], residuals[-2])  # r moves every sample: the test can tell


def test_serve_takes_each_status_at_its_sample_and_holds_a_missing_one():
    """A status's robot_utime is rounded to the controller's sample k and taken at k h exactly
    (where Drake's periodic events fall); a status at the same sample again gets the same command;
    a sample without a status (dropped) is taken with the last status held."""
    s = panda(1.0)
    q0 = s.arm.q0

    def status(utime, q_shift=0.0):
        msg = status_message(q=np.asarray(q0) + q_shift, t_us=utime)
        msg.utime = 1_000_000 + utime
        return msg.encode()

    jittered, exact = Server(s, "ctc"), Server(s, "ctc")
    for k, jitter in enumerate([0, 3, -2, 1, 0]):
        _, t, command = jittered.answer(status(1000 * k + jitter, 1e-3 * k))
        _, t_exact, command_exact = exact.answer(status(1000 * k, 1e-3 * k))
        assert t == k * jittered.period and t_exact == t
        np.testing.assert_array_equal(lcmt_panda_command.decode(command).joint_torque,
                                      lcmt_panda_command.decode(command_exact).joint_torque)
    _, t_again, again = exact.answer(status(4000, 1e-3 * 4))
    assert t_again == t and again == command_exact
    dropped, held = Server(s, "ctc"), Server(s, "ctc")
    for k in (0, 1):
        dropped.answer(status(1000 * k, 1e-3 * k))
        held.answer(status(1000 * k, 1e-3 * k))
    held.answer(status(2000, 1e-3))  # sample 2 sees the status of sample 1 (q, v, tau_ext held)
    a, b = dropped.answer(status(3000, 3e-3))[2], held.answer(status(3000, 3e-3))[2]
    a, b = lcmt_panda_command.decode(a), lcmt_panda_command.decode(b)
    assert a.utime == b.utime == 1_003_000
    np.testing.assert_array_equal(a.joint_torque, b.joint_torque)


def test_serve_sends_the_hardware_stations_command_for_the_held_torque():
    """serve sends the torque before the update of its sample (the robot holds it); after the
    update, the hardware station's own PandaCommandSender message carries the same torque."""
    s = panda(1.0)
    server = Server(s, "ctc")
    for k in range(3):
        msg = status_message(q=np.asarray(s.arm.q0) + 1e-3 * k, t_us=1000 * k)
        _, _, data = server.answer(msg.encode())
        server.advance()
        ours = lcmt_panda_command.decode(data)
        value = server.diagram.GetOutputPort("lcmt_panda_command").EvalAbstract(server.context)
        drake = lcmt_panda_command.decode(_Serializer_[lcmt_panda_command]().Serialize(value))
        assert ours.utime == msg.utime
        for name in ("num_joint_position", "joint_position", "num_joint_velocity", "joint_velocity", "num_joint_torque",
                     "control_mode_expected"):
            assert getattr(ours, name) == getattr(drake, name), name
        np.testing.assert_array_equal(ours.joint_torque, drake.joint_torque)
        assert np.max(np.abs(ours.joint_torque)) > 1.0


def test_serve_refuses_a_controller_it_cannot_step_per_status():
    with pytest.raises(ConfigError, match="control.mode.*use discrete"):
        Server(panda(1.0, ["control: {mode: continuous}", "arm: {torque_rate_limit: []}"]), "ctc")
    observer = "sensing: {force: observer, observer: {rate_hz: 500.0, subtract_disturbance: false}}"
    with pytest.raises(ConfigError, match="control.rate_hz.*every sampled system"):
        Server(panda(1.0, [observer]), "ctc")
    Server(panda(1.0, [observer.replace("500.0", "1000.0")]), "ctc")  # at the controller's rate it runs


def test_sim_robot_driven_by_its_link_takes_one_integrator_step_per_tick_and_the_same_samples():
    """`SimRobot` with a `CommandLink` (sim_robot's loop) against the same robot driven by hand
    (step, settle, status): the exchange runs once per tick at t_k, inside one AdvanceTo, after
    the robot's estimate of t_k; its statuses carry the hand-driven robot's q, v and tau_ext bit
    for bit, with 3 derivative evaluations per tick (RK3's one step) where by hand there are 6
    (AdvancePendingEvents adds a step of length zero). Its joint_torque is the torque applied
    over the period just ended (here rate-limited: a 10 N m step at 1 N m per sample), where
    by hand it was the limiter's output for that command once its state had moved on."""
    s = panda(0.01)
    step = np.zeros(7)
    step[0] = 10.0
    sent, linked_status = [], []

    def exchange():
        linked_status.append(linked.status(lcmt_panda_status.kMove))
        sent.append(linked.hold_torque() + step)
        return sent[-1]

    linked = SimRobot(s, exchange)
    applied = []  # the limiter's output over each period, read at its end
    evaluations = linked.simulator.get_integrator().get_num_derivative_evaluations()
    for _ in range(5):
        linked.advance()
        applied.append(linked._measured.Eval(linked.context).copy())
    per_tick = (linked.simulator.get_integrator().get_num_derivative_evaluations() - evaluations) / 5
    assert len(sent) == 5 and per_tick == 3
    by_hand = SimRobot(s)
    by_hand.settle()
    hand_status, evaluations = [], by_hand.simulator.get_integrator().get_num_derivative_evaluations()
    for tau in sent:
        hand_status.append(by_hand.status(lcmt_panda_status.kMove))
        by_hand.step(tau)
        by_hand.settle()
    assert (by_hand.simulator.get_integrator().get_num_derivative_evaluations() - evaluations) / 5 == 6
    for a, b in zip(linked_status, hand_status):
        assert a.robot_utime == b.robot_utime
        for field in ("joint_position", "joint_velocity", "joint_torque_external", "joint_torque_desired"):
            assert getattr(a, field) == getattr(b, field), field
    assert max(abs(v) for msg in linked_status[2:] for v in msg.joint_torque_external) > 0  # the estimate moves
    for k in range(1, 5):
        np.testing.assert_array_equal(linked_status[k].joint_torque, applied[k - 1])
        assert linked_status[k].joint_torque[0] - linked_status[k - 1].joint_torque[0] == pytest.approx(1.0, abs=0.05)
        assert hand_status[k].joint_torque[0] - applied[k - 1][0] == pytest.approx(1.0, abs=0.05)


def test_sim_robot_behind_its_clock_does_not_catch_up_in_a_burst(monkeypatch):
    """Ticks that take 3 ms to simulate are published as soon as they are done (late); once the
    ticks are fast again the statuses go out at 1 kHz from there, never a burst of the backlog."""
    import ftismc_drake.runs.robot as robot_module

    slow = {"ticks": 0}

    class SlowRobot(robot_module.SimRobot):
        """Its clock and its link without its physics: 3 ms per tick for 10 ticks, then next
        to nothing."""

        def advance(self):
            slow["ticks"] += 1
            self.exchange()
            if slow["ticks"] <= 10:
                time.sleep(3e-3)
            self.context.SetTime(self.context.get_time() + self.period)

        def finish(self):
            self.exchange()

    monkeypatch.setattr(robot_module, "SimRobot", SlowRobot)
    lcm = DrakeLcm("memq://")
    published = []

    def answer(data):
        msg = lcmt_panda_status.decode(data)
        published.append(time.perf_counter())
        command = lcmt_panda_command()
        command.utime, command.control_mode_expected = msg.utime, lcmt_panda_status.CONTROL_MODE_TORQUE
        command.num_joint_torque, command.joint_torque = 7, [0.0] * 7
        lcm.Publish("PANDA_COMMAND", command.encode())

    lcm.Subscribe("PANDA_STATUS", answer)
    result = robot_module.sim_robot(panda(0.03), LinkConfig("memq://", first_timeout=1.0, timeout=1.0), lcm=lcm)
    assert result.stopped is None and result.steps == 30
    assert result.late_ticks >= 5  # the slow ticks
    # The fast ticks, after the slow ones, at 1 kHz from where it fell behind. Without the
    # restart they go out back to back (gaps of ~0.1-0.3 ms) until the 30 ms backlog is made
    # up; a stall of this process can still shorten the one gap after it, hence the median.
    gaps = np.diff(published[12:])
    assert np.median(gaps) > 0.9e-3, gaps


def test_serve_stops_sending_when_the_status_stream_is_lost():
    s = panda(1.0)
    lcm = DrakeLcm("memq://")
    on_ready, record = loopback_robot(lcm, s, stop_after=5)
    result = serve(s, "ctc", LinkConfig("memq://", first_timeout=1.0, timeout=0.2, command_timeout=10.0), lcm=lcm, on_ready=on_ready)
    assert result.stopped.startswith("no lcmt_panda_status on PANDA_STATUS for 0.2 s after t = 0.004 s: stopped sending")
    assert record["commands"] == 5 == result.t.size  # nothing sent after the last status


def test_serve_without_a_robot_says_so():
    s = panda(1.0)
    result = serve(s, "ctc", LinkConfig("memq://", first_timeout=0.1), lcm=DrakeLcm("memq://"))
    assert result.stopped.startswith("no lcmt_panda_status on PANDA_STATUS for 0.1 s (is the robot's driver")
    assert result.t.size == 0


def test_serve_refuses_a_status_with_the_wrong_joint_count():
    s = panda(1.0)
    lcm = DrakeLcm("memq://")
    on_ready, _ = loopback_robot(lcm, s, make_status=lambda: status_message(n=6))
    with pytest.raises(BadMessage, match="lcmt_panda_status has 6 joints .* the scenario's arm has 7"):
        serve(s, "ctc", LinkConfig("memq://", first_timeout=1.0), lcm=lcm, on_ready=on_ready)


def test_serve_refuses_a_robot_away_from_the_start_pose():
    s = panda(1.0)
    lcm = DrakeLcm("memq://")
    q = np.asarray(s.arm.q0)
    q[3] += 0.06  # beyond the 0.05 rad tolerance; 0.04 passes
    on_ready, _ = loopback_robot(lcm, s, make_status=lambda: status_message(q=q))
    with pytest.raises(BadMessage, match="starts 0.06 rad from arm.q0 at joint 4 .*move it to arm.q0 first"):
        serve(s, "ctc", LinkConfig("memq://", first_timeout=1.0), lcm=lcm, on_ready=on_ready)
    q[3] -= 0.02
    lcm = DrakeLcm("memq://")
    on_ready, record = loopback_robot(lcm, s, stop_after=1, make_status=lambda: status_message(q=q))
    result = serve(s, "ctc", LinkConfig("memq://", first_timeout=1.0, timeout=0.1, command_timeout=10.0), lcm=lcm, on_ready=on_ready)
    assert record["commands"] == 1 and result.t.size == 1


def test_serve_does_not_send_a_command_the_driver_would_drop():
    s = panda(1.0)
    lcm = DrakeLcm("memq://")

    def stale():
        msg = status_message(q=s.arm.q0)
        msg.utime -= 150_000  # published 150 ms ago, beyond the 0.1 s command timeout
        return msg

    on_ready, record = loopback_robot(lcm, s, make_status=stale)
    result = serve(s, "ctc", LinkConfig("memq://", first_timeout=1.0, command_timeout=0.1), lcm=lcm, on_ready=on_ready)
    match = re.fullmatch(r"the command answering the status at t = 0.000 s was ready ([\d.]+) ms after it, beyond "
                         r"--command-timeout 0.1 s \(the driver would drop it\): not sent, stopped", result.stopped)
    assert match and float(match.group(1)) >= 150.0  # its age includes the controller's own time
    lcm.HandleSubscriptions(0)
    assert record["commands"] == 0


def test_serve_refuses_the_true_force_in_one_line():
    with pytest.raises(ConfigError, match="sensing.force.*robot_estimate"):
        serve(load_scenario("panda.yaml"), "ctc", LinkConfig("memq://", first_timeout=0.1), lcm=DrakeLcm("memq://"))


def test_sim_robot_refuses_a_command_that_is_not_torque_mode():
    command = lcmt_panda_command()
    command.control_mode_expected = lcmt_panda_status.CONTROL_MODE_POSITION
    command.num_joint_position, command.joint_position = 7, [0.0] * 7
    with pytest.raises(BadMessage, match="control_mode_expected"):
        check_command(command, 7)
    command.control_mode_expected = lcmt_panda_status.CONTROL_MODE_TORQUE
    command.num_joint_position, command.joint_position = 0, []
    command.num_joint_torque, command.joint_torque = 6, [0.0] * 6
    with pytest.raises(BadMessage, match="6 torques.*needs 7"):
        check_command(command, 7)


def test_sim_robot_raises_a_bad_command_from_inside_its_simulator_step():
    """The command is read in the link's exchange, inside Drake's AdvanceTo: a position-mode
    answer still reaches sim_robot's caller as the BadMessage the CLI reports (exit 2)."""
    import ftismc_drake.runs.robot as robot_module

    lcm = DrakeLcm("memq://")

    def answer(data):
        command = lcmt_panda_command()
        command.utime = lcmt_panda_status.decode(data).utime
        command.control_mode_expected = lcmt_panda_status.CONTROL_MODE_POSITION
        command.num_joint_position, command.joint_position = 7, [0.0] * 7
        lcm.Publish("PANDA_COMMAND", command.encode())

    lcm.Subscribe("PANDA_STATUS", answer)
    with pytest.raises(BadMessage, match="control_mode_expected is 1"):
        robot_module.sim_robot(panda(0.01), LinkConfig("memq://", first_timeout=1.0, timeout=1.0), lcm=lcm, lockstep=True)


def test_sim_robot_holds_with_gravity_compensation_and_damping():
    s = panda(1.0)
    robot = SimRobot(s)
    g = robot.plant.CalcGravityGeneralizedForces(robot.plant_context)
    v = np.asarray(s.arm.v0)
    np.testing.assert_allclose(robot.hold_torque(), -g - np.array([37.5, 50.0, 37.5, 25.0, 5.0, 3.75, 2.5]) * v, atol=1e-12)


def test_sim_robot_stops_by_reflex_beyond_a_velocity_limit():
    s = panda(1.0)
    robot = SimRobot(s)
    assert robot.reflex() is None  # panda.yaml's v0 is within the limits (2.175 rad/s)
    v = np.array(s.arm.v0)
    v[1] = 2.2
    robot.plant.SetVelocities(robot.plant_context, v)
    assert robot.reflex() == "joint 2 at 2.2 rad/s beyond its limit 2.175 rad/s"


def _netns_reason() -> str | None:
    if not sys.platform.startswith("linux") or not shutil.which("unshare") or not shutil.which("ip"):
        return "needs Linux with unshare and ip"
    probe = subprocess.run(["unshare", "--net", "sh", "-c", "ip link set lo up && ip route add 224.0.0.0/4 dev lo"],
                           capture_output=True, text=True)
    return None if probe.returncode == 0 else f"cannot make a private network namespace: {probe.stderr.strip()}"


@pytest.mark.timeout(240)
def test_sim_robot_and_serve_as_two_processes_over_udp_multicast_in_a_private_namespace(tmp_path):
    reason = _netns_reason()
    if reason:
        pytest.skip(reason)
    url = "udpm://239.255.76.67:7667?ttl=0"
    py = sys.executable
    # serve runs 0.3 s of robot time, sim-robot is told 5 s: it must notice the commands stop,
    # hold the arm and stop by itself. Timeouts of 2 s: the machine may be loaded.
    script = f"""
set -e
ip link set lo up
ip route add 224.0.0.0/4 dev lo
{py} -m ftismc_drake.cli sim-robot --lcm-url '{url}' --duration 5 --first-timeout 60 --timeout 2 \
    > {tmp_path}/sim.out 2> {tmp_path}/sim.err &
sim=$!
{py} -m ftismc_drake.cli serve --controller ctc --lcm-url '{url}' --duration 0.3 --first-timeout 60 --timeout 2 --command-timeout 5 \
    --out {tmp_path}/serve > {tmp_path}/serve.out 2> {tmp_path}/serve.err
echo "serve $?" > {tmp_path}/rc
wait $sim || echo "sim $?" >> {tmp_path}/rc
"""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    done = subprocess.run(["unshare", "--net", "sh", "-c", script], env=env, capture_output=True, text=True, timeout=230)
    out = {name: (tmp_path / name).read_text() for name in ("rc", "sim.out", "sim.err", "serve.out", "serve.err")}
    assert done.returncode == 0, out
    assert out["rc"].split() == ["serve", "0", "sim", "1"], out
    # One command per status answered: the idle statuses at t = 0, then one per tick, except the
    # statuses that queued while serve was busy (only the newest answered), which serve counts
    # as skipped; how many depends on the machine's load, so only the accounting is asserted.
    # serve ends on the first status at or after 0.3 s (0.301 s when it skipped the one at 0.3).
    match = re.match(r"serve: (\d+) commands to t = (0\.3\d\d) s, .*, (\d+) samples skipped,", out["serve.out"])
    assert match and 0.3 <= float(match.group(2)) < 0.32, out
    t_end, skipped = float(match.group(2)), int(match.group(3))
    summary = json.loads((tmp_path / "serve" / "summary.json").read_text())
    assert summary["skipped_samples"] == skipped
    sim_err = out["sim.err"].strip()
    assert "\n" not in sim_err, out
    # After serve's last command sim-robot applies it, stale, until --timeout (2 s of wall time)
    # runs out, then holds and stops. How far the arm gets under that last torque meanwhile
    # depends on how fast sim-robot runs on the machine: fast enough, the Panda's velocity
    # reflex stops it first (seen at t = 0.93 s, joint 2). Either way it stops with one line,
    # exit 1, after serve's end; the hold itself is tested in process
    # (test_new_module_formulas.py::test_sim_robot_holds_and_stops_when_the_commands_stop).
    reflex = re.match(r"ftismc: sim-robot: reflex at t = ([0-9.]+) s: joint \d at [0-9.]+ rad/s beyond its limit", sim_err)
    if reflex:
        assert float(reflex.group(1)) > 0.3, out
    else:
        assert sim_err.startswith("ftismc: sim-robot: no lcmt_panda_command on PANDA_COMMAND for"), out
        assert "torque held at gravity compensation and damping, stopped" in sim_err
    logs = np.load(tmp_path / "serve" / "serve.npz")
    # Idle statuses at t = 0 until sim-robot takes the first command, then one per tick.
    assert logs["t"].size == int(match.group(1)) and np.all(np.diff(logs["t"]) >= 0) and abs(logs["t"][-1] - t_end) < 1e-9
    answered = np.unique(np.rint(logs["t"] * 1000))
    assert answered.size + skipped == round(t_end * 1000) + 1  # samples 0..the last, each answered or skipped
    assert answered.size > 1  # ticks were answered, not only the idle statuses
    assert np.max(np.abs(logs["x"] - logs["x_r"])) < 5e-3  # it tracked (ctc: ~1e-4 m in process)
