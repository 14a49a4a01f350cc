"""A real-time run in Meshcat with sliders for the human force (`ftismc live`; docs/sensing.md).

The scenario's human becomes `human.source: sliders`: one Meshcat slider per task axis sets
the force the human applies at the end effector (the arm feels it; the admittance filter reads
it through `sensing.force` like any other source), and Drake's `MeshcatVisualizer` draws the
arm as it responds. The simulator paces itself to `realtime_rate` (1: wall-clock time).
"""

from __future__ import annotations

import dataclasses
import shutil
import subprocess
from pathlib import Path

import numpy as np
from pydrake.geometry import Meshcat, MeshcatParams, MeshcatVisualizer, MeshcatVisualizerParams
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator

from ftismc_drake.runs.simulate import initial_state
from ftismc_drake.station import preflight
from ftismc_drake.station.diagram import build_diagram
from ftismc_drake.station.scenario import Scenario


class LiveSession:
    """Builds the scenario with slider-driven human force and a Meshcat view, ready to advance."""

    def __init__(self, scenario: Scenario, controller, *, meshcat: Meshcat | None = None,
                 realtime_rate: float = 1.0, publish_period: float = 1.0 / 32.0):
        human = dataclasses.replace(scenario.human, source="sliders")
        self.scenario = dataclasses.replace(scenario, human=human)
        # Bound to localhost unless the caller passes its own Meshcat.
        self.meshcat = meshcat or Meshcat(MeshcatParams(host="localhost", show_stats_plot=False))

        def add_view(builder, plant, scene_graph):
            MeshcatVisualizer.AddToBuilder(builder, scene_graph, self.meshcat,
                                           MeshcatVisualizerParams(publish_period=publish_period))

        self.built = build_diagram(self.scenario, controller, before_build=add_view, meshcat=self.meshcat)
        if self.scenario.safety.preflight:
            preflight.check(self.scenario, self.built.kinematics, self.scenario.duration)
        self.simulator = Simulator(self.built.diagram)
        ApplySimulatorConfig(self.scenario.simulator, self.simulator)
        self.simulator.set_target_realtime_rate(float(realtime_rate))
        context = self.simulator.get_mutable_context()
        self.built.seed(context)
        plant = self.built.plant
        plant.SetPositionsAndVelocities(plant.GetMyMutableContextFromRoot(context),
                                        initial_state(self.scenario, plant.num_velocities()))
        self.slider_names = self.built.systems["human"].slider_names
        self._aim_camera(context)
        self.simulator.Initialize()

    def _aim_camera(self, context) -> None:
        """Looks at the arm from 1 m off its base, square to the task plane for a planar task."""
        kin, plant = self.built.kinematics, self.built.plant
        plant_context = plant.GetMyContextFromRoot(context)
        target = 0.5 * plant.CalcPointsPositions(plant_context, plant.GetFrameByName(self.built.task.frame),
                                                 np.reshape(self.built.task.point, (3, 1)), plant.world_frame())[:, 0]
        axes = set(kin.task.axes)
        normal = [a for a in "xyz" if a not in axes]
        view = np.array([1.0, -1.2, 0.8]) if len(normal) != 1 else -np.eye(3)["xyz".index(normal[0])]
        self.meshcat.SetCameraPose(target + 0.9 * view / np.linalg.norm(view), target)

    @property
    def time(self) -> float:
        return self.simulator.get_context().get_time()

    def set_force(self, force) -> None:
        """Moves the sliders, as a user would (Meshcat.SetSliderValue), N per task axis."""
        for name, value in zip(self.slider_names, np.asarray(force, dtype=float)):
            self.meshcat.SetSliderValue(name, float(value))

    def advance(self, seconds: float) -> None:
        self.simulator.AdvanceTo(self.time + float(seconds))

    def end_effector(self) -> np.ndarray:
        """x of the simulated arm now, task coordinates, m."""
        plant = self.built.plant
        q = plant.GetPositions(plant.GetMyContextFromRoot(self.simulator.get_context()))
        return self.built.kinematics.position(q)

    def desired(self) -> np.ndarray:
        """x_d now, m."""
        traj = self.built.systems["trajectory"]
        return traj.get_output_port().Eval(traj.GetMyContextFromRoot(self.simulator.get_context()))[: self.built.task.dim]


def screenshot(url: str, path: str | Path, *, size: tuple[int, int] = (1200, 800), wait_ms: int = 8000,
               browser: str | None = None) -> Path:
    """A headless-Chromium screenshot of a page (the live Meshcat view) into `path`."""
    browser = browser or shutil.which("chromium") or shutil.which("chromium-browser") or shutil.which("google-chrome")
    if browser is None:
        raise RuntimeError("no Chromium found for the screenshot (apt-get install -y chromium)")
    path = Path(path).resolve()
    path.parent.mkdir(parents=True, exist_ok=True)
    subprocess.run(
        [browser, "--headless", "--no-sandbox", "--disable-gpu-sandbox", "--use-angle=swiftshader",
         "--enable-unsafe-swiftshader", f"--window-size={size[0]},{size[1]}",
         f"--virtual-time-budget={wait_ms}", f"--screenshot={path}", url],
        check=True, capture_output=True, timeout=120,
    )
    return path
