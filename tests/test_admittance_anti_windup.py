"""The admittance's anti-windup (control.admittance_anti_windup; docs/stability.md, sixth session):
the shortfall J M^-1 (tau_applied - tau_cmd), the variable admittance's state taking it, the
option's checks and wiring, and the Panda at rest under its rate limit with and without it."""

import numpy as np
import pytest

from ftismc_drake.arms.plant import make_model_plant
from ftismc_drake.runs.simulate import simulate
from ftismc_drake.station.diagram import build_diagram
from ftismc_drake.station.scenario import apply_overrides, load_scenario
from ftismc_drake.studies.stability import Cell, StudySpec, cell_scenario
from ftismc_drake.systems.stabilizers.anti_windup import TorqueShortfall
from ftismc_drake.systems.stabilizers.variable_admittance import AdaptiveParams, VariableAdmittance
from ftismc_drake.systems.task_space import TaskSpaceModel
from ftismc_drake.util.validation import ConfigError

ON = "{admittance: {stabilizer: lag_damping}, control: {admittance_anti_windup: true}}"


def drake_j_minv(plant, frame_name, q, torque):
    """J M^-1 torque with J and M from Drake's own calls (not the TaskState the system reads)."""
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, q)
    M = plant.CalcMassMatrix(context)
    frame = plant.GetFrameByName(frame_name)
    from pydrake.multibody.tree import JacobianWrtVariable
    J = plant.CalcJacobianTranslationalVelocity(context, JacobianWrtVariable.kV, frame, np.zeros(3),
                                                plant.world_frame(), plant.world_frame())
    return J @ np.linalg.solve(M, torque)


def test_torque_shortfall_is_j_minv_of_what_the_limits_took_from_the_command():
    panda = load_scenario("panda.yaml")
    built = build_diagram(panda, "ctc")
    plant, task = built.model_plant, built.task
    assert task.axes == ("x", "y", "z") and tuple(task.point) == (0.0, 0.0, 0.0)
    model = TaskSpaceModel(plant, task)
    mctx = model.CreateDefaultContext()
    q = np.asarray(panda.arm.q0) + np.array([0.1, -0.2, 0.3, 0.2, -0.1, 0.15, 0.05])
    model.GetInputPort("plant_state").FixValue(mctx, np.concatenate([q, 0.1 * np.ones(7)]))
    system = TorqueShortfall(3, 7)
    ctx = system.CreateDefaultContext()
    system.GetInputPort("model_terms").FixValue(ctx, model.GetOutputPort("model_terms").Eval(mctx))
    cmd = np.array([30.0, -50.0, 10.0, 40.0, 14.0, -13.0, 2.0])
    # The arm as the limits leave it: joints 5 and 6 clipped at 12 N m, joint 2 rate-limited by 1 N m.
    applied = np.array([30.0, -49.0, 10.0, 40.0, 12.0, -12.0, 2.0])
    for sent, taken in ((cmd, False), (applied, True), (cmd + 1e-9, True)):  # nothing, the limits, a rounding
        system.GetInputPort("commanded").FixValue(ctx, cmd)
        system.GetInputPort("applied").FixValue(ctx, sent)
        got = system.GetOutputPort("lost_acceleration").Eval(ctx)
        expected = drake_j_minv(plant, panda.arm.ee_frame, q, sent - cmd)
        np.testing.assert_allclose(got, expected, rtol=1e-9, atol=1e-18)
        assert np.any(got != 0.0) == taken  # exactly zero only when nothing was taken
    with pytest.raises(ValueError, match="task_dim"):
        TorqueShortfall(3, 2)


def test_variable_admittance_offset_takes_the_shortfall_and_eq10_does_not():
    # Hand-worked, one axis: k_m = 5 kg, k_b = 20 N s/m, k_k = 100 N/m, f = 10 N, xi = 0.01 m,
    # xi_dot = 0.2 m/s: eq 10 gives xi'' = (10 - 4 - 1) / 5 = 1 m/s^2, with or without the offset.
    # The offset at w = 20 rad/s, c = 3 mm, c' = -0.1 m/s, delta = -3 m/s^2:
    # c'' = -3 - 2 (20)(-0.1) - 400 (0.003) = -0.2 m/s^2; the reference is x_r = 13 mm,
    # xdot_r = 0.1 m/s and xddot_r = 1 + 4 - 1.2 = 3.8 m/s^2 (delta not fed forward).
    for rate, state, derivatives, reference in (
            (20.0, [0.01, 0.2, 0.003, -0.1], [0.2, 1.0, -0.1, -0.2], [0.013, 0.1, 3.8]),
            (0.0, [0.01, 0.2], [0.2, 1.0], [0.01, 0.2, 1.0])):
        adm = VariableAdmittance([5.0], [20.0], [100.0], 1e-3, AdaptiveParams(), return_rate=rate)
        assert adm.HasInputPort("lost_acceleration") == (rate > 0)
        ctx = adm.CreateDefaultContext()
        assert ctx.num_continuous_states() == len(state)
        adm.GetInputPort("desired").FixValue(ctx, np.zeros(3))
        adm.GetInputPort("force").FixValue(ctx, [10.0])
        adm.GetInputPort("index").FixValue(ctx, [0.0])
        if rate:
            adm.GetInputPort("lost_acceleration").FixValue(ctx, [-3.0])
        ctx.SetContinuousState(state)
        np.testing.assert_allclose(adm.EvalTimeDerivatives(ctx).CopyToVector(), derivatives, rtol=1e-14, atol=1e-15)
        np.testing.assert_allclose(adm.GetOutputPort("reference").Eval(ctx), reference, rtol=1e-14)
    with pytest.raises(ValueError, match="return_rate"):
        VariableAdmittance([5.0], [20.0], [100.0], 1e-3, AdaptiveParams(), return_rate=-1.0)


