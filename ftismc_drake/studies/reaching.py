"""The fixed-time claims where sigma is off zero, on any scenario (`ftismc reaching`,
docs/reproduction.md "The fixed-time claims where sigma is off zero"): a reaching phase from the
initial error (control.capture_s0: false) and after torque pulses beyond rho
(disturbance.pulses). The starts, the study scenario and the bounds are shared with
analysis/fixed_time_study.py (the settling study with s(0) captured).

reaching: `n` starts of `initial_conditions` (|e(0)| log-spaced from 1e-3 m to the reach, random
    directions, seed 7), run with capture_s0 false, so sigma(0) = s(e(0), edot(0)); t0 = 0.
pulse: `n_pulse` torque pulses added to F(q) (disturbance.pulses) on the scenario's start (s(0)
    captured, sigma(0) = 0), the human push off: start 0.15 s (after the initial transient),
    width uniform in [0.02, 0.1] s, magnitude log-uniform in [30, 300] N m along a random
    direction of the joints (seed 11); t0 = the pulse's end. The pulse drives |Psi| past rho
    (measured per case), so Assumption 1 fails while it acts and sigma leaves zero.
Measured per case, from t0: the reaching time of sigma (first time after which max_i |sigma_i|
stays within the surface's band until the end: 5e-4 m for eq 23's sigma, 0.1 m/s for the linear
and eq 12 ones), the settling time of e (band 2e-4 m), sigma(t0), max |Psi| before and after t0,
the median of T1 (eq 26, nonsingular surfaces) over [t0, t0 + T_r]. At the scenario's rate (or
1 kHz and below) every case runs (the remedy `ftismc_t1_bsp` on an evenly spaced `n_remedy` of
them); at faster rates an evenly spaced `n_fast` (the cost grows with the rate).
Verdicts: Theorem 1 (ftismc_singular_*) and Theorem 2 (the other layers): reaching <= T_r and
settling <= T_s + T_r + T_n, over the cases in which Assumption 1 holds after t0. ismc_bsp has
no fixed-time claim (shown against Theorem 2's bounds for reference); ftismc_t1_bsp is the
remedy beyond the paper (against Theorem 2's bounds).

Every run is a run of the store (runs/store.py, with its log) in
OUT/runs/<study>/<rate>hz/<case>/<controller>/, and its row is kept beside it (row.json, with the
run's key), so an interrupted study resumes where it stopped. Writes OUT/cases.csv,
OUT/summary.json and (unless `figures` is off) OUT/reaching.png, OUT/pulse.png and OUT/t1.png.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from ftismc_drake.arms.plant import make_model_plant
from ftismc_drake.runs import store
from ftismc_drake.runs.io import atomic_write_text, save_figure, write_json
from ftismc_drake.runs.log import RunLog
from ftismc_drake.runs.metrics import settling_time
from ftismc_drake.runs.uncertainty import lumped_uncertainty
from ftismc_drake.station.diagram import build_diagram, desired_trajectory, task_selection
from ftismc_drake.station.preflight import arm_reach
from ftismc_drake.station.scenario import Scenario, apply_overrides, dump_scenario
from ftismc_drake.systems.controllers import LAYERS, split_name
from ftismc_drake.systems.controllers.surfaces import make_surface
from ftismc_drake.systems.task_space import AXIS_INDEX, TaskKinematics, smallest_singular_value
from ftismc_drake.util.formatting import csv_text
from ftismc_drake.util.validation import ConfigError

SIGMA_BANDS = {"nonsingular": 5e-4, "linear": 0.1, "fixed_time": 0.1}
E_BAND = 2e-4
STUDIES = ("reaching", "pulse")
CONTROLLERS = ("ismc_bsp", "ftismc_singular_bsp", "ftismc_bsp", "ftismc_t1_bsp")
REMEDY = "ftismc_t1_bsp"
PULSE_START, PULSE_WIDTH = 0.15, (0.02, 0.1)
ROW = "row.json"


def theorem_of(controller: str) -> str:
    """The theorem whose bounds a controller is judged against: Theorem 1 for the fixed-time
    surface (eq 12), Theorem 2 for the others (ismc's linear surface has no claim: shown
    against Theorem 2's bounds for reference)."""
    return "theorem1" if LAYERS[split_name(controller)[0]] == "fixed_time" else "theorem2"


def study_scenario(base: Scenario, duration: float) -> Scenario:
    """The scenario without the human push, with the task origin pinned (so x_d and x_r are the
    scenario's path whatever q(0) is)."""
    plant = make_model_plant(base.arm.model)
    origin = [float(v) for v in task_selection(base, plant).origin]
    overrides = (f"duration: {duration!r}\n"
                 f"human: {{amplitudes: {[0.0] * base.task_dim}}}\n"
                 f"arm: {{task_origin: {origin}}}\n")
    return apply_overrides(base, overrides, source="the fixed-time study")


def initial_conditions(scenario: Scenario, n: int, min_singular: float, seed: int = 7) -> list[dict]:
    """n reachable, nonsingular (q0, v0) with |e0| log-spaced from 1e-3 m to the arm's reach."""
    from pydrake.multibody.inverse_kinematics import InverseKinematics
    from pydrake.solvers import Solve

    plant = make_model_plant(scenario.arm.model)
    task = task_selection(scenario, plant)
    kin = TaskKinematics(plant, task)
    q_paper = np.asarray(scenario.arm.q0, dtype=float)
    ref0 = desired_trajectory(scenario).evaluate(0.0)
    d = task.dim
    x_r0, xdot_r0 = ref0[:d], ref0[d : 2 * d]
    _, reach = arm_reach(kin, q_paper)  # the sum of the link lengths
    frame = plant.GetFrameByName(task.frame)
    rows = [AXIS_INDEX[a] for a in task.axes]  # world axes of the task coordinates
    rng = np.random.default_rng(seed)
    out = []
    for norm in np.logspace(-3, np.log10(reach), n):
        for attempt in range(200):
            direction = rng.normal(size=d)
            direction /= np.linalg.norm(direction)
            target = x_r0 + norm * direction
            lower, upper = np.full(3, -np.inf), np.full(3, np.inf)
            lower[rows] = upper[rows] = target + np.asarray(task.origin)
            ik = InverseKinematics(plant)
            ik.AddPositionConstraint(frame, np.asarray(task.point), plant.world_frame(), lower, upper)
            prog = ik.get_mutable_prog()
            prog.AddQuadraticErrorCost(np.eye(q_paper.size), q_paper, ik.q())
            prog.SetInitialGuess(ik.q(), q_paper)
            result = Solve(prog)
            if not result.is_success():
                continue
            q0 = result.GetSolution(ik.q())
            if np.linalg.norm(kin.position(q0) - target) > 1e-6:  # SNOPT feasibility tolerance
                continue
            J = kin.jacobian(q0)
            if smallest_singular_value(J) < min_singular:
                continue
            speed = 10 ** rng.uniform(-3, 0)
            w = rng.normal(size=d)
            xdot0 = xdot_r0 + speed * w / np.linalg.norm(w)
            v0 = np.linalg.lstsq(J, xdot0, rcond=None)[0]
            out.append({"target_norm": float(norm), "attempts": attempt + 1,
                        "q0": [float(v) for v in q0], "v0": [float(v) for v in v0]})
            break
        else:
            raise RuntimeError(f"no reachable nonsingular start at |e0| = {norm:.3g} m")
    return out


def bounds_of(scenario: Scenario) -> dict:
    """T_n (BSP, Section 3.4), T_s1 (eq 12_2), T_s2 (eq 23_1), T_r (eq 22 / 28_5) and the two
    theorems' settling bounds, s, from the scenario's gains."""
    g, N = scenario.gains, scenario.task_dim
    T_n, T_r = g.bsp.settling_bound(), g.reaching.reaching_bound(N)
    T_s1, T_s2 = g.surface.fixed_time_bound(), g.surface.nonsingular_bound()
    return {"T_n": T_n, "T_r": T_r, "T_s1": T_s1, "T_s2": T_s2,
            "theorem1": T_s1 + T_r + T_n, "theorem2": T_s2 + T_r + T_n}


def pulse_cases(n: int, seed: int = 11, joints: int = 2) -> list[dict]:
    """n torque pulses (module docstring), seeded; on two joints the direction is an angle."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        width = float(rng.uniform(*PULSE_WIDTH))
        magnitude = float(10 ** rng.uniform(np.log10(30.0), np.log10(300.0)))
        if joints == 2:
            angle = rng.uniform(0, 2 * np.pi)
            direction = np.array([np.cos(angle), np.sin(angle)])
        else:
            direction = rng.normal(size=joints)
            direction /= np.linalg.norm(direction)
        out.append({"start": PULSE_START, "end": PULSE_START + width, "magnitude": magnitude,
                    "torque": [magnitude * float(v) for v in direction]})
    return out


def verdicts(rows: list[dict], bounds: dict) -> dict:
    """Per study, rate and controller: counts against T_r and the theorem's settling bound,
    over the cases in which Assumption 1 holds after t0."""
    out = {}
    for key in sorted({(r["study"], r["rate_hz"], r["controller"]) for r in rows}):
        study, rate, name = key
        mine = [r for r in rows if (r["study"], r["rate_hz"], r["controller"]) == key]
        ok = [r for r in mine if not r["failed"] and r["assumption1_after_t0"]]
        theorem = theorem_of(name)
        bound = bounds[theorem]

        def stats(values):
            fin = [v for v in values if v is not None]
            return {"max": max(fin) if fin else None, "median": float(np.median(fin)) if fin else None,
                    "never": len(values) - len(fin)}

        reach = [r["reaching"] for r in ok]
        settle = [r["settling_e"] for r in ok]
        within_r = sum(v is not None and v <= bounds["T_r"] for v in reach)
        within_s = sum(v is not None and v <= bound for v in settle)
        out[f"{study} {rate:g} Hz {name}"] = {
            "study": study, "rate_hz": rate, "controller": name, "theorem": theorem, "bound_s": bound,
            "cases": len(mine), "failed": sum(bool(r["failed"]) for r in mine),
            "assumption1_fails_after_t0": sum(not r["assumption1_after_t0"] for r in mine if not r["failed"]),
            "pulse_beyond_rho": sum(bool(r.get("pulse_beyond_rho")) for r in mine) if study == "pulse" else None,
            "judged": len(ok), "reaching": stats(reach), "settling_e": stats(settle),
            "reaching_within_T_r": within_r, "settling_within_bound": within_s,
            "verdict_reaching": "holds" if ok and within_r == len(ok) else "fails",
            "verdict_settling": "holds" if ok and within_s == len(ok) else "fails",
            "median_T1": stats([r["median_T1"] for r in ok]),
            "max_abs_tau": max((r["max_abs_tau"] for r in ok), default=None),
            "wall_s_per_run": float(np.median([r["wall_s"] for r in mine])),
        }
    return out


def plot_study(rows: list[dict], bounds: dict, study: str, xkey: str, xlabel: str, duration: float):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rates = sorted({r["rate_hz"] for r in rows if r["study"] == study})
    names = list(dict.fromkeys(r["controller"] for r in rows))
    fig, axes = plt.subplots(2, len(rates), figsize=(6.5 * len(rates), 9), squeeze=False, sharey=True)
    for j, rate in enumerate(rates):
        for i, (key, title, bound_key) in enumerate((("reaching", "reaching time of sigma", "T_r"),
                                                     ("settling_e", "settling time of e (2e-4 m)", "theorem2"))):
            ax = axes[i, j]
            for k, name in enumerate(names):
                mine = [r for r in rows if r["study"] == study and r["rate_hz"] == rate
                        and r["controller"] == name and not r["failed"]]
                for holds, face in ((True, f"C{k}"), (False, "none")):
                    g = [r for r in mine if r["assumption1_after_t0"] == holds]
                    done = [r for r in g if r[key] is not None]
                    if done:
                        ax.semilogx([r[xkey] for r in done], [max(r[key], 1e-3) for r in done], "o", ms=3.5,
                                    mfc=face, mec=f"C{k}", alpha=0.7,
                                    label=f"{name}{'' if holds else ', A1 fails after t0'} ({len(done)})")
                    late = [r[xkey] for r in g if r[key] is None]
                    if late:
                        ax.semilogx(late, [duration] * len(late), "x", color=f"C{k}", ms=6,
                                    label=f"{name}: never within the run ({len(late)})")
            ax.axhline(bounds["T_r"], color="k", ls=":", label=f"T_r = {bounds['T_r']:.3f} s")
            ax.axhline(bounds["theorem2"], color="k", ls="--", label=f"T_s + T_r + T_n = {bounds['theorem2']:.3f} s")
            ax.set_yscale("log")
            ax.set_ylim(8e-4, duration * 1.5)
            ax.set_title(f"{study}: {title}, {rate:g} Hz")
            ax.set_xlabel(xlabel)
            ax.grid(alpha=0.3, which="both")
            ax.legend(fontsize=6, loc="lower right")
        axes[0, j].set_ylabel("time after t0 [s]")
    fig.tight_layout()
    return fig


def plot_t1(rows: list[dict], bounds: dict):
    """Reaching time against the median T1 over [t0, t0 + T_r] for the nonsingular layers."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 5))
    for k, name in enumerate(("ftismc_bsp", "ftismc_t1_bsp")):
        for m, study in (("o", "reaching"), ("^", "pulse")):
            g = [r for r in rows if r["controller"] == name and r["study"] == study and r["rate_hz"] == 1000.0
                 and not r["failed"] and r["median_T1"] is not None]
            ax.loglog([max(r["median_T1"], 1e-6) for r in g],
                      [r["reaching"] if r["reaching"] is not None else 2.0 for r in g], m, ms=3.5,
                      color=f"C{k}", alpha=0.6, label=f"{name}, {study} ({len(g)})")
    ax.axhline(bounds["T_r"], color="k", ls=":", label=f"T_r = {bounds['T_r']:.3f} s")
    ax.set_xlabel("median T1 over [t0, t0 + T_r] (eq 26)")
    ax.set_ylabel("reaching time of sigma [s] (never: plotted at 2)")
    ax.set_title("Why the nonsingular layer misses T_r: sigma_dot = T1 (Xi u_s + Psi)")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7)
    fig.tight_layout()
    return fig




