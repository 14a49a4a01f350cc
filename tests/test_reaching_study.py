"""`ftismc reaching`'s case generator (studies/reaching.py) and verdicts: the pulses it draws lie in
the stated ranges, and a bound is met at equality, missed just beyond it, and judged only on
the cases in which Assumption 1 holds after t0."""

import numpy as np
import pytest
from scipy.stats import kstest

from ftismc_drake.studies import reaching as study


def test_pulse_cases_lie_in_the_documented_ranges_and_are_seeded():
    cases = study.pulse_cases(400)
    width = np.array([c["end"] - c["start"] for c in cases])
    magnitude = np.array([c["magnitude"] for c in cases])
    assert all(c["start"] == 0.15 for c in cases)
    assert 0.02 <= width.min() and width.max() <= 0.1 and width.max() - width.min() > 0.07
    assert 30.0 <= magnitude.min() and magnitude.max() <= 300.0
    # Uniform width, log-uniform magnitude (log10 uniform on [log10 30, log10 300]), by
    # Kolmogorov-Smirnov; a linear-uniform magnitude would fail the second (p ~ 1e-10).
    assert kstest(width, "uniform", args=(0.02, 0.08)).pvalue > 0.01
    assert kstest(np.log10(magnitude), "uniform", args=(np.log10(30.0), 1.0)).pvalue > 0.01
    assert kstest(magnitude, "uniform", args=(30.0, 270.0)).pvalue < 1e-4
    np.testing.assert_allclose([np.hypot(*c["torque"]) for c in cases], magnitude, rtol=1e-12)
    assert study.pulse_cases(5) == study.pulse_cases(5) and study.pulse_cases(5) != study.pulse_cases(5, seed=12)


def row(reaching, settling, failed=False, a1=True):
    return {"study": "pulse", "rate_hz": 1000.0, "controller": "ftismc_bsp", "failed": failed,
            "assumption1_after_t0": a1, "reaching": reaching, "settling_e": settling, "median_T1": 0.5,
            "max_abs_tau": 10.0, "wall_s": 1.0, "pulse_beyond_rho": True}


def verdict(rows):
    (v,) = study.verdicts(rows, {"T_r": 0.2, "theorem2": 0.5}).values()
    return v


def test_verdicts_on_both_sides_of_the_bounds():
    v = verdict([row(0.2, 0.5), row(0.1, 0.3)])
    assert (v["verdict_reaching"], v["verdict_settling"]) == ("holds", "holds")  # at the bound: within
    assert v["reaching_within_T_r"] == 2 and v["judged"] == 2 and v["bound_s"] == 0.5
    v = verdict([row(0.2 + 1e-9, 0.5), row(0.1, 0.5 + 1e-9)])
    assert (v["verdict_reaching"], v["verdict_settling"]) == ("fails", "fails")
    assert v["reaching_within_T_r"] == 1 and v["settling_within_bound"] == 1
    v = verdict([row(None, 0.3), row(0.1, 0.3)])  # never reached: not within
    assert v["verdict_reaching"] == "fails" and v["reaching"]["never"] == 1 and v["reaching"]["max"] == 0.1
    # A failed run and one without Assumption 1 after t0 are counted, not judged.
    v = verdict([row(9.0, 9.0, failed=True), row(9.0, 9.0, a1=False), row(0.1, 0.3)])
    assert v["verdict_reaching"] == "holds" and v["judged"] == 1 and v["cases"] == 3
    assert v["failed"] == 1 and v["assumption1_fails_after_t0"] == 1
    v = verdict([row(0.1, 0.3, a1=False)])  # nothing to judge: no claim holds
    assert v["verdict_reaching"] == "fails" and v["judged"] == 0
