"""Candidate counts under the staged rule: ``python analyse_counts.py`` (this folder).

From the same rows as ``analyse.py``: for K = 2, 3, 5 and 8 candidates, the one of least summed
QP energy under the 16 ranking directions (5 mm or deeper last), judged after 60 stage-3 steps
and on the final hands; and two rules that prune twice (K candidates cut to a few after stage 2 by
the same energy, then the least after 60 steps). Each cell: share (paired difference from
candidate 0, ``force-aware``; from K = 5 after 60 steps, the rule shipped), ± one standard error;
six directions in directions.
"""

from __future__ import annotations

import numpy as np
from analyse import DEEP_MM, HERE, KEYS, candidate_groups, choose, load, se


def two_stage(stg: list[dict], k: int, keep: int) -> int:
    """Of the first ``k`` candidates keep ``keep`` by stage-2 energy, then the least after 60."""
    first = [sum(c["qp16_s0"]) + (c["depth_s0"] >= DEEP_MM) * 1e12 for c in stg[:k]]
    kept = [int(i) for i in np.argsort(first, kind="stable")[:keep]]
    return kept[choose([stg[i] for i in kept], "qp16_s60", "depth_s60")]


def main() -> None:
    staged = load(str(HERE / "rows_s*.jsonl"))
    final = load(str(HERE.parent / "candidates_trial" / "rows_s*.jsonl"))
    groups = candidate_groups(staged)
    rules: dict[str, list[dict]] = {}
    for g, cs in sorted(groups.items(), key=str):
        if len(cs) < 8 or any((*g, c) not in final for c in range(8)):
            continue
        fin = [final[(*g, c)] for c in range(8)]
        stg = [staged[(*g, c)] for c in range(8)]
        rules.setdefault("candidate 0 (force-aware)", []).append(fin[0])
        for k in (2, 3, 5, 8):
            pick = choose(stg[:k], "qp16_s60", "depth_s60")
            rules.setdefault(f"{k} candidates, after 60 steps", []).append(fin[pick])
            rules.setdefault(f"{k} candidates, final hands", []).append(
                fin[choose(fin[:k], "qp16", "depth")]
            )
        rules.setdefault("5, cut to 2 after stage 2, then 60 steps", []).append(
            fin[two_stage(stg, 5, 2)]
        )
        rules.setdefault("8, cut to 3 after stage 2, then 60 steps", []).append(
            fin[two_stage(stg, 8, 3)]
        )
    base = rules["candidate 0 (force-aware)"]
    ref = rules["5 candidates, after 60 steps"]
    print(f"{len(base)} object rotations with 8 candidates in both trials\n")
    print("| rule | " + " | ".join(KEYS) + " |")
    print("|---|" + "---|" * len(KEYS))
    for name, chosen in rules.items():
        cells = []
        for k in KEYS:
            sc = 1.0 if k == "six" else 100.0
            v = np.array([float(r[k]) for r in chosen])
            d0 = v - np.array([float(r[k]) for r in base])
            d5 = v - np.array([float(r[k]) for r in ref])
            cells.append(
                f"{v.mean() * sc:.1f} ({d0.mean() * sc:+.1f} ± {se(d0) * sc:.1f}; "
                f"{d5.mean() * sc:+.1f} ± {se(d5) * sc:.1f})"
            )
        print(f"| {name} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
