"""The run store and the run log: keys, reuse, resuming, the log's file, and file modes."""

import os
import stat

import numpy as np
import pytest

from ftismc_drake.runs.io import atomic_write_text
from ftismc_drake.runs.log import RunLog
from ftismc_drake.runs.store import STATUS_REJECTED, Run, run_all, run_key, saved_summary
from ftismc_drake.station.scenario import dump_scenario, load_scenario

SHORT = 0.05


@pytest.fixture(scope="module")
def text():
    return dump_scenario(load_scenario(duration=SHORT))


@pytest.fixture(scope="module")
def saved(text, tmp_path_factory):
    root = tmp_path_factory.mktemp("store")
    (run,) = run_all([Run(text, "pid", root / "pid")], workers=1)
    return root, run


def test_the_key_is_the_scenario_text_the_controller_and_the_code(text):
    assert run_key(text, "pid") == run_key(text, "pid")
    assert run_key(text, "pid") != run_key(text, "ctc")
    assert run_key(text, "pid") != run_key(text.replace("duration: 0.05", "duration: 0.06"), "pid")


def test_a_saved_run_is_complete_and_keyed(saved, text):
    root, run = saved
    assert not run.reused and run.folder == root / "pid"
    assert saved_summary(root / "pid", run_key(text, "pid"))["controller"] == "pid"
    assert saved_summary(root / "pid", run_key(text, "ctc")) is None
    log = run.log()
    assert log.t[-1] == pytest.approx(SHORT) and log.x.shape == (2, log.t.size)


def test_a_current_run_is_reused_and_a_stale_or_missing_one_is_run(saved, text, tmp_path):
    root, first = saved
    stamp = (root / "pid" / "log.npz").stat().st_mtime_ns
    other = text.replace("duration: 0.05", "duration: 0.04")
    runs = [Run(text, "pid", tmp_path / "pid", also=(root / "pid",)), Run(other, "pid", root / "pid")]
    lines = []
    again, stale = run_all(runs, workers=1, say=lines.append)
    assert again.reused and again.folder == root / "pid" and again.summary == first.summary
    assert not stale.reused and stale.log().t[-1] == pytest.approx(0.04)
    assert lines[:2] == [f"[reused] pid: saved run {runs[0].key[:12]} in {root / 'pid'}", "1 runs to do, 1 reused"]
    assert lines[2].startswith("[1/1] pid: ok, rmse [")
    # The stale run replaced the one saved in that folder, so the first is no longer there.
    assert saved_summary(root / "pid", run_key(text, "pid")) is None
    assert (root / "pid" / "log.npz").stat().st_mtime_ns != stamp


def test_the_same_run_asked_twice_is_simulated_once(text, tmp_path):
    lines = []
    a, b = run_all([Run(text, "ctc", tmp_path / "a"), Run(text, "ctc", tmp_path / "b")], workers=1, say=lines.append)
    assert lines[0] == "1 runs to do, 0 reused" and len(lines) == 2
    assert a == b and a.folder == tmp_path / "a" and not (tmp_path / "b").exists()


def test_a_refused_run_is_recorded_when_asked_to_keep_going(text, tmp_path):
    bad = text.replace("rho: 40.0", "rho: -1.0")
    assert bad != text
    with pytest.raises(ValueError, match="gains.switching.rho"):
        run_all([Run(bad, "ismc_pid", tmp_path / "x")], workers=1)
    (run,) = run_all([Run(bad, "ismc_pid", tmp_path / "x")], workers=1, keep_going=True)
    assert run.summary["status"] == STATUS_REJECTED and "gains.switching.rho" in run.summary["failure"]
    assert not (tmp_path / "x" / "summary.json").exists()


# ---- the log --------------------------------------------------------------------------------------

def test_the_log_reads_like_a_dict_and_round_trips_bit_for_bit(saved, tmp_path):
    log = saved[1].log()
    assert log["x"] is log.x and "x" in log and "sigma" not in log and "tau_cmd" not in log
    assert list(log)[:3] == ["t", "q", "v"] and len(log) == len(log.as_dict())
    with pytest.raises(KeyError):
        log["sigma"]
    # Signals someone adds later travel with the log without a new field.
    log["f_sensed"] = np.arange(2.0 * log.t.size).reshape(2, -1)
    log["sigma"] = np.zeros((2, log.t.size))
    again = RunLog.load(log.save(tmp_path / "log.npz"))
    assert list(again) == list(log) and set(again.extra) == {"f_sensed"}
    for name in log:
        np.testing.assert_array_equal(again[name], log[name])
        assert again[name].dtype == log[name].dtype
    assert RunLog.load(tmp_path).t.size == log.t.size  # a folder means its log.npz


def test_a_log_missing_a_signal_is_refused_by_name(tmp_path):
    np.savez(tmp_path / "log.npz", t=np.zeros(3), x=np.zeros((2, 3)))
    with pytest.raises(ValueError, match=r"lacks the signals q, v, vdot"):
        RunLog.load(tmp_path / "log.npz")
    with pytest.raises(FileNotFoundError):
        RunLog.load(tmp_path / "none")


def test_first_keeps_the_leading_samples_of_every_signal(saved):
    log = saved[1].log()
    head = log.first(5)
    assert head.t.size == 5 and all(head[k].shape[-1] == 5 for k in head)
    np.testing.assert_array_equal(head.tau, log.tau[:, :5])


# ---- file modes -----------------------------------------------------------------------------------

@pytest.mark.parametrize("umask, mode", [(0o022, 0o644), (0o077, 0o600), (0o002, 0o664)])
def test_written_files_honour_the_umask(tmp_path, umask, mode):
    old = os.umask(umask)
    try:
        path = atomic_write_text(tmp_path / "out.txt", "x")
    finally:
        os.umask(old)
    assert stat.S_IMODE(path.stat().st_mode) == mode
