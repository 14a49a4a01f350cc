"""The stabilizers' laws against independent statements (docs/stability.md): hand-worked energy
sums for the passivity observer and controller, a closed-form tank evolution, known spectra for
the Dimeas-Aspragathos index, and each decision on both sides of its threshold."""

import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, VectorLogSink

from ftismc_drake.runs.certificate import absorbed_energy, classify, oscillation_index
from ftismc_drake.station.scenario import CertificateConfig
from ftismc_drake.systems.stabilizers.instability_index import (
    InstabilityIndex,
    InstabilityIndexParams,
    spectral_fraction,
)
from ftismc_drake.systems.stabilizers.passivity import PassivityController, PassivityParams, passivity_step
from ftismc_drake.systems.stabilizers.variable_admittance import (
    AdaptiveParams,
    EnergyTankParams,
    VariableAdmittance,
    adapt_damping,
    tank_step,
)

H = 1e-3


# --- passivity observer and controller (Hannaford and Ryu 2002) --------------------------------

def test_observer_sums_power_and_injects_nothing_while_positive():
    # Hand-worked: f . v = 2*0.5 + (-1)*0.25 = 0.75 W per sample -> W = 0.75 mJ, 1.5 mJ.
    w, alpha = passivity_step(0.0, np.array([2.0, -1.0]), np.array([0.5, 0.25]), H, 500.0, 1e-4)
    assert w == pytest.approx(0.75e-3) and alpha == 0.0
    w, alpha = passivity_step(w, np.array([2.0, -1.0]), np.array([0.5, 0.25]), H, 500.0, 1e-4)
    assert w == pytest.approx(1.5e-3) and alpha == 0.0


def test_controller_dissipates_the_deficit_in_one_sample():
    # W_prev = 1 mJ, f . v = -3 W -> W = -2 mJ; |v|^2 = 1 -> alpha = 2e-3 / (1e-3 * 1) = 2 N s/m,
    # which dissipates h alpha |v|^2 = 2 mJ: W back to 0.
    w, alpha = passivity_step(1e-3, np.array([-3.0, 0.0]), np.array([1.0, 0.0]), H, 500.0, 1e-4)
    assert alpha == pytest.approx(2.0) and w == pytest.approx(0.0, abs=1e-15)


def test_controller_damping_is_capped_and_the_rest_of_the_deficit_kept():
    # W = -1 J at |v| = 0.1 m/s would need alpha = 1 / (1e-3 * 0.01) = 1e5 N s/m; the cap 500
    # dissipates 1e-3 * 500 * 0.01 = 5 mJ of it.
    w, alpha = passivity_step(-1.0, np.zeros(2), np.array([0.1, 0.0]), H, 500.0, 1e-4)
    assert alpha == 500.0 and w == pytest.approx(-1.0 + 5e-3)


def test_no_damping_below_the_minimum_speed():
    for speed, injects in ((0.9e-4, False), (1.1e-4, True)):
        _, alpha = passivity_step(-1e-3, np.zeros(1), np.array([speed]), H, 500.0, 1e-4)
        assert (alpha > 0) == injects


def test_passivity_system_first_samples_match_the_hand_sum():
    # A constant force against a constant port velocity: W_k = -k h (f . v) until the controller
    # acts; with f . v = -0.5 W and |v|^2 = 0.25, alpha_0 = 0.5e-3 / (1e-3 * 0.25) = 2 N s/m at
    # the first sample, and the output is f - alpha v from then on.
    builder = DiagramBuilder()
    f = builder.AddSystem(ConstantVectorSource(np.array([-1.0, 0.0])))
    v = builder.AddSystem(ConstantVectorSource(np.array([0.5, 0.0])))
    pc = builder.AddSystem(PassivityController(2, H, PassivityParams()))
    builder.Connect(f.get_output_port(), pc.GetInputPort("force"))
    builder.Connect(v.get_output_port(), pc.GetInputPort("velocity"))
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    pcc = pc.GetMyContextFromRoot(context)
    np.testing.assert_array_equal(pc.GetOutputPort("force").Eval(pcc), [-1.0, 0.0])  # before any sample
    sim = Simulator(diagram, context)
    sim.AdvanceTo(0.5 * H)  # the sample at t = 0 has run
    assert pc.GetOutputPort("damping").Eval(pcc)[0] == pytest.approx(2.0)
    np.testing.assert_allclose(pc.GetOutputPort("force").Eval(pcc), [-1.0 - 2.0 * 0.5, 0.0])
    assert pc.GetOutputPort("energy").Eval(pcc)[0] == pytest.approx(0.0, abs=1e-15)


def test_passivity_params_are_checked():
    with pytest.raises(ValueError, match="max_damping"):
        PassivityController(2, H, PassivityParams(max_damping=0.0))


# --- the instability index (Dimeas and Aspragathos 2016) ---------------------------------------

def _tone(freq, n=128, amp=1.0):
    t = np.arange(n) * H
    return amp * np.sin(2 * math.pi * freq * t)[:, None]


