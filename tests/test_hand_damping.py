"""lag_damping.hand_damping (the model gate's hand K_hat + B_lo s) and lag_damping.sensor_energy
(the energy sign from the F/T sensor's inverted filter).

The boundary against Routh-Hurwitz's closed form for the cubic the model becomes without the
sample; the energy against the true port's sum in a Drake diagram with the sensor itself. The
grid these settings were measured on is in docs/stability.md (eighth session).
"""

import numpy as np
import pytest
from helpers import run_map_cell
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import Sine

from ftismc_drake.station.diagram import sensor_pole
from ftismc_drake.station.scenario import apply_overrides, load_scenario
from ftismc_drake.studies.stability import Cell
from ftismc_drake.systems.sensing.force_sensor import ForceTorqueSensor, low_pass_pole
from ftismc_drake.systems.stabilizers.lag_damping import (LagDamping, LagDampingParams, Servo, coupled_loop_unstable,
                                                          sensor_lag)
from ftismc_drake.util.validation import ConfigError

TAU, KM, KB, KK = 0.02, 20.0, 20.0, 100.0


def hurwitz_boundary(b_lo: float) -> float:
    # (k_m s^2 + k_b s + k_k)(1 + tau s) + K + B s: a3 = k_m tau, a2 = k_m + k_b tau, a1 = k_b + k_k tau + B,
    # a0 = k_k + K; stable iff a2 a1 > a3 a0.
    return (KM + KB * TAU) * (KB + KK * TAU + b_lo) / (KM * TAU) - KK


@pytest.mark.parametrize("b_lo", [0.0, 5.0, 20.0])
def test_the_boundary_without_the_sample_is_routh_hurwitzs_with_the_hands_damping(b_lo):
    k_star = hurwitz_boundary(b_lo)  # 1173, 1428 and 2193 N/m
    period = 1e-9                    # the sample's Pade factor out of the way
    assert not coupled_loop_unstable(0.99 * k_star, KM, KB, KK, TAU, period, hand_damping=b_lo)
    assert coupled_loop_unstable(1.01 * k_star, KM, KB, KK, TAU, period, hand_damping=b_lo)


def test_hand_damping_only_moves_the_boundary_up_and_zero_is_the_pure_spring():
    period = 1e-3
    stiffness = np.geomspace(300.0, 30000.0, 60)
    for servo in (None, Servo(4000.0, 126.5, 5.0)):
        spring = [coupled_loop_unstable(k, KM, KB, KK, TAU, period, servo) for k in stiffness]
        assert [coupled_loop_unstable(k, KM, KB, KK, TAU, period, servo, 0.0) for k in stiffness] == spring
        damped = [coupled_loop_unstable(k, KM, KB, KK, TAU, period, servo, 5.0) for k in stiffness]
        assert all(s or not d for s, d in zip(spring, damped))  # unstable with B_lo: unstable without
        assert sum(damped) < sum(spring)                        # and the bound moves the boundary


def test_the_sensors_lag_boundary_at_3000_n_per_m_is_crossed_by_five_n_s_per_m():
    # The F/T sensor's 6.32 ms (30 Hz, 1 kHz) on (20, 20): unstable at 3000 N/m as a pure spring,
    # stable with B_lo = 5 N s/m up to 3443 N/m (docs/stability.md, eighth session).
    lag = sensor_lag(30.0, 1000.0)
    assert coupled_loop_unstable(3000.0, 20.0, 20.0, 100.0, lag, 1e-3)
    assert not coupled_loop_unstable(3000.0, 20.0, 20.0, 100.0, lag, 1e-3, hand_damping=5.0)
    assert coupled_loop_unstable(3600.0, 20.0, 20.0, 100.0, lag, 1e-3, hand_damping=5.0)


