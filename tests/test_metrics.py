"""The scores of a run (runs/metrics.py) on small arrays whose answers are worked out by hand."""

import math

import numpy as np
import pytest

from ftismc_drake.runs import metrics

T = np.array([0.0, 0.5, 1.0, 1.5, 2.0])
E = np.array([
    [3.0, -4.0, 1.0, -1.0, 2.0],
    [0.0, 0.0, 0.5, -0.5, 0.0],
])


def test_rmse_per_axis():
    # axis 0: (9 + 16 + 1 + 1 + 4) / 5 = 31/5; axis 1: (0.25 + 0.25) / 5 = 0.1
    np.testing.assert_allclose(metrics.rmse(E), [math.sqrt(31 / 5), math.sqrt(0.1)], rtol=1e-15)


def test_rmse_of_no_samples_is_nan():
    # One NaN per axis (np.all of an empty array would pass vacuously).
    for d in (1, 2, 3):
        out = metrics.rmse(np.zeros((d, 0)))
        assert out.shape == (d,) and np.all(np.isnan(out))


def test_rmse_after_keeps_the_samples_from_t0_on_inclusive():
    # t >= 1.0: samples 2, 3, 4; axis 0: (1 + 1 + 4) / 3 = 2; axis 1: (0.25 + 0.25) / 3
    np.testing.assert_allclose(metrics.rmse_after(T, E, 1.0), [math.sqrt(2.0), math.sqrt(0.5 / 3)], rtol=1e-15)
    # between samples: t >= 1.2 keeps 3 and 4
    np.testing.assert_allclose(metrics.rmse_after(T, E, 1.2), [math.sqrt(2.5), math.sqrt(0.125)], rtol=1e-15)
    np.testing.assert_allclose(metrics.rmse_after(T, E, 0.0), metrics.rmse(E), rtol=1e-15)
    late = metrics.rmse_after(T, E, 2.5)  # the run ended before t0
    assert late.shape == (2,) and np.all(np.isnan(late))


