"""Seconds per grasp of the pose optimiser (batch 1 and 16) and of the physics-only synthesizer.

Run: ``python benchmarks/bench_optimize.py [--threads 1] [--stage3-steps 200]``.

The optimiser's targets are the maps of a hand pose placed on a procedural box (a training shape,
never a benchmark object): contact and part maps of the posed hand and the force-closure QP forces
spread on them; keypoints by ``forcegrasp.model.keypoints.select_keypoints``. Prints wall-clock
seconds per grasp (one process; the machine's other load is not controlled).
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch
import trimesh


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--stage2-steps", type=int, default=200)
    ap.add_argument("--stage3-steps", type=int, default=200)
    ap.add_argument("--synth-steps", type=int, default=200)
    ap.add_argument("--skip-synth", action="store_true")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)

    from forcegrasp.model.hand import HandLayer
    from forcegrasp.model.objects import load_object
    from forcegrasp.model.optimize import OptimConfig, SynthConfig, optimize_grasp, synthesize
    from forcegrasp.model.optimize.assess import maps_from_hand

    layer = HandLayer.default()
    obj = load_object(trimesh.creation.box(extents=(0.06, 0.06, 0.06)))
    obj.sdf(torch.zeros(1, 3))  # build the SDF once, outside the timing
    res = synthesize(obj, 1, seed=0, layer=layer, progress=False, config=SynthConfig(steps=60))
    maps = maps_from_hand(obj, res.hand, 0)
    # No early stop: fixed iteration counts, so the time is per step x steps.
    cfg = OptimConfig(
        stage2_steps=args.stage2_steps, stage3_steps=args.stage3_steps, early_stop_rel=0.0
    )
    print(f"threads={args.threads} stage2_steps={cfg.stage2_steps} stage3_steps={cfg.stage3_steps}")
    for b in (1, 16):
        t = time.perf_counter()
        out = optimize_grasp(obj, maps, None, layer=layer, batch_size=b, seed=0, config=cfg)
        dt = time.perf_counter() - t
        print(
            f"optimize_grasp batch {b:2d}: {dt:.2f} s total, {dt / b:.3f} s per grasp "
            f"(steps {out.steps})"
        )
    if not args.skip_synth:
        for n in (1, 4):
            scfg = SynthConfig(steps=args.synth_steps)
            t = time.perf_counter()
            synthesize(obj, n, seed=0, layer=layer, progress=False, config=scfg)
            dt = time.perf_counter() - t
            print(
                f"synthesize n={n} ({scfg.pool_size(n)} candidates, {scfg.steps} steps): "
                f"{dt:.2f} s total, {dt / n:.2f} s per returned grasp"
            )
    _ = np
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
