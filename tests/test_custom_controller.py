"""The controller contract (docs/architecture.md, "Controller contract"): a user's own nominal
law runs from diagrams/custom_nominal.py and from the CLI through the same run and plot path as
a shipped controller; a bad factory or spec is one line naming what is wrong."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import PassThrough

from ftismc_drake import cli
from ftismc_drake.arms.plant import make_model_plant
from ftismc_drake.runs.log import RunLog
from ftismc_drake.station.diagram import build_diagram
from ftismc_drake.systems.controllers import ControllerSpec, Execution, make_controller
from ftismc_drake.systems.task_space import TaskSelection

REPO = Path(__file__).resolve().parents[1]
SCRIPT = REPO / "diagrams" / "custom_nominal.py"
FIGURES = ("tracking.png", "inputs.png", "human_force.png", "sliding.png")


def check_run_folder(out: Path, duration: float) -> dict:
    """The folder a run writes, with the user's controller in it, tracking the reference."""
    summary = json.loads((out / "summary.json").read_text())
    assert summary["controller"] == "ftismc_pdff" and summary["status"] == "ok"
    assert summary["simulated_s"] == pytest.approx(duration)
    for name in FIGURES:
        assert (out / name).stat().st_size > 10_000, name
    logs = RunLog.load(out)
    assert {"sigma", "u0"} <= set(logs)  # the FTISMC layer's outputs are logged like a shipped one's
    late = logs["t"] >= 0.5 * duration
    assert np.max(np.abs(logs["x"] - logs["x_r"])[:, late]) < 2e-3
    return summary


