"""The one-sample command delay of drake-franka-driver (systems/command_delay.py,
arm.command_delay) and sim-robot paced as that driver (runs/robot.py; docs/robot.md)."""

import numpy as np
import pytest
from pydrake.lcm import DrakeLcm
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import Sine, ZeroOrderHold

from ftismc_drake.runs.robot import LinkConfig, Server, sim_robot
from ftismc_drake.runs.simulate import simulate
from ftismc_drake.station.scenario import load_scenario
from ftismc_drake.systems.command_delay import CommandDelay, ReplayedCommandDelay
from ftismc_drake.util.validation import ConfigError

H = 1e-3


def _held_then_delayed(initial, samples=1, late_fraction=0.0, seed=0):
    """A sine through a zero-order hold at H (as a controller's output), then the delay; both
    outputs sampled at the middle of each period (t = (k + 1/2) H)."""
    return _held_then(CommandDelay(2, H, initial, samples, late_fraction, seed))


def _held_then(delay_system, ticks=6):
    builder = DiagramBuilder()
    source = builder.AddSystem(Sine(np.array([1.0, 2.0]), np.array([50.0, 30.0]), np.array([0.3, 1.1])))
    hold = builder.AddSystem(ZeroOrderHold(H, 2))
    delay = builder.AddSystem(delay_system)
    builder.Connect(source.get_output_port(0), hold.get_input_port())
    builder.Connect(hold.get_output_port(), delay.get_input_port())
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    held, delayed = [], []
    for k in range(ticks):
        simulator.AdvanceTo((k + 0.5) * H)
        held.append(hold.get_output_port().Eval(hold.GetMyContextFromRoot(context)).copy())
        delayed.append(delay.get_output_port().Eval(delay.GetMyContextFromRoot(context)).copy())
    return np.array(held), np.array(delayed)


def test_command_delay_applies_the_command_of_the_sample_before_and_initial_first():
    held, delayed = _held_then_delayed([7.0, -3.0])
    # The hold outputs u(k H) over period k (hand-worked: amplitude sin(w k H + phase)).
    k = np.arange(6)[:, None]
    np.testing.assert_allclose(held, np.array([1.0, 2.0]) * np.sin(np.array([50.0, 30.0]) * k * H + np.array([0.3, 1.1])),
                               rtol=1e-14)
    # The delay: `initial` over period 0, then period k applies what the hold output over k - 1.
    np.testing.assert_array_equal(delayed[0], [7.0, -3.0])
    np.testing.assert_array_equal(delayed[1:], held[:-1])


def test_command_delay_with_late_answers_keeps_the_last_command_on_a_late_tick():
    """late_fraction 0.5, seed 5: the ticks whose draw (numpy's generator seeded [5, k]) is
    below 0.5 keep what the tick before applied; the others apply the hold's value of the
    period before, so a late command is skipped, never applied a tick after."""
    held, delayed = _held_then_delayed([7.0, -3.0], late_fraction=0.5, seed=5)
    late = [np.random.default_rng([5, k]).random() < 0.5 for k in range(1, 6)]
    assert any(late) and not all(late)  # both sides of the draw in these five ticks
    expected = [np.array([7.0, -3.0])]
    for k in range(1, 6):
        expected.append(expected[-1] if late[k - 1] else held[k - 1])
    np.testing.assert_array_equal(delayed, np.array(expected))


def test_command_delay_of_three_samples_holds_initial_three_periods_then_shifts():
    held, delayed = _held_then_delayed([7.0, -3.0], samples=3)
    np.testing.assert_array_equal(delayed[:3], [[7.0, -3.0]] * 3)
    np.testing.assert_array_equal(delayed[3:], held[:-3])


