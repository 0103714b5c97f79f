"""The qp_ranking_trial tables from its rows: ``python analyse.py "rows_s*.jsonl"`` (this folder).

Each row is one of the 3 optimised candidates of an object rotation (``cand`` 0 is the shipped
choice). Prints how the QP energies go with the MuJoCo six-direction count over all candidates,
then the shares of the candidate each rule keeps, and the rule's paired difference from ``cand``
0 (percentage points, six directions in directions, with one standard error).
"""

from __future__ import annotations

import glob
import json
import sys
from collections.abc import Callable

import numpy as np

Row = dict
Rule = Callable[[list[Row]], Row]


def ranks(a: np.ndarray) -> np.ndarray:
    return np.argsort(np.argsort(a))


def rate(picks: list[Row], key: str) -> float:
    return 100.0 * float(np.mean([float(p[key]) for p in picks]))


def line(name: str, picks: list[Row]) -> str:
    six = float(np.mean([p["six"] for p in picks]))
    cols = " ".join(f"{k} {rate(picks, k):.1f}" for k in ("stable", "stable_1s", "dist"))
    return f"{name:12s} {cols} six {six:.2f} tray {rate(picks, 'tray'):.1f} opp {rate(picks, 'opp'):.1f}"


def paired(name: str, groups: list[list[Row]], rule: Rule) -> str:
    out = []
    for k in ("stable", "stable_1s", "dist", "six"):
        d = np.array([float(rule(g)[k]) - float(g[0][k]) for g in groups])
        sc = 1.0 if k == "six" else 100.0
        out.append(f"{k} {sc * d.mean():+.2f} ± {sc * d.std(ddof=1) / np.sqrt(len(d)):.2f}")
    return f"{name} - cand0 ({len(groups)}): " + ", ".join(out)


def main(pattern: str) -> None:
    rows = [json.loads(x) for f in sorted(glob.glob(pattern)) for x in open(f) if x.strip()]
    six = np.array([r["six"] for r in rows])
    print(len(rows), "candidate rows")
    for key in ("qp6", "qp32"):
        if all(key in r for r in rows):
            q = np.array([sum(r[key]) for r in rows])
            corr = np.corrcoef(ranks(-q), ranks(six))[0, 1]
            print(f"rank correlation of -sum({key}) with the six-direction count: {corr:.2f}")
    held = np.array([sum(e < 1e-3 for e in r["qp6"]) for r in rows])
    for k in range(7):
        sel = [r for r, h in zip(rows, held, strict=True) if h == k]
        if sel:
            print(f"  QP holds {k} of the 6 axes: n {len(sel):3d}  {line('', sel)}")
    by: dict[tuple, list[Row]] = {}
    for r in rows:
        by.setdefault((r["seed"], r["object"], r["rot"]), []).append(r)
    groups = [sorted(v, key=lambda r: r["cand"]) for v in by.values() if len(v) == 3]
    print(len(groups), "object rotations with 3 candidates")
    rules: dict[str, Rule] = {
        "qp6-sum": lambda g: min(g, key=lambda r: (sum(r["qp6"]), r["cand"])),
        "oracle six": lambda g: max(g, key=lambda r: (r["six"], -r["cand"])),
    }
    if all("qp32" in r for g in groups for r in g):
        rules["qp32-sum"] = lambda g: min(g, key=lambda r: (sum(r["qp32"]), r["cand"]))
    print(line("cand0", [g[0] for g in groups]))
    for name, rule in rules.items():
        print(line(name, [rule(g) for g in groups]))
        print("  " + paired(name, groups, rule))
    # Added later: fewer candidates (the first 2), and fewer of the 32 directions (every 2nd or
    # 4th), on the object rotations whose rows carry them.
    print("\nfewer candidates or directions:")
    more: dict[str, Rule] = {
        "qp6-sum, 2 candidates": lambda g: min(g[:2], key=lambda r: (sum(r["qp6"]), r["cand"]))
    }
    with32 = [g for g in groups if all("qp32" in r for r in g)]
    for step in (1, 2, 4):
        for k in (2, 3):
            more[f"qp32[::{step}] ({32 // step} directions), {k} candidates"] = (
                lambda g, s=step, k=k: min(g[:k], key=lambda r: (sum(r["qp32"][::s]), r["cand"]))
            )
    for name, rule in more.items():
        print("  " + paired(name, groups if name.startswith("qp6") else with32, rule))


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "rows_s*.jsonl")