def test_the_custom_nominal_script_runs_and_plots_like_any_run(tmp_path):
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")])}
    proc = subprocess.run([sys.executable, str(SCRIPT), "--duration", "1.0", "--out", str(tmp_path / "run")],
                          capture_output=True, text=True, env=env, cwd=tmp_path, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith("ftismc_pdff: rmse [")
    check_run_folder(tmp_path / "run", 1.0)


def test_the_cli_runs_a_factory_named_module_colon_factory(tmp_path, monkeypatch, capsys):
    monkeypatch.syspath_prepend(str(REPO / "diagrams"))
    out = tmp_path / "run"
    assert cli.main(["run", "--controller", "custom_nominal:factory", "--duration", "0.6", "--out", str(out)]) == 0
    summary = check_run_folder(out, 0.6)
    # The same numbers as the factory handed to build_diagram in Python: one path, not two.
    import custom_nominal
    from ftismc_drake.runs.simulate import simulate
    from ftismc_drake.station.scenario import load_scenario

    scenario = load_scenario()
    scenario.duration = 0.6
    assert simulate(scenario, custom_nominal.factory).summary["rmse"] == summary["rmse"]


@pytest.fixture
def spec(two_link) -> ControllerSpec:
    return ControllerSpec(two_link, TaskSelection("ee", (0.0, 0.0, 0.0), ("x", "y"), (0.0, 0.0)),
                          Execution("discrete", 1e-3), (0.5, 1.0))


def test_the_spec_checks_its_parts_against_its_own_model_plant(two_link):
    task = TaskSelection("ee", (0.0, 0.0, 0.0), ("x", "y"), (0.0, 0.0))
    with pytest.raises(ValueError, match=r"^ControllerSpec.q_posture: must have 2 entries .*got 3$"):
        ControllerSpec(two_link, task, q_posture=(0.1, 0.2, 0.3))
    with pytest.raises(ValueError, match=r"^ControllerSpec.task.frame: no frame 'tip'"):
        ControllerSpec(two_link, TaskSelection("tip", (0.0, 0.0, 0.0), ("x", "y"), (0.0, 0.0)), q_posture=(0, 0))
    with pytest.raises(ValueError, match=r"^ControllerSpec.task: 3 task axes need at least as many joints"):
        ControllerSpec(two_link, TaskSelection("ee", (0.0, 0.0, 0.0), ("x", "y", "z"), (0, 0, 0)), q_posture=(0, 0))
    with pytest.raises(ValueError, match=r"^ControllerSpec.task.origin: must have 2 entries, got 1$"):
        ControllerSpec(two_link, TaskSelection("ee", (0.0, 0.0, 0.0), ("x", "y"), (0.0,)), q_posture=(0, 0))
    with pytest.raises(ValueError, match=r"^Execution.period: must be > 0 s, got 0.0$"):
        Execution("discrete", 0.0)
    with pytest.raises(ValueError, match=r"^Execution.mode: must be one of continuous, discrete"):
        Execution("sampled")


def test_the_spec_is_all_a_registered_controller_is_built_from(spec):
    ctrl = make_controller("ftismc_bsp", spec)
    assert ctrl.get_name() == "ftismc_bsp"
    assert ctrl.GetInputPort("reference").size() == 6 and ctrl.GetOutputPort("generalized_force").size() == 2
    assert ctrl.HasOutputPort("sliding_variable") and not make_controller("pid", spec).HasOutputPort("sliding_variable")


def test_the_layer_takes_its_reaching_law_from_its_surface(spec):
    from ftismc_drake.systems.controllers import ReachingGains
    from ftismc_drake.systems.controllers.surfaces import make_surface, SurfaceGains
    from ftismc_drake.systems.switching import sig

    r, g = ReachingGains(), SurfaceGains()
    assert make_surface("linear", g).reach(0.3, r) == r.linear_k * 0.3
    for kind in ("fixed_time", "nonsingular"):
        assert make_surface(kind, g).reach(-0.3, r) == r.k3 * sig(-0.3, r.p) + r.k4 * sig(-0.3, r.q)


def wrong_ports(spec):
    builder = DiagramBuilder()
    through = builder.AddSystem(PassThrough(2 * spec.num_velocities))
    builder.ExportInput(through.get_input_port(), "plant_state")
    builder.ExportOutput(through.get_output_port(), "generalized_force")
    return builder.Build()


def test_a_factory_without_the_contract_ports_is_refused_before_simulating(paper):
    with pytest.raises(ValueError, match=r"^controller factory 'wrong_ports': the diagram has no port 'reference'"):
        build_diagram(paper, wrong_ports)
    with pytest.raises(ValueError, match=r"^controller factory 'not_a_diagram': must return a pydrake Diagram"):
        build_diagram(paper, not_a_diagram)


def not_a_diagram(spec):
    return make_model_plant("two_link.sdf")


@pytest.mark.parametrize("controller, expected", [
    ("no_such_module:factory", "--controller: cannot import 'no_such_module': ModuleNotFoundError: "
                               "No module named 'no_such_module' (put its folder on PYTHONPATH"),
    ("custom_nominal:nope", "--controller: 'custom_nominal' has no 'nope'"),
    ("custom_nominal:np", "--controller: 'custom_nominal:np' is a module, not a controller factory"),
    ("missing/file.py:factory", "--controller: cannot import 'missing/file.py': FileNotFoundError: no file missing/file.py"),
    ("{tmp}/returns_none.py:factory", "controller factory 'factory': must return a pydrake Diagram, got NoneType"),
    ("{tmp}/broken.py:factory", "--controller: cannot import '{tmp}/broken.py': NameError: name 'undefined' is not defined"),
])
def test_a_bad_module_colon_factory_is_one_line_and_exit_2(capsys, monkeypatch, tmp_path, controller, expected):
    monkeypatch.syspath_prepend(str(REPO / "diagrams"))
    (tmp_path / "returns_none.py").write_text("def factory(spec):\n    return None\n")
    (tmp_path / "broken.py").write_text("undefined\n")
    controller, expected = controller.format(tmp=tmp_path), expected.format(tmp=tmp_path)
    status = cli.main(["run", "--controller", controller, "--duration", "0.1"])
    lines = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert status == 2 and len(lines) == 1, lines
    assert lines[0].startswith(f"ftismc: error: {expected}"), lines[0]
