"""Trial: can the ``-ranked`` rule judge its candidates before the optimiser has finished them?

The ``-ranked`` methods optimise 5 candidates per grasp to the end (stages 2 and 3) and keep the
one whose final hand holds best in the force-closure QP under 16 gravity directions
(``force_aware.least_direction_energy``). Stage 3 is most of their time. If the QP ranking of
hands stopped early (after stage 2, or after the first steps of stage 3) picks the same hands,
only the chosen candidate needs the rest of stage 3.

This script rebuilds the candidates of ``results/candidates_trial`` (the same object rotations,
draws, keypoints and optimiser, ``finish_trial --select all8 --fit s2pene``) and, for each
candidate, the hand after stage 2 and after ``--steps`` steps of stage 3: its QP energies under the
16 ranking directions (``assess.direction_energies``) and its deepest vertex (exact distance, mm).
Each row names the candidate (seed, object, rotation, cand) and carries its draw and keypoint
energy, which must match the stored row of ``candidates_trial``; the outcome of each candidate
(PyBullet, MuJoCo) is the stored one, measured on its fully optimised hand.

Training objects only. Run (from the repository root, one process per seed and shard):

    python benchmarks/staged_ranking_trial.py --seed 800 --shard 0/2 --out rows_s800_0.jsonl

and ``python benchmarks/results/staged_ranking_trial/analyse.py`` for the table. Resumable: rows
already in ``--out`` are skipped.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seed", type=int, required=True)
    ap.add_argument("--rotations", type=int, default=4)
    ap.add_argument("--steps", type=int, nargs="+", default=[0, 20, 60])
    ap.add_argument("--shard", default="0/1", help="i/n: object rotations k with k %% n == i")
    ap.add_argument("--out", required=True)
    args = ap.parse_args()
    sys.path.insert(0, "benchmarks")

    import numpy as np
    import torch

    torch.set_num_threads(1)
    from _common import done_object_rotations, parse_shard
    from finish_trial import FITS, energy_order
    from keypoint_force_trial import object_draws

    from forcegrasp.model.force_aware import force_keypoints, optimise_on_maps, select_draws
    from forcegrasp.model.hand import HandLayer
    from forcegrasp.model.objects.sdf import exact_sdf
    from forcegrasp.model.optimize import OptimConfig
    from forcegrasp.model.optimize.assess import direction_energies

    out = Path(args.out)
    done = done_object_rotations(out)
    shard = parse_shard(args.shard)
    layer = HandLayer.default()
    offset_m, kw = FITS["s2pene"]
    for name, i, obj, seed, maps, _mean, g in object_draws(
        "full", args.rotations, args.seed, shard, 8
    ):  # noqa: E501
        if (name, i) in done:
            continue
        t0 = time.perf_counter()
        rule = force_keypoints(g)
        every = [rule(obj, maps, d) for d in range(8)]
        rows_k = energy_order(every)
        m = select_draws(maps, rows_k)
        kps = [
            dataclasses.replace(every[d], targets=every[d].centres + offset_m * every[d].normals)
            for d in rows_k
        ]
        per: dict[int, dict] = {}
        for steps in args.steps:
            cfg = OptimConfig().with_(**kw, stage3_steps=steps)
            res = optimise_on_maps(obj, m, kps, seed, layer, cfg)
            qp = direction_energies(obj, res.hand)
            verts = res.hand.vertices.detach().double().numpy()
            depth = np.maximum(0.0, -exact_sdf(obj, verts).min(axis=-1)) * 1000.0
            for c in range(len(rows_k)):
                per.setdefault(c, {})[f"qp16_s{steps}"] = qp[c].tolist()
                per[c][f"depth_s{steps}"] = float(depth[c])
        lines = []
        for c, d in enumerate(rows_k):
            row = {"seed": args.seed, "object": name, "rot": i, "cand": c, "draw": d,
                   "kp_energy": float(every[d].energy), "sec": time.perf_counter() - t0}  # fmt: skip
            lines.append(json.dumps(row | per[c]))
        with out.open("a") as f:
            f.write("\n".join(lines) + "\n")
        print(f"{name} rot {i}: {len(rows_k)} candidates, {time.perf_counter() - t0:.1f} s",
              flush=True)  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
