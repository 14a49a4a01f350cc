"""The closed loop's speed against the fastest thing Drake offers on the same plant.

Each controller runs the scenario through `builder.simulate` (the code path of `ftismc run`,
monitor included), in continuous mode (error-controlled integration of every state) and in
discrete mode (laws sampled at control.rate_hz). The anchor is Drake's C++
`InverseDynamicsController` closed around the same plant (the scenario's arm; a URDF arm goes
through the same loader), parsed from the same model file, in joint space, under the same `SimulatorConfig` and logging the state at the same
period, tracking a joint-space sine of the path's angular rate; a second anchor also applies
the scenario's push (eq 36) and disturbance (eq 35) with the same systems the controllers' runs
use, so its ratio isolates what the controller costs. What is compared is the cost
of one derivative evaluation (wall seconds of Initialize + AdvanceTo / evaluations): the runs
take different numbers of steps, so whole-run times are not comparable while cost per
evaluation is.

The machine is shared and noisy: every run is repeated, and each figure is the minimum over
the repeats (the least disturbed run; the median is kept beside it).
"""

from __future__ import annotations

import dataclasses
import os
import platform
import statistics
import time
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlantConfig
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator
from pydrake.systems.controllers import InverseDynamicsController
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import Adder, ConstantVectorSource, LogVectorOutput, Multiplexer, Sine

from ftismc_drake.station.diagram import add_world, load_arm, task_selection
from ftismc_drake.runs.simulate import simulate
from ftismc_drake.systems.controllers import TABLE1_CONTROLLERS
from ftismc_drake.systems.controllers.base import MODES
from ftismc_drake.station.scenario import Scenario

# Table 1's controllers, plus the nominal BSP and the singular-surface layer (the stiffest).
BENCH_CONTROLLERS = TABLE1_CONTROLLERS + ("bsp", "ftismc_singular_bsp")


@dataclass
class AnchorConfig:
    """The anchor loop: Drake's InverseDynamicsController tracking q_d = q0 + A sin(w t).

    amplitude: A, rad, on every joint (0.3 rad moves the end effector about as far as the
        paper's 0.14 m circle does).
    kp, kd, ki: the controller's joint-space PID gains, 1/s^2, 1/s, 1/s^3 (kp, kd: critically
        damped at 20 rad/s, as the CTC gains are).
    """

    amplitude: float = 0.3
    kp: float = 400.0
    kd: float = 40.0
    ki: float = 0.0


@dataclass
class Timing:
    """One run's figures; wall_s and cpu_s cover Initialize + AdvanceTo only."""

    wall_s: float
    cpu_s: float
    steps: int
    derivative_evaluations: int


def anchor_diagram(
    scenario: Scenario, config: AnchorConfig = AnchorConfig(), *, environment: bool = False
) -> tuple[Diagram, object]:
    """The anchor closed loop for the scenario's arm: (diagram, plant).

    environment: also apply the scenario's human push (eq 36, the same `HumanForce` system, as a
        spatial force at the end effector) and lumped disturbance (eq 35, `LumpedDisturbance`)
        to the arm, so that the anchor's world costs what the controllers' does and the ratio
        isolates the controller.
    """
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlant(MultibodyPlantConfig(time_step=0.0), builder)
    load_arm(plant, scenario.arm.model)  # a URDF arm through the same loader as the runs
    plant.Finalize()
    n = plant.num_positions()
    if environment:
        add_world(builder, scenario, plant, task_selection(scenario, plant))
    q0 = np.asarray(scenario.arm.q0, dtype=float)
    w = scenario.trajectory.rate
    ctrl = builder.AddNamedSystem("inverse_dynamics_controller", InverseDynamicsController(
        plant, np.full(n, config.kp), np.full(n, config.ki), np.full(n, config.kd), True
    ))
    sine = builder.AddNamedSystem("sine", Sine(np.full(n, config.amplitude), np.full(n, w), np.zeros(n)))
    offset = builder.AddNamedSystem("q0", ConstantVectorSource(q0))
    q_d = builder.AddNamedSystem("q_d", Adder(2, n))
    x_d = builder.AddNamedSystem("x_d", Multiplexer([n, n]))
    builder.Connect(sine.get_output_port(0), q_d.get_input_port(0))
    builder.Connect(offset.get_output_port(), q_d.get_input_port(1))
    builder.Connect(q_d.get_output_port(), x_d.get_input_port(0))
    builder.Connect(sine.get_output_port(1), x_d.get_input_port(1))
    builder.Connect(x_d.get_output_port(), ctrl.get_input_port_desired_state())
    builder.Connect(sine.get_output_port(2), ctrl.get_input_port_desired_acceleration())
    builder.Connect(plant.get_state_output_port(), ctrl.get_input_port_estimated_state())
    builder.Connect(ctrl.get_output_port_control(), plant.get_actuation_input_port())
    LogVectorOutput(plant.get_state_output_port(), builder, scenario.metrics.log_period)
    return builder.Build(), plant


