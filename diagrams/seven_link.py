"""The 7-joint spatial arm (scenarios/seven_link.yaml): a 3-D task, redundant by four, with the
same admittance loop and controller systems as the paper's two-link study.

    python diagrams/seven_link.py          # rewrites seven_link.svg and _controller.svg

Swap the controller in the one marked line (a CONTROLLER_NAMES name or a ControllerFactory).
"""

from ftismc_drake.builder import build_diagram
from ftismc_drake.scenario import load_scenario

SCENARIO = "seven_link.yaml"
CONTROLLER = "ftismc_bsp"  # <- the one line that swaps the controller


def build():
    return build_diagram(load_scenario(SCENARIO), CONTROLLER)


if __name__ == "__main__":
    from common import write_svgs

    write_svgs(build(), __file__)
