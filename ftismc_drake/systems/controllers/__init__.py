"""Task-space controllers and their composition by name.

A controller name is either a nominal law (`pid`, `ctc`, `bsp`) or `<layer>_<nominal>`, with
layer `ismc` (linear surface), `ftismc_singular` (eq 12-17) or `ftismc` (nonsingular, eq 23-28),
or `ftismc_t1`: beyond the paper, the nonsingular layer with its reaching term divided by T1 of
eq 26 (`IntegralSlidingModeLayer`, compensate_t1), the remedy docs/reproduction.md tests.
Every controller is built from one `ControllerSpec` (controllers.contract) by a factory:
`make_controller(name, spec)` for a registered name, or a user's own function that composes
its nominal law with `build_controller` (docs/architecture.md, "Controller contract").
"""


from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import ZeroOrderHold

from ftismc_drake.systems.task_space import TaskSpaceModel
from ftismc_drake.systems.controllers.base import Execution, NominalController
from ftismc_drake.systems.controllers.bsp import BspGains, FixedTimeBackstepping
from ftismc_drake.systems.controllers.contract import (
    CONTROLLER_INPUTS,
    CONTROLLER_OUTPUTS,
    LAYER_OUTPUTS,
    ControllerFactory,
    ControllerSpec,
    Gains,
    check_controller_diagram,
)
from ftismc_drake.systems.controllers.ctc import CtcGains, TaskCtc
from ftismc_drake.systems.controllers.ismc import IntegralSlidingModeLayer, SwitchingConfig
from ftismc_drake.systems.controllers.pid import PidGains, TaskPid
from ftismc_drake.systems.controllers.surfaces import ReachingGains, SurfaceGains, make_surface
from ftismc_drake.systems.controllers.torque import PostureGains, TaskForceToTorque
from ftismc_drake.systems.stabilizers.anti_windup import ClippedAcceleration
from ftismc_drake.util.validation import ConfigError

NOMINALS = ("pid", "ctc", "bsp")
LAYERS = {"ismc": "linear", "ftismc_singular": "fixed_time", "ftismc": "nonsingular",
          "ftismc_t1": "nonsingular"}
# Layers beyond the paper, and the option that makes them so.
T1_COMPENSATED_LAYERS = ("ftismc_t1",)
CONTROLLER_NAMES = NOMINALS + tuple(f"{layer}_{nom}" for layer in LAYERS for nom in NOMINALS)
TABLE1_CONTROLLERS = ("pid", "ctc", "ismc_pid", "ismc_ctc", "ismc_bsp", "ftismc_bsp")


def check_name(name: str, field: str = "controller") -> str:
    """`name` if it is a registered controller, else a ConfigError naming `field` (the option or
    scenario key it came from) and listing the valid names."""
    if name not in CONTROLLER_NAMES:
        raise ConfigError(field, f"unknown controller {name!r}; valid names: {', '.join(CONTROLLER_NAMES)}")
    return name


def split_name(name: str) -> tuple[str | None, str]:
    """'ftismc_bsp' -> ('ftismc', 'bsp'); 'pid' -> (None, 'pid'). Raises on unknown names."""
    if check_name(name) in NOMINALS:
        return None, name
    layer, nominal = name.rsplit("_", 1)
    return layer, nominal


def make_nominal(name: str, spec: ControllerSpec) -> NominalController:
    """The shipped nominal law `name` (one of NOMINALS) with its gains from `spec`."""
    d, n, g = spec.task_dim, spec.num_velocities, spec.gains
    laws = {"pid": lambda: TaskPid(g.pid, d, n), "ctc": lambda: TaskCtc(g.ctc, d, n),
            "bsp": lambda: FixedTimeBackstepping(g.bsp, d, n)}
    if name not in laws:
        raise ValueError(f"unknown nominal controller {name!r}; valid: {', '.join(NOMINALS)}")
    return laws[name]()


def make_layer(layer: str, spec: ControllerSpec) -> IntegralSlidingModeLayer:
    """The ISMC layer `layer` (a key of LAYERS) with its surface and gains from `spec`;
    spec.capture_s0 says whether it subtracts s(0)."""
    if layer not in LAYERS:
        raise ValueError(f"unknown ISMC layer {layer!r}; valid: {', '.join(LAYERS)}")
    g = spec.gains
    surface = make_surface(LAYERS[layer], g.surface)
    return IntegralSlidingModeLayer(surface, g.reaching, g.switching, spec.task_dim, spec.num_velocities,
                                    capture_s0=spec.capture_s0,
                                    compensate_t1=layer in T1_COMPENSATED_LAYERS,
                                    anti_windup=bool(spec.anti_windup_limit))