def test_spectral_fraction_of_bin_centred_tones():
    # On a bin (k / (N h) = k * 7.8125 Hz) a rectangular window puts all of a tone in its bin:
    # 2 bins (15.6 Hz) is all below 20 Hz, 4 bins (31.25 Hz) all above.
    low, high = 2 / (128 * H), 4 / (128 * H)
    assert spectral_fraction(_tone(low), H, 20.0)[0] == pytest.approx(0.0, abs=1e-12)
    assert spectral_fraction(_tone(high), H, 20.0)[0] == pytest.approx(1.0, abs=1e-12)
    # Equal amplitudes, one bin each side: half.
    both = _tone(low) + _tone(high)
    assert spectral_fraction(both, H, 20.0)[0] == pytest.approx(0.5, abs=1e-12)


def test_constant_force_has_no_oscillation_and_the_taper_kills_a_ramp_leak():
    assert spectral_fraction(np.full((128, 1), 7.0), H, 20.0)[0] == 0.0
    ramp = np.linspace(0.0, 10.0, 128)[:, None]
    rect, hann = spectral_fraction(ramp, H, 20.0)[0], spectral_fraction(ramp, H, 20.0, taper=True)[0]
    assert rect > 0.3 and hann < 0.05  # measured 0.53 and 0.004


def test_index_recursion_first_samples_and_steady_state():
    p = InstabilityIndexParams(samples=8, crossover_hz=200.0, rms_samples=4, force_scale=10.0, taper=False)
    idx = InstabilityIndex(1, H, p)
    window, index = np.zeros((8, 1)), np.zeros(1)
    # A 250 Hz square wave (+-5 N, 4 samples a period): all of it above 200 Hz with N = 8.
    samples = [5.0, 5.0, -5.0, -5.0] * 4
    expected = 0.0
    for k, f in enumerate(samples):
        window, index = idx.step(window, index, np.array([f]))
        win = window[:, 0]
        amp = np.abs(np.fft.fft(win))[1:4]
        freq = np.fft.fftfreq(8, H)[1:4]
        i_w = amp[freq > 200.0].sum() / amp.sum() if amp.sum() else 0.0
        expected = i_w * math.sqrt(np.mean(win[-4:] ** 2)) / 10.0 + 0.99 * expected
        assert index[0] == pytest.approx(expected, rel=1e-12), k
    # The leaky sum of a constant drive c tends to c / (1 - lambda).
    drive = 0.3
    x = 0.0
    for _ in range(5000):
        x = drive + 0.99 * x
    assert x == pytest.approx(drive / 0.01, rel=1e-6)


def test_oscillation_index_offline_equals_the_online_system():
    p = InstabilityIndexParams(samples=16, rms_samples=8)
    t = np.arange(300) * H
    force = np.vstack([3.0 * np.sin(2 * math.pi * 60.0 * t), 1.0 + 0.0 * t])
    idx = InstabilityIndex(2, H, p)
    window, index, peak = np.zeros((16, 2)), np.zeros(2), 0.0
    for k in range(t.size):
        window, index = idx.step(window, index, force[:, k])
        peak = max(peak, float(index.max()))
    assert oscillation_index(t, force, p) == pytest.approx(peak, rel=1e-12)


# --- adaptive admittance and the energy tank (Ferraguti et al. 2019) ---------------------------

def test_damping_law_on_both_sides_of_the_critical_index():
    p = AdaptiveParams(critical_index=0.5, max_damping_ratio=10.0, rise_time=0.02, fall_time=2.0)
    nominal = np.array([20.0])
    up = adapt_damping(nominal, nominal, 0.51, H, p)
    held = adapt_damping(nominal, nominal, 0.49, H, p)
    assert up[0] == pytest.approx(200.0 + (20.0 - 200.0) * math.exp(-H / 0.02))
    assert held[0] == 20.0
    # Closed form of k samples towards a held target: b_k = target + (b_0 - target) e^{-k h / tau}.
    b = nominal
    for _ in range(100):
        b = adapt_damping(b, nominal, 1.0, H, p)
    assert b[0] == pytest.approx(200.0 - 180.0 * math.exp(-100 * H / 0.02), rel=1e-12)
    down = adapt_damping(b, nominal, 0.0, H, p)
    assert down[0] == pytest.approx(20.0 + (b[0] - 20.0) * math.exp(-H / 2.0))


