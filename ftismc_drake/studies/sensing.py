"""What each controller does with the force it would really have, on any scenario
(`ftismc sensing`, docs/sensing.md).

Every controller runs with each sensing mode of `MODES` (sensing.force truth, sensor and
observer, and the observer that does not subtract the eq 35 disturbance, "observer_raw"). Per
run, one row: tracking RMSE |x - x_r| and compliance RMSE |x - x_ideal| (x_ideal: eq 10
integrated on the TRUE force) after metrics.rmse_after, the reference's own compliance error
|x_r - x_ideal|, and force_estimate_rmse and delay while the human touches (runs/compliance.py);
each as the Euclidean norm of its per-axis values. Every run is a summary-only run of the store
(runs/store.py) in OUT/runs/<mode>/<controller>/, so a rerun simulates only what is missing.
Writes OUT/sensing.csv and OUT/sensing.md.
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from ftismc_drake.runs.io import atomic_write_text
from ftismc_drake.runs.store import Run, run_all
from ftismc_drake.station.scenario import Scenario, apply_overrides, dump_scenario
from ftismc_drake.util.formatting import csv_text
from ftismc_drake.util.validation import ConfigError

MODES = {
    "truth": "{sensing: {force: truth}}",
    "sensor": "{sensing: {force: sensor}}",
    "observer": "{sensing: {force: observer}}",
    "observer_raw": "{sensing: {force: observer, observer: {subtract_disturbance: false}}}",
    # The paper's future work (docs/sensing.md): not in the default grid, asked for by name.
    "fixed_time_observer": "{sensing: {force: fixed_time_observer}}",
}
DEFAULT_MODES = ("truth", "sensor", "observer", "observer_raw")
CONTROLLERS = ("ctc", "ismc_bsp", "ftismc_bsp")
COLUMNS = ("controller", "sensing", "status", "tracking_rmse_mm", "compliance_rmse_mm",
           "reference_compliance_rmse_mm", "force_estimate_rmse_N", "force_delay_ms", "cpu_s")


def modes_named(names: Sequence[str], field: str = "--modes") -> list[str]:
    """`names`, checked against MODES (ConfigError naming `field`)."""
    bad = [m for m in names if m not in MODES]
    if bad or not names:
        raise ConfigError(field, f"unknown sensing mode {bad[0]!r}; valid: {', '.join(MODES)}" if bad
                          else "names no sensing mode")
    return list(names)


def norm(values) -> float:
    """The Euclidean norm of per-axis values (the RMSE of the error vector's length)."""
    return float(np.linalg.norm([np.nan if v is None else v for v in values])) if values is not None else float("nan")


def row(controller: str, mode: str, s: dict) -> dict:
    """The table's row of one run from its summary."""
    delay = [d for d in s.get("force_estimate_delay_s") or [] if d is not None]
    return {
        "controller": controller, "sensing": mode, "status": s["status"],
        "tracking_rmse_mm": 1e3 * norm(s["rmse_windowed"]),
        "compliance_rmse_mm": 1e3 * norm(s["compliance_rmse"]),
        "reference_compliance_rmse_mm": 1e3 * norm(s["reference_compliance_rmse"]),
        "force_estimate_rmse_N": norm(s["force_estimate_rmse"]),
        "force_delay_ms": 1e3 * max(delay) if delay else float("nan"),
        "cpu_s": s["cpu_s"],
    }


def markdown(rows: Sequence[dict]) -> str:
    head = ("| controller | sensing | status | tracking RMSE (mm) | compliance RMSE (mm) | x_r vs ideal (mm) "
            "| force RMSE (N) | delay (ms) |")
    lines = [head, "|" + " --- |" * 8]
    for r in rows:
        lines.append(f"| {r['controller']} | {r['sensing']} | {r['status']} | {r['tracking_rmse_mm']:.4g} | "
                     f"{r['compliance_rmse_mm']:.4g} | {r['reference_compliance_rmse_mm']:.3g} | "
                     f"{r['force_estimate_rmse_N']:.3g} | {r['force_delay_ms']:.3g} |")
    return "\n".join(lines) + "\n"


def run_sensing(scenario: Scenario, out: Path, pairs: Sequence[tuple[str, str]], *, workers: int | None = None,
                force: bool = False, say: Callable[[str], None] = lambda _line: None) -> list[dict]:
    """The (controller, mode) `pairs` on `scenario` into OUT/runs/ (module docstring); writes
    OUT/sensing.csv and OUT/sensing.md and returns the rows."""
    out = Path(out)
    texts = {mode: dump_scenario(apply_overrides(scenario, MODES[mode], source=f"sensing {mode}"))
             for mode in dict.fromkeys(m for _, m in pairs)}
    runs = [Run(texts[m], c, out / "runs" / m / c, keep_log=False) for c, m in pairs]
    where = {run.key: f"{c} ({m})" for run, (c, m) in zip(runs, pairs)}
    saved = run_all(runs, workers=workers, force=force, say=say, label=lambda run: where[run.key])
    rows = [row(c, m, s.summary) for (c, m), s in zip(pairs, saved)]
    atomic_write_text(out / "sensing.csv", csv_text(COLUMNS, rows))
    atomic_write_text(out / "sensing.md", markdown(rows))
    return rows
