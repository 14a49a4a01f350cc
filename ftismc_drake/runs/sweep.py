"""Sweeps: many runs of one scenario over a grid or random draws of its fields, as one table.

A sweep spec (YAML, or the same fields from the command line) names the base scenario, the
controllers and the fields to vary:

    scenario: paper.yaml              # optional; the package's paper.yaml by default
    controllers: [ismc_bsp, ftismc_bsp]
    duration: 2.0                     # optional, s
    set: ["control: {mode: continuous}"]   # optional YAML overrides applied first
    grid:                             # every combination of these values
      gains.switching.rho: [20, 40, 60]
      human.amplitudes[0]: linspace(0, 10, 3)
    random:                           # `samples` independent draws of these, per grid point
      gains.surface.k1: uniform(10, 30)
    samples: 20
    seed: 0

A field is a dotted path into `Scenario` with an optional list index, exactly as the scenario
YAML nests it. Grid values are a YAML list or linspace(a, b, n) / geomspace(a, b, n); random
fields are uniform(a, b), loguniform(a, b), normal(mean, std), integers(a, b) (both ends
included) or choice(v1, v2, ...). Draws come from numpy's default_rng(seed) in sample order, so a
sweep extended to more samples repeats the first ones exactly.

Every run is one row: its run_id (the run store's key, `store.run_key`: a hash of the
controller, the complete scenario it ran and the package code, so a row is never mistaken for
another run), the controller, the varied fields, the sample index, and the run's summary
flattened (lists as name[i], nested maps as a.b). Rows are made in the workers as formatted
text, so the table does not depend on which backend or process made them. The table is resumable: each finished row is appended (and fsynced) to a journal beside
it, the CSV itself is rewritten atomically (`io.atomic_write_text`) at most every few seconds
and at the end, and a rerun skips every run_id already in the table or the journal.
"""

from __future__ import annotations

import csv
import io
import itertools
import json
import math
import os
import re
import sys
import time
from dataclasses import dataclass, field, fields, is_dataclass
from pathlib import Path
from typing import Any, Callable, Iterable, Sequence

import numpy as np

from ftismc_drake.runs.io import VOLATILE_SUMMARY_KEYS, atomic_write_text
from ftismc_drake.runs.store import run_key, simulate_text
from ftismc_drake.station.scenario import Scenario, apply_overrides, dump_scenario, load_scenario
from ftismc_drake.util.formatting import csv_cell, first_line
from ftismc_drake.util.validation import ConfigError, yaml_problem

BACKENDS = ("local", "dask")
KEY_COLUMNS = ("run_id", "controller", "status")
SAMPLE_COLUMN = "sample"
STATUS_ERROR = "error"

_PATH = re.compile(r"^([A-Za-z_]\w*(?:\.[A-Za-z_]\w*)*)(?:\[(\d+)\])?$")
_CALL = re.compile(r"^\s*([a-z_]+)\s*\((.*)\)\s*$", re.S)


@dataclass
class SweepSpec:
    """What to run.

    scenario: base scenario YAML (None: the package's paper.yaml).
    controllers: controller names; every point runs with each.
    duration: simulated time of each run, s (None: the scenario's).
    overrides: YAML texts applied to the base scenario first, in order (the CLI's --set).
    grid: field path -> list of values; the sweep takes every combination.
    random: field path -> distribution text, e.g. "uniform(0, 10)"; drawn `samples` times per
        grid point.
    samples: number of random draws (ignored without random fields).
    seed: seed of numpy's default_rng for the draws.
    """

    scenario: str | None = None
    controllers: list[str] = field(default_factory=lambda: ["ftismc_bsp"])
    duration: float | None = None
    overrides: list[str] = field(default_factory=list)
    grid: dict[str, list] = field(default_factory=dict)
    random: dict[str, str] = field(default_factory=dict)
    samples: int = 1
    seed: int = 0


