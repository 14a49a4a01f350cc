"""`ftismc run` writes the three outputs with the documented summary fields."""

import json
import subprocess
import sys

import numpy as np
import pytest

from ftismc_drake.cli import main
from ftismc_drake.runs.log import RunLog

REQUIRED = {"controller", "duration", "rmse", "rmse_after_1s", "settling_time", "max_abs_tau",
            "steps", "derivative_evaluations", "wall_s"}


@pytest.mark.parametrize("name", ["pid", "ctc"])
def test_run_writes_log_summary_and_figure(tmp_path, name):
    out = tmp_path / name
    assert main(["run", "--controller", name, "--duration", "2.0", "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert REQUIRED <= set(summary)
    assert summary["controller"] == name and summary["duration"] == 2.0
    assert len(summary["rmse"]) == 2 and summary["steps"] > 0
    log = RunLog.load(out / "log.npz")
    for key in ("t", "q", "v", "x", "x_r", "x_d", "f_e", "u", "tau"):
        assert key in log
    assert log["t"][-1] == pytest.approx(2.0)
    e = log["x"] - log["x_r"]
    late = np.max(np.abs(e[:, log["t"] > 1.5]))
    if name == "ctc":
        assert late < 0.5 * np.max(np.abs(e[:, 0]))  # converging from the 0.14 m start
    else:
        # The paper's model-free PID sags under gravity and the friction term (Table 1: its RMSE
        # is 0.12 m); its error stays bounded and the integral removes it only over ~kp/ki = 30 s.
        assert np.all(np.isfinite(e)) and late < 0.3
    assert (out / "tracking.png").stat().st_size > 10_000


def test_console_script_runs(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "ftismc_drake.cli", "run", "--controller", "ftismc_bsp",
         "--duration", "0.5", "--out", str(tmp_path)],
        capture_output=True, text=True, timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    assert "ftismc_bsp" in proc.stdout and (tmp_path / "summary.json").exists()


def test_run_with_the_observer_reports_the_force_estimate(tmp_path, capsys):
    out = tmp_path / "obs"
    overrides = "{sensing: {force: observer}, human: {t_on: 0.5, t_off: 1.8, ramp: 0.4}}"
    assert main(["run", "--controller", "ftismc_bsp", "--set", overrides, "--duration", "2.0", "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["sensing"] == "observer" and 0 < max(summary["force_estimate_rmse"]) < 2.0
    assert len(summary["compliance_rmse"]) == 2 and "f_sensed" in np.load(out / "log.npz").files
    assert "force estimate rmse" in capsys.readouterr().out


def test_bad_sensing_is_exit_status_2(capsys):
    assert main(["run", "--controller", "ctc", "--set", "{sensing: {force: telepathy}}"]) == 2
    assert "sensing.force" in capsys.readouterr().err


def test_default_output_folders_do_not_collide_across_scenarios(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    for scenario in ("paper.yaml", "three_link.yaml"):
        assert main(["run", "--scenario", scenario, "--controller", "ctc", "--duration", "0.05"]) == 0
    for name in ("paper", "three_link"):
        summary = json.loads((tmp_path / "results" / name / "ctc" / "summary.json").read_text())
        assert summary["scenario"] == name
    assert "-> results/three_link/ctc" in capsys.readouterr().out
