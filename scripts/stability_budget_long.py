"""The 2.5 s map's out-of-budget compliance pairs, judged again from longer runs of both twins.

    python scripts/stability_budget_long.py --map ARM MAP.csv [OVERRIDE.csv ...] [--map ...] \
        --long RUN.csv [RUN.csv ...] --out PREFIX

Each --map is one arm's 2.5 s map as it stands: MAP.csv a whole map (every cell with `none`
and a stabilizer), each OVERRIDE.csv a later map whose stabilized rows replace MAP.csv's for
the same cell (as scripts/stability_grid_counts.py composes them). The pairs are the map's
budget pairs (`none` not unstable) whose stabilized run costs more than COMPLIANCE_BUDGET
times the compliance RMSE of `none`. Each --long CSV is an `ftismc stability --out` table of
longer runs (e.g. --duration 10) with both stabilizers of a cell; per pair, the verdicts and
last-second speeds of both twins at both durations, the growth of `none` (last second over
the second before), the compliance ratios, and whether at the long duration the pair is a
budget pair (`none` not unstable) and within budget. Writes PREFIX.csv and PREFIX.md.
"""

import argparse
import csv
import math
from pathlib import Path

from ftismc_drake.station.scenario import CertificateConfig
from ftismc_drake.studies.stability import COMPLIANCE_BUDGET, compliance_ratio, read_rows, within_budget

CELL = ("controller", "sensing", "k_h", "mass", "damping")


def cell(r: dict) -> tuple:
    return tuple(r[k] for k in CELL)


def compose(paths: list[str]) -> tuple[dict, dict]:
    """(none rows, stabilized rows) by cell: the first CSV's, then each override's stabilized rows."""
    first = read_rows(Path(paths[0]))
    plain = {cell(r): r for r in first if r["stabilizer"] == "none"}
    stabilized = {cell(r): r for r in first if r["stabilizer"] != "none"}
    for path in paths[1:]:
        for r in read_rows(Path(path)):
            if r["stabilizer"] != "none" and cell(r) in stabilized:
                stabilized[cell(r)] = r
    return plain, stabilized


def growth(r: dict) -> float:
    before, last = r["speed_before_mm_s"], r["speed_last_mm_s"]
    return last / before if isinstance(before, float) and isinstance(last, float) and before > 0 else math.nan


def speed(r: dict) -> float:
    return r["speed_last_mm_s"] if isinstance(r["speed_last_mm_s"], float) else math.nan


def why_unstable(r: dict, bounds: CertificateConfig = CertificateConfig()) -> str:
    """Which part of the verdict's rule (runs/certificate.py `classify`, the shipped bounds)
    made row `r` unstable; empty if it is not."""
    if r["verdict"] != "unstable":
        return ""
    if r["status"] != "ok":
        return str(r["status"])
    if r["peak_speed_m_s"] > bounds.peak_speed:
        return "peak speed"
    if speed(r) > 1e3 * bounds.final_speed:
        return "final speed"
    return "growth"


def pairs(maps: list[list[str]], long_paths: list[str]) -> list[dict]:
    long_rows: dict = {}
    for path in long_paths:
        for r in read_rows(Path(path)):
            long_rows[(r["scenario"], r["stabilizer"]) + cell(r)] = r
    out = []
    for arm, *paths in maps:
        plain, stabilized = compose(paths)
        for c in sorted(stabilized, key=str):
            b, a = plain[c], stabilized[c]
            if b["verdict"] == "unstable" or within_budget(a, b):
                continue
            b10 = long_rows.get((arm, "none") + c)
            a10 = long_rows.get((arm, a["stabilizer"]) + c)
            row = {"arm": arm, **dict(zip(CELL, c)),
                   "none_2.5": b["verdict"], "none_last_2.5_mm_s": speed(b), "none_growth_2.5": growth(b),
                   "none_certified_2.5": b["certified"], "stab_2.5": a["verdict"], "stab_last_2.5_mm_s": speed(a),
                   "stab_certified_2.5": a["certified"], "ratio_2.5": compliance_ratio(a, b)}
            if b10 is None or a10 is None:
                row.update({"none_10": "not run", "stab_10": "not run"})
            else:
                budget = b10["verdict"] != "unstable"
                row.update({"none_10": b10["verdict"], "none_last_10_mm_s": speed(b10), "none_growth_10": growth(b10),
                            "none_margin_10_J": b10["passivity_margin_J"], "none_certified_10": b10["certified"],
                            "none_why_10": why_unstable(b10),
                            "stab_10": a10["verdict"], "stab_last_10_mm_s": speed(a10),
                            "stab_certified_10": a10["certified"], "ratio_10": compliance_ratio(a10, b10),
                            "budget_pair_10": budget, "within_10": budget and within_budget(a10, b10)})
            out.append(row)
    return out


