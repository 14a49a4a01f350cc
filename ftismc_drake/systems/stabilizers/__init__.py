"""Stabilizers of the coupled human-admittance loop (docs/stability.md), one file each:
`passivity.py` (time-domain passivity observer and controller), `instability_index.py` (the
frequency-domain index of Dimeas and Aspragathos 2016), `variable_admittance.py` (eq 10 with
adapted damping and mass, optionally paid from an energy tank: Ferraguti et al. 2019) and
`anti_windup.py` (the ISMC integral held while the actuators clip), `lag_damping.py` (the
damping a lagging force read needs against the coupled stiffness estimated online)."""

STABILIZERS = ("none", "passivity", "energy_tank", "adaptive", "lag_damping")
