"""Training and checkpoints of the force-aware generator.

Paper / authors' configuration: Adam, lr 1e-3, 100 epochs; KL weight ramped over the first epoch;
force bins fitted on the training forces (mu, sigma of log F). A checkpoint is one ``torch.save``'d
dict: ``state_dict``, ``config`` (GeneratorConfig as a dict), ``bins`` (ForceBins.to_dict()).
"""

from __future__ import annotations

import dataclasses
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from forcegrasp.model.data.samples import LabelledSample
from forcegrasp.model.force_bins import ForceBins

from .losses import LossWeights, generator_loss, kl_weight
from .network import ForceAwareGenerator, GeneratorConfig
from .pointnet2 import PointNet2Config


@dataclass(frozen=True)
class TrainConfig:
    epochs: int = 100
    batch_size: int = 8
    lr: float = 1e-3
    seed: int = 0
    weights: LossWeights = LossWeights()


@dataclass
class TrainResult:
    model: ForceAwareGenerator
    bins: ForceBins
    history: list[dict[str, float]]  # one row per epoch: mean loss and terms


def _stack(samples: Sequence[LabelledSample], bins: ForceBins) -> dict[str, torch.Tensor]:
    t = {
        "points": torch.as_tensor(np.stack([s.points for s in samples]), dtype=torch.float32),
        "normals": torch.as_tensor(np.stack([s.normals for s in samples]), dtype=torch.float32),
        "contact": torch.as_tensor(np.stack([s.contact for s in samples]), dtype=torch.float32),
        "part": torch.as_tensor(np.stack([s.part for s in samples]), dtype=torch.long),
        "force": torch.as_tensor(np.stack([s.force for s in samples]), dtype=torch.float32),
        "weight": torch.as_tensor([s.weight for s in samples], dtype=torch.float32),
    }
    onehot = bins.encode(t["force"])
    assert isinstance(onehot, torch.Tensor)
    t["force_onehot"] = onehot.to(torch.float32)
    return t


def train_generator(
    samples: Sequence[LabelledSample],
    config: TrainConfig | None = None,
    model_config: GeneratorConfig | None = None,
    bins: ForceBins | None = None,
    on_epoch: Callable[[int, dict[str, float]], None] | None = None,
    save_every: int = 0,
    save_path: str | Path | None = None,
) -> TrainResult:
    """Train a generator on labelled samples (all with the same number of points N).

    ``bins`` default: fitted on the samples' forces. ``on_epoch(epoch, row)`` reports progress.
    ``save_every`` > 0 with ``save_path``: write a checkpoint every that many epochs, so a long run
    that is stopped keeps its progress.
    """
    cfg = config or TrainConfig()
    if not samples:
        raise ValueError("no training samples")
    torch.manual_seed(cfg.seed)
    rng = np.random.default_rng(cfg.seed)
    if bins is None:
        bins = ForceBins.fit(
            np.concatenate([s.force for s in samples]), np.concatenate([s.contact for s in samples])
        )
    model = ForceAwareGenerator(model_config)
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr)
    data = _stack(samples, bins)
    n = len(samples)
    steps_per_epoch = max(1, int(np.ceil(n / cfg.batch_size)))
    step = 0
    history: list[dict[str, float]] = []
    for epoch in range(cfg.epochs):
        order = rng.permutation(n)
        sums: dict[str, float] = {}
        for start in range(0, n, cfg.batch_size):
            idx = torch.as_tensor(order[start : start + cfg.batch_size])
            b = {k: v[idx] for k, v in data.items()}
            out = model(b["points"], b["normals"], b["contact"], b["part"], b["force_onehot"])
            loss, terms = generator_loss(
                out, bins, b["points"], b["normals"], b["contact"], b["part"], b["force"],
                b["weight"], kl_weight(step, steps_per_epoch, cfg.weights), cfg.weights,
            )  # fmt: skip
            opt.zero_grad()
            loss.backward()
            opt.step()
            step += 1
            for k, v in {"loss": float(loss.detach()), **terms}.items():
                sums[k] = sums.get(k, 0.0) + v
        row = {k: v / steps_per_epoch for k, v in sums.items()}
        history.append(row)
        if on_epoch is not None:
            on_epoch(epoch, row)
        if save_every > 0 and save_path is not None and (epoch + 1) % save_every == 0:
            save_checkpoint(save_path, model, bins)
    return TrainResult(model, bins, history)


def save_checkpoint(path: str | Path, model: ForceAwareGenerator, bins: ForceBins) -> None:
    torch.save(
        {
            "state_dict": model.state_dict(),
            "config": dataclasses.asdict(model.config),
            "bins": bins.to_dict(),
            "format": "forcegrasp-generator/1",
        },
        path,
    )


def load_checkpoint(path: str | Path) -> tuple[ForceAwareGenerator, ForceBins]:
    """Load a checkpoint written by ``save_checkpoint`` (weights only: no pickled code is run)."""
    ckpt: dict[str, Any] = torch.load(path, map_location="cpu", weights_only=True)
    if ckpt.get("format") != "forcegrasp-generator/1":
        raise ValueError(f"{path}: not a forcegrasp generator checkpoint")
    cfg = dict(ckpt["config"])
    pn = cfg.pop("pointnet")
    pointnet = PointNet2Config(sa1=tuple(pn["sa1"]), sa2=tuple(pn["sa2"]), out_dim=pn["out_dim"])
    model = ForceAwareGenerator(GeneratorConfig(**cfg, pointnet=pointnet))
    model.load_state_dict(ckpt["state_dict"])
    model.eval()
    return model, ForceBins.from_dict(ckpt["bins"])


def print_progress(epoch: int, row: dict[str, float]) -> None:
    terms = " ".join(f"{k}={v:.4g}" for k, v in row.items())
    print(f"epoch {epoch + 1}: {terms}", file=sys.stderr)
