"""Per map folder (`ftismc stability --out DIR`): cells stable / unstable before and after each
stabilizer, certificates held, and the compliance cost where the loop was stable without it.

    python scripts/stability_counts.py DIR [DIR ...]

Reads DIR/stability.csv (docs/stability.md's count tables are this script's output).
"""

import sys
from pathlib import Path

from ftismc_drake.studies.stability import compliance_costs, read_rows


def counts(rows: list[dict]) -> list[str]:
    lines = []
    for st in dict.fromkeys(r["stabilizer"] for r in rows):
        mine = [r for r in rows if r["stabilizer"] == st]
        stable = sum(r["verdict"] != "unstable" for r in mine)
        held = sum(bool(r["certified"]) for r in mine)
        lines.append(f"| {rows[0]['scenario']} | {st} | {len(mine)} | {stable} | {len(mine) - stable} | {held} |")
    return lines


def main(folders: list[str]) -> int:
    print("| scenario | stabilizer | cells | stable | unstable | certificate holds |")
    print("| --- | --- | --- | --- | --- | --- |")
    every = []
    for folder in folders:
        rows = read_rows(Path(folder) / "stability.csv")
        every.append(rows)
        print("\n".join(counts(rows)))
    print("\n| scenario | controller | sensing | K_h | k_m | k_b | stabilizer | compliance ratio | within budget | after: verdict, certificate |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for rows in every:
        # Keyed by the admittance too: a map of several admittances has one pair per (k_m, k_b).
        after = {(r["controller"], r["sensing"], r["k_h"], r["mass"], r["damping"], r["stabilizer"]): r for r in rows}
        for c in compliance_costs(rows):
            r = after[(c["controller"], c["sensing"], c["k_h"], c["mass"], c["damping"], c["stabilizer"])]
            print(f"| {c['scenario']} | {c['controller']} | {c['sensing']} | {c['k_h']:g} | {c['mass']:g} | {c['damping']:g} | {c['stabilizer']} | "
                  f"{c['ratio']:.3g} | {c['within_budget']} | {r['verdict']}, {'holds' if r['certified'] else 'fails'} |")
    # Where the unstabilized run diverges, does its certificate fail? (it must)
    for rows in every:
        bad = [r for r in rows if r["stabilizer"] == "none" and r["verdict"] == "unstable" and r["certified"]]
        if bad:
            print(f"{rows[0]['scenario']}: {len(bad)} unstable cells whose certificate holds (should be none)")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