def test_tank_pays_a_mass_increase_and_refuses_what_it_cannot_pay():
    p = EnergyTankParams(initial=1.0, minimum=0.1, maximum=2.0)
    xi_dot = np.array([2.0])  # |xi_dot|^2 = 4: a mass change dm costs 2 dm J
    tank, mass = tank_step(1.0, np.array([20.0]), np.array([20.4]), np.array([0.0]), xi_dot, H, p)
    assert mass[0] == 20.4 and tank == pytest.approx(1.0 - 0.8)
    # 0.2 J in a tank with a 0.1 J floor: a 0.045 kg raise (0.09 J) is paid, one of 0.06 kg (0.12 J) is not.
    tank2, mass2 = tank_step(0.2, np.array([20.0]), np.array([20.045]), np.array([0.0]), xi_dot, H, p)
    assert mass2[0] == 20.045 and tank2 == pytest.approx(0.11)
    tank3, mass3 = tank_step(0.2, np.array([20.0]), np.array([20.06]), np.array([0.0]), xi_dot, H, p)
    assert mass3[0] == 20.0 and tank3 == 0.2
    # A decrease refunds; damping fills by h b |xi_dot|^2 = 1e-3 * 10 * 4 = 0.04 J, up to the maximum.
    tank4, _ = tank_step(1.0, np.array([20.0]), np.array([19.9]), np.array([10.0]), xi_dot, H, p)
    assert tank4 == pytest.approx(1.0 + 0.2 + 0.04)
    tank5, _ = tank_step(1.99, np.array([20.0]), np.array([20.0]), np.array([10.0]), xi_dot, H, p)
    assert tank5 == 2.0


def test_tank_fills_in_closed_form_under_constant_motion():
    # Fixed mass, damping b, speed u: T_k = T_0 + k h b u^2 until T_max.
    p = EnergyTankParams(initial=0.5, minimum=0.0, maximum=100.0)
    tank, mass = 0.5, np.array([1.0])
    for _ in range(250):
        tank, mass = tank_step(tank, mass, mass, np.array([8.0]), np.array([0.5]), H, p)
    assert tank == pytest.approx(0.5 + 250 * H * 8.0 * 0.25, rel=1e-12)


def _variable_admittance_run(tank_params, index_value, force=5.0, t_end=0.2):
    builder = DiagramBuilder()
    adm = builder.AddSystem(VariableAdmittance([2.0], [4.0], [100.0], H, AdaptiveParams(), tank_params))
    desired = builder.AddSystem(ConstantVectorSource(np.zeros(3)))
    f = builder.AddSystem(ConstantVectorSource(np.array([force])))
    idx = builder.AddSystem(ConstantVectorSource(np.array([index_value])))
    builder.Connect(desired.get_output_port(), adm.GetInputPort("desired"))
    builder.Connect(f.get_output_port(), adm.GetInputPort("force"))
    builder.Connect(idx.get_output_port(), adm.GetInputPort("index"))
    diagram = builder.Build()
    sim = Simulator(diagram)
    sim.AdvanceTo(t_end)
    ctx = adm.GetMyContextFromRoot(sim.get_context())
    return adm, ctx


def test_variable_admittance_below_the_threshold_is_eq10():
    adm, ctx = _variable_admittance_run(None, 0.0)
    # m xi'' + b xi' + k xi = f with m = 2, b = 4, k = 100, f = 5: underdamped closed form.
    m, b, k, f, t = 2.0, 4.0, 100.0, 5.0, 0.2
    wn, zeta = math.sqrt(k / m), b / (2 * math.sqrt(k * m))
    wd = wn * math.sqrt(1 - zeta ** 2)
    xi = f / k * (1 - math.exp(-zeta * wn * t) * (math.cos(wd * t) + zeta / math.sqrt(1 - zeta ** 2) * math.sin(wd * t)))
    assert adm.GetOutputPort("reference").Eval(ctx)[0] == pytest.approx(xi, rel=1e-5)
    np.testing.assert_array_equal(adm.GetOutputPort("gains").Eval(ctx), [2.0, 4.0])


def test_energy_tank_holds_the_mass_when_empty_and_the_adaptive_one_does_not():
    # Above the threshold the damping and (k_m / k_b kept) the mass rise; a tank at its floor
    # pays nothing, so its mass stays while the damping rises all the same.
    free, free_ctx = _variable_admittance_run(None, 10.0)
    tank, tank_ctx = _variable_admittance_run(EnergyTankParams(initial=0.0, minimum=0.0, maximum=1e-9), 10.0)
    g_free, g_tank = free.GetOutputPort("gains").Eval(free_ctx), tank.GetOutputPort("gains").Eval(tank_ctx)
    assert g_free[1] > 30.0 and g_free[0] == pytest.approx(2.0 * g_free[1] / 4.0)
    assert g_tank[1] == pytest.approx(g_free[1]) and g_tank[0] < g_free[0]
    assert tank.GetOutputPort("tank").Eval(tank_ctx)[0] >= 0.0


def test_tank_params_are_checked():
    for bad in (dict(minimum=2.0, maximum=1.0), dict(initial=5.0), dict(initial=-1.0)):
        with pytest.raises(ValueError):
            EnergyTankParams(**bad).validate("admittance.tank")


# --- the certificate's rule ----------------------------------------------------------------------

def test_absorbed_energy_is_the_trapezoid_of_the_power():
    t = np.array([0.0, 0.5, 1.0])
    f, v = np.array([[2.0, 2.0, 2.0]]), np.array([[0.0, 1.0, -1.0]])
    np.testing.assert_allclose(absorbed_energy(t, f, v), [0.0, 0.5, 0.5])


