"""lag_damping.need_stored_energy (the energy sign W - H, H eq 10's stored energy) and
lag_damping.adaptive_law (false: the index no longer raises the damping).

Hand-worked on the systems' first samples, the wiring, and the paper's cell in closed loop where
the plain energy sign comes too late; the grid is in docs/stability.md (eighth session).
"""

import numpy as np
import pytest
from helpers import run_map_cell
from pydrake.systems.analysis import Simulator

from ftismc_drake.station.diagram import build_diagram
from ftismc_drake.station.scenario import apply_overrides, load_scenario
from ftismc_drake.studies.stability import Cell, StudySpec, cell_scenario
from ftismc_drake.systems.stabilizers.lag_damping import LagDamping, LagDampingParams
from ftismc_drake.systems.stabilizers.variable_admittance import AdaptiveParams, VariableAdmittance
from ftismc_drake.util.validation import ConfigError

H = 1e-3


def admittance(**options) -> VariableAdmittance:
    return VariableAdmittance([20.0, 5.0], [20.0, 20.0], [100.0, 100.0], H, AdaptiveParams(scale_mass=False),
                              damping_floor=True, **options)


def test_stored_energy_is_eq_10s_kinetic_and_spring_energy_without_the_offset():
    system = admittance(stored_energy=True, return_rate=20.0)
    context = system.CreateDefaultContext()
    # [xi; xi_dot; c; c_dot]: H = (20 0.1^2 + 5 0.2^2) / 2 + 100 (0.01^2 + 0.02^2) / 2 = 0.225 J; c not counted.
    context.SetContinuousState([0.01, -0.02, 0.1, -0.2, 0.5, 0.5, 3.0, 3.0])
    assert system.GetOutputPort("stored_energy").Eval(context)[0] == pytest.approx(0.225, rel=1e-12)
    assert not admittance().HasOutputPort("stored_energy")


def damping_after_one_sample(use_index: bool, index: float) -> np.ndarray:
    system = admittance(use_index=use_index)
    context = system.CreateDefaultContext()
    for name, value in (("desired", np.zeros(6)), ("force", np.zeros(2)), ("index", [index]),
                        ("damping_floor", [0.0])):
        system.GetInputPort(name).FixValue(context, value)
    simulator = Simulator(system, context)
    simulator.AdvanceTo(0.5 * H)  # the update at t = 0
    return system.GetOutputPort("gains").Eval(simulator.get_context())[2:]


def test_without_the_adaptive_law_an_index_above_critical_leaves_the_damping_nominal():
    raised = damping_after_one_sample(True, 10.0)   # 20 + (200 - 20)(1 - exp(-1/20)) = 28.78 N s/m
    np.testing.assert_allclose(raised, 200.0 - 180.0 * np.exp(-H / 0.02), rtol=1e-12)
    np.testing.assert_array_equal(damping_after_one_sample(False, 10.0), [20.0, 20.0])
    np.testing.assert_array_equal(damping_after_one_sample(True, 1.0), [20.0, 20.0])  # below it, the same


def need_after_one_sample(stored: float | None) -> float:
    """LagDamping's need state after its first sample, W = h f . v = 5e-4 J; `stored`: H (J), or
    None without need_stored_energy."""
    params = LagDampingParams(need_damping_ratio=1.0, need_stored_energy=stored is not None)
    system = LagDamping(2, H, 0.0, params, 20.0)
    context = system.CreateDefaultContext()
    system.GetInputPort("force").FixValue(context, [10.0, 0.0])
    system.GetInputPort("velocity").FixValue(context, [0.05, 0.0])
    if stored is not None:
        system.GetInputPort("stored_energy").FixValue(context, [stored])
    simulator = Simulator(system, context)
    simulator.AdvanceTo(0.5 * H)
    return float(system.GetOutputPort("need").Eval(simulator.get_context())[0])


def test_the_stored_energy_sign_on_both_sides_of_its_threshold():
    # W - H = 5e-4 - H against E_on = 1 mJ.
    assert need_after_one_sample(5e-4 + 0.9e-3) == 0.0
    assert need_after_one_sample(5e-4 + 1.1e-3) == 1.0
    assert need_after_one_sample(None) == 0.0       # W alone is positive
    assert not LagDamping(2, H, 0.0, LagDampingParams(need_damping_ratio=1.0), 20.0).HasInputPort("stored_energy")


