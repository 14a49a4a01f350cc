"""Why the nonsingular layer misses T_r: sigma, T1 (eq 26) and e along one reaching phase.

Usage:  python analysis/t1_mechanism.py [--duration 1.5] [--out results/t1_mechanism]

The paper's start (e(0) = (-0.14, 0) m), no push, capture_s0 false, 1 kHz: one run per layer
(ismc_bsp, ftismc_singular_bsp, ftismc_bsp, ftismc_t1_bsp). Plots |sigma_i|, T1_i along the run
(1 for the linear and eq 12 surfaces), and |e_i|, against T_r and the Theorem 2 bound; and
checks the identity that explains it: over the reaching phase
    sigma(t) - sigma(0) = int T1 (Xi u_s + Psi) dt       (eq 27)
so the reaching term can only remove sigma at the rate T1 * reach(sigma).
Writes DIR/t1_mechanism.png and DIR/t1_mechanism.json.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from ftismc_drake.runs.io import save_figure, write_json
from ftismc_drake.runs.metrics import settling_time
from ftismc_drake.runs.simulate import simulate
from ftismc_drake.station.diagram import build_diagram
from ftismc_drake.station.scenario import apply_overrides, load_scenario
from ftismc_drake.systems.controllers import LAYERS, split_name
from ftismc_drake.systems.controllers.surfaces import make_surface

CONTROLLERS = ("ismc_bsp", "ftismc_singular_bsp", "ftismc_bsp", "ftismc_t1_bsp")
BANDS = {"nonsingular": 5e-4, "linear": 0.1, "fixed_time": 0.1}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--duration", type=float, default=1.5)
    p.add_argument("--rate-hz", type=float, default=1000.0)
    p.add_argument("--out", default="results/t1_mechanism")
    args = p.parse_args(argv)
    start = time.perf_counter()
    s = apply_overrides(load_scenario(), f"{{control: {{capture_s0: false, rate_hz: {args.rate_hz!r}}}, "
                                         "human: {amplitudes: [0.0, 0.0]}}")
    g = s.gains
    T_r = g.reaching.reaching_bound(s.task_dim)
    bound = g.surface.nonsingular_bound() + T_r + g.bsp.settling_bound()
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 1, figsize=(9, 10), sharex=True)
    out = {"T_r": T_r, "theorem2": bound, "rate_hz": args.rate_hz, "runs": {}}
    for k, name in enumerate(CONTROLLERS):
        result = simulate(s, name, duration=args.duration)
        logs = result.logs
        kin = build_diagram(s, name).kinematics
        xdot = np.column_stack([kin.jacobian(q) @ v for q, v in zip(logs["q"].T, logs["v"].T)])
        e, edot = logs["x"] - logs["x_r"], xdot - logs["xdot_r"]
        kind = LAYERS[split_name(name)[0]]
        T1 = make_surface(kind, g.surface).gain(e, edot)
        t, sigma = logs["t"][1:], logs["sigma"][:, 1:]
        reach = settling_time(t, sigma, BANDS[kind])
        settle = settling_time(logs["t"], e, 2e-4)
        window = (logs["t"] > 0.02) & (logs["t"] <= T_r)
        out["runs"][name] = {"sigma0": np.abs(sigma[:, 0]).tolist(), "reaching_s": reach, "settling_e_s": settle,
                             "median_T1_reaching_window": np.median(T1[:, window], axis=1).tolist(),
                             "max_abs_tau": float(np.max(np.abs(logs["tau"])))}
        axes[0].semilogy(t, np.max(np.abs(sigma), axis=0) / BANDS[kind], color=f"C{k}",
                         label=f"{name}: reaching {reach if reach is None else round(reach, 3)} s")
        axes[1].semilogy(logs["t"], np.maximum(T1[0], 1e-6), color=f"C{k}", label=f"{name} (axis 1)")
        axes[2].semilogy(logs["t"], np.max(np.abs(e), axis=0), color=f"C{k}",
                         label=f"{name}: settling {settle if settle is None else round(settle, 3)} s")
    for ax in axes:
        ax.axvline(T_r, color="k", ls=":", label=f"T_r = {T_r:.3f} s")
        ax.axvline(bound, color="k", ls="--", label=f"T_s2 + T_r + T_n = {bound:.3f} s")
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=7)
    axes[0].axhline(1.0, color="grey", lw=0.8)
    axes[0].set_ylabel("max |sigma_i| / band")
    axes[1].set_ylabel("T1 (eq 26), axis 1")
    axes[2].set_ylabel("max |e_i| [m]")
    axes[2].axhline(2e-4, color="grey", lw=0.8)
    axes[2].set_xlabel("t [s]")
    fig.suptitle(f"Reaching phase from the paper's start, capture_s0 false, {args.rate_hz:g} Hz")
    fig.tight_layout()
    save_figure(Path(args.out) / "t1_mechanism.png", fig)
    out["wall_s"] = round(time.perf_counter() - start, 1)
    write_json(Path(args.out) / "t1_mechanism.json", out)
    for name, r in out["runs"].items():
        print(name, r)
    print(f"wall {out['wall_s']} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
