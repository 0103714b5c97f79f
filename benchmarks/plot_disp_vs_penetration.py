"""The paper's displacement-against-penetration plot, from committed HO3D benchmark rows.

For each method, the grasps are put in bins of true penetration volume, [0, 1), [1, 2), ...,
[12, inf) cm^3, and the mean 35-step PyBullet displacement (cm) of each bin is drawn with the
bin's grasp count. Rows whose displacement or volume failed are left out (and counted).

    python benchmarks/plot_disp_vs_penetration.py --out docs/disp_vs_penetration.png \
        benchmarks/results/ho3d_physics_v1_r20 benchmarks/results/ho3d_physics_r20 ...

Each folder needs a ``grasps.csv`` as ``forcegrasp benchmark`` writes it.
"""

from __future__ import annotations

import argparse
import csv
import math
from pathlib import Path

EDGES_CM3 = [float(k) for k in range(13)]  # 0, 1, ..., 12; the last bin is [12, inf)


def bin_means(volumes_cm3: list[float], disps_cm: list[float]) -> list[tuple[float, int]]:
    """Mean displacement (cm, NaN when empty) and count per penetration bin."""
    sums = [0.0] * len(EDGES_CM3)
    counts = [0] * len(EDGES_CM3)
    for v, d in zip(volumes_cm3, disps_cm, strict=True):
        k = min(int(v), len(EDGES_CM3) - 1) if v >= 0 else 0
        sums[k] += d
        counts[k] += 1
    return [(s / c if c else math.nan, c) for s, c in zip(sums, counts, strict=True)]


def read_rows(folder: Path) -> tuple[list[float], list[float], int]:
    """(volumes cm^3, displacements cm, rows left out) from ``folder/grasps.csv``."""
    vols: list[float] = []
    disps: list[float] = []
    dropped = 0
    with (folder / "grasps.csv").open() as f:
        for row in csv.DictReader(f):
            try:
                v = float(row["score_penetration_volume_cm3"])
                d = float(row["score_displacement_cm"])
            except (KeyError, ValueError):
                dropped += 1
                continue
            if math.isnan(v) or math.isnan(d):
                dropped += 1
                continue
            vols.append(v)
            disps.append(d)
    return vols, disps, dropped


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("folders", nargs="+", type=Path, help="benchmark result folders")
    ap.add_argument("--out", type=Path, required=True, help="PNG to write")
    args = ap.parse_args()

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.5, 4.2), dpi=130)
    labels = [f"[{int(e)}, {int(e) + 1})" for e in EDGES_CM3[:-1]] + ["[12, inf)"]
    for folder in args.folders:
        vols, disps, dropped = read_rows(folder)
        means = bin_means(vols, disps)
        xs = [i for i, (m, _) in enumerate(means) if not math.isnan(m)]
        ys = [means[i][0] for i in xs]
        name = folder.name.removeprefix("ho3d_").removesuffix("_r20")
        ax.plot(xs, ys, marker="o", label=f"{name} (n={len(vols)})")
        for i in xs:
            ax.annotate(
                str(means[i][1]),
                (i, means[i][0]),
                fontsize=6,
                xytext=(3, 3),
                textcoords="offset points",
            )
        print(
            f"{name}: "
            + ", ".join(f"{labels[i]} {means[i][0]:.2f} cm (n={means[i][1]})" for i in xs)
            + (f"; {dropped} rows left out" if dropped else "")
        )
    ax.set_xticks(range(len(labels)), labels, rotation=45, fontsize=7)
    ax.set_xlabel("true penetration volume, cm³ (sealed hand ∩ object)")
    ax.set_ylabel("mean displacement, 35 steps (cm)")
    ax.set_title(
        "HO3D, 200 grasps per method: displacement by penetration (small numbers: grasps per bin)",
        fontsize=8,
    )
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
