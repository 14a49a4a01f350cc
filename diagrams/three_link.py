"""Three links in the paper's vertical plane (scenarios/three_link.yaml). The task [x, z] is the
paper's, so one joint is redundant and the null-space posture term holds it.

Run `python diagrams/three_link.py` for three_link.svg and three_link_controller.svg; the
marked line picks the controller.
"""

from ftismc_drake.station.diagram import build_diagram
from ftismc_drake.station.scenario import load_scenario

from common import write_svgs

SCENARIO = "three_link.yaml"
CONTROLLER = "ftismc_bsp"  # <- the one line that swaps the controller

built = build_diagram(load_scenario(SCENARIO), CONTROLLER)  # built.diagram is the whole loop

if __name__ == "__main__":
    write_svgs(built, __file__)
