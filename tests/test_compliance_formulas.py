"""The compliance and force scores recomputed independently: eq 10 from rest by its closed form
and by scipy's solve_ivp, the contact mask and windows sample by sample, the RMSEs by hand."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from ftismc_drake.runs.compliance import (
    IDEAL_ACCURACY,
    compliance_scores,
    contact_mask,
    estimate_delay,
    force_scores,
    ideal_admittance_offset,
)

# Two axes with different mass, damping and stiffness (underdamped and overdamped).
MASS, DAMPING, STIFFNESS = np.array([2.0, 1.0]), np.array([4.0, 30.0]), np.array([100.0, 50.0])


def step_response(t, f, m, b, k):
    """m xi'' + b xi' + k xi = f from rest (closed form, either damping)."""
    wn, zeta = np.sqrt(k / m), b / (2 * np.sqrt(k * m))
    if zeta < 1:
        wd = wn * np.sqrt(1 - zeta**2)
        return f / k * (1 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta * wn / wd * np.sin(wd * t)))
    r1, r2 = -wn * (zeta - np.sqrt(zeta**2 - 1)), -wn * (zeta + np.sqrt(zeta**2 - 1))
    return f / k * (1 + (r2 * np.exp(r1 * t) - r1 * np.exp(r2 * t)) / (r1 - r2))


def scipy_offset(t, force):
    """eq 10 from rest with the force linear between samples, by scipy (RK45, tight tolerances)."""
    def rhs(s, y):
        f = np.array([np.interp(s, t, row) for row in force])
        return np.concatenate([y[2:], (f - DAMPING * y[2:] - STIFFNESS * y[:2]) / MASS])

    sol = solve_ivp(rhs, (t[0], t[-1]), np.zeros(4), t_eval=t, rtol=1e-10, atol=1e-13, max_step=float(np.min(np.diff(t))))
    return sol.y[:2]


def test_ideal_offset_is_the_closed_form_step_response_from_the_first_sample():
    t = np.linspace(0.0, 1.5, 301)
    f = np.array([3.0, -2.0])
    xi = ideal_admittance_offset(t, np.repeat(f[:, None], t.size, axis=1), MASS, DAMPING, STIFFNESS)
    expected = np.vstack([step_response(t, f[i], MASS[i], DAMPING[i], STIFFNESS[i]) for i in range(2)])
    np.testing.assert_array_equal(xi[:, 0], [0.0, 0.0])  # from rest
    np.testing.assert_allclose(xi, expected, rtol=0, atol=1e-7)
    assert abs(xi[0, 5] - expected[0, 5]) < 1e-8 and xi[0, 5] > 0  # the first samples too
    # The start time is the first sample's, not 0.
    shifted = ideal_admittance_offset(t + 2.0, np.repeat(f[:, None], t.size, axis=1), MASS, DAMPING, STIFFNESS)
    np.testing.assert_allclose(shifted, xi, atol=1e-7)
    assert ideal_admittance_offset(t[:1], f[:, None], MASS, DAMPING, STIFFNESS).tolist() == [[0.0], [0.0]]


def contact_case():
    """Non-uniform times; the force is zero, then a ramp on axis 1 only (the mask must use
    either axis), then both, then zero again."""
    t = np.concatenate([np.linspace(0, 0.5, 51), np.linspace(0.505, 1.2, 140)])
    force = np.zeros((2, t.size))
    on = (t > 0.2) & (t < 0.9)
    force[0, on] = 20.0 * (t[on] - 0.2)
    force[1, (t > 0.4) & (t < 0.9)] = -6.0
    rng = np.random.default_rng(8)
    x_d = np.vstack([0.1 * np.sin(t), 0.05 * np.cos(t)])
    x = x_d + 1e-3 * rng.normal(size=(2, t.size))
    x_r = x_d + 5e-4 * rng.normal(size=(2, t.size))
    return t, force, x, x_r, x_d


def test_contact_mask_is_any_axis_nonzero():
    t, force, *_ = contact_case()
    mask = contact_mask(force)
    np.testing.assert_array_equal(mask, (t > 0.2) & (t < 0.9))
    assert contact_mask(np.array([[0.0, 1e-300, 0.0], [0.0, 0.0, -2.0]])).tolist() == [False, True, True]


