"""The modules added with the stabilizers, the torque-rate limiter, the LCM station, the table
contact and the fixed-time observer, against independent statements (issue 23, second round;
docs/testing.md): each law's recurrence written out here (not the module's helper), closed forms
(a moving average of a circle, the URED's gains and roots), scipy for the trapezoidal energy,
and each decision rule on both sides of its boundary, from the first sample."""

import math
from types import SimpleNamespace

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial
from scipy.integrate import cumulative_trapezoid

from ftismc_drake.runs.certificate import certificate, classify, oscillation_index, smoothed_speed, window_rms
from ftismc_drake.systems.stabilizers.instability_index import (
    InstabilityIndex,
    InstabilityIndexParams,
    spectral_fraction,
)
from ftismc_drake.systems.stabilizers.passivity import PassivityController, PassivityParams, PortVelocity, passivity_step
from ftismc_drake.systems.stabilizers.variable_admittance import (
    AdaptiveParams,
    EnergyTankParams,
    VariableAdmittance,
    adapt_damping,
    tank_step,
)
from ftismc_drake.systems.task_space import TaskSelection
from ftismc_drake.util.validation import ConfigError

H = 1e-3
TASK = TaskSelection("ee", (0.0, 0.0, 0.0), ("x", "z"), (0.0, 0.0))
L1 = L2 = 0.3  # the two-link model's lengths (eq 31-35)


def two_link_jacobian(q):
    """eq 35_1's J of the two-link arm in the x-z plane, written out."""
    s1, c1, s12, c12 = math.sin(q[0]), math.cos(q[0]), math.sin(q[0] + q[1]), math.cos(q[0] + q[1])
    return np.array([[-L1 * s1 - L2 * s12, -L2 * s12], [L1 * c1 + L2 * c12, L2 * c12]])


def two_link():
    from ftismc_drake.arms.plant import make_model_plant

    return make_model_plant("two_link.sdf")


def run_sampled(system, inputs, samples):
    """Fix `inputs` (port name -> value) on `system`, advance to the middle of each of the first
    `samples` periods and return its context after each (a callable gets the list)."""
    context = system.CreateDefaultContext()
    for name, value in inputs.items():
        system.GetInputPort(name).FixValue(context, value)
    sim = Simulator(system, context)
    sim.Initialize()
    for k in range(samples):
        sim.AdvanceTo((k + 0.5) * H)
        yield context


# --- passivity observer and controller (Hannaford and Ryu 2002; Ryu et al. 2004) ---------------

def test_passivity_acts_only_below_zero_energy_and_above_the_minimum_speed():
    f, v = np.array([-1.0, 0.0]), np.array([0.5, 0.0])
    # Energy exactly 0 after the sample: not a deficit, no damping.
    w, alpha = passivity_step(0.5e-3, f, v, H, 500.0, 1e-4)
    assert w == 0.0 and alpha == 0.0
    # The speed exactly at min_speed (|v|^2 = min_speed^2, both 0.25): no damping; just above: damping.
    _, alpha = passivity_step(-1.0, np.zeros(1), np.array([0.5]), H, 500.0, 0.5)
    assert alpha == 0.0
    _, alpha = passivity_step(-1.0, np.zeros(1), np.array([0.5 + 1e-9]), H, 500.0, 0.5)
    assert alpha == 500.0
    # A damping that needs exactly the cap: the whole deficit is dissipated.
    # W = -0.25 mJ at |v|^2 = 0.25 -> alpha = 0.25e-3 / (1e-3 * 0.25) = 1 N s/m = the cap.
    w, alpha = passivity_step(0.0, np.array([-0.5, 0.0]), np.array([0.5, 0.0]), H, 1.0, 1e-4)
    assert alpha == pytest.approx(1.0) and w == pytest.approx(0.0, abs=1e-18)


def test_passivity_controller_samples_against_the_hand_recurrence():
    # Two axes, the power summed over both: f . v = -2 * 0.3 + 1 * 0.4 = -0.2 W, |v|^2 = 0.25.
    # W_0 = -0.2 mJ -> alpha_0 = 0.2e-3 / (1e-3 * 0.25) = 0.8 N s/m, W back to 0, every sample.
    f, v = np.array([-2.0, 1.0]), np.array([0.3, 0.4])
    pc = PassivityController(2, H, PassivityParams(max_damping=0.5))
    w = 0.0
    for k, ctx in enumerate(run_sampled(pc, {"force": f, "velocity": v}, 4)):
        # the cap 0.5 N s/m dissipates 1e-3 * 0.5 * 0.25 = 0.125 mJ of the 0.2 mJ asked each sample
        w = w - 0.2e-3 + 0.125e-3
        assert pc.GetOutputPort("damping").Eval(ctx)[0] == 0.5, k
        assert pc.GetOutputPort("energy").Eval(ctx)[0] == pytest.approx(w, rel=1e-9, abs=1e-15), k
        np.testing.assert_allclose(pc.GetOutputPort("force").Eval(ctx), f - 0.5 * v, rtol=1e-15)
    assert w == pytest.approx(-4 * 0.075e-3)


def test_passivity_checks_on_both_sides():
    PassivityParams(max_damping=1e-9, min_speed=0.0).validate("p")  # zero speed threshold allowed
    with pytest.raises(ConfigError, match=r"^p\.min_speed"):
        PassivityParams(min_speed=-1e-12).validate("p")
    with pytest.raises(ConfigError, match=r"^p\.max_damping"):
        PassivityParams(max_damping=0.0).validate("p")
    with pytest.raises(ValueError, match="PassivityController.period"):
        PassivityController(2, 0.0, PassivityParams())
    PassivityController(2, 1e-9, PassivityParams())


def test_passivity_ports_and_their_sizes():
    pc = PassivityController(3, H, PassivityParams())
    assert {pc.get_input_port(i).get_name(): pc.get_input_port(i).size() for i in range(pc.num_input_ports())} == {
        "force": 3, "velocity": 3}
    assert {pc.get_output_port(i).get_name(): pc.get_output_port(i).size() for i in range(pc.num_output_ports())} == {
        "force": 3, "energy": 1, "damping": 1}


def test_stabilizer_defaults_are_the_documented_ones():
    # docs/stability.md's parameter lists (the critical index recalibrated to 3.5 there); the
    # index's are fzi's stability_observer.py values.
    assert (PassivityParams().max_damping, PassivityParams().min_speed) == (500.0, 1e-4)
    p = InstabilityIndexParams()
    assert (p.samples, p.crossover_hz, p.forgetting, p.force_scale, p.rms_samples, p.taper) == (128, 20.0, 0.99, 100.0, 25, True)
    a = AdaptiveParams()
    assert (a.critical_index, a.max_damping_ratio, a.rise_time, a.fall_time, a.scale_mass) == (3.5, 10.0, 0.02, 2.0, True)
    t = EnergyTankParams()
    assert (t.initial, t.minimum, t.maximum) == (1.0, 0.01, 2.0)


def test_port_velocity_is_the_closed_form_jacobian_times_v():
    pv = PortVelocity(two_link(), TASK)
    ctx = pv.CreateDefaultContext()
    q, v = np.array([0.4, 1.9]), np.array([0.3, -0.5])
    pv.GetInputPort("plant_state").FixValue(ctx, np.concatenate([q, v]))
    np.testing.assert_allclose(pv.GetOutputPort("velocity").Eval(ctx), two_link_jacobian(q) @ v, rtol=1e-12, atol=1e-14)


def test_port_velocity_on_the_panda_is_the_rate_of_the_task_position():
    # n = 7 (the state port is 2n = 14, not n^2): xdot = d/dt x(q + v t) by a central difference.
    from ftismc_drake.arms.plant import make_model_plant
    from ftismc_drake.station.scenario import load_scenario
    from ftismc_drake.station.station import task_selection
    from ftismc_drake.systems.task_space import TaskKinematics

    s = load_scenario("panda.yaml")
    model = make_model_plant(s.arm.model)
    task = task_selection(s, model)
    pv = PortVelocity(model, task)
    assert pv.GetInputPort("plant_state").size() == 14
    kin = TaskKinematics(model, task)
    q, v = np.asarray(s.arm.q0) + 0.1, np.linspace(-0.3, 0.3, 7)
    ctx = pv.CreateDefaultContext()
    pv.GetInputPort("plant_state").FixValue(ctx, np.concatenate([q, v]))
    dt = 1e-6
    rate = (kin.position(q + v * dt) - kin.position(q - v * dt)) / (2 * dt)
    np.testing.assert_allclose(pv.GetOutputPort("velocity").Eval(ctx), rate, rtol=0, atol=1e-8)


