"""The force the robot reads: F/T sensor model, momentum observer, faults and their guard,
and the compliance / force scores of a run (docs/sensing.md)."""

import numpy as np
import pytest
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlantConfig
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.controllers import PidController
from pydrake.systems.primitives import Adder, ConstantVectorSource, LinearSystem, LogVectorOutput, Sine

from ftismc_drake.arms.plant import add_arm, make_model_plant
from ftismc_drake.runs.compliance import estimate_delay, force_scores, ideal_admittance_offset
from ftismc_drake.runs.simulate import simulate
from ftismc_drake.station import preflight
from ftismc_drake.station.scenario import apply_overrides, load_scenario
from ftismc_drake.systems.human_force import TaskForceToSpatialForces
from ftismc_drake.systems.monitor import RunStopped
from ftismc_drake.systems.sensing.faults import FaultGuard, SensorFault
from ftismc_drake.systems.sensing.force_sensor import ForceTorqueSensor, low_pass_pole
from ftismc_drake.systems.sensing.momentum_observer import MomentumObserver
from ftismc_drake.systems.task_space import TaskSelection

TASK = TaskSelection("ee", (0.0, 0.0, 0.0), ("x", "z"), (0.0, 0.0))
S = np.array([[1.0, 0, 0], [0, 0, 1.0]])


def observed_swing(force, gain, period, drop_coriolis=False, duration=1.0, chatter=0.0):
    """The two-link arm swinging under gravity, a joint torque and a constant force F at the
    end effector; returns (t, f_hat, v) of a momentum observer on a separate model plant.
    chatter: amplitude (N m) of a torque that flips sign every `period`, held in between, as
    a sampled sliding-mode controller's does."""
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlant(MultibodyPlantConfig(time_step=0.0), builder)
    add_arm(plant, "two_link.sdf")
    plant.Finalize()
    push = builder.AddSystem(ConstantVectorSource(np.asarray(force, dtype=float)))
    spatial = builder.AddSystem(TaskForceToSpatialForces(plant, "ee", [0, 0, 0], S))
    builder.Connect(push.get_output_port(), spatial.GetInputPort("task_force"))
    builder.Connect(spatial.GetOutputPort("spatial_forces"), plant.get_applied_spatial_force_input_port())
    # A joint PD around q0 plus a sine keeps the arm moving (up to ~3 rad/s) away from its
    # singular configurations, where pinv(J^T) would amplify any residual error.
    shake = builder.AddSystem(Sine(np.array([6.0, 3.0]), np.array([7.0, 11.0]), np.array([0.0, 1.0])))
    pd = builder.AddSystem(PidController([60.0, 30.0], [0.0, 0.0], [2.0, 1.0]))
    goal = builder.AddSystem(ConstantVectorSource([0.5236, 2.0944, 0.0, 0.0]))
    torque = builder.AddSystem(Adder(3, 2))
    builder.Connect(plant.get_state_output_port(), pd.get_input_port_estimated_state())
    builder.Connect(goal.get_output_port(), pd.get_input_port_desired_state())
    builder.Connect(pd.get_output_port_control(), torque.get_input_port(0))
    builder.Connect(shake.get_output_port(0), torque.get_input_port(1))
    flip = builder.AddSystem(LinearSystem(-np.eye(2), np.zeros((2, 1)), np.eye(2), np.zeros((2, 1)), period or 1e-3))
    builder.Connect(builder.AddSystem(ConstantVectorSource([0.0])).get_output_port(), flip.get_input_port())
    builder.Connect(flip.get_output_port(), torque.get_input_port(2))
    builder.Connect(torque.get_output_port(0), plant.get_actuation_input_port())
    observer = builder.AddSystem(MomentumObserver(make_model_plant("two_link.sdf"), TASK, [gain], period=period))
    if drop_coriolis:
        observer.coriolis_transpose_v = lambda qv: np.zeros(2)
    builder.Connect(plant.get_state_output_port(), observer.GetInputPort("plant_state"))
    builder.Connect(torque.get_output_port(0), observer.GetInputPort("generalized_force"))
    log = LogVectorOutput(observer.GetOutputPort("force_estimate"), builder, 1e-3)
    vlog = LogVectorOutput(plant.get_state_output_port(), builder, 1e-3)
    diagram = builder.Build()
    sim = Simulator(diagram)
    ctx = sim.get_mutable_context()
    plant.SetPositions(plant.GetMyMutableContextFromRoot(ctx), [0.5236, 2.0944])
    flip.GetMyMutableContextFromRoot(ctx).SetDiscreteState([chatter, -chatter])
    sim.get_mutable_integrator().set_target_accuracy(1e-8)
    sim.AdvanceTo(duration)
    data = log.FindLog(ctx)
    return data.sample_times(), data.data(), vlog.FindLog(ctx).data()[2:]


