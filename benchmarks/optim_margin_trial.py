"""Trial: does letting the keypoint-guided optimiser sink the hand into the object make the
``force-aware`` grasps hold? Training objects only (``tune_synth.objects``), never HO3D.

For each object rotation of the tuning set, one ``force-aware`` grasp (the shipped checkpoint) per
variant of ``OptimConfig``, scored as ``tune_synth`` scores (PyBullet 35 steps and 1 s, MuJoCo six
directions, depth, volume, tray, pad opposition).

Run: ``python benchmarks/optim_margin_trial.py --set small --rotations 2 --variant base margin2 ...``
"""

from __future__ import annotations

import argparse
import sys
import time
import zlib

import numpy as np

VARIANTS = {
    "base": {},
    "margin1": {"pene_sdf_margin_m": 0.001},
    "margin2": {"pene_sdf_margin_m": 0.002},
    "margin3": {"pene_sdf_margin_m": 0.003},
    "margin2-noinside": {"pene_sdf_margin_m": 0.002, "inside_test": False},
    "kp1": {"w_kp": 1.0},
    "kp1-margin2": {"w_kp": 1.0, "pene_sdf_margin_m": 0.002},
}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--set", choices=("small", "full"), default="small")
    ap.add_argument("--rotations", type=int, default=2)
    ap.add_argument("--seed", type=int, default=100)
    ap.add_argument("--variant", nargs="+", default=["base", "margin2"])
    ap.add_argument("--out", default=None, help="JSON lines of every grasp")
    args = ap.parse_args()

    import torch

    torch.set_num_threads(1)
    sys.path.insert(0, "benchmarks")
    from tune_synth import objects, record, score_row, summary_line, write_rows

    from forcegrasp.model.evaluate.benchmark import (
        gravity_in_file_frame,
        hands_from_method_output,
        object_rotations,
    )
    from forcegrasp.model.force_aware import checkpoint_path, force_aware_grasps
    from forcegrasp.model.generator.train import load_checkpoint
    from forcegrasp.model.hand import HandLayer
    from forcegrasp.model.objects import load_object
    from forcegrasp.model.optimize import OptimConfig

    model, bins = load_checkpoint(checkpoint_path())
    layer = HandLayer.default()
    rows = []
    for name, src in objects(args.set):
        for i, r in enumerate(object_rotations(name, args.rotations, args.seed)):
            obj = load_object(src, gravity=gravity_in_file_frame(r), name=name)
            seed = zlib.crc32(f"{args.seed}:{name}:{i}".encode())
            for v in args.variant:
                cfg = OptimConfig().with_(**VARIANTS[v])
                t0 = time.perf_counter()
                _, _, res = force_aware_grasps(
                    model, bins, obj, 1, np.array([0.0, 0.0, -1.0]), seed, layer, cfg
                )
                dt = time.perf_counter() - t0
                meshes, _ = hands_from_method_output(res.hand)
                row = {"variant": v, "object": name, "rot": i, "sec": dt}
                row |= score_row(meshes[0], obj)
                record(rows, row)
    write_rows(args.out, rows)
    for v in args.variant:
        print(summary_line(f"{v:18s}", [r for r in rows if r["variant"] == v]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
