"""Seconds per grasp of the whole ``force-aware`` method (generator draws, keypoints, optimiser and,
with candidates, the ranking under many gravity directions) at batch 16 on one thread: issue 11's
speed bar (1 s per grasp or less).

Run: ``python benchmarks/bench_force_aware.py [--object 012_strawberry] [--n 16]
[--candidates 1 2 3] [--repeats 2] [--out FILE.json]``.

The object is a training YCB object (``012_strawberry``, the one the earlier timings of
``generator_quality.py`` used; never a benchmark object) in its file's orientation, gravity -z,
seed 0, the shipped checkpoint and ``force_aware.DRAWS_PER_GRASP`` draws per grasp. The candidate
counts are run in turn, ``repeats`` rounds, in the same process after one untimed warm-up call;
the object's SDF is built before any timing. Prints wall and CPU seconds per grasp of every run
(the machine's other load shows as wall time above CPU time).
"""

from __future__ import annotations

import argparse
import json
import time


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--object", default="012_strawberry", help="a training YCB object")
    ap.add_argument("--n", type=int, default=16, help="grasps per request (the batch)")
    ap.add_argument("--candidates", type=int, nargs="+", default=[1, 2, 3])
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--out", default=None, help="also write the runs to this JSON file")
    args = ap.parse_args()

    import numpy as np
    import torch

    torch.set_num_threads(1)
    from forcegrasp.model.force_aware import DRAWS_PER_GRASP, checkpoint_path, force_aware_grasps
    from forcegrasp.model.generator.train import load_checkpoint
    from forcegrasp.model.hand import HandLayer
    from forcegrasp.model.objects import load_object, ycb_mesh_path

    obj = load_object(ycb_mesh_path(args.object), name=args.object)
    obj.sdf(torch.zeros(1, 3))
    model, bins = load_checkpoint(checkpoint_path())
    layer = HandLayer.default()
    down = np.array([0.0, 0.0, -1.0])

    def run(c: int) -> None:
        force_aware_grasps(
            model, bins, obj, args.n, down, 0, layer=layer, draws_per_grasp=DRAWS_PER_GRASP,
            candidates=c,
        )  # fmt: skip

    run(1)  # warm-up: imports, allocator, the hand layer's caches
    runs = []
    for rep in range(args.repeats):
        for c in args.candidates:
            c0, t0 = time.process_time(), time.perf_counter()
            run(c)
            wall, cpu = time.perf_counter() - t0, time.process_time() - c0
            runs.append({"candidates": c, "round": rep, "wall_s_per_grasp": wall / args.n,
                         "cpu_s_per_grasp": cpu / args.n})  # fmt: skip
            print(f"candidates {c} round {rep}: {wall / args.n:.3f} s per grasp "
                  f"(CPU {cpu / args.n:.3f} s)", flush=True)  # fmt: skip
    if args.out:
        meta = {"object": args.object, "n": args.n, "threads": 1, "draws_per_grasp": DRAWS_PER_GRASP,
                "command": "python benchmarks/bench_force_aware.py " + " ".join(
                    f"--{k} {' '.join(map(str, v)) if isinstance(v, list) else v}"
                    for k, v in vars(args).items() if k != "out")}  # fmt: skip
        with open(args.out, "w") as f:
            json.dump(meta | {"runs": runs}, f, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
