"""The paper's closed loop (Section 4): two-link arm, eq 10 admittance, eq 35 disturbance, eq 36
push, and the proposed FTISMC+BSP controller.

    python diagrams/paper_two_link.py      # rewrites paper_two_link.svg and _controller.svg

Swap the controller in the one marked line: any name in ftismc_drake.systems.controllers.CONTROLLER_NAMES
(e.g. "pid", "ismc_ctc", "ftismc_singular_bsp"), or your own ControllerFactory (see
custom_nominal.py and docs/architecture.md, "Controller contract"). The rest of the loop does not change.
"""

from ftismc_drake.station.diagram import build_diagram
from ftismc_drake.station.scenario import load_scenario

from common import write_svgs

SCENARIO = "paper.yaml"
CONTROLLER = "ftismc_bsp"  # <- the one line that swaps the controller

built = build_diagram(load_scenario(SCENARIO), CONTROLLER)  # built.diagram is the whole loop

if __name__ == "__main__":
    write_svgs(built, __file__)