def time_anchor(
    scenario: Scenario, duration: float, config: AnchorConfig = AnchorConfig(), *, environment: bool = False
) -> Timing:
    diagram, plant = anchor_diagram(scenario, config, environment=environment)
    simulator = Simulator(diagram)
    ApplySimulatorConfig(scenario.simulator, simulator)
    context = simulator.get_mutable_context()
    plant.SetPositions(plant.GetMyMutableContextFromRoot(context), np.asarray(scenario.arm.q0, dtype=float))
    start, cpu_start = time.perf_counter(), time.process_time()
    simulator.Initialize()
    simulator.AdvanceTo(duration)
    wall, cpu = time.perf_counter() - start, time.process_time() - cpu_start
    return Timing(wall, cpu, int(simulator.get_num_steps_taken()),
                  int(simulator.get_integrator().get_num_derivative_evaluations()))


def time_controller(scenario: Scenario, name: str, mode: str, duration: float) -> Timing:
    s = dataclasses.replace(scenario, control=dataclasses.replace(scenario.control, mode=mode))
    summary = simulate(s, name, duration=duration).summary
    if summary.get("status") != "ok":
        raise RuntimeError(f"{name} ({mode}) failed: {summary.get('failure')}")
    return Timing(summary["wall_s"], summary["cpu_s"], summary["steps"], summary["derivative_evaluations"])


def _record(label: dict, timings: list[Timing], duration: float) -> dict:
    """The JSON row of one (controller, mode): minimum over repeats, with the medians."""
    evals = timings[0].derivative_evaluations
    us = [t.wall_s / t.derivative_evaluations * 1e6 for t in timings]
    cpu_us = [t.cpu_s / t.derivative_evaluations * 1e6 for t in timings]
    wall = min(t.wall_s for t in timings)
    return {
        **label,
        "wall_s": round(wall, 3),
        "wall_s_median": round(statistics.median(t.wall_s for t in timings), 3),
        "cpu_s": round(min(t.cpu_s for t in timings), 3),
        "steps": timings[0].steps,
        "derivative_evaluations": evals,
        "us_per_eval": round(min(us), 2),
        "us_per_eval_median": round(statistics.median(us), 2),
        "cpu_us_per_eval": round(min(cpu_us), 2),
        "realtime_factor": round(duration / wall, 3),
        "repeats": len(timings),
    }


