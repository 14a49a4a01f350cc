"""Human force sources besides the scripted push of eq 36 (human_force.HumanForce): a recorded
force trace played back, and a compliant human arm that guides the end effector to a moving
intention target. Each is a Diagram with the port contract of `HumanForce`:

  Output `task_force`: the human force in task coordinates (d), newtons.
  Output `spatial_forces`: the same force at the end effector, for the plant's
      `applied_spatial_force` input.

and the arm model also has Input `plant_state` ([q; v] of the simulated arm).
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import Context, Diagram, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from ftismc_drake.systems.human_force import TaskForceToSpatialForces, push_profile
from ftismc_drake.systems.task_space import TaskKinematics, TaskSelection


def read_force_csv(path: str | Path, d: int) -> tuple[np.ndarray, np.ndarray]:
    """(times (k,), forces (d x k)) from a CSV: lines starting with # are comments, then a
    header row, then rows t, f_1..f_d.

    Raises ValueError naming the file and line for a short row, a non-number or times that do
    not increase.
    """
    path = Path(path)
    times, forces = [], []
    with path.open(newline="") as handle:
        rows = csv.reader(line for line in handle if not line.startswith("#"))
        next(rows, None)  # header
        for line, row in enumerate(rows, start=2):  # line numbers count from the header
            if not row or all(not cell.strip() for cell in row):
                continue
            if len(row) != d + 1:
                raise ValueError(f"{path}, data row {line - 1}: expected {d + 1} columns (t and {d} forces), got {len(row)}")
            try:
                values = [float(cell) for cell in row]
            except ValueError as err:
                raise ValueError(f"{path}, data row {line - 1}: {err}") from None
            if not np.all(np.isfinite(values)):
                raise ValueError(f"{path}, data row {line - 1}: not finite: {row}")
            times.append(values[0])
            forces.append(values[1:])
    if len(times) < 2:
        raise ValueError(f"{path}: needs at least two samples, got {len(times)}")
    t = np.asarray(times)
    if np.any(np.diff(t) <= 0):
        k = int(np.argmax(np.diff(t) <= 0))
        raise ValueError(f"{path}: times must increase (row {k + 3}: {t[k + 1]} after {t[k]})")
    return t, np.asarray(forces).T


class RecordedForce(Diagram):
    """A recorded human force f(t), linear between samples (Drake's `PiecewisePolynomial`
    first-order hold in a `TrajectorySource`), held at the first and last sample outside them.

    times: sample times of the recording, s (increasing), shifted by `time_offset`.
    forces: (d x k) force samples in task coordinates, N.
    """

    def __init__(self, plant: MultibodyPlant, frame: str, point, selector: np.ndarray,
                 times, forces, time_offset: float = 0.0):
        super().__init__()
        t = np.asarray(times, dtype=float) + float(time_offset)
        f = np.atleast_2d(np.asarray(forces, dtype=float))
        if t.ndim != 1 or f.shape[1] != t.size or t.size < 2 or np.any(np.diff(t) <= 0):
            raise ValueError(f"need increasing times (k >= 2) and d x k forces; got {t.shape}, {f.shape}")
        self.trajectory = PiecewisePolynomial.FirstOrderHold(t, f)
        builder = DiagramBuilder()
        source = builder.AddNamedSystem("recording", TrajectorySource(self.trajectory))
        spatial = builder.AddNamedSystem("to_spatial_force", TaskForceToSpatialForces(plant, frame, point, selector))
        builder.Connect(source.get_output_port(), spatial.GetInputPort("task_force"))
        builder.ExportOutput(source.get_output_port(), "task_force")
        builder.ExportOutput(spatial.GetOutputPort("spatial_forces"), "spatial_forces")
        builder.BuildInto(self)

    def evaluate(self, t: float) -> np.ndarray:
        """f(t) in task coordinates, newtons."""
        t = min(max(float(t), self.trajectory.start_time()), self.trajectory.end_time())
        return self.trajectory.value(t)[:, 0]


class ArmImpedance(LeafSystem):
    """The human arm as a spring-damper pulling the end effector to the intention target:
    f_h = g(t) (K_h (x_goal - x) - B_h xdot), the usual human-arm model of pHRI (docs/sensing.md),
    with g(t) the eq 36 shape scaled to 1 (contact from t_on to t_off, cosine ramps).

    Input  `plant_state`: [q; v] of the simulated arm.
    Input  `goal`: x_goal (d), task coordinates, m.
    Output `task_force`: f_h (d), N; evaluated at every derivative evaluation (the arm feels it).
    """

    def __init__(self, plant: MultibodyPlant, task: TaskSelection, stiffness, damping,
                 t_on: float, t_off: float, ramp: float):
        super().__init__()
        self.stiffness = np.asarray(stiffness, dtype=float)
        self.damping = np.asarray(damping, dtype=float)
        d = task.dim
        if self.stiffness.shape != (d,) or self.damping.shape != (d,):
            raise ValueError(f"stiffness and damping need {d} entries, got {self.stiffness.shape}, {self.damping.shape}")
        if np.any(self.stiffness < 0) or np.any(self.damping < 0):
            raise ValueError("human arm stiffness and damping must be >= 0")
        self._kin = TaskKinematics(plant, task)
        self._n = plant.num_positions()
        self._window = (float(t_on), float(t_off), float(ramp))
        self._state = self.DeclareVectorInputPort("plant_state", plant.num_multibody_states())
        self._goal = self.DeclareVectorInputPort("goal", d)
        self.DeclareVectorOutputPort("task_force", d, self._calc)

    def gate(self, t: float) -> float:
        """Contact gate in [0, 1]: 0 before t_on and after t_off, 1 while the human holds on."""
        return 0.5 * push_profile(t, *self._window)

    def _calc(self, context: Context, output) -> None:
        g = self.gate(context.get_time())
        if g == 0.0:
            output.SetFromVector(np.zeros(self.stiffness.size))
            return
        qv = self._state.Eval(context)
        q, v = qv[: self._n], qv[self._n:]
        x = self._kin.position(q)
        xdot = self._kin.jacobian(q) @ v
        output.SetFromVector(g * (self.stiffness * (self._goal.Eval(context) - x) - self.damping * xdot))


class HumanArmModel(Diagram):
    """A human arm guiding the end effector (ArmImpedance) towards an intention target that
    moves linearly between (goal_times, goal_points) (a Drake `TrajectorySource`).

    Input  `plant_state`; Outputs `task_force`, `spatial_forces`, `goal` (x_goal, m).
    """

    def __init__(self, plant: MultibodyPlant, task: TaskSelection, stiffness, damping,
                 goal_times, goal_points, t_on: float, t_off: float, ramp: float):
        super().__init__()
        times = np.asarray(goal_times, dtype=float)
        points = np.asarray(goal_points, dtype=float).reshape(times.size, task.dim).T
        if times.size == 1:  # one target: hold it
            times, points = np.array([times[0], times[0] + 1.0]), np.repeat(points, 2, axis=1)
        self.goal = PiecewisePolynomial.FirstOrderHold(times, points)
        builder = DiagramBuilder()
        goal = builder.AddNamedSystem("intention", TrajectorySource(self.goal))
        arm = builder.AddNamedSystem("arm_impedance", ArmImpedance(plant, task, stiffness, damping, t_on, t_off, ramp))
        spatial = builder.AddNamedSystem(
            "to_spatial_force", TaskForceToSpatialForces(plant, task.frame, task.point, task.selector())
        )
        builder.Connect(goal.get_output_port(), arm.GetInputPort("goal"))
        builder.Connect(arm.GetOutputPort("task_force"), spatial.GetInputPort("task_force"))
        builder.ExportInput(arm.GetInputPort("plant_state"), "plant_state")
        builder.ExportOutput(arm.GetOutputPort("task_force"), "task_force")
        builder.ExportOutput(spatial.GetOutputPort("spatial_forces"), "spatial_forces")
        builder.ExportOutput(goal.get_output_port(), "goal")
        builder.BuildInto(self)
        self.impedance = arm