@pytest.mark.parametrize("peak,before,last,verdict", [
    (0.5, 0.10, 0.11, "unstable"),     # grows
    (0.5, 0.10, 0.09, "decaying"),
    (0.5, 0.004, 0.0049, "settled"),   # growth below the settled speed is not instability
    (1.01, 0.10, 0.01, "unstable"),    # the peak bound: metres per second are never decaying
    (0.99, 0.30, 0.199, "decaying"),
    (0.99, 0.30, 0.201, "unstable"),   # the final-speed bound
])
def test_classify_both_sides_of_each_bound(peak, before, last, verdict):
    assert classify(True, peak, before, last, CertificateConfig()) == verdict


def test_a_failed_run_is_unstable():
    assert classify(False, 0.0, 0.0, 0.0, CertificateConfig()) == "unstable"


# --- the lag-aware observer and the lag damping (lag_damping.py) ------------------------------

def test_lag_compensated_observer_adds_the_lag_times_the_force_increment_power():
    # Hand-worked: f . v = 1.0 W -> h f . v = 1 mJ; lag 0.02 s, f - f_prev = [0.5, -1], v = [2, 0.5]:
    # 0.02 (1.0 - 0.5) = 0.01 J more; a negative total brings the damping in.
    f, v = np.array([0.25, 1.0]), np.array([2.0, 0.5])
    energy, alpha = passivity_step(0.0, f, v, H, 500.0, 0.0, lag=0.02, previous=np.array([-0.25, 2.0]))
    assert energy == pytest.approx(1e-3 + 0.02 * (0.5 * 2.0 - 1.0 * 0.5)) and alpha == 0.0
    energy, alpha = passivity_step(0.0, f, v, H, 1e9, 0.0, lag=0.02, previous=np.array([1.25, 2.0]))
    deficit = 1e-3 + 0.02 * (-1.0 * 2.0 - 1.0 * 0.5)  # -0.049 J
    assert alpha == pytest.approx(-deficit / (H * 4.25)) and energy == pytest.approx(0.0, abs=1e-15)
    assert passivity_step(0.0, f, v, H, 500.0, 0.0)[0] == pytest.approx(1e-3)  # lag 0: Hannaford and Ryu's


def test_stiffness_estimate_of_a_spring_is_its_stiffness_and_zero_at_rest():
    from ftismc_drake.systems.stabilizers.lag_damping import LagDampingParams, stiffness_step

    p = LagDampingParams(forgetting_time=0.05, min_speed=0.01)
    k_h, v = 3000.0, np.array([0.0, 0.2])
    num = den = 0.0
    f = np.zeros(2)
    for _ in range(20):  # a spring f = -K_h x moving at v: every increment -K_h v h
        f_new = f - k_h * v * H
        num, den, k = stiffness_step(num, den, f_new, f, v, H, p)
        f = f_new
    assert k == pytest.approx(k_h, rel=1e-12)
    keep = math.exp(-H / 0.05)
    assert den == pytest.approx(H * 0.04 * (1 - keep ** 20) / (1 - keep), rel=1e-12)
    # A force that does not follow the motion (a stiffening pull at rest) is not a stiffness: the
    # floor T_f v_min^2 on D holds the estimate to N / floor; one sample's D = h v^2 reaches the
    # floor at v = v_min sqrt(T_f / h) = 0.0707 m/s: 0.05 m/s below it, 0.1 above.
    for speed, floored in ((0.05, True), (0.1, False)):
        num, den, k = stiffness_step(0.0, 0.0, np.array([0.0, -1.0]), np.zeros(2), np.array([0.0, speed]), H, p)
        assert k == pytest.approx(speed / (0.05 * 1e-4) if floored else speed / (H * speed ** 2), rel=1e-12)
    assert stiffness_step(0.0, 0.0, np.array([0.0, 1.0]), np.zeros(2), np.array([0.0, 0.1]), H, p)[2] == 0.0


def test_lag_damping_floor_raises_the_target_and_only_above_the_damping():
    p = AdaptiveParams(critical_index=3.0, max_damping_ratio=10.0, rise_time=0.02, fall_time=2.0)
    nominal = np.array([20.0])
    up = adapt_damping(nominal, nominal, 0.0, H, p, floor=400.0)  # above the law's 200 cap: the floor rules
    assert up[0] == pytest.approx(400.0 + (20.0 - 400.0) * math.exp(-H / 0.02))
    assert adapt_damping(nominal, nominal, 0.0, H, p, floor=10.0)[0] == 20.0  # below nominal: nothing
    # Above the floor the damping returns towards it with the fall time.
    down = adapt_damping(np.array([300.0]), nominal, 0.0, H, p, floor=100.0)
    assert down[0] == pytest.approx(100.0 + 200.0 * math.exp(-H / 2.0))


