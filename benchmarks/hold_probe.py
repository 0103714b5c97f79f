"""Probes of why a static hand holds an object in the MuJoCo hold test, or does not.

The hold scene is the synthesizer's check (``optimize.hold_check.hold_test``): the evaluation's
contact settings, 1 kg, gravity -z, 1 s, held within 2 cm. Training objects only.

Stage ``pads``: two flat box pads (a crafted thumb tip and index tip) on opposite faces of a
6.5 x 6.5 x 17 cm box, for pad sizes, heights off the centre of mass and squeeze depths: the
friction hold a perfect opposing pinch gets.

Stage ``contacts``: for the grasps of a ``closing_trial.py`` run of one object, the contacts of the
hold scene at its first step (per hand part: normal force, its direction on the object, the
deepest contact) and the object's path over 1 s.

Stage ``settle``: for the grasps of a ``closing_trial.py`` run, relax the object in zero gravity
(quasi-static: its velocity zeroed after each 1 ms step), move the hand by the inverse of the
object's motion, and hold-test that pose: does a balanced squeeze hold where the raw pose fell?

Run (from the repository root, ``PYTHONPATH=$PWD``, one thread):
    python benchmarks/hold_probe.py pads
    python benchmarks/hold_probe.py contacts --grasps G.npz --rows R.jsonl --object shape:23 \
        [--type precision_pinch] [--max 4]
    python benchmarks/hold_probe.py settle --grasps G.npz --rows R.jsonl --objects shape:23
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

DOWN = np.array([0.0, 0.0, -1.0])


def stage_pads(args) -> int:
    import trimesh

    from forcegrasp.model.labelling.crafted import INDEX_TIP, THUMB_TIP, box_hand, convex_object
    from forcegrasp.model.optimize.hold_check import hold_test

    ext = (0.065, 0.065, 0.17)
    obj = convex_object(trimesh.creation.box(extents=ext))
    t = 0.01  # pad thickness
    for pad in (0.015, 0.03):
        for off in (0.0, 0.04):
            for sq in (0.0005, 0.001, 0.002, 0.003, 0.004):
                cx = ext[0] / 2 + t / 2 - sq
                hand = box_hand(
                    [
                        (THUMB_TIP, (t, pad, pad), (-cx, 0.0, off)),
                        (INDEX_TIP, (t, pad, pad), (cx, 0.0, off)),
                    ]
                )
                r = hold_test(hand, obj.mesh, obj.convex_parts(), DOWN)
                print(
                    f"pads {pad * 100:.1f} cm square, {off * 100:.0f} cm above the centre of mass, "
                    f"squeeze {sq * 1000:.1f} mm: held {r.held}, moved {r.displacement_cm:.2f} cm",
                    flush=True,
                )
    return 0


def _grasps(args, names):
    """Yield (row, hand mesh, object, convex parts) for the rows of ``names``."""
    sys.path.insert(0, str(Path(__file__).parent))
    from closing_trial import trial_hand

    from forcegrasp.model.hand import HandLayer

    z = np.load(args.grasps)
    layer = HandLayer.default()
    for line in open(args.rows):
        row = json.loads(line)
        if row["object"] not in names:
            continue
        obj, out = trial_hand(z, row, layer, args.seed)
        parts = [p for p in obj.convex_parts() if len(p.vertices) >= 4]
        yield row, out.mesh(0), obj, parts


def stage_contacts(args) -> int:
    import mujoco

    from forcegrasp.model.labelling.scene import build_scene, hold_test_params

    f6 = np.zeros(6)
    done = 0
    for row, mesh, obj, parts in _grasps(args, {args.object}):
        if done >= args.max:
            break
        if args.type and row["type"] != args.type:
            continue
        done += 1
        sc = build_scene(mesh, obj.mesh, parts, 9.81 * DOWN, hold_test_params())
        d = mujoco.MjData(sc.model)
        mujoco.mj_forward(sc.model, d)
        per: dict[int, list] = {}
        for c in range(d.ncon):
            con = d.contact[c]
            mujoco.mj_contactForce(sc.model, d, c, f6)
            part = sc.geom_part.get(int(con.geom1), sc.geom_part.get(int(con.geom2)))
            # The frame's first row is the normal from geom1 to geom2; the force acts on geom2.
            on_obj = con.frame[:3] * (1.0 if int(con.geom2) in sc.object_geoms else -1.0)
            e = per.setdefault(int(part), [0.0, np.zeros(3), 0.0])
            e[0] += f6[0]
            e[1] += f6[0] * on_obj
            e[2] = min(e[2], float(con.dist))
        print(
            f"\n{row['object']} rotation {row['rot']} grasp {row['k']} ({row['type']}): held 1 s "
            f"{row['hold_1s']}, pad opposition {row['opp']}, tray {row['tray']}"
        )
        for part, (f, fv, dist) in sorted(per.items()):
            direction = np.round(fv / max(f, 1e-9), 2)
            print(
                f"  part {part:2d}: normal force {f:6.1f} N, on the object along {direction}, "
                f"deepest {-dist * 1000:4.1f} mm"
            )
        a = sc.object_qpos_adr
        p0 = d.qpos[a : a + 3].copy()
        for step in range(1000):
            mujoco.mj_step(sc.model, d)
            if step + 1 in (10, 50, 200, 1000):
                moved = np.round((d.qpos[a : a + 3] - p0) * 100, 2)
                print(f"  after {step + 1} ms: moved {moved} cm, {d.ncon} contacts")
    return 0


def stage_settle(args) -> int:
    import mujoco
    from scipy.spatial.transform import Rotation

    from forcegrasp.model.labelling.scene import build_scene, hold_test_params
    from forcegrasp.model.optimize.hold_check import hold_test

    res = []
    for row, mesh, obj, parts in _grasps(args, set(args.objects)):
        t0 = time.perf_counter()
        sc = build_scene(
            mesh, obj.mesh, parts, (0.0, 0.0, 0.0), hold_test_params(), allow_weak_gravity=True
        )
        d = mujoco.MjData(sc.model)
        a, va = sc.object_qpos_adr, sc.object_qvel_adr
        p0, q0 = d.qpos[a : a + 3].copy(), d.qpos[a + 3 : a + 7].copy()
        for _ in range(args.steps):
            mujoco.mj_step(sc.model, d)
            d.qvel[va : va + 6] = 0.0
        p = d.qpos[a : a + 3] - p0
        rot = (
            Rotation.from_quat(d.qpos[a + 3 : a + 7][[1, 2, 3, 0]])
            * Rotation.from_quat(q0[[1, 2, 3, 0]]).inv()
        )
        r = rot.as_matrix()
        # The object moved by (r, p) about its centre of mass: the hand in its frame is r^T (v - p).
        moved = replace(mesh, vertices=(mesh.vertices - p) @ r, joints=(mesh.joints - p) @ r)
        h = hold_test(moved, obj.mesh, parts, DOWN)
        res.append(
            (row["hold_1s"], h.held, np.linalg.norm(p) * 100, np.degrees(rot.magnitude()),
             time.perf_counter() - t0)
        )  # fmt: skip
        print(
            f"{row['object']} rotation {row['rot']} grasp {row['k']} ({row['type']}): held before "
            f"{row['hold_1s']}, after settling {h.held}; settled {res[-1][2]:.2f} cm, "
            f"{res[-1][3]:.1f} deg",
            flush=True,
        )
    a_ = np.asarray(res, dtype=np.float64)
    print(
        f"n={len(a_)}: held 1 s before {100 * a_[:, 0].mean():.1f} %, after settling "
        f"{100 * a_[:, 1].mean():.1f} %; median settling {np.median(a_[:, 2]):.2f} cm, "
        f"{np.median(a_[:, 3]):.1f} deg; {a_[:, 4].mean():.2f} s per grasp"
    )
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("stage", choices=("pads", "contacts", "settle"))
    ap.add_argument("--grasps", help="npz of closing_trial.py synth")
    ap.add_argument("--rows", help="JSON lines of closing_trial.py score on those grasps")
    ap.add_argument("--object", help="contacts: the object")
    ap.add_argument("--objects", nargs="+", default=[], help="settle: the objects")
    ap.add_argument("--max", type=int, default=4, help="contacts: at most this many grasps")
    ap.add_argument("--type", default=None, help="contacts: only grasps of this type")
    ap.add_argument("--steps", type=int, default=300, help="settle: quasi-static steps of 1 ms")
    ap.add_argument("--seed", type=int, default=7, help="the rotations' seed (closing_trial's)")
    args = ap.parse_args(argv)
    import torch

    torch.set_num_threads(1)
    return {"pads": stage_pads, "contacts": stage_contacts, "settle": stage_settle}[args.stage](
        args
    )


if __name__ == "__main__":
    raise SystemExit(main())
