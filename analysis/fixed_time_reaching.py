"""The fixed-time claims where sigma is off zero: a reaching phase from the initial error
(control.capture_s0: false) and after torque pulses beyond rho (disturbance.pulses).

Usage:  python analysis/fixed_time_reaching.py [--n 200] [--n-fast 50] [--rates 1000,10000]
            [--controllers ismc_bsp,ftismc_singular_bsp,ftismc_bsp,ftismc_t1_bsp]
            [--duration 1.0] [--workers N] [--out results/fixed_time_reaching]

Extends analysis/fixed_time_study.py (its initial conditions, scenario and bounds are reused).

reaching: `n` starts of fixed_time_study.initial_conditions (|e(0)| log-spaced from 1e-3 m to the
    reach, random directions, seed 7), run with capture_s0 false, so sigma(0) = s(e(0), edot(0));
    t0 = 0.
pulse: `n_pulse` torque pulses added to F(q) (disturbance.pulses) on the paper's start (s(0)
    captured, sigma(0) = 0), the human push off: start 0.15 s (after the initial transient), width
    uniform in [0.02, 0.1] s, magnitude log-uniform in [30, 300] N m along a random direction
    of the two joints (seed 11); t0 = the pulse's end. The pulse drives |Psi| past rho (measured
    per case), so Assumption 1 fails while it acts and sigma leaves zero.
Measured per case, from t0: the reaching time of sigma (first time after which
max_i |sigma_i| stays within the surface's band until the end: 5e-4 m for eq 23's sigma, 0.1 m/s
for the linear and eq 12 ones, the bands of fixed_time_study), the settling time of e (band
2e-4 m), sigma(t0), max |Psi| before and after t0, the median of T1 (eq 26, nonsingular
surfaces) over [t0, t0 + T_r]. At 1 kHz every case runs (the remedy `ftismc_t1_bsp` on an evenly
spaced `n_remedy` of them); at 10 kHz an evenly spaced `n_fast` (the cost is ~10x per run).
Rows are appended to DIR/cases.csv as runs finish, so an interrupted study keeps its rows.
Verdicts: Theorem 1 (ftismc_singular_bsp) and Theorem 2 (ftismc_bsp): reaching <= T_r and
settling <= T_s + T_r + T_n, over the cases in which Assumption 1 holds after t0. ismc_bsp has no
fixed-time claim (shown against the same bounds for reference); ftismc_t1_bsp is the remedy
beyond the paper (against Theorem 2's bounds).

Writes DIR/cases.csv, DIR/summary.json, DIR/reaching.png, DIR/pulse.png, DIR/t1.png.
"""

from __future__ import annotations

import argparse
import csv
import io
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from fixed_time_study import bounds_of, initial_conditions, study_scenario  # noqa: E402

from ftismc_drake.runs.io import atomic_write_text, save_figure, write_json  # noqa: E402
from ftismc_drake.runs.metrics import settling_time  # noqa: E402
from ftismc_drake.runs.parallel import run_jobs  # noqa: E402
from ftismc_drake.station.scenario import Scenario, dump_scenario, load_scenario  # noqa: E402
from ftismc_drake.systems.controllers import LAYERS, split_name  # noqa: E402

SIGMA_BANDS = {"nonsingular": 5e-4, "linear": 0.1, "fixed_time": 0.1}
E_BAND = 2e-4
THEOREM = {"ftismc_singular_bsp": "theorem1", "ftismc_bsp": "theorem2", "ftismc_t1_bsp": "theorem2",
           "ismc_bsp": "theorem2"}


def pulse_cases(n: int, seed: int = 11) -> list[dict]:
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        width = float(rng.uniform(0.02, 0.1))
        magnitude = float(10 ** rng.uniform(np.log10(30.0), np.log10(300.0)))
        angle = rng.uniform(0, 2 * np.pi)
        out.append({"start": 0.15, "end": 0.15 + width, "magnitude": magnitude,
                    "torque": [magnitude * float(np.cos(angle)), magnitude * float(np.sin(angle))]})
    return out