# --- the instability index (Dimeas and Aspragathos 2016) ---------------------------------------

def test_index_params_on_both_sides_of_each_limit():
    ok = dict(samples=8, crossover_hz=499.0, forgetting=0.5, force_scale=1.0, rms_samples=8)
    InstabilityIndexParams(**ok).validate("i", 1000.0)
    InstabilityIndexParams(**{**ok, "rms_samples": 1}).validate("i", 1000.0)
    with pytest.raises(ConfigError, match=r"^i\.crossover_hz: must be below the Nyquist rate 500.0 Hz, got 500.0$"):
        InstabilityIndexParams(**{**ok, "crossover_hz": 500.0}).validate("i", 1000.0)
    for field, bad in [("samples", 7), ("crossover_hz", 600.0), ("crossover_hz", 0.0), ("forgetting", 0.0),
                       ("forgetting", 1.0), ("force_scale", 0.0), ("rms_samples", 0), ("rms_samples", 9)]:
        with pytest.raises(ConfigError, match=rf"^i\.{field}"):
            InstabilityIndexParams(**{**ok, field: bad}).validate("i", 1000.0)
    InstabilityIndexParams(**{**ok, "crossover_hz": 600.0}).validate("i")  # no rate: no Nyquist check
    with pytest.raises(ValueError, match="InstabilityIndex.period"):
        InstabilityIndex(1, 0.0, InstabilityIndexParams())


def test_spectral_fraction_counts_bins_strictly_above_the_crossover_and_drops_dc_and_nyquist():
    n = 16
    t = np.arange(n) * H
    bin3 = 3 / (n * H)  # 187.5 Hz: a tone on bin 3
    tone = np.sin(2 * math.pi * bin3 * t)[:, None]
    assert spectral_fraction(tone, H, bin3)[0] == pytest.approx(0.0, abs=1e-12)  # at the crossover: not above it
    assert spectral_fraction(tone, H, bin3 * (1 - 1e-9))[0] == pytest.approx(1.0, abs=1e-12)
    # DC and the Nyquist bin (+1, -1, ...) are left out: nothing left, a fraction of 0.
    assert spectral_fraction((2.0 + (-1.0) ** np.arange(n))[:, None], H, 1.0)[0] == 0.0
    # An odd window keeps its highest bin (n // 2 = 4 of 9 is not Nyquist).
    t9 = np.arange(9) * H
    top = np.cos(2 * math.pi * 4 / (9 * H) * t9)[:, None]
    assert spectral_fraction(top, H, 300.0)[0] == pytest.approx(1.0, abs=1e-12)
    # The taper is Hann's 0.5 - 0.5 cos(2 pi k / (N - 1)); two axes, each its own spectrum.
    rng = np.random.default_rng(5)
    x = rng.normal(size=(n, 2))
    hann = 0.5 - 0.5 * np.cos(2 * math.pi * np.arange(n) / (n - 1))
    for axis in range(2):
        amp = np.abs(np.fft.fft(x[:, axis] * hann))[1:8]
        freq = np.arange(1, 8) / (n * H)
        expected = amp[freq > 100.0].sum() / amp.sum()
        assert spectral_fraction(x, H, 100.0, taper=True)[axis] == pytest.approx(expected, rel=1e-12)


def test_index_system_first_samples_and_the_largest_axis():
    # Axis 0: a 250 Hz square wave of +-3 N; axis 1 a constant 7 N, whose step into the zeroed
    # window leaks into every bin at first and then leaves it. N = 8, p = 4, no taper.
    p = InstabilityIndexParams(samples=8, crossover_hz=200.0, forgetting=0.9, force_scale=2.0, rms_samples=4, taper=False)
    idx = InstabilityIndex(2, H, p)
    wave = [3.0, 3.0, -3.0, -3.0] * 4
    ctx = idx.CreateDefaultContext()
    port = idx.GetInputPort("force")
    sim = Simulator(idx, ctx)
    window, expected = np.zeros((8, 2)), np.zeros(2)
    assert idx.GetOutputPort("index").Eval(ctx)[0] == 0.0  # before the first sample
    leader = set()
    for k, f in enumerate(wave):
        port.FixValue(ctx, [f, 7.0])
        sim.AdvanceTo(k * H + 0.5 * H)  # the sample at k h reads f
        window = np.vstack([window[1:], [f, 7.0]])
        for axis in range(2):
            amp = np.abs(np.fft.fft(window[:, axis]))[1:4]
            high = amp[np.fft.fftfreq(8, H)[1:4] > 200.0].sum()
            drive = (high / amp.sum() if amp.sum() else 0.0) * math.sqrt(np.mean(window[-4:, axis] ** 2)) / 2.0
            expected[axis] = drive + 0.9 * expected[axis]
        assert idx.GetOutputPort("index").Eval(ctx)[0] == pytest.approx(expected.max(), rel=1e-12, abs=1e-15), k
        leader.add(int(np.argmax(expected)))
    assert leader == {0, 1}  # each axis is the largest for a while: the output is their maximum


# --- adaptive admittance and the energy tank (Ferraguti et al. 2019) ---------------------------

def test_adaptive_and_tank_params_on_both_sides():
    AdaptiveParams(max_damping_ratio=1.0).validate("a")
    for field, bad in [("max_damping_ratio", 1.0 - 1e-9), ("critical_index", 0.0), ("rise_time", 0.0), ("fall_time", 0.0)]:
        with pytest.raises(ConfigError, match=rf"^a\.{field}"):
            AdaptiveParams(**{field: bad}).validate("a")
    for ok in (dict(initial=0.5, minimum=0.5, maximum=1.0), dict(initial=1.0, minimum=0.5, maximum=1.0),
               dict(initial=0.0, minimum=0.0, maximum=1e-9)):
        EnergyTankParams(**ok).validate("t")
    for field, bad in [("minimum", dict(initial=1.0, minimum=1.0, maximum=1.0)), ("minimum", dict(minimum=-1e-9)),
                       ("initial", dict(initial=0.5 - 1e-9, minimum=0.5, maximum=1.0)),
                       ("initial", dict(initial=1.0 + 1e-9, minimum=0.5, maximum=1.0)), ("maximum", dict(maximum=-1.0))]:
        with pytest.raises(ConfigError, match=rf"^t\.{field}"):
            EnergyTankParams(**bad).validate("t")


def test_variable_admittance_refuses_bad_gains_in_one_line():
    args = dict(mass=[1.0, 2.0], damping=[3.0, 4.0], stiffness=[0.0, 5.0], period=H, params=AdaptiveParams())
    VariableAdmittance(**args)  # zero stiffness is allowed
    for bad, words in [(dict(damping=[3.0]), "damping0"), (dict(stiffness=[1.0]), "stiffness"),
                       (dict(damping=[3.0, 4.0, 5.0]), "damping0"),
                       (dict(stiffness=[1.0, 2.0, 3.0]), "stiffness"),
                       (dict(mass=[1.0, 0.0]), "mass, damping"), (dict(damping=[3.0, 0.0]), "mass, damping"),
                       (dict(damping=[3.0, -0.5]), "mass, damping"),
                       (dict(period=0.0), "period"), (dict(params=AdaptiveParams(rise_time=0.0)), "rise_time"),
                       (dict(tank=EnergyTankParams(initial=3.0)), "tank.initial")]:
        with pytest.raises(ValueError, match=words):
            VariableAdmittance(**{**args, **bad})


