"""Task-space controllers and their composition by name.

A controller name is either a nominal law (`pid`, `ctc`, `bsp`) or `<layer>_<nominal>`, with
layer `ismc` (linear surface), `ftismc_singular` (eq 12-17) or `ftismc` (nonsingular, eq 23-28),
or `ftismc_t1`: beyond the paper, the nonsingular layer with its reaching term divided by T1 of
eq 26 (`IntegralSlidingModeLayer`, compensate_t1), the remedy docs/reproduction.md tests.
"""


from dataclasses import dataclass, field

from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import Diagram, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ZeroOrderHold

from ftismc_drake.systems.task_space import TaskSelection, TaskSpaceModel
from ftismc_drake.systems.controllers.base import Execution, NominalController
from ftismc_drake.systems.controllers.bsp import BspGains, FixedTimeBackstepping
from ftismc_drake.systems.controllers.ctc import CtcGains, TaskCtc
from ftismc_drake.systems.controllers.ismc import IntegralSlidingModeLayer, ReachingGains, SwitchingConfig
from ftismc_drake.systems.controllers.pid import PidGains, TaskPid
from ftismc_drake.systems.controllers.surfaces import SurfaceGains
from ftismc_drake.systems.controllers.torque import PostureGains, TaskForceToTorque

NOMINALS = ("pid", "ctc", "bsp")
LAYERS = {"ismc": "linear", "ftismc_singular": "fixed_time", "ftismc": "nonsingular",
          "ftismc_t1": "nonsingular"}
# Layers beyond the paper, and the option that makes them so.
T1_COMPENSATED_LAYERS = ("ftismc_t1",)
CONTROLLER_NAMES = NOMINALS + tuple(f"{layer}_{nom}" for layer in LAYERS for nom in NOMINALS)
TABLE1_CONTROLLERS = ("pid", "ctc", "ismc_pid", "ismc_ctc", "ismc_bsp", "ftismc_bsp")


@dataclass
class Gains:
    """Every controller's gains; each block is used by the controllers that need it."""

    pid: PidGains = field(default_factory=PidGains)
    ctc: CtcGains = field(default_factory=CtcGains)
    bsp: BspGains = field(default_factory=BspGains)
    surface: SurfaceGains = field(default_factory=SurfaceGains)
    reaching: ReachingGains = field(default_factory=ReachingGains)
    switching: SwitchingConfig = field(default_factory=SwitchingConfig)
    posture: PostureGains = field(default_factory=PostureGains)

    def validate(self, prefix: str = "gains") -> None:
        for name in ("pid", "ctc", "bsp", "surface", "reaching", "switching", "posture"):
            getattr(self, name).validate(f"{prefix}.{name}")


def split_name(name: str) -> tuple[str | None, str]:
    """'ftismc_bsp' -> ('ftismc', 'bsp'); 'pid' -> (None, 'pid'). Raises on unknown names."""
    if name not in CONTROLLER_NAMES:
        raise ValueError(
            f"unknown controller {name!r}; valid names: {', '.join(CONTROLLER_NAMES)}"
        )
    if name in NOMINALS:
        return None, name
    layer, nominal = name.rsplit("_", 1)
    return layer, nominal


def make_nominal(name: str, gains: Gains, d: int, n: int, execution: Execution) -> NominalController:
    if name == "pid":
        return TaskPid(gains.pid, d, n, execution)
    if name == "ctc":
        return TaskCtc(gains.ctc, d, n, execution)
    if name == "bsp":
        return FixedTimeBackstepping(gains.bsp, d, n, execution)
    raise ValueError(f"unknown nominal controller {name!r}; valid: {', '.join(NOMINALS)}")


def make_layer(layer: str, gains: Gains, d: int, n: int, execution: Execution,
               capture_s0: bool = True) -> IntegralSlidingModeLayer:
    return IntegralSlidingModeLayer(
        LAYERS[layer], gains.surface, gains.reaching, gains.switching, d, n, execution, capture_s0,
        compensate_t1=layer in T1_COMPENSATED_LAYERS,
    )