def energy_after(pole: float | None, lag: float, duration: float) -> tuple[float, float]:
    """(W of LagDamping's energy sign, the true sum h f(t_j) . v(t_j) over the samples it has
    paired) with a noiseless sensor at 1 kHz between a sine force and a sine port velocity."""
    h, d = 1e-3, 2
    builder = DiagramBuilder()
    omega = np.array([2 * np.pi * 3.0, 2 * np.pi * 5.0])
    force = builder.AddSystem(Sine(np.array([40.0, 25.0]), omega, np.array([0.3, 1.1])))
    velocity = builder.AddSystem(Sine(np.array([0.2, 0.3]), omega, np.array([1.0, 0.2])))
    sensor = builder.AddSystem(ForceTorqueSensor(1000.0, np.zeros(d), np.zeros(d), 30.0, 0))
    stabilizer = builder.AddSystem(LagDamping(d, h, lag, LagDampingParams(need_damping_ratio=1.0), 20.0,
                                              sensor_pole=pole))
    builder.Connect(force.get_output_port(0), sensor.GetInputPort("true_force"))
    builder.Connect(sensor.GetOutputPort("measured_force"), stabilizer.GetInputPort("force"))
    builder.Connect(velocity.get_output_port(0), stabilizer.GetInputPort("velocity"))
    simulator = Simulator(builder.Build())
    simulator.AdvanceTo(duration)
    energy = stabilizer.GetMyContextFromRoot(simulator.get_context()).get_discrete_state(0).value()[3 + d]
    # AdvanceTo(T) has run the updates at t_0 .. t_K, t_K = T - h (the one at T waits for the next
    # step), and the update at t_K pairs u_{K-1} with v_{K-1}: samples 0 .. K - 1.
    t = np.arange(round(duration / h) - 1) * h
    f = np.array([40.0, 25.0])[:, None] * np.sin(np.outer([2 * np.pi * 3.0, 2 * np.pi * 5.0], t) + np.array([[0.3], [1.1]]))
    v = np.array([0.2, 0.3])[:, None] * np.sin(np.outer([2 * np.pi * 3.0, 2 * np.pi * 5.0], t) + np.array([[1.0], [0.2]]))
    return float(energy), float(h * np.sum(f * v))


def test_sensor_energy_is_the_true_ports_sum_where_the_lag_term_drifts():
    pole, lag = low_pass_pole(30.0, 1e-3), sensor_lag(30.0, 1000.0)
    inverted, true = energy_after(pole, lag, 0.7)
    assert abs(true) > 0.5                               # a sum far from zero, not a cancellation
    assert inverted == pytest.approx(true, rel=1e-9)
    approximated, _ = energy_after(None, lag, 0.7)       # the lag term of the same force read
    assert abs(approximated - true) > 1e-3 * abs(true)   # the first-order term is off by more


def sensor_scenario(text: str = ""):
    base = apply_overrides(load_scenario("ur5.yaml"), "{admittance: {stabilizer: lag_damping, lag_damping: "
                           "{need_damping_ratio: 1.0, sensor_energy: true}}, sensing: {force: sensor, "
                           "sensor: {noise_std: [0.2, 0.2, 0.2], bias: [0.0, 0.0, 0.0]}}}")
    return apply_overrides(base, text) if text else base


def test_sensor_energy_reaches_lag_damping_only_with_a_sensor():
    on = sensor_scenario()
    s = on.sensing.sensor
    assert sensor_pole(on) == low_pass_pole(s.cutoff_hz, 1.0 / s.rate_hz)
    assert sensor_pole(apply_overrides(on, "{sensing: {force: truth}}")) is None
    assert sensor_pole(apply_overrides(on, "{sensing: {force: observer}}")) is None
    assert sensor_pole(apply_overrides(on, "{admittance: {lag_damping: {sensor_energy: false}}}")) is None


def test_sensor_energy_refuses_a_sensor_at_another_rate_by_name():
    with pytest.raises(ConfigError, match=r"sensor_energy.*rate_hz.*500"):
        sensor_scenario("{sensing: {sensor: {rate_hz: 500.0}}}").validate()
    sensor_scenario().validate()  # at the controller's rate: accepted
    apply_overrides(sensor_scenario("{sensing: {sensor: {rate_hz: 500.0}}}"), "{sensing: {force: truth}}").validate()


