"""Runs a scenario's diagram with Drake's Simulator and scores it."""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator

from ftismc_drake.arms.plant import JointLimits
from ftismc_drake.runs.certificate import certificate
from ftismc_drake.runs.compliance import compliance_scores, force_scores
from ftismc_drake.runs.contact import contact_scores
from ftismc_drake.runs.log import RunLog
from ftismc_drake.runs.status import STATUS_INTERRUPTED
from ftismc_drake.runs.metrics import peak_ratio, saturated_fraction, tracking_summary
from ftismc_drake.runs.uncertainty import uncertainty_and_residual
from ftismc_drake.station import preflight
from ftismc_drake.station.diagram import (
    BeforeBuild,
    MODEL_TERMS,
    BuiltDiagram,
    ControllerFactory,
    build_diagram,
)
from ftismc_drake.station.scenario import Scenario
from ftismc_drake.systems.monitor import RUN_FAILURES, ReflexStop, describe
from ftismc_drake.systems.sensing.faults import STATUS_NAMES
from ftismc_drake.systems.task_space import AXIS_INDEX


@dataclass
class SimulationResult:
    """Logs and scores of one run.

    logs: the logged signals (`RunLog`).
    summary: the JSON-ready scores (see `summarize`).
    """

    logs: RunLog
    summary: dict


def initial_state(scenario: Scenario, n: int) -> np.ndarray:
    v0 = np.asarray(scenario.arm.v0 or np.zeros(n), dtype=float)
    return np.concatenate([np.asarray(scenario.arm.q0, dtype=float), v0])


def collect_logs(built: BuiltDiagram, context) -> RunLog:
    """Splits the stacked log into its signals and adds the true task position x computed from the
    simulated arm."""
    d = built.task.dim
    log = built.log.FindLog(context)
    data = log.data()
    logs = {"t": log.sample_times().copy()}
    for key, rows in built.log_layout.items():
        if key != MODEL_TERMS:
            logs[key] = data[rows].copy()
    n = built.plant.num_positions()
    state = logs.pop("state")
    logs["q"], logs["v"] = state[:n], state[n:]
    ref, des = logs.pop("reference"), logs.pop("desired")
    logs["x_r"], logs["x_d"] = ref[:d], des[:d]
    logs["xdot_r"], logs["xddot_r"] = ref[d : 2 * d], ref[2 * d :]
    logs["x"] = np.column_stack([built.kinematics.position(q) for q in logs["q"].T]) if logs["q"].size else np.zeros((d, 0))
    return RunLog.from_signals(logs)


def collect_model_terms(built: BuiltDiagram, context) -> np.ndarray | None:
    """The controller model's logged terms (task_space.unpack_model_terms), None when the
    controller does not write them (a user's factory)."""
    rows = built.log_layout.get(MODEL_TERMS)
    return None if rows is None else built.log.FindLog(context).data()[rows]


def start_simulator(scenario: Scenario, built: BuiltDiagram) -> Simulator:
    """Drake's Simulator on `built`, configured by scenario.simulator, with its random sources
    seeded and the arm at arm.q0, v0; not yet initialized."""
    simulator = Simulator(built.diagram)
    ApplySimulatorConfig(scenario.simulator, simulator)
    context = simulator.get_mutable_context()
    built.seed(context)
    built.plant.SetPositionsAndVelocities(built.plant.GetMyMutableContextFromRoot(context),
                                          initial_state(scenario, built.plant.num_velocities()))
    return simulator


def simulate(
    scenario: Scenario,
    controller: str | ControllerFactory,
    *,
    duration: float | None = None,
    before_build: BeforeBuild | None = None,
) -> SimulationResult:
    """Builds and runs the scenario with Drake's Simulator; returns logs and scores."""
    built = build_diagram(scenario, controller, before_build=before_build)
    duration = scenario.duration if duration is None else float(duration)
    simulator = start_simulator(scenario, built)
    context = simulator.get_mutable_context()
    safety = scenario.safety
    report = preflight.check(scenario, built.kinematics, duration) if safety.preflight else None
    failure, status = None, "ok"
    start, cpu_start = time.perf_counter(), time.process_time()
    try:
        simulator.Initialize()
        simulator.AdvanceTo(duration)
    except RUN_FAILURES as err:  # the logs up to here are kept; the summary says what happened
        failure = describe(built.diagram, context, built.controller_name, err)
        status = "reflex" if isinstance(err, ReflexStop) else "failed"
    except KeyboardInterrupt:  # Ctrl-C keeps the logs up to here too, as a failure does
        failure = f"interrupted at t = {context.get_time():.6g} s"
        status = STATUS_INTERRUPTED
    wall, cpu = time.perf_counter() - start, time.process_time() - cpu_start
    logs = collect_logs(built, context)
    scored = finite_prefix(logs) if failure else logs
    terms = collect_model_terms(built, context)
    summary = summarize(scenario, built.controller_name, scored, duration)
    summary.update(assumption1(scenario, built, scored, None if terms is None else terms[:, :scored.t.size]))
    summary.update(sensing_summary(scenario, scored))
    summary.update(torque_saturation(scenario, logs, built.limits))
    summary.update(position_margins(scored, built.limits))
    summary.update(torque_rate(scenario, built, context))
    if "contact" in scored:
        summary.update(contact_scores(scored["t"], scored["contact"]))
    summary["stabilizer"] = scenario.admittance.stabilizer
    summary["certificate"] = run_certificate(scenario, built, scored, duration, failure is None)
    if built.load_report is not None and built.load_report.notes():
        summary["model_load"] = built.load_report.as_dict()
    summary.update(
        steps=int(simulator.get_num_steps_taken()),
        derivative_evaluations=int(simulator.get_integrator().get_num_derivative_evaluations()),
        wall_s=round(wall, 3),
        cpu_s=round(cpu, 3),  # this process's CPU seconds: steadier than wall_s on a shared machine
        status=status,
        simulated_s=float(context.get_time()),
        preflight=report.as_dict() if report else None,
    )
    if failure:
        summary["failure"] = failure
    return SimulationResult(logs, summary)


