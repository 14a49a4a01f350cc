"""The stabilizers in the station, the anti-windup law, and `ftismc stability` (docs/stability.md)."""

import json

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from ftismc_drake.cli import main
from ftismc_drake.station.diagram import build_diagram
from ftismc_drake.station.scenario import apply_overrides, load_scenario
from ftismc_drake.studies.stability import Cell, StudySpec, cell_overrides, read_rows, row
from ftismc_drake.systems.stabilizers.anti_windup import ClippedAcceleration
from ftismc_drake.util.validation import ConfigError


@pytest.mark.parametrize("stabilizer,signals", [
    ("none", set()),
    ("passivity", {"port_energy", "injected_damping"}),
    ("adaptive", {"instability_index", "admittance_gains", "tank"}),
    ("energy_tank", {"instability_index", "admittance_gains", "tank"}),
])
def test_each_stabilizer_is_built_between_the_force_read_and_the_admittance(stabilizer, signals):
    scenario = apply_overrides(load_scenario(), "{admittance: {stabilizer: %s}}" % stabilizer)
    built = build_diagram(scenario, "ctc")
    extra = set(built.log_layout) - set(build_diagram(load_scenario(), "ctc").log_layout)
    assert extra == signals
    names = {built.diagram.GetSystems()[i].get_name() for i in range(len(built.diagram.GetSystems()))}
    assert ("passivity_controller" in names) == (stabilizer == "passivity")
    assert ("instability_index" in names) == (stabilizer in ("adaptive", "energy_tank"))


def test_anti_windup_is_wired_only_when_asked_and_only_into_a_layer():
    with pytest.raises(ConfigError, match="control.anti_windup"):  # the paper's arm has no torque limit
        build_diagram(apply_overrides(load_scenario(), "{control: {anti_windup: true}}"), "ismc_bsp")
    on = apply_overrides(load_scenario(), "{control: {anti_windup: true}, arm: {torque_limit: [100.0, 50.0]}}")
    for name, wired in (("ismc_bsp", True), ("ftismc_bsp", True), ("ctc", False)):
        ctrl = build_diagram(on, name).controller
        has = any(ctrl.GetSystems()[i].get_name() == "clipped_acceleration" for i in range(len(ctrl.GetSystems())))
        assert has == wired, name
    plain = build_diagram(load_scenario(), "ismc_bsp").controller
    assert not any(s.get_name() == "clipped_acceleration" for s in plain.GetSystems())


def test_clipped_acceleration_is_j_minv_of_the_clipped_away_torque():
    built = build_diagram(load_scenario(), "ctc")
    kin = built.kinematics
    q = np.asarray(load_scenario().arm.q0, dtype=float)
    ts = kin.evaluate(np.concatenate([q, [0.3, -0.2]]))
    system = ClippedAcceleration(2, 2, [10.0, 5.0])
    context = system.CreateDefaultContext()
    system.GetInputPort("task_state").FixValue(context, ts)
    for tau, lost in (([3.0, -4.0], [0.0, 0.0]),            # inside the limits: nothing lost
                      ([10.0, 5.0], [0.0, 0.0]),            # on them
                      ([12.0, -9.0], [-2.0, 4.0])):         # beyond: clip - tau
        system.GetInputPort("generalized_force").FixValue(context, np.array(tau))
        expected = ts.J @ np.linalg.solve(ts.M, np.array(lost))
        np.testing.assert_allclose(system.get_output_port().Eval(context), expected, rtol=1e-12, atol=1e-15)
    with pytest.raises(ValueError, match="limit"):
        ClippedAcceleration(2, 2, [10.0])


def test_cell_overrides_make_the_documented_cell():
    base = load_scenario("panda.yaml")
    cell = Cell("ismc_bsp", 3000.0, 20.0, 80.0, "sensor", "energy_tank")
    s = apply_overrides(base, cell_overrides(cell, 3, 3.0))
    assert s.trajectory.radius == 0.0 and s.human.source == "arm_model"
    assert s.human.arm_model.stiffness == [3000.0] * 3 and s.human.arm_model.goal_points == [[0.0, 0.0, 0.03]]
    assert s.admittance.damping == [80.0] * 3 and s.admittance.stabilizer == "energy_tank"
    assert s.sensing.force == "sensor" and s.sensing.sensor.bias == [0.0] * 3
    s.validate()


