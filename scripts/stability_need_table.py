"""The Goal's table for one arm from a map of stabilized runs and the maps that hold its `none` runs.

    python scripts/stability_need_table.py NEW_DIR BEFORE.csv [BEFORE.csv ...]

NEW_DIR is an `ftismc stability --out` folder (its stability.csv, and its runs' logs for when
lag_damping's need-driven term was engaged); the BEFORE csvs (e.g. docs/figures/stability/*.csv)
give the `none` row of each cell and the `lag_damping` row as those maps ran it. A cell's
`none` row in NEW_DIR, where there is one, is taken over the csvs'. Prints the counts before,
with the maps' lag_damping and with NEW_DIR's stabilizer, the certificates, the compliance
budget where `none` was not unstable, and the cells whose verdict changed.
"""

import sys
from pathlib import Path

import numpy as np

from ftismc_drake.studies.stability import COMPLIANCE_BUDGET, read_rows


def key(r: dict) -> tuple:
    return (r["controller"], r["sensing"], r["k_h"], r["mass"], r["damping"])


def engaged_share(folder: Path, r: dict) -> float | None:
    """Share of the logged samples in which the need-driven term was engaged (None: no log or term)."""
    name = f"{r['stabilizer']}_{r['sensing']}_{r['controller']}_kh{r['k_h']:g}_m{r['mass']:g}_b{r['damping']:g}"
    path = folder / "runs" / name / "log.npz"
    if not path.is_file():
        return None
    with np.load(path) as log:
        return float(np.mean(log["lag_need"] > 0.5)) if "lag_need" in log.files else None


def main(argv: list[str]) -> int:
    folder = Path(argv[0])
    new_rows = read_rows(folder / "stability.csv")
    before, plain = {}, {}
    for csv in argv[1:]:
        for r in read_rows(Path(csv)):
            (before if r["stabilizer"] == "none" else plain if r["stabilizer"] == "lag_damping" else {})[key(r)] = r
    before.update({key(r): r for r in new_rows if r["stabilizer"] == "none"})
    after = {key(r): r for r in new_rows if r["stabilizer"] != "none"}
    cells = sorted(after, key=str)
    missing = [c for c in cells if c not in before or c not in plain]
    if missing:
        print(f"{len(missing)} cells without a before or lag_damping row: {missing[:3]} ...")
    cells = [c for c in cells if c not in missing]

    def stable(rows: dict) -> int:
        return sum(rows[c]["verdict"] != "unstable" for c in cells)

    def held(rows: dict) -> int:
        return sum(bool(rows[c]["certified"]) for c in cells)

    def budget(rows: dict) -> tuple[int, int]:
        pairs = [c for c in cells if before[c]["verdict"] != "unstable"]
        ok = sum(rows[c]["compliance_rmse_mm"] <= COMPLIANCE_BUDGET * before[c]["compliance_rmse_mm"] for c in pairs)
        return ok, len(pairs)

    n = len(cells)
    print("| arm | cells | before: stable / unstable | maps' lag_damping | this map | certificate holds (maps', this) "
          "| compliance within 1.2x (maps', this) |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    arm = new_rows[0]["scenario"]
    (bo, bn), (no, nn) = budget(plain), budget(after)
    print(f"| {arm} | {n} | {stable(before)} / {n - stable(before)} | {stable(plain)} / {n - stable(plain)} | "
          f"{stable(after)} / {n - stable(after)} | {held(plain)}, {held(after)} | {bo} of {bn}, {no} of {nn} |")
    print("\n| controller | sensing | K_h | k_m | k_b | before | maps' lag_damping | this map | certificate | "
          "engaged share | compliance / before (maps', this) |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for c in cells:
        b, p, a = before[c], plain[c], after[c]
        share = engaged_share(folder, a)
        cost = ""
        if b["verdict"] != "unstable" and b["compliance_rmse_mm"] > 0:
            cost = f"{p['compliance_rmse_mm'] / b['compliance_rmse_mm']:.3g}, {a['compliance_rmse_mm'] / b['compliance_rmse_mm']:.3g}"
        changed = (p["verdict"] == "unstable") != (a["verdict"] == "unstable") or p["certified"] != a["certified"]
        if changed or (share or 0.0) > 0 or a["verdict"] == "unstable":
            print(f"| {c[0]} | {c[1]} | {c[2]:g} | {c[3]:g} | {c[4]:g} | {b['verdict']} | {p['verdict']} | {a['verdict']} | "
                  f"{'holds' if a['certified'] else 'fails'} | {'' if share is None else f'{share:.3f}'} | {cost} |")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
