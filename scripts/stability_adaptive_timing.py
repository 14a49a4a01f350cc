"""Settings of the adaptive law judged on the map's cells: the budget it costs, the cells it rescues.

    python scripts/stability_adaptive_timing.py --map ARM MAP.csv [OVERRIDE.csv ...] [--map ...] \
        --setting NAME RUN.csv [RUN.csv ...] [--setting ...] [--sensing truth,sensor] \
        [--none ARM RUN.csv ...] [--only-rerun] --out DIR

Each --map is one arm's map as it stands (MAP.csv a whole map, each OVERRIDE.csv a later map
whose stabilized rows replace MAP.csv's, as scripts/stability_budget_long.py composes them),
restricted to the --sensing cells. Two sets of cells per arm come from it: the out-of-budget
pairs (`none` not unstable, the stabilized run above COMPLIANCE_BUDGET times its compliance
RMSE) and the rescued cells (`none` unstable, the stabilized run not). Each --setting is a name
and the `ftismc stability` tables of stabilized runs with that setting (any arms, told apart by
their `scenario`); their rows replace the map's for the same cell. Per setting and arm: the
out-of-budget pairs now within budget, the rescued cells still stable and still certified, the
cells lost (stable or certified in the map, not now; a pair within budget in the map, not now),
and the arm's grid counts with the setting's rows in place. Writes DIR/summary.md, DIR/cells.md
(every cell of the two sets and every lost one, per setting) and DIR/summary.csv.

For longer runs: --map with the longer runs of today's settings as overrides, each --none an
arm's longer `none` runs (their rows replace the map's `none` rows of those cells), and
--only-rerun, which judges only the cells the first setting ran (the rest keep the map's
duration, so their grid counts would mix durations).
"""

import argparse
import csv
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from stability_budget_long import cell, compose  # noqa: E402  (the same composition of a map)

from ftismc_drake.studies.stability import COMPLIANCE_BUDGET, compliance_ratio, read_rows, within_budget  # noqa: E402


def stable(r: dict) -> bool:
    return r["verdict"] != "unstable"


def arm_map(paths: list[str], sensings: set[str], none_paths: list[str] = (), only: set | None = None,
            arm: str | None = None) -> tuple[dict, dict]:
    if arm is not None:  # compose keys rows by cell alone: another arm's table would replace this arm's rows
        for path in [*paths, *none_paths]:
            others = {r["scenario"] for r in read_rows(Path(path))} - {arm}
            if others:
                raise SystemExit(f"{path}: rows of {sorted(others)}, not only of the arm {arm}")
    plain, stabilized = compose(paths)
    for path in none_paths:
        plain.update({cell(r): r for r in read_rows(Path(path)) if r["stabilizer"] == "none" and cell(r) in plain})
    keep = {c for c in stabilized if c[1] in sensings and (only is None or c in only)}
    return {c: plain[c] for c in keep}, {c: stabilized[c] for c in keep}


def judge(plain: dict, was: dict, rerun: dict) -> dict:
    """One setting on one arm: `rerun` the setting's stabilized rows by cell (a subset of `was`)."""
    now = {**was, **{c: r for c, r in rerun.items() if c in was}}
    pairs = [c for c in was if stable(plain[c])]
    out = [c for c in pairs if not within_budget(was[c], plain[c])]
    rescued = [c for c in was if not stable(plain[c]) and stable(was[c])]
    lost_stable = [c for c in was if stable(was[c]) and not stable(now[c])]
    lost_certified = [c for c in was if was[c]["certified"] and not now[c]["certified"]]
    lost_budget = [c for c in pairs if within_budget(was[c], plain[c]) and not within_budget(now[c], plain[c])]
    return {"now": now, "rerun": sorted(set(rerun) & set(was), key=str), "out": out, "rescued": rescued,
            "out_rerun": [c for c in out if c in rerun], "out_within": [c for c in out if within_budget(now[c], plain[c])],
            "rescued_rerun": [c for c in rescued if c in rerun],
            "rescued_stable": [c for c in rescued if stable(now[c])],
            "rescued_certified": [c for c in rescued if stable(now[c]) and now[c]["certified"]],
            "lost_stable": lost_stable, "lost_certified": lost_certified, "lost_budget": lost_budget,
            "grid": (sum(stable(r) for r in now.values()), sum(bool(r["certified"]) for r in now.values()),
                     sum(within_budget(now[c], plain[c]) for c in pairs), len(pairs), len(now))}


def name(c: tuple) -> str:
    return f"{c[0]} {c[1]} {c[2]:g} ({c[3]:g}, {c[4]:g})"


def entry(r: dict, plain: dict) -> str:
    text = f"{r['verdict']}{'' if r['certified'] else ' (fails)'}"
    return f"{text}, x {compliance_ratio(r, plain):.3g}" if stable(plain) else text


SUMMARY = ("setting", "arm", "rerun", "out_pairs", "out_pairs_rerun", "out_pairs_within", "rescued", "rescued_rerun",
           "rescued_stable", "rescued_certified", "lost_stable", "lost_certified", "lost_budget",
           "grid_stable", "grid_certified", "grid_within", "grid_pairs", "grid_cells")


