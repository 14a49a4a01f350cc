"""What `ftismc <command> --help` tells a new user before they run anything."""

import re

import pytest

from ftismc_drake.cli import main
from ftismc_drake.station.scenario import load_scenario
from ftismc_drake.systems.controllers import CONTROLLER_NAMES


def help_text(capsys, *command: str) -> str:
    with pytest.raises(SystemExit) as stop:
        main([*command, "--help"])
    assert stop.value.code == 0
    return " ".join(capsys.readouterr().out.split())  # argparse wraps lines wherever it likes


def test_run_help_lists_every_controller_and_the_default_duration(capsys):
    text = help_text(capsys, "run")
    words = set(re.findall(r"\w+", text))
    missing = [name for name in CONTROLLER_NAMES if name not in words]
    assert not missing, f"`ftismc run --help` does not list {missing}"
    assert f"{load_scenario().duration:g} s for paper.yaml" in text
    assert "module.path:factory" in text  # a user's own controller


def test_bench_help_says_how_long_the_default_takes(capsys):
    text = help_text(capsys, "bench")
    assert "about 15 minutes" in text
    assert f"{load_scenario().duration:g} s for paper.yaml" in text
