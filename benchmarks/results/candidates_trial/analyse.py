"""The candidates_trial table: ``python analyse.py`` (this folder).

Each row of ``rows_s*.jsonl`` is one of the optimised candidates of an object rotation
(``finish_trial --select all8``: every draw with keypoints, ``cand`` its rank by keypoint
energy, so candidate 0 is ``force-aware``'s choice). For K = 1 .. 8 it prints what keeping, of
the first K candidates, the one with the least summed QP energy under the ``-ranked`` methods'
16 directions (``qp16``) gives, paired against candidate 0 (percentage points, six directions in
directions, ± one standard error); then the same for the best by MuJoCo's own six-direction count
(a bound no physics-free rule reaches).
"""

from __future__ import annotations

import glob
import json
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
KEYS = ("stable", "stable_1s", "dist", "six", "tray", "opp")


def main() -> None:
    rows = [json.loads(x) for f in sorted(glob.glob(str(HERE / "rows_s*.jsonl"))) for x in open(f)]
    by: dict[tuple, list[dict]] = {}
    for r in rows:
        by.setdefault((r["seed"], r["object"], r["rot"]), []).append(r)
    groups = [sorted(v, key=lambda r: r["cand"]) for v in by.values()]
    full = [g for g in groups if len(g) == 8]
    print(f"{len(groups)} object rotations, {len(full)} with 8 candidates (the rest: fewer draws")
    print("with keypoints); K counts the candidates there are\n")

    def report(name: str, pick) -> None:
        picks = [pick(g) for g in groups]
        cols = []
        for k in KEYS:
            d = np.array([float(p[k]) - float(g[0][k]) for p, g in zip(picks, groups, strict=True)])
            sc = 1.0 if k == "six" else 100.0
            mean = sc * np.mean([float(p[k]) for p in picks])
            cols.append(
                f"{k} {mean:.1f} ({sc * d.mean():+.1f} ± {sc * d.std(ddof=1) / np.sqrt(len(d)):.1f})"
            )
        print(f"{name:14s} " + ", ".join(cols))

    report("candidate 0", lambda g: g[0])
    for k in range(2, 9):
        report(
            f"qp16, K = {k}", lambda g, k=k: min(g[:k], key=lambda r: (sum(r["qp16"]), r["cand"]))
        )
    for k in (3, 8):
        report(f"MuJoCo, K = {k}", lambda g, k=k: max(g[:k], key=lambda r: (r["six"], -r["cand"])))


if __name__ == "__main__":
    main()
