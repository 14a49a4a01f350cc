"""`ftismc bench` runs end to end and writes the documented JSON shape (nothing is timed here)."""

import json

from ftismc_drake.studies.bench import anchor_diagram
from ftismc_drake.cli import main


def test_bench_writes_every_run_with_its_ratio_to_the_anchor(tmp_path, capsys):
    out = tmp_path / "bench.json"
    assert main(["bench", "--controllers", "ftismc_bsp,pid", "--duration", "0.05", "--repeats", "1",
                 "--out", str(out)]) == 0
    result = json.loads(out.read_text())
    assert result["anchor_us_per_eval"] > 0
    keys = {"controller", "mode", "wall_s", "steps", "derivative_evaluations", "us_per_eval",
            "ratio_to_anchor", "realtime_factor"}
    runs = {(r["controller"], r["mode"]): r for r in result["runs"]}
    assert set(runs) == {(c, m) for c in ("ftismc_bsp", "pid") for m in ("continuous", "discrete")}
    for r in runs.values():
        assert keys <= r.keys()
        assert r["derivative_evaluations"] > 0 and r["steps"] > 0
        assert r["ratio_to_anchor"] == round(r["us_per_eval"] / result["anchor_us_per_eval"], 2)
        assert r["ratio_to_anchor_with_environment"] == round(
            r["us_per_eval"] / result["anchor_with_environment_us_per_eval"], 2)
    # 50 samples at 1 kHz: discrete mode steps at least once per controller period.
    assert runs[("ftismc_bsp", "discrete")]["steps"] >= 50
    assert "Drake InverseDynamicsController" in capsys.readouterr().out


def test_anchor_is_drakes_inverse_dynamics_controller_on_the_paper_arm(paper):
    diagram, plant = anchor_diagram(paper)
    names = {s.get_name() for s in diagram.GetSystems()}
    assert "inverse_dynamics_controller" in names
    assert plant.num_positions() == len(paper.arm.q0) == 2
    assert not {"human_force", "lumped_disturbance"} & names


def test_anchor_with_environment_applies_the_push_and_the_disturbance(paper):
    diagram, plant = anchor_diagram(paper, environment=True)
    names = {s.get_name() for s in diagram.GetSystems()}
    assert {"inverse_dynamics_controller", "human_force", "lumped_disturbance"} <= names
    context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    plant.SetPositions(plant_context, paper.arm.q0)
    context.SetTime(15.0)  # mid-push: 2 a per axis (eq 36)
    # The arm at rest with the controller's torque removed: only gravity, F(q) and the push act.
    forces = plant.get_applied_generalized_force_input_port().Eval(plant_context)
    assert abs(forces[0]) > 0 and forces[0] == -forces[1]  # -F(q) = [-f, f] (eq 35)
    spatial = plant.get_applied_spatial_force_input_port().Eval(plant_context)
    assert len(spatial) == 1
    assert list(spatial[0].F_Bq_W.translational()) == [10.0, 0.0, 10.0]
