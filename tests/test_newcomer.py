"""What a new user hits on the command line (issue 20, item 4): --out naming the wrong kind of path,
reruns into a run's folder, Ctrl-C, the limits line, the run line's settling time."""

import argparse
import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from ftismc_drake import cli
from ftismc_drake.cli.run import limits_line, settling_text
from ftismc_drake.runs import store
from ftismc_drake.runs.log import RunLog
from ftismc_drake.runs.simulate import simulate
from ftismc_drake.station.scenario import apply_overrides

ROOT = Path(__file__).resolve().parents[1]


def run_cli(capsys, *argv):
    """`ftismc argv` in this process: (exit status, stdout lines, stderr lines)."""
    status = cli.main(list(argv))
    captured = capsys.readouterr()
    return status, captured.out.splitlines(), [line for line in captured.err.splitlines() if line.strip()]


def out_options() -> dict[str, str]:
    """Each subcommand with an --out option: the kind of path it names ("folder" or "file")."""
    parser = cli._parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    kinds = {}
    for name, p in sub.choices.items():
        if any("--out" in a.option_strings for a in p._actions):
            kinds[name] = p.get_default("_out_kind")
    return kinds


# ---- --out names the wrong kind of path ---------------------------------------------------------

# The arguments each subcommand needs besides --out to start its work (a simulation or a study).
REQUIRED = {"run": ["--controller", "pid"], "reproduce": [], "plot": ["DIR"], "bench": [],
            "sweep": ["--controller", "pid", "--grid", "gains.switching.rho=[20]"], "tune": [],
            "serve": ["--controller", "ctc"], "sim-robot": [], "ensemble": [], "work-precision": [], "stability": [],
            "limits": [], "mismatch": [], "sensing": [], "reaching": []}


def test_every_out_option_says_what_it_names():
    kinds = out_options()
    assert {"run", "reproduce", "plot", "bench", "sweep", "tune"} <= set(kinds)
    assert all(kind in ("folder", "file") for kind in kinds.values()), kinds
    assert set(kinds) <= set(REQUIRED), f"add the new subcommand to REQUIRED: {set(kinds) - set(REQUIRED)}"


@pytest.mark.parametrize("command", sorted(REQUIRED))
def test_out_of_the_wrong_kind_fails_before_any_work(command, capsys, tmp_path, monkeypatch):
    kind = out_options()[command]
    existing = tmp_path / "existing.csv"
    existing.write_text("not a folder\n")
    wrong = existing if kind == "folder" else tmp_path
    args = [str(tmp_path) if a == "DIR" else a for a in REQUIRED[command]]
    started = time.process_time()
    status, _, err = run_cli(capsys, command, *args, "--out", str(wrong))
    assert status == 2 and len(err) == 1, err
    assert err[0].startswith("ftismc: error: --out: ") and str(wrong) in err[0]
    assert ("existing file" if kind == "folder" else "existing folder") in err[0]
    assert time.process_time() - started < 5.0  # no simulation ran (one is ~1 s of CPU at least)
    assert existing.read_text() == "not a folder\n"


def test_out_below_a_file_fails_for_either_kind(capsys, tmp_path):
    (tmp_path / "f").write_text("")
    for command in ("run", "bench"):
        args = REQUIRED[command]
        status, _, err = run_cli(capsys, command, *args, "--out", str(tmp_path / "f" / "sub.json"))
        assert status == 2 and len(err) == 1 and "on the path of" in err[0], err


def test_out_of_the_right_kind_passes_the_check(tmp_path):
    from ftismc_drake.cli.common import check_out

    check_out(argparse.Namespace(out=str(tmp_path), _out_kind="folder"))
    check_out(argparse.Namespace(out=str(tmp_path / "new" / "deeper"), _out_kind="folder"))
    (tmp_path / "t.csv").write_text("")
    check_out(argparse.Namespace(out=str(tmp_path / "t.csv"), _out_kind="file"))


# ---- a run folder holds one run ------------------------------------------------------------------

def test_a_rerun_replaces_the_earlier_run_and_only_its_files(capsys, tmp_path):
    out = tmp_path / "run"
    argv = ["run", "--duration", "0.1", "--out", str(out)]
    assert run_cli(capsys, *argv, "--controller", "ismc_bsp")[0] == 0
    assert (out / "sliding.png").is_file()
    (out / "notes.txt").write_text("mine\n")
    status, _, err = run_cli(capsys, *argv, "--controller", "pid")
    assert status == 0
    assert len(err) == 1 and err[0].startswith(f"ftismc: {out} held an earlier run (ismc_bsp on paper, status ok)")
    assert "sliding.png" in err[0] and "log.npz" in err[0] and "notes.txt" not in err[0]
    assert not (out / "sliding.png").exists()  # the earlier run's figure did not stay behind
    assert (out / "notes.txt").read_text() == "mine\n"
    assert json.loads((out / "summary.json").read_text())["controller"] == "pid"
    assert sorted(p.name for p in out.iterdir()) == sorted(
        ["human_force.png", "inputs.png", "log.npz", "notes.txt", "summary.json", "timing.json", "tracking.png"])
    # The same run again replaces nothing and says nothing: its files come out identical.
    first = (out / "summary.json").read_bytes()
    status, _, err = run_cli(capsys, *argv, "--controller", "pid")
    assert status == 0 and err == [] and (out / "summary.json").read_bytes() == first


def test_a_failed_run_replaces_an_earlier_run_of_the_same_scenario(capsys, tmp_path):
    out = tmp_path / "run"
    argv = ["run", "--controller", "pid", "--duration", "0.2", "--out", str(out)]
    assert run_cli(capsys, *argv)[0] == 0
    status, _, err = run_cli(capsys, *argv, "--set", "disturbance: {scale: 1.0e300}")
    assert status == 1
    assert err[0].startswith(f"ftismc: {out} held an earlier run (pid on paper, status ok)")
    assert json.loads((out / "summary.json").read_text())["status"] == "failed"


