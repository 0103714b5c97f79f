"""The staged_ranking_trial table: ``python analyse.py`` (this folder).

Joins the rows of this folder (``rows_s*.jsonl``: each candidate's QP energies under the 16 ranking
directions and deepest vertex after stage 2 and after some stage-3 steps) to the stored outcomes of
the same candidates in ``../candidates_trial`` (their fully optimised hands, PyBullet and MuJoCo).
For the first K = 5 candidates of every object rotation it keeps the one of least summed energy,
candidates 5 mm or deeper last, judged at each stage, and prints its outcome, paired against
candidate 0 (``force-aware``) and against the rule judged on the final hands (``-ranked``), with
one standard error; six directions in directions.
"""

from __future__ import annotations

import glob
import json
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
KEYS = ("stable", "stable_1s", "dist", "six", "tray", "opp")
K = 5
DEEP_MM = 5.0


def load(pattern: str) -> dict[tuple, dict]:
    rows = [json.loads(x) for f in sorted(glob.glob(pattern)) for x in open(f) if x.strip()]
    return {(r["seed"], r["object"], r["rot"], r["cand"]): r for r in rows}


def candidate_groups(rows: dict[tuple, dict]) -> dict[tuple, list[int]]:
    """``(seed, object, rot)`` -> the candidate indices ``rows`` (keyed as ``load``) hold for it."""
    groups: dict[tuple, list[int]] = {}
    for key in rows:
        groups.setdefault(key[:3], []).append(key[3])
    return groups


def se(d: np.ndarray) -> float:
    """One standard error of the mean of ``d``."""
    return float(d.std(ddof=1) / np.sqrt(len(d)))


def choose(cands: list[dict], qp: str, depth: str) -> int:
    total = [sum(c[qp]) for c in cands]
    deep = [c[depth] >= DEEP_MM for c in cands]
    return int(np.lexsort((total, deep))[0])


def main() -> None:
    staged = load(str(HERE / "rows_s*.jsonl"))
    final = load(str(HERE.parent / "candidates_trial" / "rows_s*.jsonl"))
    groups = candidate_groups(staged)
    stages = sorted({int(k[6:]) for r in staged.values() for k in r if k.startswith("qp16_s")})
    rules: dict[str, list[dict]] = {"candidate 0 (force-aware)": [], "final hands (-ranked)": []}
    rules |= {f"after stage 2 + {s} stage-3 steps": [] for s in stages}
    agree = {s: 0 for s in stages}
    n = 0
    for g, cs in sorted(groups.items(), key=str):
        if len(cs) < K or any((*g, c) not in final for c in range(K)):
            continue
        for c in range(K):  # the same candidate in both trials
            assert staged[(*g, c)]["draw"] == final[(*g, c)]["draw"]
            e0, e1 = staged[(*g, c)]["kp_energy"], final[(*g, c)]["kp_energy"]
            assert abs(e0 - e1) <= 1e-3 * (1.0 + abs(e1)), (g, c, e0, e1)  # another CPU's rounding
        n += 1
        fin = [final[(*g, c)] for c in range(K)]
        stg = [staged[(*g, c)] for c in range(K)]
        rules["candidate 0 (force-aware)"].append(fin[0])
        best = choose(fin, "qp16", "depth")
        rules["final hands (-ranked)"].append(fin[best])
        for s in stages:
            pick = choose(stg, f"qp16_s{s}", f"depth_s{s}")
            rules[f"after stage 2 + {s} stage-3 steps"].append(fin[pick])
            agree[s] += pick == best
    print(f"{n} object rotations with {K} candidates in both trials\n")
    print("| rule | " + " | ".join(KEYS) + " | same choice as final |")
    print("|---|" + "---|" * (len(KEYS) + 1))
    base0 = rules["candidate 0 (force-aware)"]
    basef = rules["final hands (-ranked)"]
    for name, chosen in rules.items():
        cells = []
        for k in KEYS:
            v = np.array([float(r[k]) for r in chosen])
            scale = 1.0 if k == "six" else 100.0
            d0 = v - np.array([float(r[k]) for r in base0])
            df = v - np.array([float(r[k]) for r in basef])
            cells.append(
                f"{v.mean() * scale:.1f} ({d0.mean() * scale:+.1f} ± {se(d0) * scale:.1f}; "
                f"{df.mean() * scale:+.1f} ± {se(df) * scale:.1f})"
            )
        s = name.split("+ ")[-1].split(" ")[0]
        same = f"{agree[int(s)] / n * 100:.0f} %" if name.startswith("after") else ""
        print(f"| {name} | " + " | ".join(cells) + f" | {same} |")
    print("\nEach cell: share (paired difference from candidate 0; from the final-hand rule).")


if __name__ == "__main__":
    main()
