"""Where a map cell's port energy goes over a long run: the certificate's integral against the
energy over the position's increments, the hand's damping, and the port velocity's fast part.

    python scripts/chatter_drain.py RUN_FOLDER --scenario paper.yaml --controller ismc_bsp \
        --k-h 300 --mass 20 --damping 20 --sensing truth --stabilizer none --duration 10

RUN_FOLDER is an `ftismc stability` store folder (DIR/runs/<cell>/, its log.npz) of that cell;
the cell's scenario is rebuilt to get the arm's Jacobian. Prints, at a few times: E(t) as the
certificate integrates it (trapezoid of f_true . J(q) v), E(t) over the position's increments,
the energy the hand's damping B_h has taken (int B_h |J v|^2), and the RMS of J v less its 21 ms
moving average over the last 0.5 s (docs/stability.md, eighth session).
"""

import argparse
from pathlib import Path

import numpy as np

from ftismc_drake.runs.certificate import absorbed_energy
from ftismc_drake.runs.metrics import fast_part
from ftismc_drake.runs.simulate import task_velocity
from ftismc_drake.station.diagram import build_diagram
from ftismc_drake.station.scenario import load_scenario
from ftismc_drake.studies.stability import Cell, StudySpec, cell_scenario


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folder", type=Path)
    parser.add_argument("--scenario", default="paper.yaml")
    parser.add_argument("--controller", default="ismc_bsp")
    parser.add_argument("--k-h", type=float, default=300.0)
    parser.add_argument("--mass", type=float, default=20.0)
    parser.add_argument("--damping", type=float, default=20.0)
    parser.add_argument("--sensing", default="truth")
    parser.add_argument("--stabilizer", default="none")
    parser.add_argument("--duration", type=float, default=10.0)
    parser.add_argument("--human-damping", type=float, default=10.0)
    a = parser.parse_args()
    cell = Cell(a.controller, a.k_h, a.mass, a.damping, a.sensing, a.stabilizer)
    scenario = cell_scenario(load_scenario(a.scenario), cell, StudySpec(duration=a.duration, human_damping=a.human_damping))
    built = build_diagram(scenario, a.controller)
    with np.load(a.folder / "log.npz") as log:
        logs = {k: log[k] for k in ("t", "q", "v", "x", "f_e")}
    t, x, f = logs["t"], logs["x"], logs["f_e"]
    xdot = task_velocity(built, logs)
    certified = absorbed_energy(t, f, xdot)
    by_position = np.concatenate([[0.0], np.cumsum(np.sum(0.5 * (f[:, 1:] + f[:, :-1]) * np.diff(x, axis=1), axis=0))])
    damper = np.concatenate([[0.0], np.cumsum(np.diff(t) * a.human_damping * np.sum(xdot[:, 1:] ** 2, axis=0))])
    fast = fast_part(xdot, 21)
    print("| t (s) | E, certificate (J) | E, position increments (J) | hand's damping (J) | fast J v RMS (m/s) |")
    print("| --- | --- | --- | --- | --- |")
    for time in (1.0, 1.5, 2.0, 3.0, 5.0, 7.0, t[-1]):
        k = int(np.searchsorted(t, time - 1e-9))
        k = min(k, t.size - 1)
        lo = int(np.searchsorted(t, t[k] - 0.5))
        rms = float(np.sqrt(np.mean(np.sum(fast[:, lo: k + 1] ** 2, axis=0))))
        print(f"| {t[k]:.2f} | {certified[k]:.4f} | {by_position[k]:.4f} | {damper[k]:.4f} | {rms:.4f} |")


if __name__ == "__main__":
    main()
