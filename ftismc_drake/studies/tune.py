"""The switching gain rho and the initial rates v0 of a scenario on any arm, measured, and the
proposal checked against the arm's joint limits (`ftismc tune`, docs/your_arm.md).

Three rules, the ones the shipped real arms were tuned by (docs/arms.md, "Gains"):

  - v0 = pinv(J(q0)) xdot_d(0): the arm starts at the path's speed, so the first samples do not
    ask for the step in task velocity that starting at rest would. Proposed only when the path
    starts moving (|xdot_d(0)| > 0).
  - rho = margin * max_t |Psi_i(t)|, rounded up to a multiple of `step` (Assumption 1 with a
    margin). Psi (eq 6, runs/uncertainty.py) is measured along the scenario with the proposed v0
    and nothing clipped (`torque_limit_action: report`), so the measure is the controller's own
    demand, not the actuators'.
  - the check: one more run with the proposed rho and v0, nothing clipped, its peak commanded
    torque and joint rate against the model's limits (peak_torque_ratio, peak_velocity_ratio of
    runs/simulate.py), and Assumption 1 along it.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from ftismc_drake.arms.plant import make_model_plant
from ftismc_drake.runs.simulate import simulate
from ftismc_drake.runs.store import Run, run_all
from ftismc_drake.station.diagram import desired_trajectory, task_selection
from ftismc_drake.station.scenario import Scenario, apply_overrides, dump_scenario
from ftismc_drake.systems.task_space import TaskKinematics
from ftismc_drake.util.formatting import vector_text

# rho = RHO_MARGIN max |Psi|, rounded up to a multiple of RHO_STEP m/s^2 (docs/arms.md, "Gains").
RHO_MARGIN, RHO_STEP = 1.5, 5.0
# Below this task speed, m/s, the path starts at rest and v0 stays zero.
MOVING = 1e-12


@dataclass
class Tuning:
    """What `tune` measured and proposes for one scenario and controller.

    scenario, controller: what was measured; duration: simulated s of each of the two runs.
    v0: the proposed initial joint rates, rad/s (None: the path starts at rest, keep v0 empty);
    v0_scenario: the scenario's own arm.v0.
    max_abs_psi: max_t |Psi_i(t)| per task axis, m/s^2, with the proposed v0.
    rho: the proposed switching gain, m/s^2; rho_scenario: the scenario's; margin, step: the rule's.
    checked_*: the run with the proposed rho and v0: max |Psi| per axis, Assumption 1, status.
    torque_limit, velocity_limit: the joint limits checked against (None: no limit).
    peak_torque_ratio, peak_velocity_ratio: per joint, max |commanded tau| and max |v| over them.
    """

    scenario: str
    controller: str
    duration: float
    v0: list[float] | None
    v0_scenario: list[float]
    max_abs_psi: list[float]
    rho: float
    rho_scenario: float
    margin: float
    step: float
    checked_max_abs_psi: list[float]
    checked_assumption1_holds: bool
    checked_status: str
    torque_limit: list[float | None] | None
    velocity_limit: list[float | None] | None
    peak_torque_ratio: list[float | None] | None
    peak_velocity_ratio: list[float | None] | None

    @property
    def within_limits(self) -> bool:
        ratios = [r for r in (self.peak_torque_ratio or []) + (self.peak_velocity_ratio or []) if r is not None]
        return all(r <= 1.0 for r in ratios)

    def as_dict(self) -> dict:
        return dict(asdict(self), within_limits=self.within_limits)

    def yaml(self) -> str:
        """The proposal as a scenario fragment: paste it into the scenario, or pass it whole to
        `--set`."""
        lines = []
        if self.v0 is not None:
            lines += ["arm:", f"  v0: [{', '.join(repr(round(v, 6) + 0.0) for v in self.v0)}]   "
                              "# rad/s; pinv(J(q0)) xdot_d(0): the arm starts at the path's speed (ftismc tune)"]
        lines += ["gains:", "  switching:",
                  f"    rho: {self.rho!r}   # m/s^2; {self.margin:g} x max|Psi| {max(self.max_abs_psi):.3g} "
                  f"({self.controller}, {self.duration:g} s), rounded up to a multiple of {self.step:g} (ftismc tune)"]
        return "\n".join(lines) + "\n"

    def lines(self) -> list[str]:
        """The report, one finding per line."""
        out = []
        if self.v0 is None:
            out.append(f"v0: the path starts at rest; keep arm.v0 {self.v0_scenario or '[]'}")
        else:
            out.append(f"v0: propose {vector_text(self.v0, '.4g')} rad/s = pinv(J(q0)) xdot_d(0) "
                       f"(scenario: {self.v0_scenario or '[] (at rest)'})")
        psi = max(self.max_abs_psi)
        holds = "holds" if psi <= self.rho_scenario else f"VIOLATED by {psi / self.rho_scenario:.3g}x"
        out.append(f"rho: max|Psi| {psi:.4g} m/s^2 (per axis {vector_text(self.max_abs_psi, '.3g')}) along "
                   f"{self.duration:g} s of {self.controller}{' with that v0' if self.v0 is not None else ''}; the scenario's rho {self.rho_scenario:g}: Assumption 1 "
                   f"{holds}; propose rho {self.rho:g} ({self.margin:g} x max|Psi|, rounded up to {self.step:g})")
        checked = max(self.checked_max_abs_psi) if self.checked_max_abs_psi else float("nan")
        out.append(f"check with rho {self.rho:g}: status {self.checked_status}, max|Psi| {checked:.4g} m/s^2, "
                   f"Assumption 1 {'holds' if self.checked_assumption1_holds else 'VIOLATED'}")
        out.append("limits: " + limits_text(self))
        return out


def limits_text(t: Tuning) -> str:
    parts = []
    for what, ratios, limits, unit in (("torque", t.peak_torque_ratio, t.torque_limit, "N m"),
                                       ("velocity", t.peak_velocity_ratio, t.velocity_limit, "rad/s")):
        if not ratios or all(r is None for r in ratios):
            parts.append(f"no {what} limit in the model or the scenario")
            continue
        worst = int(np.argmax([-1.0 if r is None else r for r in ratios]))
        over = [f"joint {j + 1} {r:.3g}x of {limits[j]:g} {unit}" for j, r in enumerate(ratios)
                if r is not None and r > 1.0]
        parts.append(f"peak {what} {ratios[worst]:.3g}x its limit (joint {worst + 1})"
                     + (f": BEYOND on {', '.join(over)}" if over else ""))
    verdict = "within the limits" if t.within_limits else "BEYOND the limits: lower the path's speed or the push, " \
        "or use switching kind saturation (docs/your_arm.md)"
    return "; ".join(parts) + f" - {verdict}"


def propose_v0(scenario: Scenario) -> np.ndarray | None:
    """pinv(J(q0)) xdot_d(0), rad/s, on the scenario's arm model; None when the path starts at rest."""
    xdot = desired_trajectory(scenario).evaluate(0.0)
    d = xdot.size // 3
    xdot = xdot[d:2 * d]
    if np.linalg.norm(xdot) <= MOVING:
        return None
    plant = make_model_plant(scenario.arm.model)
    kinematics = TaskKinematics(plant, task_selection(scenario, plant))
    return np.linalg.pinv(kinematics.jacobian(np.asarray(scenario.arm.q0, dtype=float))) @ xdot


