"""Trial of the closing stage (``optimize.closing.close_hand``) on training objects only.

Stage ``synth``: ``synthesize`` (``physics``, n grasps per object rotation) on procedural shapes
and training YCB objects (never the HO3D benchmark objects), each under seeded random rotations
(gravity world -z after the rotation); the grasps' parameters are saved to ``--grasps`` (npz).

Stage ``score``: for each saved grasp, optionally close the hand (``--close``, settings
``--cfg key=value`` of ``ClosingConfig``), then measure: MuJoCo 1 s hold under -z
(``optimize.hold_check.hold_test``), the six-direction test and the distinction
(``evaluate.six_direction``), PyBullet displacement at 35 steps and 1 s
(``evaluate.displacement``), the largest penetration depth (``evaluate.penetration``), the
pad-opposition and tray checks (``evaluate.humanlike``) and the closing's seconds per grasp.
Rows go to ``--out`` (JSON lines); one summary line is printed.

Stage ``balance``: for the grasps of a ``score`` run (``--rows``, its JSON lines, and the same
``--close`` settings), the contact forces on the object of the hold scene (without gravity) before any step
(``labelling.closing.initial_balance``): held and fallen grasps compared, and how well the
imbalance (|net force| / total normal force) ranks them (AUC).

Stage ``recheck``: for the grasps of a ``score`` run (``--rows``), the MuJoCo hold test again under
variants of its settings (``--variants``, each ``key=value[,key=value]`` of ``duration``,
``threshold_cm`` and ``friction``), against the PyBullet 1 s outcome of the same grasps: how many
hold, and what share of those PyBullet holds too (precision) and of PyBullet's holds the variant
keeps (recall). The variant ``base`` is the check as the ranking runs it.

Run (from the repository root, ``PYTHONPATH=$PWD``):
    python benchmarks/closing_trial.py synth --grasps G.npz
    python benchmarks/closing_trial.py score --grasps G.npz --out before.jsonl
    python benchmarks/closing_trial.py score --grasps G.npz --close --out after.jsonl
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import zlib

import numpy as np

OBJECTS = (
    "shape:1", "shape:2", "shape:3", "shape:4",
    "002_master_chef_can", "008_pudding_box", "065-a_cups", "054_softball",
)  # fmt: skip


def _load(name: str, rot: np.ndarray):
    from forcegrasp.model.data.rebuild import load_training_object
    from forcegrasp.model.evaluate.benchmark import gravity_in_file_frame

    g = gravity_in_file_frame(rot)
    return load_training_object(name, 0, (float(g[0]), float(g[1]), float(g[2])))


def trial_hand(z, row: dict, layer, seed: int):
    """The object and the posed hand (``HandOutput``, batch 1) of one row of a ``score`` run,
    from the ``synth`` npz ``z`` (rotations drawn with ``seed``, as the trial drew them)."""
    import torch

    from forcegrasp.model.evaluate.benchmark import object_rotations

    sel = (z["object"] == row["object"]) & (z["rot"] == row["rot"]) & (z["k"] == row["k"])
    i = int(np.flatnonzero(sel)[0])
    rot = object_rotations(row["object"], int(z["rot"].max()) + 1, seed)[row["rot"]]
    obj = _load(row["object"], rot)
    with torch.no_grad():
        out = layer(
            global_orient=torch.as_tensor(z["go"][i : i + 1]).float(),
            hand_pose=torch.as_tensor(z["pose"][i : i + 1]).float() - layer.pose_offset,
            transl=torch.as_tensor(z["tr"][i : i + 1]).float(),
        )
    return obj, out


def _cfg_overrides(base, items):
    kw = {}
    for item in items:
        k, _, v = item.partition("=")
        val = eval(v)  # noqa: S307 (a local trial script)
        default = getattr(base, k)
        kw[k] = val if default is None or val is None else type(default)(val)
    return base.with_(**kw)


def stage_summary(args) -> int:
    """Print the summary line of saved rows (``--rows``)."""
    rows = [json.loads(line) for line in open(args.rows)]
    print(summary(rows, args.rows))
    return 0


def stage_synth(args) -> int:
    from forcegrasp.model.evaluate.benchmark import object_rotations
    from forcegrasp.model.hand import HandLayer
    from forcegrasp.model.optimize import SynthConfig, synthesize

    layer = HandLayer.default()
    cfg = _cfg_overrides(SynthConfig(), args.cfg)
    rows: dict[str, list] = {
        k: [] for k in ("object", "rot", "k", "go", "pose", "tr", "type", "sec")
    }
    for name in args.objects:
        for i, r in enumerate(object_rotations(name, args.rotations, args.seed)):
            obj = _load(name, r)
            t0 = time.perf_counter()
            seed = zlib.crc32(f"{args.seed}:{name}:{i}".encode())
            res = synthesize(obj, args.n, seed=seed, config=cfg, layer=layer, progress=False)
            dt = (time.perf_counter() - t0) / len(res.grasps)
            for k, g in enumerate(res.grasps):
                for key, v in (("object", name), ("rot", i), ("k", k), ("go", g.global_orient),
                               ("pose", g.hand_pose), ("tr", g.transl), ("type", g.grasp_type),
                               ("sec", dt)):  # fmt: skip
                    rows[key].append(v)
            print(f"{name} rot {i}: {dt:.2f} s/grasp", file=sys.stderr, flush=True)
    np.savez(args.grasps, **{k: np.asarray(v) for k, v in rows.items()})
    return 0


def stage_score(args) -> int:
    import torch

    from forcegrasp.model.evaluate.benchmark import object_rotations
    from forcegrasp.model.evaluate.humanlike import humanlike_score
    from forcegrasp.model.evaluate.scoring import score_grasps
    from forcegrasp.model.hand import HandLayer
    from forcegrasp.model.optimize.closing import ClosingConfig, close_hand
    from forcegrasp.model.optimize.hold_check import hold_test

    layer = HandLayer.default()
    ccfg = _cfg_overrides(ClosingConfig(), args.cfg)
    z = np.load(args.grasps)
    rows = []
    keys = sorted({(str(o), int(r)) for o, r in zip(z["object"], z["rot"], strict=True)},
                  key=lambda t: (list(z["object"]).index(t[0]), t[1]))  # fmt: skip
    for name, ri in keys:
        if args.only and name not in args.only:
            continue
        sel = np.flatnonzero((z["object"] == name) & (z["rot"] == ri))
        rot = object_rotations(name, int(z["rot"].max()) + 1, args.seed)[ri]
        obj = _load(name, rot)
        params = {
            "global_orient": torch.as_tensor(z["go"][sel]).float(),
            "hand_pose": torch.as_tensor(z["pose"][sel]).float(),
            "transl": torch.as_tensor(z["tr"][sel]).float(),
        }
        close_s = np.zeros(len(sel))
        stops: list = [None] * len(sel)
        if args.close:
            ch = close_hand(params, obj, layer, ccfg)
            params = {k: v for k, v in ch.params().items() if k != "betas"}
            close_s = ch.seconds
            stops = ch.stops
        with torch.no_grad():
            out = layer(
                global_orient=params["global_orient"],
                hand_pose=params["hand_pose"] - layer.pose_offset,
                transl=params["transl"],
            )
        meshes = out.meshes()
        scores = score_grasps(meshes, obj, metrics=["displacement", "six_direction"])
        parts = [p for p in obj.convex_parts() if len(p.vertices) >= 4]
        for j, (m, s) in enumerate(zip(meshes, scores, strict=True)):
            hold = hold_test(m, obj.mesh, parts, np.array([0.0, 0.0, -1.0]))
            h = humanlike_score(m, obj)
            row = {
                "object": name, "rot": ri, "k": int(z["k"][sel[j]]), "type": str(z["type"][sel[j]]),
                "hold_1s": hold.held, "hold_cm": min(hold.displacement_cm, 1e3),
                "six": s.six_direction_held, "six_all": s.six_direction, "dist": s.distinction,
                "disp35": s.displacement_cm, "disp1s": s.displacement_1s_cm,
                "stable35": s.stable, "stable1s": s.stable_1s,
                "depth_mm": s.penetration_depth_mm, "contact": s.in_contact,
                "tray": h.tray, "opp": h.pad_opposition,
                "synth_s": float(z["sec"][sel[j]]), "close_s": float(close_s[j]),
                "stops": None if stops[j] is None else "".join(x[0] for x in stops[j]),
            }  # fmt: skip
            rows.append(row)
            print(json.dumps(row), file=sys.stderr, flush=True)
    if args.out:
        with open(args.out, "w") as f:
            for r in rows:
                f.write(json.dumps(r) + "\n")
    print(summary(rows, "closed " + " ".join(args.cfg) if args.close else "as synthesized"))
    return 0


def _auc(score: np.ndarray, label: np.ndarray) -> float:
    pos, neg = score[label], score[~label]
    if not len(pos) or not len(neg):
        return float("nan")
    return float(((pos[:, None] > neg[None]) + 0.5 * (pos[:, None] == neg[None])).mean())


def stage_balance(args) -> int:
    import torch

    from forcegrasp.model.evaluate.benchmark import object_rotations
    from forcegrasp.model.hand import HandLayer
    from forcegrasp.model.labelling.closing import initial_balance
    from forcegrasp.model.labelling.scene import build_scene, hold_test_params
    from forcegrasp.model.optimize.closing import ClosingConfig, close_hand

    layer = HandLayer.default()
    ccfg = _cfg_overrides(ClosingConfig(), args.cfg)
    z = np.load(args.grasps)
    rows = [json.loads(line) for line in open(args.rows)]
    stats = []
    for row in rows:
        i = int(np.flatnonzero((z["object"] == row["object"]) & (z["rot"] == row["rot"]) &
                               (z["k"] == row["k"]))[0])  # fmt: skip
        rot = object_rotations(row["object"], int(z["rot"].max()) + 1, args.seed)[row["rot"]]
        obj = _load(row["object"], rot)
        params = {
            "global_orient": torch.as_tensor(z["go"][i : i + 1]).float(),
            "hand_pose": torch.as_tensor(z["pose"][i : i + 1]).float(),
            "transl": torch.as_tensor(z["tr"][i : i + 1]).float(),
        }
        if args.close:
            ch = close_hand(params, obj, layer, ccfg)
            params = {k: v for k, v in ch.params().items() if k != "betas"}
        with torch.no_grad():
            mesh = layer(
                global_orient=params["global_orient"],
                hand_pose=params["hand_pose"] - layer.pose_offset,
                transl=params["transl"],
            ).mesh(0)
        parts = [p for p in obj.convex_parts() if len(p.vertices) >= 4]
        # Zero gravity: the squeeze alone (with gravity the forces also carry the weight).
        sc = build_scene(
            mesh, obj.mesh, parts, (0.0, 0.0, 0.0), hold_test_params(), allow_weak_gravity=True
        )
        b = initial_balance(sc)
        stats.append((row["hold_1s"], b.imbalance, b.total_normal_n, b.parts))
    a = np.asarray(stats, dtype=np.float64)
    # Per object rotation: the synthesizer's first grasp against the least imbalanced one.
    groups: dict[tuple[str, int], list[int]] = {}
    for j, row in enumerate(rows):
        groups.setdefault((row["object"], row["rot"]), []).append(j)
    first = [min(g, key=lambda j: rows[j]["k"]) for g in groups.values()]
    least = [min(g, key=lambda j: (a[j, 1], rows[j]["k"])) for g in groups.values()]
    print(
        f"per object rotation ({len(groups)}): the synthesizer's first grasp holds 1 s in "
        f"{100 * a[first, 0].mean():.1f} %, the least imbalanced of its grasps in "
        f"{100 * a[least, 0].mean():.1f} %, the best of them (an oracle) in "
        f"{100 * np.mean([a[g, 0].max() for g in groups.values()]):.1f} %"
    )
    held = a[:, 0] > 0.5
    for name, sel in (("held", held), ("fell", ~held)):
        s = a[sel]
        print(
            f"{name}: n={len(s)} imbalance median {np.median(s[:, 1]):.3f}, total normal force "
            f"median {np.median(s[:, 2]):.0f} N, parts in contact median {np.median(s[:, 3]):.0f}"
        )
    for t in (0.05, 0.1, 0.2, 0.3):
        print(
            f"imbalance > {t}: {100 * np.mean(a[held, 1] > t):.0f} % of the held grasps, "
            f"{100 * np.mean(a[~held, 1] > t):.0f} % of the fallen ones"
        )
    print(
        f"AUC for the MuJoCo 1 s hold: -imbalance {_auc(-a[:, 1], held):.3f}, total normal "
        f"force {_auc(a[:, 2], held):.3f}, parts in contact {_auc(a[:, 3], held):.3f}"
    )
    return 0


def _variant(text: str) -> dict:
    out: dict = {}
    for item in filter(None, text.split(",")):
        k, _, v = item.partition("=")
        if k not in ("duration", "threshold_cm", "friction"):
            raise SystemExit(
                f"recheck: unknown variant key {k!r} (duration, threshold_cm, friction)"
            )
        out[k] = float(v)
    return out


def stage_recheck(args) -> int:
    from dataclasses import replace

    from forcegrasp.model.hand import HandLayer
    from forcegrasp.model.labelling.scene import hold_test_params
    from forcegrasp.model.optimize.hold_check import hold_test

    layer = HandLayer.default()
    z = np.load(args.grasps)
    rows = [json.loads(line) for line in open(args.rows)]
    variants = {"base": {}} | {v: _variant(v) for v in args.variants}
    base = hold_test_params()
    out = []
    for row in rows:
        obj, hand = trial_hand(z, row, layer, args.seed)
        parts = [p for p in obj.convex_parts() if len(p.vertices) >= 4]
        rec = {"object": row["object"], "rot": row["rot"], "k": row["k"], "pyb1s": row["stable1s"]}
        for name, v in variants.items():
            fr = v.get("friction")
            params = (
                base if fr is None else replace(base, friction=(fr,) + tuple(base.friction[1:]))
            )
            r = hold_test(
                hand.mesh(0), obj.mesh, parts, np.array([0.0, 0.0, -1.0]),
                duration_s=v.get("duration", 1.0), threshold_cm=v.get("threshold_cm", 2.0),
                params=params,
            )  # fmt: skip
            rec[name] = bool(r.held)
        out.append(rec)
        print(json.dumps(rec), file=sys.stderr, flush=True)
    if args.out:
        with open(args.out, "w") as f:
            f.writelines(json.dumps(r) + "\n" for r in out)
    pos = sum(r["pyb1s"] for r in out)
    print(f"{len(out)} grasps, {pos} hold 1 s in PyBullet")
    print("| variant | held (MuJoCo) | precision | recall |\n|---|---|---|---|")
    for name in variants:
        held = [r for r in out if r[name]]
        tp = sum(r["pyb1s"] for r in held)
        print(f"| {name} | {len(held)} | {tp / max(1, len(held)):.2f} | {tp / max(1, pos):.2f} |")
    return 0


def stage_sheet(args) -> int:
    """A contact sheet of the grasps of a ``score`` run (``--rows``; ``--only`` objects, at most
    ``--max`` grasps), each captioned with its scores, seen from the hand's side."""
    from forcegrasp.model.hand import HandLayer
    from forcegrasp.model.render.draw import contact_sheet
    from forcegrasp.model.render.scene import hand_object_scene

    layer = HandLayer.default()
    z = np.load(args.grasps)
    rows = [json.loads(line) for line in open(args.rows)]
    rows = [r for r in rows if args.only is None or r["object"] in args.only][: args.max]
    scenes = []
    for row in rows:
        obj, out = trial_hand(z, row, layer, args.seed)
        scenes.append(hand_object_scene(
            out.mesh(0), obj,
            f"{row['object'][:14]} r{row['rot']}k{row['k']} {row['type'][:8]}\n"
            f"MJ1s {int(row['hold_1s'])} ({row['hold_cm']:.1f}cm) PyB1s {int(row['stable1s'])} "
            f"six {row['six']} opp {int(row['opp'])} tray {int(row['tray'])}",
        ))  # fmt: skip
    print(contact_sheet(scenes, args.sheet, cols=4))
    return 0


