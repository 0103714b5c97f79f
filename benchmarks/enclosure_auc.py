"""How well grasp read-outs computed without a simulator predict the hold tests (issue 10).

For each grasp of a ``closing_trial.py synth`` file and its scored rows (``closing_trial.py
score``), compute from the final hand alone:

- ``enclosure``: ``grip.enclosure``, min over escape directions of the best-covering penetrating
  normal; ``gravity_enclosure`` the same over the directions within 60 degrees of gravity;
- ``balance``: ``grip.squeeze_balance``, the net of the penetration's depth-weighted normals
  (less the weight's share) over the summed depth;
- ``parts``: hand parts with a vertex inside the object;

and print, for each, the AUC (the chance that a grasp that held scores better than one that did
not) against the MuJoCo 1 s hold, PyBullet's 1 s stable test and the six-direction test.

Run (from the repository root, ``PYTHONPATH=$PWD``):
    python benchmarks/enclosure_auc.py --grasps G.npz --rows rows.jsonl
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))


def main() -> int:
    import torch
    from closing_trial import _auc as auc
    from closing_trial import trial_hand

    from forcegrasp.model.hand import HandLayer
    from forcegrasp.model.optimize.grip import enclosure, squeeze_balance

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--grasps", required=True)
    ap.add_argument("--rows", required=True)
    ap.add_argument("--seed", type=int, default=7, help="the trial's rotation seed")
    args = ap.parse_args()
    torch.set_num_threads(1)
    layer = HandLayer.default()
    z = np.load(args.grasps)
    rows = [json.loads(line) for line in open(args.rows)]
    g = torch.tensor([0.0, 0.0, -1.0])
    feats: dict[str, list[float]] = {"enclosure": [], "gravity_enclosure": [], "balance": [],
                                     "parts": []}  # fmt: skip
    for row in rows:
        obj, out = trial_hand(z, row, layer, args.seed)
        with torch.no_grad():
            sdf = obj.sdf(out.vertices)
            feats["enclosure"].append(float(enclosure(obj, out.vertices, sdf)[0]))
            feats["gravity_enclosure"].append(float(enclosure(obj, out.vertices, sdf, g)[0]))
            feats["balance"].append(-float(squeeze_balance(obj, out.vertices, sdf, g)[0]))
            feats["parts"].append(float(len(torch.unique(out.parts[sdf[0] < 0]))))
    labels = {k: np.asarray([bool(r[k]) for r in rows]) for k in ("hold_1s", "stable1s", "six_all")}
    print(f"{len(rows)} grasps; held: MuJoCo 1 s {labels['hold_1s'].sum()}, PyBullet 1 s "
          f"{labels['stable1s'].sum()}, six directions {labels['six_all'].sum()}")  # fmt: skip
    print("| read-out | AUC MuJoCo 1 s | AUC PyBullet 1 s | AUC six directions | share > 0 |")
    print("|---|---|---|---|---|")
    for k, v in feats.items():
        s = np.asarray(v)
        share = f"{100 * np.mean(s > 0):.0f} %" if "enclosure" in k else ""
        name = "-balance" if k == "balance" else k
        print(f"| {name} | " + " | ".join(f"{auc(s, lab):.3f}" for lab in labels.values())
              + f" | {share} |")  # fmt: skip
    e = np.asarray(feats["enclosure"])
    sel = e > 0.0
    print(f"enclosure > 0.0: {sel.sum()} grasps, MuJoCo 1 s held {labels['hold_1s'][sel].mean():.0%}; "
          f"others {labels['hold_1s'][~sel].mean():.0%}")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