FIELDS = ("arm", *CELL, "none_2.5", "none_last_2.5_mm_s", "none_growth_2.5", "none_certified_2.5", "none_10", "none_last_10_mm_s",
          "none_growth_10", "none_why_10", "none_margin_10_J", "none_certified_10", "stab_2.5", "stab_last_2.5_mm_s", "stab_certified_2.5", "stab_10",
          "stab_last_10_mm_s", "stab_certified_10", "ratio_2.5", "ratio_10", "budget_pair_10", "within_10")


def fmt(value) -> str:
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return "" if math.isnan(value) else f"{value:.3g}"
    return "" if value is None else str(value)


def write(rows: list[dict], long_name: str, prefix: Path) -> None:
    with prefix.with_suffix(".csv").open("w", newline="") as handle:
        writer = csv.DictWriter(handle, FIELDS, extrasaction="ignore")
        writer.writeheader()
        writer.writerows(rows)
    run = [r for r in rows if r["none_10"] != "not run"]
    unstable = [r for r in run if r["none_10"] == "unstable"]
    budget = [r for r in run if r["budget_pair_10"]]
    within = [r for r in budget if r["within_10"]]
    stab_unstable = [r for r in run if r["stab_10"] == "unstable"]
    reasons = sorted({r["none_why_10"] for r in unstable})
    by_reason = ", ".join(f"{sum(r['none_why_10'] == w for r in unstable)} by {w}" for w in reasons)
    lines = [f"# The 2.5 s map's out-of-budget pairs over {long_name}", "",
             f"{len(rows)} pairs out of the {COMPLIANCE_BUDGET:g}x budget at 2.5 s, {len(run)} run at {long_name}. "
             f"`none` unstable at {long_name}: **{len(unstable)} of {len(run)}** ({by_reason}; so not budget pairs there); "
             f"budget pairs at {long_name}: {len(budget)}, within budget: **{len(within)} of {len(budget)}**. "
             f"Stabilized runs unstable at {long_name}: {len(stab_unstable)}.", "",
             "Speeds: RMS over the last second (mm/s); growth: last second over the second before; "
             "ratio: compliance RMSE stabilized / none; margin: `none`'s passivity margin (J); "
             "(fails): the run's certificate fails at that duration; unstable by: the part of the verdict's rule "
             "(runs/certificate.py) that made `none` unstable.", "",
             f"| arm | controller | sensing | K_h | k_m | k_b | none 2.5 s | none growth 2.5 s | none {long_name} "
             f"| none growth {long_name} | none unstable by "
             f"| none margin {long_name} | stabilized 2.5 s | stabilized {long_name} | ratio 2.5 s | ratio {long_name} "
             f"| budget pair {long_name} | within {long_name} |",
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for r in rows:
        def state(side: str, d: str) -> str:
            v = r.get(f"{side}_{d}")
            if v == "not run":
                return v
            fails = r.get(f"{side}_certified_{d}") is False
            return f"{v} {fmt(r[f'{side}_last_{d}_mm_s'])}" + (" (fails)" if fails else "")
        lines.append(" | ".join(["", r["arm"], r["controller"], r["sensing"], f"{r['k_h']:g}", f"{r['mass']:g}",
                                 f"{r['damping']:g}", state("none", "2.5"), fmt(r["none_growth_2.5"]),
                                 state("none", "10"), fmt(r.get("none_growth_10")), fmt(r.get("none_why_10")),
                                 fmt(r.get("none_margin_10_J")),
                                 state("stab", "2.5"), state("stab", "10"), fmt(r["ratio_2.5"]),
                                 fmt(r.get("ratio_10")), fmt(r.get("budget_pair_10")), fmt(r.get("within_10")), ""]).strip())
    prefix.with_suffix(".md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--map", action="append", nargs="+", required=True, metavar="ARM CSV",
                        help="an arm's name (the CSVs' scenario), its whole map CSV, then override CSVs")
    parser.add_argument("--long", nargs="+", required=True, help="stability.csv tables of the longer runs")
    parser.add_argument("--long-name", default="10 s", help="the longer runs' duration, for the headings")
    parser.add_argument("--out", required=True, help="output prefix (PREFIX.csv, PREFIX.md)")
    args = parser.parse_args()
    write(pairs(args.map, args.long), args.long_name, Path(args.out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