def run_ur5_sensor_cell(stabilizer: str, hand_damping: float, duration: float = 1.2):
    """The UR5 map cell (ismc_bsp, sensor, K_h = 3000 N/m, (k_m, k_b) = (20, 20)) with the
    seventh session's settings D (README) and `hand_damping`; `stabilizer` "none" or "lag_damping"."""
    settings = ("{control: {admittance_anti_windup: true}, admittance: {adaptive: {critical_index: 4.5}, lag_damping: "
                "{need_damping_ratio: 1.0, model_gate: true, estimate_drift: true, hold_estimate: true, "
                "sensor_lag: true, hand_damping: %r}}}" % hand_damping)
    return run_map_cell("ur5.yaml", Cell("ismc_bsp", 3000.0, 20.0, 20.0, "sensor", stabilizer), settings, duration)


def test_a_five_n_s_per_m_hand_keeps_the_sensor_cells_gate_shut_at_3000_n_per_m():
    # The pure spring's model (boundary 2750 N/m) opens the gate on an estimate of about 3000 N/m
    # from 0.92 s and raises the damping; with B_lo = 5 (boundary 3443) it stays shut and the
    # admittance keeps its own 20 N s/m, as the run without a stabilizer does. Measured: largest
    # estimate 2991.5 and 2995.5 N/m, damping 37.8 and 20 N s/m, the same for q0 offsets up to 3e-12 rad.
    spring, damped = run_ur5_sensor_cell("lag_damping", 0.0), run_ur5_sensor_cell("lag_damping", 5.0)
    assert spring.logs["lag_stiffness"].max() == pytest.approx(damped.logs["lag_stiffness"].max(), rel=0.05)
    assert 2750.0 < damped.logs["lag_stiffness"].max() < 3443.0
    assert spring.logs["lag_model"].max() == 1.0 and damped.logs["lag_model"].max() == 0.0
    gains = damped.logs["admittance_gains"]
    assert np.all(gains[gains.shape[0] // 2:] == 20.0)
    assert spring.logs["admittance_gains"][gains.shape[0] // 2:].max() > 30.0


def test_the_boundaries_script_brackets_the_models_boundary():
    import importlib.util

    spec = importlib.util.spec_from_file_location("hand_damping_boundaries", "scripts/hand_damping_boundaries.py")
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    lag = sensor_lag(30.0, 1000.0)
    k = script.boundary(20.0, 20.0, lag, 5.0)
    step = (1e6 / 10.0) ** (1 / 3999)  # the grid's ratio between neighbours
    assert coupled_loop_unstable(k, 20.0, 20.0, 100.0, lag, 1e-3, hand_damping=5.0)
    assert not coupled_loop_unstable(k / step, 20.0, 20.0, 100.0, lag, 1e-3, hand_damping=5.0)
    assert 3400.0 < k < 3500.0


def test_sensor_energy_refuses_a_contact_observer_by_name():
    with pytest.raises(ConfigError, match=r"sensor_energy.*contact_observer"):
        sensor_scenario("{admittance: {lag_damping: {contact_observer: true}}}").validate()
    sensor_scenario("{admittance: {lag_damping: {contact_observer: true, sensor_energy: false}}}").validate()


def test_sensor_input_inverts_the_sensors_recursion_sample_by_sample():
    from ftismc_drake.systems.stabilizers.lag_damping import sensor_input

    a = 0.7
    u = np.random.default_rng(3).normal(size=(40, 2))
    y = np.zeros((41, 2))
    for k in range(40):
        y[k + 1] = a * y[k] + (1 - a) * u[k]  # force_sensor.py's low-pass
    given = np.array([sensor_input(y[k + 1], y[k], a) for k in range(40)])
    np.testing.assert_allclose(given, u, rtol=0, atol=1e-13)
    assert not np.allclose(sensor_input(y[2], y[1], 0.5), u[1])  # the pole matters