def test_damping_at_the_critical_index_returns_towards_nominal():
    p = AdaptiveParams(critical_index=0.5, max_damping_ratio=4.0, rise_time=0.01, fall_time=0.1)
    b = adapt_damping(np.array([30.0]), np.array([10.0]), 0.5, H, p)  # at the boundary: falls
    assert b[0] == pytest.approx(10.0 + 20.0 * math.exp(-H / 0.1), rel=1e-15)
    b = adapt_damping(np.array([30.0]), np.array([10.0]), 0.5 + 1e-12, H, p)  # beyond: rises to 40
    assert b[0] == pytest.approx(40.0 - 10.0 * math.exp(-H / 0.01), rel=1e-15)


def test_tank_pays_exactly_down_to_its_floor_and_sums_the_axes():
    p = EnergyTankParams(initial=1.0, minimum=0.25, maximum=2.0)
    xi_dot = np.array([1.0, 2.0])
    # cost = (0.5 * 1 + 0.25 * 4) / 2 = 0.75 J: from 1.0 J the tank lands exactly on its floor.
    tank, mass = tank_step(1.0, np.array([1.0, 1.0]), np.array([1.5, 1.25]), np.zeros(2), xi_dot, H, p)
    assert tank == 0.25 and mass.tolist() == [1.5, 1.25]
    tank, mass = tank_step(1.0 - 1e-12, np.array([1.0, 1.0]), np.array([1.5, 1.25]), np.zeros(2), xi_dot, H, p)
    assert tank == 1.0 - 1e-12 and mass.tolist() == [1.0, 1.0]  # a hair short: refused, the mass held
    # Fill h sum(b_i xi_dot_i^2) = 1e-3 (3 * 1 + 5 * 4) = 23 mJ, below the maximum.
    tank, _ = tank_step(1.0, np.ones(2), np.ones(2), np.array([3.0, 5.0]), xi_dot, H, p)
    assert tank == pytest.approx(1.023, rel=1e-15)
    # At the maximum it does not fill; just below it fills up to the maximum and no further.
    assert tank_step(2.0, np.ones(2), np.ones(2), np.array([3.0, 5.0]), xi_dot, H, p)[0] == 2.0
    assert tank_step(2.0 - 1e-3, np.ones(2), np.ones(2), np.array([3.0, 5.0]), xi_dot, H, p)[0] == 2.0
    # A full tank still pays a mass increase (0.5 * 0.1 * 1 = 50 mJ), then is no longer full and
    # fills by the 23 mJ: 2 - 0.05 + 0.023.
    tank, mass = tank_step(2.0, np.ones(2), np.array([1.1, 1.0]), np.array([3.0, 5.0]), xi_dot, H, p)
    assert mass[0] == 1.1 and tank == pytest.approx(1.973, rel=1e-14)


def _admittance(tank=None, scale_mass=True, index=10.0, desired=(0.1, 0.2, 0.3), force=4.0):
    m0, b0, k = 2.0, 4.0, 100.0
    adm = VariableAdmittance([m0], [b0], [k], H, AdaptiveParams(rise_time=0.01, scale_mass=scale_mass), tank)
    inputs = {"desired": np.array(desired), "force": np.array([force]), "index": np.array([index])}
    return adm, inputs, (m0, b0, k)


def test_variable_admittance_first_samples_by_hand():
    adm, inputs, (m0, b0, k) = _admittance()
    ctx = adm.CreateDefaultContext()
    for name, value in inputs.items():
        adm.GetInputPort(name).FixValue(ctx, value)
    # t = 0, before any sample: xi = xi_dot = 0, so the reference is x_d + [0, 0, f / k_m].
    np.testing.assert_allclose(adm.GetOutputPort("reference").Eval(ctx), [0.1, 0.2, 0.3 + 4.0 / 2.0], rtol=1e-15)
    assert adm.GetOutputPort("tank").Eval(ctx)[0] == 0.0
    sim = Simulator(adm, ctx)
    sim.AdvanceTo(0.5 * H)
    # The first sample (t = 0): b_0 = 40 + (4 - 40) e^{-h / 0.01}; k_m = m0 b / b0 (the ratio kept).
    b = 40.0 + (4.0 - 40.0) * math.exp(-H / 0.01)
    np.testing.assert_allclose(adm.GetOutputPort("gains").Eval(ctx), [m0 * b / b0, b], rtol=1e-14)
    # Between samples the filter is eq 10 with the held gains: xi'' = (f - b xi' - k xi) / k_m.
    x = ctx.get_continuous_state_vector().CopyToVector()
    ref = adm.GetOutputPort("reference").Eval(ctx)
    np.testing.assert_allclose(ref, [0.1 + x[0], 0.2 + x[1], 0.3 + (4.0 - b * x[1] - k * x[0]) / (m0 * b / b0)], rtol=1e-13)
    assert x[1] > 0.0  # the force has moved it


def test_variable_admittance_without_mass_scaling_keeps_the_mass():
    adm, inputs, (m0, b0, _) = _admittance(scale_mass=False)
    for ctx in run_sampled(adm, inputs, 3):
        pass
    b = 4.0
    for _ in range(3):
        b = 40.0 + (b - 40.0) * math.exp(-H / 0.01)
    np.testing.assert_allclose(adm.GetOutputPort("gains").Eval(ctx), [m0, b], rtol=1e-14)


def test_variable_admittance_tank_output_pays_and_fills_sample_by_sample():
    tank = EnergyTankParams(initial=0.5, minimum=0.0, maximum=10.0)
    adm, inputs, (m0, b0, _) = _admittance(tank=tank)
    ctx = adm.CreateDefaultContext()
    for name, value in inputs.items():
        adm.GetInputPort(name).FixValue(ctx, value)
    sim = Simulator(adm, ctx)
    sim.AdvanceTo(0.5 * H)
    # At t = 0 xi_dot = 0: the first raise of the mass is free and nothing fills.
    b = 40.0 + (4.0 - 40.0) * math.exp(-H / 0.01)
    assert adm.GetOutputPort("tank").Eval(ctx)[0] == 0.5
    assert adm.GetOutputPort("gains").Eval(ctx)[0] == pytest.approx(m0 * b / b0, rel=1e-14)
    energy = 0.5
    for k in (1, 2, 3):
        sim.AdvanceTo(k * H)  # the sample at k h is pending: the state still holds sample k-1's gains
        xi_dot = ctx.get_continuous_state_vector().CopyToVector()[1]
        mass = adm.GetOutputPort("gains").Eval(ctx)[0]
        sim.AdvanceTo((k + 0.5) * H)
        b = 40.0 + (b - 40.0) * math.exp(-H / 0.01)
        new_mass = m0 * b / b0
        energy = energy - 0.5 * (new_mass - mass) * xi_dot ** 2 + H * b * xi_dot ** 2
        g = adm.GetOutputPort("gains").Eval(ctx)
        np.testing.assert_allclose(g, [new_mass, b], rtol=1e-14)
        assert adm.GetOutputPort("tank").Eval(ctx)[0] == pytest.approx(energy, rel=1e-12), k
    assert energy != 0.5 and xi_dot > 0.0


# --- the stability certificate (runs/certificate.py) ---------------------------------------------

BOUNDS = SimpleNamespace(peak_speed=1.0, final_speed=0.5, settled_speed=0.01, growth=2.0, energy_tolerance=0.1)


@pytest.mark.parametrize("peak, before, last, verdict", [
    (1.0, 0.1, 0.1, "decaying"), (1.0 + 1e-12, 0.1, 0.1, "unstable"),       # the peak bound, at and beyond
    (0.9, 0.4, 0.5, "decaying"), (0.9, 0.4, 0.5 + 1e-12, "unstable"),       # the final speed
    (0.9, 0.001, 0.01, "unstable"), (0.9, 0.001, 0.01 - 1e-12, "settled"),  # settled below it only
    (0.9, 0.1, 0.2, "decaying"), (0.9, 0.1, 0.2 + 1e-12, "unstable"),       # growth: last > growth * before
    (0.9, 0.1, float("nan"), "unstable"), (0.9, 0.1, float("inf"), "unstable"),
])
def test_classify_at_and_beyond_each_bound(peak, before, last, verdict):
    assert classify(True, peak, before, last, BOUNDS) == verdict
    assert classify(False, peak, before, last, BOUNDS) == "unstable"