def test_lag_damping_system_outputs_gamma_lag_k_hat():
    from ftismc_drake.systems.stabilizers.lag_damping import LagDamping, LagDampingParams

    system = LagDamping(1, H, 0.02, LagDampingParams(safety_factor=2.0, max_damping=100.0))
    simulator = Simulator(system)
    context = simulator.get_mutable_context()
    system.GetInputPort("velocity").FixValue(context, [0.1])
    system.GetInputPort("force").FixValue(context, [-0.2])  # from f_prev = 0
    assert system.GetOutputPort("damping").Eval(context)[0] == 0.0  # before the first sample
    simulator.AdvanceTo(0.5 * H)  # the sample at t = 0
    k = 0.2 * 0.1 / (H * 0.01)  # N / D = 2000 N/m
    assert system.GetOutputPort("stiffness").Eval(context)[0] == pytest.approx(k)
    assert system.GetOutputPort("damping").Eval(context)[0] == pytest.approx(min(100.0, 2.0 * 0.02 * k))  # 80
    with pytest.raises(ValueError, match="lag"):
        LagDamping(1, H, -1.0, LagDampingParams())


def test_lag_damping_system_samples_follow_the_recurrence_written_out():
    # N_k = lambda N_{k-1} - (f_k - f_{k-1}) . v_k, D_k = lambda D_{k-1} + h |v_k|^2,
    # K_hat = max(0, N / max(D, T_f v_min^2)) (lag_damping.py's docstring), over five samples of a
    # force and a velocity that change every sample, so N and D differ from the second on.
    from ftismc_drake.systems.stabilizers.lag_damping import LagDamping, LagDampingParams

    p = LagDampingParams(safety_factor=2.0, forgetting_time=0.05, min_speed=0.01, max_damping=1e9)
    forces = [np.array([-0.2, 0.1]), np.array([-0.5, 0.3]), np.array([-0.6, 0.2]), np.array([-1.1, 0.6]), np.array([-1.0, 0.4])]
    speeds = [np.array([0.1, -0.05]), np.array([0.2, -0.1]), np.array([0.15, 0.05]), np.array([0.3, -0.2]), np.array([0.1, 0.1])]
    system = LagDamping(2, H, 0.02, p)
    simulator = Simulator(system)
    context = simulator.get_mutable_context()
    lam, floor = math.exp(-H / 0.05), 0.05 * 0.01 ** 2
    num = den = 0.0
    previous = np.zeros(2)
    for k, (f, v) in enumerate(zip(forces, speeds)):
        system.GetInputPort("force").FixValue(context, f)
        system.GetInputPort("velocity").FixValue(context, v)
        simulator.AdvanceTo((k + 0.5) * H)  # the sample at k h
        num = lam * num - (f[0] - previous[0]) * v[0] - (f[1] - previous[1]) * v[1]
        den = lam * den + H * (v[0] ** 2 + v[1] ** 2)
        k_hat = max(0.0, num / max(den, floor))
        previous = f
        assert system.GetOutputPort("stiffness").Eval(context)[0] == pytest.approx(k_hat, rel=1e-12, abs=1e-12)
        assert system.GetOutputPort("damping").Eval(context)[0] == pytest.approx(2.0 * 0.02 * k_hat, rel=1e-12, abs=1e-12)
    assert num != pytest.approx(den)  # the samples did tell the two sums apart


def test_lag_damping_period_and_defaults():
    from ftismc_drake.systems.stabilizers.lag_damping import LagDamping, LagDampingParams

    for period in (0.0, -H):
        with pytest.raises(ValueError, match="period"):
            LagDamping(1, period, 0.02, LagDampingParams())
    LagDamping(1, H, 0.0, LagDampingParams())  # no lag (the true force): allowed, b_req = 0
    # docs/stability.md's parameter list.
    p = LagDampingParams()
    assert (p.safety_factor, p.forgetting_time, p.min_speed, p.max_damping) == (2.0, 0.05, 0.01, 2000.0)


