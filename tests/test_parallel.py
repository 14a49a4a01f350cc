"""Independent simulations run in worker processes give exactly what a serial run gives."""

import numpy as np

from ftismc_drake.runs.simulate import simulate
from ftismc_drake.runs.io import VOLATILE_SUMMARY_KEYS
from ftismc_drake.runs.parallel import run_jobs
from ftismc_drake.station.scenario import load_scenario

DURATION = 0.3  # s: past the first transient, long enough for sign switching to chatter


def one_run(name: str, mode: str) -> tuple[dict, dict]:
    """(summary without timings, logs) of a short run; module-level so workers can unpickle it."""
    scenario = load_scenario()
    scenario.control.mode = mode
    result = simulate(scenario, name, duration=DURATION)
    summary = {k: v for k, v in result.summary.items() if k not in VOLATILE_SUMMARY_KEYS}
    return summary, result.logs


def test_parallel_runs_equal_serial_runs_bit_for_bit():
    # Discrete sign switching is the case that amplifies any difference in arithmetic.
    jobs = [("ftismc_bsp", "discrete"), ("ismc_pid", "discrete"), ("ftismc_ctc", "continuous")]
    serial = run_jobs(one_run, jobs, workers=1)
    parallel = run_jobs(one_run, jobs, workers=2)
    for (name, mode), (s_sum, s_logs), (p_sum, p_logs) in zip(jobs, serial, parallel):
        assert s_sum == p_sum, f"{name} ({mode}): summaries differ"
        assert s_sum["status"] == "ok" and s_sum["controller"] == name
        assert s_logs.keys() == p_logs.keys()
        for key in s_logs:
            assert np.array_equal(s_logs[key], p_logs[key]), f"{name} ({mode}): log {key} differs"
    # The runs are different runs: a pool that returned one result for all would fail here.
    assert serial[0][0]["rmse"] != serial[1][0]["rmse"]