def test_smoothed_speed_of_a_circle_is_the_moving_averages_closed_form():
    # x = r (cos wt, sin wt) on a 1 ms grid: a 20-sample moving average scales it by the
    # Dirichlet factor D = sin(w m h / 2) / (m sin(w h / 2)) (m = 20) and the central difference
    # by sin(w h) / h, so the interior speed is r D sin(w h) / h: a constant, here 0.88 r w.
    h, r = 1e-3, 0.05
    w = math.pi / (2 * 20 * h)  # w m h / 2 = pi / 4
    t = np.arange(0.0, 0.5, h)
    x = r * np.vstack([np.cos(w * t), np.sin(w * t)])
    speed = smoothed_speed(t, x)
    m = 20
    expected = r * math.sin(w * m * h / 2) / (m * math.sin(w * h / 2)) * math.sin(w * h) / h
    np.testing.assert_allclose(speed[30:-30], expected, rtol=1e-9)
    assert expected < 0.9 * r * w
    # A run shorter than the smoothing window averages over all of it.
    short = smoothed_speed(t[:5], x[:, :5])
    assert short.shape == (5,) and np.all(np.isfinite(short))


def test_window_rms_is_over_lo_inclusive_to_hi_exclusive():
    t = np.array([0.0, 1.0, 2.0, 3.0])
    speed = np.array([1.0, 2.0, 3.0, 4.0])
    assert window_rms(t, speed, 1.0, 3.0) == pytest.approx(math.sqrt((4.0 + 9.0) / 2))
    assert window_rms(t, speed, 1.0 + 1e-9, 3.0 + 1e-9) == pytest.approx(math.sqrt((9.0 + 16.0) / 2))
    assert math.isnan(window_rms(t, speed, 3.5, 4.0))


def test_oscillation_index_of_a_short_run_and_its_default_parameters():
    assert oscillation_index(np.array([0.0]), np.ones((2, 1))) == 0.0
    t = np.arange(400) * H
    force = np.vstack([30.0 * np.sin(2 * math.pi * 125.0 * t), np.zeros_like(t)])
    default = oscillation_index(t, force)
    assert default == pytest.approx(oscillation_index(t, force, InstabilityIndexParams()), rel=1e-15)
    assert default > 0.0
    # It is the online detector's peak, from the first sample (the window starts with zeros).
    p = InstabilityIndexParams()
    idx = InstabilityIndex(2, H, p)
    window, index, peak = np.zeros((p.samples, 2)), np.zeros(2), 0.0
    for k in range(t.size):
        window, index = idx.step(window, index, force[:, k])
        peak = max(peak, float(index.max()))
    assert default == pytest.approx(peak, rel=1e-12)


def _run(amplitude=0.1, decay=1.0, end=3.0, h=1e-3):
    """A circle of radius amplitude e^{-decay t} at 1 Hz, logged every h up to end."""
    t = np.arange(0.0, end + 0.5 * h, h)
    a = amplitude * np.exp(-decay * t)
    w = 2 * math.pi  # 1 Hz: the 20 ms average barely touches it
    x = np.vstack([a * np.cos(w * t), a * np.sin(w * t)])
    xdot = np.gradient(x, h, axis=1)
    force = np.vstack([0.1 * np.sin(3 * t), -0.2 + 0.0 * t])
    return t, x, xdot, force


def test_certificate_numbers_against_an_independent_recomputation():
    t, x, xdot, force = _run()
    v = 0.5 * xdot  # the port's velocity, when it is not xdot
    tank = np.array([0.7, 0.3, 0.9])
    out = certificate(t, x, xdot, force, True, 3.0, BOUNDS, tank=tank, power_velocity=v)
    energy = cumulative_trapezoid(np.sum(force * v, axis=0), t, initial=0.0)
    assert out["passivity_margin_J"] == pytest.approx(energy.min(), rel=1e-12)
    assert out["absorbed_energy_J"] == pytest.approx(energy[-1], rel=1e-12)
    assert out["peak_speed_m_s"] == pytest.approx(np.max(np.hypot(*xdot)), rel=1e-15)
    assert out["peak_force_N"] == pytest.approx(np.max(np.hypot(*force)), rel=1e-15)
    speed = smoothed_speed(t, x)
    before = math.sqrt(np.mean(speed[(t >= 1.0) & (t < 2.0)] ** 2))
    last = math.sqrt(np.mean(speed[(t >= 2.0) & (t < 2.98)] ** 2))
    assert out["speed_before_m_s"] == pytest.approx(before, rel=1e-12)
    assert out["speed_last_m_s"] == pytest.approx(last, rel=1e-12)
    assert out["growth"] == pytest.approx(last / before, rel=1e-12)
    # the decay e^{-t} over one second: the RMS speeds are e^{-1} apart, to the windows' rounding
    assert out["growth"] == pytest.approx(math.exp(-1.0), rel=0.02)
    assert out["tank_min_J"] == 0.3
    assert out["oscillation_index"] == pytest.approx(oscillation_index(t, force), rel=1e-15)
    assert out["verdict"] == "decaying" and out["holds"] is True
    # Without power_velocity the port's power is f . xdot.
    plain = certificate(t, x, xdot, force, True, 3.0, BOUNDS)
    assert plain["passivity_margin_J"] == pytest.approx(
        cumulative_trapezoid(np.sum(force * xdot, axis=0), t, initial=0.0).min(), rel=1e-12)
    assert "tank_min_J" not in plain and "tank_min_J" not in certificate(t, x, xdot, force, True, 3.0, BOUNDS, tank=np.array([]))


def test_certificate_holds_on_both_sides_of_the_energy_tolerance_and_of_completion():
    t, x, xdot, _ = _run()
    # A constant power -P from the start: E(t) = -P t, margin -3 P at t = 3 s; it holds with a
    # tolerance of exactly -margin, not with one a hair smaller.
    force = np.vstack([np.full(t.size, -0.1 / 3.0), np.zeros(t.size)])
    ones = np.vstack([np.ones(t.size), np.zeros(t.size)])
    margin = certificate(t, x, xdot, force, True, 3.0, BOUNDS, power_velocity=ones)["passivity_margin_J"]
    assert margin == pytest.approx(-0.1, rel=1e-9)
    for tolerance, holds in ((-margin, True), (-margin * (1 - 1e-12), False)):
        bounds = SimpleNamespace(**{**vars(BOUNDS), "energy_tolerance": tolerance})
        out = certificate(t, x, xdot, force, True, 3.0, bounds, power_velocity=ones)
        assert out["holds"] is holds and out["verdict"] == "decaying"
    force = np.zeros((2, t.size))
    assert certificate(t, x, xdot, force, False, 3.0, BOUNDS)["verdict"] == "unstable"
    # A log that ends 1 us short of the end counts as complete, 2 us short does not.
    assert certificate(t, x, xdot, force, True, 3.0 + 1e-6, BOUNDS)["verdict"] == "decaying"
    assert certificate(t, x, xdot, force, True, 3.0 + 2e-6, BOUNDS)["verdict"] == "unstable"
    empty = certificate(np.zeros(0), np.zeros((2, 0)), np.zeros((2, 0)), np.zeros((2, 0)), True, 0.0, BOUNDS)
    assert empty["verdict"] == "unstable" and empty["peak_speed_m_s"] is None and empty["passivity_margin_J"] == 0.0
    # A motion that grows: the same circle with e^{+t}.
    t, x, xdot, force = _run(amplitude=0.001, decay=-1.0)
    grow = certificate(t, x, xdot, np.zeros((2, t.size)), True, 3.0, SimpleNamespace(**{**vars(BOUNDS), "growth": 1.0}))
    assert grow["growth"] == pytest.approx(math.e, rel=0.02) and grow["verdict"] == "unstable"


# --- the fixed-time force observer (Cruz-Zavala, Moreno and Fridman 2011) ----------------------

from ftismc_drake.systems.sensing import fixed_time_observer as fto  # noqa: E402


def test_ured_gains_by_hand_and_the_roots_they_place():
    l1, l2 = fto.ured_gains(200.0)
    assert l2 == pytest.approx(440.0, rel=1e-15) and l1 == pytest.approx(2.5 * math.sqrt(440.0), rel=1e-15)
    roots = np.sort(np.linalg.eigvals(np.array([[-l1, 1.0], [-l2, 0.0]])).real)
    np.testing.assert_allclose(roots, [-2.0 * math.sqrt(440.0), -math.sqrt(440.0) / 2.0], rtol=1e-12)
    # lambda2 / 2 exceeds the rate bound L by 10 %
    assert l2 / 2 == pytest.approx(1.1 * 200.0)


