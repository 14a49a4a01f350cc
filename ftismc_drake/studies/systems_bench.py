"""Per-system costs of the closed loop: what each system's callback and port evaluation costs
per sample, beside the floor that Drake and pydrake set (`ftismc bench --systems`).

The scenario's diagram is simulated for `warmup` seconds (so that every state is a realistic
one), then, at that context, each timed piece is repeated `samples` times: the plant's state is
nudged (which invalidates every cache entry downstream of it, as a new integrator stage does)
and the ports are evaluated in the order the chain needs them, each one timed on its own, so a
port's figure is its own callback (its inputs are already cached) plus the port evaluation.
Nudging the state alternates between the state and a copy with q[0] + 1e-12 rad, so nothing
drifts. Figures are the median and the minimum over the samples, in microseconds.

The floor rows time what no Python design can avoid: a Python `LeafSystem` whose output copies
its input (the cost of one pydrake callback with one port evaluation, vector and abstract), the
same through Drake's C++ `PassThrough`, the diagram's `CalcTimeDerivatives` of Drake's C++
`InverseDynamicsController` closed around the same arm (bare and in the scenario's world), and
the MultibodyPlant queries the task-space model makes. A benchmark: it prints, it asserts nothing.
"""

from __future__ import annotations

import dataclasses
import statistics
import time
from collections.abc import Callable

import numpy as np
import pydrake.math as drake_math
from pydrake.common.value import AbstractValue
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator
from pydrake.systems.framework import Context, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ConstantVectorSource, PassThrough

from ftismc_drake.runs.simulate import initial_state
from ftismc_drake.station.diagram import build_diagram
from ftismc_drake.station.scenario import Scenario
from ftismc_drake.studies.bench import anchor_diagram

_clock = time.perf_counter_ns


def _stats(ns: list[int]) -> dict:
    return {"median_us": round(statistics.median(ns) / 1000.0, 2), "min_us": round(min(ns) / 1000.0, 2)}


class _Nudger:
    """Alternates the plant's state between x and x with q[0] + 1e-12: every cache entry
    downstream of the state is invalidated, the values stay where the run put them."""

    def __init__(self, plant, plant_context: Context):
        self._plant, self._ctx = plant, plant_context
        x = plant.GetPositionsAndVelocities(plant_context).copy()
        y = x.copy()
        y[0] += 1e-12
        self._states, self._k = (x, y), 0

    def __call__(self) -> None:
        self._k ^= 1
        self._plant.SetPositionsAndVelocities(self._ctx, self._states[self._k])


def time_chain(nudge: Callable[[], None], pieces: list[tuple[str, Callable[[], object]]], samples: int) -> dict:
    """Per piece: the time of its callable right after `nudge` and the pieces before it."""
    times = {name: [] for name, _ in pieces}
    times["nudge (SetPositionsAndVelocities, invalidation)"] = []
    for _ in range(samples):
        t0 = _clock()
        nudge()
        t1 = _clock()
        times["nudge (SetPositionsAndVelocities, invalidation)"].append(t1 - t0)
        for name, fn in pieces:
            t0 = _clock()
            fn()
            times[name].append(_clock() - t0)
    empty = []
    for _ in range(samples):
        t0 = _clock()
        empty.append(_clock() - t0)
    out = {name: _stats(ns) for name, ns in times.items()}
    out["(timer overhead)"] = _stats(empty)
    return out


def _eval(port, context: Context) -> Callable[[], object]:
    return lambda: port.Eval(context)