def task_velocity(built: BuiltDiagram, logs: RunLog) -> np.ndarray:
    """xdot = J(q) v of the simulated arm at every logged sample (d x K), m/s."""
    q, v = logs["q"], logs["v"]
    if not q.size:
        return np.zeros((built.task.dim, 0))
    return np.column_stack([built.kinematics.jacobian(qk) @ vk for qk, vk in zip(q.T, v.T)])


def run_certificate(scenario: Scenario, built: BuiltDiagram, logs: RunLog, duration: float, completed: bool) -> dict:
    """The run's stability certificate (runs/certificate.py) under metrics.certificate."""
    tank = logs["tank"][0] if scenario.admittance.stabilizer == "energy_tank" and "tank" in logs else None
    # Speeds relative to the desired path, so that following a moving path is not counted as
    # motion of the coupled loop (the map's cells have a fixed path: the same numbers).
    t, x_d = logs["t"], logs["x_d"]
    xdot_d = np.gradient(x_d, t, axis=1) if t.size > 2 else np.zeros_like(x_d)
    xdot = task_velocity(built, logs)
    return certificate(t, logs["x"] - x_d, xdot - xdot_d, logs["f_e"], completed, duration,
                       scenario.metrics.certificate, tank, power_velocity=xdot)


def finite_prefix(logs: RunLog) -> RunLog:
    """The logged samples before the first one in which any signal is NaN or Inf (a failed run
    is scored over these)."""
    good = np.ones(logs.t.size, dtype=bool)
    for key, value in logs.items():
        if key != "t" and value.shape[-1:] == logs.t.shape:
            good &= np.all(np.isfinite(value.reshape(-1, logs.t.size)), axis=0)
    return logs.first(int(np.argmin(good)) if not np.all(good) else logs.t.size)


def sensing_summary(scenario: Scenario, logs: RunLog) -> dict:
    """What the robot knew of the human's force and how well it rendered the admittance
    (runs/compliance.py), and the force signal's faults (docs/sensing.md)."""
    t, truth = logs["t"], logs["f_e"]
    read = logs.get("f_sensed", truth)
    adm = scenario.admittance
    out = {"human_source": scenario.human.source, "sensing": scenario.sensing.force}
    out.update(force_scores(t, truth, read))
    # The table's force on the tool, world -> task axes (ContactForceReader's [f, depth]).
    environment = (logs["contact"][[AXIS_INDEX[a] for a in scenario.arm.task_axes]]
                   if "contact" in logs else None)
    out.update(compliance_scores(t, logs["x"], logs["x_r"], logs["x_d"], truth, adm.mass, adm.damping,
                                 adm.stiffness, scenario.metrics.rmse_after, environment))
    if "sensor_status" in logs:
        out["sensor_faults"] = fault_events(t, logs["sensor_status"][0], scenario.sensing.fault.policy)
    return out


def fault_events(t: np.ndarray, status: np.ndarray, policy: str) -> list[dict]:
    """The intervals in which the fault guard flagged the force signal: kind, start, end (s)
    and the policy applied."""
    events = []
    k = 0
    while k < status.size:
        code = int(status[k])
        if code == 0:
            k += 1
            continue
        end = k
        while end + 1 < status.size and int(status[end + 1]) == code:
            end += 1
        events.append({"kind": STATUS_NAMES[code], "start_s": float(t[k]), "end_s": float(t[end]),
                       "policy": policy})
        k = end + 1
    return events


def _limit_list(values) -> list[float | None]:
    return [float(v) if np.isfinite(v) else None for v in values]