# ---- the runs --------------------------------------------------------------------------------


@dataclass(frozen=True)
class Job:
    """One run of the study: which study, case and rate, its start or pulse (`case`: q0, v0 or
    start, end, torque), the controller and the store's run."""

    study: str
    index: int
    rate_hz: float
    case: dict
    controller: str
    run: store.Run


def case_scenario(base: Scenario, case: dict) -> tuple[Scenario, float]:
    """The scenario of one case and its t0 (module docstring)."""
    if "q0" in case:
        return apply_overrides(base, f"arm: {{q0: {list(case['q0'])!r}, v0: {list(case['v0'])!r}}}",
                               source="a reaching start"), 0.0
    pulse = (f"disturbance: {{pulses: [{{start: {case['start']!r}, end: {case['end']!r}, "
             f"torque: {case['torque']!r}}}]}}")
    return apply_overrides(base, pulse, source="a torque pulse"), float(case["end"])


def _spaced(count: int, items: int) -> set[int]:
    return set(np.unique(np.linspace(0, items - 1, min(count, items)).round().astype(int)).tolist())


def plan(base: Scenario, out: Path, *, studies: Sequence[str] = STUDIES, controllers: Sequence[str] = CONTROLLERS,
         rates: Sequence[float] | None = None, n: int = 200, n_pulse: int = 50, n_fast: int = 12, n_remedy: int = 50,
         duration: float = 0.8, pulse_duration: float = 1.0, ics: slice | None = None) -> list[Job]:
    """The study's runs (module docstring) at `rates` (default the scenario's control.rate_hz);
    `ics` picks a slice of the reaching starts."""
    study_base = study_scenario(base, duration)
    rates = [float(base.control.rate_hz)] if not rates else [float(r) for r in rates]
    items = {}
    if "reaching" in studies:
        starts = initial_conditions(study_base, n, study_base.safety.singularity_margin)
        items["reaching"] = [dict(ic, e0_norm=ic["target_norm"]) for ic in starts]
    if "pulse" in studies:
        items["pulse"] = pulse_cases(n_pulse, joints=len(base.arm.q0))
    keep = set(range(n)) if ics is None else set(range(n)[ics])
    jobs = []
    for study, cases in items.items():
        capture = "false" if study == "reaching" else "true"
        length = duration if study == "reaching" else pulse_duration
        for rate in rates:
            fast = rate > 1000.0
            # The preflight is off: the starts are checked by initial_conditions.
            scenario = apply_overrides(study_base, f"{{duration: {length!r}, control: {{rate_hz: {rate!r}, "
                                                   f"capture_s0: {capture}}}, safety: {{preflight: false}}}}",
                                       source=f"the {study} study")
            subset, remedy = _spaced(n_fast, len(cases)), _spaced(n_remedy, len(cases))
            for i, case in enumerate(cases):
                if study == "reaching" and i not in keep:
                    continue
                text = dump_scenario(case_scenario(scenario, case)[0])
                for name in controllers:
                    if (fast and i not in subset) or (not fast and name == REMEDY and i not in remedy):
                        continue
                    folder = Path(out) / "runs" / study / f"{rate:g}hz" / f"{i:03d}" / name
                    jobs.append(Job(study, i, rate, case, name, store.Run(text, name, folder)))
    return jobs