@pytest.mark.parametrize("gain, period, bound", [(1000.0, 0.0, 0.005), (200.0, 1e-3, 0.05)])
def test_momentum_observer_recovers_a_known_external_force(gain, period, bound):
    F = np.array([4.0, -7.0])
    t, f_hat, v = observed_swing(F, gain, period)
    assert np.max(np.abs(v)) > 2.0  # the arm really moves: C^T v matters
    after = t >= 10.0 / gain + 2 * period
    err = np.max(np.linalg.norm(f_hat[:, after] - F[:, None], axis=0))
    assert err < bound * np.linalg.norm(F), err
    if period > 0.0:  # a torque switching every sample: the observer integrates the torque held
        t, f_hat, _ = observed_swing(F, gain, period, chatter=5.0)
        err = np.max(np.linalg.norm(f_hat[:, after] - F[:, None], axis=0))
        assert err < bound * np.linalg.norm(F), err
    if period == 0.0:  # without the C^T v term the same observer misses by far more
        _, wrong, _ = observed_swing(F, gain, period, drop_coriolis=True)
        assert np.max(np.linalg.norm(wrong[:, after] - F[:, None], axis=0)) > 10 * err


def test_coriolis_transpose_v_is_mdot_v_minus_c_v():
    plant = make_model_plant("two_link.sdf")
    obs = MomentumObserver(plant, TASK, [10.0])
    ctx = plant.CreateDefaultContext()
    rng = np.random.default_rng(3)
    for _ in range(5):
        q, v = rng.uniform(-2, 2, 2), rng.uniform(-3, 3, 2)
        h = 1e-6
        plant.SetPositions(ctx, q + h * v)
        Mp = plant.CalcMassMatrix(ctx)
        plant.SetPositions(ctx, q - h * v)
        Mm = plant.CalcMassMatrix(ctx)
        plant.SetPositionsAndVelocities(ctx, np.concatenate([q, v]))
        expected = (Mp - Mm) / (2 * h) @ v - plant.CalcBiasTerm(ctx)
        np.testing.assert_allclose(obs.coriolis_transpose_v(np.concatenate([q, v])), expected, atol=1e-7)


def sensor_reading(force, seed, duration=2.0, **kw):
    params = dict(rate_hz=1000.0, noise_std=[0.5, 0.2], bias=[0.3, -0.4], cutoff_hz=30.0)
    params.update(kw)
    builder = DiagramBuilder()
    src = builder.AddSystem(ConstantVectorSource(np.asarray(force, dtype=float)))
    sensor = builder.AddSystem(ForceTorqueSensor(seed=seed, **params))
    builder.Connect(src.get_output_port(), sensor.GetInputPort("true_force"))
    log = LogVectorOutput(sensor.GetOutputPort("measured_force"), builder, 1e-3)
    diagram = builder.Build()
    sim = Simulator(diagram)
    sensor.seed_noise(sim.get_mutable_context())
    sim.AdvanceTo(duration)
    data = log.FindLog(sim.get_context())
    return data.sample_times(), data.data()