def test_replayed_delay_applies_the_newest_answer_that_has_arrived():
    """Ages (ms) 0.5, 1.5, 0.2, never, 2.5, NaN: tick k applies the newest c_j (j <= k-1) whose
    answer waited at most k - j ticks (floor(a_j / h) + 1), else what it applied before.
    By hand: tick 0 initial; 1: c0; 2: c1 not yet (2 ticks), keep c0; 3: c2 (c1 is never applied,
    c2 is newer); 4: c3 never comes, keep c2; 5: c4 not yet (3 ticks), keep c2; 6: c5 (NaN: in
    time); 7: c6 (beyond the ages: in time); 8: c7."""
    ages = [0.5e-3, 1.5e-3, 0.2e-3, np.inf, 2.5e-3, np.nan]
    held, delayed = _held_then(ReplayedCommandDelay(2, H, [7.0, -3.0], ages), ticks=9)
    c = held  # the hold outputs c_k over period k
    expected = [np.array([7.0, -3.0]), c[0], c[0], c[2], c[2], c[2], c[5], c[6], c[7]]
    np.testing.assert_array_equal(delayed, np.array(expected))


def test_replayed_delay_with_every_answer_in_time_is_the_one_sample_delay():
    _, one = _held_then_delayed([7.0, -3.0])
    _, replayed = _held_then(ReplayedCommandDelay(2, H, [7.0, -3.0], [0.9e-3] * 3 + [np.nan]))
    np.testing.assert_array_equal(replayed, one)


def test_replayed_delay_never_applies_a_command_older_than_its_window():
    # c0 answers after 3 ticks, c1 and c2 never: with a window of 2 samples tick 3 no longer
    # holds c0 (j = 0 < 3 - 2) and keeps the initial torque; with 4 it applies c0 at tick 3.
    ages = [2.5e-3, np.inf, np.inf, np.inf, np.inf]
    held, short = _held_then(ReplayedCommandDelay(2, H, [7.0, -3.0], ages, window=2), ticks=5)
    _, long = _held_then(ReplayedCommandDelay(2, H, [7.0, -3.0], ages, window=4), ticks=5)
    np.testing.assert_array_equal(short, [[7.0, -3.0]] * 5)
    np.testing.assert_array_equal(long[3:], [held[0], held[0]])