@pytest.mark.parametrize("window_start", [0.0, 0.5, 0.505])
def test_compliance_scores_against_an_independent_recomputation(window_start):
    t, force, x, x_r, x_d = contact_case()
    scores = compliance_scores(t, x, x_r, x_d, force, MASS, DAMPING, STIFFNESS, window_start)
    x_ideal = x_d + scipy_offset(t, force)
    after = np.flatnonzero(t >= window_start)  # inclusive: 0.5 and 0.505 are samples
    contact = [j for j in range(t.size) if force[0, j] != 0.0 or force[1, j] != 0.0]
    rms = lambda e, idx: [float(np.sqrt(sum(e[i, j] ** 2 for j in idx) / len(idx))) for i in range(2)]  # noqa: E731
    assert scores["compliance_rmse"] == pytest.approx(rms(x - x_ideal, after), rel=1e-6)
    assert scores["reference_compliance_rmse"] == pytest.approx(rms(x_r - x_ideal, after), rel=1e-6)
    assert scores["compliance_rmse_contact"] == pytest.approx(rms(x - x_ideal, contact), rel=1e-6)
    # Each score differs from its neighbours' recipes, so a swapped window or signal shows.
    assert scores["compliance_rmse_contact"] != pytest.approx(rms(x - x_ideal, after), rel=1e-3)
    assert scores["compliance_rmse"] != pytest.approx(rms(x - x_d, after), rel=1e-3)
    no_touch = compliance_scores(t, x, x_r, x_d, 0.0 * force, MASS, DAMPING, STIFFNESS, window_start)
    assert no_touch["compliance_rmse_contact"] is None
    assert no_touch["compliance_rmse"] == pytest.approx(rms(x - x_d, after), rel=1e-12)
    late = compliance_scores(t, x, x_r, x_d, force, MASS, DAMPING, STIFFNESS, 5.0)
    assert late["compliance_rmse"] == [None, None] and late["reference_compliance_rmse"] == [None, None]


def test_total_compliance_drives_eq_10_by_the_human_and_the_environment():
    t, force, x, x_r, x_d = contact_case()
    table = np.zeros_like(force)
    table[1, t > 0.6] = 9.0  # the table pushes back on axis 2 from 0.6 s
    scores = compliance_scores(t, x, x_r, x_d, force, MASS, DAMPING, STIFFNESS, 0.5, table)
    after = t >= 0.5
    rms = lambda e: list(np.sqrt(np.mean(e[:, after] ** 2, axis=1)))  # noqa: E731
    assert scores["compliance_rmse_total"] == pytest.approx(rms(x - x_d - scipy_offset(t, force + table)), rel=1e-6)
    # Axis 1 feels no table force, so its score is compliance_rmse's (to the integration's
    # IDEAL_ACCURACY: the step control is shared by both axes); axis 2's is not.
    assert scores["compliance_rmse_total"][0] == pytest.approx(scores["compliance_rmse"][0], rel=10 * IDEAL_ACCURACY)
    assert scores["compliance_rmse_total"][1] != pytest.approx(scores["compliance_rmse"][1], rel=1e-2)
    untouched = compliance_scores(t, x, x_r, x_d, force, MASS, DAMPING, STIFFNESS, 0.5, 0.0 * table)
    assert untouched["compliance_rmse_total"] == pytest.approx(untouched["compliance_rmse"], rel=1e-12)
    # A tool held where eq 10 puts it under both forces scores zero on the total, not on the human's.
    held = x_d + ideal_admittance_offset(t, force + table, MASS, DAMPING, STIFFNESS)
    exact = compliance_scores(t, held, x_r, x_d, force, MASS, DAMPING, STIFFNESS, 0.5, table)
    assert max(exact["compliance_rmse_total"]) < 1e-15 < exact["compliance_rmse"][1]
    assert "compliance_rmse_total" not in compliance_scores(t, x, x_r, x_d, force, MASS, DAMPING, STIFFNESS, 0.5)


