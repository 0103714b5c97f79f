"""A contact sheet of benchmark grasps (matplotlib, Agg): what the numbers of a report look like.

Run: ``python benchmarks/contact_sheet.py DIR [--n 12] [--out DIR/contact_sheet.png]`` on a folder
written by ``forcegrasp benchmark ho3d`` (its ``grasps.jsonl``). Each panel shows the object
(its surface triangles, grey) and the hand (its triangles, skin; the thumb pad red, the other
finger pads orange) in the world frame of the test (gravity points down the page), seen from two
sides, with the object, rotation, and the grasp's 1 s / six-direction results in the title.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np


def _draw(ax, obj_v, obj_f, hand_v, hand_f, hand_parts, elev: float, azim: float) -> None:
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    from forcegrasp.model.hand.constants import FINGER_DISTAL_PART

    if len(obj_f) > 20000:
        obj_f = obj_f[np.random.default_rng(0).choice(len(obj_f), 20000, replace=False)]
    ax.add_collection3d(
        Poly3DCollection(obj_v[obj_f], facecolor=(0.55, 0.6, 0.7, 0.35), edgecolor="none")
    )
    fpart = hand_parts[hand_f[:, 0]]
    col = np.tile(np.array([0.93, 0.75, 0.62, 0.9]), (len(hand_f), 1))
    for f, h in FINGER_DISTAL_PART.items():
        col[fpart == h] = (0.85, 0.1, 0.1, 1.0) if f == "thumb" else (1.0, 0.55, 0.1, 1.0)
    ax.add_collection3d(Poly3DCollection(hand_v[hand_f], facecolor=col, edgecolor="none"))
    allv = np.concatenate([obj_v, hand_v])
    c = 0.5 * (allv.max(0) + allv.min(0))
    r = 0.5 * float((allv.max(0) - allv.min(0)).max())
    ax.set_xlim(c[0] - r, c[0] + r)
    ax.set_ylim(c[1] - r, c[1] + r)
    ax.set_zlim(c[2] - r, c[2] + r)
    ax.view_init(elev=elev, azim=azim)
    ax.set_axis_off()


def render(items: list[dict[str, Any]], out: Path, cols: int = 4) -> Path:
    """Render ``items`` (dicts with ``title``, ``obj_v``, ``obj_f``, ``hand_v``, ``hand_f``,
    ``hand_parts``; world frame, metres) as a grid of two views each into ``out`` (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = (len(items) + cols - 1) // cols
    fig = plt.figure(figsize=(cols * 4.2, rows * 2.3), dpi=90)
    for k, it in enumerate(items):
        for j, (elev, azim) in enumerate(((15, -60), (15, 30))):
            ax = fig.add_subplot(rows, cols * 2, 2 * k + j + 1, projection="3d")
            _draw(ax, it["obj_v"], it["obj_f"], it["hand_v"], it["hand_f"], it["hand_parts"],
                  elev, azim)  # fmt: skip
            if j == 0:
                ax.set_title(it["title"], fontsize=7, loc="left")
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out)
    plt.close(fig)
    return out


def items_from_benchmark(folder: Path, n: int = 12, seed: int = 0) -> list[dict[str, Any]]:
    """``n`` grasps of a benchmark folder (seeded choice, spread over the objects), world frame."""
    import torch

    from forcegrasp.model.evaluate.benchmark import load_benchmark_object
    from forcegrasp.model.hand import HandLayer

    rows = [json.loads(line) for line in (folder / "grasps.jsonl").read_text().splitlines() if line]
    rows = [r for r in rows if r.get("hand_canonical")]
    rng = np.random.default_rng(seed)
    by_obj: dict[str, list[dict]] = {}
    for r in rows:
        by_obj.setdefault(r["object"], []).append(r)
    picked: list[dict] = []
    names = sorted(by_obj)
    while len(picked) < n and any(by_obj.values()):
        for o in names:
            if by_obj[o] and len(picked) < n:
                picked.append(by_obj[o].pop(int(rng.integers(len(by_obj[o])))))
    layer = HandLayer.default()
    items = []
    for r in picked:
        obj = load_benchmark_object(r["object"], np.asarray(r["rotation"]))
        h = r["hand_canonical"]
        with torch.no_grad():
            out = layer(
                global_orient=torch.tensor([h["global_orient"]], dtype=torch.float32),
                hand_pose=torch.tensor([h["hand_pose"]], dtype=torch.float32),
                betas=torch.tensor([h["betas"]], dtype=torch.float32),
                transl=torch.tensor([h["transl"]], dtype=torch.float32),
            )
        m = out.mesh(0)
        flags = (
            f"35st {r.get('score_displacement_cm') or float('nan'):.1f}cm "
            f"1s {r.get('score_displacement_1s_cm') or float('nan'):.1f}cm "
            f"six {r.get('score_six_direction_held')}/6"
        )
        items.append(
            {
                "title": f"{r['object']} r{r['rotation_index']}\n{flags}",
                "obj_v": np.asarray(obj.mesh.vertices),
                "obj_f": np.asarray(obj.mesh.faces),
                "hand_v": np.asarray(m.vertices),
                "hand_f": np.asarray(m.faces),
                "hand_parts": np.asarray(m.parts),
            }
        )
    return items


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("folder", type=Path)
    ap.add_argument("--n", type=int, default=12)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args()
    out = args.out or args.folder / "contact_sheet.png"
    print(render(items_from_benchmark(args.folder, args.n, args.seed), out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
