"""The keypoint_directions_trial table: ``python analyse.py`` (this folder).

Joins the rows of this folder (``rows_s*.jsonl``: each draw's keypoint energy and the stability
energies of its keypoints, ``kp16``, and of every contact part's cluster, ``parts16``, under the 16
ranking directions) to the stored outcomes of the same draws in ``../candidates_trial`` (their
fully optimised hands, PyBullet and MuJoCo). Each rule keeps one of the 8 draws of an object
rotation before any optimisation; its outcome is printed paired against the draw of least keypoint
energy (``force-aware``, candidate 0), with one standard error; six directions in directions.
The ``-ranked`` reference (5 final hands, the QP under 16 directions, 5 mm deep last) is the
optimised one, for scale.
"""

from __future__ import annotations

import glob
import json
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
KEYS = ("stable", "stable_1s", "dist", "six", "tray", "opp")
DEEP_MM = 5.0


def load(pattern: str, key: str) -> dict[tuple, dict]:
    rows = [json.loads(x) for f in sorted(glob.glob(pattern)) for x in open(f) if x.strip()]
    return {(r["seed"], r["object"], r["rot"], r[key]): r for r in rows}


def se(d: np.ndarray) -> float:
    """One standard error of the mean of ``d``."""
    return float(d.std(ddof=1) / np.sqrt(len(d)))


def least(rows: list[dict], score) -> dict:
    """The row of least ``score``, ties to the first (the keypoint-energy order)."""
    return rows[int(np.argmin([score(r) for r in rows]))]


def main() -> None:
    mine = load(str(HERE / "rows_s*.jsonl"), "draw")
    final = load(str(HERE.parent / "candidates_trial" / "rows_s*.jsonl"), "draw")
    groups: dict[tuple, list[int]] = {}
    for key in final:
        groups.setdefault(key[:3], []).append(key[3])
    rules: dict[str, list[dict]] = {}
    n = 0
    for g, draws in sorted(groups.items(), key=str):
        if any((*g, d) not in mine for d in draws):
            continue
        for d in draws:
            e0, e1 = mine[(*g, d)]["kp_energy"], final[(*g, d)]["kp_energy"]
            assert abs(e0 - e1) <= 1e-3 * (1.0 + abs(e1)), (g, d, e0, e1)  # another CPU's rounding
        n += 1
        fin = sorted((final[(*g, d)] for d in draws), key=lambda r: r["cand"])  # energy order
        both = [(f, mine[(*g, f["draw"])]) for f in fin]
        pick = {
            "least keypoint energy (force-aware)": fin[0],
            "least summed kp16": least(both, lambda p: sum(p[1]["kp16"]))[0],
            "least summed parts16": least(both, lambda p: sum(p[1]["parts16"]))[0],
            "least kp energy + summed kp16": least(
                both, lambda p: p[1]["kp_energy"] + sum(p[1]["kp16"])
            )[0],
            "least summed parts16 of the 3 least-energy": least(
                both[:3], lambda p: sum(p[1]["parts16"])
            )[0],
            "least summed kp16 of the 3 least-energy": least(both[:3], lambda p: sum(p[1]["kp16"]))[
                0
            ],
            "-ranked: 5 final hands, qp16 (optimised)": least(
                fin[:5], lambda r: (r["depth"] >= DEEP_MM) * 1e12 + sum(r["qp16"])
            ),
        }
        for name, r in pick.items():
            rules.setdefault(name, []).append(r)
    print(f"{n} object rotations with all their draws in both trials\n")
    print("| rule (one of 8 draws) | " + " | ".join(KEYS) + " | same draw as force-aware |")
    print("|---|" + "---|" * (len(KEYS) + 1))
    base = rules["least keypoint energy (force-aware)"]
    for name, chosen in rules.items():
        cells = []
        for k in KEYS:
            v = np.array([float(r[k]) for r in chosen])
            scale = 1.0 if k == "six" else 100.0
            d = (v - np.array([float(r[k]) for r in base])) * scale
            cells.append(f"{v.mean() * scale:.1f} ({d.mean():+.1f} ± {se(d):.1f})")
        same = np.mean([a["draw"] == b["draw"] for a, b in zip(chosen, base, strict=True)]) * 100
        print(f"| {name} | " + " | ".join(cells) + f" | {same:.0f} % |")


if __name__ == "__main__":
    main()
