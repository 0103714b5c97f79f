"""``forcegrasp train``: train the force-aware generator on data set shards (v2, or v1).

A named recipe (``--config paper``, ``cpu``, ``cpu-no-force``: the ``cpu`` recipe without the
force branch, for the ``no-force`` ablation, or ``cpu-anchors``: the ``cpu`` recipe with the anchor
decoder in place of the contact and part cVAEs, and ``cpu-anchors-no-force``: that one without the
force branch) with any field overridden; validation split by
object (``--val-fraction``); one CSV row per epoch (``--csv``, default ``<out>.csv``); a checkpoint
every ``--save-every`` epochs that ``--resume`` continues from; the best validation checkpoint as
``<out stem>.best.pt``.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

# the names of ``forcegrasp.model.generator.train.CONFIGS`` (kept here so that the parser does not
# import torch; a test checks that the two agree)
CONFIG_NAMES = ("paper", "cpu", "cpu-no-force", "cpu-anchors", "cpu-anchors-no-force")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("data", type=Path, nargs="+", help="data set folders or .npz shards (v2, or v1)")
    p.add_argument("--out", required=True, type=Path, help="checkpoint file to write")
    p.add_argument("--config", choices=CONFIG_NAMES, default="paper", help="named recipe")
    p.add_argument("--epochs", type=int, default=None)
    p.add_argument("--batch-size", type=int, default=None)
    p.add_argument("--lr", type=float, default=None)
    p.add_argument("--n-points", type=int, default=None, help="points per object (default: all)")
    p.add_argument("--force-loss", choices=("l1", "ce"), default=None)
    p.add_argument(
        "--free-bits", type=float, default=None,
        help="KL nats per latent dimension left unpenalised (0: plain KL)",
    )  # fmt: skip
    p.add_argument(
        "--stability-weight", type=float, default=None,
        help="weight of the stability loss (paper: 2; the cpu recipes: 0.02)",
    )  # fmt: skip
    p.add_argument(
        "--stability-on", choices=("predicted-contact", "label-contact"), default=None,
        help="forces the stability loss judges: F_hat * C_hat (the paper's, the default) or F_hat "
        "on the labelled contact points (reaches the force stage only)",
    )  # fmt: skip
    p.add_argument("--kl-end", type=float, default=None, help="final KL weight")
    p.add_argument(
        "--kl-ramp-epochs", type=float, default=None,
        help="epochs over which the KL weight ramps up (default 1: the first epoch)",
    )  # fmt: skip
    p.add_argument(
        "--anchor-weight", type=float, default=None,
        help="weight of the anchor decoder's own term (cpu-anchors; default 0.1)",
    )  # fmt: skip
    p.add_argument(
        "--learned-prior", action="store_true",
        help="each cVAE stage's prior computed from its condition instead of N(0, I)",
    )  # fmt: skip
    p.add_argument(
        "--max-displacement", type=float, default=None, metavar="M",
        help="train and validate only on grasps whose labelling displacement after 1 s is below "
        "M metres (the grasps that held; default: all)",
    )  # fmt: skip
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--val-fraction", type=float, default=0.1, help="share of samples held out, by object"
    )
    p.add_argument("--csv", type=Path, default=None, help="per-epoch log (default <out>.csv)")
    p.add_argument(
        "--save-every", type=int, default=5, help="checkpoint every N epochs (0: end only)"
    )
    p.add_argument("--resume", action="store_true", help="continue from the checkpoint at --out")
    p.add_argument("--workers", type=int, default=1, help="processes to rebuild v2 records")
    p.add_argument("--verify", action="store_true", help="check every v2 record's map hash")


def run(args: argparse.Namespace) -> int:
    import json

    from forcegrasp.model.data.reader import load_training_samples, shard_files, split_by_object
    from forcegrasp.model.generator.train import (
        CONFIGS,
        held_samples,
        print_progress,
        train_generator,
    )

    try:  # the limit is checked before any data loads
        held_samples([], args.max_displacement)
    except ValueError as exc:
        print(f"forcegrasp train: --max-displacement: {exc}")
        return 2
    try:
        shards = shard_files(args.data)
    except FileNotFoundError as exc:
        print(exc)
        return 2
    if not shards:
        print(f"no .npz shards in {' '.join(map(str, args.data))}")
        return 2
    base, model_cfg = CONFIGS[args.config]
    changes = {
        k: v
        for k, v in {
            "epochs": args.epochs,
            "batch_size": args.batch_size,
            "lr": args.lr,
            "n_points": args.n_points,
            "seed": args.seed,
            "max_displacement_m": args.max_displacement,
        }.items()
        if v is not None
    }
    weight_changes = {
        k: v
        for k, v in {
            "force_loss": args.force_loss,
            "free_bits": args.free_bits,
            "stability": args.stability_weight,
            "stability_on": args.stability_on,
            "kl_end": args.kl_end,
            "kl_ramp_epochs": args.kl_ramp_epochs,
            "anchor": args.anchor_weight,
        }.items()
        if v is not None
    }
    if weight_changes:
        changes["weights"] = dataclasses.replace(base.weights, **weight_changes)
    cfg = dataclasses.replace(base, **changes)  # type: ignore[arg-type]
    if args.learned_prior:
        model_cfg = dataclasses.replace(model_cfg, learned_prior=True)

    def log(msg: str) -> None:
        print(msg, file=sys.stderr, flush=True)

    samples = load_training_samples(shards, verify=args.verify, workers=args.workers, log=log)
    train, val = split_by_object(samples, args.val_fraction, seed=args.seed)
    log(
        f"{len(samples)} samples from {len(shards)} shards: {len(train)} train, {len(val)} "
        f"validation ({len({s.object for s in val})} held-out objects)"
    )
    n_train = len(held_samples(train, cfg.max_displacement_m))
    n_val = len(held_samples(val, cfg.max_displacement_m))
    if cfg.max_displacement_m is not None:
        log(
            f"below {cfg.max_displacement_m} m of labelling displacement: {n_train} train, "
            f"{n_val} validation"
        )
    args.out.parent.mkdir(parents=True, exist_ok=True)
    csv = args.csv or args.out.with_suffix(".csv")
    try:
        res = train_generator(
            train, cfg, model_cfg, on_epoch=print_progress, save_every=args.save_every,
            save_path=args.out, val_samples=val, csv_path=csv, resume=args.resume,
        )  # fmt: skip
    except (FileNotFoundError, ValueError) as exc:
        print(f"forcegrasp train: {exc}", file=sys.stderr)
        return 2
    summary = {
        "samples": len(samples),
        "max_displacement_m": cfg.max_displacement_m,
        "train": n_train,
        "validation": n_val,
        "shards": len(shards),
        "config": args.config,
        "csv": str(csv),
        "mean_contact_force_n": res.mean_contact_force_n,
        "final": res.history[-1] if res.history else None,
    }
    print(json.dumps(summary, indent=2))
    return 0