def test_the_budgets_compliance_is_the_total_one_on_a_table_and_the_human_one_elsewhere():
    cell = Cell("ctc", 3000.0, 20.0, 20.0, "truth", "none")
    s = load_scenario("paper.yaml")
    free = {"compliance_rmse": [0.003, 0.004], "certificate": {}}
    assert row(cell, s, free)["compliance_rmse_mm"] == pytest.approx(5.0)
    table = {**free, "compliance_rmse_total": [0.0, 0.012]}
    assert row(cell, s, table)["compliance_rmse_mm"] == pytest.approx(12.0)
    assert row(cell, s, {**free, "compliance_rmse_total": [None, 0.012]})["compliance_rmse_mm"] == pytest.approx(12.0)


def test_study_spec_refuses_bad_axes_by_option():
    for spec, option in ((StudySpec(sensing=["radar"]), "--sensing"), (StudySpec(stabilizers=["magic"]), "--stabilizer"),
                         (StudySpec(duration=1.0), "--duration"), (StudySpec(stiffness=[-1.0]), "--stiffness")):
        with pytest.raises(ConfigError) as err:
            spec.validate()
        assert err.value.field == option


def test_stability_command_writes_the_map_and_resumes(tmp_path, capsys):
    # One cheap cell, with and without the passivity controller: ctc on the paper's arm, a
    # relaxed human, the true force, 2.5 s.
    args = ["stability", "--controllers", "ctc", "--stiffness", "300", "--admittance", "20:20", "--sensing", "truth",
            "--stabilizer", "none,passivity", "--duration", "2.5", "--workers", "1", "--out", str(tmp_path)]
    assert main(args) == 0
    first = capsys.readouterr().out
    assert "2 runs to do" in first and "[1/2]" in first
    for name in ("stability.csv", "stability.md", "stability.png"):
        assert (tmp_path / name).stat().st_size > 100
    rows = read_rows(tmp_path / "stability.csv")
    assert [r["stabilizer"] for r in rows] == ["none", "passivity"]
    for r in rows:
        assert r["verdict"] in ("settled", "decaying") and r["certified"] is True
        summary = json.loads(next((tmp_path / "runs").glob(f"{r['stabilizer']}_*/summary.json")).read_text())
        c = summary["certificate"]
        assert c["peak_speed_m_s"] == pytest.approx(r["peak_speed_m_s"]) and c["holds"]
        assert c["passivity_margin_J"] >= -1e-2
    assert "Compliance RMSE with the stabilizer / without" in (tmp_path / "stability.md").read_text()
    assert main(args) == 0  # again: every run reused from the store
    assert "0 runs to do, 2 reused" in capsys.readouterr().out


def test_stability_command_bad_input_is_exit_status_2(tmp_path, capsys):
    assert main(["stability", "--stiffness", "3e3,x", "--out", str(tmp_path)]) == 2
    assert "--stiffness" in capsys.readouterr().err


def test_clipped_acceleration_with_the_rate_limit_counts_what_the_limiter_takes_away():
    # r T = 1 N m per sample; limits 10 and 5 N m; the limiter starts from [2, -1] N m.
    built = build_diagram(load_scenario(), "ctc")
    ts = built.kinematics.evaluate(np.concatenate([np.asarray(load_scenario().arm.q0, dtype=float), [0.3, -0.2]]))
    system = ClippedAcceleration(2, 2, [10.0, 5.0], rate_limit=[1000.0], period=1e-3, initial=[2.0, -1.0])
    simulator = Simulator(system)
    context = simulator.get_mutable_context()
    system.GetInputPort("task_state").FixValue(context, ts)
    port = system.GetInputPort("generalized_force")

    def lost(tau):
        port.FixValue(context, np.array(tau))
        return system.get_output_port().Eval(context)

    for tau, taken in (([2.5, -1.5], [0.0, 0.0]),           # within 1 N m of the last torque: passes
                       ([4.0, -1.5], [-1.0, 0.0])):         # 2 N m up: the limiter sends 3
        np.testing.assert_allclose(lost(tau), ts.J @ np.linalg.solve(ts.M, np.array(taken)), rtol=1e-12, atol=1e-15)
    # The sample at t = 0 (command [4, -1.5]): the limiter's state becomes the torque sent, [3, -1.5] ...
    simulator.AdvanceTo(0.5e-3)
    np.testing.assert_array_equal(context.get_discrete_state(0).value(), [3.0, -1.5])
    # ... so 7 N m on joint 2 is sent as -0.5 (rate), and 12 N m on joint 1 as 4 (rate before clip).
    np.testing.assert_allclose(lost([12.0, 7.0]), ts.J @ np.linalg.solve(ts.M, np.array([4.0 - 12.0, -0.5 - 7.0])),
                               rtol=1e-12, atol=1e-15)
    with pytest.raises(ValueError, match="rate_limit"):
        ClippedAcceleration(2, 2, [10.0, 5.0], rate_limit=[1000.0], period=0.0)


