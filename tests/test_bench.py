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


def test_bench_systems_times_every_piece_of_the_chain_and_the_floor(tmp_path, capsys):
    out = tmp_path / "systems.json"
    assert main(["bench", "--systems", "--controllers", "ftismc_bsp,pid", "--modes", "discrete",
                 "--samples", "5", "--out", str(out)]) == 0
    result = json.loads(out.read_text())
    assert {"C++ PassThrough", "Python LeafSystem, vector output", "Python LeafSystem, abstract output",
            "anchor (bare): CalcTimeDerivatives"} <= result["floor"].keys()
    assert "the six queries in a row, after a state change" in result["plant_queries"]
    layer = result["controllers"]["ftismc_bsp (discrete)"]
    assert {"TaskSpaceModel.task_state", "FixedTimeBackstepping.task_force", "ISMC layer.sliding_variable",
            "TaskForceToTorque.generalized_force", "TaskForceToSpatialForces.spatial_forces",
            "RunMonitor check (per check)"} <= layer.keys()
    assert "ISMC layer.sliding_variable" not in result["controllers"]["pid (discrete)"]
    assert "TaskPid.integrand" in result["controllers"]["pid (discrete)"]
    for rows in [result["floor"], result["plant_queries"], *result["controllers"].values()]:
        assert all(0 < r["min_us"] <= r["median_us"] for r in rows.values())
    assert "| TaskSpaceModel.task_state |" in capsys.readouterr().out


def test_target_rows_judge_each_target_against_the_anchor_with_the_world():
    from ftismc_drake.studies.bench import target_rows

    def run(name, mode, ratio, wall=1.0):
        return {"controller": name, "mode": mode, "ratio_to_anchor_with_environment": ratio, "wall_s": wall,
                "wall_s_median": wall, "derivative_evaluations": 10}

    result = {"duration_s": 30.0, "runs": [run("pid", "discrete", 2.1), run("ftismc_bsp", "discrete", 1.7, 4.9),
                                           run("pid", "continuous", 3.9)]}
    rows = {r["target"].split(":")[0]: r for r in target_rows(result)}
    assert rows["discrete"]["met"] is False and "over: pid" in rows["discrete"]["measured"]
    assert rows["continuous"]["met"] is True
    assert rows["30 s discrete ftismc_bsp"]["met"] is True
    assert all(not r["target"].startswith("30 s") for r in target_rows({**result, "duration_s": 2.0}))
    # On a real arm the one target is discrete ftismc_bsp against the anchor on that arm.
    panda = target_rows({**result, "scenario": "panda"})
    assert [r["met"] for r in panda] == [True] and panda[0]["target"].startswith("panda: discrete ftismc_bsp")