def run_case(scenario_yaml: str, controller: str, case: dict) -> dict:
    """One run; returns the row of the module docstring (the worker job)."""
    from pydrake.common.yaml import yaml_load_typed

    from ftismc_drake.runs.simulate import simulate
    from ftismc_drake.runs.uncertainty import lumped_uncertainty
    from ftismc_drake.station.diagram import build_diagram
    from ftismc_drake.systems.controllers.surfaces import make_surface

    scenario = yaml_load_typed(schema=Scenario, data=scenario_yaml)
    if "q0" in case:
        scenario.arm.q0, scenario.arm.v0 = list(case["q0"]), list(case["v0"])
    t0 = 0.0
    if "torque" in case:
        scenario = yaml_load_typed(schema=Scenario, defaults=scenario, data=(
            f"disturbance: {{pulses: [{{start: {case['start']!r}, end: {case['end']!r}, "
            f"torque: {case['torque']!r}}}]}}"))
        t0 = case["end"]
    row = {"controller": controller, "rate_hz": scenario.control.rate_hz, "t0": t0}
    start = time.perf_counter()
    result = simulate(scenario, controller)
    logs = result.logs
    row["wall_s"] = time.perf_counter() - start
    failure = result.summary.get("failure")
    row["failed"] = str(failure) if failure else ""
    t = logs["t"]
    built = build_diagram(scenario, controller)
    kin = built.kinematics
    xdot = np.column_stack([kin.jacobian(q) @ v for q, v in zip(logs["q"].T, logs["v"].T)])
    e, edot = logs["x"] - logs["x_r"], xdot - logs["xdot_r"]
    kind = LAYERS[split_name(controller)[0]]
    surface = make_surface(kind, scenario.gains.surface)
    band = SIGMA_BANDS[kind]
    # Sample 0 of the logged sigma is its hold's value before the first sample: skip it.
    after = (t >= t0) & (np.arange(t.size) >= 1)
    ta = t[after] - t0
    sigma = logs["sigma"][:, after]
    _, psi = lumped_uncertainty(built, logs)
    rho = scenario.gains.switching.rho
    T_r = scenario.gains.reaching.reaching_bound(scenario.task_dim)
    window = after & (t <= t0 + T_r)
    T1 = surface.gain(e[:, window], edot[:, window])
    row.update(
        sigma_t0=float(np.max(np.abs(sigma[:, 0]))) if sigma.size else None,
        reaching=settling_time(ta, sigma, band) if not row["failed"] else None,
        settling_e=settling_time(ta, e[:, after], E_BAND) if not row["failed"] else None,
        e_t0=float(np.max(np.abs(e[:, after][:, 0]))),
        max_abs_psi_before=float(np.max(np.abs(psi[:, t < t0]))) if np.any(t < t0) else 0.0,
        max_abs_psi_after=float(np.max(np.abs(psi[:, t >= t0]))),
        median_T1=float(np.median(T1)) if T1.size else None,
        max_abs_tau=float(np.max(np.abs(logs["tau"]))),
        final_abs_e=float(np.max(np.abs(e[:, -1]))),
    )
    row["assumption1_after_t0"] = row["max_abs_psi_after"] <= rho
    row["pulse_beyond_rho"] = row["max_abs_psi_before"] > rho
    return row


COLUMNS = ("study", "case", "controller", "rate_hz", "e0_norm", "magnitude", "t0", "sigma_t0", "e_t0",
           "reaching", "settling_e", "max_abs_psi_before", "max_abs_psi_after", "assumption1_after_t0",
           "pulse_beyond_rho", "median_T1", "max_abs_tau", "final_abs_e", "failed", "wall_s")


def write_csv(path: Path, rows: list[dict]) -> None:
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, COLUMNS, extrasaction="ignore", lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: ("" if row.get(k) is None else row.get(k, "")) for k in COLUMNS})
    atomic_write_text(path, buffer.getvalue())


