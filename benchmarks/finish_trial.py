"""Trial: the closing stage (``optimize.closing.close_hand``) as a final stage after the
keypoint-guided optimiser of the generator methods. Training objects only (``tune_synth.objects``),
never HO3D.

Issue 11 asks whether the synthesizer's closing step, run after the optimiser, makes the generator's
grasps hold. The optimiser's grasps barely touch (about 0.3 mm deepest vertex): the kind of grasp on
which the closing trial (``results/closing_trial``) measured its one clear gain. For each object
rotation one generator draw is made; its keypoints are chosen with the predicted forces (``pred``,
the shipped ``force-aware``), with the training mean force (``mean``, the ``avg-force``
ablation), with the expected force under the predicted bin probabilities (``expect``, no
soft-argmax sharpening) or with the predicted force plus the training mean at every point
(``sum``); each is optimised once, scored, then closed with each closing setting and scored again,
so every comparison is paired on the same optimised hand.

Closing settings (``--close NAME ...``, from ``CLOSINGS``; default ``c3``; none with a bare
``--close``): ``c3`` the synthesizer's stage as it is (four fingers, 3 mm target depth); ``c2`` a
2 mm target. Optimiser fits (``--fit NAME ...``, from ``FITS``; default ``base``, the paper's):
other keypoint weights and keypoint target offsets; ``flip`` adds the two half-turned stage-1
starts (``OptimConfig.stage1_flips``), ``s2pene`` the SDF penetration term to stage 2
(``OptimConfig.stage2_w_pene``).

``--draws K``: K generator draws per object rotation instead of one; each force variant chooses
its keypoints on every draw and keeps the draw of least keypoint stability energy
(``force_aware.least_energy_draw``), which alone is optimised (variants named ``<forces>-d<K>``).

Run: ``python benchmarks/finish_trial.py --set full --rotations 3 --out t.jsonl`` (``--shard 0/2``
runs every second object rotation, for two processes); ``--summarize FILE...`` prints the paired
comparison (``keypoint_force_trial.paired_summary``, against ``--base``, default ``pred mean``).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from typing import Any

import numpy as np

CLOSINGS = {"c3": {}, "c2": {"target_depth_m": 0.002}}

# Fits: (keypoint target offset along the outward normal, metres; OptimConfig fields). ``base`` is the
# paper's optimiser (r = 5 mm, w_kp 0.2), shipped until 2026-12-25; ``s2pene`` is the one shipped since
# (``optimize.config.generator_optim_config``); smaller offsets pull the keypoint parts' centres
# closer to the surface, a squeeze at the keypoints only (the parts that carry the forces).
FITS: dict[str, tuple[float, dict]] = {
    "base": (0.005, {}),
    "kp1": (0.005, {"w_kp": 1.0}),
    "kp2": (0.005, {"w_kp": 2.0}),
    "kp3": (0.005, {"w_kp": 3.0}),
    "kp5": (0.005, {"w_kp": 5.0}),
    "off3": (0.003, {}),
    "off3-kp1": (0.003, {"w_kp": 1.0}),
    "off2-kp1": (0.002, {"w_kp": 1.0}),
    "off1-kp1": (0.001, {"w_kp": 1.0}),
    "flip": (0.005, {"stage1_flips": True}),
    "s2pene": (0.005, {"stage2_w_pene": 0.5}),
    "flip-s2pene": (0.005, {"stage1_flips": True, "stage2_w_pene": 0.5}),
    "s2pene2": (0.005, {"stage2_w_pene": 2.0}),
    "s2pene-kp1": (0.005, {"stage2_w_pene": 0.5, "w_kp": 1.0}),
}


def energy_order(kps: list[Any], tie_tol: float = 1e-9) -> list[int]:
    """Draws with keypoints by keypoint energy, least first; energies within ``tie_tol`` of zero
    count as zero and ties keep the draw order (as ``force_aware.least_energy_draw``, whose
    choice comes first)."""
    e = {d: float(k.energy) for d, k in enumerate(kps) if k is not None}
    return sorted(e, key=lambda d: (0.0 if e[d] <= tie_tol else e[d], d))


def humanlike_choice(scores: list[Any]) -> int:
    """The first of ``scores`` (``humanlike.HumanlikeScore``) with pad opposition and no tray pose,
    else the first with pad opposition, else 0."""
    for want in (lambda h: h.pad_opposition and not h.tray, lambda h: h.pad_opposition):
        for i, h in enumerate(scores):
            if want(h):
                return i
    return 0


AXES6 = np.vstack([np.eye(3), -np.eye(3)])[[0, 3, 1, 4, 2, 5]]  # +x, -x, +y, -y, +z, -z


def sphere32() -> np.ndarray:
    """(32, 3) directions spread over the sphere, tied to no axis (``assess.ranking_directions``)."""
    from forcegrasp.model.optimize.assess import ranking_directions

    return ranking_directions(32)


def direction_qp(obj: Any, hand: Any, b: int, directions: np.ndarray = AXES6) -> list[float]:
    """The force-closure QP energy of grasp ``b`` of ``hand`` (a ``HandOutput``) under gravity
    along each of ``directions`` (D, 3) unit, object frame (``assess.direction_energies`` at
    osqp's default tolerance 1e-8, as the trial's rows were made; |a|^2, m^2/s^4; 0: the contacts
    can hold the 1 kg object). Default: the six axis directions. (The trial's rows gave a grasp
    with no part in contact inf; ``direction_energies`` gives it |g|^2, the worst a grasp can
    score in any direction.)"""
    from forcegrasp.model.optimize.assess import direction_energies

    return direction_energies(obj, hand.take([b]), directions, tol=1e-8)[0].tolist()


def six_direction_energy(kp: Any, obj: Any, gravity_mps2: np.ndarray) -> float:
    """The stability energies of keypoint selection ``kp`` (its centres, normals and forces) summed
    over six gravity directions of the same magnitude as ``gravity_mps2 (3,)``: ``+-g`` and
    ``+-`` two unit directions orthogonal to it (a fixed frame about ``g``: a method does not know
    the world's other axes). Inertia as in keypoint selection (over ``obj.points``). 0 means the
    keypoints hold the object however gravity is turned among those six. For ``--select six-tie``
    and ``six-sum`` (trialled, not adopted: ``results/draw_selection_trial/report.md``)."""
    from forcegrasp.model.stability import default_inertia, stability_energy_many

    g = np.asarray(gravity_mps2, dtype=np.float64).reshape(3)
    mag = float(np.linalg.norm(g))
    e0 = g / mag
    helper = np.eye(3)[int(np.argmin(np.abs(e0)))]
    e1 = np.cross(e0, helper)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(e0, e1)
    inertia = float(default_inertia(obj.points, np.zeros(3), 1.0)) or 1.0
    problem = [(np.asarray(kp.centres), np.asarray(kp.normals), np.asarray(kp.forces))]
    total = 0.0
    for d in (e0, -e0, e1, -e1, e2, -e2):
        res = stability_energy_many(
            problem, gravity_mps2=mag * d, inertia=inertia, allow_weak_gravity=True
        )
        total += float(res.energy[0])
    return total


THUMB_PARTS = (13, 14, 15)  # hand.constants: joints 13-15 are the thumb's, 0 the palm


def keypoint_opposition(kp: Any) -> bool:
    """Whether keypoint selection ``kp`` has a thumb part and a finger part (not the palm) whose
    object normals are more than 90 degrees apart (the thumb opposing a finger across the object)."""
    parts = np.asarray(kp.parts)
    normals = np.asarray(kp.normals)
    thumb = [i for i, p in enumerate(parts) if p in THUMB_PARTS]
    finger = [i for i, p in enumerate(parts) if 0 < p < THUMB_PARTS[0]]
    return any(float(normals[a] @ normals[b]) < 0.0 for a in thumb for b in finger)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--set", choices=("small", "full"), default="small")
    ap.add_argument("--rotations", type=int, default=2)
    ap.add_argument("--seed", type=int, default=100)
    ap.add_argument(
        "--forces", nargs="+", default=["pred", "mean"], choices=("pred", "mean", "expect", "sum")
    )
    ap.add_argument("--close", nargs="*", default=["c3"], choices=sorted(CLOSINGS))
    ap.add_argument("--fit", nargs="+", default=["base"], choices=list(FITS))
    ap.add_argument("--draws", type=int, default=1, help="draws per object rotation (see above)")
    ap.add_argument(
        "--select", nargs="+", default=["energy"],
        choices=("energy", "six-tie", "six-sum", "opp-tie", "hl2", "hl3", "hl4", "all3", "all8"),
        help="how the draw is chosen: least energy; ties broken by the six-direction energy; "
        "least energy plus six-direction energy; ties to the first draw whose keypoints oppose "
        "the thumb to a finger (keypoint_opposition); hlK: the K draws of least energy are all "
        "optimised and the first final hand (by energy) with pad opposition and no tray pose is "
        "kept (humanlike_choice); all3: the 3 least-energy draws are optimised and every one is "
        "scored, with its contacts' force-closure energy under the six axis directions and under 32 "
        "directions over the sphere (direction_qp; a row per candidate, 'cand' its rank); all8: "
        "the same with all 8 draws (--draws 8); rows of both also carry 'qp16', the energies "
        "under the -ranked methods' 16 directions as they solve them (assess.direction_energies)",
    )  # fmt: skip
    ap.add_argument(
        "--shard", default="0/1", help="i/n: run the object rotations k with k %% n == i"
    )
    ap.add_argument("--out", default=None, help="JSON lines of every grasp")
    ap.add_argument(
        "--tag", default="", help="prefix of every variant name (another checkpoint, say: set "
        "$FORCEGRASP_GENERATOR_CHECKPOINT and tag its rows)",
    )  # fmt: skip
    ap.add_argument("--summarize", nargs="+", default=None, help="JSON-lines files to compare")
    ap.add_argument(
        "--base", nargs="+", default=["pred", "mean"], help="variants --summarize compares against"
    )
    args = ap.parse_args()
    sys.path.insert(0, "benchmarks")
    if args.summarize:
        from keypoint_force_trial import paired_summary

        rows_in = [json.loads(x) for f in args.summarize for x in open(f) if x.strip()]
        print(paired_summary(rows_in, tuple(args.base)))
        return 0

    import torch

    torch.set_num_threads(1)
    from keypoint_force_trial import object_draws
    from tune_synth import record, score_row, summary_line, write_rows

    from forcegrasp.model.ablations import with_mean_force
    from forcegrasp.model.evaluate.benchmark import hands_from_method_output
    from forcegrasp.model.evaluate.humanlike import humanlike_score
    from forcegrasp.model.force_aware import (
        force_keypoints,
        least_energy_draw,
        optimise_on_maps,
        select_draws,
    )
    from forcegrasp.model.hand import HandLayer
    from forcegrasp.model.optimize import OptimConfig
    from forcegrasp.model.optimize.assess import direction_energies
    from forcegrasp.model.optimize.closing import ClosingConfig, close_hand
    from forcegrasp.model.optimize.optimizer import pose_argument

    shard_i, shard_n = (int(x) for x in args.shard.split("/"))
    layer = HandLayer.default()
    rows: list[dict] = []
    draws = object_draws(args.set, args.rotations, args.seed, (shard_i, shard_n), args.draws)
    dirs32 = sphere32()  # the same 32 directions for every candidate
    for name, i, obj, seed, maps, mean_n, g in draws:
        combos = ((fv, fit, sel) for fv in args.forces for fit in args.fit for sel in args.select)
        for fv, fit, sel in combos:
            if fv == "pred":
                m = maps
            elif fv == "expect":  # the expected force under the bin probabilities (no sharpening)
                m = dataclasses.replace(maps, force=maps.force_expected)
            elif fv == "sum":  # the predicted force plus the training mean at every point
                assert maps.force is not None
                m = dataclasses.replace(maps, force=maps.force + mean_n)
            else:
                m = with_mean_force(maps, mean_n)
            offset_m, kw = FITS[fit]
            t0 = time.perf_counter()
            rule = force_keypoints(g)
            every = [rule(obj, m, d) for d in range(args.draws)]
            j = least_energy_draw(every)
            if sel in ("six-tie", "six-sum", "opp-tie"):
                six = (
                    [np.inf if k is None else six_direction_energy(k, obj, g) for k in every]
                    if sel.startswith("six")
                    else []
                )
                e = np.array([np.inf if k is None else float(k.energy) for k in every])
                tied = np.nonzero(e <= e.min() + 1e-9)[0]
                if sel == "six-tie":
                    j = int(tied[np.argmin([six[t] for t in tied])])
                elif sel == "opp-tie":
                    opposed = [t for t in tied if keypoint_opposition(every[t])]
                    j = int(opposed[0]) if opposed else int(tied[0])
                else:
                    j = int(np.argmin(e + np.array(six)))
            many = sel.startswith("hl") or sel.startswith("all")
            rows_k = energy_order(every)[: int(sel[-1])] if many else [j]
            m = select_draws(m, rows_k)
            kps = [
                dataclasses.replace(
                    every[d], targets=every[d].centres + offset_m * every[d].normals
                )
                for d in rows_k
            ]
            res = optimise_on_maps(obj, m, kps, seed, layer, OptimConfig().with_(**kw))
            meshes, _ = hands_from_method_output(res.hand)
            pick = 0
            if sel.startswith("all"):
                name_a = args.tag + f"{fv}-{fit}-d{args.draws}-{sel}"
                for c, (d, mesh) in enumerate(zip(rows_k, meshes, strict=True)):
                    row = {"variant": name_a, "sec": time.perf_counter() - t0, "cand": c,
                           "draw": d, "object": name, "rot": i,
                           "seed": args.seed, "kp_energy": every[d].energy,
                           "qp6": direction_qp(obj, res.hand, c),
                           "qp32": direction_qp(obj, res.hand, c, dirs32),
                           "qp16": direction_energies(obj, res.hand.take([c]))[0].tolist()}  # fmt: skip
                    record(rows, row | score_row(mesh, obj))
                continue
            if sel.startswith("hl"):
                pick = humanlike_choice([humanlike_score(h, obj) for h in meshes])
                j, kps, meshes = rows_k[pick], [kps[pick]], [meshes[pick]]
            dt = time.perf_counter() - t0
            name_v = args.tag + (fv if fit == "base" else f"{fv}-{fit}")
            name_v += f"-d{args.draws}" if args.draws > 1 else ""
            name_v += f"-{sel}" if sel != "energy" else ""
            base = {"object": name, "rot": i, "seed": args.seed, "kp_energy": kps[0].energy,
                    "draw": j, "kp_opp": keypoint_opposition(kps[0]),
                    "kp_force_n": float(np.sum(kps[0].forces))}  # fmt: skip
            record(rows, {"variant": name_v, "sec": dt} | base | score_row(meshes[0], obj))
            params = {"global_orient": res.global_orient[pick : pick + 1],
                      "hand_pose": res.hand_pose[pick : pick + 1],
                      "transl": res.transl[pick : pick + 1],
                      "betas": res.betas[pick : pick + 1]}  # fmt: skip
            for c in args.close:
                t1 = time.perf_counter()
                ch = close_hand(params, obj, layer, ClosingConfig(**CLOSINGS[c]))
                with torch.no_grad():
                    out = layer(
                        global_orient=ch.global_orient,
                        hand_pose=pose_argument(layer, ch.hand_pose),
                        betas=ch.betas,
                        transl=ch.transl,
                    )
                meshes_c, _ = hands_from_method_output(out)
                row = {"variant": f"{name_v}-{c}", "sec": dt + time.perf_counter() - t1}
                row |= base | score_row(meshes_c[0], obj)
                row |= {"close_failed": ch.failed[0], "close_stops": ",".join(ch.stops[0])}
                record(rows, row)
    write_rows(args.out, rows)
    for v in sorted({r["variant"] for r in rows}):
        print(summary_line(f"{v:10s}", [r for r in rows if r["variant"] == v]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
