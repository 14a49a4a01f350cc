"""The standard figures of a run, drawn from its logs (a `log.npz` or `SimulationResult.logs`)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .io import save_figure  # noqa: E402


def tracking_figure(logs: dict[str, np.ndarray], title: str = ""):
    """x, x_r and x_d per task axis (top row), and the tracking error |x - x_r| (bottom, log)."""
    t = logs["t"]
    d = logs["x"].shape[0]
    fig, axes = plt.subplots(2, d, figsize=(5.5 * d, 6.5), sharex=True, squeeze=False)
    for i in range(d):
        ax = axes[0, i]
        ax.plot(t, logs["x_d"][i], "k:", lw=1.2, label="desired $x_d$")
        ax.plot(t, logs["x_r"][i], "C1--", lw=1.2, label="reference $x_r$")
        ax.plot(t, logs["x"][i], "C0", lw=1.0, label="arm $x$")
        ax.set_ylabel(f"$x_{i + 1}$ [m]")
        ax.grid(alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)
        err = np.abs(logs["x"][i] - logs["x_r"][i])
        ax = axes[1, i]
        ax.semilogy(t, np.maximum(err, 1e-12), "C3", lw=0.8)
        ax.set_ylabel(f"$|x_{i + 1} - x_{{r,{i + 1}}}|$ [m]")
        ax.set_xlabel("time [s]")
        ax.grid(alpha=0.3, which="both")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return fig


def save_run_figures(logs: dict[str, np.ndarray], out_dir: str | Path, title: str = "") -> list[Path]:
    """Writes tracking.png into out_dir; returns the paths written."""
    return [save_figure(Path(out_dir) / "tracking.png", tracking_figure(logs, title))]
