"""Checks before simulating: the commanded path is reachable and away from singularities.

The reference the controllers track is x_r = x_d + xi (eq 10-11). The push of eq 36 depends on
time only, so xi, and with it the whole reference path, is known before the run: this module
computes it, follows it with inverse kinematics on the simulated arm from q0, and raises a
one-line ConfigError naming the scenario field when a reference point

  - lies beyond the arm's reach, or within `safety.workspace_margin` of it;
  - cannot be reached from q0 by moving along the path (inverse kinematics misses it);
  - is reached only in a configuration whose task Jacobian has a smallest singular value
    below `safety.singularity_margin` (near a singularity Xi = J M^-1 J^T is near singular and
    every task-space law of the package divides by it);

and when q0 itself is singular. Choices are explained in docs/robustness.md.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from functools import partial

import numpy as np
from pydrake.multibody.tree import RevoluteJoint

from ftismc_drake.systems.human_force import push_profile
from ftismc_drake.station.diagram import desired_trajectory
from ftismc_drake.station.scenario import Scenario
from ftismc_drake.systems.task_space import TaskKinematics, smallest_singular_value
from ftismc_drake.util.formatting import vector_text
from ftismc_drake.util.validation import ConfigError

_point = partial(vector_text, spec=".3f", brackets="()")

# Points closer than this (m) to their inverse-kinematics solution count as reached.
IK_TOLERANCE = 1e-6
# Steps of the admittance solution per checked point (midpoint force: error O(h^2), about 1e-6
# of the static offset for the paper's 1 s ramps at the default check_period).
OFFSET_SUBSTEPS = 8


@dataclass(frozen=True)
class PreflightReport:
    """What the checks measured (all in the summary under "preflight").

    points: reference points checked.  reach: the arm's reach from `base`, m (inf if unknown).
    base: task coordinates of the point the reach is measured from (the first joint whose
        position no joint before it can move), m.
    max_distance: largest distance of a reference point from `base`, m.
    min_singular_value: smallest singular value of the task Jacobian over q0 and the checked
        points, m/rad, and `min_singular_value_time`, s, where it occurred (-1 for q0).
    peak_offset: max_t |xi_i(t)| per task axis, m (the admittance offset of the push).
    static_offset: max_t |f_i(t)| / k_k,i per task axis, m, for comparison: an underdamped
        admittance overshoots it.
    """

    points: int
    reach: float
    base: list[float]
    max_distance: float
    min_singular_value: float
    min_singular_value_time: float
    peak_offset: list[float]
    static_offset: list[float]

    def as_dict(self) -> dict:
        return {k: (None if isinstance(v, float) and not np.isfinite(v) else v) for k, v in asdict(self).items()}


def _transition(A: np.ndarray, B: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Phi = exp(A h) and Gamma = int_0^h exp(A s) ds B, from exp of the augmented [[A, B], [0, 0]] h
    (scaling and squaring of a Taylor series: the matrix is 3 x 3 and the series converges fast)."""
    n = A.shape[0]
    M = np.zeros((n + 1, n + 1))
    M[:n, :n], M[:n, n] = A * h, B * h
    squarings = max(0, int(np.ceil(np.log2(max(np.abs(M).sum(axis=1).max(), 1e-300)))) + 1)
    X = M / 2.0**squarings
    E, term = np.eye(n + 1), np.eye(n + 1)
    for k in range(1, 16):
        term = term @ X / k
        E = E + term
    for _ in range(squarings):
        E = E @ E
    return E[:n, :n], E[:n, n]


def planned_force(scenario: Scenario, times: np.ndarray) -> np.ndarray:
    """The human force known before the run (d x len(times)), N: the scripted push of eq 36 or
    the recording. The arm model's force depends on the run, so it counts as zero here: the
    check then covers the desired path only (docs/sensing.md)."""
    h = scenario.human
    d = scenario.task_dim
    if h.source == "recorded":
        from ftismc_drake.station.diagram import recorded_force  # the diagram's reader of the file

        t, f = recorded_force(scenario)
        t = t + h.recorded.time_offset
        return np.array([np.interp(times, t, row) for row in f]) if times.size else np.zeros((d, 0))
    if h.source == "arm_model":
        return np.zeros((d, times.size))
    shape = np.array([push_profile(float(t), h.t_on, h.t_off, h.ramp) for t in times])
    return np.asarray(h.amplitudes, dtype=float)[:, None] * shape[None, :]


