"""scripts/stability_budget_long.py: which pairs it lists and how it judges them from longer runs."""

import importlib.util

import pytest
from helpers import write_rows

from ftismc_drake.studies.stability import COMPLIANCE_BUDGET

FIELDS = ("scenario", "controller", "sensing", "stabilizer", "k_h", "mass", "damping", "verdict", "certified",
          "status", "speed_before_mm_s", "speed_last_mm_s", "peak_speed_m_s", "passivity_margin_J",
          "compliance_rmse_mm")


def _script():
    spec = importlib.util.spec_from_file_location("stability_budget_long", "scripts/stability_budget_long.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _row(k_h, stabilizer, verdict, rmse, before=10.0, last=8.0, peak=0.3, status="ok", margin=0.0):
    return {"scenario": "arm", "controller": "ismc_bsp", "sensing": "truth", "stabilizer": stabilizer,
            "k_h": k_h, "mass": 20.0, "damping": 20.0, "verdict": verdict,
            "certified": "false" if verdict == "unstable" else "true", "status": status,
            "speed_before_mm_s": before, "speed_last_mm_s": last, "peak_speed_m_s": peak,
            "passivity_margin_J": margin, "compliance_rmse_mm": rmse}


def _write(path, rows):
    return write_rows(path, FIELDS, rows)


def test_pairs_are_the_maps_out_of_budget_pairs_judged_again(tmp_path):
    module = _script()
    over = COMPLIANCE_BUDGET * (1 + 1e-9)
    base = _write(tmp_path / "map.csv", [
        _row(1.0, "none", "decaying", 1.0), _row(1.0, "lag_damping", "settled", COMPLIANCE_BUDGET),  # at the budget: in
        _row(2.0, "none", "decaying", 1.0), _row(2.0, "lag_damping", "settled", 1.0),  # in, until the override
        _row(3.0, "none", "unstable", 1.0), _row(3.0, "lag_damping", "settled", 50.0),  # not a pair
        _row(4.0, "none", "settled", 1.0, last=1.0), _row(4.0, "lag_damping", "settled", 5.0)])
    override = _write(tmp_path / "override.csv", [_row(2.0, "lag_damping", "settled", over),
                                                  _row(4.0, "none", "settled", 100.0)])  # none rows never replace
    long = _write(tmp_path / "long.csv", [
        _row(2.0, "none", "unstable", 2.0, before=10.0, last=10.5), _row(2.0, "lag_damping", "settled", 2.0),
        _row(4.0, "none", "decaying", 10.0, before=10.0, last=9.9), _row(4.0, "lag_damping", "settled", 12.0)])
    rows = module.pairs([["arm", base, override]], [long])
    assert [r["k_h"] for r in rows] == [2.0, 4.0]
    unstable, stable = rows
    assert unstable["none_10"] == "unstable" and unstable["none_why_10"] == "growth"
    assert unstable["none_growth_10"] == pytest.approx(1.05)
    assert not unstable["budget_pair_10"] and not unstable["within_10"]
    assert stable["ratio_2.5"] == pytest.approx(5.0) and stable["ratio_10"] == pytest.approx(1.2)
    assert stable["budget_pair_10"] and stable["within_10"]


def test_why_unstable_names_the_part_of_the_verdicts_rule():
    why = _script().why_unstable
    assert why(_row(1.0, "none", "decaying", 1.0)) == ""
    assert why(_row(1.0, "none", "unstable", 1.0, status="reflex")) == "reflex"
    assert why(_row(1.0, "none", "unstable", 1.0, peak=1.01)) == "peak speed"
    assert why(_row(1.0, "none", "unstable", 1.0, peak=1.0, last=201.0)) == "final speed"
    assert why(_row(1.0, "none", "unstable", 1.0, peak=1.0, last=200.0, before=150.0)) == "growth"