@dataclass(frozen=True)
class SweepPoint:
    """One run of the sweep: what the table records about it, and the scenario it runs."""

    run_id: str
    controller: str
    params: tuple[tuple[str, Any], ...]
    sample: int | None
    scenario_yaml: str


# ----------------------------------------------------------------------------- spec parsing

SPEC_KEYS = {"scenario", "controllers", "duration", "set", "grid", "random", "samples", "seed"}


def load_spec(path: str | Path) -> SweepSpec:
    """Reads a sweep YAML (see the module docstring); errors name the key."""
    from pydrake.common.yaml import yaml_load

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"sweep spec not found: {path}")
    try:
        data = yaml_load(filename=str(path)) or {}
    except Exception as err:  # noqa: BLE001 - Drake's loader raises YAML's own errors too
        raise ConfigError(str(path), f"not valid YAML{yaml_problem(err)}") from None
    if not isinstance(data, dict):
        raise ConfigError("sweep", f"{path} must hold a map of {sorted(SPEC_KEYS)}")
    unknown = set(data) - SPEC_KEYS
    if unknown:
        raise ConfigError(f"sweep.{sorted(unknown)[0]}", f"unknown key in {path}; valid keys: {sorted(SPEC_KEYS)}")
    spec = SweepSpec()
    if data.get("scenario") is not None:
        scenario = Path(str(data["scenario"]))
        # A relative scenario path is relative to the spec file, unless it is a shipped name.
        spec.scenario = str(path.parent / scenario) if (path.parent / scenario).is_file() else str(scenario)
    if "controllers" in data:
        spec.controllers = _str_list("sweep.controllers", data["controllers"])
    if data.get("duration") is not None:
        spec.duration = _number("sweep.duration", data["duration"], float)
    spec.overrides = _str_list("sweep.set", data.get("set", []))
    for key in ("grid", "random"):
        value = data.get(key) or {}
        if not isinstance(value, dict):
            raise ConfigError(f"sweep.{key}", f"must be a map of field path -> values, got {value!r}")
        setattr(spec, key, {str(k): v for k, v in value.items()})
    spec.grid = {k: grid_values(f"sweep.grid.{k}", v) for k, v in spec.grid.items()}
    spec.random = {k: str(v) for k, v in spec.random.items()}
    spec.samples = _number("sweep.samples", data.get("samples", spec.samples), int)
    spec.seed = _number("sweep.seed", data.get("seed", spec.seed), int)
    return spec


def _number(name: str, value, kind: type):
    """`value` as a float (kind float: any number) or an int (kind int: a whole number)."""
    whole = isinstance(value, int) or (isinstance(value, float) and value.is_integer())
    if isinstance(value, bool) or not isinstance(value, (int, float)) or (kind is int and not whole):
        raise ConfigError(name, f"expected {'a whole number' if kind is int else 'a number'}, got {value!r}")
    return kind(value)


def _str_list(name: str, value) -> list[str]:
    if isinstance(value, str):
        return [value]
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise ConfigError(name, f"must be a list of strings, got {value!r}")
    return list(value)


def parse_assignment(name: str, text: str) -> tuple[str, str]:
    """'field=value' of --grid / --random -> (field, value text)."""
    path, sep, value = text.partition("=")
    if not sep or not path.strip() or not value.strip():
        raise ConfigError(name, f"expected FIELD=VALUES, e.g. 'gains.switching.rho=[20,40]', got {text!r}")
    return path.strip(), value.strip()