def build_controller(
    spec: ControllerSpec,
    nominal: NominalController,
    layer: IntegralSlidingModeLayer | None = None,
    name: str = "controller",
) -> Diagram:
    """Composes TaskSpaceModel -> nominal [-> ISMC layer] -> J^T u into one controller diagram.

    The diagram's ports are the contract every controller shares (controllers.contract):
      input  `plant_state` ([q; v]), input `reference` ([x_r; xdot_r; xddot_r]);
      output `generalized_force` (tau), `task_force` (u) and, with a layer, `sliding_variable`
      (sigma) and `nominal_task_force` (u0); and `model_terms` (the TaskSpaceModel's J, M, Xi,
      Jdot v, Gamma, for scoring Psi without evaluating the model again).
    `nominal` is any system with the `NominalController` ports, sized for `spec`.
    A law with an `integral` input gets a Drake integrator (`Execution.integrator`) closing it
    with its `integrand` output. In discrete mode the outputs pass through zero-order holds at
    the controller period, so the arm sees a torque computed from the state sampled at t_k and
    held until t_k+1, and between samples the simulator evaluates none of the laws.
    """
    d, n, execution = spec.task_dim, spec.num_velocities, spec.execution
    for role, law in (("nominal", nominal), ("layer", layer)):
        if law is not None and law.GetOutputPort("task_force").size() != d:
            raise ValueError(f"build_controller: the {role} writes {law.GetOutputPort('task_force').size()} "
                             f"task forces; the task has {d} axes")
    builder = DiagramBuilder()
    model = builder.AddNamedSystem("task_space_model", TaskSpaceModel(spec.model_plant, spec.task))
    builder.AddNamedSystem("nominal", nominal)
    to_torque = builder.AddNamedSystem(
        "to_torque", TaskForceToTorque(d, n, spec.gains.posture, spec.q_posture)
    )
    builder.ExportInput(model.get_input_port(), "plant_state")
    ref = builder.ExportInput(nominal.GetInputPort("reference"), "reference")
    if layer is not None:
        builder.AddNamedSystem("ismc_layer", layer)
    laws = [nominal] + ([layer] if layer is not None else [])
    for law in laws:
        if execution.discrete and hasattr(law, "set_memoize"):
            law.set_memoize(False)  # evaluated once per sample (TaskSpaceLaw.set_memoize)
        builder.Connect(model.GetOutputPort("task_state"), law.GetInputPort("task_state"))
        if law.HasInputPort("integral"):
            # The law's integral state lives in a Drake integrator (see controllers.base).
            size = law.GetInputPort("integral").size()
            integrator = builder.AddNamedSystem(f"{law.get_name()}_integral", execution.integrator(size))
            builder.Connect(law.GetOutputPort("integrand"), integrator.get_input_port())
            builder.Connect(integrator.get_output_port(), law.GetInputPort("integral"))
    builder.Connect(model.GetOutputPort("task_state"), to_torque.GetInputPort("task_state"))
    u_port = nominal.GetOutputPort("task_force")
    if layer is not None:
        builder.ConnectInput(ref, layer.GetInputPort("reference"))
        builder.Connect(u_port, layer.GetInputPort("nominal_task_force"))
        u_port = layer.GetOutputPort("task_force")
    builder.Connect(u_port, to_torque.GetInputPort("task_force"))
    if layer is not None and layer.HasInputPort("lost_acceleration"):
        clipped = builder.AddNamedSystem(
            "clipped_acceleration", ClippedAcceleration(
                d, n, spec.anti_windup_limit, rate_limit=spec.anti_windup_rate or None,
                period=execution.period if execution.discrete else 0.0, initial=spec.anti_windup_start or None))
        builder.Connect(model.GetOutputPort("task_state"), clipped.GetInputPort("task_state"))
        builder.Connect(to_torque.get_output_port(), clipped.GetInputPort("generalized_force"))
        builder.Connect(clipped.get_output_port(), layer.GetInputPort("lost_acceleration"))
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
    # Not held: the log reads it at the state it logs, where the held chain sampled it too.
    builder.ExportOutput(model.GetOutputPort("model_terms"), "model_terms")
    diagram = builder.Build()
    diagram.set_name(name)
    return diagram


def make_controller(name: str, spec: ControllerSpec) -> Diagram:
    """The controller diagram for a registered name, e.g. make_controller("ftismc_bsp", spec)."""
    layer_name, nominal_name = split_name(name)
    layer = make_layer(layer_name, spec) if layer_name else None
    return build_controller(spec, make_nominal(nominal_name, spec), layer, name)


__all__ = [
    "BspGains", "CONTROLLER_INPUTS", "CONTROLLER_NAMES", "CONTROLLER_OUTPUTS", "ControllerFactory",
    "ControllerSpec", "CtcGains", "Execution", "FixedTimeBackstepping", "Gains",
    "IntegralSlidingModeLayer", "LAYERS", "LAYER_OUTPUTS", "NOMINALS", "NominalController", "PidGains",
    "PostureGains", "ReachingGains", "SurfaceGains", "SwitchingConfig", "TABLE1_CONTROLLERS", "TaskCtc",
    "TaskPid", "build_controller", "check_controller_diagram", "check_name", "make_controller",
    "make_layer", "make_nominal", "split_name",
]
