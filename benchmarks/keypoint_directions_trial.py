"""Trial: can ``force-aware`` choose its draw by how its keypoints hold under many gravity
directions, before any optimisation?

``force-aware`` keeps the draw of least keypoint energy (the stability energy of its three
keypoints under the request's gravity) and optimises only that one. ``force-aware-ranked``
optimises 5 and ranks the hands by the force-closure QP under 16 gravity directions, which gains
distinction at about three times the cost. This trial asks whether the same 16 directions applied
to the draws' keypoints (the paper's stability energy of the chosen contacts and their predicted
forces) choose a better draw for free.

It rebuilds the 8 draws of every object rotation of ``results/candidates_trial`` (the same
draws and keypoint selections as ``staged_ranking_trial.py``) and records, for each draw with
keypoints, the stability energy under each of ``assess.ranking_directions()`` (9.81 m/s^2 along
each) of (a) its chosen keypoints (``kp16``) and (b) every contact part's chosen cluster
(``parts16``). Each row carries the draw and its keypoint energy, which must match the stored row
of ``candidates_trial``; the outcome of each draw (PyBullet, MuJoCo, on its fully optimised hand)
is the stored one.

Training objects only. Run (from the repository root, one process per seed):

    python benchmarks/keypoint_directions_trial.py --seed 800 --out rows_s800.jsonl

and ``python benchmarks/results/keypoint_directions_trial/analyse.py`` for the table. Resumable:
object rotations already in ``--out`` are skipped.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seed", type=int, required=True)
    ap.add_argument("--rotations", type=int, default=4)
    ap.add_argument("--shard", default="0/1", help="i/n: object rotations k with k %% n == i")
    ap.add_argument("--out", required=True)
    args = ap.parse_args()
    sys.path.insert(0, "benchmarks")

    import numpy as np
    import torch

    torch.set_num_threads(1)
    from _common import done_object_rotations, parse_shard
    from keypoint_force_trial import object_draws

    from forcegrasp.model.force_aware import force_keypoints
    from forcegrasp.model.optimize.assess import ranking_directions
    from forcegrasp.model.stability import default_inertia, stability_energy_many

    out = Path(args.out)
    done = done_object_rotations(out)
    shard = parse_shard(args.shard)
    dirs = ranking_directions()
    for name, i, obj, _seed, maps, _mean, g in object_draws(
        "full", args.rotations, args.seed, shard, 8
    ):
        if (name, i) in done:
            continue
        t0 = time.perf_counter()
        sels = force_keypoints(g).many(obj, maps, list(range(8)))
        # the keypoint selection's own inertia: 0.4 m max |x - com|^2 over the object's samples
        inertia = float(default_inertia(np.asarray(obj.points, dtype=np.float64), np.zeros(3), 1.0))
        lines = []
        for d, kp in enumerate(sels):
            if kp is None:
                continue
            row = {"seed": args.seed, "object": name, "rot": i, "draw": d,
                   "kp_energy": float(kp.energy)}  # fmt: skip
            sets = {
                "kp16": (kp.centres, kp.normals, kp.forces),
                "parts16": (kp.part_centres, kp.part_normals, kp.part_forces),
            }
            for key, problem in sets.items():
                energies = [
                    float(stability_energy_many([problem], gravity_mps2=9.81 * u,
                                                inertia=inertia).energy[0])
                    for u in dirs
                ]  # fmt: skip
                row[key] = energies
            row["sec"] = time.perf_counter() - t0
            lines.append(json.dumps(row))
        with out.open("a") as f:
            f.write("\n".join(lines) + "\n")
        print(f"{name} rot {i}: {len(lines)} draws, {time.perf_counter() - t0:.1f} s", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