def test_damping_ratio_floor_hand_worked_on_both_sides_of_the_lag_term():
    # b_req = min(cap, max(gamma tau_l K, 2 zeta sqrt(k_m K))): with gamma = 2, tau_l = 0.02 s,
    # k_m = 20 kg, zeta = 0.5 the two terms meet at 0.04 K = sqrt(20 K), K = 12500 N/m.
    from ftismc_drake.systems.stabilizers.lag_damping import LagDamping, LagDampingParams, required_damping
    from ftismc_drake.util.validation import ConfigError

    p = LagDampingParams(safety_factor=2.0, max_damping=2000.0, damping_ratio=0.5)
    assert required_damping(10000.0, 0.02, 20.0, p) == pytest.approx(math.sqrt(20.0 * 10000.0))  # 447 > 400
    assert required_damping(20000.0, 0.02, 20.0, p) == pytest.approx(800.0)  # 800 > 632
    assert required_damping(10000.0, 0.0, 20.0, p) == pytest.approx(447.2136, rel=1e-6)  # the true force: ratio alone
    assert required_damping(1e7, 0.0, 20.0, p) == 2000.0  # the cap
    off = LagDampingParams(safety_factor=2.0)
    assert off.damping_ratio == 0.0 and required_damping(10000.0, 0.0, 20.0, off) == 0.0
    assert required_damping(10000.0, 0.02, 20.0, off) == 2.0 * 0.02 * 10000.0
    with pytest.raises(ConfigError, match="damping_ratio"):
        LagDampingParams(damping_ratio=-0.1).validate("lag_damping")
    with pytest.raises(ValueError, match="mass"):
        LagDamping(1, H, 0.0, p, mass=-1.0)
    # The system's first sample: K_hat = 2000 N/m (as above), no lag, k_m = 20: 2 0.5 sqrt(40000) = 200.
    system = LagDamping(1, H, 0.0, p, mass=20.0)
    simulator = Simulator(system)
    context = simulator.get_mutable_context()
    system.GetInputPort("velocity").FixValue(context, [0.1])
    system.GetInputPort("force").FixValue(context, [-0.2])
    simulator.AdvanceTo(0.5 * H)
    assert system.GetOutputPort("stiffness").Eval(context)[0] == pytest.approx(2000.0)
    assert system.GetOutputPort("damping").Eval(context)[0] == pytest.approx(200.0)


def test_need_signs_on_both_sides_of_each_threshold():
    # r_on = 0.5 of a 2 rad/s limit is 1 rad/s; s_on = 0.9 of 12 N m is 10.8 N m; E_on = 1 mJ.
    from ftismc_drake.systems.stabilizers.lag_damping import LagDampingParams, need_signs

    p = LagDampingParams(need_damping_ratio=1.0, need_joint_speed=0.5, need_torque=0.9, need_energy=1e-3)
    v_lim, t_lim = np.array([2.0, np.inf]), np.array([87.0, 12.0])
    calm = (np.array([0.99, 50.0]), v_lim, np.array([-78.0, 10.7]), t_lim, -0.9e-3)
    assert need_signs(*calm, p) == (False, False, False)  # an infinite limit is never approached
    assert need_signs(np.array([-1.01, 0.0]), *calm[1:], p) == (True, False, False)
    assert need_signs(calm[0], v_lim, np.array([0.0, -10.9]), t_lim, -0.9e-3, p) == (False, True, False)
    assert need_signs(*calm[:4], -1.1e-3, p) == (False, False, True)
    assert need_signs(np.zeros(0), np.zeros(0), np.zeros(0), np.zeros(0), 0.0, p) == (False, False, False)
    off = LagDampingParams(need_damping_ratio=1.0, need_joint_speed=0.0)  # the joint-speed sign off
    assert need_signs(np.array([1.99, 0.0]), *calm[1:], off)[0] is False
    no_torque = LagDampingParams(need_damping_ratio=1.0, need_torque=0.0)  # the torque sign off
    assert need_signs(calm[0], v_lim, np.array([0.0, -12.5]), t_lim, -0.9e-3, no_torque) == (False, False, False)


def test_need_driven_ratio_hand_worked_engaged_and_not():
    # k_m = 20 kg, K_hat = 10000 N/m: 2 zeta sqrt(k_m K) = 894.43 N s/m for zeta = 1.
    from ftismc_drake.systems.stabilizers.lag_damping import LagDampingParams, required_damping

    p = LagDampingParams(safety_factor=2.0, need_damping_ratio=1.0)
    assert required_damping(10000.0, 0.0, 20.0, p) == 0.0  # no sign: the lag's share alone (the true force)
    assert required_damping(10000.0, 0.02, 20.0, p) == 2.0 * 0.02 * 10000.0
    assert required_damping(10000.0, 0.0, 20.0, p, engaged=True) == pytest.approx(2.0 * math.sqrt(2e5))
    assert required_damping(10000.0, 0.05, 20.0, p, engaged=True) == pytest.approx(1000.0)  # the lag term larger
    both = LagDampingParams(damping_ratio=0.5, need_damping_ratio=0.3)  # the larger ratio counts
    assert required_damping(10000.0, 0.0, 20.0, both, engaged=True) == pytest.approx(math.sqrt(2e5))
    assert required_damping(10000.0, 0.0, 20.0, both) == pytest.approx(math.sqrt(2e5))


