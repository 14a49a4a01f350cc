"""lag_damping.estimate_drift: the hand's stiffness as the slope of a regression with an intercept.

Pinned against numpy's weighted least squares and a closed form where the slope through zero is
off by a known factor; the closed-loop cells it certifies are in docs/stability.md (seventh
session).
"""

import math

import numpy as np
import pytest
from helpers import run_map_cell
from pydrake.systems.analysis import Simulator

from ftismc_drake.runs.simulate import SimulationResult
from ftismc_drake.studies.stability import Cell
from ftismc_drake.systems.stabilizers.lag_damping import LagDamping, LagDampingParams, stiffness_step

H = 1e-3


def run_ur5_cell(duration: float, options: str) -> SimulationResult:
    """The UR5 map cell (ismc_bsp, observer, K_h = 10000 N/m, (k_m, k_b) = (5, 20)) with the gate
    map's stabilized settings and lag_damping `options` (YAML mapping entries)."""
    settings = ("{control: {admittance_anti_windup: true}, admittance: {lag_damping: "
                "{need_damping_ratio: 1.0, model_gate: true, %s}}}" % options)
    return run_map_cell("ur5.yaml", Cell("ismc_bsp", 10000.0, 5.0, 20.0, "observer", "lag_damping"), settings, duration)


def run_estimate(increments: np.ndarray, velocities: np.ndarray, params: LagDampingParams, drift: bool) -> float:
    num = den = 0.0
    d = velocities.shape[1]
    sums = np.zeros(1 + 2 * d) if drift else None
    k = 0.0
    for df, v in zip(increments, velocities):
        num, den, k = stiffness_step(num, den, df, np.zeros(d), v, H, params, sums)
    return k


def test_drift_estimate_is_numpys_weighted_least_squares_with_an_intercept_per_axis():
    # df_ik = -K h v_ik + c_i + noise over 60 samples of two axes, weights lambda^(n-1-k):
    # the unknowns [K, c_1, c_2] from np.linalg.lstsq on the square-root-weighted rows.
    rng = np.random.default_rng(7)
    params = LagDampingParams(forgetting_time=0.05, min_speed=1e-6, drift_min_speed=1e-6)
    n, d = 60, 2
    v = rng.normal(0.0, 0.3, (n, d)) + np.array([0.2, -0.1])
    df = -2500.0 * H * v + np.array([0.04, -0.02]) + rng.normal(0.0, 0.05, (n, d))
    keep = math.exp(-H / 0.05)
    w = np.sqrt(keep ** np.arange(n - 1, -1, -1))
    rows, rhs = [], []
    for k in range(n):
        for i in range(d):
            rows.append(w[k] * np.array([-H * v[k, i], float(i == 0), float(i == 1)]))
            rhs.append(w[k] * df[k, i])
    solution = np.linalg.lstsq(np.array(rows), np.array(rhs), rcond=None)[0]
    assert solution[0] > 0  # the noise leaves K positive, so max(0, .) does not clip it
    assert run_estimate(df, v, params, drift=True) == pytest.approx(solution[0], rel=1e-10)
    # the slope through zero is numpy's without the intercept columns
    through_zero = np.linalg.lstsq(np.array(rows)[:, :1], np.array(rhs), rcond=None)[0][0]
    assert run_estimate(df, v, params, drift=False) == pytest.approx(through_zero, rel=1e-10)


def test_a_goal_moving_with_the_arm_hides_the_spring_through_zero_and_not_with_the_intercept():
    # The hand's goal moves at u while the arm oscillates about it, v = u + A sin(w t):
    # f = K (x_goal - x) has increments K u h - K h v. Through zero, N / D = K (1 - u <v> / <v^2>)
    # -> K (A^2 / 2) / (u^2 + A^2 / 2) = K / 3 for u = A (whole periods, no forgetting to speak
    # of); with the intercept c = K u h the slope is K.
    k_h, u, a, w = 4000.0, 0.2, 0.2, 2 * math.pi * 10.0
    params = LagDampingParams(forgetting_time=1e6, min_speed=1e-6, drift_min_speed=1e-6)  # lambda = 1 - 1e-9: plain sums
    t = np.arange(1000) * H  # ten periods
    v = (u + a * np.sin(w * t))[:, None]
    df = k_h * u * H - k_h * H * v
    assert run_estimate(df, v, params, drift=True) == pytest.approx(k_h, rel=1e-6)
    closed = k_h * (a ** 2 / 2) / (u ** 2 + a ** 2 / 2)
    assert closed == pytest.approx(k_h / 3)
    assert run_estimate(df, v, params, drift=False) == pytest.approx(closed, rel=1e-3)