def test_store_clear_removes_only_the_named_files(tmp_path):
    for name in ("summary.json", "log.npz", "inputs.png", "other.png"):
        (tmp_path / name).write_text("")
    assert store.earlier_run(tmp_path) == {}  # an unreadable summary: a run, of unknown kind
    assert store.clear(tmp_path, also=("inputs.png", "sliding.png")) == ["summary.json", "log.npz", "inputs.png"]
    assert [p.name for p in tmp_path.iterdir()] == ["other.png"]
    assert store.earlier_run(tmp_path) is None


# ---- Ctrl-C ----------------------------------------------------------------------------------------

# The child marks on stdout when the simulation is under way, so the test interrupts the
# simulation, not the imports (which take seconds on a loaded machine).
CHILD = textwrap.dedent("""
    import sys
    import ftismc_drake.runs.simulate as simulate_module
    from ftismc_drake import cli

    class MarkedSimulator(simulate_module.Simulator):
        def Initialize(self, *args):
            status = super().Initialize(*args)
            print("SIMULATING", flush=True)
            return status

    simulate_module.Simulator = MarkedSimulator
    sys.exit(cli.main(sys.argv[1:]))
""")


@pytest.mark.timeout(300)
def test_ctrl_c_keeps_the_logs_and_an_interrupted_summary(tmp_path):
    out = tmp_path / "run"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    child = subprocess.Popen([sys.executable, "-c", CHILD, "run", "--controller", "pid", "--duration", "600",
                              "--out", str(out)], cwd=ROOT, env=env, stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True,
                             preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    assert child.stdout.readline().strip() == "SIMULATING"
    time.sleep(1.0)
    child.send_signal(signal.SIGINT)
    _, err = child.communicate(timeout=240)
    assert child.returncode == 130, err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("ftismc: interrupted at t = "), lines
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "interrupted" and 0 < s["simulated_s"] < 600
    log = RunLog.load(out)
    assert log.t.size > 10 and log.t[-1] <= s["simulated_s"] and np.all(np.isfinite(log.q))
    assert (out / "tracking.png").is_file()
    # Kept for the reader, never reused by a study as a result.
    assert store.saved_summary(out, s[store.KEY]) is None


# ---- the lines a run prints ----------------------------------------------------------------------------

def test_limits_line_names_what_exceeded_by_how_much_and_how_long(paper):
    limit = 60.0
    result = simulate(apply_overrides(paper, f"arm: {{torque_limit: [{limit}, {limit}]}}"), "ftismc_bsp",
                      duration=0.3)
    s, logs = result.summary, result.logs
    line = limits_line(s, logs)
    assert line.startswith("limits: BEYOND the limits: joint 1 torque ")
    dt = float(np.median(np.diff(logs.t)))
    for j in range(2):
        peak = np.max(np.abs(logs.tau_cmd[j]))
        ms = 1e3 * dt * np.sum(np.abs(logs.tau_cmd[j]) > limit)
        assert ms > 0  # both joints saturate at the start
        assert f"joint {j + 1} torque {peak:.4g} N m against its limit 60 N m ({peak / limit:.3g}x), {ms:.4g} ms beyond" in line
    assert "(torque limit action: saturate)" in line and "0.00" not in line
    # Without the logs: the saturated fraction times the simulated time.
    ms0 = 1e3 * s["saturated_fraction"][0] * s["simulated_s"]
    assert f"{ms0:.4g} ms beyond" in limits_line(s)


def test_limits_line_within_the_limits_gives_the_worst_ratio():
    s = {"torque_limit": [10.0, 10.0], "peak_torque_ratio": [0.5, 0.25], "torque_limit_action": "saturate",
         "velocity_limit": [2.0, None], "peak_velocity_ratio": [0.125, None]}
    assert limits_line(s) == ("limits: within the limits, worst peak torque 0.5x, velocity 0.125x of the limit "
                              "(torque limit action: saturate)")
    s["peak_velocity_ratio"] = [1.5, None]  # a velocity beyond: no duration without the logs
    assert limits_line(s) == ("limits: BEYOND the limits: joint 1 velocity 3 rad/s against its limit 2 rad/s "
                              "(1.5x) (torque limit action: saturate)")
    s["peak_velocity_ratio"] = [1.0, None]  # at the limit is within it
    assert limits_line(s).startswith("limits: within")


def test_settling_text_says_never_rather_than_none():
    assert settling_text(None, 1e-3) == "never settled into 1 mm"
    assert settling_text(0.0812, 1e-3) == "settled into 1 mm in 0.0812 s"


def test_the_readme_gives_the_push_as_eq_36_makes_it():
    """eq 36 peaks at twice its amplitude: the README's amplitude is paper.yaml's, its peak 2 a."""
    import re

    from ftismc_drake.station.scenario import load_scenario
    from ftismc_drake.systems.human_force import push_profile

    h = load_scenario().human
    text = (ROOT / "README.md").read_text()
    match = re.search(r"amplitude `a_i = (\d+(?:\.\d+)?) N` per axis, so it peaks at `2 a_i = (\d+(?:\.\d+)?) N`", text)
    assert match, "README: the push's amplitude and peak"
    a, peak = float(match.group(1)), float(match.group(2))
    assert all(abs(v) == a for v in h.amplitudes)
    profile = max(push_profile(t, h.t_on, h.t_off, h.ramp) for t in np.linspace(0.0, 30.0, 30001))
    assert profile == pytest.approx(2.0) and peak == pytest.approx(a * profile)
    assert "5 N per axis" not in text
