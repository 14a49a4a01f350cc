"""The torque-rate limiter (systems/torque_rate_limiter.py) against libfranka's limitRate worked by
hand, in a Drake diagram with a zero-order hold upstream as the controllers have; and in the
station: where it sits, its tau_{-1}, the scenario field and the summary's counts."""

import numpy as np
import pinocchio as pin
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import TrajectorySource, ZeroOrderHold
from pydrake.trajectories import PiecewisePolynomial

from ftismc_drake.arms.models import model_path
from ftismc_drake.runs.simulate import simulate
from ftismc_drake.station.diagram import build_diagram
from ftismc_drake.station.scenario import load_scenario
from ftismc_drake.systems.torque_rate_limiter import TorqueRateLimiter
from ftismc_drake.util.validation import ConfigError

T = 1e-3
RATE = 1000.0  # N m/s: libfranka's kMaxTorqueRate, so r T = 1 N m per sample

# Commands u_k for two joints, tau_{-1} = (0, 5), and libfranka's limitRate worked by hand with
# r T = 1 N m: tau_k = tau_{k-1} + clamp(u_k - tau_{k-1}, -1, 1).
INITIAL = (0.0, 5.0)
COMMANDS = [(0.5, 5.0),         # first sample, within 1 N m of tau_{-1}: passes
            (3.0, 3.0),         # +2.5 and -2 asked: both limited to 1 N m
            (2.5, 3.5),         # joint 1 asks exactly 1 N m (the boundary): passes; joint 2 -0.5
            (3.5000001, 3.5),   # joint 1 asks 1.0000001 N m, just beyond: limited to 3.5
            (-10.0, 3.5)]       # -13.5 asked: limited to -1
EXPECTED = [(0.5, 5.0), (1.5, 4.0), (2.5, 3.5), (3.5, 3.5), (2.5, 3.5)]
# |u_k - tau_{k-1}| / (r T) per sample, by hand from the two lists above.
RATIOS = [(0.5, 0.0), (2.5, 2.0), (1.0, 0.5), (1.0000001, 0.0), (13.5, 0.0)]


def limiter_outputs(commands, initial, rate=RATE):
    """The limiter's output in the middle of each sample, the held commands coming from a
    zero-order hold at T (as the controllers' outputs do), and its statistics at the end."""
    builder = DiagramBuilder()
    times = T * np.arange(len(commands) + 1)
    values = np.column_stack([*commands, commands[-1]])
    source = builder.AddSystem(TrajectorySource(PiecewisePolynomial.ZeroOrderHold(times, values)))
    hold = builder.AddSystem(ZeroOrderHold(T, len(initial)))
    limiter = builder.AddSystem(TorqueRateLimiter(np.full(len(initial), rate), T, initial))
    builder.Connect(source.get_output_port(), hold.get_input_port())
    builder.Connect(hold.get_output_port(), limiter.get_input_port())
    diagram = builder.Build()
    simulator = Simulator(diagram)
    out = []
    for k in range(len(commands)):
        simulator.AdvanceTo((k + 0.5) * T)
        ctx = limiter.GetMyContextFromRoot(simulator.get_context())
        out.append(tuple(limiter.get_output_port().Eval(ctx)))
    return out, limiter.statistics(limiter.GetMyContextFromRoot(simulator.get_context()))


def test_rate_step_is_one_newton_metre_per_sample_exactly():
    assert RATE * T == 1.0  # so the boundary sample below is exactly on it


def test_limiter_matches_limitrate_worked_by_hand_on_both_sides_of_the_boundary():
    out, stats = limiter_outputs(COMMANDS, INITIAL)
    assert out == EXPECTED  # bit for bit: clamping adds or passes, nothing else
    # Samples 0..3 have ended at t = 4.5 T (the fifth is in progress).
    assert stats.samples == 4
    ratios = np.array(RATIOS[:4])
    assert stats.peak_ratio == pytest.approx(tuple(ratios.max(axis=0)), rel=1e-12)
    assert stats.limited_fraction == (2 / 4, 1 / 4)  # joint 1: samples 1, 3; joint 2: sample 1