def test_force_scores_window_runs_from_first_to_last_contact_sample():
    t = np.arange(0.0, 2.0, 1e-3)
    truth = np.zeros((2, t.size))
    truth[0, 300:1200] = 5.0
    truth[0, 700] = 0.0  # a zero inside the contact stays in the window
    truth[1, 400:1000] = np.sin(np.pi * (t[400:1000] - 0.4) / 0.6) ** 2
    read = truth + np.vstack([np.full(t.size, 0.2), np.linspace(-1, 1, t.size)])
    scores = force_scores(t, truth, read)
    window = slice(300, 1200)
    err = read[:, window] - truth[:, window]
    assert scores["force_estimate_rmse"] == pytest.approx([0.2, float(np.sqrt(np.mean(err[1] ** 2)))], rel=1e-12)
    assert scores["contact_s"] == pytest.approx(t[1199] - t[300], rel=1e-12)
    none = force_scores(t, 0.0 * truth, read)
    assert none == {"force_estimate_rmse": None, "force_estimate_delay_s": None, "contact_s": 0.0}


def test_delay_picks_the_lag_of_best_correlation_and_none_for_constants():
    t = np.arange(0.0, 3.0, 1e-3)
    truth = np.vstack([np.sin(2 * np.pi * 1.3 * t) * np.exp(-t), np.cos(2 * np.pi * 0.7 * t) * t])
    est = np.empty_like(truth)
    est[0] = np.concatenate([np.zeros(40), truth[0, :-40]])  # 40 ms late
    est[1] = truth[1]  # on time
    assert estimate_delay(t, truth, est) == [pytest.approx(0.040), pytest.approx(0.0)]
    # Lags beyond max_lag are not searched; a constant axis has no delay.
    assert estimate_delay(t, truth, est, max_lag=0.02)[0] <= 0.02
    flat = np.vstack([truth[0], np.ones(t.size)])
    assert estimate_delay(t, flat, flat)[1] is None and estimate_delay(t, truth, flat)[1] is None
    assert estimate_delay(t[:2], truth[:, :2], est[:, :2]) == [None, None]


def test_the_smallest_inputs_on_both_sides_of_their_limits():
    # Two samples are enough for eq 10 (one is not): xi(t_1) is the step response at t_1.
    t = np.array([0.0, 0.3])
    xi = ideal_admittance_offset(t, np.array([[3.0, 3.0], [-2.0, -2.0]]), MASS, DAMPING, STIFFNESS)
    expected = [step_response(0.3, f, m, b, k) for f, m, b, k in zip((3.0, -2.0), MASS, DAMPING, STIFFNESS)]
    np.testing.assert_allclose(xi[:, 1], expected, atol=1e-7)
    assert np.all(np.abs(xi[:, 1]) > 1e-3)
    # Three samples are enough for a delay (lag 0 only); two are not.
    t3 = np.array([0.0, 1e-3, 2e-3])
    sig = np.array([[0.0, 1.0, 3.0], [2.0, 0.0, 1.0]])
    assert estimate_delay(t3, sig, sig) == [0.0, 0.0]
    assert estimate_delay(t3[:2], sig[:, :2], sig[:, :2]) == [None, None]


def test_delay_lags_end_at_max_lag_inclusive_and_keep_three_samples_of_overlap():
    rng = np.random.default_rng(2)
    t = np.arange(0.0, 1.0, 1e-3)
    truth = np.vstack([np.sin(2 * np.pi * 2.1 * t) + 0.3 * np.sin(2 * np.pi * 5.3 * t)] * 2)
    late = np.concatenate([np.zeros((2, 40)), truth[:, :-40]], axis=1)
    assert estimate_delay(t, truth, late, max_lag=0.04) == [pytest.approx(0.04)] * 2  # the last lag is searched
    # A short, rough record (60 samples of white noise): lags stop at 57 samples, where 3
    # samples still overlap; a 2-sample overlap would correlate perfectly (+-1) and win over
    # the true, noisy 10-sample lag (correlation 0.9999).
    ts, a = t[:60], rng.normal(size=(2, 60))
    b = np.concatenate([np.zeros((2, 10)), a[:, :-10]], axis=1) + 0.01 * rng.normal(size=(2, 60))
    assert estimate_delay(ts, a, b) == [pytest.approx(0.010)] * 2
