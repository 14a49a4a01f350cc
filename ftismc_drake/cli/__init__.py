"""The `ftismc` command line: one subcommand per module in this package.

Exit status: 0 done; 1 a simulation failed or a joint-limit reflex stopped it (its partial
log.npz and a summary.json with "status": "failed" or "reflex" are written); 2 bad input (one
line on stderr naming the field; --debug shows the traceback); 130 interrupted (`ftismc run`
keeps the logs up to the interrupt and a summary.json with "status": "interrupted").
"""

from __future__ import annotations

import argparse
import importlib
import sys
import traceback

from ftismc_drake.cli.common import check_out
from ftismc_drake.util.formatting import first_line
from ftismc_drake.util.validation import ConfigError

# Each module defines add_arguments(parser) and main(args) -> int.
COMMANDS = {
    "run": "run one controller on a scenario; writes log.npz, summary.json and its figures",
    "reproduce": "rerun the paper's Table 1 study and its figures",
    "ensemble": "Table 1 as an ensemble of runs from perturbations far below physical meaning (q0 or the "
                "sampling phase): median, spread and a test per ranking claim",
    "bench": "benchmark every controller against Drake's C++ InverseDynamicsController; the default "
             "takes about 15 minutes (docs/performance.md), --duration, --repeats, --controllers and "
             "--modes make it shorter",
    "sweep": "run a grid or random sweep over scenario fields",
    "plot": "redraw the standard figures from a saved log.npz",
    "work-precision": "the work-precision diagram of the closed loop: derivative evaluations and CPU "
                      "seconds against error for Drake's integrators (docs/performance.md)",
    "live": "a real-time run in Meshcat with sliders for the human force",
    "tune": "propose rho and v0 for a scenario on any arm (measured max|Psi|) and check them against "
            "the arm's joint limits; writes a YAML snippet to paste",
    "serve": "run a controller against a Panda over LCM (drake-franka-driver's protocol, or `ftismc sim-robot`), "
             "one command per status (docs/robot.md)",
    "sim-robot": "a simulated Panda over LCM: publishes lcmt_panda_status at 1 kHz in real time and applies the "
                 "lcmt_panda_command it receives, in place of drake-franka-driver (docs/robot.md)",
    "limits": "the controllers of one or more scenarios against the arm's joint limits (torque, rate, "
              "velocity, position), per switching kind; resumable (docs/arms.md)",
    "mismatch": "tracking error against model mismatch (payload, mass, length, friction) on a scenario; "
                "resumable (docs/arms.md)",
    "sensing": "every controller with each force-sensing mode (truth, sensor, observer): tracking and "
               "compliance error; resumable (docs/sensing.md)",
    "reaching": "the fixed-time claims where sigma is off zero: a reaching phase from random starts and "
                "torque pulses beyond rho, against the theorems' bounds; resumable (docs/reproduction.md)",
    "stability": "the coupled-stability map of a scenario (human stiffness x admittance x sensing x "
                 "stabilizer), resumable, with each run's certificate",
}


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="ftismc", description=__doc__)
    parser.add_argument("--debug", action="store_true", help="show full tracebacks on errors")
    sub = parser.add_subparsers(dest="command", required=True)
    for name, help_text in COMMANDS.items():
        try:
            module = importlib.import_module(f"ftismc_drake.cli.{name.replace('-', '_')}")
        except ModuleNotFoundError as err:
            if err.name != f"ftismc_drake.cli.{name.replace('-', '_')}":
                raise
            continue
        p = sub.add_parser(name, help=help_text, description=help_text)
        p.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                       help="show full tracebacks on errors")
        module.add_arguments(p)
        p.set_defaults(_main=module.main)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        check_out(args)
        return int(args._main(args) or 0)
    except (ConfigError, FileNotFoundError, ValueError, RuntimeError) as err:
        if getattr(args, "debug", False):
            traceback.print_exc()
        print(f"ftismc: error: {first_line(err)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("ftismc: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
