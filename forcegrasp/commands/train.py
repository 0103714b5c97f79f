"""``forcegrasp train``: train the force-aware generator on dataset shards."""

from __future__ import annotations

import argparse
from pathlib import Path


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("data", type=Path, nargs="+", help="data set folders or .npz shards (v2, or v1)")
    p.add_argument("--out", required=True, type=Path, help="checkpoint file to write")
    p.add_argument("--epochs", type=int, default=100)
    p.add_argument("--batch-size", type=int, default=8)
    p.add_argument("--lr", type=float, default=1e-3)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--save-every", type=int, default=5, help="checkpoint every N epochs (0: end only)"
    )


def run(args: argparse.Namespace) -> int:
    import json

    from forcegrasp.model.data.reader import load_training_samples, shard_files
    from forcegrasp.model.generator.train import (
        TrainConfig,
        print_progress,
        save_checkpoint,
        train_generator,
    )

    try:
        shards = shard_files(args.data)
    except FileNotFoundError as exc:
        print(exc)
        return 2
    if not shards:
        print(f"no .npz shards in {' '.join(map(str, args.data))}")
        return 2
    samples = load_training_samples(shards)
    cfg = TrainConfig(epochs=args.epochs, batch_size=args.batch_size, lr=args.lr, seed=args.seed)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    res = train_generator(
        samples, cfg, on_epoch=print_progress, save_every=args.save_every, save_path=args.out
    )
    save_checkpoint(args.out, res.model, res.bins)
    summary = {"samples": len(samples), "shards": len(shards), "final": res.history[-1]}
    print(json.dumps(summary, indent=2))
    return 0
