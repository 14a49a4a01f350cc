"""`ftismc live`: the sliders set the human force and the arm moves the way they push."""

import numpy as np
import pytest

from ftismc_drake.station.diagram import build_diagram
from ftismc_drake.station.scenario import apply_overrides, load_scenario
from ftismc_drake.studies.live import LiveSession
from ftismc_drake.util.validation import ConfigError


def test_sliders_move_the_arm_the_way_they_push():
    s = apply_overrides(load_scenario(), "{trajectory: {radius: 0.0}, disturbance: {enabled: false}}")
    live = LiveSession(s, "ctc", realtime_rate=0.0)  # as fast as it goes: the test checks motion, not pace
    live.advance(1.0)
    rest = live.end_effector() - live.desired()
    assert np.max(np.abs(rest)) < 2e-3
    live.set_force([8.0, 0.0])  # what a user does by dragging the x slider to +8 N
    assert live.meshcat.GetSliderValue(live.slider_names[0]) == 8.0
    live.advance(2.5)
    pushed = live.end_effector() - live.desired()
    # Eq 10's static offset is f / k_k = 8 / 100 = 0.08 m along x; after 2.5 s it is most of it.
    assert 0.05 < pushed[0] < 0.12 and abs(pushed[1]) < 0.01
    live.set_force([0.0, -6.0])
    live.advance(3.0)
    moved = live.end_effector() - live.desired()
    assert moved[1] < -0.04 and abs(moved[0]) < 0.02


def test_sliders_need_a_meshcat():
    s = apply_overrides(load_scenario(), "{human: {source: sliders}}")
    with pytest.raises(ConfigError, match="human.source"):
        build_diagram(s, "ctc")