def grid_values(name: str, value) -> list:
    """A grid axis: a list (from YAML), a YAML list text, or linspace(a, b, n) / geomspace(a, b, n)."""
    if isinstance(value, str):
        call = _CALL.match(value)
        if call and call.group(1) in ("linspace", "geomspace"):
            args = _call_args(name, call.group(2))
            if len(args) != 3:
                raise ConfigError(name, f"{call.group(1)} takes (start, stop, count), got {value!r}")
            lo, hi = (_number(name, v, float) for v in args[:2])
            count = _number(name, args[2], int)
            if count < 1 or (call.group(1) == "geomspace" and (lo <= 0 or hi <= 0)):
                raise ConfigError(name, f"{value!r} needs count >= 1 (and positive ends for geomspace)")
            space = np.linspace if call.group(1) == "linspace" else np.geomspace
            return [float(v) for v in space(lo, hi, count)]
        value = _yaml_value(name, value)
    if not isinstance(value, list) or not value:
        raise ConfigError(name, f"must be a non-empty list of values or linspace(a, b, n), got {value!r}")
    return value


def _yaml_value(name: str, text: str):
    from pydrake.common.yaml import yaml_load

    try:
        return yaml_load(data=f"value: {text}")["value"]
    except Exception as err:  # noqa: BLE001 - Drake's loader raises YAML's own errors too
        raise ConfigError(name, f"cannot read {text!r} as YAML{yaml_problem(err, where=False)}") from None


def _call_args(name: str, text: str) -> list:
    args = _yaml_value(name, f"[{text}]")
    if not isinstance(args, list):
        raise ConfigError(name, f"cannot read the arguments {text!r}")
    return args


@dataclass(frozen=True)
class Distribution:
    """One random field: kind in DISTRIBUTIONS and its arguments."""

    kind: str
    args: tuple

    def draw(self, rng: np.random.Generator):
        a = self.args
        if self.kind == "uniform":
            return float(rng.uniform(a[0], a[1]))
        if self.kind == "loguniform":
            return float(math.exp(rng.uniform(math.log(a[0]), math.log(a[1]))))
        if self.kind == "normal":
            return float(rng.normal(a[0], a[1]))
        if self.kind == "integers":
            return int(rng.integers(a[0], a[1], endpoint=True))
        return a[int(rng.integers(len(a)))]  # choice


DISTRIBUTIONS = {"uniform": 2, "loguniform": 2, "normal": 2, "integers": 2, "choice": None}


def parse_distribution(name: str, text: str) -> Distribution:
    call = _CALL.match(text)
    if not call or call.group(1) not in DISTRIBUTIONS:
        raise ConfigError(name, f"expected one of {', '.join(f'{k}(...)' for k in DISTRIBUTIONS)}, got {text!r}")
    kind, args = call.group(1), tuple(_call_args(name, call.group(2)))
    arity = DISTRIBUTIONS[kind]
    if arity is not None:
        if len(args) != arity or not all(isinstance(v, (int, float)) for v in args):
            raise ConfigError(name, f"{kind} takes {arity} numbers, got {text!r}")
        lo, hi = args
        if kind in ("uniform", "integers") and not lo <= hi:
            raise ConfigError(name, f"{kind}(a, b) needs a <= b, got {text!r}")
        if kind == "loguniform" and not 0 < lo <= hi:
            raise ConfigError(name, f"loguniform(a, b) needs 0 < a <= b, got {text!r}")
        if kind == "normal" and not hi >= 0:
            raise ConfigError(name, f"normal(mean, std) needs std >= 0, got {text!r}")
    elif not args:
        raise ConfigError(name, "choice needs at least one value")
    return Distribution(kind, args)


# ----------------------------------------------------------------------------- fields of a scenario


def split_path(text: str) -> tuple[list[str], int | None]:
    """'human.amplitudes[0]' -> (['human', 'amplitudes'], 0)."""
    match = _PATH.match(text.strip())
    if not match:
        raise ConfigError(f"sweep field {text!r}", "expected a dotted path with an optional [index], e.g. human.amplitudes[0]")
    return match.group(1).split("."), None if match.group(2) is None else int(match.group(2))


