"""The coupled-stability map of any scenario: a human arm model of stiffness K_h holds the end
effector while the admittance reads the true, sensed or estimated force (docs/stability.md).

Each cell is one run of the scenario with these changes (`cell_scenario`): the reference path
a fixed point where arm.q0 puts the end effector (trajectory radius 0, its centre at x(0)) and
the arm at rest there (v0 = 0), the human (human.source arm_model) takes hold at 0.5 s with a
0.3 s ramp and pulls the end effector `pull` (3 cm) along the last task axis with stiffness K_h
and damping B_h (10 N s/m by default: little help from the human's own damping), the admittance
mass and damping of the cell (stiffness kept), the sensing mode, and admittance.stabilizer; an
arm without joint velocity limits gets RUNAWAY_RATE as its reflex, so a diverging run stops.
Its verdict and numbers are the run's certificate (runs/certificate.py).
Runs go through the run store (runs/store.py), so a study stopped part-way resumes; the table
(CSV and markdown) and the map (PNG) are rewritten after every group of runs (one point of
the grid, every controller and stabilizer there).
"""

from __future__ import annotations

import csv
import itertools
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Sequence

import numpy as np
from pydrake.multibody.plant import MultibodyPlant

from ftismc_drake.runs import store
from ftismc_drake.runs.io import atomic_write_text, save_figure
from ftismc_drake.arms.plant import make_model_plant, model_limits
from ftismc_drake.station.scenario import Scenario, apply_overrides, dump_scenario, load_scenario
from ftismc_drake.station.station import task_selection
from ftismc_drake.systems.task_space import TaskKinematics
from ftismc_drake.systems.stabilizers import STABILIZERS
from ftismc_drake.util.formatting import csv_text
from ftismc_drake.util.validation import ConfigError

STIFFNESS = (300.0, 1000.0, 3000.0, 10000.0)        # K_h, N/m
ADMITTANCE = ((20.0, 20.0), (20.0, 80.0), (5.0, 20.0))  # (k_m kg, k_b N s/m): the paper's, 4 k_b, k_m / 4
SENSING = ("truth", "sensor", "observer", "fixed_time_observer")
CONTROLLERS = ("ctc", "ismc_bsp", "ftismc_bsp")
VERDICTS = ("settled", "decaying", "unstable")
RUNAWAY_RATE = 10.0  # rad/s: a cell on an arm without velocity limits stops here (a runaway, far past the 1 m/s bound)
PULL = 0.03          # m, the human's target offset along the last task axis
HUMAN_DAMPING = 10.0  # N s/m
COMPLIANCE_BUDGET = 1.2  # a stabilizer may cost at most 20 % more compliance RMSE where the loop was stable


@dataclass(frozen=True)
class Cell:
    """One point of the map."""

    controller: str
    k_h: float
    mass: float
    damping: float
    sensing: str
    stabilizer: str

    @property
    def name(self) -> str:
        return (f"{self.stabilizer}_{self.sensing}_{self.controller}_kh{self.k_h:g}"
                f"_m{self.mass:g}_b{self.damping:g}")


@dataclass
class StudySpec:
    """What to map: the grid's axes, the run length (s), extra YAML overrides for every run,
    the human's damping B_h (N s/m), the human's goal offset along the last task axis (m;
    negative pushes down, e.g. into a table), and YAML overrides for the runs with a stabilizer
    only (e.g. the ISMC anti-windup that goes with it on an arm whose actuators clip)."""

    controllers: Sequence[str] = CONTROLLERS
    stiffness: Sequence[float] = STIFFNESS
    admittance: Sequence[tuple[float, float]] = ADMITTANCE
    sensing: Sequence[str] = ("observer",)
    stabilizers: Sequence[str] = ("none",)
    duration: float = 3.5
    overrides: Sequence[str] = field(default_factory=list)
    human_damping: float = HUMAN_DAMPING
    pull: float = PULL
    stabilized_overrides: Sequence[str] = field(default_factory=list)

    def validate(self) -> None:
        if not self.duration >= 2.5:
            raise ConfigError("--duration", f"must be >= 2.5 s (contact from 0.5 s, two 1 s windows), got {self.duration}")
        for s in self.sensing:
            if s not in SENSING:
                raise ConfigError("--sensing", f"unknown sensing {s!r}; valid: {', '.join(SENSING)}")
        for s in self.stabilizers:
            if s not in STABILIZERS:
                raise ConfigError("--stabilizer", f"unknown stabilizer {s!r}; valid: {', '.join(STABILIZERS)}")
        if not self.stiffness or any(not k >= 0 for k in self.stiffness):
            raise ConfigError("--stiffness", f"must be values >= 0 N/m, got {list(self.stiffness)}")
        if not self.admittance or any(not (m > 0 and b > 0) for m, b in self.admittance):
            raise ConfigError("--admittance", f"must be pairs mass:damping > 0, got {list(self.admittance)}")
        if not (np.isfinite(self.pull) and 0 < abs(self.pull) <= 0.2):
            raise ConfigError("--pull", f"must be a nonzero offset within 0.2 m, got {self.pull}")

    def cells(self) -> list[Cell]:
        # In the order given (first sensing mode, first admittance, first stiffness first), every
        # controller with and without each stabilizer at each point: a study stopped early has
        # its before/after pairs where the caller put what matters most.
        return [Cell(c, k, m, b, s, st) for s, (m, b), k, c, st in
                itertools.product(self.sensing, self.admittance, self.stiffness, self.controllers, self.stabilizers)]