def admittance_offset(scenario: Scenario, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """xi(t) = x_r - x_d at `times` (uniform, from 0), and max_t |xi_i| on the finer solver grid.

    Solves k_m xi'' + k_b xi' + k_k xi = f_e(t) (eq 10) from rest under the push of eq 36 with
    the exact transition matrix of each axis over steps h = dt / OFFSET_SUBSTEPS, the force
    taken at each step's midpoint. Returns (xi: d x len(times), peak: d).
    """
    adm = scenario.admittance
    d = scenario.task_dim
    dt = float(times[1] - times[0]) if times.size > 1 else scenario.safety.check_period
    h = dt / OFFSET_SUBSTEPS
    xi = np.zeros((d, times.size))
    peak = np.zeros(d)
    steps = (times.size - 1) * OFFSET_SUBSTEPS
    force = planned_force(scenario, (np.arange(steps) + 0.5) * h)
    for i in range(d):
        km, kb, kk = adm.mass[i], adm.damping[i], adm.stiffness[i]
        Phi, Gam = _transition(np.array([[0.0, 1.0], [-kk / km, -kb / km]]), np.array([0.0, 1.0 / km]), h)
        z = np.zeros(2)
        path = np.empty(steps)
        for k in range(steps):
            z = Phi @ z + Gam * force[i, k]
            path[k] = z[0]
        xi[i, 1:] = path[OFFSET_SUBSTEPS - 1 :: OFFSET_SUBSTEPS]
        peak[i] = np.max(np.abs(path)) if steps else 0.0
    return xi, peak


def desired_path(scenario: Scenario, times: np.ndarray) -> np.ndarray:
    """x_d(t) of eq 11 at `times`, (d x len(times)), from the trajectory system itself."""
    traj = desired_trajectory(scenario)
    d = scenario.task_dim
    return np.column_stack([traj.evaluate(float(tk))[:d] for tk in times])


def arm_reach(kin: TaskKinematics, q: np.ndarray) -> tuple[np.ndarray, float]:
    """(base in task coordinates, reach in m) of the kinematic chain from the world to the task frame.

    The base is the origin of the first joint that no earlier joint can move (its origin lies on
    all earlier joints' axes, e.g. the shoulder behind a base yaw joint); the reach is the sum
    of the distances between the joint origins from there on plus the tracked point's distance
    from the last joint: an upper bound that the arm attains when its links can line up. With a
    joint other than revolute the reach is unknown (inf) and only inverse kinematics decides.
    """
    plant = kin.plant
    ctx = plant.CreateDefaultContext()
    plant.SetPositions(ctx, q)
    frame = plant.GetFrameByName(kin.task.frame)
    chain, body = [], frame.body()
    joints = [plant.get_joint(j) for j in plant.GetJointIndices()]
    while body.index() != plant.world_body().index():
        joint = next(j for j in joints if j.child_body().index() == body.index())
        if joint.num_positions() > 0:
            chain.append(joint)
        body = joint.parent_body()
    chain.reverse()
    point = plant.CalcPointsPositions(ctx, frame, np.reshape(kin.task.point, (3, 1)), plant.world_frame())[:, 0]
    S, origin = kin.task.selector(), np.asarray(kin.task.origin, dtype=float)
    if not chain or not all(isinstance(j, RevoluteJoint) for j in chain):
        return S @ point - origin, float("inf")
    poses = [j.frame_on_child().CalcPoseInWorld(ctx) for j in chain]
    origins = [X.translation() for X in poses]
    axes = [X.rotation().matrix() @ j.revolute_axis() for X, j in zip(poses, chain)]
    first = 0
    for k in range(1, len(chain)):
        offsets = [origins[k] - origins[j] for j in range(k)]
        if all(np.linalg.norm(np.cross(axes[j], offsets[j])) < 1e-9 for j in range(k)):
            first = k
        else:
            break
    stops = origins[first:] + [point]
    reach = sum(float(np.linalg.norm(b - a)) for a, b in zip(stops[:-1], stops[1:]))
    return S @ origins[first] - origin, reach


def solve_ik(kin: TaskKinematics, target: np.ndarray, q: np.ndarray, lower: np.ndarray,
             upper: np.ndarray, max_iterations: int = 100) -> tuple[np.ndarray, float]:
    """Damped least squares (Levenberg-Marquardt) from q towards x(q) = target, within the joint
    limits; returns (q, |target - x(q)|). Started from the previous point's solution, it follows
    the branch of solutions the arm itself moves along."""
    x = kin.position(q)
    residual = float(np.linalg.norm(target - x))
    damping = 1e-3
    for _ in range(max_iterations):
        if residual < 0.1 * IK_TOLERANCE:
            break
        J = kin.jacobian(q)
        err = target - x
        dq = J.T @ np.linalg.solve(J @ J.T + damping**2 * np.eye(J.shape[0]), err)
        largest = np.max(np.abs(dq))
        if largest > 0.3:  # rad: keep each step inside the region where J is a fair model
            dq *= 0.3 / largest
        q_new = np.clip(q + dq, lower, upper)
        x_new = kin.position(q_new)
        r_new = float(np.linalg.norm(target - x_new))
        if r_new < residual:
            q, x, residual = q_new, x_new, r_new
            damping = max(damping / 3.0, 1e-6)
        else:
            damping *= 4.0
            if damping > 1e2:
                break
    return q, residual


class _PathChecker:
    """Checks one reference point after another, carrying the inverse-kinematics solution along."""

    def __init__(self, scenario: Scenario, kin: TaskKinematics):
        self.kin, self.safety = kin, scenario.safety
        plant = kin.plant
        self.lower = np.nan_to_num(plant.GetPositionLowerLimits(), neginf=-np.inf)
        self.upper = np.nan_to_num(plant.GetPositionUpperLimits(), posinf=np.inf)
        self.q = np.asarray(scenario.arm.q0, dtype=float)
        self.base, self.reach = arm_reach(kin, self.q)
        self.max_distance = 0.0
        self.min_sigma, self.min_sigma_time = np.inf, -1.0

    def problem(self, x: np.ndarray, q_start: np.ndarray) -> tuple[str | None, np.ndarray, float]:
        """(what is wrong with reaching x or None, IK solution, sigma_min there)."""
        s = self.safety
        distance = float(np.linalg.norm(x - self.base))
        where = f"reach {self.reach:.3f} m from the first joint at {_point(self.base)} m; the point is {distance:.3f} m from it"
        if distance > self.reach:
            return f"is outside the reachable workspace ({where})", q_start, 0.0
        if distance > self.reach - s.workspace_margin:
            return f"is within safety.workspace_margin = {s.workspace_margin:g} m of the workspace boundary ({where})", q_start, 0.0
        q, residual = solve_ik(self.kin, x, q_start, self.lower, self.upper)
        if residual > IK_TOLERANCE:
            return (f"cannot be reached from arm.q0 by moving along the path (inverse kinematics stops "
                    f"{residual:.3g} m short at q = {_point(q)} rad; the path may pass a singular configuration)"), q, 0.0
        sigma = smallest_singular_value(self.kin.jacobian(q))
        if sigma < s.singularity_margin:
            return (f"is near a singular configuration: the smallest singular value of the task Jacobian "
                    f"at q = {_point(q)} rad is {sigma:.4g} m/rad < safety.singularity_margin = {s.singularity_margin:g}"), q, sigma
        return None, q, sigma

    def advance(self, x: np.ndarray, t: float) -> str | None:
        """Checks x; on success moves the carried solution to it."""
        self.max_distance = max(self.max_distance, float(np.linalg.norm(x - self.base)))
        problem, q, sigma = self.problem(x, self.q)
        if problem is None:
            self.q = q
            if sigma < self.min_sigma:
                self.min_sigma, self.min_sigma_time = sigma, t
        return problem


def check(scenario: Scenario, kin: TaskKinematics, duration: float | None = None) -> PreflightReport:
    """Runs every check on the simulated arm's kinematics over [0, duration] (default: the
    scenario's); raises ConfigError on the first failure."""
    s = scenario.safety
    q0 = np.asarray(scenario.arm.q0, dtype=float)
    sigma0 = smallest_singular_value(kin.jacobian(q0))
    if sigma0 < s.singularity_margin:
        raise ConfigError(
            "arm.q0",
            f"the initial configuration {_point(q0)} rad is singular or nearly so: the smallest singular value "
            f"of the task Jacobian is {sigma0:.3g} m/rad < safety.singularity_margin = {s.singularity_margin:g}",
        )
    duration = scenario.duration if duration is None else float(duration)
    count = int(np.ceil(duration / s.check_period - 1e-9))
    times = np.arange(count + 1) * s.check_period
    xi, peak = admittance_offset(scenario, times)
    x_d = desired_path(scenario, times)
    x_r = x_d + xi
    checker = _PathChecker(scenario, kin)
    checker.min_sigma = sigma0
    # The transient from x(0) to the path's start: the arm heads for x_r(0) roughly along the line.
    x0 = kin.position(q0)
    for w in np.linspace(0.0, 1.0, 11)[1:]:
        point = (1 - w) * x0 + w * x_r[:, 0]
        problem = checker.advance(point, 0.0)
        if problem:
            end_problem, _, _ = checker.problem(x_r[:, 0], checker.q)
            if end_problem or w == 1.0:
                raise _blame(scenario, checker, x_d[:, 0], xi[:, 0], 0.0, end_problem or problem)
            raise ConfigError("arm.q0", f"the way from the initial position x(0) = {_point(x0)} m to the start of "
                              f"the path x_r(0) = {_point(x_r[:, 0])} m passes {_point(point)} m, which {problem}")
    for k, t in enumerate(times):
        problem = checker.advance(x_r[:, k], float(t))
        if problem:
            raise _blame(scenario, checker, x_d[:, k], xi[:, k], float(t), problem)
    a = scenario.human.amplitudes
    static = [2.0 * abs(ai) / k for ai, k in zip(a, scenario.admittance.stiffness)]
    return PreflightReport(
        points=int(times.size), reach=checker.reach, base=[float(v) for v in checker.base],
        max_distance=checker.max_distance, min_singular_value=float(checker.min_sigma),
        min_singular_value_time=float(checker.min_sigma_time), peak_offset=[float(v) for v in peak],
        static_offset=static,
    )


def _blame(scenario: Scenario, checker: _PathChecker, x_d: np.ndarray, xi: np.ndarray, t: float,
           problem: str) -> ConfigError:
    """The error for a failed reference point, naming the field that took it there: the desired
    path itself (its centre or its radius) or the push's admittance offset (human.amplitudes)."""
    x_r = x_d + xi
    desired_problem, _, _ = checker.problem(x_d, checker.q)
    if desired_problem is None and np.any(xi != 0.0):
        return ConfigError(
            "human.amplitudes",
            f"reference point x_r = {_point(x_r)} m at t = {t:.2f} s (desired {_point(x_d)} m plus admittance "
            f"offset {_point(xi)} m of the push) {problem}",
        )
    center = np.asarray(scenario.trajectory.center, dtype=float)
    center_problem, _, _ = checker.problem(center, checker.q)
    field = "trajectory.center" if center_problem else "trajectory.radius"
    return ConfigError(field, f"path point x_d = {_point(x_d)} m at t = {t:.2f} s {problem}")


def check_scenario(scenario: Scenario, duration: float | None = None) -> PreflightReport:
    """`check` on a plant built from the scenario's arm (for callers without a built diagram)."""
    from ftismc_drake.arms.plant import make_model_plant
    from ftismc_drake.station.diagram import task_selection

    plant = make_model_plant(scenario.arm.model)
    return check(scenario, TaskKinematics(plant, task_selection(scenario, plant)), duration)
