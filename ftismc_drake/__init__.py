"""ftismc-drake: Drake systems for fixed-time integral sliding-mode admittance control.

Start with `builder.simulate(load_scenario(), "ftismc_bsp")`, or the `ftismc` command line.
"""

__version__ = "0.1.0"
