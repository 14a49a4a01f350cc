"""The studies as `ftismc` commands (issue 22, item 5): `limits`, `mismatch`, `sensing` and
`reaching`, each on a tiny paper scenario, resumed from its run store, and their bad options
refused in one line before any simulation."""

import csv
import json
import time

import numpy as np
import pytest

from ftismc_drake import cli
from ftismc_drake.runs.log import RunLog

# A short paper scenario whose scores exist: the push and the scoring window inside 0.1 s.
SHORT = ["--set", "human: {t_on: 0.02, t_off: 0.08, ramp: 0.02}", "--set", "metrics: {rmse_after: 0.03}"]
ONE = ["--workers", "1"]  # in this process: a pool's start-up would cost more than these runs


def run_cli(capsys, *argv):
    status = cli.main([str(a) for a in argv])
    captured = capsys.readouterr()
    return status, captured.out.splitlines(), [line for line in captured.err.splitlines() if line.strip()]


def rows_of(path):
    with open(path, newline="") as handle:
        return list(csv.DictReader(handle))


def reused(out_lines, ran, kept):
    return f"{ran} runs to do, {kept} reused" in out_lines


# ---- ftismc limits -----------------------------------------------------------------------------

def test_limits_table_against_the_logged_torque_and_resumed(capsys, tmp_path):
    limit = [30.0, 12.0]
    argv = ["limits", "--scenario", "paper.yaml", *SHORT, "--set", f"arm: {{torque_limit: {limit}}}",
            "--duration", "0.1", "--controllers", "pid", "--switched", "ftismc_bsp", "--kinds", "sign,saturation",
            "--chatter", *ONE, "--out", tmp_path]
    status, out, err = run_cli(capsys, *argv)
    assert status == 0, err
    assert reused(out, 2, 0)
    rows = rows_of(tmp_path / "limits.csv")
    assert [(r["controller"], r["switching"]) for r in rows] == [("pid", "-"), ("ftismc_bsp", "saturation")]
    # The table's worst peak ratio is max |commanded tau_i| / limit_i of the saved log.
    logs = RunLog.load(tmp_path / "runs" / "paper" / "sign" / "pid" / "log.npz")
    ratio = np.max(np.abs(logs["tau_cmd"]), axis=1) / limit
    assert float(rows[0]["worst_peak_torque_ratio"]) == pytest.approx(ratio.max(), rel=1e-6)
    assert int(rows[0]["worst_joint"]) == int(np.argmax(ratio)) + 1
    assert any(line.startswith("paper pid (sign)") and "switching amplitude" in line for line in out)
    table = (tmp_path / "limits.csv").read_text()
    status, out, _ = run_cli(capsys, *argv)
    assert status == 0 and reused(out, 0, 2)
    assert (tmp_path / "limits.csv").read_text() == table


# ---- ftismc tune (rho and v0) ---------------------------------------------------------------------

def test_tune_resumes_its_two_runs_from_the_store(capsys, tmp_path):
    argv = ["tune", *SHORT, "--duration", "0.1", "--out", tmp_path]
    status, out, err = run_cli(capsys, *argv)
    assert status == 0, err
    assert out.count("1 runs to do, 0 reused") == 2  # the measuring run, then the check
    proposal = (tmp_path / "tune.json").read_text()
    status, out, _ = run_cli(capsys, *argv)
    assert status == 0 and out.count("0 runs to do, 1 reused") == 2
    assert (tmp_path / "tune.json").read_text() == proposal
    assert {p.name for p in (tmp_path / "runs").iterdir()} == {"measure", "check"}


# ---- ftismc mismatch ---------------------------------------------------------------------------

def test_mismatch_on_the_paper_arm_and_resumed(capsys, tmp_path):
    argv = ["mismatch", *SHORT, "--duration", "0.1", "--controllers", "ctc", "--kinds", "payload", *ONE, "--out", tmp_path]
    status, out, err = run_cli(capsys, *argv)
    assert status == 0, err
    assert reused(out, 5, 0)
    rows = rows_of(tmp_path / "mismatch.csv")
    assert [(r["kind"], float(r["size"])) for r in rows] == [("none", 0.0)] + [("payload", s) for s in (5, 10, 20, 40)]
    errors = [float(r["rmse_after_1s"]) for r in rows]
    assert all(np.isfinite(errors)) and len(set(errors)) == 5  # each payload moves the arm
    assert (tmp_path / "mismatch.png").is_file() and "ctc / ftismc_bsp" not in (tmp_path / "mismatch.md").read_text()
    status, out, _ = run_cli(capsys, *argv)
    assert status == 0 and reused(out, 0, 5)
    assert [r["rmse_after_1s"] for r in rows_of(tmp_path / "mismatch.csv")] == [r["rmse_after_1s"] for r in rows]


