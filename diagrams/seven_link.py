"""Seven joints in 3-D (scenarios/seven_link.yaml): the flange tracks a circle in a tilted
plane, four joints are redundant, and every system of the loop is the one the two-link study
uses. `python diagrams/seven_link.py` writes seven_link.svg and seven_link_controller.svg.
"""

from ftismc_drake.station.diagram import build_diagram
from ftismc_drake.station.scenario import load_scenario

from common import write_svgs

SCENARIO = "seven_link.yaml"
CONTROLLER = "ftismc_bsp"  # <- the one line that swaps the controller

built = build_diagram(load_scenario(SCENARIO), CONTROLLER)  # built.diagram is the whole loop

if __name__ == "__main__":
    write_svgs(built, __file__)
