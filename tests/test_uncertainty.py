"""Psi of eq 5-6 as measured along a run (runs/uncertainty.py)."""

import numpy as np
import pytest

from ftismc_drake.runs.uncertainty import held_force_residual, lumped_uncertainty, uncertainty_and_residual
from ftismc_drake.station.scenario import apply_overrides

from helpers import psi_from_truth, run_built


@pytest.mark.parametrize("mode", ["discrete", "continuous"])
def test_psi_is_eq6_in_both_modes(paper, mode):
    # A push during the run, and the BSP start-up torques (~1e3 N m) that swing the arm.
    s = apply_overrides(paper, f"{{control: {{mode: {mode}}}, human: {{t_on: 0.05, t_off: 0.3, ramp: 0.1}}}}")
    built, _, logs = run_built(s, "ftismc_bsp", 0.3)
    _, psi = lumped_uncertainty(built, logs)
    truth = psi_from_truth(built, logs)
    assert np.ptp(logs["f_e"]) > 5.0
    scale = np.max(np.abs(truth))
    np.testing.assert_allclose(psi, truth, rtol=0, atol=1e-9 * scale)
    _, held = held_force_residual(built, logs)
    drift = np.max(np.abs(held - psi))
    if mode == "discrete":
        # The former measure adds the Jacobian's drift within a sample: here well above rounding.
        assert drift > 1.0
    else:
        assert drift < 1e-6 * scale


def test_clipped_torque_stays_in_psi(paper):
    s = apply_overrides(paper, "{arm: {torque_limit: [60.0, 60.0]}}")
    built, _, logs = run_built(s, "ftismc_bsp", 0.1)
    assert np.any(np.abs(logs["tau_cmd"]) > 60.0)
    _, psi, _ = uncertainty_and_residual(built, logs)
    truth = psi_from_truth(built, logs)
    # What the actuators withheld, J M^-1 (tau - tau_cmd), is part of the measured Psi.
    assert np.max(np.abs(psi - truth)) > 10.0