def summary(rows: list[dict], label: str) -> str:
    first = [r for r in rows if r["k"] == 0]

    def m(k: str) -> float:
        return float(np.nanmean([float(r[k]) for r in rows]))

    return (
        f"{label}: n={len(rows)} MuJoCo-1s {100 * m('hold_1s'):.1f}% six-all {100 * m('six_all'):.1f}% "
        f"six {m('six'):.2f}/6 dist {100 * m('dist'):.1f}% PyB35 {100 * m('stable35'):.1f}% "
        f"PyB1s {100 * m('stable1s'):.1f}% disp35 {m('disp35'):.2f}cm "
        f"depth {m('depth_mm'):.2f}mm (max {max(r['depth_mm'] for r in rows):.2f}) "
        f"opp {100 * m('opp'):.0f}% tray {100 * m('tray'):.0f}% "
        f"synth {m('synth_s'):.2f}s close {m('close_s'):.2f}s per grasp; first grasp per rotation "
        f"(n={len(first)}): MuJoCo-1s {100 * np.mean([r['hold_1s'] for r in first]):.1f}% "
        f"six-all {100 * np.mean([r['six_all'] for r in first]):.1f}% "
        f"PyB1s {100 * np.mean([r['stable1s'] for r in first]):.1f}%"
    )


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("stage", choices=("synth", "score", "balance", "summary", "sheet", "recheck"))
    ap.add_argument("--grasps", required=True, help="npz of the synthesized grasps")
    ap.add_argument("--objects", nargs="+", default=list(OBJECTS))
    ap.add_argument("--only", nargs="+", default=None, help="score only these objects")
    ap.add_argument("--rotations", type=int, default=3)
    ap.add_argument("--n", type=int, default=4, help="grasps per object rotation")
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--close", action="store_true", help="close the hands before scoring")
    ap.add_argument("--cfg", nargs="*", default=[], help="key=value overrides (SynthConfig for "
                    "synth, ClosingConfig for score)")  # fmt: skip
    ap.add_argument("--out", default=None)
    ap.add_argument("--rows", default=None, help="balance, sheet: the JSON lines of a score run")
    ap.add_argument("--sheet", default=None, help="sheet: the PNG to write")
    ap.add_argument("--max", type=int, default=12, help="sheet: at most this many grasps")
    ap.add_argument("--variants", nargs="*", default=[], help="recheck: hold-test variants, "
                    "each key=value[,key=value] of duration, threshold_cm, friction")  # fmt: skip
    args = ap.parse_args()
    import torch

    torch.set_num_threads(1)
    stages = {
        "synth": stage_synth,
        "score": stage_score,
        "balance": stage_balance,
        "sheet": stage_sheet,
        "summary": stage_summary,
        "recheck": stage_recheck,
    }
    return stages[args.stage](args)


if __name__ == "__main__":
    raise SystemExit(main())