# ---- ftismc sensing ----------------------------------------------------------------------------

def test_sensing_pairs_and_resumed(capsys, tmp_path):
    argv = ["sensing", *SHORT, "--duration", "0.1", "--pairs", "ctc:truth,ctc:sensor", *ONE, "--out", tmp_path]
    status, out, err = run_cli(capsys, *argv)
    assert status == 0, err
    assert reused(out, 2, 0)
    truth, sensor = rows_of(tmp_path / "sensing.csv")
    assert (truth["sensing"], sensor["sensing"]) == ("truth", "sensor")
    # The true force is read exactly; the sensor's filter and noise read it with an error.
    assert float(truth["force_estimate_rmse_N"]) == 0.0 < float(sensor["force_estimate_rmse_N"])
    summary = json.loads((tmp_path / "runs" / "sensor" / "ctc" / "summary.json").read_text())
    assert float(sensor["tracking_rmse_mm"]) == pytest.approx(1e3 * np.linalg.norm(summary["rmse_windowed"]))
    assert not (tmp_path / "runs" / "sensor" / "ctc" / "log.npz").exists()  # summary-only runs
    status, out, _ = run_cli(capsys, *argv)
    assert status == 0 and reused(out, 0, 2)


# ---- ftismc reaching ---------------------------------------------------------------------------

def test_reaching_one_start_and_one_pulse_resumed(capsys, tmp_path):
    argv = ["reaching", "--n", "1", "--n-pulse", "1", "--controllers", "ftismc_bsp", "--duration", "0.2",
            "--pulse-duration", "0.3", *ONE, "--out", tmp_path]
    status, out, err = run_cli(capsys, *argv)
    assert status == 0, err
    assert reused(out, 2, 0)
    reach, pulse = rows_of(tmp_path / "cases.csv")
    assert (reach["study"], pulse["study"]) == ("reaching", "pulse")
    # capture_s0 false starts sigma at s(e(0), edot(0)), off zero; the pulse's t0 is its end.
    assert float(reach["t0"]) == 0.0 and float(reach["sigma_t0"]) > 1e-4
    assert 0.17 <= float(pulse["t0"]) <= 0.25
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert set(summary["verdicts"]) == {"reaching 1000 Hz ftismc_bsp", "pulse 1000 Hz ftismc_bsp"}
    assert all((tmp_path / f).is_file() for f in ("reaching.png", "pulse.png", "t1.png"))
    table = (tmp_path / "cases.csv").read_text()
    status, out, _ = run_cli(capsys, *argv, "--no-figures")
    assert status == 0 and reused(out, 0, 2)
    assert (tmp_path / "cases.csv").read_text() == table  # the rows kept beside the runs


# ---- bad options: one line, exit 2, no simulation ----------------------------------------------

@pytest.mark.parametrize("argv, names", [
    (["limits", "--rate-limit", "fast"], "--rate-limit"),
    (["limits", "--rate-limit", "-5"], "--rate-limit"),
    (["limits", "--kinds", "sign,bang"], "--kinds"),
    (["limits", "--controllers", "pdi"], "--controllers"),
    (["limits", "--workers", "0"], "--workers"),
    (["mismatch", "--kinds", "payload,weight"], "--kinds"),
    (["mismatch", "--controllers", ""], "--controllers"),
    (["mismatch", "--skip-mismatch"], "--skip-mismatch"),
    (["sensing", "--pairs", "ctc"], "--pairs"),
    (["sensing", "--pairs", "ctc:camera"], "--pairs"),
    (["sensing", "--modes", "truth,guess"], "--modes"),
    (["reaching", "--controllers", "ctc"], "--controllers"),
    (["reaching", "--studies", "pulses"], "--studies"),
    (["reaching", "--ics", "1:x"], "--ics"),
    (["reaching", "--rates", "1000,0"], "--rates"),
    (["reaching", "--n", "0"], "--n"),
    (["reaching", "--pulse-duration", "0.2"], "--pulse-duration"),
])
def test_bad_options_give_one_line_before_any_run(capsys, tmp_path, argv, names):
    started = time.process_time()
    status, _, err = run_cli(capsys, *argv, "--out", tmp_path / "out")
    assert status == 2 and len(err) == 1, err
    assert err[0].startswith("ftismc: error: ") and names in err[0]
    assert time.process_time() - started < 3.0
    assert not (tmp_path / "out").exists()