def field_value(scenario: Scenario, text: str):
    """The current value of a field path in `scenario` (checks that the path exists)."""
    names, index = split_path(text)
    node: Any = scenario
    for depth, name in enumerate(names):
        known = [f.name for f in fields(node)] if is_dataclass(node) else [n for n in dir(node) if not n.startswith("_")]
        if name not in known:
            where = ".".join(names[:depth]) or "the scenario"
            raise ConfigError(f"sweep field {text!r}", f"{where} has no field {name!r}; it has {', '.join(known)}")
        node = getattr(node, name)
    if index is not None:
        if not isinstance(node, list):
            raise ConfigError(f"sweep field {text!r}", f"{'.'.join(names)} is not a list, so it takes no [index]")
        if index >= len(node):
            raise ConfigError(f"sweep field {text!r}", f"{'.'.join(names)} has {len(node)} entries, no [{index}]")
        return node[index]
    return node


def apply_params(scenario: Scenario, params: Iterable[tuple[str, Any]]) -> Scenario:
    """`scenario` with the fields set, loaded through the typed YAML schema so every value is
    type-checked the way a scenario file is; then validated."""
    override: dict = {}
    for path, value in params:
        names, index = split_path(path)
        current = field_value(scenario, path)
        if index is not None:
            whole = list(field_value(scenario, ".".join(names)))
            whole[index] = value
            value = whole
        elif isinstance(current, list) and not isinstance(value, list):
            raise ConfigError(f"sweep field {path!r}", f"is a list; give whole lists or index one entry ({path}[0])")
        node = override
        for name in names[:-1]:
            node = node.setdefault(name, {})
        if names[-1] in node and isinstance(node[names[-1]], list) and index is not None:
            node[names[-1]][index] = value[index]  # two indices of one list in one point
        else:
            node[names[-1]] = value
    # JSON is YAML: the override goes through the same typed loader as a scenario file.
    result = apply_overrides(scenario, json.dumps(override), source="sweep point")
    result.validate()
    return result


# ----------------------------------------------------------------------------- the plan


def base_scenario(spec: SweepSpec) -> Scenario:
    return load_scenario(spec.scenario, spec.overrides, duration=spec.duration)


def plan(spec: SweepSpec) -> list[SweepPoint]:
    """Every run of the sweep, in table order: controller, then grid point, then sample.

    Checks each point's scenario before anything runs, so a bad field or value stops the sweep
    with the field's name instead of filling the table with failures.
    """
    from ftismc_drake.systems.controllers import check_name

    if not spec.controllers:
        raise ConfigError("sweep.controllers", "needs at least one controller")
    for name in spec.controllers:
        check_name(name, "sweep.controllers")
    if spec.random and spec.samples < 1:
        raise ConfigError("sweep.samples", f"must be >= 1, got {spec.samples}")
    base = base_scenario(spec)
    for path in [*spec.grid, *spec.random]:
        field_value(base, path)
    overlap = set(spec.grid) & set(spec.random)
    if overlap:
        raise ConfigError(f"sweep field {sorted(overlap)[0]!r}", "is in both grid and random")
    grid_points = list(itertools.product(*spec.grid.values())) or [()]
    draws = draw_samples(spec)
    points, seen = [], set()
    for controller in spec.controllers:
        for values in grid_points:
            for sample, drawn in draws:
                params = tuple(zip(spec.grid, values)) + tuple(drawn)
                scenario = apply_params(base, params)
                # Record each value as the scenario holds it (typed), not as it was written.
                params = tuple((path, field_value(scenario, path)) for path, _ in params)
                text = dump_scenario(scenario)
                run_id = run_key(text, controller)[:16]
                if run_id in seen:
                    continue  # the same run twice (e.g. a repeated grid value) is run once
                seen.add(run_id)
                points.append(SweepPoint(run_id, controller, params, sample, text))
    return points


def draw_samples(spec: SweepSpec) -> list[tuple[int | None, list[tuple[str, Any]]]]:
    if not spec.random:
        return [(None, [])]
    dists = {k: parse_distribution(f"sweep.random.{k}", v) for k, v in spec.random.items()}
    rng = np.random.default_rng(spec.seed)
    return [(i, [(k, d.draw(rng)) for k, d in dists.items()]) for i in range(spec.samples)]