def test_settling_time_is_the_first_sample_after_the_last_exit():
    t = np.array([0.0, 1.0, 2.0, 3.0, 4.0, 5.0])
    e = np.array([
        [5.0, 0.5, 2.0, 0.5, 0.1, 0.0],
        [0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    ])
    assert metrics.settling_time(t, e, band=1.0) == 3.0  # last outside at t = 2
    # The band is closed: |e| = band counts as inside.
    assert metrics.settling_time(t, e, band=2.0) == 1.0
    assert metrics.settling_time(t, e, band=5.0) == 0.0  # never outside: the first sample
    # The worst axis decides: axis 1 leaves the band at t = 4.
    e2 = e.copy()
    e2[1, 4] = -1.5
    assert metrics.settling_time(t, e2, band=1.0) == 5.0
    # Only samples up to t_end count; outside at the last one counted means not settled.
    assert metrics.settling_time(t, e, band=1.0, t_end=3.5) == 3.0
    assert metrics.settling_time(t, e, band=1.0, t_end=2.0) is None
    e3 = e.copy()
    e3[0, -1] = 3.0
    assert metrics.settling_time(t, e3, band=1.0) is None  # still outside at the end
    assert metrics.settling_time(np.zeros(0), np.zeros((2, 0)), band=1.0) is None


def test_peak_abs_per_row():
    assert metrics.peak_abs(np.array([[-3.0, 2.0, 1.0], [1.0, -0.5, 0.25]])) == [3.0, 1.0]
    peaks = metrics.peak_abs(np.zeros((2, 0)))
    assert len(peaks) == 2 and all(math.isnan(p) for p in peaks)


def test_saturated_fraction_counts_samples_strictly_beyond_the_limit():
    commanded = np.array([
        [1.0, -5.0, 6.0, 0.0],   # limit 5: only 6 is beyond (|-5| = 5 is not)
        [2.0, -2.0, 2.0, 0.5],   # limit 1: three of four
    ])
    assert metrics.saturated_fraction(commanded, [5.0, 1.0]) == [0.25, 0.75]
    assert metrics.saturated_fraction(np.zeros((2, 0)), [5.0, 1.0]) == [0.0, 0.0]


def test_peak_ratio_is_the_peak_over_the_limit_per_row():
    values = np.array([[1.0, -6.0, 3.0], [0.5, 0.25, -0.75], [2.0, 2.0, 2.0]])
    assert metrics.peak_ratio(values, [4.0, 0.5, math.inf]) == [1.5, 1.5, None]  # inf: no limit
    ratios = metrics.peak_ratio(np.zeros((2, 0)), [1.0, 2.0])
    assert len(ratios) == 2 and all(math.isnan(r) for r in ratios)


def test_tracking_summary_assembles_the_scores():
    t = np.array([0.0, 0.5, 1.0, 1.5, 2.0, 2.5])
    e = np.array([[0.2, 0.1, 0.0004, -0.0002, 0.0001, 0.003], [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]])
    tau = np.array([[1.0, -7.0, 2.0, 0.0, 0.0, 0.0], [0.5, 0.5, 0.5, -0.25, 0.0, 0.0]])
    s = metrics.tracking_summary(t, e, tau, band=1e-3, window_start=1.5, settle_until=2.0)
    assert s["rmse"] == pytest.approx([math.sqrt((0.04 + 0.01 + 1.6e-7 + 4e-8 + 1e-8 + 9e-6) / 6), 0.0], rel=1e-12)
    assert s["rmse_after_1s"] == pytest.approx([math.sqrt((1.6e-7 + 4e-8 + 1e-8 + 9e-6) / 4), 0.0], rel=1e-12)
    assert s["rmse_window_start"] == 1.5
    assert s["rmse_windowed"] == pytest.approx([math.sqrt((4e-8 + 1e-8 + 9e-6) / 3), 0.0], rel=1e-12)
    assert s["settling_band"] == 1e-3
    assert s["settling_time"] == 1.0  # the 3 mm at 2.5 s comes after settle_until
    assert s["max_abs_tau"] == [7.0, 0.5]
    empty = metrics.tracking_summary(t, e, tau, band=1e-3, window_start=9.0, settle_until=None)
    assert empty["rmse_windowed"] == [None, None]
    assert empty["settling_time"] is None  # outside the band at the last sample


def test_limit_ratios_on_both_sides_of_the_limit():
    eps = 1e-12
    commanded = np.array([[5.0, -5.0 - eps, 0.0], [-1.0 + eps, 1.0, -1.0 - eps]])
    assert metrics.saturated_fraction(commanded, [5.0, 1.0]) == pytest.approx([1 / 3, 1 / 3])
    assert metrics.saturated_fraction(commanded, [5.0 + 2 * eps, 1.0 + 2 * eps]) == [0.0, 0.0]
    assert metrics.peak_ratio(np.array([[5.0, -2.0], [-1.0, 0.5]]), [5.0, 0.5]) == [1.0, 2.0]  # at the limit: 1
    assert metrics.peak_ratio(np.array([[3.0], [-4.0]]), [2.0, 8.0]) == [1.5, 0.5]  # each row its own limit
    assert metrics.peak_ratio(np.zeros((1, 0)), [math.inf]) == [None]



def test_fast_part_removes_the_moving_average_and_keeps_a_sample_to_sample_switch():
    from ftismc_drake.runs.metrics import fast_part

    np.testing.assert_allclose(fast_part(np.full((2, 50), 3.0)), 0.0, atol=1e-15)  # roundoff of the sum of 21
    switch = 0.04 * (-1.0) ** np.arange(60)
    fast = fast_part(np.vstack([3.0 + switch, -switch]))
    # Inside, 11 of the 21 samples share the centre's sign: the average is +-0.04 / 21.
    np.testing.assert_allclose(fast[0, 10:-10], switch[10:-10] * 20 / 21, rtol=0, atol=1e-15)
    np.testing.assert_allclose(fast[1, 10:-10], -switch[10:-10] * 20 / 21, rtol=0, atol=1e-15)
    ramp = np.linspace(0.0, 1.0, 80)[None, :]
    np.testing.assert_allclose(fast_part(ramp)[:, 10:-10], 0.0, atol=1e-12)  # a ramp's average is itself
