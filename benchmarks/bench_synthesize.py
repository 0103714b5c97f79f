"""Seconds per grasp of the physics-only synthesizer at n = 8, one thread (issue 10's speed goal:
1.5 s per grasp or less, the MuJoCo hold check included where it is on).

Run: ``python benchmarks/bench_synthesize.py [--n 8] [--repeats 2] [--out FILE.md] [--only NAME ...]``.

A 5 x 7 x 12 cm box (a procedural training-style shape, never a benchmark object), gravity -z,
seed 0. Configurations: ``v1_config()`` (the first synthesizer), the default (``physics``),
``checked_config()`` (``physics-checked``) and ``enclosure_config()``. Each is run ``repeats``
times in the same process after one warm-up; prints the wall-clock seconds per grasp of each run
and the stage timings of the last (``SynthesisResult.timings``). The machine's other load is not
controlled: say what else ran beside the numbers.
"""

from __future__ import annotations

import argparse
import time


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--n", type=int, default=8)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--out", default=None, help="also write the table to this markdown file")
    ap.add_argument(
        "--only", nargs="+", default=None, metavar="NAME",
        help="run only these configurations (v1_config, physics, physics-checked, enclosure_config)",
    )  # fmt: skip
    args = ap.parse_args()

    import torch
    import trimesh

    torch.set_num_threads(1)
    from forcegrasp.model.hand import HandLayer
    from forcegrasp.model.objects import load_object
    from forcegrasp.model.optimize import SynthConfig, synthesize
    from forcegrasp.model.optimize.config import checked_config, enclosure_config, v1_config

    layer = HandLayer.default()
    obj = load_object(trimesh.creation.box(extents=(0.05, 0.07, 0.12)), gravity=(0.0, 0.0, -1.0))
    synthesize(obj, 2, seed=0, layer=layer, progress=False, config=SynthConfig(steps=20))
    configs = {
        "v1_config": v1_config(),
        "physics (default)": SynthConfig(),
        "physics-checked": checked_config(),
        "enclosure_config": enclosure_config(),
    }
    lines = [
        f"| configuration | candidates | s per grasp, n = {args.n} ({args.repeats} runs) | stages of the last run (s) |",
        "|---|---|---|---|",
    ]  # fmt: skip
    if args.only:
        unknown = [o for o in args.only if not any(k.split()[0] == o for k in configs)]
        if unknown:
            ap.error(f"unknown configurations {unknown}; known: {[k.split()[0] for k in configs]}")
        configs = {k: v for k, v in configs.items() if k.split()[0] in args.only}
    for name, cfg in configs.items():
        per = []
        res = None
        for _ in range(args.repeats):
            t = time.perf_counter()
            res = synthesize(obj, args.n, seed=0, layer=layer, progress=False, config=cfg)
            per.append((time.perf_counter() - t) / args.n)
        assert res is not None
        st = ", ".join(f"{k} {v:.2f}" for k, v in res.timings.items() if k != "total_s" and v > 0)
        lines.append(
            f"| {name} | {res.candidates} | {' / '.join(f'{p:.2f}' for p in per)} | {st} |"
        )
        print(lines[-1], flush=True)
    if args.out:
        with open(args.out, "w") as f:
            f.write("\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