def _command_ages_script():
    import importlib.util
    spec = importlib.util.spec_from_file_location("command_ages", "scripts/command_ages.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_replayed_ages_come_from_serve_npz_per_sample(tmp_path):
    module = _command_ages_script()
    # two idle cycles at t = 0 (the last is the run's first sample), sample 2 never answered
    ages = module.sample_ages(np.array([0.0, 0.0, 0.001, 0.003]), np.array([9.0, 0.1, 0.2, 0.3]) * 1e-3, H)
    np.testing.assert_array_equal(ages, np.array([0.1e-3, 0.2e-3, np.inf, 0.3e-3]))
    # sim-robot's lags: tick 0 the hold; 1: c0; 2: c0 again (lag 2); 3: c2 (c1 never); 4: c3
    lags = [-1, 1, 2, 1, 1]
    ages = module.ages_from_lags(lags, H)
    np.testing.assert_allclose(ages[:4], [0.5e-3, np.inf, 0.5e-3, 0.5e-3])
    held, delayed = _held_then(ReplayedCommandDelay(2, H, [7.0, -3.0], ages), ticks=5)
    np.testing.assert_array_equal(delayed, [[7.0, -3.0], held[0], held[0], held[2], held[3]])
    with pytest.raises(SystemExit, match="older status after a newer one"):
        module.ages_from_lags([-1, 1, 1, 3], H)


def test_scenario_command_ages_needs_the_driver_delay_and_a_file(tmp_path):
    path = tmp_path / "ages.txt"
    path.write_text("0.0005\ninf\n")
    with pytest.raises(ConfigError, match=r"^arm.command_ages: needs arm.command_delay: 1"):
        panda(0.1, 0, [f"arm: {{command_ages: {path}}}"]).validate()
    with pytest.raises(ConfigError, match=r"^arm.command_ages: no file /no/such.npy$"):
        panda(0.1, 1, ["arm: {command_ages: /no/such.npy}"]).validate()
    logs = simulate(panda(0.005, 1, [f"arm: {{command_ages: {path}}}"]), "ctc").logs
    tau, cmd = logs["tau"], logs["tau_cmd"]
    # The log holds period k's torque at t_k+1 and c_k at t_k+1. c_1 never comes: period 1
    # applies c_0, period 2 still c_0, period 3 c_2.
    np.testing.assert_array_equal(tau[:, 2], cmd[:, 1])
    np.testing.assert_array_equal(tau[:, 3], cmd[:, 1])
    np.testing.assert_array_equal(tau[:, 4], cmd[:, 3])
    with pytest.raises(ConfigError, match=r"^arm.command_ages: sim-robot's late answers are the link's own"):
        sim_robot(panda(0.01, 1, [f"arm: {{command_ages: {path}}}"]), LinkConfig("memq://"))


@pytest.mark.parametrize("args, message", [
    ((2, 0.0, [0.0, 0.0]), r"^CommandDelay: period must be > 0 s, got 0.0$"),
    ((2, H, [0.0]), r"^CommandDelay: initial must be 2 finite torques, got \[0.0\]$"),
    ((2, H, [0.0, np.nan]), r"^CommandDelay: initial must be 2 finite torques"),
    ((2, H, [0.0, 0.0], 0), r"^CommandDelay: samples must be an integer >= 1, got 0$"),
    ((2, H, [0.0, 0.0], 1.5), r"^CommandDelay: samples must be an integer >= 1, got 1.5$"),
    ((2, H, [0.0, 0.0], 1, 1.0), r"^CommandDelay: late_fraction must be in \[0, 1\), with samples 1, got 1.0$"),
    ((2, H, [0.0, 0.0], 2, 0.1), r"^CommandDelay: late_fraction must be in \[0, 1\), with samples 1, got 0.1$"),
    ((2, H, [0.0, 0.0], 1, 0.1, -1), r"^CommandDelay: seed must be an integer >= 0, got -1$"),
])
def test_command_delay_refuses_bad_parameters_in_one_line(args, message):
    with pytest.raises(ValueError, match=message):
        CommandDelay(*args)


def panda(duration, delay, extra=()):
    return load_scenario("panda.yaml", ["sensing: {force: robot_estimate}", f"arm: {{command_delay: {delay}}}", *extra],
                         duration=duration)


def test_station_with_the_delay_applies_each_command_one_sample_late():
    """The log holds each period's values at its end: tau (applied) at t_k+1 against the
    controller's tau_cmd at t_k; without the delay they are the same period's. ctc at rest
    stays inside the rate limit, so the limiter passes every command unchanged."""
    for delay in (0, 1):
        logs = simulate(panda(0.02, delay), "ctc").logs
        tau, cmd = logs["tau"], logs["tau_cmd"]
        if delay:
            np.testing.assert_array_equal(tau[:, 2:], cmd[:, 1:-1])
            np.testing.assert_array_equal(tau[:, 1], tau[:, 0])  # the first period: the gravity hold
        else:
            np.testing.assert_array_equal(tau[:, 1:], cmd[:, 1:])
        assert np.abs(cmd[:, 2]).max() > 1.0  # a real command, not zeros passing through


def test_sim_robot_refuses_a_delay_the_driver_does_not_have():
    from ftismc_drake.runs.robot import SimRobot

    with pytest.raises(ConfigError, match=r"^arm.command_delay: sim-robot is paced as drake-franka-driver \(1\) or an ideal link \(0\), got 2"):
        SimRobot(panda(0.1, 2))


def test_sim_robot_refuses_simulated_late_answers():
    from ftismc_drake.runs.robot import SimRobot

    with pytest.raises(ConfigError, match=r"^arm.late_command_fraction: sim-robot's late answers are the link's own"):
        SimRobot(panda(0.1, 1, ["arm: {late_command_fraction: 0.1}"]))


def test_command_delay_is_refused_on_a_continuous_controller():
    with pytest.raises(ConfigError, match=r"^arm.command_delay: needs control.mode: discrete"):
        panda(0.1, 1, ["arm: {torque_rate_limit: []}", "control: {mode: continuous}"])


def _answered_in_callback(delay, lockstep, duration=0.03, controller="ctc"):
    """sim_robot over memq://, each status answered inside LCM's callback by serve's `Server`
    (so the answer exists before the robot's next LCM call returns: the fastest controller)."""
    s = panda(duration, delay)
    lcm = DrakeLcm("memq://")
    server = Server(s, controller)

    def on_status(data):
        _, _, command = server.answer(data)
        lcm.Publish("PANDA_COMMAND", command)

    lcm.Subscribe("PANDA_STATUS", on_status)
    result = sim_robot(s, LinkConfig("memq://", first_timeout=5.0, timeout=1.0), lcm=lcm, lockstep=lockstep)
    reference = simulate(s, controller)
    k = np.searchsorted(reference.logs["t"], np.array(result.t) - 1e-9)
    return result, reference, k


@pytest.mark.parametrize("lockstep", [True, False])
def test_sim_robot_as_the_driver_equals_the_in_process_run_with_the_delay(lockstep):
    """arm.command_delay 1: each tick applies the answer to the status before. Even when that
    answer comes back within the same LCM call as the status (real time: the drain right
    after publishing), it waits for the next tick; so the two-process loop is the in-process
    run with CommandDelay, bit for bit, and every tick but the first (the gravity hold) has
    its answer in time."""
    result, reference, k = _answered_in_callback(1, lockstep)
    assert result.stopped is None and result.steps == 30
    assert (result.commanded, result.late_commands, result.held) == (29, 0, 0)
    assert result.lag == [-1] + [1] * 29  # the gravity hold, then each answer to the status before
    np.testing.assert_array_equal(np.array(result.t), reference.logs["t"][k])
    np.testing.assert_array_equal(np.array(result.q).T, reference.logs["q"][:, k])
    # Not the run without the delay: the delay is in the loop.
    undelayed = simulate(panda(0.03, 0), "ctc").logs["q"][:, k]
    assert np.abs(np.array(result.q).T - undelayed).max() > 1e-7


def test_sim_robot_with_the_ideal_link_equals_the_in_process_run_without_it():
    result, reference, k = _answered_in_callback(0, True)
    assert (result.steps, result.commanded, result.late_commands) == (30, 30, 0)
    assert result.lag == [0] * 30
    np.testing.assert_array_equal(np.array(result.q).T, reference.logs["q"][:, k])


def test_robot_commands_default_to_the_drivers_delay_and_take_an_override():
    from ftismc_drake.cli import _parser as build_parser
    from ftismc_drake.cli.common import robot_scenario

    parser = build_parser()
    assert robot_scenario(parser.parse_args(["sim-robot"])).arm.command_delay == 1
    assert robot_scenario(parser.parse_args(["serve", "--controller", "ctc", "--set", "{arm: {command_delay: 0}}"])).arm.command_delay == 0
    assert load_scenario("panda.yaml", []).arm.command_delay == 0  # the scenario's own default: no delay


def test_serve_counts_the_samples_it_skipped():
    from ftismc_drake.runs.robot import skipped_samples
    # idle statuses at t = 0 repeat sample 0; samples 3, 4 and 6 have no answer
    assert skipped_samples(np.array([0.0, 0.0, 1e-3, 2e-3, 5e-3, 7e-3]), H) == 3
    assert skipped_samples(np.array([0.0, 1e-3, 2e-3]), H) == 0
    assert skipped_samples(np.zeros(0), H) == 0


def test_panda_robot_is_panda_with_the_robot_link_and_the_wider_band():
    """panda_robot.yaml (the robot commands' default) is panda.yaml with exactly three fields
    changed, so the two files cannot drift apart; the robot commands start from it."""
    from ftismc_drake.cli import _parser as build_parser
    from ftismc_drake.cli.common import robot_scenario
    from ftismc_drake.station.scenario import dump_scenario

    robot = load_scenario("panda_robot.yaml")
    panda_with_link = load_scenario("panda.yaml", ["{sensing: {force: robot_estimate}, arm: {command_delay: 1}, "
                                                   "gains: {bsp: {singularity_band: 1.0e-3}}}"])
    assert dump_scenario(robot).replace("name: panda_robot", "name: panda") == dump_scenario(panda_with_link)
    served = robot_scenario(build_parser().parse_args(["serve", "--controller", "ftismc_bsp"]))
    assert (served.name, served.gains.bsp.singularity_band) == ("panda_robot", 1e-3)


def test_the_wider_backstepping_band_rides_out_three_samples_of_delay():
    """ftismc_bsp, three samples of delay (a missed deadline on top of the driver's sample, twice):
    with panda.yaml's band (1e-5 m) the backstepping's slope near s1 = 0 drives a torque
    oscillation at the rate limit and the wrist's velocity reflex stops the run (at 0.262 s,
    the same to the millisecond for q0 offsets of up to 3e-12 rad, docs/robot.md); with
    panda_robot.yaml's 1e-3 m nothing is rate-limited and the joints stay below 0.09 of their
    limits (0.0898 for the same offsets)."""
    limits = np.array([2.175] * 4 + [2.61] * 3)
    for band, status in ((1e-5, "reflex"), (1e-3, "ok")):
        run = simulate(load_scenario("panda_robot.yaml", ["arm: {command_delay: 3}", f"gains: {{bsp: {{singularity_band: {band}}}}}"],
                                     duration=0.6), "ftismc_bsp")
        tau, v = run.logs["tau"], run.logs["v"]
        rate_limited = (np.abs(np.diff(tau, axis=1)) > 0.999).mean(axis=1).max()  # 1000 N m/s: 1 N m a sample
        assert run.summary["status"] == status
        if status == "reflex":
            assert run.logs["t"][-1] < 0.4 and rate_limited > 0.5 and (np.abs(v).max(axis=1) / limits).max() > 1.0
        else:
            assert run.logs["t"][-1] == pytest.approx(0.6) and rate_limited == 0.0 and (np.abs(v).max(axis=1) / limits).max() < 0.2


def test_sim_robot_after_a_missing_answer_applies_the_newest_command_received(tmp_path):
    """Every status answered inside LCM's callback (each answer kept for the next tick) except
    sample 10's: tick 11 applies the newest command received, the answer to sample 9 (lag 2),
    as drake-franka-driver would, and tick 12 the answer to sample 11 again in time. (Before
    the fix it applied the first command, lag 11: kept answers never became the newest.) The
    in-process replay of those lags equals the run bit for bit."""
    s = panda(0.03, 1)
    lcm = DrakeLcm("memq://")
    server = Server(s, "ctc")

    def on_status(data):
        status, _, command = server.answer(data)
        if round(status.robot_utime / 1000) != 10:
            lcm.Publish("PANDA_COMMAND", command)

    lcm.Subscribe("PANDA_STATUS", on_status)
    result = sim_robot(s, LinkConfig("memq://", first_timeout=5.0, timeout=1.0), lcm=lcm)
    assert result.lag == [-1] + [1] * 10 + [2] + [1] * 18
    assert (result.commanded, result.late_commands) == (28, 1)
    np.save(ages := tmp_path / "ages.npy", _command_ages_script().ages_from_lags(np.array(result.lag), H))
    replay = simulate(panda(0.03, 1, [f"arm: {{command_ages: '{ages}'}}"]), "ctc").logs
    k = np.searchsorted(replay["t"], np.array(result.t) - 1e-9)
    np.testing.assert_array_equal(np.array(result.q).T, replay["q"][:, k])
