"""The controllers of a scenario against its arm's joint limits, per switching kind
(`ftismc limits`, docs/arms.md "Limits").

For each scenario (e.g. panda.yaml, ur5.yaml: discrete 1 kHz, the actuators clip at the model's
torque limits, safety.torque_limit_action "saturate"):
  - every controller of `controllers` (default Table 1's six) with the scenario's switching kind;
  - every controller of `switched` (default ismc_bsp and ftismc_bsp) with each other kind of
    `kinds` (default sign, saturation and super_twisting).
Per run, one row: the RMSE of |x - x_r| after metrics.rmse_after, the worst peak_torque_ratio
(max |commanded tau_i| / limit_i, before clipping) and its joint, the largest saturated fraction,
the worst peak_velocity_ratio, the torque-rate limiter's worst peak_torque_rate_ratio and largest
rate_limited_fraction, the smallest joint position margin, max |Psi| against rho, the run's wall
and CPU time and its status ("reflex" when a joint rate or position went beyond its limit and
stopped it). A limit the arm does not have leaves its cells empty.

`chatter_lines`: for the sign runs, what the arm received against what the controller asked from
2 s (or a short run's second sample) to the end: the largest change of a joint's commanded and
applied torque from one sample to the next (N m), and the switching amplitude of each (half the
peak-to-peak of the torque about its centred 21-sample moving mean, N m, worst joint).

The rules for rho and v0 on a new arm are `ftismc tune`'s (studies/tune.py). Every run is a run of
the store (runs/store.py) in OUT/runs/<scenario>/<kind>/<controller>/, so a rerun simulates only
what is missing.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from ftismc_drake.runs import store
from ftismc_drake.runs.io import atomic_write_text
from ftismc_drake.runs.log import RunLog
from ftismc_drake.station.scenario import Scenario, apply_overrides, dump_scenario
from ftismc_drake.systems.controllers import TABLE1_CONTROLLERS, split_name
from ftismc_drake.systems.switching import SWITCHING_KINDS
from ftismc_drake.util.formatting import csv_text
from ftismc_drake.util.validation import ConfigError

SWITCHED = ("ismc_bsp", "ftismc_bsp")
COLUMNS = ("arm", "controller", "switching", "rmse_after_1s", "worst_peak_torque_ratio", "worst_joint",
           "peak_torque_ratio", "max_saturated_fraction", "worst_peak_velocity_ratio", "torque_rate_limit",
           "worst_peak_torque_rate_ratio", "rate_worst_joint", "max_rate_limited_fraction", "min_position_margin",
           "max_abs_psi", "rho", "wall_s", "cpu_s", "status")


def rate_override(rate: str | None) -> str | None:
    """The arm.torque_rate_limit override of `--rate-limit` (None: each scenario's own; "none":
    no limiter; else N m/s on every joint). ConfigError for anything else."""
    if rate is None:
        return None
    if rate == "none":
        return "arm: {torque_rate_limit: []}"
    try:
        value = float(rate)
    except ValueError:
        raise ConfigError("--rate-limit", f"must be a number of N m/s or 'none', got {rate!r}") from None
    if not (np.isfinite(value) and value > 0):
        raise ConfigError("--rate-limit", f"must be > 0 N m/s (or 'none'), got {rate!r}")
    return f"arm: {{torque_rate_limit: [{value!r}]}}"


@dataclass(frozen=True)
class Case:
    """One run of the table: the scenario's name, the switching kind, the controller, the
    scenario as YAML text."""

    arm: str
    kind: str
    controller: str
    text: str


def cases(scenarios: Sequence[Scenario], controllers: Sequence[str] = TABLE1_CONTROLLERS,
          switched: Sequence[str] = SWITCHED, kinds: Sequence[str] = SWITCHING_KINDS) -> list[Case]:
    """Every run of the table (module docstring), scenario by scenario."""
    out = []
    for s in scenarios:
        shipped = s.gains.switching.kind
        out += [Case(s.name, shipped, name, dump_scenario(s)) for name in controllers]
        for kind in kinds:
            if kind == shipped:
                continue
            other = apply_overrides(s, f"gains: {{switching: {{kind: {kind}}}}}", source=f"switching {kind}")
            out += [Case(s.name, kind, name, dump_scenario(other)) for name in switched]
    return out


def runs_of(todo: Sequence[Case], runs: Path) -> list[store.Run]:
    return [store.Run(c.text, c.controller, Path(runs) / c.arm / c.kind / c.controller) for c in todo]


def run_cases(todo: Sequence[Case], runs: Path, workers: int | None = None, force: bool = False,
              say: Callable[[str], None] = lambda _line: None) -> list[dict]:
    """The summaries of `todo`'s runs, in order, from the run store (simulated where not saved)."""
    asked = runs_of(todo, runs)
    where = {run.key: f"{c.arm} {c.controller} ({c.kind})" for run, c in zip(asked, todo)}
    saved = store.run_all(asked, workers=workers, force=force, say=say, label=lambda run: where[run.key])
    return [s.summary for s in saved]


def _worst(values) -> float | None:
    finite = [v for v in (values or []) if v is not None]
    return max(finite) if finite else None


