"""Paired comparison of two ``tune_synth.py`` row files (same objects, rotations and seeds):
``python analyse.py rows_base_s300.jsonl rows_w1_s300.jsonl`` (this folder). Prints, per score,
the mean of each and the paired difference (second minus first, one standard error), and how many
grasps differ at all (a changed choice of candidate changes the displacement)."""

from __future__ import annotations

import json
import sys

import numpy as np


def load(path: str) -> dict[tuple, dict]:
    rows = [json.loads(x) for x in open(path) if x.strip()]
    return {(r["object"], r["rot"]): r for r in rows}


def main(first: str, second: str) -> None:
    a, b = load(first), load(second)
    keys = sorted(set(a) & set(b))
    changed = sum(abs(a[k]["disp"] - b[k]["disp"]) > 1e-9 for k in keys)
    print(f"{len(keys)} paired grasps, {changed} of them different")
    for k in ("stable", "stable_1s", "dist", "six", "tray", "opp", "depth", "sec"):
        x = np.array([float(a[q][k]) for q in keys])
        y = np.array([float(b[q][k]) for q in keys])
        d, sc = y - x, (1.0 if k in ("six", "depth", "sec") else 100.0)
        se = d.std(ddof=1) / np.sqrt(len(d))
        print(
            f"{k:10s} {sc * x.mean():7.2f} {sc * y.mean():7.2f}  {sc * d.mean():+.2f} ± {sc * se:.2f}"
        )


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