def verdicts(rows: list[dict], bounds: dict) -> dict:
    """Per study, rate and controller: counts against T_r and the theorem's settling bound,
    over the cases in which Assumption 1 holds after t0."""
    out = {}
    for key in sorted({(r["study"], r["rate_hz"], r["controller"]) for r in rows}):
        study, rate, name = key
        mine = [r for r in rows if (r["study"], r["rate_hz"], r["controller"]) == key]
        ok = [r for r in mine if not r["failed"] and r["assumption1_after_t0"]]
        theorem = THEOREM[name]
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


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenario", default=None)
    p.add_argument("--n", type=int, default=200, help="reaching-phase starts")
    p.add_argument("--n-pulse", type=int, default=50, help="pulse cases")
    p.add_argument("--n-fast", type=int, default=12, help="cases per study run at rates above 1 kHz")
    p.add_argument("--n-remedy", type=int, default=50, help="cases per study for ftismc_t1_bsp at 1 kHz")
    p.add_argument("--rates", default="1000,10000")
    p.add_argument("--duration", type=float, default=0.8, help="reaching runs, s")
    p.add_argument("--pulse-duration", type=float, default=1.0, help="pulse runs, s")
    p.add_argument("--studies", default="reaching,pulse")
    p.add_argument("--controllers", default="ismc_bsp,ftismc_singular_bsp,ftismc_bsp,ftismc_t1_bsp")
    p.add_argument("--workers", type=int, default=None)
    p.add_argument("--ics", default=None, metavar="START:STOP:STEP",
                   help="run only these reaching starts (indices into the n starts)")
    p.add_argument("--out", default="results/fixed_time_reaching")
    p.add_argument("--from-csv", action="store_true",
                   help="no runs: the summary and figures from DIR/cases.csv (e.g. of an interrupted study)")
    args = p.parse_args(argv)
    start = time.perf_counter()
    base = study_scenario(load_scenario(args.scenario), args.duration)
    if args.from_csv:
        return report(Path(args.out), read_rows(Path(args.out) / "cases.csv"), base, args, start)
    controllers = [c.strip() for c in args.controllers.split(",") if c.strip()]
    rates = [float(r) for r in args.rates.split(",")]
    studies = [s.strip() for s in args.studies.split(",")]
    cases = {}
    if "reaching" in studies:
        ics = initial_conditions(base, args.n, base.safety.singularity_margin)
        cases["reaching"] = [dict(ic, e0_norm=ic["target_norm"]) for ic in ics]
    keep = set(range(args.n)) if args.ics is None else set(range(args.n)[slice(*[int(v) if v else None for v in args.ics.split(":")])])
    if "pulse" in studies:
        cases["pulse"] = pulse_cases(args.n_pulse)

    def spaced(items, count):
        return set(np.unique(np.linspace(0, len(items) - 1, min(count, len(items))).round().astype(int)).tolist())

    jobs, meta = [], []
    for study, items in cases.items():
        capture = "false" if study == "reaching" else "true"
        duration = args.duration if study == "reaching" else args.pulse_duration
        for rate in rates:
            fast = rate > 1000.0
            # The preflight is off: the starts are checked by initial_conditions, the path is the paper's.
            text = dump_scenario(load_scenario_text(
                base, f"{{duration: {duration!r}, control: {{rate_hz: {rate!r}, capture_s0: {capture}}}, "
                      "safety: {preflight: false}}"))
            subset, remedy = spaced(items, args.n_fast), spaced(items, args.n_remedy)
            for i in range(len(items)):
                for name in controllers:
                    if (fast and i not in subset) or (not fast and name == "ftismc_t1_bsp" and i not in remedy):
                        continue
                    if study == "reaching" and i not in keep:
                        continue
                    jobs.append((text, name, items[int(i)]))
                    meta.append({"study": study, "case": int(i), "e0_norm": items[int(i)].get("e0_norm"),
                                 "magnitude": items[int(i)].get("magnitude")})
    # What the verdicts need most first (the paper's controllers at 1 kHz), so that an interrupted
    # study (rows are saved as they come, see --from-csv) has them.
    def priority(i: int) -> tuple:
        fast = "rate_hz: 1000.0\n" not in jobs[i][0]
        return (fast, jobs[i][1] == "ftismc_t1_bsp", meta[i]["study"] == "pulse")

    order = sorted(range(len(jobs)), key=priority)
    print(f"{len(jobs)} runs of {args.duration:g} s", flush=True)
    done: list[dict] = []
    out = Path(args.out)

    def on_done(i: int, row: dict) -> None:
        done.append(dict(row, **meta[order[i]]))
        if len(done) % 25 == 0 or len(done) == len(jobs):
            write_csv(out / "cases.csv", done)
            print(f"[{len(done)}/{len(jobs)}] elapsed {time.perf_counter() - start:.0f} s", flush=True)

    results = run_jobs(run_case, [jobs[i] for i in order], workers=args.workers, on_done=on_done)
    rows = [None] * len(jobs)
    for i, row in zip(order, results):
        rows[i] = dict(row, **meta[i])
    write_csv(out / "cases.csv", rows)
    return report(out, rows, base, args, start, runs=len(jobs))


