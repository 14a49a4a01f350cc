"""Spot-check harness (issue 23): plant one bug into a scratch tree of a commit and run the test
files that can see the module.

  run.py <label> <commit> <scope> <bug ids...|all>

scope: primary   = test files that import the module, or name it (keyword grep; be generous);
       secondary = test files that import a module that imports the module, not already
                   primary (run after primary survived; heavy files last);
Writes /tmp/spotcheck/results/<label>/<id>_<scope>.json; skips one already written.
One pytest process at a time, nice -n 10, 10 min wall clock per bug and scope.
"""
import json, os, re, shutil, signal, subprocess, sys, time, pathlib

sys.path.insert(0, "/tmp/spotcheck")
from pick_tests import select  # noqa: E402

ROOT = pathlib.Path("/tmp/spotcheck")
PY = "/work/main/.venv/bin/python"
WALL = 600
# Files that start two worker processes (the brief: one busy process at a time): never run.
EXCLUDED = {"test_parallel.py", "test_readme_table.py", "test_reproduce.py", "test_sweep.py"}
# The slowest files (docs/testing.md, "Time limits"): run last within a scope.
HEAVY = ["test_properties.py", "test_custom_controller.py", "test_errors.py", "test_controllers.py"]
# bug file -> (module, keyword regex for the generous grep)
MODULES = {
    "systems/stabilizers/passivity.py": r"passivity|PassivityController|PortVelocity",
    "systems/stabilizers/instability_index.py": r"instability_index|InstabilityIndex|spectral_fraction",
    "systems/stabilizers/variable_admittance.py": r"variable_admittance|VariableAdmittance|tank_step|adapt_damping|energy_tank",
    "systems/stabilizers/anti_windup.py": r"anti_windup|ClippedAcceleration",
    "systems/torque_rate_limiter.py": r"torque_rate_limiter|TorqueRateLimiter|rate_limit",
    "runs/certificate.py": r"certificate",
    "station/hardware.py": r"hardware",
    "runs/robot.py": r"runs\.robot|runs import robot|sim_robot|SimRobot|sim-robot|\bserve\b",
    "systems/contact.py": r"ContactForceReader|systems\.contact|environment\.table|table: \{",
    "runs/contact.py": r"contact_scores|runs\.contact",
    "systems/sensing/force_sensor.py": r"force_sensor|ForceTorqueSensor|low_pass_pole",
    "systems/sensing/momentum_observer.py": r"momentum_observer|MomentumObserver",
    "systems/sensing/fixed_time_observer.py": r"fixed_time_observer|FixedTimeForceObserver|ured_gains",
    "systems/sensing/external_torque.py": r"external_torque|ExternalTorqueToForce|robot_estimate",
    "systems/sensing/faults.py": r"sensing\.faults|SensorFault|FaultGuard|\bfault\b|fault\.|FAULT_",
    "systems/human_sources.py": r"human_sources|RecordedForce|ArmImpedance|HumanArmModel",
    "arms/urdf.py": r"urdf",
    "runs/compliance.py": r"compliance",
    "studies/ensemble.py": r"ensemble",
    "runs/metrics.py": r"peak_ratio|saturated_fraction|runs\.metrics",
}


def patch_target(patch: pathlib.Path) -> str:
    m = re.search(r"^\+\+\+ b/ftismc_drake/(\S+)", patch.read_text(), re.M)
    return m.group(1)


def test_files(tree: pathlib.Path, target: str, scope: str) -> list[str]:
    module = "ftismc_drake." + target[:-3].replace("/", ".")
    direct, indirect = select(tree, module)
    rx = re.compile(MODULES[target])
    named = [p.name for p in sorted((tree / "tests").glob("test_*.py")) if rx.search(p.read_text())]
    primary = [f for f in dict.fromkeys(direct + named) if f not in EXCLUDED]
    if scope == "primary":
        return primary
    rest = [f for f in indirect if f not in primary and f not in EXCLUDED]
    return [f for f in rest if f not in HEAVY] + [f for f in HEAVY if f in rest]


def scratch(label: str, commit: str) -> pathlib.Path:
    tree = ROOT / "trees" / label
    if not (tree / "ftismc_drake").exists():
        tree.mkdir(parents=True, exist_ok=True)
        archive = subprocess.run(["git", "-C", "/work/main", "archive", commit], check=True, capture_output=True).stdout
        subprocess.run(["tar", "-x", "-C", str(tree)], input=archive, check=True)
    return tree


def run_one(label: str, commit: str, scope: str, patch: pathlib.Path) -> dict:
    bug = patch.name.split("_")[0]
    out = ROOT / "results" / label / f"{bug}_{scope}.json"
    if out.exists():
        return json.loads(out.read_text())
    clean = scratch(label, commit)
    work = ROOT / "work"
    shutil.rmtree(work, ignore_errors=True)
    shutil.copytree(clean, work)
    result = {"bug": bug, "patch": patch.name, "label": label, "commit": commit, "scope": scope}
    ap = subprocess.run(["git", "apply", str(patch)], cwd=work, capture_output=True, text=True)
    if ap.returncode:
        result.update(outcome="harness_error", detail=ap.stderr.strip())
    else:
        files = test_files(work, patch_target(patch), scope)
        result["files"] = files
        if not files:
            result.update(outcome="no_files")
        else:
            cmd = ["nice", "-n", "10", PY, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", "-rfE",
                   *[f"tests/{f}" for f in files]]
            env = dict(os.environ, PYTHONPATH=str(work))
            start, cpu0 = time.time(), os.times()
            proc = subprocess.Popen(cmd, cwd=work, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                    text=True, start_new_session=True)
            try:
                text, _ = proc.communicate(timeout=WALL)
                limit = False
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                text, _ = proc.communicate()
                limit = True
            cpu1 = os.times()
            result["wall_s"] = round(time.time() - start, 1)
            result["child_cpu_s"] = round((cpu1.children_user - cpu0.children_user) + (cpu1.children_system - cpu0.children_system), 1)
            tail = text.strip().splitlines()[-30:]
            result["tail"] = tail
            failed = [l for l in text.splitlines() if l.startswith(("FAILED ", "ERROR "))]
            result["caught_by"] = failed[:3]
            if limit:
                result["outcome"] = "wall_limit"
            elif proc.returncode == 0:
                result["outcome"] = "survived"
            elif proc.returncode in (1, 2) and failed:
                result["outcome"] = "caught"
                result["timeout_fired"] = "Timeout" in text
            else:
                result["outcome"] = f"pytest_rc_{proc.returncode}"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=1))
    return result


def main() -> None:
    label, commit, scope, *ids = sys.argv[1:]
    # The same bugs as diffs against this commit's tree where it rewrote a line (make_bugs.py).
    folder = ROOT / f"bugs_{label}" if (ROOT / f"bugs_{label}").is_dir() else ROOT / "bugs"
    patches = sorted(folder.glob("*.patch"))
    if ids != ["all"]:
        patches = [p for p in patches if p.name.split("_")[0] in ids]
    for p in patches:
        r = run_one(label, commit, scope, p)
        print(time.strftime("%H:%M:%S"), r["bug"], scope, r["outcome"], r.get("wall_s"), (r.get("caught_by") or [""])[0][:150],
              flush=True)


if __name__ == "__main__":
    main()