def controller_pieces(scenario: Scenario, controller: str, mode: str, warmup: float) -> tuple:
    """(nudge, pieces, keep-alive) for the scenario's diagram at t = warmup."""
    s = dataclasses.replace(scenario, control=dataclasses.replace(scenario.control, mode=mode))
    built = build_diagram(s, controller)
    simulator = Simulator(built.diagram)
    ApplySimulatorConfig(s.simulator, simulator)
    root = simulator.get_mutable_context()
    plant = built.plant
    plant.SetPositionsAndVelocities(plant.GetMyMutableContextFromRoot(root), initial_state(s, plant.num_velocities()))
    simulator.Initialize()
    simulator.AdvanceTo(warmup)
    ctrl = built.controller
    cctx = ctrl.GetMyContextFromRoot(root)

    def sub(name):
        system = ctrl.GetSubsystemByName(name)
        return system, system.GetMyContextFromRoot(root)

    pieces = [("plant state output (C++)", _eval(plant.get_state_output_port(), plant.GetMyContextFromRoot(root)))]
    model, mctx = sub("task_space_model")
    pieces.append(("TaskSpaceModel.task_state", _eval(model.GetOutputPort("task_state"), mctx)))
    nominal, nctx = sub("nominal")
    pieces.append((f"{type(nominal).__name__}.task_force", _eval(nominal.GetOutputPort("task_force"), nctx)))
    if nominal.HasOutputPort("integrand"):
        pieces.append((f"{type(nominal).__name__}.integrand", _eval(nominal.GetOutputPort("integrand"), nctx)))
    if ctrl.HasOutputPort("sliding_variable"):
        layer, lctx = sub("ismc_layer")
        pieces.append(("ISMC layer.task_force (the layer's terms)", _eval(layer.GetOutputPort("task_force"), lctx)))
        pieces.append(("ISMC layer.sliding_variable", _eval(layer.GetOutputPort("sliding_variable"), lctx)))
        pieces.append(("ISMC layer.integrand", _eval(layer.GetOutputPort("integrand"), lctx)))
    torque, tctx = sub("to_torque")
    pieces.append(("TaskForceToTorque.generalized_force", _eval(torque.GetOutputPort("generalized_force"), tctx)))
    pieces.append(("controller diagram.generalized_force (exported)", _eval(ctrl.GetOutputPort("generalized_force"), cctx)))
    diagram = built.diagram

    def named(name):
        return diagram.GetSubsystemByName(name) if diagram.HasSubsystemNamed(name) else None

    human = named("human_force")
    to_spatial = human.GetSubsystemByName("to_spatial_force")
    eq36 = human.GetSubsystemByName("eq36")
    pieces.append(("eq 36 push, SymbolicVectorSystem (C++)", _eval(eq36.get_output_port(), eq36.GetMyContextFromRoot(root))))
    pieces.append(("TaskForceToSpatialForces.spatial_forces", _eval(to_spatial.GetOutputPort("spatial_forces"),
                                                                    to_spatial.GetMyContextFromRoot(root))))
    dist = named("lumped_disturbance")
    if dist is not None:
        pieces.append(("eq 35 disturbance (C++)", _eval(dist.get_output_port(), dist.GetMyContextFromRoot(root))))
    adm = named("admittance")
    pieces.append(("admittance filter output (C++)", _eval(adm.get_output_port(), adm.GetMyContextFromRoot(root))))
    pieces.append(("plant generalized acceleration (logged vdot, C++)",
                   _eval(plant.get_generalized_acceleration_output_port(), plant.GetMyContextFromRoot(root))))
    stack = named("logged_signals")
    pieces.append(("logged signals Multiplexer (one log sample)", _eval(stack.get_output_port(), stack.GetMyContextFromRoot(root))))
    mon = named("run_monitor")
    if mon is not None:
        mon_ctx = mon.GetMyContextFromRoot(root)
        pieces.append(("RunMonitor check (per check)", lambda: mon._check(mon_ctx)))
    derivs = built.diagram.AllocateTimeDerivatives()
    pieces.append(("whole diagram CalcTimeDerivatives (after the above)",
                   lambda: built.diagram.CalcTimeDerivatives(root, derivs)))
    nudge = _Nudger(plant, plant.GetMyMutableContextFromRoot(root))
    # What the zero-order holds and the discrete integrators read at one sample, all at once
    # (in continuous mode: the exported ports and the integrands, what the integrator reads).
    sampled = []
    for port_name in ("generalized_force", "task_force", "sliding_variable", "nominal_task_force"):
        if not ctrl.HasOutputPort(port_name):
            continue
        if ctrl.HasSubsystemNamed(f"hold_{port_name}"):
            hold, hctx = sub(f"hold_{port_name}")
            sampled.append((hold.get_input_port(), hctx))
        else:
            sampled.append((ctrl.GetOutputPort(port_name), cctx))
    for law in ("nominal", "ismc_layer"):
        if ctrl.HasSubsystemNamed(law) and ctrl.GetSubsystemByName(law).HasOutputPort("integrand"):
            system, context = sub(law)
            sampled.append((system.GetOutputPort("integrand"), context))

    def whole_sample():
        for port, context in sampled:
            port.Eval(context)

    return nudge, pieces, whole_sample, (simulator, built, derivs)