@pytest.mark.parametrize("c0,delta", [(0.003, 0.0), (0.0, -3.0)])
def test_offset_returns_critically_damped_in_closed_form(c0, delta):
    # c'' = delta - 2 w c' - w^2 c from (c0, 0): c(t) = delta / w^2 + (c0 - delta / w^2)(1 + w t) e^(-w t),
    # the admittance itself at rest (no force): after 0.1 s at w = 20 rad/s, (1 + 2) e^-2 of the way left.
    from pydrake.systems.analysis import Simulator

    w, t = 20.0, 0.1
    adm = VariableAdmittance([5.0], [20.0], [100.0], 1e-3, AdaptiveParams(), return_rate=w)
    sim = Simulator(adm)
    ctx = sim.get_mutable_context()
    for name, value in (("desired", np.zeros(3)), ("force", [0.0]), ("index", [0.0]), ("lost_acceleration", [delta])):
        adm.GetInputPort(name).FixValue(ctx, value)
    ctx.SetContinuousState([0.0, 0.0, c0, 0.0])
    sim.get_mutable_integrator().set_target_accuracy(1e-10)
    sim.AdvanceTo(t)
    rest = delta / w ** 2
    expected = rest + (c0 - rest) * (1 + w * t) * np.exp(-w * t)
    got = adm.GetOutputPort("reference").Eval(ctx)[0]
    assert got == pytest.approx(expected, rel=1e-6)
    assert abs(got - rest) < abs(c0 - rest)  # on its way back (or to the shortfall's rest)


@pytest.mark.parametrize("extra,message", [
    ("{control: {anti_windup: true}}", "anti_windup: false"),       # both would count the shortfall
    ("{control: {mode: continuous}, arm: {torque_rate_limit: []}}", "discrete"),
    ("{admittance: {stabilizer: none}}", "variable admittance"),
    ("{admittance: {stabilizer: passivity}}", "variable admittance"),
])
def test_admittance_anti_windup_refuses_what_it_cannot_work_with(extra, message):
    panda = apply_overrides(load_scenario("panda.yaml"), ON)
    panda.validate()  # lag_damping, discrete, the layer's anti-windup off: accepted
    with pytest.raises(ConfigError, match=message) as err:
        apply_overrides(panda, extra).validate()
    assert str(err.value).startswith("control.admittance_anti_windup")
    for stabilizer in ("adaptive", "energy_tank"):
        apply_overrides(panda, "{admittance: {stabilizer: %s}}" % stabilizer).validate()


def test_admittance_anti_windup_is_wired_and_logged_only_when_on():
    panda = load_scenario("panda.yaml")
    on = build_diagram(apply_overrides(panda, ON), "ismc_bsp")
    off = build_diagram(apply_overrides(panda, "{admittance: {stabilizer: lag_damping}}"), "ismc_bsp")
    names = lambda b: {s.get_name() for s in b.diagram.GetSystems()}  # noqa: E731
    assert "torque_shortfall" in names(on) and "torque_shortfall" not in names(off)
    assert set(on.log_layout) - set(off.log_layout) == {"admittance_shortfall"}
    assert on.diagram.GetSubsystemByName("admittance").HasInputPort("lost_acceleration")
    assert on.diagram.GetSubsystemByName("admittance").return_rate == 20.0
    assert not off.diagram.GetSubsystemByName("admittance").HasInputPort("lost_acceleration")
    # The layer's own anti-windup is not built with it (it would count the shortfall twice).
    assert not any(s.get_name() == "clipped_acceleration" for s in on.controller.GetSystems())


