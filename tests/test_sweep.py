"""`ftismc sweep`: plans, tables, resuming after an interrupt, and the Dask backend's results
equal to the local pool's. Runs are short (0.3 s of simulated time) through the real Simulator."""

import csv

import pytest

from ftismc_drake import cli
from ftismc_drake.runs.sweep import (
    SweepSpec,
    SweepTable,
    comparable,
    load_spec,
    plan,
    run_sweep,
)
from ftismc_drake.util.validation import ConfigError

DURATION = 0.3


def small_spec(**changes) -> SweepSpec:
    spec = SweepSpec(
        controllers=["ftismc_bsp"],
        duration=DURATION,
        grid={"trajectory.radius": [0.10, 0.14]},
        random={"gains.switching.rho": "uniform(30, 50)"},
        samples=2,
        seed=7,
    )
    for key, value in changes.items():
        setattr(spec, key, value)
    return spec


def read_rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The small sweep run once, uninterrupted, on the local pool with two workers."""
    out = tmp_path_factory.mktemp("reference") / "table.csv"
    points = plan(small_spec())
    report = run_sweep(points, out, workers=2, progress=False)
    return points, out, report


def test_plan_is_the_product_of_grid_and_draws_with_typed_values():
    points = plan(small_spec(controllers=["pid", "ftismc_bsp"]))
    assert len(points) == 2 * 2 * 2
    assert len({p.run_id for p in points}) == len(points)
    first = dict(points[0].params)
    assert first["trajectory.radius"] == 0.10 and isinstance(first["gains.switching.rho"], float)
    assert 30 <= first["gains.switching.rho"] <= 50
    assert "radius: 0.1\n" in points[0].scenario_yaml
    # Same seed, more samples: the first draws are repeated exactly (sweeps extend cleanly).
    longer = plan(small_spec(samples=5))
    assert [p.run_id for p in plan(small_spec())] == [p.run_id for p in longer if p.sample < 2]


def test_plan_names_the_bad_field_before_running(tmp_path):
    with pytest.raises(ConfigError, match="gains has no field 'switchng'"):
        plan(small_spec(grid={"gains.switchng.rho": [1.0]}))
    with pytest.raises(ConfigError, match=r"human.amplitudes has 2 entries, no \[2\]"):
        plan(small_spec(grid={"human.amplitudes[2]": [1.0]}))
    with pytest.raises(ConfigError, match="gains.switching.rho: must be > 0"):
        plan(small_spec(grid={"gains.switching.rho": [-1.0]}, random={}))
    with pytest.raises(ConfigError, match="uniform"):
        plan(small_spec(random={"gains.switching.rho": "gaussian(1, 2)"}))
    spec = tmp_path / "bad.yaml"
    spec.write_text("grid: {trajectory.radius: [0.1]}\nsample: 3\n")
    with pytest.raises(ConfigError, match="sweep.sample"):
        load_spec(spec)


def test_local_table_has_one_scored_row_per_run_and_a_rerun_skips_them(reference):
    points, out, report = reference
    rows = read_rows(out)
    assert [r["run_id"] for r in rows] == [p.run_id for p in points]
    assert report.ran == len(points) and report.skipped == 0 and report.errors == 0
    for row, point in zip(rows, points):
        assert row["status"] == "ok"
        assert float(row["gains.switching.rho"]) == dict(point.params)["gains.switching.rho"]
        assert float(row["duration"]) == DURATION
        assert float(row["rmse[0]"]) > 0 and float(row["rmse[1]"]) > 0
    # The radius changes the path, so the scores differ between grid points.
    assert rows[0]["rmse[0]"] != rows[2]["rmse[0]"]
    before = out.read_bytes()
    again = run_sweep(points, out, workers=2, progress=False)
    assert again.ran == 0 and again.skipped == len(points)
    assert out.read_bytes() == before


def test_an_interrupted_sweep_resumes_and_ends_equal_to_an_uninterrupted_one(reference, tmp_path):
    points, ref_out, _ = reference
    out = tmp_path / "table.csv"
    finished = []

    def interrupt_after_two(row):
        finished.append(row["run_id"])
        if len(finished) == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_sweep(points, out, workers=1, progress=False, on_row=interrupt_after_two)
    assert [r["run_id"] for r in read_rows(out)] == finished
    assert SweepTable(out).journal.is_file()
    resumed = run_sweep(points, out, workers=2, progress=False)
    assert resumed.ran == len(points) - 2 and resumed.skipped == 2
    assert not SweepTable(out).journal.exists()
    assert comparable(read_rows(out)) == comparable(read_rows(ref_out))


def test_dask_local_cluster_gives_the_local_pools_results(reference, tmp_path):
    pytest.importorskip("distributed")
    points, ref_out, _ = reference
    out = tmp_path / "dask.csv"
    report = run_sweep(points, out, backend="dask", workers=2, progress=False)
    assert report.ran == len(points)
    assert comparable(read_rows(out)) == comparable(read_rows(ref_out))


def test_a_point_the_preflight_rejects_is_an_error_row_and_the_sweep_goes_on(tmp_path):
    # A 300 N push drives the reference out of the workspace: rejected before simulating.
    spec = small_spec(grid={"human.amplitudes[0]": [0.0, 300.0]}, random={},
                      overrides=["human: {t_on: 0.0, t_off: 0.2, ramp: 0.1}"])
    report = run_sweep(plan(spec), tmp_path / "t.csv", workers=1, progress=False)
    ok, bad = report.rows
    assert ok["status"] == "ok" and float(ok["rmse[0]"]) > 0
    assert bad["status"] == "error" and "human.amplitudes" in bad["error"]
    assert report.errors == 1


def test_cli_sweep_writes_the_table_and_reports_bad_fields(tmp_path, capsys):
    out = tmp_path / "cli.csv"
    code = cli.main(["sweep", "--controller", "pid", "--duration", str(DURATION), "--grid",
                     "gains.pid.kp=[200,300]", "--out", str(out), "--workers", "1", "--no-progress"])
    assert code == 0
    rows = read_rows(out)
    assert [float(r["gains.pid.kp"]) for r in rows] == [200.0, 300.0]
    assert "2 runs (2 run now, 0 already in the table)" in capsys.readouterr().out
    code = cli.main(["sweep", "--grid", "gains.pid.kpp=[1]", "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and "gains.pid has no field 'kpp'" in err and "Traceback" not in err


@pytest.mark.parametrize("option, text, field", [
    ("--grid", "gains.switching.rho=[20,40", "--grid gains.switching.rho: cannot read '[20,40' as YAML"),
    ("--grid", "gains.switching.rho=linspace(a, 2, 3)", "--grid gains.switching.rho: expected a number, got 'a'"),
    ("--grid", "gains.switching.rho=linspace(1, 2, 2.5)", "expected a whole number, got 2.5"),
    ("--grid", "gains.switching.rho=geomspace(1, 2)", "geomspace takes (start, stop, count)"),
    ("--grid", "gains.switching.rho", "--grid: expected FIELD=VALUES"),
    ("--random", "gains.switching.rho=choice([1, 2)", "sweep.random.gains.switching.rho: cannot read"),
    ("--random", "gains.switching.rho=uniform(1, x)", "uniform takes 2 numbers"),
])
def test_malformed_grid_and_random_values_are_one_line_and_exit_2(tmp_path, capsys, option, text, field):
    code = cli.main(["sweep", option, text, "--samples", "2", "--out", str(tmp_path / "t.csv"), "--no-progress"])
    err = capsys.readouterr().err
    assert code == 2 and field in err and "Traceback" not in err and err.count("\n") == 1, err
    assert not (tmp_path / "t.csv").exists()


@pytest.mark.parametrize("spec, field", [
    ("grid: {gains.switching.rho: [20, 40}\n", "not valid YAML at line 1"),
    ("samples: 2.5\nrandom: {gains.switching.rho: uniform(1, 2)}\n", "sweep.samples: expected a whole number"),
    ("duration: soon\n", "sweep.duration: expected a number"),
])
def test_a_malformed_spec_file_is_one_line_and_exit_2(tmp_path, capsys, spec, field):
    (tmp_path / "spec.yaml").write_text(spec)
    code = cli.main(["sweep", "--spec", str(tmp_path / "spec.yaml"), "--out", str(tmp_path / "t.csv")])
    err = capsys.readouterr().err
    assert code == 2 and field in err and err.count("\n") == 1, err