def test_anti_windup_takes_the_rate_limit_only_with_one_in_discrete_mode():
    from ftismc_drake.station.diagram import anti_windup_rate
    from ftismc_drake.arms.plant import make_model_plant

    panda = load_scenario("panda.yaml")
    plant = make_model_plant(panda.arm.model)
    assert anti_windup_rate(panda, plant) == {}  # anti-windup off
    on = apply_overrides(panda, "{control: {anti_windup: true}}")
    got = anti_windup_rate(on, plant)
    assert got["anti_windup_rate"] == (1000.0,) * 7
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, np.asarray(panda.arm.q0))
    np.testing.assert_allclose(got["anti_windup_start"], -plant.CalcGravityGeneralizedForces(context), rtol=0, atol=0)
    assert anti_windup_rate(apply_overrides(on, "{arm: {torque_rate_limit: []}}"), plant) == {}
    assert anti_windup_rate(apply_overrides(on, "{control: {mode: continuous}}"), plant) == {}


def test_each_cell_starts_at_rest_at_its_reference():
    from ftismc_drake.arms.plant import make_model_plant
    from ftismc_drake.studies.stability import cell_scenario

    cell = Cell("ctc", 3000.0, 20.0, 20.0, "truth", "none")
    panda = cell_scenario(load_scenario("panda.yaml"), cell, StudySpec())
    assert panda.trajectory.radius == 0.0 and panda.trajectory.center == [0.0, 0.0, 0.0] and panda.arm.v0 == []
    assert load_scenario("panda.yaml").trajectory.center == [0.0, -0.1, 0.0]  # what the first map's cells tracked
    # With a task origin, x(0) is where q0 puts the end effector from it (Drake's own kinematics).
    base = apply_overrides(load_scenario(), "{arm: {task_origin: [0.1, -0.2]}}")
    paper = cell_scenario(base, cell, StudySpec())
    plant = make_model_plant(base.arm.model)
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, np.asarray(base.arm.q0))
    frame = plant.GetFrameByName(base.arm.ee_frame)
    world = frame.CalcPoseInWorld(context).translation()
    np.testing.assert_allclose(paper.trajectory.center, [world[0] - 0.1, world[2] + 0.2], atol=1e-12)
    assert np.linalg.norm(paper.trajectory.center) > 0.1


def test_stabilized_overrides_reach_only_the_stabilized_cells_and_pull_sets_the_goal():
    from ftismc_drake.studies.stability import cell_scenario

    spec = StudySpec(stabilized_overrides=["{control: {anti_windup: true}}"], pull=-0.05)
    base = load_scenario("panda.yaml")
    plain = cell_scenario(base, Cell("ismc_bsp", 3000.0, 20.0, 20.0, "truth", "none"), spec)
    after = cell_scenario(base, Cell("ismc_bsp", 3000.0, 20.0, 20.0, "truth", "lag_damping"), spec)
    assert not plain.control.anti_windup and after.control.anti_windup
    assert after.human.arm_model.goal_points == [[0.0, 0.0, -0.05]]
    for pull in (0.0, 0.3):
        with pytest.raises(ConfigError) as err:
            StudySpec(pull=pull).validate()
        assert err.value.field == "--pull"
    StudySpec(pull=0.2).validate()


def test_the_paper_arm_gets_the_runaway_reflex_and_the_panda_keeps_its_limits():
    from ftismc_drake.studies.stability import RUNAWAY_RATE, cell_scenario

    cell = Cell("ctc", 300.0, 20.0, 20.0, "truth", "none")
    assert cell_scenario(load_scenario(), cell, StudySpec()).arm.velocity_limit == [RUNAWAY_RATE] * 2
    assert cell_scenario(load_scenario("panda.yaml"), cell, StudySpec()).arm.velocity_limit == []


