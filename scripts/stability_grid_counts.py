"""The Goal's counts over a whole map when some of its stabilized cells were run again with an option.

    python scripts/stability_grid_counts.py MAP.csv NEW_DIR [NEW_DIR ...] [--mechanism]

MAP.csv is a whole map (e.g. docs/figures/stability/panda_need.csv: every cell with `none` and
a stabilizer); each NEW_DIR is an `ftismc stability --out` folder whose stabilized rows replace
the map's for the same cell (controller, sensing, K_h, k_m, k_b). Prints the stable cells,
certificates and compliance pairs within budget (where `none` was not unstable) before and
after the replacement, and every replaced cell whose verdict, certificate or budget changed.
With --mechanism, also the out-of-budget pairs after, each with what raised its damping in the
NEW_DIR run's log: the lag term (`lag_stiffness` times 2 tau_l above the nominal damping), the
adaptive law (`instability_index` above its critical value) or the need-driven term (`lag_need`).
"""

import sys
from pathlib import Path

import numpy as np

from ftismc_drake.studies.stability import compliance_ratio, read_rows, within_budget


def key(r: dict) -> tuple:
    return (r["controller"], r["sensing"], r["k_h"], r["mass"], r["damping"])


def counts(rows: dict, before: dict) -> tuple[int, int, int, int]:
    stable = sum(r["verdict"] != "unstable" for r in rows.values())
    held = sum(bool(r["certified"]) for r in rows.values())
    pairs = [c for c in rows if before[c]["verdict"] != "unstable"]
    ok = sum(within_budget(rows[c], before[c]) for c in pairs)
    return stable, held, ok, len(pairs)


def mechanism(folder: Path, r: dict, critical: float = 3.5) -> str:
    """What raised the damping of the stored run of row `r` (empty: no log)."""
    name = f"{r['stabilizer']}_{r['sensing']}_{r['controller']}_kh{r['k_h']:g}_m{r['mass']:g}_b{r['damping']:g}"
    path = folder / "runs" / name / "log.npz"
    if not path.is_file():
        return ""
    with np.load(path) as log:
        found = []
        if "instability_index" in log.files and np.any(log["instability_index"] > critical):
            found.append("adaptive law")
        if "lag_need" in log.files and np.any(log["lag_need"] > 0.5):
            found.append("need-driven term")
        gains = log["admittance_gains"]
        raised = np.max(gains[gains.shape[0] // 2:], axis=0) > r["damping"] * (1 + 1e-9)
        if raised.any() and not found:
            found.append("lag term")
        return ", ".join(found) or "nothing"


def main(argv: list[str]) -> int:
    show_mechanism = "--mechanism" in argv
    argv = [a for a in argv if a != "--mechanism"]
    old = read_rows(Path(argv[0]))
    before = {key(r): r for r in old if r["stabilizer"] == "none"}
    was = {key(r): r for r in old if r["stabilizer"] != "none"}
    now, source = dict(was), {}
    for folder in map(Path, argv[1:]):
        for r in read_rows(folder / "stability.csv"):
            if r["stabilizer"] != "none" and key(r) in was:
                now[key(r)], source[key(r)] = r, folder
    arm = old[0]["scenario"]
    print("| arm | cells | replaced | stable (map, now) | certificate holds (map, now) | compliance within 1.2x (map, now) |")
    print("| --- | --- | --- | --- | --- | --- |")
    (s0, h0, b0, n0), (s1, h1, b1, n1) = counts(was, before), counts(now, before)
    print(f"| {arm} | {len(was)} | {len(source)} | {s0}, {s1} | {h0}, {h1} | {b0} of {n0}, {b1} of {n1} |")
    print("\n| controller | sensing | K_h | k_m | k_b | none | map | now | compliance / none (map, now) |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for c in sorted(source, key=str):
        b, p, a = before[c], was[c], now[c]
        stable_changed = (p["verdict"] == "unstable") != (a["verdict"] == "unstable") or p["certified"] != a["certified"]
        pair = b["verdict"] != "unstable"
        if stable_changed or (pair and within_budget(p, b) != within_budget(a, b)):
            ratio = f"{compliance_ratio(p, b):.3g}, {compliance_ratio(a, b):.3g}" if pair else ""
            state = [f"{r['verdict']} ({'holds' if r['certified'] else 'fails'})" for r in (p, a)]
            print(f"| {c[0]} | {c[1]} | {c[2]:g} | {c[3]:g} | {c[4]:g} | {b['verdict']} | {state[0]} | {state[1]} | {ratio} |")
    if show_mechanism:
        print("\n| controller | sensing | K_h | k_m | k_b | compliance / none | what raised the damping |")
        print("| --- | --- | --- | --- | --- | --- | --- |")
        for c in sorted(now, key=str):
            b, a = before[c], now[c]
            if b["verdict"] != "unstable" and not within_budget(a, b):
                found = mechanism(source[c], a) if c in source else "(not rerun)"
                print(f"| {c[0]} | {c[1]} | {c[2]:g} | {c[3]:g} | {c[4]:g} | "
                      f"{compliance_ratio(a, b):.3g} | {found} |")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