def test_drift_estimate_floors_the_centred_denominator_and_clips_at_zero():
    # One sample: the centred D is h v^2 - h v^2 / 1 = 0, so the floor T_f v_min^2 holds it and
    # the centred N, -df v + df v / 1 = 0, gives 0, whatever the increment.
    params = LagDampingParams(forgetting_time=0.05, min_speed=0.01)
    sums = np.zeros(3)
    num, den, k = stiffness_step(0.0, 0.0, np.array([-5.0]), np.zeros(1), np.array([0.3]), H, params, sums)
    assert k == 0.0 and np.allclose(sums, [1.0, -5.0, 0.3])
    assert (num, den) == pytest.approx((1.5, H * 0.09))  # N and D are the through-zero sums still
    # A force that rises with the motion after a steady start is a negative slope: clipped to 0.
    sums = np.zeros(3)
    n = d_ = 0.0
    for df, v in ((0.0, 0.1), (0.0, 0.1), (1.0, 0.2)):
        n, d_, k = stiffness_step(n, d_, np.array([df]), np.zeros(1), np.array([v]), H, params, sums)
    assert k == 0.0


def test_lag_damping_system_with_drift_follows_stiffness_step_and_adds_its_sums_to_the_state():
    d, lag = 2, 0.02
    params = LagDampingParams(estimate_drift=True, min_speed=1e-4)
    plain = LagDamping(d, H, lag, LagDampingParams(min_speed=1e-4))
    system = LagDamping(d, H, lag, params)
    assert system.num_discrete_state_groups() == 1
    context = system.CreateDefaultContext()
    assert context.get_discrete_state(0).size() == plain.CreateDefaultContext().get_discrete_state(0).size() + 1 + 2 * d
    simulator = Simulator(system, context)
    rng = np.random.default_rng(3)
    num = den = 0.0
    sums, previous = np.zeros(1 + 2 * d), np.zeros(d)
    for k in range(6):
        f, v = rng.normal(0.0, 2.0, d), rng.normal(0.0, 0.2, d)
        system.GetInputPort("force").FixValue(simulator.get_mutable_context(), f)
        system.GetInputPort("velocity").FixValue(simulator.get_mutable_context(), v)
        simulator.AdvanceTo((k + 0.5) * H)
        num, den, expected = stiffness_step(num, den, f, previous, v, H, params, sums)
        previous = f
        assert system.GetOutputPort("stiffness").Eval(simulator.get_context())[0] == pytest.approx(expected, rel=1e-12)
        assert system.GetOutputPort("damping").Eval(simulator.get_context())[0] == pytest.approx(
            min(params.max_damping, 2.0 * lag * expected), rel=1e-12)


def test_ur5_light_admittance_under_a_stiff_grip_gives_energy_back_through_zero_and_not_with_the_intercept():
    """The UR5 map cell that lag_damping could not certify (ismc_bsp, observer, K_h = 10000 N/m,
    (k_m, k_b) = (5, 20), the map's settings): through zero the estimate is 0 until 0.64 s while the
    grip ramps in, the lag term comes after the first swing and the port gives back 0.112 J; with
    the intercept it holds (margin 0 J). K_hat passes 1000 N/m (the coupled model's boundary
    there, about) at 0.653 s through zero and at 0.635 s with the intercept. Both margins are the same to 6 digits for q0 offsets of
    up to 3e-12 rad (docs/stability.md, seventh session), against the certificate's 0.01 J."""
    margins = {}
    for drift in ("false", "true"):
        run = run_ur5_cell(2.5, f"estimate_drift: {drift}")
        certificate = run.summary["certificate"]
        assert certificate["verdict"] != "unstable"
        t, k_hat = run.logs["t"], run.logs["lag_stiffness"][0]
        margins[drift] = (certificate["passivity_margin_J"], certificate["holds"], t[np.argmax(k_hat > 1000.0)])
    assert margins["false"][0] < -0.05 and not margins["false"][1] and margins["false"][2] > 0.645
    assert margins["true"][0] >= -1e-3 and margins["true"][1] and 0.5 < margins["true"][2] < 0.64


