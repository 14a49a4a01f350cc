"""scripts/stability_adaptive_timing.py: the two sets of cells it takes from a map and how it judges a setting."""

import importlib.util
import sys

import pytest
from helpers import write_rows

from ftismc_drake.studies.stability import COMPLIANCE_BUDGET

FIELDS = ("scenario", "controller", "sensing", "stabilizer", "k_h", "mass", "damping", "verdict", "certified",
          "status", "compliance_rmse_mm")


def _script(monkeypatch):
    monkeypatch.syspath_prepend("scripts")  # it imports stability_budget_long beside it
    spec = importlib.util.spec_from_file_location("stability_adaptive_timing", "scripts/stability_adaptive_timing.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    monkeypatch.delitem(sys.modules, "stability_budget_long", raising=False)
    return module


def _row(k_h, stabilizer, verdict, rmse, sensing="truth", certified=None, scenario="arm"):
    certified = verdict != "unstable" if certified is None else certified
    return {"scenario": scenario, "controller": "ismc_bsp", "sensing": sensing, "stabilizer": stabilizer,
            "k_h": k_h, "mass": 20.0, "damping": 20.0, "verdict": verdict,
            "certified": "true" if certified else "false", "status": "ok", "compliance_rmse_mm": rmse}


def _write(path, rows):
    return write_rows(path, FIELDS, rows)


def test_a_setting_is_judged_on_the_maps_out_of_budget_and_rescued_cells(tmp_path, monkeypatch):
    module = _script(monkeypatch)
    over = COMPLIANCE_BUDGET * (1 + 1e-9)
    base = _write(tmp_path / "map.csv", [
        _row(1.0, "none", "decaying", 1.0), _row(1.0, "lag_damping", "settled", 5.0),  # out, brought in at 1.2
        _row(2.0, "none", "decaying", 1.0), _row(2.0, "lag_damping", "settled", 5.0),  # out, not rerun
        _row(3.0, "none", "unstable", 1.0), _row(3.0, "lag_damping", "settled", 9.0),  # rescued, lost
        _row(4.0, "none", "unstable", 1.0), _row(4.0, "lag_damping", "decaying", 9.0),  # rescued, loses its certificate
        _row(5.0, "none", "settled", 1.0), _row(5.0, "lag_damping", "settled", COMPLIANCE_BUDGET),  # in, leaves
        _row(6.0, "none", "unstable", 1.0), _row(6.0, "lag_damping", "unstable", 9.0),  # neither set
        _row(7.0, "none", "unstable", 1.0, "observer"), _row(7.0, "lag_damping", "settled", 9.0, "observer")])
    run = _write(tmp_path / "run.csv", [
        _row(1.0, "lag_damping", "settled", COMPLIANCE_BUDGET), _row(3.0, "lag_damping", "unstable", 1.0),
        _row(4.0, "lag_damping", "decaying", 1.0, certified=False), _row(5.0, "lag_damping", "settled", over),
        _row(5.0, "none", "settled", 100.0),  # a none row never replaces the map's
        _row(7.0, "lag_damping", "unstable", 9.0, "observer"),  # not a judged sensing
        _row(1.0, "lag_damping", "unstable", 9.0, scenario="other")])  # another arm's row
    maps = {"arm": module.arm_map([base], {"truth", "sensor"})}
    rows = {r["setting"]: r for r in module.report(maps, [("s", [run])], tmp_path / "out")}
    before, after = rows["map"], rows["s"]
    assert (before["out_pairs"], before["out_pairs_within"], before["rescued"], before["rescued_certified"]) == (2, 0, 2, 2)
    assert (before["grid_stable"], before["grid_certified"], before["grid_within"], before["grid_pairs"]) == (5, 5, 1, 3)
    assert after["rerun"] == 4 and after["out_pairs_rerun"] == 1 and after["out_pairs_within"] == 1
    assert (after["rescued_stable"], after["rescued_certified"]) == (1, 0)
    assert (after["lost_stable"], after["lost_certified"], after["lost_budget"]) == (1, 2, 1)
    assert (after["grid_stable"], after["grid_certified"], after["grid_within"], after["grid_cells"]) == (4, 3, 1, 6)
    cells = (tmp_path / "out" / "cells.md").read_text()
    assert "| arm | ismc_bsp truth 5 (20, 20) | lost | settled | settled, x 1.2 | settled, x 1.2 |" in cells
    assert "| arm | ismc_bsp truth 4 (20, 20) | rescued | unstable | decaying | decaying (fails) |" in cells
    assert "observer" not in cells and "truth 6 " not in cells


def test_longer_none_rows_replace_the_maps_and_only_the_cells_asked_are_judged(tmp_path, monkeypatch):
    module = _script(monkeypatch)
    base = _write(tmp_path / "map.csv", [
        _row(1.0, "none", "decaying", 1.0), _row(1.0, "lag_damping", "settled", 5.0),
        _row(2.0, "none", "decaying", 1.0), _row(2.0, "lag_damping", "settled", 5.0)])
    longer = _write(tmp_path / "long.csv", [_row(1.0, "none", "unstable", 2.0), _row(1.0, "lag_damping", "settled", 50.0),
                                            _row(3.0, "none", "settled", 1.0)])  # a cell not in the map: ignored
    plain, was = module.arm_map([base], {"truth"}, [longer], only={(("ismc_bsp", "truth", 1.0, 20.0, 20.0))})
    assert list(plain) == list(was) == [("ismc_bsp", "truth", 1.0, 20.0, 20.0)]
    judged = module.judge(plain, was, {})
    assert judged["out"] == [] and judged["rescued"] == list(was)  # none unstable over the longer run: rescued


def test_a_table_of_another_arm_is_refused(tmp_path, monkeypatch):
    module = _script(monkeypatch)
    base = _write(tmp_path / "map.csv", [_row(1.0, "none", "decaying", 1.0), _row(1.0, "lag_damping", "settled", 5.0)])
    other = _write(tmp_path / "other.csv", [_row(1.0, "lag_damping", "settled", 1.0, scenario="other")])
    assert module.arm_map([base, other], {"truth"})[1][("ismc_bsp", "truth", 1.0, 20.0, 20.0)]["scenario"] == "other"
    with pytest.raises(SystemExit, match="other.csv: rows of \\['other'\\], not only of the arm arm"):
        module.arm_map([base, other], {"truth"}, arm="arm")
    module.arm_map([base], {"truth"}, arm="arm")
