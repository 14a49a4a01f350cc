"""The animation page opens with the camera framing the whole arm and both paths (no browser)."""

import numpy as np
import pytest
from pydrake.geometry import MeshcatAnimation

from ftismc_drake.runs.simulate import simulate
from ftismc_drake.station.scenario import load_scenario
from ftismc_drake.studies.animation import (
    MESHCAT_FOV_DEG,
    AnimationConfig,
    Overlays,
    camera_axes,
    frame_camera,
)


def view_angles(points, position, target):
    """Each point's angle off the camera axis, horizontally and vertically (radians)."""
    back, right, up = camera_axes(position - target)
    rel = points - position[:, None]
    depth = -(rel.T @ back)
    assert np.all(depth > 0), "a framed point is behind the camera"
    return np.arctan(np.abs(rel.T @ right) / depth), np.arctan(np.abs(rel.T @ up) / depth)


@pytest.mark.parametrize("seed", range(5))
def test_frame_camera_puts_every_point_and_its_margin_in_view_and_no_farther_than_needed(seed):
    rng = np.random.default_rng(seed)
    points = rng.normal(size=(3, 50)) * rng.uniform(0.1, 1.0, size=(3, 1)) + rng.normal(size=(3, 1))
    view = rng.normal(size=3)
    view[2] = abs(view[2]) + 0.2
    fov, aspect, margin = 60.0, 1.6, 0.05
    position, target = frame_camera(points, view, margin, fov, aspect)
    assert np.allclose(target, (points.min(axis=1) + points.max(axis=1)) / 2)
    half_v = np.radians(fov) / 2
    half_h = np.arctan(aspect * np.tan(half_v))
    back, right, up = camera_axes(view)
    # Each point grown by the margin (sideways, and towards the camera) stays inside the field of
    # view, and the view is tight: some grown point is on its edge.
    edge = 0.0
    for side in (right, -right, up, -up):
        h, v = view_angles(points + (margin * (side + back))[:, None], position, target)
        assert np.all(h <= half_h + 1e-9) and np.all(v <= half_v + 1e-9)
        edge = max(edge, np.max(np.tan(h)) / np.tan(half_h), np.max(np.tan(v)) / np.tan(half_v))
    assert edge == pytest.approx(1.0, abs=1e-9)


@pytest.mark.parametrize("scenario_name", ["seven_link.yaml", "paper.yaml"])
def test_the_opening_view_frames_the_whole_arm_and_both_paths(scenario_name):
    scenario = load_scenario(scenario_name)
    result = simulate(scenario, "ctc", duration=0.3)
    config = AnimationConfig()
    overlays = Overlays.from_logs(scenario, result.logs, MeshcatAnimation(config.frames_per_second), config)
    position, target = overlays.camera_pose()
    n_bodies = overlays.arm_at.shape[1] // overlays.frames.size
    assert n_bodies >= 3 and overlays.arm_at.shape[1] == n_bodies * overlays.frames.size
    half = np.radians(config.camera_fill * MESHCAT_FOV_DEG) / 2  # the square window: both axes
    for what, points in (("arm", overlays.arm_at), ("end effector", overlays.ee_at),
                         ("desired path", overlays.desired), ("reference path", overlays.reference)):
        h, v = view_angles(points, position, target)
        assert np.all(h < half) and np.all(v < half), f"the {what} is cropped"
    # Not a camera that is merely far away: the framed points span at least half the view (the
    # rest is the margin for the links' thickness and the fill).
    h, v = view_angles(overlays.framed_points(), position, target)
    assert max(h.max(), v.max()) > 0.5 * half
