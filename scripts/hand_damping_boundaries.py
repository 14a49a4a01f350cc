"""The coupled model's stiffness boundary (N/m) for each admittance and lower bound of the hand's damping.

    python scripts/hand_damping_boundaries.py

Exact tracking, one 1 ms sample, k_k = 100 N/m, the force read through the F/T sensor's lag
(30 Hz at 1 kHz: 6.32 ms) or the momentum observer's (1/K_O = 20 ms); the smallest K_hat on a
geometric grid of 4000 points from 10 to 1e6 N/m at which `coupled_loop_unstable` says unstable
(docs/stability.md, eighth session).
"""

import numpy as np

from ftismc_drake.systems.stabilizers.lag_damping import coupled_loop_unstable, sensor_lag

HAND_DAMPING = (0.0, 2.0, 5.0, 10.0, 20.0)
ADMITTANCE = ((20.0, 20.0), (20.0, 80.0), (5.0, 20.0))


def boundary(mass: float, damping: float, lag: float, hand_damping: float, period: float = 1e-3) -> float:
    for k in np.geomspace(10.0, 1e6, 4000):
        if coupled_loop_unstable(float(k), mass, damping, 100.0, lag, period, hand_damping=hand_damping):
            return float(k)
    return float("inf")


def main() -> None:
    print("| read through | (k_m, k_b) | " + " | ".join(f"B_lo {b:g}" for b in HAND_DAMPING) + " |")
    print("| --- | --- | " + " | ".join("---" for _ in HAND_DAMPING) + " |")
    for name, lag in (("sensor (6.32 ms)", sensor_lag(30.0, 1000.0)), ("observer (20 ms)", 1.0 / 50.0)):
        for m, b in ADMITTANCE:
            cells = " | ".join(f"{boundary(m, b, lag, bh):.0f}" for bh in HAND_DAMPING)
            print(f"| {name} | ({m:g}, {b:g}) | {cells} |")


if __name__ == "__main__":
    main()