def test_limit_rate_is_numpys_clip_to_the_last_bit():
    """`limit_rate` computes min(max(.)) for speed: the same doubles as np.clip, on random
    commands, exactly on either bound, at +-inf and with an infinite step (an unlimited joint)."""
    from ftismc_drake.systems.torque_rate_limiter import limit_rate

    rng = np.random.default_rng(7)
    last, step = rng.normal(0.0, 50.0, (1000, 7)), rng.uniform(0.0, 2.0, (1000, 7))
    command = last + rng.normal(0.0, 2.0, (1000, 7))
    command[::3] = (last + step)[::3]  # on the upper bound
    command[1::3] = (last - step)[1::3]  # on the lower bound
    command[5, 2], command[6, 3], step[7, 1] = np.inf, -np.inf, np.inf
    for u, a, r in zip(command, last, step):
        expected = np.clip(u, a - r, a + r)
        assert limit_rate(u, a, r).tobytes() == expected.tobytes()


def test_a_command_within_the_limit_passes_in_the_same_sample_without_delay():
    commands = [(0.3 * k, 5.0 - 0.2 * k) for k in range(6)]
    out, stats = limiter_outputs(commands, (0.0, 5.0))
    assert out == commands and stats.limited_fraction == (0.0, 0.0)


def test_the_first_sample_is_limited_against_the_initial_torque():
    """tau_{-1} is the `initial` torque (the station passes gravity at q0), not the hold's zero."""
    out, _ = limiter_outputs([(10.0, -10.0), (10.0, -10.0)], (2.0, 0.0))
    assert out == [(3.0, -1.0), (4.0, -2.0)]


def test_an_infinite_rate_on_one_joint_leaves_it_alone():
    builder_out, stats = limiter_outputs(COMMANDS, INITIAL, rate=np.inf)
    assert builder_out == COMMANDS and stats.peak_ratio == (0.0, 0.0)


@pytest.mark.parametrize("args, match", [
    (([0.0, 1.0], T, [0, 0]), "rate_limit must be > 0"),
    (([1.0, 1.0], 0.0, [0, 0]), "period must be > 0"),
    (([1.0, 1.0], T, [0]), "initial must be 2 finite"),
    (([1.0, 1.0], T, [0, np.nan]), "initial must be 2 finite"),
])
def test_bad_parameters_are_one_line_errors(args, match):
    with pytest.raises(ValueError, match=f"^TorqueRateLimiter: {match}"):
        TorqueRateLimiter(*args)


# ---- in the station ---------------------------------------------------------------------------


def test_panda_yaml_limits_the_torque_rate_as_libfranka_and_the_paper_arm_does_not():
    panda, paper = load_scenario("panda.yaml"), load_scenario()
    assert panda.arm.torque_rate_limit == [1000.0]
    assert paper.arm.torque_rate_limit == [] and load_scenario("ur5.yaml").arm.torque_rate_limit == []
    assert "torque_rate_limiter" not in build_diagram(paper, "ctc").systems


def test_initial_torque_is_gravity_at_q0_as_pinocchio_computes_it():
    s = load_scenario("panda.yaml")
    built = build_diagram(s, "ctc")
    limiter = built.systems["torque_rate_limiter"]
    ctx = limiter.CreateDefaultContext()
    hold = ctx.get_discrete_state_vector().CopyToVector()[:7]
    model = pin.buildModelFromUrdf(str(model_path(s.arm.model)))  # the fingers: locked at zero
    joints = [f"panda_joint{i}" for i in range(1, 8)]
    reduced = pin.buildReducedModel(model, [model.getJointId(n) for n in model.names[1:] if n not in joints],
                                    pin.neutral(model))
    q = pin.neutral(reduced)
    order = [reduced.joints[reduced.getJointId(n)].idx_q for n in joints]
    q[order] = s.arm.q0
    g = pin.computeGeneralizedGravity(reduced, reduced.createData(), q)
    assert hold == pytest.approx(g[order], abs=1e-10)