def case_row(job: Job, summary: dict, built_of: Callable[[Scenario, str], object]) -> dict:
    """The row of one finished run (module docstring), from its saved log."""
    from pydrake.common.yaml import yaml_load_typed

    scenario = yaml_load_typed(schema=Scenario, data=job.run.scenario_yaml)
    t0 = float(job.case["end"]) if "torque" in job.case else 0.0
    row = {"study": job.study, "case": job.index, "controller": job.controller, "rate_hz": job.rate_hz, "t0": t0,
           "e0_norm": job.case.get("e0_norm"), "magnitude": job.case.get("magnitude"),
           "wall_s": summary.get("wall_s", float("nan")), "failed": str(summary.get("failure") or "")}
    if summary.get("status") == store.STATUS_REJECTED:
        return dict(row, assumption1_after_t0=False, pulse_beyond_rho=False)
    logs = RunLog.load(job.run.folder / store.LOG)
    t = logs["t"]
    built = built_of(scenario, job.controller)
    kin = built.kinematics
    xdot = np.column_stack([kin.jacobian(q) @ v for q, v in zip(logs["q"].T, logs["v"].T)])
    e, edot = logs["x"] - logs["x_r"], xdot - logs["xdot_r"]
    kind = LAYERS[split_name(job.controller)[0]]
    surface = make_surface(kind, scenario.gains.surface)
    # Sample 0 of the logged sigma is its hold's value before the first sample: skip it.
    after = (t >= t0) & (np.arange(t.size) >= 1)
    ta = t[after] - t0
    sigma = logs["sigma"][:, after]
    _, psi = lumped_uncertainty(built, logs)
    T_r = scenario.gains.reaching.reaching_bound(scenario.task_dim)
    window = after & (t <= t0 + T_r)
    T1 = surface.gain(e[:, window], edot[:, window])
    ok = not row["failed"]
    row.update(
        sigma_t0=float(np.max(np.abs(sigma[:, 0]))) if sigma.size else None,
        reaching=settling_time(ta, sigma, SIGMA_BANDS[kind]) if ok else None,
        settling_e=settling_time(ta, e[:, after], E_BAND) if ok else None,
        e_t0=float(np.max(np.abs(e[:, after][:, 0]))) if after.any() else None,
        max_abs_psi_before=float(np.max(np.abs(psi[:, t < t0]))) if np.any(t < t0) else 0.0,
        max_abs_psi_after=float(np.max(np.abs(psi[:, t >= t0]))) if np.any(t >= t0) else 0.0,
        median_T1=float(np.median(T1)) if T1.size else None,
        max_abs_tau=float(np.max(np.abs(logs["tau"]))),
        final_abs_e=float(np.max(np.abs(e[:, -1]))),
    )
    rho = scenario.gains.switching.rho
    row["assumption1_after_t0"] = row["max_abs_psi_after"] <= rho
    row["pulse_beyond_rho"] = row["max_abs_psi_before"] > rho
    return row