def machine() -> dict:
    """Where the numbers came from."""
    from importlib.metadata import PackageNotFoundError, version

    import numpy

    try:
        drake = version("drake")
    except PackageNotFoundError:
        drake = "?"
    model = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            model = next(line.split(":", 1)[1].strip() for line in f if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
    return {"cpu": model, "cores": os.cpu_count(), "python": platform.python_version(),
            "drake": drake, "numpy": numpy.__version__,
            "load_average_1min_at_start": load}


def run_bench(
    scenario: Scenario,
    *,
    controllers: Sequence[str] = BENCH_CONTROLLERS,
    modes: Sequence[str] = MODES,
    duration: float | None = None,
    repeats: int = 3,
    progress: Callable[[str], None] = lambda _: None,
) -> dict:
    """Times the anchor and every (controller, mode), `repeats` times each, interleaved
    (anchor, then every controller, per repeat) so that drifts in the machine's load hit both.

    Returns {"anchor_us_per_eval", "anchor", "anchor_with_environment_us_per_eval",
    "anchor_with_environment", "machine", "runs": [...]} (see `_record`), each run with
    ratio_to_anchor = its us_per_eval / the anchor's, and ratio_to_anchor_with_environment the
    same against the anchor that also simulates the push and the disturbance.
    """
    if repeats < 1:
        raise ValueError(f"repeats must be >= 1, got {repeats}")
    for mode in modes:
        if mode not in MODES:
            raise ValueError(f"unknown mode {mode!r}; valid: {', '.join(MODES)}")
    duration = scenario.duration if duration is None else float(duration)
    started = machine()
    anchor: list[Timing] = []
    anchor_env: list[Timing] = []
    timings: dict[tuple[str, str], list[Timing]] = {(c, m): [] for m in modes for c in controllers}
    for r in range(repeats):
        anchor.append(time_anchor(scenario, duration))
        anchor_env.append(time_anchor(scenario, duration, environment=True))
        progress(f"[repeat {r + 1}/{repeats}] anchor: {anchor[-1].wall_s:.2f} s, "
                 f"with the environment: {anchor_env[-1].wall_s:.2f} s")
        for (name, mode), runs in timings.items():
            runs.append(time_controller(scenario, name, mode, duration))
            progress(f"[repeat {r + 1}/{repeats}] {name} ({mode}): {runs[-1].wall_s:.2f} s, "
                     f"{runs[-1].derivative_evaluations} evaluations")
    anchor_row = _record({"controller": "drake_inverse_dynamics", "mode": "continuous"}, anchor, duration)
    env_row = _record({"controller": "drake_inverse_dynamics_with_environment", "mode": "continuous"},
                      anchor_env, duration)
    ref, env_ref = anchor_row["us_per_eval"], env_row["us_per_eval"]
    rows = []
    for (name, mode), runs in timings.items():
        row = _record({"controller": name, "mode": mode}, runs, duration)
        row["ratio_to_anchor"] = round(row["us_per_eval"] / ref, 2)
        row["cpu_ratio_to_anchor"] = round(row["cpu_us_per_eval"] / anchor_row["cpu_us_per_eval"], 2)
        row["ratio_to_anchor_with_environment"] = round(row["us_per_eval"] / env_ref, 2)
        rows.append(row)
    return {"scenario": scenario.name, "anchor_us_per_eval": ref, "anchor": anchor_row,
            "anchor_with_environment_us_per_eval": env_ref, "anchor_with_environment": env_row,
            "duration_s": duration, "machine": started, "runs": rows}


def table(result: dict) -> str:
    """The result as a Markdown table (the one docs/performance.md shows)."""
    head = ("| controller | mode | wall s | steps | derivative evals | us/eval | x anchor | x anchor+env "
            "| CPU us/eval | x anchor (CPU) | real-time factor |")
    lines = [head, "|" + "---|" * 11]
    env_ref = result["anchor_with_environment"]["us_per_eval"]
    for label, a in (("Drake InverseDynamicsController (C++)", result["anchor"]),
                     ("the same, with the push and the disturbance", result["anchor_with_environment"])):
        lines.append(f"| {label} | {a['mode']} | {a['wall_s']:.2f} | {a['steps']} "
                     f"| {a['derivative_evaluations']} | {a['us_per_eval']:.1f} "
                     f"| {a['us_per_eval'] / result['anchor']['us_per_eval']:.2f} | {a['us_per_eval'] / env_ref:.2f} "
                     f"| {a['cpu_us_per_eval']:.1f} | {a['cpu_us_per_eval'] / result['anchor']['cpu_us_per_eval']:.2f} "
                     f"| {a['realtime_factor']:.2f} |")
    for r in result["runs"]:
        lines.append(f"| {r['controller']} | {r['mode']} | {r['wall_s']:.2f} | {r['steps']} "
                     f"| {r['derivative_evaluations']} | {r['us_per_eval']:.1f} | {r['ratio_to_anchor']:.2f} "
                     f"| {r['ratio_to_anchor_with_environment']:.2f} "
                     f"| {r['cpu_us_per_eval']:.1f} | {r['cpu_ratio_to_anchor']:.2f} | {r['realtime_factor']:.2f} |")
    return "\n".join(lines)


@dataclass(frozen=True)
class Targets:
    """The speed targets of issue 16, each against the anchor that simulates the same world.

    discrete_ratio: every controller's us per evaluation in discrete mode over the anchor's
        with the push and the disturbance, at most this.
    continuous_ratio: the same in continuous mode.
    discrete_loop_s: the `discrete_loop_controller`'s simulation loop (Initialize + AdvanceTo)
        over the scenario's 30 s, at most this many wall seconds.
    real_arm_ratio: on any other scenario than the paper's (a real arm), the discrete
        `discrete_loop_controller`'s us per evaluation over the anchor's with the same world.
    """

    discrete_ratio: float = 2.0
    continuous_ratio: float = 4.0
    discrete_loop_s: float = 5.0
    discrete_loop_controller: str = "ftismc_bsp"
    discrete_loop_duration_s: float = 30.0
    real_arm_ratio: float = 2.5
    paper_scenario: str = "paper"


def target_rows(result: dict, targets: Targets = Targets()) -> list[dict]:
    """The targets that this bench result measures: {"target", "measured", "met"} each."""
    rows = []
    scenario = result.get("scenario", targets.paper_scenario)
    if scenario != targets.paper_scenario:
        for r in result["runs"]:
            if r["controller"] == targets.discrete_loop_controller and r["mode"] == "discrete":
                ratio = r["ratio_to_anchor_with_environment"]
                rows.append({"target": f"{scenario}: discrete {r['controller']} us/eval <= {targets.real_arm_ratio:g}x "
                                       f"the anchor on the same arm and world",
                             "measured": f"{ratio:.2f}x", "met": ratio <= targets.real_arm_ratio})
        return rows
    for mode, bound in (("discrete", targets.discrete_ratio), ("continuous", targets.continuous_ratio)):
        runs = [r for r in result["runs"] if r["mode"] == mode]
        if not runs:
            continue
        ratios = {r["controller"]: r["ratio_to_anchor_with_environment"] for r in runs}
        worst = max(ratios, key=ratios.get)
        over = [c for c, v in ratios.items() if v > bound]
        rows.append({"target": f"{mode}: every controller's us/eval <= {bound:g}x the anchor with the same world",
                     "measured": f"{min(ratios.values()):.2f}-{ratios[worst]:.2f}x (worst: {worst})"
                                 + (f"; over: {', '.join(over)}" if over else ""),
                     "met": not over})
    loop = [r for r in result["runs"] if r["controller"] == targets.discrete_loop_controller and r["mode"] == "discrete"]
    if loop and abs(result["duration_s"] - targets.discrete_loop_duration_s) < 1e-9:
        r = loop[0]
        rows.append({"target": f"{targets.discrete_loop_duration_s:g} s discrete {r['controller']}: the simulation loop "
                               f"<= {targets.discrete_loop_s:g} s",
                     "measured": f"{r['wall_s']:.2f} s (median {r['wall_s_median']:.2f} s, "
                                 f"{r['derivative_evaluations']} evaluations)",
                     "met": r["wall_s"] <= targets.discrete_loop_s})
    return rows


def targets_table(result: dict, targets: Targets = Targets()) -> str:
    """`target_rows` as a Markdown table."""
    lines = ["| target | measured | met? |", "|---|---|---|"]
    lines += [f"| {r['target']} | {r['measured']} | {'yes' if r['met'] else 'no'} |" for r in target_rows(result, targets)]
    return "\n".join(lines)