def cell_overrides(cell: Cell, d: int, duration: float, human_damping: float = HUMAN_DAMPING,
                   pull: float = PULL) -> str:
    """The YAML changes that make a scenario with d task axes into `cell` (module docstring)."""
    def axes(v: float) -> list[float]:
        return [v] * d

    goal = [0.0] * (d - 1) + [pull]
    # A tared F/T sensor (no bias), noise per axis as the default sensor's.
    sensor = "sensor: {noise_std: %s, bias: %s}, " % (axes(0.2), axes(0.0))
    return (
        "{duration: %g, trajectory: {radius: 0.0}, sensing: {%sforce: %s}, "
        "admittance: {mass: %s, damping: %s, stabilizer: %s}, "
        "human: {source: arm_model, t_on: 0.5, t_off: %g, ramp: 0.3, "
        "arm_model: {stiffness: %s, damping: %s, goal_times: [0.5], goal_points: [%s]}}}"
        % (duration, sensor, cell.sensing, axes(cell.mass), axes(cell.damping), cell.stabilizer, duration + 1.0,
           axes(cell.k_h), axes(human_damping), goal)
    )


def start_position(scenario: Scenario, plant: MultibodyPlant) -> list[float]:
    """x(0) in the task's coordinates: where arm.q0 puts the end effector of `plant` (the
    scenario's model; zero when arm.task_origin is empty, which measures x from there)."""
    if not scenario.arm.task_origin:
        return [0.0] * scenario.task_dim
    task = task_selection(scenario, plant)
    return [float(v) for v in TaskKinematics(plant, task).position(np.asarray(scenario.arm.q0, dtype=float))]


def cell_scenario(base: Scenario, cell: Cell, spec: StudySpec) -> Scenario:
    scenario = apply_overrides(base, cell_overrides(cell, base.task_dim, spec.duration, spec.human_damping, spec.pull))
    # The arm at rest at its reference: with radius 0, x_d is the trajectory's centre, which on
    # panda.yaml and ur5.yaml is the circle's centre, 0.1 m from where q0 puts the tool (their
    # circle starts at centre - r e1 = x(0)); the first map's Panda cells jumped there at 2.2 m/s.
    plant = make_model_plant(scenario.arm.model)
    scenario.trajectory.center = start_position(scenario, plant)
    scenario.arm.v0 = []
    if not scenario.arm.velocity_limit and not np.all(np.isfinite(model_limits(plant).velocity)):
        # An arm without rate limits (the paper's) would integrate a diverging loop to its end at
        # ever smaller steps (a K_h = 10000 N/m cell ran > 6 min CPU); the reflex stops it instead.
        scenario.arm.velocity_limit = [RUNAWAY_RATE] * plant.num_velocities()
    for text in list(spec.overrides) + (list(spec.stabilized_overrides) if cell.stabilizer != "none" else []):
        scenario = apply_overrides(scenario, text)
    scenario.validate()
    return scenario


def linear_prediction(k_h: float, mass: float, damping: float, stiffness: float, gain: float,
                      period: float, human_damping: float = HUMAN_DAMPING) -> bool:
    """Stable roots of m s^2 + b s + k + (K_h + B_h s) e^{-s T} / (1 + s / K_O): eq 10 coupled
    to the human with the estimate lagged by the momentum observer and one sample (first-order
    Pade), the arm tracking x_r exactly."""
    p = np.polynomial.polynomial
    plant = [stiffness, damping, mass]
    lag = [1.0, 1.0 / gain]
    pade_num, pade_den = [1.0, -period / 2], [1.0, period / 2]
    char = p.polyadd(p.polymul(p.polymul(plant, lag), pade_den), p.polymul([k_h, human_damping], pade_num))
    return bool(np.all(np.real(p.polyroots(char)) < 0))