def report(maps: dict, settings: list[tuple[str, list[str]]], out: Path) -> list[dict]:
    rows, judged = [], {}
    for setting, paths in [("map", [])] + settings:
        runs: dict = {}
        for path in paths:
            for r in read_rows(Path(path)):
                if r["stabilizer"] != "none":
                    runs.setdefault(r["scenario"], {})[cell(r)] = r
        for arm, (plain, was) in maps.items():
            j = judged[setting, arm] = judge(plain, was, runs.get(arm, {}))
            rows.append(dict(zip(SUMMARY, (setting, arm, len(j["rerun"]), len(j["out"]), len(j["out_rerun"]),
                                           len(j["out_within"]), len(j["rescued"]), len(j["rescued_rerun"]),
                                           len(j["rescued_stable"]), len(j["rescued_certified"]),
                                           len(j["lost_stable"]), len(j["lost_certified"]), len(j["lost_budget"]),
                                           *j["grid"]))))
    out.mkdir(parents=True, exist_ok=True)
    with (out / "summary.csv").open("w", newline="") as handle:
        writer = csv.DictWriter(handle, SUMMARY)
        writer.writeheader()
        writer.writerows(rows)
    lines = ["# Settings of the adaptive law on the map's cells", "",
             f"Out-of-budget pairs: `none` not unstable, the map's stabilized run above {COMPLIANCE_BUDGET:g}x its "
             "compliance RMSE. Rescued: `none` unstable, the map's stabilized run not. Lost: stable (certified; a pair "
             "within budget) in the map, not with the setting. Grid: the arm's cells with the setting's rows in place "
             "of the map's (stable, certified, pairs within budget).", "",
             "| setting | arm | cells rerun | out-of-budget pairs within budget | rescued still stable | rescued still "
             "certified | lost: stable, certified, budget | grid: stable, certified, within budget |",
             "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for r in rows:
        lines.append(f"| {r['setting']} | {r['arm']} | {r['rerun']} | {r['out_pairs_within']} of {r['out_pairs']} "
                     f"({r['out_pairs_rerun']} rerun) | {r['rescued_stable']} of {r['rescued']} ({r['rescued_rerun']} "
                     f"rerun) | {r['rescued_certified']} of {r['rescued']} | {r['lost_stable']}, {r['lost_certified']}, "
                     f"{r['lost_budget']} | {r['grid_stable']}, {r['grid_certified']}, {r['grid_within']} of "
                     f"{r['grid_pairs']} ({r['grid_cells']} cells) |")
    (out / "summary.md").write_text("\n".join(lines) + "\n")
    names = [s for s, _ in settings]
    detail = ["# The cells, per setting", "",
              "Entries: the stabilized run's verdict, (fails) where its certificate fails, and for a budget pair its "
              "compliance RMSE over `none`'s; a setting's entry is the map's where that setting did not rerun the cell.",
              "", "| arm | cell | set | none | map | " + " | ".join(names) + " |",
              "| --- | --- | --- | --- | --- | " + " | ".join("---" for _ in names) + " |"]
    for arm, (plain, was) in maps.items():
        base = judged["map", arm]
        lost = {c for s in names for k in ("lost_stable", "lost_certified", "lost_budget") for c in judged[s, arm][k]}
        for c in sorted(set(base["out"]) | set(base["rescued"]) | lost, key=str):
            kind = "out" if c in base["out"] else "rescued" if c in base["rescued"] else "lost"
            detail.append(f"| {arm} | {name(c)} | {kind} | {plain[c]['verdict']} | {entry(was[c], plain[c])} | "
                          + " | ".join(entry(judged[s, arm]["now"][c], plain[c]) for s in names) + " |")
    (out / "cells.md").write_text("\n".join(detail) + "\n")
    print("\n".join(lines))
    return rows


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--map", action="append", nargs="+", required=True, metavar="ARM CSV",
                        help="an arm's name (the CSVs' scenario), its whole map CSV, then override CSVs")
    parser.add_argument("--setting", action="append", nargs="+", default=[], metavar="NAME CSV",
                        help="a setting's name, then the stability.csv tables of its stabilized runs")
    parser.add_argument("--none", action="append", nargs="+", default=[], metavar="ARM CSV",
                        help="an arm's name, then tables whose `none` rows replace the map's for their cells")
    parser.add_argument("--only-rerun", action="store_true", help="judge only the cells the first setting ran")
    parser.add_argument("--sensing", default="truth,sensor", help="the map's sensings judged (comma-separated)")
    parser.add_argument("--out", required=True, help="output folder")
    args = parser.parse_args()
    sensings = set(args.sensing.split(","))
    nones = {arm: paths for arm, *paths in args.none}
    only = None
    if args.only_rerun and args.setting:
        only = {}
        for path in args.setting[0][1:]:
            for r in read_rows(Path(path)):
                only.setdefault(r["scenario"], set()).add(cell(r))
    maps = {arm: arm_map(paths, sensings, nones.get(arm, []), None if only is None else only.get(arm, set()), arm)
            for arm, *paths in args.map}
    report(maps, [(s, paths) for s, *paths in args.setting], Path(args.out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