def propose_rho(max_abs_psi: float, margin: float = RHO_MARGIN, step: float = RHO_STEP) -> float:
    """margin * max|Psi| rounded up to a multiple of step, m/s^2; at least one step."""
    if not (margin > 0 and step > 0 and math.isfinite(max_abs_psi)):
        raise ValueError(f"propose_rho: needs margin > 0, step > 0 and a finite max|Psi|, got {margin}, {step}, "
                         f"{max_abs_psi}")
    return step * max(1, math.ceil(margin * max_abs_psi / step))


def _with(scenario: Scenario, v0: np.ndarray | None, rho: float | None = None) -> Scenario:
    text = "safety: {torque_limit_action: report}"
    if v0 is not None:
        text += f"\narm: {{v0: [{', '.join(repr(float(v)) for v in v0)}]}}"
    if rho is not None:
        text += f"\ngains: {{switching: {{rho: {float(rho)!r}}}}}"
    return apply_overrides(scenario, text)


def _summary(scenario: Scenario, controller: str, runs: Path | None, name: str, progress) -> dict:
    """The run's summary: simulated, or through the run store in runs/<name>/ (summary only),
    reused while current."""
    if runs is None:
        return simulate(scenario, controller).summary
    saved = run_all([Run(dump_scenario(scenario), controller, Path(runs) / name, keep_log=False)], workers=1,
                    say=progress, label=lambda _run: f"{name} run")
    return saved[0].summary


def tune(scenario: Scenario, controller: str = "ftismc_bsp", *, margin: float = RHO_MARGIN,
         step: float = RHO_STEP, progress=lambda _line: None, runs: Path | None = None) -> Tuning:
    """Measures Psi along `scenario` with `controller` and the proposed v0, proposes rho, and
    checks the proposal in a second run (module docstring); with `runs`, both runs go through
    the run store there (runs/measure/, runs/check/), so a rerun reuses them. Raises
    RuntimeError when the measuring run fails, since its Psi would not cover the scenario."""
    v0 = propose_v0(scenario)
    progress(f"measuring max|Psi|: {controller} on {scenario.name}, {scenario.duration:g} s")
    measured = _summary(_with(scenario, v0), controller, runs, "measure", progress)
    if measured["status"] != "ok":
        raise RuntimeError(f"the measuring run of {controller} on {scenario.name} failed: {measured['failure']}")
    psi = measured["max_abs_psi"]
    rho = propose_rho(max(psi), margin, step)
    progress(f"checking rho {rho:g} against the limits: {controller}, {scenario.duration:g} s")
    checked = _summary(_with(scenario, v0, rho), controller, runs, "check", progress)
    return Tuning(
        scenario=scenario.name, controller=controller, duration=float(scenario.duration),
        v0=None if v0 is None else [float(v) for v in v0], v0_scenario=[float(v) for v in scenario.arm.v0],
        max_abs_psi=psi, rho=rho, rho_scenario=float(scenario.gains.switching.rho), margin=margin, step=step,
        checked_max_abs_psi=checked["max_abs_psi"], checked_assumption1_holds=checked["assumption1_holds"],
        checked_status=checked["status"], torque_limit=checked.get("torque_limit"),
        velocity_limit=checked.get("velocity_limit"), peak_torque_ratio=checked.get("peak_torque_ratio"),
        peak_velocity_ratio=checked.get("peak_velocity_ratio"),
    )
