"""The controller contract: what a controller is built from, and what it must look like.

A controller factory takes one `ControllerSpec` and returns a Drake `Diagram` with the ports
of `CONTROLLER_INPUTS` and `CONTROLLER_OUTPUTS` (`check_controller_diagram` says what is
missing). The shipped controllers are factories of this kind (`controllers.make_controller`);
so is any user-written one (docs/architecture.md, "Controller contract").
"""

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import Diagram

from ftismc_drake.systems.controllers.base import Execution
from ftismc_drake.systems.controllers.bsp import BspGains
from ftismc_drake.systems.controllers.ctc import CtcGains
from ftismc_drake.systems.controllers.ismc import SwitchingConfig
from ftismc_drake.systems.controllers.surfaces import ReachingGains, SurfaceGains
from ftismc_drake.systems.controllers.pid import PidGains
from ftismc_drake.systems.controllers.torque import PostureGains
from ftismc_drake.systems.task_space import AXIS_INDEX, TaskSelection

# plant_state: [q; v] of the arm (2n); reference: [x_r; xdot_r; xddot_r] (3d).
CONTROLLER_INPUTS = ("plant_state", "reference")
# generalized_force: tau (n), N m; task_force: u (d), N.
CONTROLLER_OUTPUTS = ("generalized_force", "task_force")
# A controller with an ISMC layer also writes sigma (d) and the nominal u0 (d); logged when present.
LAYER_OUTPUTS = ("sliding_variable", "nominal_task_force")


@dataclass
class Gains:
    """Every shipped controller's gains; each block is used by the controllers that need it."""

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


@dataclass(frozen=True)
class ControllerSpec:
    """What a controller is built from; checked at construction against its own model plant.

    model_plant: the controller's model of the arm, a finalised `MultibodyPlant` (its masses
        and lengths may differ from the simulated arm's: docs/arms.md, "Model mismatch").
    task: the tracked point and task axes, with the origin where this model puts the initial
        end effector.
    execution: continuous, or discrete at a sample period (s).
    q_posture: posture target of the null-space term, rad, one per joint of `model_plant`.
    gains: the shipped laws' gains; a law reads its own block (a user's law may read none).
    capture_s0: an ISMC layer subtracts s(0), so sigma(0) = 0 (eq 14 / eq 25); False (beyond
        the paper, scenario control.capture_s0) leaves sigma(0) = s(e(0), edot(0)).
    anti_windup_limit: the actuators' torque limits, N m per joint, that an ISMC layer's
        integral respects (stabilizers/anti_windup.py; scenario control.anti_windup); empty
        (the paper): the integral ignores clipping.
    anti_windup_rate: with anti_windup_limit, the robot's torque-rate limit, N m/s per joint
        (one or n; empty: none), which the integral also respects (libfranka's limitRate).
    anti_windup_start: the torque the rate limiter starts from, N m per joint (the torque that
        holds the model still at q0; empty: zero).
    """

    model_plant: MultibodyPlant
    task: TaskSelection
    execution: Execution = field(default_factory=Execution)
    q_posture: tuple[float, ...] = ()
    gains: Gains = field(default_factory=Gains)
    capture_s0: bool = True
    anti_windup_limit: tuple[float, ...] = ()
    anti_windup_rate: tuple[float, ...] = ()
    anti_windup_start: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        plant, task = self.model_plant, self.task
        if not plant.is_finalized():
            raise ValueError("ControllerSpec.model_plant: must be finalised")
        if not plant.HasFrameNamed(task.frame):
            raise ValueError(f"ControllerSpec.task.frame: no frame {task.frame!r} in the model plant")
        bad = [a for a in task.axes if a not in AXIS_INDEX]
        if bad or len(set(task.axes)) != len(task.axes) or not task.axes:
            raise ValueError(f"ControllerSpec.task.axes: must be distinct world axes x, y, z, got {task.axes}")
        if len(task.origin) != task.dim:
            raise ValueError(f"ControllerSpec.task.origin: must have {task.dim} entries, got {len(task.origin)}")
        if task.dim > plant.num_velocities():
            raise ValueError(f"ControllerSpec.task: {task.dim} task axes need at least as many joints; "
                             f"the model plant has {plant.num_velocities()}")
        q_posture = tuple(float(v) for v in np.ravel(self.q_posture))
        if len(q_posture) != plant.num_positions():
            raise ValueError(f"ControllerSpec.q_posture: must have {plant.num_positions()} entries "
                             f"(one per joint of the model plant), got {len(q_posture)}")
        object.__setattr__(self, "q_posture", q_posture)
        limit = tuple(float(v) for v in self.anti_windup_limit)
        if limit and (len(limit) != plant.num_velocities() or not all(v > 0 for v in limit)):
            raise ValueError(f"ControllerSpec.anti_windup_limit: must be {plant.num_velocities()} positive torques "
                             f"(or none), got {list(limit)}")
        object.__setattr__(self, "anti_windup_limit", limit)

    @property
    def task_dim(self) -> int:
        """d, the number of task axes."""
        return self.task.dim

    @property
    def num_velocities(self) -> int:
        """n, the model plant's joints."""
        return self.model_plant.num_velocities()


class ControllerFactory(Protocol):
    """Builds a controller diagram with the ports of `CONTROLLER_INPUTS` / `CONTROLLER_OUTPUTS`
    (sizes: plant_state 2n, reference 3d, generalized_force n, task_force d); the diagram's
    name names the controller in logs and summaries."""

    def __call__(self, spec: ControllerSpec) -> Diagram: ...


def check_controller_diagram(diagram: object, spec: ControllerSpec, source: str = "controller") -> None:
    """Raises ValueError (one line, naming `source`) unless `diagram` has the contract's ports,
    sized for `spec`."""
    if not isinstance(diagram, Diagram):
        raise ValueError(f"{source}: must return a pydrake Diagram, got {type(diagram).__name__}")
    d, n = spec.task_dim, spec.num_velocities
    sizes = {"plant_state": 2 * n, "reference": 3 * d, "generalized_force": n, "task_force": d,
             "sliding_variable": d, "nominal_task_force": d}
    layer = [p for p in LAYER_OUTPUTS if diagram.HasOutputPort(p)]
    if layer and len(layer) != len(LAYER_OUTPUTS):
        raise ValueError(f"{source}: needs both or neither of the outputs {', '.join(LAYER_OUTPUTS)}")
    ports = [(p, diagram.HasInputPort, diagram.GetInputPort) for p in CONTROLLER_INPUTS]
    ports += [(p, diagram.HasOutputPort, diagram.GetOutputPort) for p in (*CONTROLLER_OUTPUTS, *layer)]
    for port, has, get in ports:
        if not has(port):
            raise ValueError(f"{source}: the diagram has no port {port!r} (a controller has inputs "
                             f"{', '.join(CONTROLLER_INPUTS)} and outputs {', '.join(CONTROLLER_OUTPUTS)})")
        if get(port).size() != sizes[port]:
            raise ValueError(f"{source}: port {port!r} has size {get(port).size()}, needs {sizes[port]} "
                             f"(d = {d} task axes, n = {n} joints)")
