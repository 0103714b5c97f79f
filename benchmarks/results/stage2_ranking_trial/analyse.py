"""The stage2_ranking_trial tables: ``python analyse.py`` (this folder).

Joins this trial's rows (``rows_*.jsonl``: each candidate's QP energies on its stage-2 hand) with
``../qp_ranking_trial/rows_s*.jsonl`` (the same candidates' final hands: their scores and QP
energies) by seed, object, rotation and candidate, checks that both trials made the same
candidates (draw and keypoint energy), and prints, for each rule choosing one of the 3, its shares
and its paired difference from candidate 0 (the shipped ``force-aware``'s choice).
"""

from __future__ import annotations

import glob
import json
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "qp_ranking_trial"))

from analyse import line, paired  # noqa: E402  (../qp_ranking_trial/analyse.py)


def main() -> None:
    final = {
        (r["seed"], r["object"], r["rot"], r["cand"]): r
        for f in sorted(glob.glob(str(HERE.parent / "qp_ranking_trial" / "rows_s*.jsonl")))
        for r in map(json.loads, open(f))
    }
    stage2 = [json.loads(x) for f in sorted(glob.glob(str(HERE / "rows_*.jsonl"))) for x in open(f)]
    by: dict[tuple, list[dict]] = {}
    for s in stage2:
        key = (s["seed"], s["object"], s["rot"], s["cand"])
        f = final[key]
        assert f["draw"] == s["draw"] and abs(f["kp_energy"] - s["kp_energy"]) < 1e-6, key
        by.setdefault(key[:3], []).append(f | {"qp16_s2": s["qp16_s2"]})
    groups = [sorted(v, key=lambda r: r["cand"]) for v in by.values() if len(v) == 3]
    print(len(groups), "object rotations with 3 candidates, all matching the final rows")
    q2 = np.array([sum(r["qp16_s2"]) for g in groups for r in g])
    six = np.array([r["six"] for g in groups for r in g])
    rk = lambda a: np.argsort(np.argsort(a))  # noqa: E731
    print(f"rank correlation of -sum(stage-2 qp16) with the six-direction count: "
          f"{np.corrcoef(rk(-q2), rk(six))[0, 1]:.2f}")  # fmt: skip
    rules = {
        "final qp6": lambda g: min(g, key=lambda r: (sum(r["qp6"]), r["cand"])),
        "stage-2 qp16": lambda g: min(g, key=lambda r: (sum(r["qp16_s2"]), r["cand"])),
    }
    print(line("cand0", [g[0] for g in groups]))
    for name, rule in rules.items():
        print(line(name, [rule(g) for g in groups]))
        print("  " + paired(name, groups, rule))
    with32 = [g for g in groups if all("qp32" in r for r in g)]
    print(f"\nseeds with qp32 ({len(with32)} object rotations):")
    rules32 = {
        "final qp32": lambda g: min(g, key=lambda r: (sum(r["qp32"]), r["cand"])),
        "stage-2 qp16": rules["stage-2 qp16"],
    }
    print(line("cand0", [g[0] for g in with32]))
    for name, rule in rules32.items():
        print(line(name, [rule(g) for g in with32]))
        print("  " + paired(name, with32, rule))
    agree = np.mean(
        [rules["stage-2 qp16"](g)["cand"] == rules["final qp6"](g)["cand"] for g in groups]
    )
    print(f"\nstage-2 choice = final qp6 choice in {100 * agree:.1f} % of object rotations")


if __name__ == "__main__":
    main()
