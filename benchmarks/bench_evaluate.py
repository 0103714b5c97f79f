"""Evaluation suite: seconds per grasp for each metric, and the reference methods' HO3D scores.

    python benchmarks/bench_evaluate.py [--rotations 20] [--objects ...] [--methods ...] [--out DIR]

For each reference method (``palm-under``, ``heuristic-wrap``) it runs the HO3D protocol
(``forcegrasp.model.evaluate.benchmark.run_benchmark``) and prints the report and the mean seconds
per grasp spent in each metric (wall clock, one process; ``torch`` limited to one thread). It also
compares the two penetration-volume methods (exact boolean vs. 1 mm winding-number grid) on the
grasps that intersect the object. Numbers are measured on whatever machine runs it; say which.
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

import numpy as np
import torch


def main() -> int:
    from forcegrasp.model.evaluate import benchmark as bm
    from forcegrasp.model.evaluate.penetration import penetration_volume
    from forcegrasp.model.methods.registry import benchmark_fn

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rotations", type=int, default=20)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--objects", nargs="+", default=list(bm.HO3D_OBJECTS))
    ap.add_argument("--methods", nargs="+", default=["palm-under", "heuristic-wrap"])
    ap.add_argument("--out", type=Path, default=None, help="write each method's files here")
    ap.add_argument("--volume-check", type=int, default=10, help="grasps for the volume comparison")
    args = ap.parse_args()
    torch.set_num_threads(1)
    print(
        f"machine: {platform.processor() or platform.machine()}, python {platform.python_version()}"
    )
    summary = {}
    for name in args.methods:
        t0 = time.perf_counter()
        res = bm.run_benchmark(
            name, objects=args.objects, rotations=args.rotations, seed=args.seed, progress=True
        )
        wall = time.perf_counter() - t0
        if args.out is not None:
            res.write(args.out / name)
        print(res.report.to_markdown(f"{name}: {len(args.objects)} objects x {args.rotations}"))
        secs: dict[str, list[float]] = {}
        for row in res.rows:
            for k, v in row.score.seconds.items():
                secs.setdefault(k, []).append(v)
        per_metric = {k: float(np.mean(v)) for k, v in secs.items()}
        method_s = float(np.nanmean([r.method_seconds for r in res.rows]))
        print(f"seconds per grasp ({name}): method {method_s:.3f}; " + ", ".join(
            f"{k} {v:.3f}" for k, v in per_metric.items()
        ) + f"; whole protocol {wall / max(len(res.rows), 1):.2f} (incl. object loading)")  # fmt: skip
        # exact vs grid penetration volume on grasps that intersect
        checked = []
        for row in res.rows:
            if len(checked) >= args.volume_check:
                break
            if not (row.score.penetration_volume_cm3 > 0.05):
                continue
            obj = bm.load_benchmark_object(row.object, np.asarray(row.rotation))
            hands, _ = bm.hands_from_method_output(benchmark_fn(name)(obj, 1, _seed(row, args)))
            t = time.perf_counter()
            g = penetration_volume(hands[0], obj, method="grid")
            tg = time.perf_counter() - t
            t = time.perf_counter()
            m = penetration_volume(hands[0], obj, method="manifold")
            tm = time.perf_counter() - t
            checked.append((row.object, m.volume_cm3, g.volume_cm3, tm, tg))
        for o, m, g, tm, tg in checked:
            print(
                f"  volume {o}: manifold {m:.3f} cm^3 ({tm:.3f} s), grid 1 mm {g:.3f} cm^3 ({tg:.3f} s)"
            )
        summary[name] = {
            "headline": res.report.headline(),
            "seconds_per_grasp": {"method": method_s, **per_metric},
            "volume_check": checked,
        }
    print(json.dumps(summary, indent=1, default=float))
    return 0


def _seed(row, args) -> int:
    import zlib

    return zlib.crc32(f"{args.seed}:{row.object}:{row.rotation_index}".encode())


if __name__ == "__main__":
    raise SystemExit(main())
