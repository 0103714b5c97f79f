"""Probe: which optimiser stage puts a generator grasp deep inside its object. Training objects
only (``tune_synth.objects``), never HO3D.

For the given object rotations of a ``finish_trial`` set (same draws: ``keypoint_force_trial.
object_draws`` with 8 draws and the least-energy choice of ``force-aware``), it prints the chosen
keypoints, the signed distance of their targets, and the deepest hand penetration after stage 1
alone, after stages 1-2, and after the full optimiser.

Run: ``python benchmarks/deep_tail_probe.py --seed 200 --pick proc1:1 proc1:3``
"""

from __future__ import annotations

import argparse
import sys

import numpy as np


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--set", choices=("small", "full"), default="full")
    ap.add_argument("--rotations", type=int, default=4)
    ap.add_argument("--seed", type=int, default=200)
    ap.add_argument("--draws", type=int, default=8)
    ap.add_argument("--pick", nargs="+", required=True, help="OBJECT:ROTATION, e.g. proc1:1")
    args = ap.parse_args()

    import torch

    torch.set_num_threads(1)
    sys.path.insert(0, "benchmarks")
    from keypoint_force_trial import object_draws
    from tune_synth import score_row

    from forcegrasp.model.evaluate.benchmark import hands_from_method_output
    from forcegrasp.model.force_aware import (
        force_keypoints,
        least_energy_draw,
        optimise_on_maps,
        select_draws,
    )
    from forcegrasp.model.hand import HandLayer
    from forcegrasp.model.optimize import OptimConfig

    want = {(p.rsplit(":", 1)[0], int(p.rsplit(":", 1)[1])) for p in args.pick}
    layer = HandLayer.default()
    stages = (
        ("stage 1 only", OptimConfig().with_(stage2_steps=0, stage3_steps=0)),
        ("stages 1-2", OptimConfig().with_(stage3_steps=0)),
        ("all stages", OptimConfig()),
    )
    for name, i, obj, seed, maps, _, g in object_draws(
        args.set, args.rotations, args.seed, n_draws=args.draws
    ):
        if (name, i) not in want:
            continue
        rule = force_keypoints(g)
        every = [rule(obj, maps, d) for d in range(args.draws)]
        j = least_energy_draw(every)
        kp = every[j]
        sdf = np.asarray(obj.sdf(torch.as_tensor(kp.targets, dtype=torch.float32)), dtype=float)
        print(
            f"{name} rotation {i}: draw {j}, parts {kp.parts.tolist()}, energy {kp.energy:.3f}, "
            f"forces {np.round(kp.forces, 2).tolist()} N, target SDF "
            f"{np.round(1000 * sdf.ravel(), 1).tolist()} mm, object extent "
            f"{np.round(100 * np.ptp(np.asarray(obj.points, dtype=float), axis=0), 1).tolist()} cm"
        )
        for label, cfg in stages:
            res = optimise_on_maps(obj, select_draws(maps, [j]), [kp], seed, layer, cfg)
            meshes, _ = hands_from_method_output(res.hand)
            row = score_row(meshes[0], obj)
            print(f"  {label:13s} depth {row['depth']:5.1f} mm, volume {row['vol']:6.1f} cm^3")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