def build_controller(
    nominal: LeafSystem,
    layer: IntegralSlidingModeLayer | None,
    model_plant: MultibodyPlant,
    task: TaskSelection,
    posture: PostureGains,
    q_posture,
    execution: Execution,
    name: str = "controller",
) -> Diagram:
    """Composes TaskSpaceModel -> nominal [-> ISMC layer] -> J^T u into one controller diagram.

    The diagram's ports are the contract every controller shares:
      input  `plant_state` ([q; v]), input `reference` ([x_r; xdot_r; xddot_r]);
      output `generalized_force` (tau), `task_force` (u) and, with a layer, `sliding_variable`
      (sigma) and `nominal_task_force` (u0).
    A law with an `integral` input gets a Drake integrator (`Execution.integrator`) closing it
    with its `integrand` output. In discrete mode the outputs pass through zero-order holds at
    the controller period, so the arm sees a torque computed from the state sampled at t_k and
    held until t_k+1, and between samples the simulator evaluates none of the laws.
    """
    d, n = task.dim, model_plant.num_velocities()
    builder = DiagramBuilder()
    model = builder.AddNamedSystem("task_space_model", TaskSpaceModel(model_plant, task))
    builder.AddNamedSystem("nominal", nominal)
    to_torque = builder.AddNamedSystem("to_torque", TaskForceToTorque(d, n, posture, q_posture))
    builder.ExportInput(model.get_input_port(), "plant_state")
    ref = builder.ExportInput(nominal.GetInputPort("reference"), "reference")
    if layer is not None:
        builder.AddNamedSystem("ismc_layer", layer)
    laws = [nominal] + ([layer] if layer is not None else [])
    for law in laws:
        builder.Connect(model.get_output_port(), law.GetInputPort("task_state"))
        if law.HasInputPort("integral"):
            # The law's integral state lives in a Drake integrator (see controllers.base).
            size = law.GetInputPort("integral").size()
            integrator = builder.AddNamedSystem(f"{law.get_name()}_integral", execution.integrator(size))
            builder.Connect(law.GetOutputPort("integrand"), integrator.get_input_port())
            builder.Connect(integrator.get_output_port(), law.GetInputPort("integral"))
    builder.Connect(model.get_output_port(), to_torque.GetInputPort("task_state"))
    u_port = nominal.GetOutputPort("task_force")
    if layer is not None:
        builder.ConnectInput(ref, layer.GetInputPort("reference"))
        builder.Connect(u_port, layer.GetInputPort("nominal_task_force"))
        u_port = layer.GetOutputPort("task_force")
    builder.Connect(u_port, to_torque.GetInputPort("task_force"))
    outputs = {"generalized_force": to_torque.get_output_port(), "task_force": u_port}
    if layer is not None:
        outputs["sliding_variable"] = layer.GetOutputPort("sliding_variable")
        outputs["nominal_task_force"] = nominal.GetOutputPort("task_force")
    for port_name, port in outputs.items():
        if execution.discrete:
            hold = builder.AddNamedSystem(
                f"hold_{port_name}", ZeroOrderHold(execution.period, port.size())
            )
            builder.Connect(port, hold.get_input_port())
            port = hold.get_output_port()
        builder.ExportOutput(port, port_name)
    diagram = builder.Build()
    diagram.set_name(name)
    return diagram


def make_controller(
    name: str,
    gains: Gains,
    model_plant: MultibodyPlant,
    task: TaskSelection,
    execution: Execution,
    q_posture,
    capture_s0: bool = True,
) -> Diagram:
    """The controller diagram for a registered name, e.g. make_controller("ftismc_bsp", ...).
    capture_s0: passed to the sliding-mode layer, if the name has one."""
    layer_name, nominal_name = split_name(name)
    d, n = task.dim, model_plant.num_velocities()
    nominal = make_nominal(nominal_name, gains, d, n, execution)
    layer = make_layer(layer_name, gains, d, n, execution, capture_s0) if layer_name else None
    return build_controller(nominal, layer, model_plant, task, gains.posture, q_posture, execution, name)


__all__ = [
    "BspGains", "CONTROLLER_NAMES", "CtcGains", "Execution", "FixedTimeBackstepping", "Gains",
    "IntegralSlidingModeLayer", "NOMINALS", "PidGains", "PostureGains", "ReachingGains",
    "SurfaceGains", "SwitchingConfig", "TABLE1_CONTROLLERS", "TaskCtc", "TaskPid",
    "build_controller", "make_controller", "make_layer", "make_nominal", "split_name",
]
