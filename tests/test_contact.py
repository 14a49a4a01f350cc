"""The table (environment.table; docs/contact.md): Drake's compliant point contact between a
tool sphere at the end effector and a box, at the stiffness the scenario asks for, logged and
scored."""

import json

import numpy as np
import pytest
from pydrake.systems.framework import BasicVector, DiagramBuilder, LeafSystem

from ftismc_drake.runs.contact import contact_scores
from ftismc_drake.runs.simulate import simulate
from ftismc_drake.station.scenario import apply_overrides, load_scenario

TOOL_RADIUS = 0.01
Z0 = 0.3  # world z of the paper arm's end effector at q0, m


class GravityCompensation(LeafSystem):
    """tau = -tau_g(q) of the controller's model: the arm is weightless and only the human and
    the table push it, so the static contact force is the human's push."""

    def __init__(self, spec):
        super().__init__()
        self._plant, self._ctx = spec.model_plant, spec.model_plant.CreateDefaultContext()
        n, d = spec.num_velocities, spec.task_dim
        self._state = self.DeclareVectorInputPort("plant_state", 2 * n)
        self.DeclareVectorInputPort("reference", 3 * d)
        self.DeclareVectorOutputPort("generalized_force", n, self._calc)
        self.DeclareVectorOutputPort("task_force", d, lambda c, o: o.SetFromVector(np.zeros(d)))

    def _calc(self, context, output: BasicVector) -> None:
        self._plant.SetPositionsAndVelocities(self._ctx, self._state.Eval(context))
        output.SetFromVector(-self._plant.CalcGravityGeneralizedForces(self._ctx))


def gravity_compensation(spec):
    builder = DiagramBuilder()
    law = builder.AddSystem(GravityCompensation(spec))
    for name in ("plant_state", "reference"):
        builder.ExportInput(law.GetInputPort(name), name)
    for name in ("generalized_force", "task_force"):
        builder.ExportOutput(law.GetOutputPort(name), name)
    diagram = builder.Build()
    diagram.set_name("gravity_compensation")
    return diagram


def table(stiffness=1e4, height=Z0 - TOOL_RADIUS - 1e-3, extra=""):
    s = load_scenario("paper_table.yaml")
    return apply_overrides(s, "{environment: {table: {stiffness: %g, height: %r, tool_radius: %r}}%s}"
                           % (stiffness, height, TOOL_RADIUS, extra))


@pytest.mark.parametrize("stiffness", [1e4, 1e5])
def test_static_penetration_under_a_known_push_is_force_over_stiffness(stiffness):
    # The tool starts 1 mm above the table top; a 10 N push down ramps in over 0.3 s; joint
    # damping of the simulated arm lets it come to rest on the table.
    s = table(stiffness, extra=", disturbance: {enabled: false}, mismatch: {joint_friction: [1.0, 1.0]}, "
                                "human: {t_on: 0.1, ramp: 0.3, t_off: 3.0}, safety: {preflight: false}")
    r = simulate(s, gravity_compensation, duration=1.5)
    t, c = r.logs["t"], r.logs["contact"]
    late = t >= 1.3
    push = -r.logs["f_e"][1, late]
    np.testing.assert_allclose(push, 10.0)
    np.testing.assert_allclose(c[2, late], 10.0, rtol=1e-3)  # the table holds the push
    np.testing.assert_allclose(c[3, late], 10.0 / stiffness, rtol=1e-3)  # depth = F / k
    assert r.summary["measured_contact_stiffness"] == pytest.approx(stiffness, rel=1e-3)
    assert r.summary["peak_penetration"] >= 10.0 / stiffness * (1 - 1e-3)  # the arrival overshoots
    # First samples: no force before the push brings the tool down (no impulse at t = 0).
    # (At 1e5 N/m the undamped tool bounces twice on arrival: onsets 0.191, 0.226, 0.25 s.)
    early = t < 0.1
    assert np.all(c[:, early] == 0.0) and c[:, 0].tolist() == [0.0] * 4
    assert r.summary["contact_onsets"][0] > 0.1


def test_compliance_on_the_table_counts_the_table_force():
    # The static push above: the arm rests on the table under a 10 N push. Eq 10 on the push
    # alone puts the tool 10 N / 100 N/m = 0.1 m inside the table; eq 10 on the push and the
    # table's force (which holds it) keeps it where it is (compliance_rmse_total).
    from ftismc_drake.runs.compliance import compliance_scores

    s = table(1e4, extra=", disturbance: {enabled: false}, mismatch: {joint_friction: [1.0, 1.0]}, "
                         "human: {t_on: 0.1, ramp: 0.3, t_off: 3.0}, safety: {preflight: false}")
    r = simulate(s, gravity_compensation, duration=1.5)
    logs, a = r.logs, s.admittance
    human, total = r.summary["compliance_rmse"], r.summary["compliance_rmse_total"]
    assert human[1] > 0.1 and total[1] < 0.02 * human[1]
    # The task axes are x and z: the contact log's rows 0 and 2 (row 1, y, is zero here).
    again = compliance_scores(logs["t"], logs["x"], logs["x_r"], logs["x_d"], logs["f_e"], a.mass, a.damping,
                              a.stiffness, s.metrics.rmse_after, logs["contact"][[0, 2]])
    assert again["compliance_rmse_total"] == total
    assert np.all(logs["contact"][1] == 0.0) and np.any(logs["contact"][0] != 0.0)


