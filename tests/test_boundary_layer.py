"""The paper's sign at 1 kHz against a boundary layer on a soft hand (docs/stability.md, ninth
session): a sampled sign moves the sliding variable by (rho + epsilon) T per sample, and a
saturation of half-width phi stops switching once phi > (rho + epsilon) T / 2, where the
sampled layer's gain (rho + epsilon) T / phi drops below 2."""

import numpy as np
import pytest

from ftismc_drake.runs.metrics import fast_part
from ftismc_drake.runs.simulate import simulate, task_velocity
from ftismc_drake.station.diagram import build_diagram
from ftismc_drake.station.scenario import apply_overrides, load_scenario
from ftismc_drake.studies.stability import Cell, StudySpec, cell_scenario

CELL = Cell("ismc_bsp", 300.0, 20.0, 20.0, "truth", "none")  # a 22-cell chatter cell of the 10 s map


def fast_port_speed(switching: str) -> float:
    """RMS of the port velocity J v above its 21 ms average over 1.5-2 s of the map cell."""
    settings = "{}" if switching == "sign" else "{gains: {switching: {kind: saturation, phi: %r}}}" % float(switching)
    scenario = apply_overrides(cell_scenario(load_scenario("paper.yaml"), CELL, StudySpec(duration=2.0)), settings)
    logs = simulate(scenario, CELL.controller).logs
    xdot = task_velocity(build_diagram(scenario, CELL.controller), logs)
    late = logs["t"] >= 1.5
    return float(np.sqrt(np.mean(np.sum(fast_part(xdot)[:, late] ** 2, axis=0))))


def test_the_sampled_sign_chatters_at_its_step_and_a_layer_past_half_a_step_does_not():
    s = load_scenario("paper.yaml")
    step = (s.gains.switching.rho + s.gains.switching.epsilon) / s.control.rate_hz  # 0.041 m/s
    bound = step / 2
    sign = fast_port_speed("sign")
    # Measured over q0 offsets of 0 to 1e-6 rad (8 runs each): sign 0.991-0.997 of the step; 7 %
    # below the bound 0.862 of it (0.0353 m/s); 7 % above it 3.248e-5 m/s in every run (no switching).
    assert sign == pytest.approx(step, rel=0.05)
    assert fast_port_speed(repr(0.93 * bound)) > 0.75 * step
    assert fast_port_speed(repr(1.07 * bound)) < 1e-3 * step
