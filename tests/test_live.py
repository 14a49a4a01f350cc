"""`ftismc live`: the Meshcat sliders drive the human force, and the arm answers the right way.

Run headless and faster than real time (`realtime=False`); the sliders are moved from Python
with Meshcat.SetSliderValue, as the browser would move them.
"""

import os
import signal
import threading
import time

import numpy as np
import pytest
from pydrake.geometry import Meshcat, MeshcatParams

from ftismc_drake.cli import main
from ftismc_drake.station.scenario import apply_overrides, load_scenario
from ftismc_drake.studies.live import LiveConfig, LiveSession, safe_force_limit
from ftismc_drake.systems.meshcat_live import MeshcatSliders

PUSH_N, ON, OFF, END = 8.0, 0.5, 1.5, 2.5
# Critically damped admittance (k_b = 2 sqrt(k_m k_k), natural frequency 10 rad/s): the
# offset settles within the push and returns within a second of the release.
FAST_ADMITTANCE = "admittance: {mass: [1.0, 1.0], damping: [20.0, 20.0], stiffness: [100.0, 100.0]}"


def _meshcat() -> Meshcat:
    return Meshcat(MeshcatParams(host="localhost", show_stats_plot=False))


def _run(force: float) -> tuple[LiveSession, dict]:
    scenario = apply_overrides(load_scenario(), FAST_ADMITTANCE)
    session = LiveSession(scenario, "ftismc_bsp", meshcat=_meshcat(), realtime=False)
    session.advance_to(ON)
    session.set_force([force, 0.0])
    session.advance_to(OFF)
    session.set_force([0.0, 0.0])
    session.advance_to(END)
    return session, session.logs()


@pytest.fixture(scope="module")
def runs():
    still, still_logs = _run(0.0)
    pushed, pushed_logs = _run(PUSH_N)
    yield still_logs, pushed_logs, pushed
    still.close()
    pushed.close()


def _at(logs, key, t):
    return logs[key][:, int(np.searchsorted(logs["t"], t))]


def test_slider_sets_the_human_force(runs):
    _, logs, _ = runs
    t, f = logs["t"], logs["f_e"]
    # Read at the next slider sample (1 ms) after the slider moved.
    on = (t > ON + 2e-3) & (t < OFF)
    assert np.all(f[0, on] == PUSH_N) and np.all(f[1] == 0.0)
    assert np.all(f[0, (t < ON) | (t > OFF + 2e-3)] == 0.0)


def test_push_along_x_moves_reference_and_arm_along_x_and_back(runs):
    still, pushed, _ = runs
    static = PUSH_N / 100.0  # f / k_k, m
    dxr = _at(pushed, "x_r", OFF) - _at(still, "x_r", OFF)
    dx = _at(pushed, "x", OFF) - _at(still, "x", OFF)
    # The admittance offset has settled to f / k_k along x; z is untouched.
    assert dxr[0] == pytest.approx(static, rel=0.02)
    assert abs(dxr[1]) < 1e-12
    # The arm follows: it moved +x by nearly the same, and hardly along z.
    assert dx[0] == pytest.approx(static, rel=0.05)
    assert abs(dx[1]) < 0.05 * static
    # One second after the release both are back on the unpushed run.
    assert np.all(np.abs(_at(pushed, "x_r", END) - _at(still, "x_r", END)) < 0.01 * static)
    assert np.all(np.abs(_at(pushed, "x", END) - _at(still, "x", END)) < 0.05 * static)


def test_page_has_sliders_arm_paths_and_arrow(runs):
    _, _, session = runs
    m = session.meshcat
    assert set(session.slider_names) <= set(m.GetSliderNames())
    for path in ("/drake/visualizer", "/paths/desired", "/trails/reference/line", "/trails/actual/line",
                 "/force_arrow/shaft"):
        assert m.HasPath(path), path


def test_sliders_check_their_parameters():
    m = _meshcat()
    with pytest.raises(ValueError, match="MeshcatSliders.names"):
        MeshcatSliders(m, ["a", "a"], [-1, -1], [1, 1], 0.1, 1e-3)
    with pytest.raises(ValueError, match="MeshcatSliders.lower/upper"):
        MeshcatSliders(m, ["a"], [1.0], [-1.0], 0.1, 1e-3)
    with pytest.raises(ValueError, match="MeshcatSliders.period"):
        MeshcatSliders(m, ["a"], [-1.0], [1.0], 0.1, 0.0)


def test_cli_live_runs_for_a_duration_and_refuses_bad_input(capsys):
    assert main(["live", "--controller", "ctc", "--duration", "0.2"]) == 0
    out = capsys.readouterr().out
    assert "http://localhost:" in out and "stopped at t = 0.20 s" in out
    assert main(["live", "--duration", "-1"]) == 2
    assert "--duration" in capsys.readouterr().err