def test_phi1_phi2_and_the_bounds_by_hand():
    # e = 4, mu = 0.5: phi1 = 2 (1 + 2) = 6; phi2 = 1/2 + 2 (0.5) 4 + 1.5 (0.25) 16 = 10.5; odd in e.
    np.testing.assert_allclose(fto.phi1(np.array([4.0, -4.0, 0.0, 0.25]), 0.5), [6.0, -6.0, 0.0, 0.5 * (1 + 0.125)], rtol=1e-15)
    np.testing.assert_allclose(fto.phi2(np.array([4.0, -4.0, 0.0]), 0.5), [10.5, -10.5, 0.0], rtol=1e-15)
    assert fto.step_time_bound(-3.0, 440.0) == pytest.approx(6.0 / 440.0, rel=1e-15)
    assert fto.uniform_step_time_bound(16.0, 4.0) == pytest.approx(
        (2 * math.pi + math.log(7.0) / (3 * math.sqrt(3.0))) / (2.0 * 2.0), rel=1e-15)
    # Cardano's root s >= 0 of s + mu s^3 = y
    for y, mu in ((0.0, 1.0), (1e-6, 10.0), (0.7, 0.3), (50.0, 2.0), (1e4, 1e-3)):
        s = fto._sqrt_abs_e(y, mu)
        assert s >= 0.0 and s + mu * s ** 3 == pytest.approx(y, rel=1e-9, abs=1e-15)


def test_step_convergence_time_against_a_tight_integration():
    # The real-time error dynamics e' = eps - l1 phi1(e), eps' = -l2 phi2(e) from (0, step):
    # RK4 at 0.2 us, phi written out here; the time of the last sign change of eps before it
    # stays below 1e-6 step is the convergence time, within a few steps of the quadrature's.
    l1, l2 = fto.ured_gains(200.0)
    mu = 10.0

    def p1(e):
        return math.copysign(math.sqrt(abs(e)) * (1 + mu * abs(e)), e)

    def p2(e):
        return math.copysign(0.5, e) + 2 * mu * e + 1.5 * mu * mu * abs(e) * e if e else 0.0

    def f(e, eps):
        return eps - l1 * p1(e), -l2 * p2(e)

    step = 5.0
    T = fto.step_convergence_time(step, l2, mu)
    dt, e, eps, t = 2e-7, 0.0, step, 0.0
    while abs(eps) > 1e-4 * step and t < 3 * T:
        k1 = f(e, eps)
        k2 = f(e + dt / 2 * k1[0], eps + dt / 2 * k1[1])
        k3 = f(e + dt / 2 * k2[0], eps + dt / 2 * k2[1])
        k4 = f(e + dt * k3[0], eps + dt * k3[1])
        e += dt / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        eps += dt / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        t += dt
    assert t == pytest.approx(T, rel=0.01), (t, T)


def _held_observer(tau_ext, known=None, samples=6):
    """The observer on the two-link model held at q0 (v = 0, so p = 0) with tau = -tau_g - tau_ext:
    the torque it cannot explain is tau_ext. Returns [(t, residual, force)] in mid-sample."""
    plant = two_link()
    q0 = np.array([0.5236, 2.0944])
    ctx = plant.CreateDefaultContext()
    plant.SetPositions(ctx, q0)
    g = plant.CalcGravityGeneralizedForces(ctx)
    obs = fto.FixedTimeForceObserver(plant, TASK, 200.0, 10.0, H, with_known_torque=known is not None)
    c = obs.CreateDefaultContext()
    obs.GetInputPort("plant_state").FixValue(c, np.concatenate([q0, [0.0, 0.0]]))
    obs.GetInputPort("generalized_force").FixValue(c, -g - tau_ext)
    if known is not None:
        obs.GetInputPort("known_torque").FixValue(c, known)
    sim = Simulator(obs, c)
    out = []
    for k in range(samples):
        sim.AdvanceTo((k + 0.5) * H)
        out.append((c.get_time(), obs.GetOutputPort("residual").Eval(c).copy(), obs.GetOutputPort("force_estimate").Eval(c).copy()))
    return q0, out


def test_fixed_time_observer_first_samples_by_hand():
    l1, l2 = 2.5 * math.sqrt(440.0), 440.0
    mu = 10.0
    tau_ext = np.array([3.0, -1.5])
    for known in (None, np.array([1.0, 0.5])):
        q0, out = _held_observer(tau_ext, known)
        unexplained = tau_ext - (known if known is not None else 0.0)
        # t = 0 starts the samples (h = 0): nothing moves; then, with p = 0:
        # p_bar = p_hat + h (-unexplained + d_hat), e = -p_bar, p_hat = p_bar + h l1 phi1(e),
        # d_hat += h l2 phi2(e).
        p_hat, d_hat = np.zeros(2), np.zeros(2)
        J = two_link_jacobian(q0)
        for k, (t, residual, force) in enumerate(out):
            if k > 0:
                p_bar = p_hat + H * (-unexplained + d_hat)
                e = -p_bar
                a = np.abs(e)
                p_hat = p_bar + H * l1 * np.sign(e) * np.sqrt(a) * (1 + mu * a)
                d_hat = d_hat + H * l2 * (0.5 * np.sign(e) + 2 * mu * e + 1.5 * mu * mu * a * e)
            np.testing.assert_allclose(residual, d_hat, rtol=1e-9, atol=1e-15, err_msg=f"sample {k}")
            np.testing.assert_allclose(force, np.linalg.solve(J.T, d_hat), rtol=1e-9, atol=1e-12)
        assert np.all(out[0][1] == 0.0) and np.all(np.abs(out[-1][1]) > 0.0)
        assert np.all(np.sign(out[-1][1]) == np.sign(unexplained))


def test_fixed_time_observer_ports_and_checks_on_both_sides():
    plant = two_link()
    obs = fto.FixedTimeForceObserver(plant, TASK, 1e-9, 1e-9, 1e-9)
    assert obs.lambda2 == pytest.approx(2.2e-9) and (obs.rate_bound, obs.mu, obs.period) == (1e-9, 1e-9, 1e-9)
    assert obs.num_input_ports() == 2 and obs.GetOutputPort("force_estimate").size() == 2
    assert fto.FixedTimeForceObserver(plant, TASK, 1.0, 1.0, H, with_known_torque=True).GetInputPort("known_torque").size() == 2
    for kwargs, word in [({"rate_bound": math.inf}, "rate_bound"), ({"mu": math.inf}, "mu"), ({"mu": 0.0}, "mu"),
                         ({"period": math.inf}, "period"), ({"period": -H}, "period"), ({"rate_bound": -1.0}, "rate_bound")]:
        with pytest.raises(ValueError, match=word):
            fto.FixedTimeForceObserver(plant, TASK, **{"rate_bound": 1.0, "mu": 1.0, "period": H, **kwargs})


# --- the table contact (systems/contact.py, runs/contact.py) ------------------------------------

