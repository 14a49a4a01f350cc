"""The prediction across the command's delay (systems/delay_predictor.py, control.delay_prediction;
docs/robot.md, "Predicting across the driver's delay")."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, Sine, ZeroOrderHold

from ftismc_drake.arms.plant import make_model_plant
from ftismc_drake.runs.simulate import start_simulator
from ftismc_drake.station.diagram import build_diagram
from ftismc_drake.station.scenario import load_scenario
from ftismc_drake.systems.delay_predictor import DelayPredictor, reference_shift
from ftismc_drake.util.validation import ConfigError

H = 1e-3
PANDA = "ftismc_drake/scenarios/panda.yaml"


@pytest.fixture(scope="module")
def two_link():
    return make_model_plant("two_link.sdf")


def _euler_by_hand(plant, state, torques, tau_ext, h):
    """Semi-implicit Euler of M vdot + C v = tau + tau_g - D v + tau_ext, written from the
    plant's separate terms (mass matrix, bias, gravity, each joint's damping)."""
    context = plant.CreateDefaultContext()
    n = plant.num_velocities()
    damping = np.concatenate([plant.get_joint(j).default_damping_vector() for j in plant.GetJointIndices()
                              if plant.get_joint(j).num_velocities() > 0])
    x = np.array(state, dtype=float)
    for tau in torques:
        plant.SetPositionsAndVelocities(context, x)
        M, Cv = plant.CalcMassMatrix(context), plant.CalcBiasTerm(context)
        g = plant.CalcGravityGeneralizedForces(context)
        vdot = np.linalg.solve(M, tau + g - Cv - damping * x[n:] + tau_ext)
        v = x[n:] + h * vdot
        x = np.concatenate([x[:n] + h * v, v])
    return x


def test_reference_shift_is_exact_on_a_quadratic_path():
    # x(t) = a + b t + c t^2 per axis: the second-order prediction is exact.
    a, b, c, t, T = np.array([0.3, -0.2]), np.array([0.5, 0.1]), np.array([-2.0, 4.0]), 0.7, 3e-3
    ref = lambda s: np.concatenate([a + b * s + c * s * s, b + 2 * c * s, 2 * c])  # noqa: E731
    np.testing.assert_allclose(reference_shift(2, T) @ ref(t), ref(t + T), rtol=1e-14, atol=1e-15)
    np.testing.assert_array_equal(reference_shift(3, 0.0), np.eye(9))
    with pytest.raises(ValueError, match=r"^reference_shift: horizon must be >= 0 s, got -0.001$"):
        reference_shift(2, -1e-3)


def test_prediction_is_semi_implicit_euler_of_the_model(two_link):
    state = np.array([0.4, -0.9, 1.5, -0.7])
    commands = np.array([[3.0, -1.0], [2.5, 0.5], [-1.0, 2.0]])
    tau_ext = np.array([0.7, -0.2])
    predictor = DelayPredictor(two_link, H, 3, [0.0, 0.0], external=True)
    got = predictor.predict(state, commands, np.zeros(2), tau_ext)
    np.testing.assert_allclose(got, _euler_by_hand(two_link, state, commands, tau_ext, H), rtol=1e-12, atol=1e-14)
    # Without the external torque the prediction differs by about h^2 M^-1 tau_ext per step.
    assert not np.allclose(predictor.predict(state, commands, np.zeros(2)), got, rtol=0, atol=1e-9)


def test_prediction_applies_the_rate_limit_from_the_last_applied_torque(two_link):
    state = np.array([0.4, -0.9, 0.0, 0.0])
    rate = np.array([1000.0, 500.0])  # steps of 1 and 0.5 N m per sample
    predictor = DelayPredictor(two_link, H, 2, [0.0, 0.0], rate_limit=rate)
    applied = np.array([10.0, -4.0])
    commands = np.array([[20.0, -4.2], [20.0, -4.2]])
    # by hand: [11, -4.2] (joint 2 within its 0.5 step), then [12, -4.2]
    expected = _euler_by_hand(two_link, state, [[11.0, -4.2], [12.0, -4.2]], np.zeros(2), H)
    np.testing.assert_allclose(predictor.predict(state, commands, applied), expected, rtol=1e-12, atol=1e-14)
    unlimited = DelayPredictor(two_link, H, 2, [0.0, 0.0]).predict(state, commands, applied)
    assert not np.allclose(unlimited, expected, rtol=0, atol=1e-9)


def _held_commands_into_predictor(plant, samples, rate_limit=None):
    """A sine through a zero-order hold at H (as a controller's output) into a predictor of a
    fixed state; returns (the hold's output, the predictor's in-flight commands and a_(k-1)),
    read before the update at each t_k (the simulator stops there)."""
    builder = DiagramBuilder()
    source = builder.AddSystem(Sine(np.array([1.0, 2.0]), np.array([50.0, 30.0]), np.array([0.3, 1.1])))
    hold = builder.AddSystem(ZeroOrderHold(H, 2))
    state = builder.AddSystem(ConstantVectorSource(np.array([0.4, -0.9, 0.0, 0.0])))
    predictor = builder.AddSystem(DelayPredictor(plant, H, samples, [7.0, -3.0], rate_limit))
    builder.Connect(source.get_output_port(0), hold.get_input_port())
    builder.Connect(hold.get_output_port(), predictor.GetInputPort("commanded"))
    builder.Connect(state.get_output_port(), predictor.GetInputPort("plant_state"))
    simulator = Simulator(builder.Build())
    root = simulator.get_mutable_context()
    held, flights = [], []
    for k in range(7):
        simulator.AdvanceTo(k * H)
        held.append(hold.get_output_port().Eval(hold.GetMyContextFromRoot(root)).copy())
        flights.append(tuple(np.array(a) for a in predictor._in_flight(predictor.GetMyContextFromRoot(root))))  # copies: views of the state
    return np.array(held), flights


def test_in_flight_commands_are_the_delays_own(two_link):
    """With N = 2 the sample starting at t_k applies c_(k-2): the commands in flight at t_k are
    [c_(k-2), c_(k-1)], `initial` standing for the ones before the first sample (CommandDelay's
    hold), and c_(k-1) is what the hold outputs before its update at t_k."""
    held, flights = _held_commands_into_predictor(two_link, 2)
    # Before its update at t_k the hold outputs c_(k-1): c_j = held[j + 1], distinct samples.
    c = {j: held[j + 1] for j in range(6)} | {-2: np.array([7.0, -3.0]), -1: np.array([7.0, -3.0])}
    assert len({tuple(v) for v in held[1:]}) == 6
    for k in range(1, 7):  # at t_0 the simulator has already taken the first update
        commands, applied = flights[k]
        np.testing.assert_array_equal(commands, np.vstack([c[k - 2], c[k - 1]]))
        np.testing.assert_array_equal(applied, c[k - 3])


def test_in_flight_rate_state_follows_the_limiter(two_link):
    held, flights = _held_commands_into_predictor(two_link, 1, rate_limit=[1000.0, 1000.0])
    # From [7, -3] towards commands of size <= 2 the limiter moves 1 N m per sample.
    expected, a = [], np.array([7.0, -3.0])
    for k in range(1, 7):
        expected.append(a.copy())
        command = held[k]  # c_(k-1), applied over [t_k, t_k+1) with N = 1
        a = np.minimum(np.maximum(command, a - 1.0), a + 1.0)
    np.testing.assert_allclose([f[1] for f in flights[1:]], expected, rtol=1e-14)


@pytest.mark.parametrize("kwargs, message", [
    (dict(period=0.0), r"^DelayPredictor: period must be > 0 s, got 0.0$"),
    (dict(samples=0), r"^DelayPredictor: samples must be an integer >= 1, got 0$"),
    (dict(samples=True), r"^DelayPredictor: samples must be an integer >= 1, got True$"),
    (dict(initial=[0.0]), r"^DelayPredictor: initial must be 2 finite torques, got \[0.0\]$"),
    (dict(rate_limit=[1.0, 0.0]), r"^DelayPredictor: rate_limit must be 2 rates > 0 N m/s, got \[1.0, 0.0\]$"),
])
def test_predictor_refuses_bad_parameters_in_one_line(two_link, kwargs, message):
    args = dict(period=H, samples=1, initial=[0.0, 0.0]) | kwargs
    with pytest.raises(ValueError, match=message):
        DelayPredictor(two_link, **args)


def _panda(prediction, delay=1, duration=0.3):
    return load_scenario(PANDA, [f"{{arm: {{command_delay: {delay}}}, control: {{delay_prediction: {prediction}}}, "
                                 "sensing: {force: robot_estimate}}"], duration=duration)


def _predicted_and_actual(scenario, controller="ftismc_bsp", samples=300):
    """(the state the controller reads at each t_k, k = 1..samples; the arm's state there)."""
    built = build_diagram(scenario, controller)
    predictor = built.systems["delay_predictor"]
    simulator = start_simulator(scenario, built)
    root = simulator.get_mutable_context()
    plant_context = built.plant.GetMyContextFromRoot(root)
    actual, predicted = [], []
    for k in range(1, samples + 1):
        simulator.AdvanceTo(k * H)  # before the updates at t_k: what the controller reads now
        actual.append(built.plant.GetPositionsAndVelocities(plant_context).copy())
        predicted.append(predictor.GetOutputPort("state_predicted").Eval(predictor.GetMyContextFromRoot(root)).copy())
    return np.array(predicted), np.array(actual), built.plant.num_velocities()


@pytest.mark.parametrize("disturbance, first, bounds", [
    # Measured (locked set): q 0.0047, v 0.0104 of the hold's error over all 300 samples.
    (False, 0, (0.02, 0.05)),
    # eq 35's disturbance is unknown to the model: the robot's estimate of it lags the step at
    # t = 0 (v 0.85 of the hold's in the first 50 ms); from 0.1 s measured q 0.0010, v 0.102.
    (True, 100, (0.005, 0.3)),
])
def test_prediction_on_the_panda_is_where_the_arm_goes(disturbance, first, bounds):
    """Closed loop (Panda, ftismc_bsp, the driver's delay, the robot's external-torque
    estimate): at each t_k the state the controller reads is x(t_k+1) predicted. Against where
    the simulated arm is at t_k+1, its error is a small fraction of the hold's (x(t_k) as is)."""
    scenario = _panda(1)
    scenario.disturbance.enabled = disturbance
    predicted, actual, n = _predicted_and_actual(scenario)
    err_pred = np.abs(predicted[:-1] - actual[1:])[first:]
    err_hold = np.abs(actual[:-1] - actual[1:])[first:]
    for part, bound in zip((slice(0, n), slice(n, 2 * n)), bounds):  # positions, velocities
        assert err_pred[:, part].max() < bound * err_hold[:, part].max()


def test_default_adds_no_predictor_and_the_option_wires_one():
    assert "delay_predictor" not in build_diagram(_panda(0), "ctc").systems
    built = build_diagram(_panda(2, delay=2), "ctc")
    assert {"delay_predictor", "reference_shift"} <= set(built.systems)


def test_prediction_needs_discrete_mode():
    with pytest.raises(ConfigError, match=r"control.delay_prediction.*needs control.mode: discrete"):
        load_scenario(PANDA, ["{control: {mode: continuous, delay_prediction: 1}, arm: {torque_rate_limit: []}}"]).validate()


@pytest.mark.parametrize("lockstep", [True, False])
def test_serve_with_the_prediction_equals_the_in_process_run(lockstep):
    """serve's `Server` (the hardware station's ports from the status) answering sim-robot paced
    as the driver over memq://: with delay_prediction 1 the loop is the in-process run with the
    delay and the prediction, bit for bit, and not the run without the prediction."""
    from pydrake.lcm import DrakeLcm

    from ftismc_drake.runs.robot import LinkConfig, Server, sim_robot
    from ftismc_drake.runs.simulate import simulate

    s = _panda(1, duration=0.03)
    lcm = DrakeLcm("memq://")
    server = Server(s, "ftismc_bsp")
    lcm.Subscribe("PANDA_STATUS", lambda data: lcm.Publish("PANDA_COMMAND", server.answer(data)[2]))
    result = sim_robot(s, LinkConfig("memq://", first_timeout=5.0, timeout=1.0), lcm=lcm, lockstep=lockstep)
    assert result.stopped is None and (result.steps, result.commanded, result.late_commands) == (30, 29, 0)
    reference = simulate(s, "ftismc_bsp").logs
    k = np.searchsorted(reference["t"], np.array(result.t) - 1e-9)
    np.testing.assert_array_equal(np.array(result.q).T, reference["q"][:, k])
    unpredicted = simulate(_panda(0, duration=0.03), "ftismc_bsp").logs["q"][:, k]
    assert np.abs(np.array(result.q).T - unpredicted).max() > 1e-7


def test_serve_after_a_skipped_sample_predicts_with_the_torque_it_sent():
    """A status serve never answered: its sample is stepped on the last status held, and the
    torque computed there is never sent, so the controller's hold goes back to the last torque
    sent; the prediction at the next status takes that one as in flight."""
    from drake import lcmt_panda_command

    from ftismc_drake.runs.robot import Server
    from test_robot import status_message

    s = _panda(1, duration=0.01)
    server = Server(s, "ftismc_bsp")
    q0 = np.asarray(s.arm.q0)

    def status(k):
        msg = status_message(q=q0 + 1e-4 * k, t_us=1000 * k)
        msg.utime = 1_000_000 + 1000 * k
        return msg.encode()

    sent = [lcmt_panda_command.decode(server.answer(status(k))[2]).joint_torque for k in (0, 1, 2)]
    server.answer(status(4))  # sample 3 skipped
    predictor = server.diagram.GetSubsystemByName("delay_predictor")
    commands, _ = predictor._in_flight(predictor.GetMyContextFromRoot(server.context))
    np.testing.assert_array_equal(commands[-1], sent[-1])
    assert np.abs(np.asarray(sent[-1]) - np.asarray(sent[-2])).max() > 0  # distinct commands: a real check


def test_the_step_taken_ahead_is_the_models_step_to_a_thousandth():
    """N = 1: the output uses the model's step taken in the update before, at the state it
    predicted, corrected for the torques by M^-1; against the model's step at the measured state
    (`predict`), over 300 samples of the closed loop. Measured: velocities 1.2e-6 rad/s at most
    against steps of up to 5.7e-3 (2.1e-4 of them), positions 1.2e-9 rad against 1.6e-4."""
    scenario = _panda(1)
    built = build_diagram(scenario, "ftismc_bsp")
    predictor = built.systems["delay_predictor"]
    simulator = start_simulator(scenario, built)
    root = simulator.get_mutable_context()
    gap, step = [], []
    for k in range(1, 301):
        simulator.AdvanceTo(k * H)
        context = predictor.GetMyContextFromRoot(root)
        ahead = predictor.GetOutputPort("state_predicted").Eval(context)
        x = predictor.GetInputPort("plant_state").Eval(context)
        exact = predictor.predict(x, *predictor._in_flight(context), predictor.GetInputPort("torque_external").Eval(context))
        gap.append(np.abs(ahead - exact))
        step.append(np.abs(exact - x))
    gap, step = np.array(gap), np.array(step)
    assert gap[1:].max() > 0  # the step taken ahead is in use (not the exact one)
    for part in (slice(0, 7), slice(7, 14)):
        assert gap[:, part].max() < 1e-3 * step[:, part].max()
