"""Every switching kind, every surface and both execution modes in a short closed loop.

The paper's arm and disturbance with a push moved into the first second (8 N and -6 N, on at
0.3 s, off at 0.9 s), so Psi is large and changes while the layer must reject it. CTC alone
leaves centimetres of error here (Psi / kp); each layer must bring it under a millimetre. A
wrong sign, gain or term of eq 17, or a surface whose integrand does not match its value,
breaks that bound (or the run).
"""

import dataclasses

import numpy as np
import pytest

from ftismc_drake.runs.simulate import simulate
from ftismc_drake.station.scenario import load_scenario

BOUND = 1e-3  # m


def scenario(mode="discrete", kind="sign"):
    s = load_scenario()
    s.control.mode = mode
    s.gains.switching.kind = kind
    s.human = dataclasses.replace(s.human, t_on=0.3, t_off=0.9, ramp=0.2, amplitudes=[8.0, -6.0])
    return s


def worst_error(result, t0):
    logs = result.logs
    e = logs["x"] - logs["x_r"]
    return float(np.max(np.abs(e[:, logs["t"] >= t0])))


@pytest.fixture(scope="module")
def ctc_alone():
    return worst_error(simulate(scenario(), "ctc", duration=1.0), 0.6)


@pytest.mark.parametrize("name", ["ismc_ctc", "ftismc_singular_ctc", "ftismc_ctc"])
def test_each_surface_rejects_psi_with_sign_at_1khz(name, ctc_alone):
    result = simulate(scenario(), name, duration=1.0)
    assert result.summary["assumption1_holds"]
    assert np.ptp(result.logs["f_e"]) > 10.0
    worst = worst_error(result, 0.6)
    assert worst < BOUND, worst
    assert ctc_alone > 20 * BOUND  # what the nominal law leaves without the layer


@pytest.mark.parametrize("kind", ["saturation", "super_twisting"])
def test_each_switching_kind_rejects_psi(kind, ctc_alone):
    """On the linear surface. Super-twisting's w starts at 0 and builds up at st_k2 m/s^3 to
    -Psi (tens of m/s^2), so its bound applies from 1 s."""
    result = simulate(scenario(kind=kind), "ismc_ctc", duration=1.3)
    worst = worst_error(result, 1.0)
    assert worst < BOUND, worst
    assert ctc_alone > 20 * BOUND


def test_continuous_mode_rejects_psi_and_agrees_with_discrete():
    """Continuous mode (error-controlled RK3, boundary layer) against the 1 kHz discrete loop
    with the same saturation: the same law, so the same error to within the sampling effect."""
    cont = simulate(scenario(mode="continuous", kind="saturation"), "ismc_ctc", duration=0.8)
    disc = simulate(scenario(mode="discrete", kind="saturation"), "ismc_ctc", duration=0.8)
    assert worst_error(cont, 0.6) < BOUND
    e_c = cont.logs["x"] - cont.logs["x_r"]
    e_d = disc.logs["x"] - disc.logs["x_r"]
    assert cont.logs["t"].shape == disc.logs["t"].shape
    assert np.max(np.abs(e_c - e_d)) < 0.05 * np.max(np.abs(e_c))
