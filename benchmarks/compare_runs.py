"""Paired comparison of two HO3D benchmark runs: the same object rotations, two methods.

Run: ``python benchmarks/compare_runs.py NEW_DIR OLD_DIR`` (folders written by ``forcegrasp
benchmark ho3d --out``, each with ``grasps.jsonl``). For every rotation present in both, the
per-grasp scores are paired; the table gives each run's mean and the mean difference (new - old)
with one standard error. The README's "paired" figures come from this.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

METRICS = (
    ("score_stable", "stable %", 100.0),
    ("score_stable_1s", "stable at 1 s %", 100.0),
    ("score_distinction", "distinction %", 100.0),
    ("score_six_direction_held", "six directions held", 1.0),
    ("score_penetration_volume_cm3", "true volume cm^3", 1.0),
    ("score_penetration_depth_mm", "deepest vertex mm", 1.0),
    ("humanlike_tray", "tray pose %", 100.0),
    ("humanlike_pad_opposition", "pad opposition %", 100.0),
    ("method_seconds", "method seconds", 1.0),
)


def rows(folder: Path) -> dict[tuple[str, int], dict]:
    out = {}
    for line in (folder / "grasps.jsonl").read_text().splitlines():
        if line.strip():
            r = json.loads(line)
            out[(r["object"], int(r["rotation_index"]))] = r
    return out


def value(r: dict, key: str) -> float:
    v = r.get(key)
    return float(v) if v is not None else 0.0


def compare(new: Path, old: Path) -> str:
    a, b = rows(new), rows(old)
    keys = sorted(set(a) & set(b))
    lines = [f"{new.name} against {old.name}: {len(keys)} paired grasps", "",
             "| metric | new | old | new - old (± 1 s.e.) |", "|---|---|---|---|"]  # fmt: skip
    for key, label, scale in METRICS:
        x = [value(a[k], key) * scale for k in keys]
        y = [value(b[k], key) * scale for k in keys]
        d = [p - q for p, q in zip(x, y, strict=True)]
        n = len(d)
        mean = sum(d) / n if n else float("nan")
        se = math.sqrt(sum((v - mean) ** 2 for v in d) / (n - 1) / n) if n > 1 else float("nan")
        lines.append(f"| {label} | {sum(x) / n:.2f} | {sum(y) / n:.2f} | {mean:+.2f} ± {se:.2f} |")
    return "\n".join(lines)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("new", type=Path)
    ap.add_argument("old", type=Path)
    args = ap.parse_args()
    print(compare(args.new, args.old))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