def torque_saturation(scenario: Scenario, logs: RunLog, limits: JointLimits | None = None) -> dict:
    """The run against the joint limits (`limits`, default arm.torque_limit and no velocity
    limit): per joint, peak_torque_ratio = max |commanded tau_i| / limit_i (the controller's
    torque, before any clipping), peak_velocity_ratio = max |v_i| / limit_i, and the fraction
    of the samples each joint's commanded torque was beyond its limit. None where a joint has
    no limit; "torque_limit": None when no joint has one."""
    if limits is None:
        n = logs["tau"].shape[0]
        limits = JointLimits(tuple(scenario.arm.torque_limit) or (np.inf,) * n, (np.inf,) * n)
    out = {}
    if any(np.isfinite(limits.velocity)):
        ratio = peak_ratio(logs["v"], limits.velocity)
        out.update(velocity_limit=_limit_list(limits.velocity), peak_velocity_ratio=ratio,
                   velocity_within_limits=bool(all(r is None or r <= 1.0 for r in ratio)))
    if not any(np.isfinite(limits.torque)):
        return {"torque_limit": None, **out}
    commanded = logs.get("tau_cmd", logs["tau"])
    fraction = saturated_fraction(commanded, limits.torque)
    ratio = peak_ratio(commanded, limits.torque)
    return {"torque_limit": _limit_list(limits.torque), "torque_limit_action": scenario.safety.torque_limit_action,
            "saturated_fraction": fraction, "torque_saturated": any(f > 0 for f in fraction),
            "peak_torque_ratio": ratio, "worst_peak_torque_ratio": max((r for r in ratio if r is not None),
                                                                       default=None),
            "torque_within_limits": bool(all(r is None or r <= 1.0 for r in ratio)), **out}


def position_margins(logs: RunLog, limits: JointLimits | None) -> dict:
    """The run against the joints' position ranges, where the model gives them: per joint,
    min_position_margin = min over the logged samples of min(q_i - lower_i, upper_i - q_i), rad
    (negative: beyond the range), None where a joint has no range."""
    if limits is None or not any(np.isfinite(b) for pair in limits.position for b in pair):
        return {}
    q = logs["q"]
    margins = []
    for (lower, upper), row in zip(limits.position, q):
        margin = np.minimum(row - lower, upper - row)
        margins.append(float(np.min(margin)) if row.size and np.isfinite(margin).all() else None)
    return {"position_range": [[_finite_or_none(lo), _finite_or_none(hi)] for lo, hi in limits.position],
            "min_position_margin": margins,
            "position_within_limits": bool(all(m is None or m >= 0.0 for m in margins))}


def _finite_or_none(value: float) -> float | None:
    return float(value) if np.isfinite(value) else None


def torque_rate(scenario: Scenario, built: BuiltDiagram, context) -> dict:
    """The torque-rate limiter's account of the run (systems/torque_rate_limiter.py), over the
    controller samples that ended: per joint, the limit (N m/s), peak_torque_rate_ratio (the
    largest requested |tau_cmd_k - tau_{k-1}| / T over the limit) and rate_limited_fraction
    (the share of samples it limited). "torque_rate_limit": None without a limiter."""
    limiter = built.systems.get("torque_rate_limiter")
    if limiter is None:
        return {"torque_rate_limit": None}
    stats = limiter.statistics(limiter.GetMyContextFromRoot(context))
    n = built.plant.num_velocities()
    rate = np.broadcast_to(np.asarray(scenario.arm.torque_rate_limit, dtype=float), (n,))
    return {"torque_rate_limit": [float(r) for r in rate], "peak_torque_rate_ratio": list(stats.peak_ratio),
            "rate_limited_fraction": list(stats.limited_fraction), "rate_limiter_samples": stats.samples,
            "worst_peak_torque_rate_ratio": max(stats.peak_ratio)}


def assumption1(scenario: Scenario, built: BuiltDiagram, logs: RunLog, terms: np.ndarray | None = None) -> dict:
    """max_t |Psi_i(t)| along the run against rho (Assumption 1, eq 6), Psi from the applied
    torque (uncertainty.py), with the controller's logged model `terms` where it wrote them;
    max_abs_psi_held_u is the former measure from the held task force, which adds the
    Jacobian's drift within a sample in discrete mode."""
    _, psi, held = uncertainty_and_residual(built, logs, terms=terms)
    peak = [float(v) for v in np.max(np.abs(psi), axis=1)] if psi.size else []
    peak_held = [float(v) for v in np.max(np.abs(held), axis=1)] if held.size else []
    rho = float(scenario.gains.switching.rho)
    return {"max_abs_psi": peak, "rho": rho, "assumption1_holds": bool(peak and max(peak) <= rho),
            "max_abs_psi_held_u": peak_held}


def summarize(scenario: Scenario, controller: str, logs: RunLog, duration: float) -> dict:
    e = logs["x"] - logs["x_r"]
    h = scenario.human
    pushes = any(a != 0.0 for a in h.amplitudes)
    summary = {"controller": controller, "scenario": scenario.name, "mode": scenario.control.mode,
               "switching": scenario.control.switching_kind(scenario.gains.switching.kind),
               "duration": duration}
    summary.update(
        tracking_summary(
            logs["t"], e, logs["tau"], band=scenario.metrics.settling_band,
            window_start=scenario.metrics.rmse_after,
            settle_until=h.t_on if pushes and h.t_on < duration else None,
        )
    )
    return summary