def test_need_driven_lag_damping_reads_the_torque_command_and_the_limits_only_when_on():
    from ftismc_drake.station.diagram import need_limits

    panda = load_scenario("panda.yaml")
    on = apply_overrides(panda, "{admittance: {stabilizer: lag_damping, lag_damping: {need_damping_ratio: 1.0}}}")
    built = build_diagram(on, "ctc")
    lag = built.diagram.GetSubsystemByName("lag_damping")
    assert lag.HasInputPort("torque") and not lag.HasInputPort("plant_state")  # the joint-speed sign off by default
    assert "lag_need" in built.log_layout
    limits = need_limits(on, built.model_plant)
    assert limits["torque_limit"] == (87.0,) * 4 + (12.0,) * 3 and limits["velocity_limit"] == ()
    speed = apply_overrides(on, "{admittance: {lag_damping: {need_joint_speed: 0.5}}}")
    assert need_limits(speed, built.model_plant)["velocity_limit"] == (2.175,) * 4 + (2.61,) * 3
    assert build_diagram(speed, "ctc").diagram.GetSubsystemByName("lag_damping").HasInputPort("plant_state")
    # The paper's arm has no torque limit: no torque sign (and no port); the option off: none of it.
    paper = apply_overrides(load_scenario(), "{admittance: {stabilizer: lag_damping, lag_damping: {need_damping_ratio: 1.0}}}")
    assert need_limits(paper, build_diagram(paper, "ctc").model_plant)["torque_limit"] == ()
    plain = apply_overrides(panda, "{admittance: {stabilizer: lag_damping}}")
    assert need_limits(plain, built.model_plant) == {}
    assert not build_diagram(plain, "ctc").diagram.GetSubsystemByName("lag_damping").HasOutputPort("need")


def test_model_gate_gives_ctc_its_servo_and_the_sliding_modes_exact_tracking():
    # The servo's mass is the heaviest task mass at q0: the largest eigenvalue of
    # (J M^-1 J^T)^-1, computed here from Drake's mass matrix and translational Jacobian.
    from pydrake.multibody.tree import JacobianWrtVariable

    from ftismc_drake.station.diagram import lag_model

    panda = apply_overrides(load_scenario("panda.yaml"),
                            "{admittance: {stabilizer: lag_damping, lag_damping: {model_gate: true}}, sensing: {force: observer}}")
    built = build_diagram(panda, "ctc")
    lag = built.diagram.GetSubsystemByName("lag_damping")
    assert "lag_model" in built.log_layout and lag.HasOutputPort("lag_counts")
    plant = built.model_plant
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, np.asarray(panda.arm.q0, dtype=float))
    m = plant.CalcMassMatrix(context)
    task = built.task
    frame = plant.GetFrameByName(task.frame)
    j = plant.CalcJacobianTranslationalVelocity(context, JacobianWrtVariable.kV, frame, np.asarray(task.point, dtype=float),
                                                plant.world_frame(), plant.world_frame())
    heaviest = float(np.max(np.linalg.eigvalsh(np.linalg.inv(j @ np.linalg.solve(m, j.T)))))
    servo = lag_model(panda, plant, task, "ctc")["servo"]
    assert (servo.kp, servo.kd) == (400.0, 40.0) and servo.mass == pytest.approx(heaviest, rel=1e-9)
    assert 4.0 < servo.mass < 6.0  # docs/stability.md: 0.91, 0.97, 4.87 kg at q0
    assert lag_model(panda, plant, task, "ismc_bsp") == {"model_axes": ((20.0, 20.0, 100.0),) * 3}  # no servo
    assert lag.model_unstable(3000.0) is False  # the Panda's ctc: stable without the lag term (the model gate)
    assert build_diagram(panda, "ismc_bsp").diagram.GetSubsystemByName("lag_damping").model_unstable(3000.0)
    plain = apply_overrides(panda, "{admittance: {lag_damping: {model_gate: false}}}")
    assert lag_model(plain, plant, task, "ctc") == {}
    assert not build_diagram(plain, "ctc").diagram.GetSubsystemByName("lag_damping").HasOutputPort("lag_counts")