def test_default_slider_range_keeps_the_reference_in_reach(paper):
    # The paper's arm: reach 0.6 m, path up to 0.44 m from the shoulder, 0.02 m margin, and an
    # admittance that overshoots a step by 49 %: 0.14 m / (1.49 sqrt(2) / 100 N/m) = 6.66 N.
    limit = safe_force_limit(paper)
    assert limit == pytest.approx(6.66, abs=0.01)
    session = LiveSession(paper, "ctc", meshcat=_meshcat(), realtime=False)
    assert session.config.force_limit == 6.5  # rounded down to the 0.5 N increment
    session.set_force([50.0, -50.0])  # the page clamps to the range, as a dragged slider stops
    session.advance_to(0.01)
    assert np.array_equal(session.logs()["f_e"][:, -1], [6.5, -6.5])
    session.close()


def test_ctrl_c_stops_an_endless_run_at_once():
    # Even a push that drives the arm into its singularity, where the integrator takes tiny
    # steps (the reason for the default limit), stops on Ctrl-C within the current step.
    scenario = load_scenario()
    session = LiveSession(scenario, "ctc", meshcat=_meshcat(), realtime=False, config=LiveConfig(force_limit=20.0))
    session.set_force([20.0, 20.0])
    # The handler the run must put back (SIG_IGN when the suite runs in the background).
    before = signal.getsignal(signal.SIGINT)
    sent = []

    def interrupt_in_the_stiff_region():
        # Ctrl-C once the run is where the stretched arm holds the integrator (t = 0.77 s; 0.8 s
        # of this run otherwise takes under 1000 steps), however slowly the machine gets there
        # (a fixed delay is too short on a loaded machine).
        deadline = time.monotonic() + 240.0
        while session.simulator.get_num_steps_taken() <= 5000 and time.monotonic() < deadline:
            time.sleep(0.05)
        sent.append(time.monotonic())
        os.kill(os.getpid(), signal.SIGINT)

    threading.Thread(target=interrupt_in_the_stiff_region, daemon=True).start()
    assert session.run(None) is None
    stopped = time.monotonic()
    # It stopped within the current step, not at the end of a chunk.
    assert sent and stopped - sent[0] < 10.0
    assert session.context.get_time() < 1.0 and session.simulator.get_num_steps_taken() > 5000
    assert signal.getsignal(signal.SIGINT) is before
    session.close()


# --- the human-arm sliders (stiffness and goal) ---------------------------------------------------

def test_arm_model_sliders_set_the_stiffness_and_the_goal():
    # A fixed reference (radius 0) and the fast admittance: with the hand's goal 2 cm off along
    # x and stiffness K_h, the loop settles where K_h (g - x) - B_h xdot = k_k x_r and x = x_r:
    # x = K_h g / (K_h + k_k). Both sides of the stiffness slider's start are checked.
    scenario = apply_overrides(apply_overrides(load_scenario(), FAST_ADMITTANCE), "trajectory: {radius: 0.0}")
    session = LiveSession(scenario, "ftismc_bsp", config=LiveConfig(human="arm_model"), meshcat=_meshcat(),
                          realtime=False)
    try:
        assert session.slider_names == ("human stiffness [N/m]", "human goal x [m]", "human goal z [m]")
        session.advance_to(0.2)
        logs = session.logs()
        # Goal on the path: no pull, only B_h times the switching law's 1 kHz chatter velocity,
        # which averages out (measured: peaks of 1.1 N, mean below 0.05 N).
        assert np.all(np.abs(np.mean(logs["f_e"][:, logs["t"] > 0.05], axis=1)) < 0.2)
        for k_h, end in ((300.0, 1.7), (1000.0, 3.2)):
            session.set_human(k_h, [0.02, 0.0])
            session.advance_to(end)
            logs = session.logs()
            x_goal = logs["x_goal"][:, -1] - logs["x_d"][:, -1]
            np.testing.assert_allclose(x_goal, [0.02, 0.0], atol=1e-12)
            expected = k_h * 0.02 / (k_h + 100.0)
            assert logs["x_r"][0, -1] - logs["x_d"][0, -1] == pytest.approx(expected, rel=0.02)
            # The force averaged over the last 0.2 s (the chatter of the first check rides on it).
            late = logs["t"] > end - 0.2
            assert np.mean(logs["f_e"][0, late]) == pytest.approx(100.0 * expected, rel=0.05)
    finally:
        session.close()
    with pytest.raises(ValueError, match="LiveConfig.human"):
        LiveSession(scenario, "ctc", config=LiveConfig(human="nobody"), meshcat=_meshcat(), realtime=False)
