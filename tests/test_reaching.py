"""Scenario options that push sigma off zero: control.capture_s0 and disturbance.pulses."""

import dataclasses

import numpy as np
import pytest

from ftismc_drake.station.scenario import apply_overrides
from ftismc_drake.systems.disturbance import LumpedDisturbance, eq35
from ftismc_drake.util.validation import ConfigError

from helpers import run_built, task_errors


def layer_of(built):
    return built.controller.GetSubsystemByName("ismc_layer")


@pytest.mark.parametrize("name", ["ismc_bsp", "ftismc_bsp", "ftismc_singular_bsp"])
def test_without_capture_sigma_starts_at_the_surface_value(paper, name):
    s = apply_overrides(paper, "{control: {mode: continuous, capture_s0: false}, arm: {v0: [0.3, -0.2]}}")
    built, sim, logs = run_built(s, name, 0.02)
    layer = layer_of(built)
    e, edot = task_errors(built, logs)
    s_value = layer._surface.value(e[:, 0], edot[:, 0])
    assert np.max(np.abs(s_value)) > 1e-2  # a real reaching phase to start from
    np.testing.assert_allclose(logs["sigma"][:, 0], s_value, rtol=1e-9, atol=1e-12)
    np.testing.assert_array_equal(layer.s0(layer.GetMyContextFromRoot(sim.get_context())), 0.0)


@pytest.mark.parametrize("name", ["ismc_bsp", "ftismc_singular_bsp"])
def test_the_reaching_law_removes_the_initial_sigma(paper, name):
    # Discrete sign at 1 kHz from the paper's start: sigma(0) = s(e(0), 0) is 2.8 (linear) and
    # 6.8 m/s (eq 12) on x1; by 0.3-0.5 s only the sample-rate chattering (a few 0.01 m/s) is
    # left. (The nonsingular layer is far slower here: docs/reproduction.md, "Reaching phase".)
    s = apply_overrides(paper, "{control: {capture_s0: false}}")
    _, _, logs = run_built(s, name, 0.5)
    start = np.max(np.abs(logs["sigma"][:, 1]))  # sample 0 is the hold's value before t_0
    assert start > 1.0
    assert np.max(np.abs(logs["sigma"][:, 300:])) < 0.03 * start


def test_pulses_add_to_eq35_only_while_they_act(rng):
    pulses = [(0.2, 0.5, (30.0, -10.0)), (0.4, 0.6, (5.0, 7.0))]
    dist = LumpedDisturbance(2, pulses=pulses)
    ctx = dist.CreateDefaultContext()
    for t in (0.0, 0.1999, 0.2, 0.45, 0.5, 0.59, 0.6, 1.0):
        x = rng.uniform(-np.pi, np.pi, 4)
        ctx.SetTime(t)
        dist.GetInputPort("plant_state").FixValue(ctx, x)
        tau = dist.GetOutputPort("generalized_force").Eval(ctx)
        active = sum(np.array(p[2]) for p in pulses if p[0] <= t < p[1]) if t < 0.6 else np.zeros(2)
        expected = -(eq35(x[0], x[1]) + active)
        np.testing.assert_allclose(tau, expected, atol=1e-12)
        np.testing.assert_allclose(dist.evaluate(x[:2], t), expected, atol=1e-12)


def test_a_pulse_beyond_rho_breaks_assumption1_and_moves_sigma(paper):
    s = apply_overrides(paper, "{disturbance: {pulses: [{start: 0.3, end: 0.4, torque: [0.0, -40.0]}]}}")
    s.human = dataclasses.replace(s.human, amplitudes=[0.0, 0.0])
    built, _, logs = run_built(s, "ftismc_bsp", 0.6)
    before = np.max(np.abs(logs["sigma"][:, 200:300]))
    during = np.max(np.abs(logs["sigma"][:, 300:400]))
    assert during > 10 * before


@pytest.mark.parametrize("override, field", [
    ("{disturbance: {pulses: [{start: 0.5, end: 0.5, torque: [1.0, 1.0]}]}}", "disturbance.pulses[0].end"),
    ("{disturbance: {pulses: [{start: -1.0, end: 0.5, torque: [1.0, 1.0]}]}}", "disturbance.pulses[0].start"),
    ("{disturbance: {pulses: [{start: 0.0, end: 0.5, torque: [1.0]}]}}", "disturbance.pulses[0].torque"),
    ("{disturbance: {enabled: false, pulses: [{start: 0.0, end: 0.5, torque: [1.0, 1.0]}]}}", "disturbance.pulses"),
])
def test_bad_pulses_name_the_field(paper, override, field):
    with pytest.raises(ConfigError) as err:
        apply_overrides(paper, override).validate()
    assert err.value.field == field


def test_t1_scales_the_reaching_law_and_the_t1_layer_removes_it(paper):
    # From the paper's start without capture, sigma_1(0) = 0.18 on the nonsingular surface.
    # Eq 17's reaching term reaches sigma only through T1 (eq 27), which is ~3e-3 once edot is
    # near -k6 [e]^n: FTISMC keeps most of sigma past T_r = 0.223 s. Dividing the reaching term
    # by max(T1, t1_floor) (ftismc_t1, beyond the paper) brings it to the floor within T_r.
    s = apply_overrides(paper, "{control: {capture_s0: false}}")
    T_r = s.gains.reaching.reaching_bound(s.task_dim)
    k = int(round(T_r / s.metrics.log_period))
    peaks = {}
    for name in ("ftismc_bsp", "ftismc_t1_bsp"):
        _, _, logs = run_built(s, name, 0.3)
        start = np.max(np.abs(logs["sigma"][:, 1]))
        assert start > 0.1
        peaks[name] = np.max(np.abs(logs["sigma"][:, k:])) / start
    assert peaks["ftismc_bsp"] > 0.3
    assert peaks["ftismc_t1_bsp"] < 1e-2