def test_need_driven_lag_damping_system_first_samples():
    # One axis, h = 1 ms, k_m = 20 kg, no lag. Sample 1: f = -0.2 N, v = 0.1 m/s: K_hat = 0.02 /
    # (h 0.01) = 2000 N/m (as above) and W = h f v = -2e-5 J; joints calm. After it the need
    # output and the damping are read: below E_on = 1e-4 J nothing is engaged; above, 2 sqrt(20 2000) = 400.
    from ftismc_drake.systems.stabilizers.lag_damping import LagDamping, LagDampingParams
    from ftismc_drake.systems.stabilizers.passivity import observed_energy

    def after_one_sample(params, joint_speed=0.5, torque=5.0):
        system = LagDamping(1, H, 0.0, params, mass=20.0, velocity_limit=[2.0], num_positions=1, torque_limit=[12.0])
        simulator = Simulator(system)
        context = simulator.get_mutable_context()
        system.GetInputPort("velocity").FixValue(context, [0.1])
        system.GetInputPort("force").FixValue(context, [-0.2])
        system.GetInputPort("plant_state").FixValue(context, [0.0, joint_speed])
        system.GetInputPort("torque").FixValue(context, [torque])
        simulator.AdvanceTo(0.5 * H)
        return [system.GetOutputPort(name).Eval(context)[0] for name in ("need", "damping", "stiffness")]

    calm = LagDampingParams(need_damping_ratio=1.0, need_joint_speed=0.5, need_energy=1e-4)
    assert after_one_sample(calm) == [0.0, 0.0, pytest.approx(2000.0)]
    assert after_one_sample(calm, joint_speed=1.2)[:2] == [1.0, pytest.approx(400.0)]  # 0.6 of the limit
    assert after_one_sample(calm, torque=-11.0)[:2] == [1.0, pytest.approx(400.0)]    # 0.92 of the limit
    given_back = LagDampingParams(need_damping_ratio=1.0, need_energy=1e-5)
    assert after_one_sample(given_back)[:2] == [1.0, pytest.approx(400.0)]
    assert observed_energy(0.0, np.array([-0.2]), np.array([0.1]), H) == pytest.approx(-2e-5)
    # With the lag term: W = h f v + tau_l (f - f_prev) v = -2e-5 + 0.02 (-0.1) 0.1.
    assert observed_energy(0.0, np.array([-0.2]), np.array([0.1]), H, 0.02, np.array([-0.1])) == pytest.approx(-2.2e-4)


def test_need_driven_term_off_leaves_the_system_as_it_was():
    from ftismc_drake.systems.stabilizers.lag_damping import LagDamping, LagDampingParams
    from ftismc_drake.util.validation import ConfigError

    off = LagDamping(1, H, 0.0, LagDampingParams(), mass=20.0, velocity_limit=[2.0], num_positions=1,
                     torque_limit=[12.0])
    assert not off.HasOutputPort("need") and not off.HasInputPort("plant_state") and not off.HasInputPort("torque")
    context = off.CreateDefaultContext()
    assert context.num_discrete_state_groups() == 1 and context.get_discrete_state(0).size() == 4
    for name, bad in (("need_damping_ratio", -0.1), ("need_joint_speed", 1.5), ("need_joint_speed", -0.1),
                      ("need_torque", -0.1), ("need_torque", 1.1), ("need_energy", -1e-3)):
        with pytest.raises(ConfigError, match=name):
            LagDampingParams(**{name: bad}).validate("lag_damping")
    with pytest.raises(ValueError, match="torque_limit"):
        LagDamping(1, H, 0.0, LagDampingParams(need_damping_ratio=1.0), torque_limit=[0.0])