def row(cell: Cell, scenario: Scenario, summary: dict) -> dict:
    """A table row of a finished cell."""
    c = summary.get("certificate") or {}
    # On a table the budget's compliance is eq 10 under the table's force too (runs/compliance.py).
    rendered = summary.get("compliance_rmse_total") or summary.get("compliance_rmse") or []
    compliance = [v for v in rendered if v is not None]
    linear = ""
    if cell.sensing == "observer":
        o = scenario.sensing.observer
        linear = "stable" if linear_prediction(cell.k_h, cell.mass, cell.damping, scenario.admittance.stiffness[0],
                                               o.gain[0], 1.0 / o.rate_hz if o.rate_hz else 0.0) else "unstable"
    out = {"scenario": scenario.name, "controller": cell.controller, "sensing": cell.sensing,
           "stabilizer": cell.stabilizer, "k_h": cell.k_h, "mass": cell.mass, "damping": cell.damping,
           "verdict": c.get("verdict", "unstable"), "certified": bool(c.get("holds", False)),
           "status": summary.get("status", ""),
           "speed_before_mm_s": _mm(c.get("speed_before_m_s")),
           "speed_last_mm_s": _mm(c.get("speed_last_m_s")),
           "peak_speed_m_s": c.get("peak_speed_m_s"),
           "peak_force_N": c.get("peak_force_N", float("nan")),
           "passivity_margin_J": c.get("passivity_margin_J", float("nan")),
           "tank_min_J": c.get("tank_min_J", ""),
           "oscillation_index": c.get("oscillation_index", float("nan")),
           "compliance_rmse_mm": 1e3 * float(np.linalg.norm(compliance)) if compliance else float("nan"),
           "cpu_s": summary.get("cpu_s", float("nan")), "linear": linear,
           "failure": summary.get("failure", "")}
    return out


def run_study(scenario_file: str | None, spec: StudySpec, out: Path, *, workers: int | None = None,
              say: Callable[[str], None] = print, stored_only: bool = False) -> list[dict]:
    """Runs (or reuses) every cell of `spec` on the scenario, writing the table and the map to
    `out` after each group (one sensing mode, admittance and K_h: every controller and
    stabilizer there); returns the rows. With `stored_only`, runs nothing: the tables hold the
    cells the store already has, and the others are named as not run."""
    spec.validate()
    base = load_scenario(scenario_file)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    cells = spec.cells()
    scenarios = {cell: cell_scenario(base, cell, spec) for cell in cells}  # bad input fails before any run
    rows: list[dict] = []
    groups = itertools.groupby(cells, key=lambda c: (c.sensing, c.mass, c.damping, c.k_h))
    for (sensing, mass, damping, k_h), group in groups:
        group = list(group)
        say(f"stability: {base.name}, sensing {sensing}, k_m {mass:g}, k_b {damping:g}, K_h {k_h:g}: "
            f"{len(group)} cells")
        runs = [store.Run(dump_scenario(scenarios[c]), c.controller, out / "runs" / c.name) for c in group]
        if stored_only:
            missing = [c.name for c, r in zip(group, runs) if store.saved_summary(r.folder, r.key) is None]
            if missing:
                say(f"not run: {', '.join(missing)}")
            group = [c for c in group if c.name not in missing]
            runs = [r for r in runs if r.folder.name not in missing]
            if not group:
                continue
        saved = store.run_all(runs, workers=workers, keep_going=True, say=say,
                              label=lambda r: r.folder.name)
        rows += [row(c, scenarios[c], s.summary) for c, s in zip(group, saved)]
        write_outputs(rows, out)
    return rows


def compliance_ratio(stabilized: dict, plain: dict) -> float:
    """Compliance RMSE of a stabilized row over its `none` twin's (NaN if the twin's is not positive)."""
    return stabilized["compliance_rmse_mm"] / plain["compliance_rmse_mm"] if plain["compliance_rmse_mm"] > 0 else float("nan")


def within_budget(stabilized: dict, plain: dict) -> bool:
    """The Goal's budget: the stabilizer costs at most COMPLIANCE_BUDGET times the twin's compliance RMSE."""
    return bool(compliance_ratio(stabilized, plain) <= COMPLIANCE_BUDGET)


def compliance_costs(rows: Sequence[dict]) -> list[dict]:
    """Per stabilized cell whose unstabilized twin was not unstable: compliance RMSE with the
    stabilizer over without (the budget is COMPLIANCE_BUDGET)."""
    plain = {(r["scenario"], r["controller"], r["sensing"], r["k_h"], r["mass"], r["damping"]): r
             for r in rows if r["stabilizer"] == "none"}
    costs = []
    for r in rows:
        twin = plain.get((r["scenario"], r["controller"], r["sensing"], r["k_h"], r["mass"], r["damping"]))
        if r["stabilizer"] == "none" or twin is None or twin["verdict"] == "unstable":
            continue
        costs.append({**{k: r[k] for k in ("scenario", "controller", "sensing", "stabilizer", "k_h", "mass", "damping")},
                      "ratio": compliance_ratio(r, twin), "within_budget": within_budget(r, twin)})
    return costs


