"""Trial: which forces should pick the keypoints? Training objects only (``tune_synth.objects``),
never HO3D.

The shipped ``force-aware`` generator's per-point forces are small: on the tuning set the summed
predicted force over the contact points is a few newtons, so no three keypoints can hold the 1 kg
object of the stability energy and the selection picks the least-bad combination. The ``avg-force``
ablation's mean force, summed over the same points, is ten or more times larger. This trial keeps
the generator's maps (same samples: one draw per object rotation, the same seed for every variant)
and changes only the forces that go into keypoint selection:

- ``pred``: the predicted forces, soft-argmax decoded (the shipped ``force-aware``);
- ``mean``: every point at the training mean contact force (the ``avg-force`` ablation);
- ``pred-level``: the predicted forces scaled per grasp so that their mean over the contact points
  is the training mean contact force: the prediction's distribution at the mean predictor's level;
- ``expect``: the expected force under the predicted bin probabilities (no soft-argmax);
- ``pred-unireg`` / ``mean-unireg``: ``pred`` / ``mean`` keypoints, but the optimiser's stage-1
  registration weights the keypoints equally (the paper's text) instead of by their forces (the
  authors' code, PROTOCOL.md).

Each grasp is scored as ``tune_synth`` scores (PyBullet 35 steps and 1 s, MuJoCo six directions,
depth, volume, tray, pad opposition), with the selection's stability energy and keypoint forces.

Run: ``python benchmarks/keypoint_force_trial.py --set full --rotations 3 --variant pred mean --out t.jsonl``;
``--summarize FILE...`` prints the paired comparison of JSON-lines files instead (grasps matched by
seed, object and rotation).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
import zlib
from collections.abc import Iterator
from typing import Any

import numpy as np

VARIANTS = ("pred", "mean", "pred-level", "expect", "pred-unireg", "mean-unireg")


def level_forces(force: np.ndarray, contact: np.ndarray, mean_n: float, thr: float) -> np.ndarray:
    """``force (B, N)`` scaled per row so its mean over points with ``contact > thr`` is ``mean_n``."""
    out = force.copy()
    for i in range(force.shape[0]):
        c = contact[i] > thr
        s = float(force[i][c].mean()) if c.any() else 0.0
        if s > 0:
            out[i] = force[i] * (mean_n / s)
    return out


DEPTH_LIMIT_MM = 5.0
"""The distinction test's depth limit: a hand that sinks deeper can count as stable in PyBullet
by penetration alone, so the summary also gives the rates with deeper grasps counted as failures."""


def shallow(rows: list[dict]) -> list[dict]:
    """``rows`` with ``stable`` and ``stable_1s`` false where the grasp is deeper than
    ``DEPTH_LIMIT_MM``."""
    out = []
    for r in rows:
        ok = float(r["depth"]) <= DEPTH_LIMIT_MM
        out.append(r | {"stable": r["stable"] and ok, "stable_1s": r["stable_1s"] and ok})
    return out


def object_draws(
    which: str, rotations: int, seed: int, shard: tuple[int, int] = (0, 1), n_draws: int = 1
) -> Iterator[tuple[str, int, Any, int, Any, float, np.ndarray]]:
    """The trials' grasps: every object rotation of the tuning set ``which`` (``tune_synth``)
    with one draw of the shipped (or configured) generator, seeded per object rotation, so that
    every variant and every script sees the same draws. ``shard (i, n)``: only the object
    rotations ``k`` with ``k % n == i``. ``n_draws``: the maps hold that many draws (rows). Yields ``(name, i, obj, draw_seed, maps, mean_force_n,
    gravity_mps2)``."""
    from tune_synth import objects

    from forcegrasp.model.evaluate.benchmark import gravity_in_file_frame, object_rotations
    from forcegrasp.model.force_aware import checkpoint_path, sample_maps
    from forcegrasp.model.generator.train import checkpoint_info, load_checkpoint
    from forcegrasp.model.gravity import gravity_from_direction
    from forcegrasp.model.objects import load_object

    mean_n = float(checkpoint_info(checkpoint_path()).mean_contact_force_n)
    model, bins = load_checkpoint(checkpoint_path())
    g = gravity_from_direction(np.array([0.0, 0.0, -1.0]))
    k = -1
    for name, src in objects(which):
        for i, r in enumerate(object_rotations(name, rotations, seed)):
            k += 1
            if k % shard[1] != shard[0]:
                continue
            obj = load_object(src, gravity=gravity_in_file_frame(r), name=name)
            draw_seed = zlib.crc32(f"{seed}:{name}:{i}".encode())
            maps = sample_maps(model, bins, obj, n_draws, g, draw_seed)
            assert maps.force is not None
            yield name, i, obj, draw_seed, maps, mean_n, g


def paired_summary(rows: list[dict], bases: tuple[str, ...] = ("pred", "mean")) -> str:
    """Means per variant over the grasps that every variant has (also with grasps deeper than
    ``DEPTH_LIMIT_MM`` counted as not stable), and each variant's paired difference from each of
    ``bases`` (percentage points, with the standard error)."""
    by: dict[str, dict[tuple, dict]] = {}
    for r in rows:
        by.setdefault(r["variant"], {})[(r.get("seed"), r["object"], r["rot"])] = r
    keys = sorted(set.intersection(*(set(v) for v in by.values())), key=str)
    lines = [f"{len(keys)} grasps in every variant"]
    for v in sorted(by):
        s = [by[v][k] for k in keys]
        sh = shallow(s)

        def m(key: str, rows_: list[dict] = s) -> float:
            return float(np.mean([float(r[key]) for r in rows_]))

        lines.append(
            f"{v:12s} disp {m('disp'):.2f} stable {100 * m('stable'):.1f} 1s "
            f"{100 * m('stable_1s'):.1f} dist {100 * m('dist'):.1f} six {m('six'):.2f} "
            f"depth {m('depth'):.2f}mm vol {m('vol'):.2f} contact {100 * m('contact'):.1f} "
            f"kpE {m('kp_energy'):.1f} E=0 {100 * np.mean([r['kp_energy'] < 1e-3 for r in s]):.0f}% "
            f"kpF(median) {np.median([r['kp_force_n'] for r in s]):.1f}N "
            f"within {DEPTH_LIMIT_MM:g}mm: stable {100 * m('stable', sh):.1f} "
            f"1s {100 * m('stable_1s', sh):.1f} deeper {sum(r['depth'] > DEPTH_LIMIT_MM for r in s)}"
        )
    for base in bases:
        for v in sorted(by):
            if v == base or base not in by:
                continue
            parts = []
            for key, scale in (("stable", 100), ("stable_1s", 100), ("dist", 100), ("six", 1)):
                d = np.array([float(by[v][k][key]) - float(by[base][k][key]) for k in keys])
                sd = d.std(ddof=1) / np.sqrt(len(d)) if len(d) > 1 else float("nan")
                parts.append(f"{key} {scale * d.mean():+.2f} +- {scale * sd:.2f}")
            lines.append(f"{v:12s} - {base:5s}: " + "  ".join(parts))
    return "\n".join(lines)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--set", choices=("small", "full"), default="small")
    ap.add_argument("--rotations", type=int, default=2)
    ap.add_argument("--seed", type=int, default=100)
    ap.add_argument("--variant", nargs="+", default=list(VARIANTS), choices=VARIANTS)
    ap.add_argument("--out", default=None, help="JSON lines of every grasp")
    ap.add_argument("--summarize", nargs="+", default=None, help="JSON-lines files to compare")
    args = ap.parse_args()
    if args.summarize:
        rows_in = [json.loads(x) for f in args.summarize for x in open(f) if x.strip()]
        print(paired_summary(rows_in))
        return 0

    import torch

    torch.set_num_threads(1)
    sys.path.insert(0, "benchmarks")
    from tune_synth import record, score_row, summary_line, write_rows

    from forcegrasp.model.ablations import with_mean_force
    from forcegrasp.model.evaluate.benchmark import hands_from_method_output
    from forcegrasp.model.force_aware import keypoints_for_maps, optimise_on_maps
    from forcegrasp.model.hand import HandLayer
    from forcegrasp.model.keypoints import CONTACT_THRESHOLD

    layer = HandLayer.default()
    rows = []
    for name, i, obj, seed, maps, mean_n, g in object_draws(args.set, args.rotations, args.seed):
        for v in args.variant:
            t0 = time.perf_counter()
            if v in ("pred", "pred-unireg"):
                f = maps.force
            elif v in ("mean", "mean-unireg"):
                f = with_mean_force(maps, mean_n).force
            elif v == "pred-level":
                f = level_forces(maps.force, maps.contact, mean_n, CONTACT_THRESHOLD)
            else:  # expect: the same draw, decoded as an expectation
                f = maps.force_expected
            m = dataclasses.replace(maps, force=f)
            kps = keypoints_for_maps(obj, m, g)
            fit = kps
            if v.endswith("-unireg"):
                fit = [dataclasses.replace(k, forces=np.ones_like(k.forces)) for k in kps]
            res = optimise_on_maps(obj, m, fit, seed, layer)
            dt = time.perf_counter() - t0
            meshes, _ = hands_from_method_output(res.hand)
            row = {"variant": v, "object": name, "rot": i, "sec": dt}
            row |= score_row(meshes[0], obj)
            row |= {
                "kp_energy": kps[0].energy,
                "kp_force_n": float(np.sum(kps[0].forces)),
                "kp_parts": [int(p) for p in kps[0].parts],
                "seed": args.seed,
            }
            record(rows, row)
    write_rows(args.out, rows)
    for v in args.variant:
        sel = [r for r in rows if r["variant"] == v]
        e = np.mean([r["kp_energy"] for r in sel])
        kf = np.median([r["kp_force_n"] for r in sel])
        print(summary_line(f"{v:12s}", sel) + f" kpE {e:.1f} kpF {kf:.1f}N")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
