"""Tracking error against model mismatch on any scenario, and the Table 1 controllers on other
arms (`ftismc mismatch`, docs/arms.md "Model mismatch").

Mismatch: ctc, ismc_bsp and ftismc_bsp (`MISMATCH_CONTROLLERS`) on the scenario, one kind of
mismatch at a time (scenario.MismatchConfig), the controllers' gains unchanged:
    payload   a point mass at the flange of the simulated arm only, in % of the arm's moving
              mass (arm.moving_mass: 14.2 kg for seven_link): 5, 10, 20, 40 %;
    mass      every mass and inertia of the controller's model off by -30, -15, +15, +30 %;
    length    every length of the controller's model off by -10, -5, +5, +10 % (its
              kinematics as well as its dynamics);
    friction  viscous friction on the simulated arm only, b_i = c M_ii(q0) on joint i (the same
              time constant 1/c on every joint: a shoulder of 1.5 kg m^2 gets 1.5 c N m s/rad,
              the 4e-4 kg m^2 wrist 4e-4 c), c = 1, 2, 5, 10 1/s. One coefficient on every joint
              would either do nothing to the big joints or make the wrist's damping time
              constant so short that the integrator crawls (docs/arms.md).
  An SDF or a URDF arm (the mass and length errors of a URDF model are applied by the loader,
  `arms.urdf.prepare_urdf`). The score is the RMSE of |x - x_r| after metrics.rmse_after (1 s:
  the transient is excluded), x from the true arm; beside it the same over the samples without
  the push. For length errors the error the controller itself sees (x from its model's
  kinematics) is given as well: a wrong length puts the true flange where no feedback on the
  model's kinematics can see it. Writes OUT/mismatch.csv, OUT/mismatch.md and OUT/mismatch.png.
Arms (`arm_cases`): the six controllers of Table 1 on each of a list of scenarios as given.
  Writes OUT/arms.csv and OUT/arms.md.

Each run is saved in the run store (`runs.store`) as OUT/<part>/<case>/runs/<controller>/, keyed
by the scenario, controller and code, so a rerun reuses every finished run and simulates only
what is missing.
"""

from __future__ import annotations

from collections import namedtuple
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Sequence

import numpy as np
from pydrake.common.yaml import yaml_load_typed

from ftismc_drake.arms.plant import make_model_plant, moving_mass
from ftismc_drake.runs.io import atomic_write_text, save_figure
from ftismc_drake.runs.metrics import rmse
from ftismc_drake.runs.store import Saved, run_all
from ftismc_drake.station.diagram import task_selection
from ftismc_drake.station.scenario import Scenario, apply_overrides, dump_scenario
from ftismc_drake.studies.reproduce import table1_runs
from ftismc_drake.systems.controllers import TABLE1_CONTROLLERS
from ftismc_drake.systems.task_space import TaskKinematics
from ftismc_drake.util.formatting import cell_text, csv_text

ARMS = ("three_link.yaml", "seven_link.yaml")  # the arms table of docs/arms.md
MISMATCH_CONTROLLERS = ("ctc", "ismc_bsp", "ftismc_bsp")


@dataclass(frozen=True)
class Kind:
    """One kind of mismatch: its label, the unit of its size, the sizes studied."""

    name: str
    label: str
    unit: str
    sizes: tuple[float, ...]

    def override(self, size: float, arm_mass: float, inertia: np.ndarray) -> str:
        """The scenario YAML that sets this mismatch to `size` (and nothing else); `arm_mass` is
        the arm's moving mass (kg), `inertia` the diagonal of its mass matrix at q0."""
        if self.name == "payload":
            return f"mismatch: {{payload_kg: {arm_mass * size / 100.0!r}}}"
        if self.name == "mass":
            return f"mismatch: {{mass_error_percent: {size!r}}}"
        if self.name == "length":
            return f"mismatch: {{length_error_percent: {size!r}}}"
        return f"mismatch: {{joint_friction: {[float(size * m) for m in inertia]!r}}}"