COLUMNS = ("controller", "sensing", "stabilizer", "k_h", "mass", "damping", "verdict", "certified",
           "speed_before_mm_s", "speed_last_mm_s", "peak_speed_m_s", "peak_force_N", "passivity_margin_J",
           "tank_min_J", "oscillation_index", "compliance_rmse_mm", "linear", "status")


def _mm(speed: float | None) -> float | None:
    """m/s -> mm/s; None (not measured: the run ended before the window) stays None."""
    return None if speed is None else 1e3 * speed


def _cell_text(value) -> str:
    if isinstance(value, float):
        return f"{value:.3g}"
    return str(value)


def markdown(rows: Sequence[dict]) -> str:
    """The table of rows, and the compliance cost of each stabilizer where the loop was stable."""
    lines = ["| " + " | ".join(COLUMNS) + " |", "|" + " --- |" * len(COLUMNS)]
    lines += ["| " + " | ".join(_cell_text(r[k]) for k in COLUMNS) + " |" for r in rows]
    costs = compliance_costs(rows)
    if costs:
        lines += ["", "Compliance RMSE with the stabilizer / without, where the loop without it was not unstable "
                  f"(budget {COMPLIANCE_BUDGET:g}):", "",
                  "| controller | sensing | stabilizer | K_h | k_m | k_b | ratio | within budget |",
                  "|" + " --- |" * 8]
        lines += [f"| {c['controller']} | {c['sensing']} | {c['stabilizer']} | {c['k_h']:g} | {c['mass']:g} | "
                  f"{c['damping']:g} | {c['ratio']:.3g} | {c['within_budget']} |" for c in costs]
    return "\n".join(lines) + "\n"


def write_outputs(rows: Sequence[dict], out: Path) -> None:
    """stability.csv, stability.md and stability.png of the rows so far."""
    out = Path(out)
    keys = list(rows[0]) if rows else list(COLUMNS)
    atomic_write_text(out / "stability.csv", csv_text(keys, rows, float_spec=None))
    atomic_write_text(out / "stability.md", markdown(rows))
    if rows:
        save_figure(out / "stability.png", figure(rows))


def figure(rows: Sequence[dict]):
    """One panel per (stabilizer, controller): rows of the panel are (sensing, k_m, k_b), columns
    K_h; green settled, amber decaying, red unstable; a dot marks a failed certificate."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap

    stabilizers = list(dict.fromkeys(r["stabilizer"] for r in rows))
    controllers = list(dict.fromkeys(r["controller"] for r in rows))
    ys = list(dict.fromkeys((r["sensing"], r["mass"], r["damping"]) for r in rows))
    ks = sorted({r["k_h"] for r in rows})
    fig, axes = plt.subplots(len(stabilizers), len(controllers), squeeze=False, sharex=True, sharey=True,
                             figsize=(3.6 * len(controllers) + 1.5, 0.45 * len(ys) * len(stabilizers) + 1.5))
    for i, st in enumerate(stabilizers):
        for j, c in enumerate(controllers):
            ax = axes[i][j]
            grid = np.full((len(ys), len(ks)), np.nan)
            for r in rows:
                if r["stabilizer"] == st and r["controller"] == c:
                    y, x = ys.index((r["sensing"], r["mass"], r["damping"])), ks.index(r["k_h"])
                    grid[y, x] = VERDICTS.index(r["verdict"])
                    if not r["certified"]:
                        ax.plot(x, y, "k.", markersize=4)
            ax.imshow(grid, cmap=ListedColormap(["#4caf50", "#ffc107", "#e53935"]), vmin=0, vmax=2,
                      origin="lower", aspect="auto")
            ax.set_xticks(range(len(ks)), [f"{k:g}" for k in ks])
            ax.set_yticks(range(len(ys)), [f"{s} m={m:g} b={b:g}" for s, m, b in ys], fontsize=7)
            ax.set_title(f"{c}, stabilizer {st}", fontsize=9)
            if i == len(stabilizers) - 1:
                ax.set_xlabel("K_h (N/m)")
    fig.suptitle(f"{rows[0]['scenario']}: green settled, amber decaying, red unstable; dot: certificate fails",
                 fontsize=9)
    fig.tight_layout()
    return fig


def read_rows(path: Path) -> list[dict]:
    """Rows of a stability.csv, with numbers and booleans restored."""
    def value(key: str, text: str):
        if key in ("certified",):
            return text in ("true", "True")  # csv_text writes true/false
        try:
            return float(text)
        except ValueError:
            return text

    with Path(path).open() as handle:
        return [{k: value(k, v) for k, v in r.items()} for r in csv.DictReader(handle)]