# ----------------------------------------------------------------------------- one run -> one row


def run_point(point: SweepPoint) -> dict[str, str]:
    """Runs one point (in a worker process) and returns its table row as text cells.

    An exception from building or running (e.g. a preflight rejection of a sampled value) is
    recorded in the row as status "error" with its message, so one bad point does not end a
    long sweep; an interrupt still stops it.
    """
    row = {"run_id": point.run_id, "controller": point.controller}
    row.update({path: csv_cell(value) for path, value in point.params})
    if point.sample is not None:
        row[SAMPLE_COLUMN] = str(point.sample)
    try:
        summary = simulate_text(point.scenario_yaml, point.controller, source=f"sweep run {point.run_id}").summary
    except Exception as err:  # noqa: BLE001 - the row says what went wrong
        row.update(status=STATUS_ERROR, error=f"{type(err).__name__}: {first_line(err)}")
        return row
    summary = {k: v for k, v in summary.items() if k != "controller"}
    row.update({k: csv_cell(v) for k, v in flatten(summary).items()})
    return row


def flatten(obj: dict, prefix: str = "") -> dict[str, Any]:
    """Nested maps as a.b and lists as name[i], so each value is one column."""
    out: dict[str, Any] = {}
    for key, value in obj.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            out.update(flatten(value, f"{name}."))
        elif isinstance(value, (list, tuple, np.ndarray)):
            for i, item in enumerate(value):
                if isinstance(item, dict):
                    out.update(flatten(item, f"{name}[{i}]."))
                else:
                    out[f"{name}[{i}]"] = item
        else:
            out[name] = value
    return out


# ----------------------------------------------------------------------------- the table


class SweepTable:
    """The rows of a sweep, kept on disk as TABLE.csv plus a journal while runs are finishing.

    The journal (TABLE.csv.journal.jsonl) has one JSON row per line, appended and fsynced as
    each run finishes; a torn last line from a crash is ignored on reading. `write` rewrites the
    CSV atomically; `close` writes it and removes the journal.
    """

    def __init__(self, path: str | Path, order: Sequence[str] = ()):
        self.path = Path(path)
        self.journal = self.path.with_name(self.path.name + ".journal.jsonl")
        self.order = {run_id: i for i, run_id in enumerate(order)}
        self.rows: dict[str, dict[str, str]] = {}
        for row in self._read_csv() + self._read_journal():
            self.rows[row["run_id"]] = row
        self._last_write = 0.0

    def _read_csv(self) -> list[dict[str, str]]:
        if not self.path.is_file():
            return []
        with self.path.open(newline="", encoding="utf-8") as f:
            rows = list(csv.DictReader(f))
        if rows and "run_id" not in rows[0]:
            raise ConfigError("--out", f"{self.path} exists and is not a sweep table (no run_id column)")
        return [{k: v for k, v in row.items() if k is not None} for row in rows]

    def _read_journal(self) -> list[dict[str, str]]:
        if not self.journal.is_file():
            return []
        rows = []
        for line in self.journal.read_text(encoding="utf-8").splitlines():
            try:
                rows.append(json.loads(line))
            except ValueError:
                continue  # a line cut short by a crash: that run is simply run again
        return rows

    def __contains__(self, run_id: str) -> bool:
        return run_id in self.rows

    def add(self, row: dict[str, str]) -> None:
        """Records a finished run durably (journal) and refreshes the CSV now and then."""
        self.rows[row["run_id"]] = row
        self.path.parent.mkdir(parents=True, exist_ok=True)
        with self.journal.open("a", encoding="utf-8") as f:
            f.write(json.dumps(row, sort_keys=True) + "\n")
            f.flush()
            os.fsync(f.fileno())
        if time.monotonic() - self._last_write > 5.0:
            self.write()

    def ordered(self) -> list[dict[str, str]]:
        """Rows of this sweep in plan order, then any other rows the file held, by run_id."""
        last = len(self.order)
        return sorted(self.rows.values(), key=lambda r: (self.order.get(r["run_id"], last), r["run_id"]))

    def columns(self) -> list[str]:
        """Key columns first, then every other column in the order rows (in order) first use it."""
        seen = dict.fromkeys(KEY_COLUMNS)
        for row in self.ordered():
            seen.update(dict.fromkeys(row))
        return list(seen)

    def write(self) -> Path:
        buffer = io.StringIO()
        writer = csv.DictWriter(buffer, fieldnames=self.columns(), lineterminator="\n")
        writer.writeheader()
        writer.writerows(self.ordered())
        self._last_write = time.monotonic()
        return atomic_write_text(self.path, buffer.getvalue())

    def close(self) -> Path:
        path = self.write()
        if self.journal.exists():
            self.journal.unlink()
        return path