def _contact_scene(order=("box", "tool", "other"), k=1e4, depth=1e-3, other_depth=3e-3):
    """A free sphere (the tool, radius 10 mm) resting `depth` into a box whose top is z = 0, and
    another free sphere `other_depth` into it at x = 1 m, compliant point contact of stiffness
    k (2 k a side, in series). `order`: the order the three geometries are registered in (it
    decides which body of a pair is A and which pair comes first in the results)."""
    from pydrake.geometry import AddContactMaterial, Box, ProximityProperties, SceneGraph, Sphere
    from pydrake.math import RigidTransform
    from pydrake.multibody.plant import AddMultibodyPlant, ContactModel, CoulombFriction, MultibodyPlantConfig
    from pydrake.multibody.tree import SpatialInertia

    from ftismc_drake.systems.contact import ContactForceReader

    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlant(MultibodyPlantConfig(time_step=0.0), builder)
    plant.set_contact_model(ContactModel.kPoint)
    props = ProximityProperties()
    AddContactMaterial(dissipation=0.0, point_stiffness=2.0 * k, friction=CoulombFriction(0.5, 0.5), properties=props)
    inertia = SpatialInertia.SolidSphereWithMass(0.1, 0.01)
    tool, other = plant.AddRigidBody("tool", inertia), plant.AddRigidBody("other", inertia)

    shapes = {"box": (plant.world_body(), RigidTransform([0.0, 0.0, -0.5]), Box(4.0, 4.0, 1.0)),
              "tool": (tool, RigidTransform(), Sphere(0.01)), "other": (other, RigidTransform(), Sphere(0.01))}
    for name in order:
        body, pose, shape = shapes[name]
        plant.RegisterCollisionGeometry(body, pose, shape, name, props)
    plant.Finalize()
    reader = builder.AddSystem(ContactForceReader(tool.index()))
    builder.Connect(plant.get_contact_results_output_port(), reader.get_input_port())
    diagram = builder.Build()
    ctx = diagram.CreateDefaultContext()
    pc = plant.GetMyMutableContextFromRoot(ctx)
    plant.SetFreeBodyPose(pc, tool, RigidTransform([0.0, 0.0, 0.01 - depth]))
    plant.SetFreeBodyPose(pc, other, RigidTransform([1.0, 0.0, 0.01 - other_depth]))
    results = plant.get_contact_results_output_port().Eval(pc)
    infos = [results.point_pair_contact_info(i) for i in range(results.num_point_pair_contacts())]
    tool_is_a = any(info.bodyA_index() == tool.index() for info in infos)
    other_first = bool(infos) and tool.index() not in (infos[0].bodyA_index(), infos[0].bodyB_index())
    return reader.get_output_port().Eval(reader.GetMyContextFromRoot(ctx)), (tool_is_a, other_first), len(infos)


def test_contact_reader_is_the_tables_push_on_the_tool_whichever_body_is_a():
    # At rest 1 mm deep at k = 1e4 N/m: 10 N up on the tool; the other sphere (3 mm deep) is not counted.
    seen = set()
    for order in (("box", "tool", "other"), ("tool", "box", "other"), ("other", "box", "tool"), ("other", "tool", "box")):
        out, (tool_is_a, other_first), pairs = _contact_scene(order)
        seen |= {("tool is A", tool_is_a), ("other first", other_first)}
        assert pairs == 2
        np.testing.assert_allclose(out, [0.0, 0.0, 10.0, 1e-3], rtol=1e-9, atol=1e-12, err_msg=str(order))
    # both branches of the reader ran, and a pair without the tool came before the tool's
    assert {("tool is A", True), ("tool is A", False), ("other first", True)} <= seen
    out, _, pairs = _contact_scene(depth=-1e-3)  # the tool 1 mm above the top: only the other touches
    assert pairs == 1 and out.tolist() == [0.0, 0.0, 0.0, 0.0]


def test_contact_scores_at_the_first_sample_and_the_static_rate_boundary():
    from ftismc_drake.runs.contact import STATIC_RATE, contact_scores

    h = 1e-3
    t = np.arange(40) * h
    # In contact from the first sample (an onset at t[0]). Samples 0-9 press in at 1.01 times
    # STATIC_RATE (not static) with f_z = 1e4 depth; samples 10-39 at 0.99 times it (static)
    # with f_z = 3e4 depth: the median of f_z / depth over the static samples is 3e4.
    rate = np.where(t < 10 * h, 1.01, 0.99) * STATIC_RATE
    depth = 1e-3 + np.concatenate([[0.0], np.cumsum(rate[:-1] * h)])
    force = np.vstack([np.full(40, 3.0), np.zeros(40), np.where(t < 10 * h, 1e4, 3e4) * depth])
    out = contact_scores(t, np.vstack([force, depth]))
    assert out["contact_onsets"] == [0.0] and out["contact_fraction"] == 1.0
    assert out["measured_contact_stiffness"] == pytest.approx(3e4, rel=1e-12)
    assert out["peak_contact_force"] == pytest.approx(math.hypot(3.0, 3e4 * depth.max()), rel=1e-12)
    assert out["peak_penetration"] == depth.max()
    t = t[:10]
    # A contact that is always moving has no static sample: no stiffness. Zero depth is no contact.
    moving = contact_scores(t, np.vstack([force[:, :10], 1e-3 + 2 * STATIC_RATE * t]))
    assert moving["measured_contact_stiffness"] is None
    free = contact_scores(t, np.zeros((4, 10)))
    assert free["contact_onsets"] == [] and free["contact_fraction"] == 0.0 and free["peak_contact_force"] == 0.0
    empty = contact_scores(np.zeros(0), np.zeros((4, 0)))
    assert (empty["peak_penetration"], empty["peak_contact_force"], empty["contact_fraction"]) == (0.0, 0.0, 0.0)
    # A penetration changing at exactly STATIC_RATE is not static (np.gradient of these three
    # samples is exactly 1e-3 m/s at every sample): no stiffness is measured.
    t3, d3 = np.array([0.0, 1.0, 2.0]), np.array([1e-3, 2e-3, 3e-3])
    assert np.all(np.gradient(d3, t3) == STATIC_RATE)
    assert contact_scores(t3, np.vstack([np.zeros((2, 3)), 10.0 * d3, d3]))["measured_contact_stiffness"] is None
    one = contact_scores(np.array([0.0]), np.array([[0.0], [0.0], [5.0], [1e-3]]))
    assert one["contact_onsets"] == [0.0] and one["measured_contact_stiffness"] == pytest.approx(5e3)


# --- anti-windup (systems/stabilizers/anti_windup.py) ---------------------------------------------

def test_clipped_acceleration_by_hand_with_fewer_task_axes_than_joints():
    from ftismc_drake.systems.stabilizers.anti_windup import ClippedAcceleration
    from ftismc_drake.systems.task_space import TaskState

    # d = 1, n = 2. M = [[2, 0.5], [0.5, 1]] (det 1.75), J = [1, 2]; tau = (12, -9) against the
    # limits (10, 5) loses (-2, 4): M^-1 (-2, 4) = (-4, 9) / 1.75, and J of it = 14 / 1.75 = 8.
    ts = TaskState.zeros(1, 2)
    ts = TaskState(ts.x, ts.xdot, np.array([[1.0, 2.0]]), ts.Jdot_v, ts.Xi, ts.Gamma, ts.null_projector, ts.tau_g,
                   ts.q, ts.v, np.array([[2.0, 0.5], [0.5, 1.0]]))
    system = ClippedAcceleration(1, 2, [10.0, 5.0])
    assert system.get_output_port().size() == 1 and system.GetInputPort("generalized_force").size() == 2
    context = system.CreateDefaultContext()
    system.GetInputPort("task_state").FixValue(context, ts)
    # Just beyond joint 2's limit: lost (0, -1e-9), M^-1 of it (0.5, -2) 1e-9 / 1.75, J of that -2e-9.
    for tau, expected in (([12.0, -9.0], 8.0), ([10.0, -5.0], 0.0), ([0.0, 5.0 + 1e-9], -2e-9)):
        system.GetInputPort("generalized_force").FixValue(context, np.array(tau))
        assert system.get_output_port().Eval(context)[0] == pytest.approx(expected, rel=1e-6, abs=1e-18), tau
    ClippedAcceleration(1, 2, [0.5, 1e-9])  # any positive limit
    for bad in ([10.0, 0.0], [10.0, -1.0], [10.0, 5.0, 1.0], [10.0]):
        with pytest.raises(ValueError, match=r"^ClippedAcceleration.limit: must be 2 positive"):
            ClippedAcceleration(1, 2, bad)