def derivative_cost(diagram, plant, root: Context, samples: int) -> dict:
    """One CalcTimeDerivatives of the whole diagram after a state nudge, everything recomputed."""
    derivs = diagram.AllocateTimeDerivatives()
    nudge = _Nudger(plant, plant.GetMyMutableContextFromRoot(root))
    return time_chain(nudge, [("CalcTimeDerivatives", lambda: diagram.CalcTimeDerivatives(root, derivs))],
                      samples)["CalcTimeDerivatives"]


class _CopyVector(LeafSystem):
    """The cheapest useful Python system: output = input (one callback, one port Eval)."""

    def __init__(self, n: int):
        super().__init__()
        self._u = self.DeclareVectorInputPort("u", n)
        self.DeclareVectorOutputPort("y", n, lambda c, out: out.SetFromVector(self._u.Eval(c)),
                                     prerequisites_of_calc={self._u.ticket()})


class _CopyAbstract(LeafSystem):
    """The same with an abstract output holding a Python object (as `task_state` is)."""

    def __init__(self, n: int):
        super().__init__()
        self._u = self.DeclareVectorInputPort("u", n)
        self.DeclareAbstractOutputPort("y", lambda: AbstractValue.Make(None),
                                       lambda c, out: out.set_value(self._u.Eval(c)),
                                       prerequisites_of_calc={self._u.ticket()})


def _one_system_cost(system: LeafSystem, n: int, samples: int) -> dict:
    """One port Eval of `system`'s output behind a source whose value changes before every
    evaluation (the source's parameter is set, which invalidates its output)."""
    builder = DiagramBuilder()
    src = builder.AddSystem(ConstantVectorSource(np.zeros(n)))
    builder.AddSystem(system)
    builder.Connect(src.get_output_port(), system.get_input_port(0))
    diagram = builder.Build()
    root = diagram.CreateDefaultContext()
    src_ctx = src.GetMyMutableContextFromRoot(root)
    ctx = system.GetMyContextFromRoot(root)
    port = system.get_output_port(0)
    values, k = (np.zeros(n), np.ones(n)), [0]

    def nudge():
        k[0] ^= 1
        src.get_mutable_source_value(src_ctx).SetFromVector(values[k[0]])

    return time_chain(nudge, [("Eval", lambda: port.Eval(ctx))], samples)["Eval"]


def pydrake_floor(n: int, samples: int) -> dict:
    """The cost of one port evaluation of a Python system (vector and abstract output) and of
    Drake's C++ PassThrough, each copying an n-vector."""
    return {"C++ PassThrough": _one_system_cost(PassThrough(n), n, samples),
            "Python LeafSystem, vector output": _one_system_cost(_CopyVector(n), n, samples),
            "Python LeafSystem, abstract output": _one_system_cost(_CopyAbstract(n), n, samples)}