def row(case: Case, s: dict) -> dict:
    """The table's row of one run from its summary."""
    ratio = s.get("peak_torque_ratio") or []
    known = [-1.0 if r is None else r for r in ratio]
    worst = int(np.argmax(known)) if known and max(known) >= 0 else None
    rates = s.get("peak_torque_rate_ratio")
    margins = [m for m in s.get("min_position_margin", []) if m is not None]
    after = [np.nan if v is None else v for v in s["rmse_after_1s"]]
    switched = split_name(case.controller)[0] is not None  # a layer: its switching kind applies
    return {
        "arm": case.arm, "controller": case.controller, "switching": case.kind if switched else "-",
        "rmse_after_1s": float(np.sqrt(np.sum(np.square(after)))),
        "worst_peak_torque_ratio": None if worst is None else ratio[worst],
        "worst_joint": None if worst is None else worst + 1,
        "peak_torque_ratio": " ".join("-" if r is None else f"{r:.3f}" for r in ratio),
        "max_saturated_fraction": _worst(s.get("saturated_fraction")),
        "worst_peak_velocity_ratio": _worst(s.get("peak_velocity_ratio")),
        "torque_rate_limit": s["torque_rate_limit"][0] if s.get("torque_rate_limit") else None,
        "worst_peak_torque_rate_ratio": max(rates) if rates else None,
        "rate_worst_joint": int(np.argmax(rates)) + 1 if rates else None,
        "max_rate_limited_fraction": max(s["rate_limited_fraction"]) if rates else None,
        "min_position_margin": min(margins) if margins else None,
        "max_abs_psi": max(s["max_abs_psi"]) if s.get("max_abs_psi") else None, "rho": s["rho"],
        "wall_s": s["wall_s"], "cpu_s": s["cpu_s"], "status": s["status"],
    }


def _cell(value, spec: str, suffix: str = "") -> str:
    return "-" if value is None else f"{value:{spec}}{suffix}"


def markdown(rows: Sequence[dict]) -> str:
    head = ("| arm | controller | switching | RMSE of abs(e) after 1 s [m] | worst peak_torque_ratio (joint) "
            "| max saturated fraction | worst peak_velocity_ratio | worst peak_torque_rate_ratio (joint) "
            "| max rate_limited_fraction | min position margin [rad] | max abs(Psi) / rho [m/s^2] | CPU [s] | status |")
    lines = [head, "|" + "---|" * 13]
    for r in rows:
        torque = _cell(r["worst_peak_torque_ratio"], ".3f", f" ({r['worst_joint']})")
        rate = _cell(r["worst_peak_torque_rate_ratio"], ".3f", f" ({r['rate_worst_joint']})")
        lines.append(
            f"| {r['arm']} | {r['controller']} | {r['switching']} | {r['rmse_after_1s']:.3e} "
            f"| {torque} | {_cell(r['max_saturated_fraction'], '.4f')} "
            f"| {_cell(r['worst_peak_velocity_ratio'], '.3f')} | {rate} | {_cell(r['max_rate_limited_fraction'], '.4f')} "
            f"| {_cell(r['min_position_margin'], '.3f')} | {_cell(r['max_abs_psi'], '.1f')} / {r['rho']:g} "
            f"| {r['cpu_s']:.1f} | {r['status']} |")
    return "\n".join(lines) + "\n"


def switching_amplitude(tau: np.ndarray, window: int = 21) -> np.ndarray:
    """Per joint, half the peak-to-peak of tau about its centred `window`-sample moving mean."""
    kernel = np.ones(window) / window
    smooth = np.array([np.convolve(r, kernel, mode="valid") for r in tau])
    rest = tau[:, window // 2: window // 2 + smooth.shape[1]] - smooth
    return 0.5 * (rest.max(axis=1) - rest.min(axis=1))


def chatter_lines(todo: Sequence[Case], runs: Path, start: float = 2.0) -> list[str]:
    """The chatter lines (module docstring) from the saved logs of the table's sign runs."""
    out = []
    for case, run in zip(todo, runs_of(todo, runs)):
        if case.kind != "sign":
            continue
        logs = RunLog.load(run.folder / store.LOG)
        # A run stopped before `start` is read from its second sample (the first is the log's
        # value before the controller's first output) to its end.
        begin = start if logs.t[-1] >= start + 0.1 else logs.t[min(1, logs.t.size - 1)]
        keep = logs.t >= begin
        cmd = logs["tau_cmd"][:, keep] if "tau_cmd" in logs else logs["tau"][:, keep]
        tau = logs["tau"][:, keep]
        if tau.shape[1] < 22:
            out.append(f"{case.arm} {case.controller} (sign): too few samples after {begin:g} s for the amplitude")
            continue
        step_cmd, step = np.max(np.abs(np.diff(cmd, axis=1))), np.max(np.abs(np.diff(tau, axis=1)))
        amp_cmd, amp = switching_amplitude(cmd), switching_amplitude(tau)
        out.append(f"{case.arm} {case.controller} (sign), {begin:g} s <= t <= {logs.t[-1]:g} s: largest step per "
                   f"sample asked {step_cmd:.3f} N m, applied {step:.3f} N m; switching amplitude asked "
                   f"{amp_cmd.max():.3f} N m (joint {int(amp_cmd.argmax()) + 1}), applied {amp.max():.3f} N m "
                   f"(joint {int(amp.argmax()) + 1})")
    return out


def run_limits(scenarios: Sequence[Scenario], out: Path, *, controllers: Sequence[str] = TABLE1_CONTROLLERS,
               switched: Sequence[str] = SWITCHED, kinds: Sequence[str] = SWITCHING_KINDS,
               workers: int | None = None, force: bool = False,
               say: Callable[[str], None] = lambda _line: None) -> tuple[list[Case], list[dict]]:
    """Runs the table (module docstring) into OUT/runs/ and writes OUT/limits.csv and
    OUT/limits.md; returns the cases and their rows."""
    out = Path(out)
    todo = cases(scenarios, controllers, switched, kinds)
    summaries = run_cases(todo, out / "runs", workers, force, say)
    rows = [row(c, s) for c, s in zip(todo, summaries)]
    atomic_write_text(out / "limits.csv", csv_text(COLUMNS, rows))
    atomic_write_text(out / "limits.md", markdown(rows))
    return todo, rows