def test_clipped_acceleration_rate_limit_checks_on_both_sides_and_its_samples_at_offset_zero():
    from ftismc_drake.systems.stabilizers.anti_windup import ClippedAcceleration

    limit, start = [10.0, 5.0], [0.0, 0.0]
    system = ClippedAcceleration(1, 2, limit, rate_limit=1000.0, period=H, initial=start)  # accepted
    # The robot's limiter samples at the controller's times k T (offset 0), as TorqueRateLimiter.
    events = system.GetUniquePeriodicDiscreteUpdateAttribute()
    assert (events.period_sec(), events.offset_sec()) == (H, 0.0)
    ClippedAcceleration(1, 2, limit, rate_limit=[1e-9, 1000.0], period=1e-9, initial=start)  # any positive
    bad = [dict(rate_limit=0.0, period=H, initial=start), dict(rate_limit=[1000.0, -1.0], period=H, initial=start),
           dict(rate_limit=1000.0, period=0.0, initial=start), dict(rate_limit=1000.0, period=-H, initial=start),
           dict(rate_limit=1000.0, initial=start),  # no period: a rate limit needs the sample period
           dict(rate_limit=1000.0, period=H, initial=[0.0]), dict(rate_limit=1000.0, period=H, initial=[0.0] * 3)]
    for kwargs in bad:
        with pytest.raises(ValueError, match=r"^ClippedAcceleration: rate_limit must be > 0"):
            ClippedAcceleration(1, 2, limit, **kwargs)


def test_passivity_controller_with_a_lag_against_the_recurrence_written_out():
    # W_k = W_{k-1} + h f_k . v_k + tau_l (f_k - f_{k-1}) . v_k (f_{-1} = 0), then alpha_k =
    # min(cap, -W_k / (h |v_k|^2)) while W_k < 0, and W_k += h alpha_k |v_k|^2 (passivity.py).
    lag, cap = 0.02, 500.0
    system = PassivityController(2, H, PassivityParams(max_damping=cap, min_speed=1e-4), lag=lag)
    simulator = Simulator(system)
    context = simulator.get_mutable_context()
    forces = [np.array([1.0, -2.0]), np.array([-3.0, 1.0]), np.array([-5.0, 4.0])]
    speeds = [np.array([0.1, 0.05]), np.array([0.2, -0.1]), np.array([0.3, -0.2])]
    energy, previous = 0.0, np.zeros(2)
    for k, (f, v) in enumerate(zip(forces, speeds)):
        system.GetInputPort("force").FixValue(context, f)
        system.GetInputPort("velocity").FixValue(context, v)
        simulator.AdvanceTo((k + 0.5) * H)
        energy += H * (f[0] * v[0] + f[1] * v[1]) + lag * ((f[0] - previous[0]) * v[0] + (f[1] - previous[1]) * v[1])
        speed2 = v[0] ** 2 + v[1] ** 2
        alpha = min(cap, -energy / (H * speed2)) if energy < 0 else 0.0
        energy += H * alpha * speed2
        previous = f
        assert system.GetOutputPort("energy").Eval(context)[0] == pytest.approx(energy, rel=1e-12, abs=1e-15), k
        assert system.GetOutputPort("damping").Eval(context)[0] == pytest.approx(alpha, rel=1e-12, abs=1e-15), k
    assert alpha > 0  # the last sample did inject damping


def test_adaptive_damping_below_nominal_returns_with_the_fall_time():
    # Below the critical index the damping goes back to nominal with fall_time, from below as
    # from above (no floor: lag_damping's branch is only for a positive floor).
    p = AdaptiveParams(critical_index=3.5, max_damping_ratio=10.0, rise_time=0.02, fall_time=2.0)
    nominal = np.array([20.0])
    back = adapt_damping(np.array([10.0]), nominal, 0.0, H, p)
    assert back[0] == pytest.approx(20.0 - 10.0 * math.exp(-H / 2.0), rel=1e-15)


# --- the hardware station's protocol constants and the external-torque map -----------------------

def test_hardware_station_speaks_drake_franka_drivers_defaults():
    from ftismc_drake.station import hardware

    # drake-franka-driver's --lcm_status_channel / --lcm_command_channel defaults and Drake's message types.
    assert (hardware.STATUS_CHANNEL, hardware.COMMAND_CHANNEL) == ("PANDA_STATUS", "PANDA_COMMAND")
    assert (hardware.STATUS_MESSAGE, hardware.COMMAND_MESSAGE) == ("lcmt_panda_status", "lcmt_panda_command")
    default = hardware.make_hardware_station()  # a Panda: 7 joints, ports panda.*
    assert default.GetOutputPort("panda.torque_measured").size() == 7
    assert default.GetOutputPort("panda.state_estimated").size() == 14
    one = hardware.make_hardware_station(1, "arm")
    assert one.get_name() == "hardware_station"
    assert {one.get_output_port(i).get_name(): one.get_output_port(i).size() for i in range(3)} == {
        "arm.state_estimated": 2, "arm.torque_measured": 1, "arm.torque_external": 1}
    assert [one.get_input_port(i).get_name() for i in range(one.num_input_ports())] == [
        "arm.lcmt_panda_status", "arm.torque_commanded"]
    with pytest.raises(ValueError, match="num_joints must be >= 1, got 0"):
        hardware.make_hardware_station(0)


def test_external_torque_map_needs_qdot_equal_v():
    from pydrake.multibody.plant import MultibodyPlant
    from pydrake.multibody.tree import SpatialInertia

    from ftismc_drake.systems.sensing.external_torque import ExternalTorqueToForce

    plant = MultibodyPlant(0.0)
    plant.AddRigidBody("ee", SpatialInertia.SolidSphereWithMass(1.0, 0.1))  # a free body: 7 q, 6 v
    plant.Finalize()
    with pytest.raises(ValueError, match=r"qdot = v"):
        ExternalTorqueToForce(plant, TaskSelection("ee", (0.0, 0.0, 0.0), ("x", "z"), (0.0, 0.0)))
    system = ExternalTorqueToForce(two_link(), TASK)
    context = system.CreateDefaultContext()
    q = np.array([0.4, 1.9])
    system.GetInputPort("plant_state").FixValue(context, np.concatenate([q, [0.0, 0.0]]))
    f = np.array([2.0, -3.0])
    system.GetInputPort("torque_external").FixValue(context, two_link_jacobian(q).T @ f)
    np.testing.assert_allclose(system.GetOutputPort("force_estimate").Eval(context), f, rtol=1e-12)


# --- the LCM loop (runs/robot.py): sim-robot against serve's Server in one process ---------------

def _robot_loop(duration=0.02, answer_first=None, timeout=1.0):
    """sim_robot in lockstep on memq://, each status answered inside LCM's callback by a
    `Server` (serve's controller side), the first `answer_first` statuses only when given.
    Returns (SimRobotResult, [(t, mode)] of the statuses answered, the scenario)."""
    from drake import lcmt_panda_status
    from pydrake.lcm import DrakeLcm

    from ftismc_drake.runs.robot import LinkConfig, Server, sim_robot
    from ftismc_drake.station.scenario import load_scenario

    s = load_scenario("panda.yaml", ["sensing: {force: robot_estimate}"], duration=duration)
    lcm = DrakeLcm("memq://")
    server = Server(s, "ctc")
    answered = []

    def on_status(data):
        if answer_first is not None and len(answered) >= answer_first:
            return
        msg, t, command = server.answer(data)
        answered.append((t, msg.robot_mode))
        lcm.Publish("PANDA_COMMAND", command)

    lcm.Subscribe("PANDA_STATUS", on_status)
    result = sim_robot(s, LinkConfig("memq://", first_timeout=5.0, timeout=timeout), lcm=lcm, lockstep=True)
    return result, answered, s, lcmt_panda_status


def test_sim_robot_applies_one_command_per_tick_and_ends_on_the_duration():
    from ftismc_drake.runs.simulate import simulate

    result, answered, s, status = _robot_loop(0.02)
    h = 1e-3
    assert result.stopped is None
    assert (result.steps, result.commanded, result.late_commands, result.held) == (20, 20, 0, 0)
    np.testing.assert_allclose(result.t, h * np.arange(1, 21), rtol=0, atol=1e-12)
    # The first status is idle (the world waits at t = 0 for a command), the rest in motion.
    assert answered[0] == (0.0, status.kIdle) and all(mode == status.kMove for _, mode in answered[1:])
    assert [t for t, _ in answered] == pytest.approx(h * np.arange(len(answered)), abs=1e-12) and len(answered) == 20
    # The same loop as the in-process run, bit for bit (test_robot.py): sim-robot's own loop,
    # its link a Drake system inside its simulator's step.
    reference = simulate(s, "ctc")
    k = np.searchsorted(reference.logs["t"], np.array(result.t) - 1e-9)
    np.testing.assert_array_equal(np.array(result.t), reference.logs["t"][k])
    np.testing.assert_array_equal(np.array(result.q).T, reference.logs["q"][:, k])
    np.testing.assert_array_equal(np.array(result.x).T, reference.logs["x"][:, k])


