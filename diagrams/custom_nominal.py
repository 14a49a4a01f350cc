"""Your own nominal controller under the package's FTISMC layer, in the paper's closed loop.

`PdFeedforward` is a nominal law the package does not ship, written in a few lines;
`factory` is a controller factory (docs/architecture.md, "Controller contract"): it gets the
`ControllerSpec` of the scenario (the controller's model plant, task, execution mode, posture
target and gains) and composes the law with the nonsingular FTISMC layer (eq 23-28). Change
the law, or drop the layer (`layer=None`) to run it bare.

    python diagrams/custom_nominal.py --duration 4               # same options as `ftismc run`
    ftismc run --controller diagrams/custom_nominal.py:factory   # the same run from the CLI
    PYTHONPATH=diagrams ftismc run --controller custom_nominal:factory

Each writes log.npz, summary.json and the run figures to results/<scenario>/ftismc_pdff (or --out), as
for any controller; `ftismc plot` redraws them.
"""

import sys

import numpy as np

from ftismc_drake.systems.controllers import ControllerSpec, NominalController, build_controller, make_layer


class PdFeedforward(NominalController):
    """u0 = Xi^-1 (xddot_r - Gamma - kp e - kd edot): task-space PD plus the model's feedforward
    (eq 5 without Psi); kp in 1/s^2, kd in 1/s."""

    def __init__(self, task_dim: int, num_velocities: int, kp: float = 900.0, kd: float = 60.0):
        super().__init__(task_dim, num_velocities)
        self.kp, self.kd = kp, kd

    def task_force(self, context) -> np.ndarray:
        tr = self.tracking(context)  # e, edot, x_r, xdot_r, xddot_r and the model's TaskState ts
        return np.linalg.solve(tr.ts.Xi, tr.xddot_r - tr.ts.Gamma - self.kp * tr.e - self.kd * tr.edot)


def factory(spec: ControllerSpec):
    """The PD+feedforward nominal under the FTISMC layer, as one controller diagram."""
    nominal = PdFeedforward(spec.task_dim, spec.num_velocities)
    return build_controller(spec, nominal, make_layer("ftismc", spec), name="ftismc_pdff")


if __name__ == "__main__":
    from ftismc_drake.cli import main

    # The same run, output folder and figures as any `ftismc run`; extra options pass through.
    sys.exit(main(["run", "--controller", f"{__file__}:factory", *sys.argv[1:]]))