@pytest.mark.parametrize("share", [0.9, 1.1])
def test_drift_min_speed_floors_the_centred_denominator_on_both_sides_of_its_boundary(share):
    # Two samples of a spring (df = -K h v) at speeds a, b, weights lambda and 1: the centred D is
    # h lambda (a - b)^2 / (1 + lambda), the floor T_f v_c^2, so the boundary is
    # |a - b| = v_c sqrt(T_f (1 + lambda) / (h lambda)). Above it K_hat is K; below, K times
    # D / floor = share^2.
    k_h, v_c, t_f = 3000.0, 0.1, 0.05
    params = LagDampingParams(forgetting_time=t_f, min_speed=1e-6, drift_min_speed=v_c)
    keep = math.exp(-H / t_f)
    gap = share * v_c * math.sqrt(t_f * (1 + keep) / (H * keep))
    v = np.array([[0.2], [0.2 + gap]])
    k = run_estimate(-k_h * H * v, v, params, drift=True)
    assert k == pytest.approx(k_h * (share ** 2 if share < 1 else 1.0), rel=1e-9)


@pytest.mark.parametrize("drift", [False, True])
def test_hold_estimate_keeps_the_last_slope_below_the_floor_and_only_there(drift):
    # Below the floor (the centred D with the intercept, D through zero) the held estimate is the
    # larger of K_hat_{k-1} and the slope over the floor, which is the estimate without the
    # hold. Above it both are the slope.
    held = LagDampingParams(forgetting_time=0.05, min_speed=0.01, drift_min_speed=0.1, hold_estimate=True)
    floored = LagDampingParams(forgetting_time=0.05, min_speed=0.01, drift_min_speed=0.1)
    # one sample at 0.05 m/s: D = h v^2 = 2.5e-6 < T_f v_min^2 = 5e-6; the centred D is 0 < 5e-4
    args = (0.0, 0.0, np.array([-0.5]), np.zeros(1), np.array([0.05]), H)
    sums = lambda: np.zeros(3) if drift else None  # noqa: E731
    below = 0.0 if drift else 0.025 / 5e-6  # 5000 N/m through zero
    assert stiffness_step(*args, floored, sums(), 1234.0)[2] == pytest.approx(below)
    assert stiffness_step(*args, held, sums(), 1234.0)[2] == pytest.approx(max(1234.0, below))
    assert stiffness_step(*args, held, sums(), 9000.0)[2] == 9000.0
    # a spring over two samples whose speeds differ by 2 m/s: above both floors, the slope (3000 N/m)
    v = np.array([[0.2], [2.2]])
    for params in (held, floored):
        num = den = 0.0
        s = sums()
        for vk in v:
            num, den, k = stiffness_step(num, den, -3000.0 * H * vk, np.zeros(1), vk, H, params, s, 1234.0)
        assert k == pytest.approx(3000.0, rel=1e-9)


def test_held_estimate_keeps_the_ur5_cell_at_rest_where_the_lapsing_one_cycles():
    """The same UR5 cell for 6 s with the intercept: without the hold the arm comes to rest by
    2.5 s, the estimate with it (K_hat 0), the lag term lapses, the damping falls back (fall
    time 2 s) and the loop grows again, 1.3 -> 50 mm/s over the last two seconds (a cycle that
    repeats every 2 s over 10 s, docs/stability.md); with it K_hat stays at the first swing's
    7641 N/m and the arm stays at rest (1e-11 mm/s). Both the same to 3 digits for q0 offsets
    of up to 3e-12 rad."""
    found = {}
    for hold in ("false", "true"):
        run = run_ur5_cell(6.0, f"estimate_drift: true, hold_estimate: {hold}")
        found[hold] = (run.summary["certificate"], run.logs["lag_stiffness"][0])
    lapsing, k_lapsing = found["false"]
    assert lapsing["verdict"] == "unstable" and lapsing["speed_before_m_s"] < 5e-3 and lapsing["speed_last_m_s"] > 0.02
    assert k_lapsing[2500] < 1.0  # at rest at 2.5 s: nothing to estimate from, and the floored ratio is 0
    held, k_held = found["true"]
    assert held["verdict"] == "settled" and held["holds"] and held["speed_last_m_s"] < 1e-6
    assert k_held[2500] == k_held[-1] > 5000.0