def test_sim_robot_holds_and_stops_when_the_commands_stop():
    result, answered, _, _ = _robot_loop(1.0, answer_first=3, timeout=0.05)
    # Statuses at 0, 1 and 2 ms answered: three ticks applied; the status at 3 ms is not, so
    # after the link's timeout the arm is held (one tick at gravity compensation) and it stops.
    assert len(answered) == 3 and (result.steps, result.commanded, result.late_commands, result.held) == (3, 3, 0, 1)
    assert result.stopped.startswith("no lcmt_panda_command on PANDA_COMMAND for ")
    assert result.stopped.endswith("at t = 0.003 s: torque held at gravity compensation and damping, stopped")
    assert len(result.t) == 3


# --- the torque-rate limiter's edges (systems/torque_rate_limiter.py) ----------------------------

def test_rate_limiter_of_one_joint_and_of_none_and_its_frozen_statistics():
    import dataclasses

    from ftismc_drake.systems.torque_rate_limiter import TorqueRateLimiter

    limiter = TorqueRateLimiter([1000.0], 1e-3, [2.0])  # one joint is a limiter too
    ctx = limiter.CreateDefaultContext()
    limiter.get_input_port().FixValue(ctx, [10.0])
    assert limiter.get_output_port().Eval(ctx).tolist() == [3.0]  # tau_{-1} + r T
    stats = limiter.statistics(ctx)
    assert (stats.samples, stats.peak_ratio, stats.limited_fraction) == (0, (0.0,), (0.0,))
    with pytest.raises(dataclasses.FrozenInstanceError):
        stats.samples = 1  # a run's counts are a record, not a scratch pad
    with pytest.raises(ValueError, match=r"^TorqueRateLimiter: rate_limit must be > 0 N m/s per joint, got \[\]"):
        TorqueRateLimiter([], 1e-3, [])
    with pytest.raises(ValueError, match="period must be > 0"):
        TorqueRateLimiter([1.0], math.inf, [0.0])


def _serve_against(scenario, mode_of=lambda k: None, first_copies=1, stop_after=None):
    """serve over memq:// against a SimRobot that answers each command with its next status
    (as tests/test_robot.py's loopback); `mode_of(k)`: the robot_mode of status k (None: kMove);
    the first status is published `first_copies` times before serve reads any."""
    from drake import lcmt_panda_command, lcmt_panda_status
    from pydrake.lcm import DrakeLcm

    from ftismc_drake.runs.robot import LinkConfig, SimRobot, serve

    lcm = DrakeLcm("memq://")
    robot = SimRobot(scenario)
    sent = []

    def publish(copies=1):
        msg = robot.status(mode_of(len(sent)) or lcmt_panda_status.kMove)
        for _ in range(copies):
            msg.utime = int(time.time() * 1e6) + len(sent)
            sent.append(msg.utime)
            lcm.Publish("PANDA_STATUS", msg.encode())

    def on_command(data):
        command = lcmt_panda_command.decode(data)
        if stop_after is not None and len(sent) >= stop_after:
            return
        robot.step(command.joint_torque)
        robot.settle()
        publish()

    lcm.Subscribe("PANDA_COMMAND", on_command)

    def on_ready():
        robot.settle()
        publish(first_copies)

    link = LinkConfig("memq://", first_timeout=1.0, timeout=0.2, command_timeout=10.0)
    return serve(scenario, "ctc", link, lcm=lcm, on_ready=on_ready), sent


import time  # noqa: E402


def _panda(duration):
    from ftismc_drake.station.scenario import load_scenario

    return load_scenario("panda.yaml", ["sensing: {force: robot_estimate}"], duration=duration)


def test_serve_counts_the_statuses_it_never_answered():
    # Three copies of the first status arrive before serve reads: it answers the newest, two dropped.
    result, sent = _serve_against(_panda(0.005), first_copies=3)
    assert result.stopped is None and result.dropped == 2 and result.t.size == 6 and len(sent) == 3 + 5
    result, _ = _serve_against(_panda(0.005))
    assert result.dropped == 0 and result.t.size == 6


@pytest.mark.parametrize("mode, words", [(4, "reflex"), (5, "user stopped")])  # lcmt_panda_status.kReflex, kUserStopped
def test_serve_stops_when_the_robot_reports_a_stop(mode, words):
    result, _ = _serve_against(_panda(1.0), mode_of=lambda k: mode if k == 3 else None)
    assert result.stopped == f"the robot reports mode {words} at t = 0.003 s"
    assert result.t.size == 3  # the status that reported it is answered (the driver ignores it), not logged


def test_serve_result_defaults_and_a_robot_clock_that_goes_back():
    from drake import lcmt_panda_status

    from ftismc_drake.runs.robot import BadMessage, Server, ServeResult

    import dataclasses

    logged = [f.name for f in dataclasses.fields(ServeResult) if f.default is dataclasses.MISSING]
    empty = ServeResult(**{name: np.zeros(0) for name in logged})
    assert empty.dropped == 0 and empty.stopped is None and set(empty.arrays()) == set(logged)
    assert {"t", "q", "v", "x", "x_r", "x_d", "tau_cmd"} <= set(logged)
    s = _panda(1.0)
    server = Server(s, "ctc")

    def status(t_us):
        msg = lcmt_panda_status()
        msg.num_joints = 7
        q = list(s.arm.q0)
        msg.joint_position, msg.joint_position_desired = q, q
        for name in ("joint_velocity", "joint_velocity_desired", "joint_acceleration_desired", "joint_torque",
                     "joint_torque_desired", "joint_torque_external"):
            setattr(msg, name, [0.0] * 7)
        msg.robot_utime, msg.utime, msg.robot_mode = t_us, 0, lcmt_panda_status.kMove
        return msg.encode()

    assert server.answer(status(5_000))[1] == 0.0  # robot time starts at the first status
    assert server.answer(status(7_000))[1] == pytest.approx(0.002)
    assert server.answer(status(7_000))[1] == pytest.approx(0.002)  # the same status again: same time
    with pytest.raises(BadMessage, match=r"^lcmt_panda_status robot_utime went back by 0.001 s$"):
        server.answer(status(6_000))


def test_fixed_time_observer_force_is_pinv_jt_of_its_residual_on_the_panda():
    # n = 7, d = 3: the state's blocks [p_hat (7); d_hat (7); f_hat (3); t] and the outputs.
    from ftismc_drake.arms.plant import make_model_plant
    from ftismc_drake.station.scenario import load_scenario
    from ftismc_drake.station.station import task_selection
    from ftismc_drake.systems.task_space import TaskKinematics

    s = load_scenario("panda.yaml")
    plant = make_model_plant(s.arm.model)
    task = task_selection(s, plant)
    q0 = np.asarray(s.arm.q0, dtype=float)
    ctx = plant.CreateDefaultContext()
    plant.SetPositions(ctx, q0)
    g = plant.CalcGravityGeneralizedForces(ctx)
    obs = fto.FixedTimeForceObserver(plant, task, 200.0, 10.0, H)
    c = obs.CreateDefaultContext()
    obs.GetInputPort("plant_state").FixValue(c, np.concatenate([q0, np.zeros(7)]))
    tau_ext = np.linspace(-2.0, 2.0, 7)
    obs.GetInputPort("generalized_force").FixValue(c, -g - tau_ext)
    Simulator(obs, c).AdvanceTo(3.5 * H)
    residual = obs.GetOutputPort("residual").Eval(c)
    assert residual.size == 7 and np.sign(residual[0]) == -1.0 and np.sign(residual[-1]) == 1.0
    J = TaskKinematics(plant, task).jacobian(q0)
    np.testing.assert_allclose(obs.GetOutputPort("force_estimate").Eval(c), np.linalg.pinv(J.T) @ residual, rtol=1e-9, atol=1e-12)