KINDS = (
    Kind("payload", "payload at the flange (simulated arm only)", "% of arm mass", (5.0, 10.0, 20.0, 40.0)),
    Kind("mass", "mass error of the controller's model", "%", (-30.0, -15.0, 15.0, 30.0)),
    Kind("length", "length error of the controller's model", "%", (-10.0, -5.0, 5.0, 10.0)),
    Kind("friction", "unmodelled viscous joint friction b_i = c M_ii(q0)", "c, 1/s", (1.0, 2.0, 5.0, 10.0)),
)


# One scenario to run: its key, the folder its runs are saved under, its YAML text and the
# controllers it needs.
Case = namedtuple("Case", "key folder text controllers")


def arm_cases(out: Path, arms: Sequence[Scenario]) -> list[Case]:
    """One case per scenario of the arms table: Table 1's six controllers on it."""
    cases = []
    for s in arms:
        cases.append(Case(f"arm={s.name}", out / "arms" / s.name, dump_scenario(s), TABLE1_CONTROLLERS))
    return cases


def mismatch_cases(base: Scenario, out: Path, kinds: Sequence[Kind] = KINDS,
                   controllers: Sequence[str] = MISMATCH_CONTROLLERS
                   ) -> tuple[list[Case], dict[str, tuple[str, float]]]:
    """The baseline and one case per (kind, size); also each case's (kind, size)."""
    plant = make_model_plant(base.arm.model)
    ctx = plant.CreateDefaultContext()
    plant.SetPositions(ctx, np.asarray(base.arm.q0, dtype=float))
    arm_mass, inertia = moving_mass(plant), np.diag(plant.CalcMassMatrix(ctx))
    cases = [Case("none=0", out / "mismatch" / "none", dump_scenario(base), tuple(controllers))]
    labels = {"none=0": ("none", 0.0)}
    for kind in kinds:
        for size in kind.sizes:
            key = f"{kind.name}={size:g}"
            s = apply_overrides(base, kind.override(size, arm_mass, inertia), source=f"mismatch {key}")
            cases.append(Case(key, out / "mismatch" / key, dump_scenario(s), tuple(controllers)))
            labels[key] = (kind.name, size)
    return cases, labels


def run_cases(cases: list[Case], workers: int | None = None, force: bool = False,
              say: Callable[[str], None] = lambda _line: None) -> dict[str, dict[str, Saved]]:
    """Runs what is not saved yet; returns, per case and controller, the saved run.

    Cases with the same scenario text (the shipped seven_link arm and the no-mismatch baseline)
    share their runs.
    """
    runs = {case.key: table1_runs(case.text, case.folder, case.controllers) for case in cases}
    labels = {run.key: key for key, mine in runs.items() for run in mine}
    saved = iter(run_all([r for mine in runs.values() for r in mine], workers=workers, force=force, say=say,
                         label=lambda r: f"{labels[r.key]} {r.controller}"))
    return {key: {run.controller: next(saved) for run in mine} for key, mine in runs.items()}


def rmse_norm(summary: dict) -> float:
    """RMSE of |x - x_r| over the scoring window: sqrt of the sum of the per-axis squares."""
    return float(np.sqrt(np.sum(np.square(summary["rmse_windowed"]))))


def _rmse_norm(e: np.ndarray) -> float:
    """RMSE of |e| over the samples (columns) of e, m."""
    return float(np.sqrt(np.sum(np.square(rmse(e))))) if e.size else float("nan")


def log_scores(case: Case, run: Saved, kind: str) -> dict:
    """Scores recomputed from a saved log after the window start: the error while the human
    does not push, and for length errors the error in the controller's own kinematics."""
    s = yaml_load_typed(schema=Scenario, data=case.text)
    logs = run.log()
    keep = logs["t"] >= s.metrics.rmse_after
    quiet = keep & np.all(logs["f_e"] == 0.0, axis=0)
    scores = {"rmse_no_push": _rmse_norm((logs["x"] - logs["x_r"])[:, quiet]), "rmse_model_frame": None}
    if kind == "length":
        plant = make_model_plant(s.arm.model, length_scale=1.0 + s.mismatch.length_error_percent / 100.0)
        kin = TaskKinematics(plant, task_selection(s, plant))
        x = np.column_stack([kin.position(q) for q in logs["q"][:, keep].T])
        scores["rmse_model_frame"] = _rmse_norm(x - logs["x_r"][:, keep])
    return scores