def test_no_contact_when_the_table_is_below_the_workspace():
    # The paper's arm reaches 0.6 m from its base at z = 0: a table top at -1 m is never met,
    # and the run is the one without a table, sample for sample.
    below = simulate(table(height=-1.0), "ctc", duration=0.6)
    none = simulate(apply_overrides(table(), "{environment: {table: {enabled: false}}}"), "ctc", duration=0.6)
    assert np.all(below.logs["contact"] == 0.0)
    assert below.summary["peak_contact_force"] == 0.0 and below.summary["contact_onsets"] == []
    assert "contact" not in none.logs and "peak_contact_force" not in none.summary
    np.testing.assert_array_equal(below.logs["x"], none.logs["x"])


def test_the_table_scenario_starts_free_and_meets_the_table_under_the_push():
    # The tool starts 20 mm above the top; ismc_bsp holds it there until the push (0.5 s).
    r = simulate(load_scenario("paper_table.yaml"), "ismc_bsp", duration=1.2)
    t, c = r.logs["t"], r.logs["contact"]
    assert np.all(c[:, t < 0.5] == 0.0)
    onset = r.summary["contact_onsets"][0]
    assert 0.5 < onset < 1.2
    assert r.summary["peak_contact_force"] > 0.0


def test_contact_scores_count_each_onset_and_the_static_stiffness():
    t = np.arange(0.0, 1.0, 1e-3)
    depth = np.where((t > 0.2) & (t < 0.4) | (t > 0.6), 1e-3, 0.0)
    force = np.zeros((3, t.size))
    force[2] = 2e4 * depth
    out = contact_scores(t, np.vstack([force, depth]))
    assert out["contact_onsets"] == pytest.approx([0.201, 0.601])
    assert out["peak_contact_force"] == pytest.approx(20.0) and out["peak_penetration"] == 1e-3
    assert out["measured_contact_stiffness"] == pytest.approx(2e4)
    assert out["contact_fraction"] == pytest.approx(np.mean(depth > 0))


def test_contact_observer_reads_the_push_and_the_table_together_at_rest():
    # lag_damping.contact_observer with the true force: the admittance reads f_h + f_ext_hat - L f_h.
    # At rest on the table (the static case above, 10 N down), f_ext_hat = L f_h = f_h + f_table,
    # so it reads f_h + f_table = 0 on z, where the true force alone reads -10 N; before the
    # push (the first samples) it reads 0, the observer and the lag starting at rest.
    from pydrake.systems.analysis import Simulator

    from ftismc_drake.runs.simulate import initial_state
    from ftismc_drake.station.diagram import build_diagram
    from ftismc_drake.util.validation import ConfigError

    s = table(1e4, extra=", disturbance: {enabled: false}, mismatch: {joint_friction: [1.0, 1.0]}, "
                         "human: {t_on: 0.1, ramp: 0.3, t_off: 3.0}, safety: {preflight: false}, "
                         "admittance: {stabilizer: lag_damping, lag_damping: {contact_observer: true}}")
    built = build_diagram(s, gravity_compensation)
    simulator = Simulator(built.diagram)
    root = simulator.get_mutable_context()
    built.plant.SetPositionsAndVelocities(built.plant.GetMyMutableContextFromRoot(root), initial_state(s, 2))
    total = built.systems["contact_force_read"]
    read = lambda: total.get_output_port().Eval(total.GetMyContextFromRoot(root))  # noqa: E731
    simulator.AdvanceTo(0.05)
    np.testing.assert_allclose(read(), 0.0, atol=1e-9)
    simulator.AdvanceTo(1.5)
    human = built.systems["human"]
    assert human.GetOutputPort("task_force").Eval(human.GetMyContextFromRoot(root))[1] == pytest.approx(-10.0)
    np.testing.assert_allclose(read(), 0.0, atol=0.05)
    with pytest.raises(ConfigError, match="contact_observer"):
        apply_overrides(s, "{sensing: {force: observer}}").validate()


def test_run_prints_the_compliance_with_the_tables_force_on_a_table_only(tmp_path, capsys):
    from ftismc_drake.cli import main

    assert main(["run", "--scenario", "paper_table.yaml", "--controller", "ctc", "--duration", "1.2",
                 "--out", str(tmp_path / "table")]) == 0
    table = json.loads((tmp_path / "table" / "summary.json").read_text())
    shown = "[" + ", ".join(f"{v:.3e}" for v in table["compliance_rmse_total"]) + "]"
    assert f"(with the table's force {shown} m)" in capsys.readouterr().out
    assert main(["run", "--controller", "ctc", "--duration", "1.2", "--out", str(tmp_path / "free")]) == 0
    assert "table's force" not in capsys.readouterr().out