@pytest.fixture(scope="module")
def panda_at_rest():
    """Panda, ismc_bsp, a map cell's start (at rest, before the human takes hold at 0.5 s), lag_damping:
    eq 35's disturbance against libfranka's 1 N m per sample, 0.3 s, without and with the option."""
    cell = Cell("ismc_bsp", 3000.0, 20.0, 20.0, "truth", "lag_damping")
    runs = {}
    for name, stabilized in (("plain", ()), ("on", ("{control: {admittance_anti_windup: true}}",))):
        scenario = cell_scenario(load_scenario("panda.yaml"), cell, StudySpec(duration=0.3, stabilized_overrides=stabilized))
        runs[name] = (scenario, simulate(scenario, "ismc_bsp", duration=0.3))
    return runs


def test_panda_at_rest_stops_by_reflex_without_it_and_holds_with_it(panda_at_rest):
    _, plain = panda_at_rest["plain"]
    assert plain.summary["status"] == "reflex" and "panda_joint6" in plain.summary["failure"]
    assert plain.logs["t"][-1] < 0.2  # the first session's 0.12 s
    _, on = panda_at_rest["on"]
    assert on.summary["status"] == "ok" and on.logs["t"][-1] == pytest.approx(0.3)
    speed = np.abs(on.logs["v"]).max(axis=1) / np.array([2.175] * 4 + [2.61] * 3)
    assert speed.max() < 0.01  # at rest: no joint near its limit
    lost = on.logs["admittance_shortfall"]
    assert np.any(lost[:, :5] != 0.0)  # the rate limit takes something at the start ...
    assert np.any(np.abs(on.logs["tau"] - on.logs["tau_cmd"]) > 0.5)


def test_logged_shortfall_is_j_minv_of_the_logged_applied_less_commanded_torque(panda_at_rest):
    scenario, on = panda_at_rest["on"]
    logs = on.logs
    plant = make_model_plant(scenario.arm.model)
    ks = range(0, logs["t"].size, 7)
    for k in ks:
        expected = drake_j_minv(plant, scenario.arm.ee_frame, logs["q"][:, k], logs["tau"][:, k] - logs["tau_cmd"][:, k])
        np.testing.assert_allclose(logs["admittance_shortfall"][:, k], expected, rtol=1e-7, atol=1e-10)


def test_sensor_lag_is_the_sampled_low_pass_group_delay_plus_half_a_hold():
    from scipy.signal import group_delay

    from ftismc_drake.systems.stabilizers.lag_damping import sensor_lag

    # Hand-worked at 30 Hz, 1 kHz: a = exp(-0.1885) = 0.82820, h / (1 - a) = 5.8209 ms, + 0.5 ms.
    assert sensor_lag(30.0, 1000.0) == pytest.approx(6.3209e-3, abs=1e-7)
    # scipy's group delay of (1 - a) z^-1 / (1 - a z^-1) near omega = 0, in samples, is 1 / (1 - a).
    a = np.exp(-2 * np.pi * 30.0 / 1000.0)
    _, gd = group_delay(([0.0, 1.0 - a], [1.0, -a]), w=[1e-4])
    assert sensor_lag(30.0, 1000.0) == pytest.approx((gd[0] + 0.5) * 1e-3, rel=1e-6)
    assert sensor_lag(100.0, 1000.0) < sensor_lag(30.0, 1000.0)  # a faster filter lags less


def test_sensor_lag_reaches_lag_damping_only_with_a_sensor_and_the_option():
    from ftismc_drake.station.diagram import read_lag
    from ftismc_drake.systems.stabilizers.lag_damping import sensor_lag

    base = apply_overrides(load_scenario("ur5.yaml"), "{admittance: {stabilizer: lag_damping}, sensing: {force: sensor, "
                          "sensor: {noise_std: [0.2, 0.2, 0.2], bias: [0.0, 0.0, 0.0]}}}")
    on = apply_overrides(base, "{admittance: {lag_damping: {sensor_lag: true}}}")
    s = on.sensing.sensor
    assert read_lag(on, True) == sensor_lag(s.cutoff_hz, s.rate_hz) and read_lag(on, True) > 0.006
    assert read_lag(base, True) == 0.0  # off: a sensor's force counts as unlagged, as before
    assert read_lag(on) == 0.0           # the passivity observer's lag is not this option's
    assert read_lag(apply_overrides(on, "{sensing: {force: truth}}"), True) == 0.0
    observer = apply_overrides(on, "{sensing: {force: observer}}")
    assert read_lag(observer, True) == 1.0 / min(observer.sensing.observer.gain)  # the observer's, unchanged
    # Beside a contact observer (1/K_O = 20 ms), the larger lag.
    contact = apply_overrides(on, "{admittance: {lag_damping: {contact_observer: true}}}")
    assert read_lag(contact, True) == 1.0 / min(contact.sensing.observer.gain)
    built = build_diagram(apply_overrides(on, "{admittance: {lag_damping: {model_gate: true}}}"), "ismc_bsp")
    assert "lag_model" in built.log_layout  # the gate now has a lag to count