# ----------------------------------------------------------------------------- running


@dataclass
class SweepReport:
    """What a sweep did: the table, how many runs it ran now, skipped as done, and errored."""

    table: Path
    ran: int
    skipped: int
    errors: int
    wall_s: float
    rows: list[dict[str, str]]


def run_sweep(
    points: Sequence[SweepPoint],
    out: str | Path,
    *,
    backend: str = "local",
    workers: int | None = None,
    address: str | None = None,
    progress: bool = True,
    on_row: Callable[[dict[str, str]], None] | None = None,
) -> SweepReport:
    """Runs every point not yet in the table at `out`, on the local process pool or on Dask.

    backend: "local" (`parallel.run_jobs`'s process pool) or "dask" (`parallel.dask_executor`:
        the scheduler at `address`, or a LocalCluster of `workers` processes).
    on_row(row) is called in this process after each row is recorded.
    The table is written even when interrupted, so a rerun continues where this one stopped.
    """
    from ftismc_drake.runs.parallel import dask_executor, run_jobs

    if backend not in BACKENDS:
        raise ConfigError("--backend", f"must be one of {BACKENDS}, got {backend!r}")
    table = SweepTable(out, [p.run_id for p in points])
    todo = [p for p in points if p.run_id not in table]
    skipped = len(points) - len(todo)
    bar = progress_bar(len(points), skipped, enabled=progress)
    errors = 0

    def done(_index: int, row: dict[str, str]) -> None:
        nonlocal errors
        table.add(row)
        errors += row.get("status") == STATUS_ERROR
        bar.update(1)
        if on_row:
            on_row(row)

    start = time.perf_counter()
    try:
        if todo and backend == "dask":
            with dask_executor(address, workers) as executor:
                run_jobs(run_point, [(p,) for p in todo], on_done=done, executor=executor)
        elif todo:
            run_jobs(run_point, [(p,) for p in todo], workers=workers, on_done=done)
    finally:
        bar.close()
        path = table.write()
    wall = time.perf_counter() - start
    table.close()
    wanted = {p.run_id for p in points}
    rows = [r for r in table.ordered() if r["run_id"] in wanted]
    return SweepReport(path, len(todo), skipped, errors, wall, rows)


def progress_bar(total: int, initial: int, *, enabled: bool):
    """tqdm on stderr; it redraws in place on a terminal and prints sparse lines in a log."""
    from tqdm import tqdm

    return tqdm(total=total, initial=initial, desc="sweep", unit="run", file=sys.stderr,
                disable=not enabled, dynamic_ncols=True, mininterval=0.5)


def comparable(rows: Sequence[dict[str, str]]) -> list[dict[str, str]]:
    """Rows without the volatile columns (wall time), for comparing two sweeps' results."""
    return [{k: v for k, v in row.items() if k not in VOLATILE_SUMMARY_KEYS} for row in rows]
