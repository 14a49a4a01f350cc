"""Saved runs: one folder per run, keyed by what the run depends on, reused while current.

A run's folder holds log.npz (`RunLog`) and summary.json, both written atomically, the summary
last: it carries the run's key (`run_key`: the scenario's YAML text, the controller and the
package code), so a folder holds a complete, current run exactly when its summary.json exists and
holds the key asked for. `run_all` reuses every such run and simulates the others in parallel
(`parallel.run_jobs`), saving each as soon as it ends, so an interrupted study resumes where it
stopped. `ftismc run`, `ftismc reproduce` and the analysis/ studies save their runs here; a
sweep's row carries the same key as its run_id.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Sequence

from ftismc_drake.runs.io import atomic_write_bytes, write_summary
from ftismc_drake.runs.log import RunLog
from ftismc_drake.runs.provenance import run_digest
from ftismc_drake.util.formatting import first_line

KEY = "run_key"  # the summary field holding the run's key
LOG, SUMMARY = "log.npz", "summary.json"
STATUS_REJECTED = "rejected"


def run_key(scenario_yaml: str, controller: str) -> str:
    """SHA-256 of the controller, the scenario's YAML text and the package code."""
    return run_digest(controller, scenario_yaml)


def simulate_text(scenario_yaml: str, controller: str, source: str = "a saved run"):
    """`simulate` on a scenario given as YAML text: what a worker process gets (pydrake configs
    do not pickle), so the run depends on exactly the text that was keyed."""
    from ftismc_drake.runs.simulate import simulate
    from ftismc_drake.station.scenario import Scenario
    from ftismc_drake.util.validation import load_typed_yaml

    return simulate(load_typed_yaml(Scenario, data=scenario_yaml, source=source), controller)


def saved_summary(folder: str | Path, key: str) -> dict | None:
    """The summary of the complete run saved in `folder` if its key is `key`, else None."""
    folder = Path(folder)
    if not (folder / LOG).is_file():
        return None
    try:
        summary = json.loads((folder / SUMMARY).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return summary if isinstance(summary, dict) and summary.get(KEY) == key else None


def save(folder: str | Path, log: RunLog, summary: dict, key: str) -> dict:
    """Saves a run into `folder`: the log, then the summary with its key. Returns the summary.

    The old summary goes first: a new log beside the summary of another run would pass as
    complete if the process died in between. A summary of this same run (a rerun) is put back
    once the new log is in place, so `write_summary` keeps the file byte-identical when the
    results are (docs/robustness.md).
    """
    folder = Path(folder)
    summary_path = folder / SUMMARY
    previous = summary_path.read_bytes() if saved_summary(folder, key) is not None else None
    summary_path.unlink(missing_ok=True)
    log.save(folder / LOG)
    if previous:
        atomic_write_bytes(summary_path, previous)
    summary = dict(summary, **{KEY: key})
    write_summary(summary_path, summary)
    return summary


@dataclass(frozen=True)
class Run:
    """One run asked of the store.

    scenario_yaml: the scenario as YAML text (`scenario.dump_scenario`).
    controller: the controller's name.
    folder: where it is saved (and simulated into, when no current copy exists).
    also: other folders where a current copy may already be saved and is reused.
    """

    scenario_yaml: str
    controller: str
    folder: Path
    also: tuple[Path, ...] = ()
    key: str = field(init=False, repr=False)

    def __post_init__(self):
        object.__setattr__(self, "folder", Path(self.folder))
        object.__setattr__(self, "key", run_key(self.scenario_yaml, self.controller))


@dataclass(frozen=True)
class Saved:
    """A run in the store: its folder and summary; `reused` when it was saved before this call."""

    folder: Path
    summary: dict
    reused: bool

    @property
    def ok(self) -> bool:
        return self.summary.get("status") != STATUS_REJECTED

    def log(self) -> RunLog:
        return RunLog.load(self.folder / LOG)


def execute(run: Run) -> dict:
    """Simulates `run` and saves it; returns its summary (the job each worker process runs)."""
    result = simulate_text(run.scenario_yaml, run.controller, source=f"run {run.key[:12]}")
    return save(run.folder, result.logs, result.summary, run.key)


def execute_or_reject(run: Run) -> dict:
    """`execute`, except that a run the code refuses or that crashes is returned as a summary
    with status "rejected" and the error's first line, so one bad run does not end a study."""
    try:
        return execute(run)
    except Exception as err:  # noqa: BLE001 - the summary says what went wrong
        return {"controller": run.controller, "status": STATUS_REJECTED, "failure": first_line(err)}


def run_all(
    runs: Sequence[Run],
    *,
    workers: int | None = None,
    force: bool = False,
    keep_going: bool = False,
    say: Callable[[str], None] | None = None,
    label: Callable[[Run], str] = lambda run: run.controller,
) -> list[Saved]:
    """Every run of `runs`, reused where a current copy is saved, else simulated; in order.

    Runs with the same key are simulated once (into the first one's folder) and shared.
    force: simulate every run again.  keep_going: a refused or crashed run is recorded as
    "rejected" (not saved) instead of raising.
    say: progress lines (a "[reused]" line per reused run, then one per finished run), each
        naming its run by `label(run)`.
    """
    from ftismc_drake.runs.parallel import run_jobs

    found: dict[str, Saved] = {}
    todo: dict[str, Run] = {}
    for run in runs:
        if run.key in found or run.key in todo:
            continue
        twins = [r for r in runs if r.key == run.key]
        folders = [f for r in twins for f in (r.folder, *r.also)]
        hit = None if force else next(((f, s) for f in folders if (s := saved_summary(f, run.key))), None)
        if hit:
            found[run.key] = Saved(hit[0], hit[1], reused=True)
        else:
            todo[run.key] = run
    pending = list(todo.values())
    say = say or (lambda _line: None)
    reused = [r for r in runs if r.key in found]
    for run in reused:
        say(f"[reused] {label(run)}: saved run {run.key[:12]} in {found[run.key].folder}")
    say(f"{len(pending)} runs to do, {len(reused)} reused")
    start, count = time.perf_counter(), 0

    def done(i: int, summary: dict) -> None:
        nonlocal count
        count += 1
        score = (f"rmse [{', '.join(f'{v:.3e}' for v in summary['rmse'])}] m, run {summary['wall_s']:.1f} s"
                 if "rmse" in summary else summary.get("failure", ""))
        say(f"[{count}/{len(pending)}] {label(pending[i])}: {summary.get('status', 'ok')}, {score}, "
            f"elapsed {time.perf_counter() - start:.1f} s")

    job = execute_or_reject if keep_going else execute
    summaries = run_jobs(job, [(r,) for r in pending], workers=workers, on_done=done)
    for run, summary in zip(pending, summaries):
        found[run.key] = Saved(run.folder, summary, reused=False)
    return [found[r.key] for r in runs]
