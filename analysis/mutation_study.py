"""Mutation study of the math modules with cosmic-ray (docs/testing.md). Slow: not part of CI.

For each studied module, cosmic-ray (`cosmic_ray.commands.init`) lists every mutant; each one is
applied to a private copy of the tree (`git archive` of a commit, so the worktree is never
touched) and that module's fast relevant tests run against it with `pytest -x`. A mutant is
killed when the tests fail or time out, and survives when they pass.

Speed on a shared 2-core machine: the runner imports pydrake, numpy, scipy and pytest once and
forks one child per mutant, so a mutant costs its tests only (a fresh child imports the mutated
package from disk; bytecode is never written, so no stale .pyc can hide a mutation).

Operators left out (stated in docs/testing.md): replacing arithmetic by bitwise, floor-division
or modulo operators, `is`/`is not` comparisons, `~`/`not` on numbers and decorator removal.
On float math these raise TypeError at the first evaluation of the line, so any test that runs
the line kills them; they would cost a third of the runtime and say nothing about the tests.

    PYTHONPATH=$PWD /work/main/.venv/bin/python analysis/mutation_study.py \
        --commit HEAD --fraction 0.25 --out analysis/mutation/after.json

--fraction samples the mutants of each module (fixed seed) when the full study does not fit the
time available; the report states the sample size.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import random
import re
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.dont_write_bytecode = True  # inherited by every forked child

REPO = Path(__file__).resolve().parents[1]

# module -> its fast relevant tests (node ids or files; a file missing from the studied commit
# is skipped, so one map serves the commit before the new tests and the one after).
LAW_TESTS = ["tests/test_laws.py", "tests/test_validation_fields.py", "tests/test_controllers.py"]
CLOSED = ["tests/test_closed_loop.py"]
SLOW_DESELECT = [
    "tests/test_controllers.py::test_every_controller_runs_in_both_modes",
    "tests/test_controllers.py::test_discrete_sign_ftismc_bsp_tracks_better_than_1mm",
]
MODULES = {
    "ftismc_drake/systems/controllers/pid.py": LAW_TESTS,
    "ftismc_drake/systems/controllers/ctc.py": LAW_TESTS,
    "ftismc_drake/systems/controllers/bsp.py": LAW_TESTS,
    "ftismc_drake/systems/controllers/surfaces.py": LAW_TESTS,
    "ftismc_drake/systems/controllers/ismc.py": LAW_TESTS + CLOSED,
    "ftismc_drake/systems/controllers/torque.py": [
        "tests/test_laws.py", "tests/test_arms.py::test_null_space_posture_torque_cannot_accelerate_the_task",
    ],
    "ftismc_drake/systems/switching.py": ["tests/test_laws.py", "tests/test_properties.py"] + CLOSED,
    "ftismc_drake/systems/task_space.py": ["tests/test_plant.py", "tests/test_laws.py"],
    "ftismc_drake/systems/trajectory.py": ["tests/test_signals.py"],
    "ftismc_drake/systems/human_force.py": ["tests/test_signals.py"],
    "ftismc_drake/systems/disturbance.py": [
        "tests/test_plant.py", "tests/test_signals.py::test_systems_check_their_parameters_at_construction",
    ],
    "ftismc_drake/systems/admittance.py": ["tests/test_signals.py", "tests/test_properties.py"],
    "ftismc_drake/runs/metrics.py": ["tests/test_metrics.py", "tests/test_errors.py::test_saturation_is_reported_per_joint"],
}

# The modules added after the paper's laws (issue 23). To study a new module, add one line:
# its path -> the test files (or node ids) that exercise it quickly, the fastest first (`-x`
# stops at the first failure, so a killed mutant costs only the tests before it); `--module
# PATH` then runs it alone. A test file that does not exist at the studied commit is skipped,
# so the same line serves the commit before the module's tests were written and the one after.
SENSING, FORMULAS = "tests/test_sensing.py", "tests/test_sensing_formulas.py"
# Whole closed-loop runs through `simulate` (seconds each alone): left to the suite; the
# formulas they rely on are pinned by the unit tests of the same modules.
SLOW_DESELECT += [
    f"{SENSING}::test_scenario_sensing_modes_report_their_force_error",
    f"{SENSING}::test_fault_stop_policy_ends_the_run_with_the_logs_kept",
    f"{SENSING}::test_fault_hold_policy_runs_on_and_reports_the_fault",
    "tests/test_human_sources.py::test_arm_model_leads_the_end_effector_towards_the_goal",
    "tests/test_human_sources.py::test_recorded_source_replays_the_shipped_trace",
    "tests/test_real_arms.py::test_ftismc_bsp_tracks_a_push_within_every_joint_limit",
    "tests/test_real_arms.py::test_sign_switching_on_the_panda_asks_for_more_than_its_wrist_limits",
]
MODULES.update({
    "ftismc_drake/systems/sensing/force_sensor.py": [
        f"{FORMULAS}::test_low_pass_pole_is_exp_of_minus_2_pi_fc_h",
        f"{FORMULAS}::test_sensor_step_response_is_one_minus_a_to_the_k_from_the_first_sample",
        f"{FORMULAS}::test_sensor_parameter_boundaries", f"{SENSING}::test_force_sensor_bias_noise_and_seed",
    ],
    "ftismc_drake/systems/sensing/momentum_observer.py": [
        f"{FORMULAS}::test_observer_gain_and_period_boundaries",
        f"{FORMULAS}::test_sampled_observer_residual_from_its_first_sample",
        f"{FORMULAS}::test_continuous_observer_residual_is_a_first_order_lag_from_zero",
        f"{SENSING}::test_coriolis_transpose_v_is_mdot_v_minus_c_v",
        f"{SENSING}::test_momentum_observer_recovers_a_known_external_force",
    ],
    "ftismc_drake/systems/sensing/faults.py": [
        f"{FORMULAS}::test_sensor_fault_window_is_closed_at_start_open_at_end",
        f"{FORMULAS}::test_sensor_fault_parameter_boundaries", f"{FORMULAS}::test_guard_classifies_on_both_sides_of_each_boundary",
        f"{FORMULAS}::test_guard_policies_sample_by_sample", f"{FORMULAS}::test_guard_parameter_checks",
        f"{SENSING}::test_guard_holds_or_decays_through_a_missing_signal",
        f"{SENSING}::test_guard_flags_saturation_and_stop_policy_stops",
    ],
    "ftismc_drake/runs/compliance.py": [
        "tests/test_compliance_formulas.py", f"{SENSING}::test_delay_and_rmse_of_a_shifted_estimate",
        f"{SENSING}::test_ideal_admittance_offset_matches_the_preflight_solution",
    ],
    "ftismc_drake/systems/human_sources.py": ["tests/test_human_source_formulas.py", "tests/test_human_sources.py"],
    "ftismc_drake/arms/urdf.py": ["tests/test_urdf_scaling.py", "tests/test_real_arms.py"],
    "ftismc_drake/studies/ensemble.py": ["tests/test_ensemble_statistics.py", "tests/test_ensemble.py"],
})
MODULES["ftismc_drake/systems/disturbance.py"] = ["tests/test_pulse_formulas.py"] + MODULES["ftismc_drake/systems/disturbance.py"] + [
    "tests/test_reaching.py::test_pulses_add_to_eq35_only_while_they_act",
    "tests/test_reaching.py::test_bad_pulses_name_the_field",
]
MODULES["ftismc_drake/runs/metrics.py"] = MODULES["ftismc_drake/runs/metrics.py"] + [
    "tests/test_real_arms.py::test_ratios_are_the_commanded_torque_and_the_rate_over_the_limits",
]

# The modules added with the stabilizers, torque-rate limiter, LCM station, table contact and
# fixed-time observer (issue 23, second round). `tests/test_new_module_formulas.py` holds the tests
# this study prompted; the loops over UDP multicast in two processes are left to the suite.
STAB, STUDY, RATE, ROBOT = ("tests/test_stabilizers.py", "tests/test_stability_study.py",
                            "tests/test_torque_rate_limiter.py", "tests/test_robot.py")
NEW = "tests/test_new_module_formulas.py"
SLOW_DESELECT += [
    f"{ROBOT}::test_sim_robot_and_serve_as_two_processes_over_udp_multicast_in_a_private_namespace",
    f"{STUDY}::test_stability_command_writes_the_map_and_resumes",
]
MODULES.update({
    "ftismc_drake/systems/stabilizers/passivity.py": [NEW, STAB, STUDY],
    "ftismc_drake/systems/stabilizers/instability_index.py": [NEW, STAB],
    "ftismc_drake/systems/stabilizers/variable_admittance.py": [NEW, STAB, STUDY],
    "ftismc_drake/systems/stabilizers/anti_windup.py": [NEW, STUDY],
    "ftismc_drake/systems/stabilizers/lag_damping.py": [STAB, STUDY],
    "ftismc_drake/systems/torque_rate_limiter.py": [NEW, RATE, f"{ROBOT}::test_station_torque_measured_is_rate_limited_from_the_gravity_hold"],
    "ftismc_drake/runs/certificate.py": [NEW, STAB],
    "ftismc_drake/station/hardware.py": [NEW, ROBOT],
    "ftismc_drake/runs/robot.py": [NEW, ROBOT],
    "ftismc_drake/systems/contact.py": [NEW, "tests/test_contact.py"],
    "ftismc_drake/runs/contact.py": [NEW, "tests/test_contact.py"],
    "ftismc_drake/systems/sensing/fixed_time_observer.py": [NEW, "tests/test_fixed_time_observer.py"],
    "ftismc_drake/systems/sensing/external_torque.py": [NEW, ROBOT],
})

EXCLUDED_OPERATORS = re.compile(
    r"_(RShift|LShift|BitOr|BitAnd|BitXor|FloorDiv|Mod|Is|IsNot|Invert|Not)$|BinaryOperator_Bit|RemoveDecorator"
)


def export_tree(commit: str, dest: Path) -> None:
    archive = subprocess.run(["git", "-C", str(REPO), "archive", commit], check=True, capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", str(dest)], input=archive, check=True)


def existing(tree: Path, tests: list[str]) -> list[str]:
    return [t for t in tests if (tree / t.split("::")[0]).is_file()]


def run_tests(tree: Path, tests: list[str], timeout: float) -> tuple[str, float]:
    """'killed' / 'survived' / 'timeout' for the tree as it is on disk now, in a forked child."""
    start = time.monotonic()
    pid = os.fork()
    if pid == 0:  # child: import the (mutated) package fresh and run the tests
        try:
            os.chdir(tree)
            sys.path.insert(0, str(tree))
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, 1)
            os.dup2(devnull, 2)
            import pytest

            args = ["-x", "-q", "-p", "no:cacheprovider", "-p", "no:randomly", *tests]
            args += [f"--deselect={d}" for d in SLOW_DESELECT]
            code = pytest.main(args)
        except BaseException:  # noqa: BLE001  (a mutant that breaks the import or pytest is killed)
            code = 3
        os._exit(int(code))
    deadline = start + timeout
    while True:
        done, status = os.waitpid(pid, os.WNOHANG)
        if done:
            code = os.waitstatus_to_exitcode(status)
            return ("survived" if code == 0 else "killed"), time.monotonic() - start
        if time.monotonic() > deadline:
            os.kill(pid, signal.SIGKILL)
            os.waitpid(pid, 0)
            return "timeout", time.monotonic() - start
        time.sleep(0.02)


def study(commit: str, fraction: float, seed: int, modules: list[str], out: Path, timeout_factor: float,
          previous: dict | None = None, sample: int | None = None) -> dict:
    import numpy  # noqa: F401  (preloaded once for every child)
    import pydrake.all  # noqa: F401
    import pytest  # noqa: F401
    import scipy.integrate  # noqa: F401
    from cosmic_ray.commands.init import init
    from cosmic_ray.mutating import use_mutation
    from cosmic_ray.plugins import get_operator
    from cosmic_ray.work_db import WorkDB, use_db
    from cosmic_ray.work_item import TestOutcome, WorkerOutcome, WorkResult

    tmp = Path(tempfile.mkdtemp(prefix="mutation_"))
    tree = tmp / "tree"
    tree.mkdir()
    export_tree(commit, tree)
    rev = subprocess.run(["git", "-C", str(REPO), "rev-parse", commit], check=True, capture_output=True, text=True).stdout.strip()
    report = {"commit": rev, "fraction": fraction, "sample": sample, "seed": seed, "modules": {}}
    os.chdir(tree)
    baselines: dict[tuple, float] = {}  # modules with the same tests share one unmutated run
    for module in modules:
        tests = existing(tree, MODULES[module])
        if tuple(tests) not in baselines:
            outcome, baselines[tuple(tests)] = run_tests(tree, tests, 1200.0)
            if outcome != "survived":
                raise SystemExit(f"{module}: the unmutated tests fail ({outcome}): {tests}")
        base_s = baselines[tuple(tests)]
        timeout = max(10.0, timeout_factor * base_s)
        db_path = tmp / (module.replace("/", "_") + ".sqlite")
        with use_db(str(db_path), WorkDB.Mode.create) as db:
            init([Path(module)], db, {})
            items = [w for w in db.pending_work_items if not EXCLUDED_OPERATORS.search(w.mutations[0].operator_name)]
            items.sort(key=lambda w: (w.mutations[0].start_pos, w.mutations[0].operator_name, w.mutations[0].occurrence))
            total = len(items)
            # A uniform draw without replacement from the module's whole (filtered) list, seeded
            # by (seed, module): the same mutants for the same code, whatever else is studied.
            if sample is not None:
                items = random.Random(f"{seed}:{module}").sample(items, min(sample, total))
            elif fraction < 1.0:
                items = random.Random(f"{seed}:{module}").sample(items, math.ceil(fraction * total))
            counts = {"killed": 0, "timeout": 0, "survived": 0}
            survivors, sampled = [], []
            if previous is not None:
                # Rerun only the earlier survivors: tests were only added since, so a mutant
                # killed then is still killed; its count carries over.
                old = previous["modules"][module]
                keep = {(s["operator"], s["occurrence"]) for s in old["survivors"]}
                items = [w for w in items if (w.mutations[0].operator_name.removeprefix("core/"), w.mutations[0].occurrence) in keep]
                counts["killed"], counts["timeout"] = old["killed"], old["timeout"]
            for w in items:
                m = w.mutations[0]
                with use_mutation(Path(module), get_operator(m.operator_name)(**(m.operator_args or {})), m.occurrence) as (
                    original, mutated,
                ):
                    if mutated is None:
                        continue
                    verdict, _ = run_tests(tree, tests, timeout)
                    line = m.start_pos[0]
                    before = original.splitlines()[line - 1].strip()
                    after = mutated.splitlines()[line - 1].strip() if mutated.count("\n") >= line - 1 else ""
                counts[verdict] += 1
                db.set_result(w.job_id, WorkResult(
                    worker_outcome=WorkerOutcome.NORMAL,
                    test_outcome=TestOutcome.SURVIVED if verdict == "survived" else TestOutcome.KILLED,
                    output=verdict,
                ))
                record = {"line": line, "operator": m.operator_name.removeprefix("core/"),
                          "occurrence": m.occurrence, "code": before, "mutant": after}
                sampled.append({**record, "verdict": verdict})
                if verdict == "survived":
                    survivors.append(record)
            n = sum(counts.values())
            score = (counts["killed"] + counts["timeout"]) / n if n else float("nan")
            report["modules"][module] = {
                "mutants_total": total, "mutants_run": n, **counts, "score": score,
                "tests": tests, "baseline_s": round(base_s, 2), "survivors": sorted(survivors, key=lambda s: s["line"]),
                "sampled": sorted(sampled, key=lambda s: s["line"]),
            }
            print(f"{module}: {n}/{total} run, killed {counts['killed']} + timeout {counts['timeout']}, "
                  f"survived {counts['survived']}: score {score:.3f}", flush=True)
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(report, indent=1) + "\n")
    return report


def kill_rate_lower_bound(killed: int, n: int, confidence: float = 0.95) -> float:
    """One-sided Clopper-Pearson lower confidence bound of the kill rate from `killed` of `n`
    sampled mutants (the beta quantile; (1 - confidence)^(1/n) when all are killed)."""
    from scipy.stats import beta

    return 0.0 if killed == 0 else float(beta.ppf(1.0 - confidence, killed, n - killed + 1))


def summarize(paths: list[Path]) -> str:
    """A markdown table of the per-module scores of one or more reports (e.g. before, after)."""
    reports = [json.loads(p.read_text()) for p in paths]
    head = "| module | " + " | ".join(f"{p.stem}: killed / run (score, 95 % lower bound)" for p in paths) + " |"
    lines = [head, "|---|" + "---|" * len(paths)]
    totals = [[0, 0] for _ in paths]
    for module in MODULES:
        cells = []
        for i, r in enumerate(reports):
            m = r["modules"].get(module)
            if m is None:
                cells.append("-")
                continue
            killed = m["killed"] + m["timeout"]
            totals[i][0] += killed
            totals[i][1] += m["mutants_run"]
            cells.append(f"{killed} / {m['mutants_run']} ({m['score']:.0%}, >= {kill_rate_lower_bound(killed, m['mutants_run']):.0%})")
        lines.append(f"| `{module.removeprefix('ftismc_drake/')}` | " + " | ".join(cells) + " |")
    lines.append("| all | " + " | ".join(f"{k} / {n} ({k / n:.0%})" if n else "-" for k, n in totals) + " |")
    return "\n".join(lines)


def main() -> None:
    global REPO
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--commit", default="HEAD", help="commit whose code and tests are studied")
    parser.add_argument("--fraction", type=float, default=1.0, help="share of each module's mutants to run")
    parser.add_argument("--sample", type=int, help="run this many mutants of each module, drawn uniformly "
                        "(overrides --fraction)")
    parser.add_argument("--seed", type=int, default=17)
    parser.add_argument("--module", action="append", help="study only these modules (repeatable)")
    parser.add_argument("--timeout-factor", type=float, default=4.0, help="mutant timeout / unmutated test time")
    parser.add_argument("--out", type=Path, default=REPO / "analysis" / "mutation" / "study.json")
    parser.add_argument("--survivors-of", type=Path, help="rerun only the survivors listed in this earlier report")
    parser.add_argument("--repo", type=Path, default=REPO, help="git repository holding --commit")
    parser.add_argument("--summarize", type=Path, nargs="+", help="print the score table of these reports and exit")
    args = parser.parse_args()
    if args.summarize:
        print(summarize(args.summarize))
        return
    REPO = args.repo.resolve()
    modules = args.module or list(MODULES)
    for m in modules:
        if m not in MODULES:
            parser.error(f"unknown module {m!r}; studied: {', '.join(MODULES)}")
    previous = json.loads(args.survivors_of.read_text()) if args.survivors_of else None
    study(args.commit, args.fraction, args.seed, modules, args.out.resolve(), args.timeout_factor, previous,
          args.sample)


if __name__ == "__main__":
    main()