def test_force_sensor_bias_noise_and_seed():
    F = np.array([5.0, -2.0])
    t, y = sensor_reading(F, seed=7)
    settled = y[:, t > 0.1] - F[:, None]
    np.testing.assert_allclose(settled.mean(axis=1), [0.3, -0.4], atol=0.03)
    a = low_pass_pole(30.0, 1e-3)
    expected_std = np.array([0.5, 0.2]) * np.sqrt((1 - a) / (1 + a))  # white noise through the filter
    np.testing.assert_allclose(settled.std(axis=1), expected_std, rtol=0.15)
    _, again = sensor_reading(F, seed=7)
    _, other = sensor_reading(F, seed=8)
    np.testing.assert_array_equal(y, again)
    assert not np.array_equal(y, other)
    # Sampled: the reading changes only at multiples of the sensor period.
    t2, y2 = sensor_reading(F, seed=7, rate_hz=100.0, cutoff_hz=10.0, duration=0.5)
    changes = t2[1:][np.any(np.diff(y2, axis=1) != 0, axis=0)]
    np.testing.assert_allclose(np.round(changes / 0.01) * 0.01, changes, atol=1.5e-3)


def guarded(kind, policy, force=(2.0, -1.0), limit=(6.0, 6.0)):
    builder = DiagramBuilder()
    src = builder.AddSystem(Sine(np.array([3.0, 3.0]), np.array([2.0, 2.0]), np.array([0.0, 0.5])))
    bias = builder.AddSystem(ConstantVectorSource(np.asarray(force, dtype=float)))
    add = builder.AddSystem(Adder(2, 2))
    builder.Connect(src.get_output_port(0), add.get_input_port(0))
    builder.Connect(bias.get_output_port(), add.get_input_port(1))
    fault = builder.AddSystem(SensorFault(2, kind, 0.5, 0.7, limit))
    guard = builder.AddSystem(FaultGuard(2, 1e-3, policy, limit, 0.05))
    builder.Connect(add.get_output_port(), fault.GetInputPort("force"))
    builder.Connect(fault.GetOutputPort("measured"), guard.GetInputPort("measured"))
    builder.Connect(fault.GetOutputPort("status"), guard.GetInputPort("status"))
    out = LogVectorOutput(guard.GetOutputPort("force"), builder, 1e-3)
    status = LogVectorOutput(guard.GetOutputPort("status"), builder, 1e-3)
    truth = LogVectorOutput(add.get_output_port(), builder, 1e-3)
    sim = Simulator(builder.Build())
    sim.AdvanceTo(1.0)
    ctx = sim.get_context()
    return (out.FindLog(ctx).sample_times(), out.FindLog(ctx).data(), status.FindLog(ctx).data()[0],
            truth.FindLog(ctx).data())


@pytest.mark.parametrize("kind", ["dropout", "nan"])
def test_guard_holds_or_decays_through_a_missing_signal(kind):
    t, y, code, truth = guarded(kind, "hold")
    inside = (t > 0.502) & (t < 0.699)
    assert np.all(np.isfinite(y))
    assert np.all(y[:, inside] == y[:, inside][:, :1])  # held
    assert np.all(code[inside] == (1 if kind == "dropout" else 2)) and np.all(code[t < 0.49] == 0)
    after = t > 0.71
    np.testing.assert_allclose(y[:, after], truth[:, np.flatnonzero(after) - 1], atol=1e-12)  # one-sample delay
    t, y, _, _ = guarded(kind, "decay")
    k0, k1 = np.searchsorted(t, 0.52), np.searchsorted(t, 0.62)
    np.testing.assert_allclose(y[:, k1], y[:, k0] * np.exp(-0.1 / 0.05), rtol=1e-9)


def test_guard_flags_saturation_and_stop_policy_stops():
    t, y, code, truth = guarded("saturation", "hold", force=(5.0, 0.0))
    inside = (t > 0.502) & (t < 0.699)
    assert np.max(np.abs(y[:, inside])) <= 6.0 and np.max(np.abs(truth[:, inside])) > 6.0
    assert np.any(code[inside] == 3)
    with pytest.raises(RunStopped, match="nan"):
        guarded("nan", "stop")


