"""The ``-ranked`` rule with and without its depth guard, on the rows of ``../candidates_trial``
(training objects only: all 8 draws of 160 object rotations optimised, each row with its summed
QP energies under the 16 ranking directions and its deepest vertex in mm).

Run from this folder: ``python analyse.py``. Prints, for the first K = 3 and K = 5 candidates,
the kept candidate's shares with the least summed energy alone and with candidates at or below
the depth limit first, and the paired difference (± one standard error).
"""

from __future__ import annotations

import collections
import json
from pathlib import Path

import numpy as np

LIMIT_MM = 5.0  # force_aware.RANKING_MAX_DEPTH_MM, the distinction test's limit
HERE = Path(__file__).resolve().parent
ROWS = [HERE.parent / "candidates_trial" / f"rows_s{s}.jsonl" for s in (800, 900)]


def main() -> None:
    rows = [json.loads(line) for f in ROWS for line in f.read_text().splitlines() if line]
    groups: dict[tuple, list[dict]] = collections.defaultdict(list)
    for r in rows:
        groups[(r["seed"], r["object"], r["rot"])].append(r)
    keys = sorted(groups)
    depth = np.array([r["depth"] for r in rows])
    print(
        f"{len(rows)} candidates of {len(keys)} object rotations; at or over {LIMIT_MM} mm: "
        f"{int((depth >= LIMIT_MM).sum())}"
    )

    def keep(k: int, guard: bool) -> list[dict]:
        out = []
        for key in keys:
            cands = sorted(groups[key], key=lambda r: r["cand"])[:k]
            out.append(
                min(
                    cands,
                    key=lambda r: (guard and r["depth"] >= LIMIT_MM, sum(r["qp16"]), r["cand"]),
                )
            )
        return out

    cols = ("stable", "stable_1s", "dist", "six", "vol", "depth")
    for k in (3, 5):
        plain, guarded = keep(k, False), keep(k, True)
        for name, ch in (("least energy", plain), ("depth guard first", guarded)):
            vals = [
                np.mean([float(c[x]) for c in ch]) * (100 if x in cols[:3] else 1) for x in cols
            ]
            print(
                f"K={k} {name:18s} "
                + "  ".join(f"{x} {v:.2f}" for x, v in zip(cols, vals, strict=True))
            )
        changed = sum(a is not b for a, b in zip(plain, guarded, strict=True))
        for x in ("dist", "stable_1s", "six"):
            d = np.array([float(b[x]) - float(a[x]) for a, b in zip(plain, guarded, strict=True)])
            d = d * (100 if x != "six" else 1)
            print(f"K={k}   paired {x}: {d.mean():+.2f} ± {d.std(ddof=1) / np.sqrt(len(d)):.2f}")
        print(f"K={k}   choices changed: {changed}")


if __name__ == "__main__":
    main()
