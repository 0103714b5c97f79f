"""Tuning set of the physics synthesizer: training objects only (never the HO3D benchmark objects).

Procedural training shapes (``random_training_shape``) and YCB objects of the training list of
``shared/objects.md``, each under random rotations (gravity world -z after the rotation, as the
HO3D protocol does), one grasp per rotation, scored by PyBullet (35 steps and 1 s), MuJoCo six
directions, penetration depth / volume, and the human-likeness checks (tray, pad opposition).

Run: ``python benchmarks/tune_synth.py --method physics --rotations 2 [--set small]``.
Prints one summary line and writes the per-grasp rows to ``--out`` (JSON lines) when given.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import zlib

import numpy as np

TRAIN_YCB = (
    "002_master_chef_can", "008_pudding_box", "065-a_cups", "043_phillips_screwdriver",
    "015_peach", "051_large_clamp", "036_wood_block", "061_foam_brick", "031_spoon",
    "054_softball", "038_padlock", "009_gelatin_box",
)  # fmt: skip
PROCEDURAL_SEEDS = (1, 2, 3, 4, 5, 6, 7, 8)


def objects(which: str) -> list[tuple[str, object]]:
    from forcegrasp.model.objects import ycb_mesh_path
    from forcegrasp.model.objects.primitives import random_training_shape

    out: list[tuple[str, object]] = []
    n_ycb, n_proc = {"small": (6, 4), "full": (12, 8)}[which]
    for s in PROCEDURAL_SEEDS[:n_proc]:
        out.append((f"proc{s}", random_training_shape(s)))
    for name in TRAIN_YCB[:n_ycb]:
        out.append((name, ycb_mesh_path(name)))
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--method", default="physics")
    ap.add_argument("--rotations", type=int, default=2)
    ap.add_argument("--set", choices=("small", "full"), default="small")
    ap.add_argument("--seed", type=int, default=100)
    ap.add_argument("--out", default=None)
    ap.add_argument("--no-six", action="store_true")
    ap.add_argument("--sheet", default=None, help="PNG contact sheet of the grasps")
    ap.add_argument("--only", nargs="+", default=None, help="object names to run")
    ap.add_argument(
        "--cfg", nargs="+", default=[], help="SynthConfig overrides key=value (physics methods)"
    )
    args = ap.parse_args()

    import torch

    torch.set_num_threads(1)
    from forcegrasp.commands.benchmark import resolve_method
    from forcegrasp.model.evaluate.benchmark import gravity_in_file_frame, object_rotations
    from forcegrasp.model.objects import load_object

    fn = resolve_method(args.method)
    if args.method in ("physics", "physics-checked"):
        from forcegrasp.model.hand import HandLayer
        from forcegrasp.model.optimize import SynthConfig, synthesize
        from forcegrasp.model.optimize.config import checked_config

        base = checked_config() if args.method == "physics-checked" else SynthConfig()
        kw = {}
        for item in args.cfg:
            k, _, v = item.partition("=")
            kw[k] = type(getattr(base, k))(eval(v))  # noqa: S307 (a local tuning script)
        cfg = base.with_(**kw)
        layer = HandLayer.default()

        def fn(obj, n, seed):  # type: ignore[no-redef]
            return synthesize(obj, n, seed=seed, config=cfg, layer=layer, progress=False)

    rows = []
    metrics = ["displacement", "volume"] + ([] if args.no_six else ["six_direction"])
    items = []
    for name, src in objects(args.set):
        if args.only and name not in args.only:
            continue
        rots = object_rotations(name, args.rotations, args.seed)
        for i, r in enumerate(rots):
            obj = load_object(src, gravity=gravity_in_file_frame(r), name=name)
            t0 = time.perf_counter()
            res = fn(obj, 1, zlib.crc32(f"{args.seed}:{name}:{i}".encode()))
            out = getattr(res, "hand", res)
            gtype = res.grasps[0].grasp_type if hasattr(res, "grasps") else ""
            en = res.grasps[0].energies if hasattr(res, "grasps") else {}
            dt = time.perf_counter() - t0
            from forcegrasp.model.evaluate.benchmark import hands_from_method_output

            meshes, _ = hands_from_method_output(out)
            row = {"object": name, "rot": i, "sec": dt} | score_row(meshes[0], obj, metrics)
            row |= {"type": gtype, "hold": en.get("hold_held"), "hold6": en.get("hold_six_held")}
            record(rows, row)
            mh = meshes[0]
            if args.sheet:
                from forcegrasp.model.render.scene import hand_object_scene

                items.append(hand_object_scene(
                    mh, obj, f"{name} {gtype} {row['disp']:.1f}cm 1s:{int(row['stable_1s'])} "
                    f"six {row['six']} tray {int(row['tray'])} opp {int(row['opp'])}",
                ))  # fmt: skip
    if args.sheet:
        from forcegrasp.model.render.draw import contact_sheet

        contact_sheet(items, args.sheet, cols=4)
    write_rows(args.out, rows)

    print(summary_line(args.method, rows))
    return 0


def score_row(mesh: object, obj: object, metrics: list[str] | None = None) -> dict:
    """The scores of one grasp, as every tuning trial records them: PyBullet displacement and
    stable rates (35 steps, 1 s), MuJoCo six directions, distinction, depth (mm), true volume
    (cm^3), tray, pad opposition, contact. ``mesh``: one hand mesh of
    ``benchmark.hands_from_method_output``."""
    from forcegrasp.model.evaluate.humanlike import humanlike_score
    from forcegrasp.model.evaluate.scoring import score_grasps

    kw = {} if metrics is None else {"metrics": metrics}
    s = score_grasps(mesh, obj, **kw)[0]
    h = humanlike_score(mesh, obj)
    return {
        "disp": s.displacement_cm, "stable": s.stable, "stable_1s": s.stable_1s,
        "six": s.six_direction_held, "dist": s.distinction, "depth": s.penetration_depth_mm,
        "vol": s.penetration_volume_cm3, "tray": h.tray, "opp": h.pad_opposition,
        "contact": s.in_contact,
    }  # fmt: skip


def record(rows: list[dict], row: dict) -> None:
    """Keep ``row`` and print it as one JSON line on stderr (progress of a long trial)."""
    rows.append(row)
    print(json.dumps(row), file=sys.stderr, flush=True)


def write_rows(path: str | None, rows: list[dict]) -> None:
    """Write ``rows`` as JSON lines to ``path`` (nothing when None)."""
    if path:
        with open(path, "w") as fh:
            fh.writelines(json.dumps(r) + "\n" for r in rows)


def summary_line(label: str, rows: list[dict]) -> str:
    """One line of means over per-grasp rows (the keys ``main`` writes)."""

    def m(k: str) -> float:
        return float(np.nanmean([float(r[k]) for r in rows]))

    return (
        f"{label} n={len(rows)} disp {m('disp'):.2f} stable {100 * m('stable'):.0f}% "
        f"1s {100 * m('stable_1s'):.0f}% dist {100 * m('dist'):.0f}% six {m('six'):.2f} "
        f"depth {m('depth'):.2f}mm vol {m('vol'):.2f} tray {100 * m('tray'):.0f}% "
        f"opp {100 * m('opp'):.0f}% contact {100 * m('contact'):.0f}% sec {m('sec'):.2f}"
    )


if __name__ == "__main__":
    raise SystemExit(main())