def test_ideal_admittance_offset_matches_the_preflight_solution():
    s = load_scenario()
    times = np.arange(0, 30.0001, 0.05)
    xi_pre, _ = preflight.admittance_offset(s, times)
    force = preflight.planned_force(s, times)
    t_fine = np.arange(0, 30.0001, 0.001)
    xi = ideal_admittance_offset(t_fine, preflight.planned_force(s, t_fine), s.admittance.mass,
                                 s.admittance.damping, s.admittance.stiffness)
    np.testing.assert_allclose(xi[:, ::50], xi_pre, atol=2e-5)
    assert np.max(np.abs(xi)) > 0.1 and force.shape == xi_pre.shape


def test_delay_and_rmse_of_a_shifted_estimate():
    t = np.arange(0, 4, 1e-3)
    truth = np.vstack([np.where((t > 1) & (t < 3), np.sin(np.pi * (t - 1)) ** 2, 0.0)] * 2)
    late = np.roll(truth, 25, axis=1)
    assert estimate_delay(t, truth, late) == [pytest.approx(0.025), pytest.approx(0.025)]
    scores = force_scores(t, truth, truth + 0.1)
    np.testing.assert_allclose(scores["force_estimate_rmse"], [0.1, 0.1])
    assert scores["contact_s"] == pytest.approx(2.0, abs=3e-3)


SHORT = "{duration: 3.0, human: {t_on: 0.5, t_off: 2.5, ramp: 0.5, amplitudes: [4.0, -3.0]}}"


@pytest.mark.parametrize("mode", ["truth", "sensor", "observer"])
def test_scenario_sensing_modes_report_their_force_error(mode):
    s = apply_overrides(load_scenario(), SHORT)
    s = apply_overrides(s, "{sensing: {force: %s}, metrics: {rmse_after: 0.0}}" % mode)
    r = simulate(s, "ctc")
    out = r.summary
    assert out["status"] == "ok" and out["sensing"] == mode
    if mode == "truth":
        assert out["force_estimate_rmse"] == [0.0, 0.0] and "f_sensed" not in r.logs
        assert max(out["reference_compliance_rmse"]) < 1e-6  # x_r is the ideal admittance
    else:
        assert 0.01 < max(out["force_estimate_rmse"]) < 1.0
        assert 0.0 < min(out["force_estimate_delay_s"]) < 0.05
        assert max(out["reference_compliance_rmse"]) > 1e-5
    # The arm feels the true force whatever the admittance reads.
    np.testing.assert_allclose(r.logs["f_e"][:, r.logs["t"] == 1.5][:, 0], [8.0, -6.0])


def test_fault_stop_policy_ends_the_run_with_the_logs_kept():
    s = apply_overrides(load_scenario(), SHORT)
    s = apply_overrides(s, "{sensing: {force: sensor, fault: {kind: nan, t_start: 1.0, t_end: 1.5, policy: stop}}}")
    r = simulate(s, "ctc")
    assert r.summary["status"] == "failed" and "nan" in r.summary["failure"]
    assert r.summary["simulated_s"] == pytest.approx(1.0, abs=2e-3)
    assert r.logs["t"][-1] == pytest.approx(1.0, abs=2e-3)


def test_fault_hold_policy_runs_on_and_reports_the_fault():
    s = apply_overrides(load_scenario(), SHORT)
    s = apply_overrides(s, "{sensing: {force: sensor, fault: {kind: dropout, t_start: 1.0, t_end: 1.5}}}")
    r = simulate(s, "ctc")
    assert r.summary["status"] == "ok"
    (event,) = r.summary["sensor_faults"]
    assert event["kind"] == "dropout" and event["policy"] == "hold"
    assert event["start_s"] == pytest.approx(1.0, abs=2e-3) and event["end_s"] == pytest.approx(1.5, abs=2e-3)