def test_the_options_are_checked_and_wired_only_when_on():
    base = apply_overrides(load_scenario("paper.yaml"), "{admittance: {stabilizer: lag_damping}}")
    with pytest.raises(ConfigError, match="need_stored_energy.*need_damping_ratio"):
        apply_overrides(base, "{admittance: {lag_damping: {need_stored_energy: true}}}").validate()
    on = build_diagram(apply_overrides(base, "{admittance: {lag_damping: {need_damping_ratio: 1.0, "
                                             "need_stored_energy: true, adaptive_law: false}}}"), "ismc_bsp")
    off = build_diagram(apply_overrides(base, "{admittance: {lag_damping: {need_damping_ratio: 1.0}}}"), "ismc_bsp")
    assert on.diagram.GetSubsystemByName("lag_damping").HasInputPort("stored_energy")
    assert on.diagram.GetSubsystemByName("admittance").HasOutputPort("stored_energy")
    assert not on.diagram.GetSubsystemByName("admittance").use_index
    assert not off.diagram.GetSubsystemByName("lag_damping").HasInputPort("stored_energy")
    assert not off.diagram.GetSubsystemByName("admittance").HasOutputPort("stored_energy")
    assert off.diagram.GetSubsystemByName("admittance").use_index
    assert set(on.log_layout) == set(off.log_layout)


def run_paper_cell(stored: bool, duration: float = 1.4):
    """The paper's ismc_bsp cell with the true force at 10000 N/m on (20, 20), the law off."""
    settings = ("{admittance: {lag_damping: {need_damping_ratio: 1.0, estimate_drift: true, hold_estimate: true, "
                "adaptive_law: false, need_stored_energy: %s}}}" % ("true" if stored else "false"))
    return run_map_cell("paper.yaml", Cell("ismc_bsp", 10000.0, 20.0, 20.0, "truth", "lag_damping"), settings, duration)


def test_the_stored_energy_sign_comes_before_the_port_gives_energy_back():
    # With W alone the sign fires at 1.121 s, once the port has given back all it took, and the
    # damping comes too late (-0.024 J over 2.5 s); W - H fires at 0.98 s (docs/stability.md).
    plain, stored = run_paper_cell(False), run_paper_cell(True)
    first = lambda r: r.logs["t"][np.argmax(r.logs["lag_need"].ravel() > 0.5)]  # noqa: E731
    assert 1.05 < first(plain) < 1.2 and 0.9 < first(stored) < 1.05
    assert plain.summary["certificate"]["passivity_margin_J"] < -0.01
    assert stored.summary["certificate"]["passivity_margin_J"] > -1e-3


def test_chatter_drain_script_reads_a_steady_arm_as_no_fast_motion_and_its_energies(tmp_path, capsys, monkeypatch):
    import importlib.util
    import sys

    spec = importlib.util.spec_from_file_location("chatter_drain", "scripts/chatter_drain.py")
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    # The paper's arm turning its first joint at a steady 0.1 rad/s under a steady 2 N along x: the fast part
    # is 0, the certificate's energy is f . J v t, the hand's damping B_h |J v|^2 t.
    scenario = load_scenario("paper.yaml")
    t = np.arange(0.0, 10.0005, 1e-3)
    q = np.tile(np.asarray(scenario.arm.q0, dtype=float)[:, None], (1, t.size))
    v = np.zeros_like(q)
    v[0] = 0.1
    f = np.tile([[2.0], [0.0]], (1, t.size))
    np.savez(tmp_path / "log.npz", t=t, q=q, v=v, x=np.zeros((2, t.size)), f_e=f)
    monkeypatch.setattr(sys, "argv", ["chatter_drain.py", str(tmp_path)])
    script.main()
    rows = [line.split("|")[1:-1] for line in capsys.readouterr().out.splitlines()[2:]]
    cell = cell_scenario(scenario, Cell("ismc_bsp", 300.0, 20.0, 20.0, "truth", "none"), StudySpec(duration=10.0))
    jv = build_diagram(cell, "ismc_bsp").kinematics.jacobian(q[:, 0]) @ v[:, 0]
    last = [float(c) for c in rows[-1]]
    assert last[0] == pytest.approx(10.0)
    assert last[1] == pytest.approx(float(f[:, 0] @ jv) * 10.0, abs=1e-4)
    assert last[2] == 0.0                                   # the position never moved
    assert last[3] == pytest.approx(10.0 * float(jv @ jv) * 10.0, abs=1e-4)
    assert all(float(r[4]) == 0.0 for r in rows)
