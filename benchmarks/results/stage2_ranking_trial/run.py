"""Trial: rank the 3 candidates of ``../qp_ranking_trial`` on their hands after the optimiser's
stage 2, so that stage 3 (about 70 % of the optimiser's time) would run on the kept one alone.

For every object rotation of ``../qp_ranking_trial`` (``finish_trial --select all3``: the same
draws, the 3 least-energy ones, the ``s2pene`` fit), the 3 candidates are optimised again with
``stage3_steps=0``, which ends the optimiser at its stage-2 hands, and each stage-2 hand's
force-closure QP energies are solved under the 16 ranking directions
(``assess.direction_energies``, as ``force-aware-ranked`` ranks final hands). No hand is scored
here: ``analyse.py`` joins these rows with the final hands' scores in that trial's rows (stage 3
treats each grasp of a batch on its own, so a candidate kept after stage 2 ends as the same hand).

Run from the repository root, one process per shard:
``PYTHONPATH=$PWD OMP_NUM_THREADS=1 python benchmarks/results/stage2_ranking_trial/run.py
--seeds 300 400 500 600 700 --shard 0/2 --out rows_0.jsonl``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time

sys.path.insert(0, "benchmarks")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seeds", type=int, nargs="+", default=[300, 400, 500, 600, 700])
    ap.add_argument("--rotations", type=int, default=4)
    ap.add_argument("--shard", default="0/1")
    ap.add_argument("--out", required=True)
    args = ap.parse_args()

    import torch

    torch.set_num_threads(1)
    from finish_trial import FITS, energy_order
    from keypoint_force_trial import object_draws

    from forcegrasp.model.force_aware import force_keypoints, optimise_on_maps, select_draws
    from forcegrasp.model.hand import HandLayer
    from forcegrasp.model.optimize import OptimConfig
    from forcegrasp.model.optimize.assess import direction_energies

    shard = tuple(int(x) for x in args.shard.split("/"))
    offset_m, kw = FITS["s2pene"]
    cfg = OptimConfig().with_(**kw, stage3_steps=0)
    layer = HandLayer.default()
    with open(args.out, "a") as f:
        for seed in args.seeds:
            for name, i, obj, dseed, maps, _, g in object_draws(
                "full", args.rotations, seed, shard, 8
            ):
                t0 = time.perf_counter()
                rule = force_keypoints(g)
                every = [rule(obj, maps, d) for d in range(8)]
                rows_k = energy_order(every)[:3]
                kps = [
                    dataclasses.replace(
                        every[d], targets=every[d].centres + offset_m * every[d].normals
                    )
                    for d in rows_k
                ]
                res = optimise_on_maps(obj, select_draws(maps, rows_k), kps, dseed, layer, cfg)
                e = direction_energies(obj, res.hand)
                for c, d in enumerate(rows_k):
                    row = {"seed": seed, "object": name, "rot": i, "cand": c, "draw": d,
                           "kp_energy": float(every[d].energy), "qp16_s2": e[c].tolist(),
                           "sec": time.perf_counter() - t0}  # fmt: skip
                    f.write(json.dumps(row) + "\n")
                f.flush()
                print(seed, name, i, f"{time.perf_counter() - t0:.1f} s", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