def summary_row(summary: dict) -> dict:
    psi = summary.get("max_abs_psi") or [np.nan]
    return {
        "rmse_after_1s": rmse_norm(summary),
        "rmse_axes": " ".join(f"{v:.4e}" for v in summary["rmse_windowed"]),
        "rmse_whole_run": " ".join(f"{v:.4e}" for v in summary["rmse"]),
        "settling_time": summary.get("settling_time"),
        "max_abs_psi": float(np.max(psi)),
        "rho": summary.get("rho"),
        "assumption1_holds": summary.get("assumption1_holds"),
        "max_abs_tau": float(np.max(summary["max_abs_tau"])),
        "status": summary.get("status", "ok"),
    }


ARM_COLUMNS = ("arm", "controller", "rmse_whole_run", "rmse_axes", "rmse_after_1s", "settling_time",
               "max_abs_psi", "rho", "assumption1_holds", "max_abs_tau", "status")
MISMATCH_COLUMNS = ("kind", "size", "unit", "controller", "rmse_after_1s", "rmse_no_push", "rmse_model_frame",
                    "rmse_axes", "max_abs_psi", "rho", "assumption1_holds", "max_abs_tau", "status")


def arms_markdown(rows: list[dict]) -> str:
    lines = ["| arm | controller | RMSE per axis, whole run [m] | RMSE of abs(e) after 1 s [m] | settling [s] | "
             "max abs(Psi) / rho [m/s^2] | peak abs(tau) [N m] |", "|---|---|---|---|---|---|---|"]
    for r in rows:
        psi = f"{r['max_abs_psi']:.1f} / {r['rho']:g}" + ("" if r["assumption1_holds"] else " (fails)")
        lines.append(f"| {r['arm']} | {r['controller']} | {r['rmse_whole_run']} | {cell_text(r['rmse_after_1s'], none='')} | "
                     f"{cell_text(r['settling_time'], '.3f', none='never')} | {psi} | {r['max_abs_tau']:.0f} |")
    return "\n".join(lines) + "\n"


