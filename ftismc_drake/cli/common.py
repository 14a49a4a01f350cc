"""Arguments and steps shared by the subcommands."""

from __future__ import annotations

import argparse
from pathlib import Path

from ftismc_drake.runs.robot import LinkConfig
from ftismc_drake.station.hardware import COMMAND_CHANNEL, STATUS_CHANNEL
from ftismc_drake.station.scenario import SCENARIOS_DIR, Scenario, load_scenario
from ftismc_drake.systems.controllers import CONTROLLER_NAMES, LAYERS, NOMINALS, check_name
from ftismc_drake.util.validation import ConfigError

SCENARIO_HELP = "scenario YAML (default: the paper's, ftismc_drake/scenarios/paper.yaml)"


def add_scenario_arguments(parser: argparse.ArgumentParser, *, mode: bool = True,
                           scenario_help: str = SCENARIO_HELP) -> None:
    """--scenario and --set (and --mode unless `mode` is False)."""
    parser.add_argument("--scenario", default=None, help=scenario_help)
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="YAML",
                        help="YAML overriding scenario fields, e.g. --set 'control: {mode: continuous}'")
    if mode:
        parser.add_argument("--mode", choices=("continuous", "discrete"), default=None,
                            help="controller execution mode (overrides the scenario)")


def controllers_help() -> str:
    return (f"controller name: a nominal law ({', '.join(NOMINALS)}) or <layer>_<nominal> with layer "
            f"{', '.join(LAYERS)}; one of: {', '.join(CONTROLLER_NAMES)}; or your own factory as "
            "module.path:factory (a module on PYTHONPATH) or path/to/file.py:factory "
            "(diagrams/custom_nominal.py)")


def controller_list(text: str, option: str, allow_empty: bool = False) -> list[str]:
    """The registered controllers of a comma-separated option, or a ConfigError naming `option`."""
    names = [check_name(n.strip(), option) for n in text.split(",") if n.strip()]
    if not names and not allow_empty:
        raise ConfigError(option, "names no controller")
    return names


def positive_workers(workers: int | None) -> int | None:
    """--workers, checked: None (one per core) or >= 1."""
    if workers is not None and workers < 1:
        raise ConfigError("--workers", f"must be >= 1, got {workers}")
    return workers


def duration_help(what: str) -> str:
    """The --duration help: its default is the scenario's, shown for the default scenario."""
    return f"{what}, s (default: the scenario's duration, {load_scenario().duration:g} s for paper.yaml)"


def scenario_from_args(args: argparse.Namespace) -> Scenario:
    """The scenario of the command line, validated."""
    overrides = list(args.overrides)
    if getattr(args, "mode", None):
        overrides.append(f"control: {{mode: {args.mode}}}")
    return load_scenario(args.scenario, overrides, duration=getattr(args, "duration", None))


# What --out names, per subcommand: a folder of outputs or one file. `add_out_argument` records
# it, and `cli.main` checks it before any simulation (`check_out`).
OUT_KINDS = ("folder", "file")


def add_out_argument(parser: argparse.ArgumentParser, kind: str, help: str, **kwargs) -> None:
    """--out for a subcommand that writes a `kind` ("folder" or "file"); checked by `check_out`
    before the subcommand runs, so a wrong kind costs one line, not a simulation."""
    if kind not in OUT_KINDS:
        raise ValueError(f"add_out_argument: kind must be one of {OUT_KINDS}, got {kind!r}")
    parser.add_argument("--out", metavar="DIR" if kind == "folder" else "FILE", help=help, **kwargs)
    parser.set_defaults(_out_kind=kind)


def check_out(args: argparse.Namespace) -> None:
    """A ConfigError naming --out when the path cannot become what the subcommand writes there:
    an existing file (or a file on its path) where a folder goes, an existing folder where a file
    goes."""
    kind, out = getattr(args, "_out_kind", None), getattr(args, "out", None)
    if kind is None or out is None:
        return
    path = Path(out)
    if kind == "folder" and path.exists() and not path.is_dir():
        raise ConfigError("--out", f"{path} is an existing file; --out names a folder of outputs "
                                   "(give a new or existing folder)")
    if kind == "file" and path.is_dir():
        raise ConfigError("--out", f"{path} is an existing folder; --out names a file (e.g. {path / 'out'})")
    blocker = next((p for p in path.parents if p.exists() and not p.is_dir()), None)
    if blocker is not None:
        raise ConfigError("--out", f"{blocker} on the path of {path} is a file, not a folder")


ROBOT_SCENARIO = str(SCENARIOS_DIR / "panda_robot.yaml")
# A robot reports its own external-torque estimate, never the person's true force; and
# drake-franka-driver applies the answer to a status from the next tick (arm.command_delay).
ROBOT_SENSING = "sensing: {force: robot_estimate}"
ROBOT_LINK = "arm: {command_delay: 1}"


def add_link_arguments(parser: argparse.ArgumentParser, first_timeout: float, timeout_help: str) -> None:
    """--scenario, --set and the LCM link's options, shared with `sim-robot`."""
    add_scenario_arguments(parser, mode=False, scenario_help=(
        "scenario YAML (default: ftismc_drake/scenarios/panda_robot.yaml, the Panda with the robot link's gains); sensing.force is robot_estimate "
        "unless --set chooses observer, and arm.command_delay 1 (drake-franka-driver's) unless --set gives 0"))
    parser.add_argument("--lcm-url", default="", help="LCM URL (default: LCM's, udpm://239.255.76.67:7667?ttl=0)")
    parser.add_argument("--status-channel", default=STATUS_CHANNEL, help=f"default {STATUS_CHANNEL}, as drake-franka-driver")
    parser.add_argument("--command-channel", default=COMMAND_CHANNEL, help=f"default {COMMAND_CHANNEL}, as drake-franka-driver")
    parser.add_argument("--duration", type=float, default=None, help="robot time, s (default: the scenario's duration)")
    parser.add_argument("--first-timeout", type=float, default=first_timeout,
                        help=f"seconds to wait for the other end's first message (default {first_timeout:g})")
    parser.add_argument("--timeout", type=float, default=0.1, help=timeout_help)
    parser.add_argument("--command-timeout", type=float, default=0.1,
                        help="serve: stop rather than send a command more than this many seconds after its status "
                             "(default 0.1, drake-franka-driver's --expire_sec)")
    parser.add_argument("--spin", action="store_true",
                        help="serve: poll for statuses without sleeping (a core of its own, e.g. under taskset: "
                             "no wake-up per cycle; docs/robot.md)")


def link_from_args(args: argparse.Namespace) -> LinkConfig:
    return LinkConfig(args.lcm_url, args.status_channel, args.command_channel, args.first_timeout, args.timeout,
                      args.command_timeout, args.spin)


def robot_scenario(args: argparse.Namespace):
    return load_scenario(args.scenario or ROBOT_SCENARIO, [ROBOT_SENSING, ROBOT_LINK, *args.overrides], duration=args.duration)