def test_coupled_model_against_routh_hurwitz_linear_prediction_and_a_state_space():
    # Without the sample (h -> 0) exact tracking is (k_m s^2 + k_b s + k_k)(1 + tau s) + K: by
    # Routh-Hurwitz stable iff (k_m + k_b tau)(k_b + k_k tau) > k_m tau (k_k + K), i.e. below
    # K* = (k_m + k_b tau)(k_b + k_k tau) / (k_m tau) - k_k = 20.4 x 22 / 0.4 - 100 = 1022 N/m
    # (20 kg, 20 N s/m, 100 N/m, tau 0.02 s); for k_b = 80: 21.6 x 82 / 0.4 - 100 = 4328 N/m.
    from ftismc_drake.studies.stability import linear_prediction
    from ftismc_drake.systems.stabilizers.lag_damping import Servo, coupled_loop_unstable

    tiny = 1e-9
    assert not coupled_loop_unstable(1000.0, 20.0, 20.0, 100.0, 0.02, tiny)
    assert coupled_loop_unstable(1045.0, 20.0, 20.0, 100.0, 0.02, tiny)
    assert not coupled_loop_unstable(4300.0, 20.0, 80.0, 100.0, 0.02, tiny)
    assert coupled_loop_unstable(4360.0, 20.0, 80.0, 100.0, 0.02, tiny)
    # With one sample, exact tracking is the study's linear prediction without the human's damping.
    for k in (300.0, 900.0, 1000.0, 3000.0, 10000.0):
        for m, b in ((20.0, 20.0), (20.0, 80.0), (5.0, 20.0)):
            assert coupled_loop_unstable(k, m, b, 100.0, 0.02, H) == (not linear_prediction(k, m, b, 100.0, 50.0, H, 0.0))

    # Computed torque against the state space it stands for: states [x, x', xi, xi', r, w], the
    # hand f = -K x, the read r' = (f - r) / tau, the sample's Pade w' = (r - w) 2 / h read as
    # 2 w - r, eq 10 for xi, and x'' = xi'' + kd (xi' - x') + kp (xi - x) + f / m.
    def state_space_unstable(k, km, kb, kk, tau, h, servo):
        xidd = np.array([0.0, 0.0, -kk, -kb, -1.0, 2.0]) / km
        f = np.array([-k, 0.0, 0.0, 0.0, 0.0, 0.0])
        a = np.zeros((6, 6))
        a[0, 1] = a[2, 3] = 1.0
        a[3] = xidd
        a[1] = xidd + f / servo.mass
        a[1, 3] += servo.kd
        a[1, 1] -= servo.kd
        a[1, 2] += servo.kp
        a[1, 0] -= servo.kp
        a[4] = (f - np.eye(6)[4]) / tau
        a[5] = (np.eye(6)[4] - np.eye(6)[5]) * 2.0 / h
        return bool(np.max(np.real(np.linalg.eigvals(a))) >= 0)

    verdicts = set()
    for servo in (Servo(400.0, 40.0, 4.87), Servo(4000.0, 126.5, 3.0), Servo(400.0, 40.0, 8.04)):
        for k in (1000.0, 3000.0, 10000.0, 30000.0):
            for m, b in ((20.0, 20.0), (20.0, 80.0), (5.0, 20.0)):
                unstable = coupled_loop_unstable(k, m, b, 100.0, 0.02, H, servo)
                assert unstable == state_space_unstable(k, m, b, 100.0, 0.02, H, servo)
                verdicts.add(unstable)
    assert verdicts == {True, False}  # both sides met
    # A stiff servo is exact tracking; the Panda's ctc (kp 400 through 4.87 kg) is stable where
    # exact tracking is not (3000 N/m on 20 kg, 20 N s/m).
    stiff = Servo(1e8, 2e4, 3.0)
    for k in (1000.0, 3000.0, 10000.0):
        assert coupled_loop_unstable(k, 20.0, 20.0, 100.0, 0.02, H, stiff) == coupled_loop_unstable(k, 20.0, 20.0, 100.0, 0.02, H)
    assert coupled_loop_unstable(3000.0, 20.0, 20.0, 100.0, 0.02, H)
    assert not coupled_loop_unstable(3000.0, 20.0, 20.0, 100.0, 0.02, H, Servo(400.0, 40.0, 4.87))


def test_model_gate_counts_the_lag_term_only_where_the_model_is_unstable():
    # One axis, h = 1 ms, tau_l = 0.02 s; the first sample estimates K_hat = 2000 N/m (f = -0.2 N,
    # v = 0.1 m/s, as above). Eq 10 at (20 kg, 20 N s/m, 100 N/m) is unstable there (K* ~ 1022):
    # b_req = gamma tau_l K_hat = 2 x 0.02 x 2000 = 80 N s/m; at (20, 80, 100) stable (K* ~ 4328):
    # 0; with the Panda's ctc as the servo stable: 0. Without the gate: 80, and no new state.
    from ftismc_drake.systems.stabilizers.lag_damping import LagDamping, LagDampingParams, Servo

    def first_sample(params, axes=(), servo=None):
        system = LagDamping(1, H, 0.02, params, mass=20.0, model_axes=axes, servo=servo)
        simulator = Simulator(system)
        context = simulator.get_mutable_context()
        system.GetInputPort("velocity").FixValue(context, [0.1])
        system.GetInputPort("force").FixValue(context, [-0.2])
        simulator.AdvanceTo(0.5 * H)
        counts = system.GetOutputPort("lag_counts").Eval(context)[0] if system.HasOutputPort("lag_counts") else None
        return system.GetOutputPort("damping").Eval(context)[0], counts, context.get_discrete_state(0).size()

    gate = LagDampingParams(model_gate=True)
    assert first_sample(gate, [(20.0, 20.0, 100.0)]) == (pytest.approx(80.0), 1.0, 5)
    assert first_sample(gate, [(20.0, 80.0, 100.0)]) == (0.0, 0.0, 5)
    assert first_sample(gate, [(20.0, 80.0, 100.0), (20.0, 20.0, 100.0)])[:2] == (pytest.approx(80.0), 1.0)  # any axis
    assert first_sample(gate, [(20.0, 20.0, 100.0)], Servo(400.0, 40.0, 4.87)) == (0.0, 0.0, 5)
    assert first_sample(LagDampingParams(), [(20.0, 80.0, 100.0)]) == (pytest.approx(80.0), None, 4)
    # Before any motion K_hat = 0: nothing to gate (the lag term is zero anyway).
    system = LagDamping(1, H, 0.02, gate, mass=20.0, model_axes=[(20.0, 20.0, 100.0)])
    assert not system.model_unstable(0.0) and system.model_unstable(2000.0)
    with pytest.raises(ValueError, match="model_axes"):
        LagDamping(1, H, 0.02, gate, mass=20.0)
    assert not LagDamping(1, H, 0.0, gate, mass=20.0).HasOutputPort("lag_counts")  # no lag, no gate