def mismatch_markdown(rows: list[dict], metric: str) -> str:
    """`metric` per (kind, size) and controller (with the model-frame error for lengths), and
    the ratio ctc / ftismc_bsp where both ran."""
    names = list(dict.fromkeys(r["controller"] for r in rows))
    ratio_column = "ctc" in names and "ftismc_bsp" in names
    head = " | ".join(names) + (" | ctc / ftismc_bsp" if ratio_column else "")
    lines = [f"| mismatch | size | {head} |", "|---|---|" + "---|" * (len(names) + ratio_column)]
    for kind, size, unit in dict.fromkeys((r["kind"], r["size"], r["unit"]) for r in rows):
        mine = {r["controller"]: r for r in rows if (r["kind"], r["size"]) == (kind, size)}
        cells = []
        for name in names:
            cell = cell_text(mine[name][metric], none='')
            if metric == "rmse_after_1s" and mine[name]["rmse_model_frame"] is not None:
                cell += f" (model frame {cell_text(mine[name]['rmse_model_frame'], none='')})"
            cells.append(cell)
        if ratio_column:
            cells.append(f"{mine['ctc'][metric] / mine['ftismc_bsp'][metric]:.0f}")
        lines.append(f"| {kind} | {size:g} {unit} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


ROWS_OF_FIGURE = (("rmse_after_1s", "after 1 s"), ("rmse_no_push", "after 1 s, human not pushing"))


def mismatch_figure(rows: list[dict], scenario_name: str):
    """One column per kind, RMSE against mismatch size on a log scale per controller: over the
    whole scoring window (top) and over its samples without the push (bottom)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    kinds = [k for k in KINDS if any(r["kind"] == k.name for r in rows)]
    fig, axes = plt.subplots(2, len(kinds), figsize=(4.6 * len(kinds), 8.0), sharey=True, squeeze=False)
    base = {r["controller"]: r for r in rows if r["kind"] == "none"}
    names = list(base)
    for row, (metric, window) in enumerate(ROWS_OF_FIGURE):
        for ax, kind in zip(axes[row], kinds):
            sizes = sorted({0.0, *kind.sizes})
            for k, name in enumerate(names):
                pick = {r["size"]: r for r in rows if r["kind"] == kind.name and r["controller"] == name}
                pick[0.0] = base[name]
                ax.semilogy(sizes, [pick[s][metric] for s in sizes], f"C{k}o-", ms=4, lw=1.2, label=name)
                if kind.name == "length" and row == 0:
                    frame = [pick[s]["rmse_model_frame"] if s else pick[s][metric] for s in sizes]
                    ax.semilogy(sizes, frame, f"C{k}s--", ms=3, lw=0.9, alpha=0.8, label=f"{name}, model frame")
            ax.set_xlabel(f"{kind.name} [{kind.unit}]")
            ax.set_title(f"{kind.label}\n(RMSE {window})", fontsize=9)
            ax.grid(alpha=0.3, which="both")
        axes[row, 0].set_ylabel(f"RMSE of |x - x_r| {window} [m]")
    axes[0, 0].legend(fontsize=8)
    for col, kind in enumerate(kinds):
        if kind.name == "length":
            axes[0, col].legend(fontsize=7)
    fig.suptitle(f"Tracking error against model mismatch ({scenario_name}, gains unchanged)")
    fig.tight_layout()
    return fig




def kinds_named(names: Sequence[str]) -> tuple[Kind, ...]:
    """The kinds of `names`, in KINDS' order; ValueError naming an unknown one."""
    known = {k.name for k in KINDS}
    bad = [n for n in names if n not in known]
    if bad:
        raise ValueError(f"--kinds: unknown kind of mismatch {bad[0]!r}; valid: {', '.join(sorted(known))}")
    return tuple(k for k in KINDS if k.name in set(names))


@dataclass
class MismatchStudy:
    """What `run_mismatch` wrote: the rows of each table (empty when the part was not run) and
    the files."""

    arm_rows: list[dict]
    mismatch_rows: list[dict]
    files: list[Path]
    tables: str


def run_mismatch(base: Scenario | None, out: Path, *, kinds: Sequence[Kind] = KINDS,
                 controllers: Sequence[str] = MISMATCH_CONTROLLERS, arms: Sequence[Scenario] = (),
                 workers: int | None = None, force: bool = False,
                 say: Callable[[str], None] = lambda _line: None) -> MismatchStudy:
    """The arms table on `arms` (when any) and the mismatch study on `base` (when given) into
    `out` (module docstring), every run through the run store."""
    out = Path(out)
    cases = arm_cases(out, arms)
    labels: dict[str, tuple[str, float]] = {}
    if base is not None:
        more, labels = mismatch_cases(base, out, kinds, controllers)
        cases += more
    found = run_cases(cases, workers, force, say)
    files, tables, arm_rows, rows = [], "", [], []
    for case in cases[: len(arms)]:
        for name in TABLE1_CONTROLLERS:
            arm_rows.append({"arm": case.key.split("=", 1)[1], "controller": name,
                             **summary_row(found[case.key][name].summary)})
    if arms:
        files += [atomic_write_text(out / "arms.csv", csv_text(ARM_COLUMNS, arm_rows)),
                  atomic_write_text(out / "arms.md", arms_markdown(arm_rows))]
        tables += arms_markdown(arm_rows) + "\n"
    if base is not None:
        units = {k.name: k.unit for k in KINDS} | {"none": ""}
        for case in cases:
            if case.key not in labels:
                continue
            kind, size = labels[case.key]
            for name in controllers:
                run = found[case.key][name]
                rows.append({"kind": kind, "size": size, "unit": units[kind], "controller": name,
                             **log_scores(case, run, kind), **summary_row(run.summary)})
        text = "".join(f"RMSE of |x - x_r| {window} [m]:\n\n{mismatch_markdown(rows, metric)}\n"
                       for metric, window in ROWS_OF_FIGURE)
        files += [atomic_write_text(out / "mismatch.csv", csv_text(MISMATCH_COLUMNS, rows)),
                  atomic_write_text(out / "mismatch.md", text)]
        save_figure(out / "mismatch.png", mismatch_figure(rows, base.name))
        files.append(out / "mismatch.png")
        tables += text
    return MismatchStudy(arm_rows, rows, files, tables)
