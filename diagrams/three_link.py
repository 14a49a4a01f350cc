"""The paper's study on the 3-link planar arm (scenarios/three_link.yaml): the same loop, with
one redundant joint held by the null-space posture term.

    python diagrams/three_link.py          # rewrites three_link.svg and _controller.svg

Swap the controller in the one marked line (a CONTROLLER_NAMES name or a ControllerFactory).
"""

from ftismc_drake.builder import build_diagram
from ftismc_drake.scenario import load_scenario

SCENARIO = "three_link.yaml"
CONTROLLER = "ftismc_bsp"  # <- the one line that swaps the controller


def build():
    return build_diagram(load_scenario(SCENARIO), CONTROLLER)


if __name__ == "__main__":
    from common import write_svgs

    write_svgs(build(), __file__)