def read_rows(path: Path) -> list[dict]:
    text_keys, bool_keys = ("study", "controller", "failed"), ("assumption1_after_t0", "pulse_beyond_rho")
    rows = []
    with open(path, newline="") as f:
        for raw in csv.DictReader(f):
            row = {}
            for k, v in raw.items():
                if k in text_keys:
                    row[k] = v
                elif k in bool_keys:
                    row[k] = v == "True"
                else:
                    row[k] = float(v) if v != "" else None
            rows.append(row)
    return rows


def report(out: Path, rows: list[dict], base: Scenario, args, start: float, runs: int | None = None) -> int:
    cases = {r["study"] for r in rows}
    bounds = bounds_of(base)
    summary = {"bounds": bounds, "sigma_bands": SIGMA_BANDS, "e_band": E_BAND, "duration_s": args.duration,
               "pulse_duration_s": args.pulse_duration, "rates_hz": sorted({r["rate_hz"] for r in rows}), "n": args.n, "n_pulse": args.n_pulse,
               "n_fast": args.n_fast, "n_remedy": args.n_remedy, "runs": runs or len(rows),
               "verdicts": verdicts(rows, bounds)}
    summary["wall_s"] = round(time.perf_counter() - start, 1)
    write_json(out / "summary.json", summary)
    if "reaching" in cases:
        save_figure(out / "reaching.png", plot_study(rows, bounds, "reaching", "e0_norm", "|e(0)| [m]", args.duration))
    if "pulse" in cases:
        save_figure(out / "pulse.png", plot_study(rows, bounds, "pulse", "magnitude", "pulse magnitude [N m]",
                                                  args.pulse_duration - 0.15))
    save_figure(out / "t1.png", plot_t1(rows, bounds))
    print(f"bounds: {', '.join(f'{k} {v:.3f} s' for k, v in bounds.items())}")
    for key, v in summary["verdicts"].items():
        print(f"{key}: judged {v['judged']}/{v['cases']} (failed {v['failed']}, A1 fails after t0 "
              f"{v['assumption1_fails_after_t0']}), reaching max {v['reaching']['max']} never {v['reaching']['never']} "
              f"-> {v['verdict_reaching']} ({v['reaching_within_T_r']}); settling max {v['settling_e']['max']} "
              f"never {v['settling_e']['never']} -> {v['verdict_settling']} ({v['settling_within_bound']}); "
              f"median T1 {v['median_T1']['median']}; {v['wall_s_per_run']:.2f} s/run")
    print(f"wrote {out} in {summary['wall_s']} s")
    return 0


def load_scenario_text(base: Scenario, overrides: str) -> Scenario:
    from pydrake.common.yaml import yaml_load_typed

    return yaml_load_typed(schema=Scenario, data=overrides, defaults=base)


if __name__ == "__main__":
    sys.exit(main())
