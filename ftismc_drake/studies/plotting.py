"""The standard figures of a run, drawn from its logs (a `log.npz` or `SimulationResult.logs`)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ftismc_drake.runs.io import save_figure  # noqa: E402
from ftismc_drake.runs.log import RunLog  # noqa: E402

# Above this many samples a plotted line is drawn as its min/max envelope (`envelope`).
MAX_PLOTTED_POINTS = 4000


def envelope(t: np.ndarray, y: np.ndarray, points: int = MAX_PLOTTED_POINTS) -> tuple[np.ndarray, np.ndarray]:
    """(t, y) reduced to the minimum and the maximum of each of `points` // 2 consecutive blocks,
    in time order: the same picture at figure resolution (a block is narrower than a pixel), a
    tenth of the drawing time for a 30 000-sample run whose 1 kHz chattering fills the plot."""
    n = y.size
    if n <= points or points < 2:
        return t, y
    size = -(-n // (points // 2))  # samples per block, rounded up
    blocks = -(-n // size)  # every block but the last is full
    pad = blocks * size - n  # the last block is padded with its own last sample
    yp = np.concatenate([y, np.full(pad, y[-1])]).reshape(blocks, size)
    tp = np.concatenate([t, np.full(pad, t[-1])]).reshape(blocks, size)
    lo, hi = np.argmin(yp, axis=1), np.argmax(yp, axis=1)
    first = np.minimum(lo, hi)[:, None]
    second = np.maximum(lo, hi)[:, None]
    idx = np.hstack([first, second])  # each block's extremes in the order they occur
    rows = np.arange(blocks)[:, None]
    return tp[rows, idx].ravel(), yp[rows, idx].ravel()


def _line(ax, t, y, *args, log: bool = False, **kwargs):
    ax.semilogy(*envelope(t, y), *args, **kwargs) if log else ax.plot(*envelope(t, y), *args, **kwargs)


def tracking_figure(logs: RunLog, title: str = ""):
    """x, x_r and x_d per task axis (top row), and the tracking error |x - x_r| (bottom, log)."""
    t = logs["t"]
    d = logs["x"].shape[0]
    fig, axes = plt.subplots(2, d, figsize=(5.5 * d, 6.5), sharex=True, squeeze=False)
    for i in range(d):
        ax = axes[0, i]
        _line(ax, t, logs["x_d"][i], "k:", lw=1.2, label="desired $x_d$")
        _line(ax, t, logs["x_r"][i], "C1--", lw=1.2, label="reference $x_r$")
        _line(ax, t, logs["x"][i], "C0", lw=1.0, label="arm $x$")
        ax.set_ylabel(f"$x_{i + 1}$ [m]")
        ax.grid(alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)
        err = np.abs(logs["x"][i] - logs["x_r"][i])
        ax = axes[1, i]
        _line(ax, t, np.maximum(err, 1e-12), "C3", lw=0.8, log=True)
        ax.set_ylabel(f"$|x_{i + 1} - x_{{r,{i + 1}}}|$ [m]")
        ax.set_xlabel("time [s]")
        ax.grid(alpha=0.3, which="both")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return fig


def inputs_figure(logs: RunLog, title: str = ""):
    """The task force u per task axis (eq 5's input; u0 dashed when an ISMC layer logs it) and
    the joint torques tau the arm receives."""
    t = logs["t"]
    d, n = logs["u"].shape[0], logs["tau"].shape[0]
    fig, axes = plt.subplots(2, 1, figsize=(8, 6.5), sharex=True)
    for i in range(d):
        _line(axes[0], t, logs["u"][i], f"C{i}", lw=0.8, label=f"$u_{i + 1}$")
        if "u0" in logs:
            _line(axes[0], t, logs["u0"][i], f"C{i}--", lw=0.8, label=f"nominal $u_{{0,{i + 1}}}$")
    axes[0].set_ylabel("task force $u$ [N]")
    for j in range(n):
        _line(axes[1], t, logs["tau"][j], f"C{j}", lw=0.8, label=f"$\\tau_{j + 1}$")
    axes[1].set_ylabel("joint torque $\\tau$ [N m]")
    return _finish_stacked(fig, axes, title, ncol=2)


def human_figure(logs: RunLog, title: str = ""):
    """The human push f_e per task axis (eq 36) and the admittance's answer x_r - x_d (eq 10)."""
    t = logs["t"]
    fig, axes = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    for i in range(logs["f_e"].shape[0]):
        _line(axes[0], t, logs["f_e"][i], f"C{i}", lw=1.0, label=f"$f_{{e,{i + 1}}}$")
        _line(axes[1], t, logs["x_r"][i] - logs["x_d"][i], f"C{i}", lw=1.0,
              label=f"$x_{{r,{i + 1}}} - x_{{d,{i + 1}}}$")
    axes[0].set_ylabel("human force $f_e$ [N]")
    axes[1].set_ylabel("admittance offset [m]")
    return _finish_stacked(fig, axes, title)


def _finish_stacked(fig, axes, title: str, ncol: int = 1):
    """Time axis, grid and legends for figures of panels stacked over one time axis."""
    axes[-1].set_xlabel("time [s]")
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(loc="upper right", fontsize=8, ncol=ncol)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return fig


def sliding_figure(logs: RunLog, title: str = ""):
    """|sigma_i|, the integral sliding variable per task axis (eq 14 / eq 25), on a log scale."""
    t = logs["t"]
    fig, ax = plt.subplots(figsize=(8, 3.8))
    for i in range(logs["sigma"].shape[0]):
        _line(ax, t, np.maximum(np.abs(logs["sigma"][i]), 1e-12), f"C{i}", lw=0.8, log=True,
              label=f"$|\\sigma_{i + 1}|$")
    ax.set_ylabel("sliding variable $|\\sigma|$ [m/s]")
    ax.set_xlabel("time [s]")
    ax.grid(alpha=0.3, which="both")
    ax.legend(loc="upper right", fontsize=8)
    if title:
        ax.set_title(title)
    fig.tight_layout()
    return fig


def _ratio_panel(ax, t, values, limit, label: str, unit: str) -> bool:
    """values_j / limit_j per joint with a finite limit, against the +-1 lines; False if none has one."""
    drawn = False
    for j, lim in enumerate(limit):
        if lim is None or not np.isfinite(lim):
            continue
        _line(ax, t, values[j] / lim, f"C{j}", lw=0.8, label=f"${label}_{{{j + 1}}}$ / {lim:g} {unit}")
        drawn = True
    for bound in (-1.0, 1.0):
        ax.axhline(bound, color="k", ls="--", lw=1.0)
    return drawn


def limits_figure(logs: RunLog, torque_limit, velocity_limit, title: str = ""):
    """Each joint's commanded torque (before the actuators clip it) and rate as a fraction of its
    limit; the dashed lines at +-1 are the limits (None entries: no limit on that joint)."""
    t = logs["t"]
    panels = [(logs.get("tau_cmd", logs["tau"]), torque_limit, "\\tau", "N m", "commanded torque / limit"),
              (logs["v"], velocity_limit, "v", "rad/s", "joint rate / limit")]
    panels = [p for p in panels if p[1] is not None]
    fig, axes = plt.subplots(len(panels), 1, figsize=(8, 3.4 * len(panels)), sharex=True, squeeze=False)
    axes = axes[:, 0]
    for ax, (values, limit, label, unit, ylabel) in zip(axes, panels):
        _ratio_panel(ax, t, values, limit, label, unit)
        ax.set_ylabel(ylabel)
    return _finish_stacked(fig, axes, title, ncol=2)


def save_run_figures(logs: RunLog, out_dir: str | Path, title: str = "",
                     summary: dict | None = None) -> list[Path]:
    """Writes the standard figures of a run into out_dir: tracking.png, inputs.png,
    human_force.png, (for controllers with an ISMC layer) sliding.png and, when the run's
    `summary` gives joint limits, limits.png; returns their paths."""
    out_dir = Path(out_dir)
    figures = {"tracking": tracking_figure, "inputs": inputs_figure, "human_force": human_figure}
    if "sigma" in logs:
        figures["sliding"] = sliding_figure
    torque, velocity = (summary or {}).get("torque_limit"), (summary or {}).get("velocity_limit")
    if torque is not None or velocity is not None:
        figures["limits"] = lambda logs, title: limits_figure(logs, torque, velocity, title)
    return [save_figure(out_dir / f"{name}.png", draw(logs, title)) for name, draw in figures.items()]