def plant_query_costs(plant, frame_name: str, point, samples: int) -> dict:
    """The MultibodyPlant queries the task-space model makes, each on a freshly set state."""
    ctx = plant.CreateDefaultContext()
    n = plant.num_positions()
    frame, world = plant.GetFrameByName(frame_name), plant.world_frame()
    p = np.asarray(point, dtype=float).reshape(3, 1)
    qv = np.full(2 * n, 0.3)
    qv2 = qv.copy()
    qv2[0] += 1e-12
    states, k = (qv, qv2), [0]
    kV = JacobianWrtVariable.kV

    def nudge():
        k[0] ^= 1
        plant.SetPositionsAndVelocities(ctx, states[k[0]])

    M = plant.CalcMassMatrix(ctx)
    queries = [
        ("CalcJacobianTranslationalVelocity", lambda: plant.CalcJacobianTranslationalVelocity(ctx, kV, frame, p, world, world)),
        ("CalcBiasTranslationalAcceleration", lambda: plant.CalcBiasTranslationalAcceleration(ctx, kV, frame, p, world, world)),
        ("CalcMassMatrix", lambda: plant.CalcMassMatrix(ctx)),
        ("CalcGravityGeneralizedForces", lambda: plant.CalcGravityGeneralizedForces(ctx)),
        ("CalcBiasTerm", lambda: plant.CalcBiasTerm(ctx)),
        ("CalcPointsPositions", lambda: plant.CalcPointsPositions(ctx, frame, p, world)),
        ("pydrake.math.inv (n x n)", lambda: drake_math.inv(M)),
        ("numpy (n x n) @ (n x n)", lambda: M @ M),
    ]
    rows = time_chain(nudge, queries[:6], samples)

    def all_six():
        for _, query in queries[:6]:
            query()

    rows["the six queries in a row, after a state change"] = time_chain(nudge, [("all", all_six)], samples)["all"]
    rows.update(time_chain(nudge, queries[6:], samples))
    return rows


def run_systems_bench(scenario: Scenario, controllers, modes, *, samples: int = 3000, warmup: float = 0.5) -> dict:
    """Every table row of `systems_table`: the floor, the controller model's plant queries and,
    per (controller, mode), each piece of its diagram (median and minimum, microseconds)."""
    if samples < 1:
        raise ValueError(f"samples must be >= 1, got {samples}")
    result = {"samples": samples, "warmup_s": warmup, "floor": {}, "controllers": {}}
    anchor_rows = {}
    for env in (False, True):
        diagram, plant = anchor_diagram(scenario, environment=env)
        simulator = Simulator(diagram)
        ApplySimulatorConfig(scenario.simulator, simulator)
        root = simulator.get_mutable_context()
        plant.SetPositions(plant.GetMyMutableContextFromRoot(root), np.asarray(scenario.arm.q0, dtype=float))
        simulator.Initialize()
        simulator.AdvanceTo(warmup)
        label = "anchor with the push and the disturbance" if env else "anchor (bare)"
        anchor_rows[label + ": CalcTimeDerivatives"] = derivative_cost(diagram, plant, root, samples)
    result["floor"].update(anchor_rows)
    result["floor"].update(pydrake_floor(2, samples))
    built = build_diagram(scenario, controllers[0])
    a = scenario.arm
    result["plant_queries"] = plant_query_costs(built.model_plant, a.ee_frame, a.ee_point, samples)
    for mode in modes:
        for name in controllers:
            nudge, pieces, whole_sample, keep = controller_pieces(scenario, name, mode, warmup)
            rows = time_chain(nudge, pieces, samples)
            rows["the whole controller sample (every port the holds and integrators read)"] = time_chain(
                nudge, [("all", whole_sample)], samples)["all"]
            result["controllers"][f"{name} ({mode})"] = rows
            del keep
    return result


def systems_table(result: dict) -> str:
    lines = ["| piece | median us | min us |", "|---|---|---|"]

    def rows(title, entries):
        lines.append(f"| **{title}** | | |")
        for name, s in entries.items():
            lines.append(f"| {name} | {s['median_us']:.2f} | {s['min_us']:.2f} |")

    rows("floor", result["floor"])
    rows("controller model's plant queries", result["plant_queries"])
    for key, entries in result["controllers"].items():
        rows(key, entries)
    return "\n".join(lines)