def test_continuous_mode_refuses_a_rate_limit_by_name():
    with pytest.raises(ConfigError, match="^arm.torque_rate_limit: needs control.mode: discrete"):
        load_scenario("panda.yaml", "control: {mode: continuous}")
    load_scenario("panda.yaml", ["control: {mode: continuous}", "arm: {torque_rate_limit: []}"])


def test_wrong_number_of_rates_names_the_field():
    s = load_scenario("panda.yaml", "arm: {torque_rate_limit: [1000, 1000]}")
    with pytest.raises(ConfigError, match="^arm.torque_rate_limit: must have 1 or 7 entries"):
        build_diagram(s, "ctc")


@pytest.mark.parametrize("controller, overrides, duration", [
    ("ftismc_bsp", (), 0.3),
    # Sign switching asks for tens of N m per sample: limited nearly every sample, and the
    # run stops by reflex at about 0.1 s (docs/arms.md); the first 0.06 s.
    ("ismc_bsp", ("gains: {switching: {kind: sign}}",), 0.06),
])
def test_a_panda_run_steps_at_most_r_t_per_sample_and_passes_the_rest_bit_for_bit(controller, overrides, duration):
    """On the Panda, the logged tau (the plant's applied torque; log sample k holds controller
    sample k-1) changes by at most 1 N m a sample, equals the command wherever the limiter let
    it pass, and the summary's counts are those of the log."""
    s = load_scenario("panda.yaml", overrides, duration=duration)
    result = simulate(s, controller)
    assert result.summary["status"] == "ok"
    tau, cmd, summary = result.logs["tau"][:, 1:], result.logs["tau_cmd"][:, 1:], result.summary
    limiter = build_diagram(s, controller).systems["torque_rate_limiter"]
    initial = limiter.CreateDefaultContext().get_discrete_state_vector().CopyToVector()[:7]
    previous = np.column_stack([initial, tau[:, :-1]])  # tau_{k-1} of every sample k
    ratio = np.abs(cmd - previous) / 1.0
    assert np.max(np.abs(tau - previous)) <= 1.0 + 1e-12
    assert np.array_equal(tau[ratio <= 1.0], cmd[ratio <= 1.0])
    assert summary["torque_rate_limit"] == [1000.0] * 7
    # Every controller sample but the one in progress at the end was counted.
    assert summary["rate_limiter_samples"] == tau.shape[1] - 1
    counted = ratio[:, :-1]
    assert summary["rate_limited_fraction"] == pytest.approx(list(np.mean(counted > 1.0, axis=1)), abs=1e-12)
    assert summary["peak_torque_rate_ratio"] == pytest.approx(list(np.max(counted, axis=1)), rel=1e-9)
    # Measured: the start asks joints 2 and 4 for 1.13 and 1.34 N m in one sample; so it is limited.
    assert max(summary["rate_limited_fraction"]) > 0.0


def test_a_limit_that_never_binds_leaves_the_run_bit_identical():
    """A limiter whose limit no command reaches (1e9 N m/s) changes nothing, not even the
    integrator's steps: its updates fall at the controller's hold times to the bit."""
    s = load_scenario("panda.yaml", duration=0.2)
    loose = simulate(load_scenario("panda.yaml", "arm: {torque_rate_limit: [1.0e9]}", duration=0.2), "ftismc_bsp")
    none = simulate(load_scenario("panda.yaml", "arm: {torque_rate_limit: []}", duration=0.2), "ftismc_bsp")
    assert loose.summary["rate_limited_fraction"] == [0.0] * 7 and s.arm.torque_rate_limit == [1000.0]
    assert loose.summary["steps"] == none.summary["steps"]
    assert set(loose.logs) == set(none.logs)
    for key in none.logs:
        np.testing.assert_array_equal(loose.logs[key], none.logs[key], err_msg=key)