def saved_row(job: Job) -> dict | None:
    """The row kept beside a run, if it was made from the run saved there now."""
    try:
        kept = json.loads((job.run.folder / ROW).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return kept.get("row") if isinstance(kept, dict) and kept.get(store.KEY) == job.run.key else None


COLUMNS = ("study", "case", "controller", "rate_hz", "e0_norm", "magnitude", "t0", "sigma_t0", "e_t0",
           "reaching", "settling_e", "max_abs_psi_before", "max_abs_psi_after", "assumption1_after_t0",
           "pulse_beyond_rho", "median_T1", "max_abs_tau", "final_abs_e", "failed", "wall_s")


@dataclass
class ReachingStudy:
    """What `run_reaching` wrote: the rows, the bounds, the verdicts (`verdicts`), the runs made
    and reused, and the files."""

    rows: list[dict]
    bounds: dict
    verdicts: dict
    ran: int
    reused: int
    files: list[Path]


def run_reaching(base: Scenario, out: Path, jobs: Sequence[Job], *, workers: int | None = None, force: bool = False,
                 duration: float = 0.8, pulse_duration: float = 1.0, figures: bool = True,
                 say: Callable[[str], None] = lambda _line: None) -> ReachingStudy:
    """Runs `jobs` (`plan`) through the store, makes each row from its saved log (or reuses the
    row kept beside it), and writes the tables and figures into `out` (module docstring)."""
    start = time.perf_counter()
    out = Path(out)
    label = {job.run.key: f"{job.study} {job.rate_hz:g} Hz case {job.index} {job.controller}" for job in jobs}
    # The paper's controllers at the scenario's rate first, so an interrupted study has them.
    priority = {job.run.key: (job.rate_hz > 1000.0, job.controller == REMEDY, job.study == "pulse") for job in jobs}
    saved = store.run_all([j.run for j in jobs], workers=workers, force=force, keep_going=True, say=say,
                          label=lambda run: label[run.key], order=lambda run: priority[run.key])
    built: dict[tuple[str, str], object] = {}

    def built_of(scenario: Scenario, controller: str):
        # The kinematics and the model for Psi depend on the arm and the task, not on the case.
        key = (scenario.arm.model, controller)
        if key not in built:
            built[key] = build_diagram(scenario, controller)
        return built[key]

    rows = []
    for job, s in zip(jobs, saved):
        row = None if force or not s.reused else saved_row(job)
        if row is None:
            row = case_row(job, s.summary, built_of)
            if s.summary.get("status") != store.STATUS_REJECTED:
                write_json(job.run.folder / ROW, {store.KEY: job.run.key, "row": row})
        rows.append(row)
    bounds = bounds_of(study_scenario(base, duration))
    result = ReachingStudy(rows, bounds, verdicts(rows, bounds), sum(not s.reused for s in saved),
                           sum(s.reused for s in saved), [])
    summary = {"bounds": bounds, "sigma_bands": SIGMA_BANDS, "e_band": E_BAND, "duration_s": duration,
               "pulse_duration_s": pulse_duration, "rates_hz": sorted({r["rate_hz"] for r in rows}),
               "runs": len(rows), "ran": result.ran, "reused": result.reused, "verdicts": result.verdicts,
               "wall_s": round(time.perf_counter() - start, 1)}
    result.files += [atomic_write_text(out / "cases.csv", csv_text(COLUMNS, rows, float_spec=None)),
                     write_json(out / "summary.json", summary)]
    studies = {r["study"] for r in rows} if figures else set()
    if "reaching" in studies:
        result.files.append(save_figure(out / "reaching.png", plot_study(rows, bounds, "reaching", "e0_norm",
                                                                         "|e(0)| [m]", duration)))
    if "pulse" in studies:
        result.files.append(save_figure(out / "pulse.png", plot_study(rows, bounds, "pulse", "magnitude",
                                                                      "pulse magnitude [N m]",
                                                                      pulse_duration - PULSE_START)))
    if figures and any(r["controller"] in ("ftismc_bsp", REMEDY) for r in rows):
        result.files.append(save_figure(out / "t1.png", plot_t1(rows, bounds)))
    return result


def verdict_lines(result: ReachingStudy) -> list[str]:
    """The verdicts, one line per study, rate and controller."""
    lines = [f"bounds: {', '.join(f'{k} {v:.3f} s' for k, v in result.bounds.items())}"]
    for key, v in result.verdicts.items():
        lines.append(f"{key}: judged {v['judged']}/{v['cases']} (failed {v['failed']}, A1 fails after t0 "
                     f"{v['assumption1_fails_after_t0']}), reaching max {v['reaching']['max']} never "
                     f"{v['reaching']['never']} -> {v['verdict_reaching']} ({v['reaching_within_T_r']}); settling max "
                     f"{v['settling_e']['max']} never {v['settling_e']['never']} -> {v['verdict_settling']} "
                     f"({v['settling_within_bound']}); median T1 {v['median_T1']['median']}; "
                     f"{v['wall_s_per_run']:.2f} s/run")
    return lines


def check_controllers(names: Sequence[str]) -> list[str]:
    """Controllers with a sliding-mode layer (the study measures sigma), or a ConfigError."""
    for name in names:
        if split_name(name)[0] is None:
            raise ConfigError("--controllers", f"{name} has no sliding-mode layer (sigma); give ismc_* or ftismc_* "
                                               "controllers")
    return list(names)
