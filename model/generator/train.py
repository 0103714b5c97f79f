"""Training and checkpoints of the force-aware generator.

Paper / authors' configuration: Adam, lr 1e-3, 100 epochs; KL weight ramped over the first epoch;
force bins fitted on the training forces (mu, sigma of log F). A checkpoint is one ``torch.save``'d
dict: ``state_dict``, ``config`` (GeneratorConfig as a dict), ``bins`` (ForceBins.to_dict()),
``mean_contact_force_n`` and ``data`` when written by a training run (``mean_contact_force``: the
paper's "average predictor" value; ``data``: sample counts and the held-out object names, so an
evaluation can find them again; both absent in older files) and, from a training run, ``train_state``
(epoch, optimiser, random states, history) so that ``train_generator(..., resume=True)`` continues
it; the best-validation checkpoint and ``export_checkpoint``'s copy for shipping hold a
``train_summary`` instead (the same without optimiser and random states). ``checkpoint_info``
reads the metadata without building the network. ``CONFIGS`` holds the
named recipes.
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
from forcegrasp.model.force_bins import BINS_THRESHOLD, ForceBins

from .losses import LossWeights, generator_loss, kl_weight
from .network import ForceAwareGenerator, GeneratorConfig
from .pointnet2 import Grouping, PointNet2Config


@dataclass(frozen=True)
class TrainConfig:
    """Optimisation settings. ``n_points``: train on the first ``n_points`` samples of each object
    (the samples are drawn i.i.d. by area, so the first n are an area-weighted sample of n); None
    keeps them all. ``cache_grouping``: compute PointNet++'s sampling and grouping once per
    object-rotation (``LabelledSample.geometry_key``) instead of at every step (same result).
    ``max_displacement_m``: train and validate only on the samples whose labelling displacement
    (``LabelledSample.displacement_m``, after 1 s for v2 records) is below this, metres: the grasps
    that held in the labelling scene (``held_samples``); None keeps them all (the paper's, whose
    GRAB grasps are human grasps that hold)."""

    epochs: int = 100
    batch_size: int = 8
    lr: float = 1e-3
    seed: int = 0
    weights: LossWeights = LossWeights()
    n_points: int | None = None
    cache_grouping: bool = True
    max_displacement_m: float | None = None


# Named recipes: (training settings, network). "paper": the authors' configuration (PROTOCOL.md).
# "cpu": for a 2-core machine: 1024 points, narrower layers and fewer centres, cross-entropy force
# loss (the trial runs' choice: it learned the bins where L1 on bin vectors barely moved, see
# tests/test_generator.py); batch 8 (the paper's) for twice the steps per epoch in a short run, and
# 0.25 free bits per latent dimension against the posterior collapse that the first runs on
# data/v2 showed within two epochs (``losses.kl_term``). Stability weight 0.02, not the paper's 2:
# in our units (newtons, 1 kg, per-point forces) the stability gradient on the contact map was
# 10-34 times the contact loss's on the steps where it is active; at weight 2 the network did not
# fit even 16 training samples (contact L1 0.35, the constant map's level; 0.20 at 0.02), and after
# 3 epochs on data/v2 its forces on the label contacts summed to about 35 times the labels' (per
# point error 1.44 N; the average predictor 0.076 N). At 0.02 the term is nearly inert (it sits at
# its ceiling, log(1 + g)), so it no longer makes the forces hold the object: a known limit. See
# benchmarks/results/generator_recipe_s3/report.md.
# "cpu-no-force": the "cpu" recipe without the force branch (the paper's ablation 1, ``no-force``).
# "cpu-anchors": the "cpu" recipe with the anchor decoder in place of the contact and part cVAEs
# (``anchors.AnchorStage``). "cpu-anchors-no-force": that recipe without the force branch, so that
# the ``no-force`` ablation shares the decoder of the shipped ``force-aware`` network.
_CPU_TRAIN = TrainConfig(
    epochs=40, batch_size=8, lr=1e-3, n_points=1024,
    weights=LossWeights(force_loss="ce", free_bits=0.25, stability=0.02),
)  # fmt: skip
_CPU_NET = GeneratorConfig(
    hidden=64, pointnet=PointNet2Config(sa1=(256, 0.2, 32), sa2=(64, 0.4, 32))
)
CONFIGS: dict[str, tuple[TrainConfig, GeneratorConfig]] = {
    "paper": (TrainConfig(), GeneratorConfig()),
    "cpu": (_CPU_TRAIN, _CPU_NET),
    "cpu-no-force": (_CPU_TRAIN, dataclasses.replace(_CPU_NET, force_branch=False)),
    "cpu-anchors": (_CPU_TRAIN, dataclasses.replace(_CPU_NET, contact_decoder="anchors")),
    "cpu-anchors-no-force": (
        _CPU_TRAIN,
        dataclasses.replace(_CPU_NET, contact_decoder="anchors", force_branch=False),
    ),
}


@dataclass
class TrainResult:
    model: ForceAwareGenerator
    bins: ForceBins
    history: list[
        dict[str, float]
    ]  # one row per epoch: mean loss and terms (val_* with validation)
    mean_contact_force_n: float = float("nan")  # ``mean_contact_force`` of the training samples


def held_samples(
    samples: Sequence[LabelledSample], max_displacement_m: float | None
) -> list[LabelledSample]:
    """The samples whose labelling displacement is below ``max_displacement_m`` (metres), in their
    order; all of them when it is None. ``ValueError`` when it is not positive."""
    if max_displacement_m is None:
        return list(samples)
    if not max_displacement_m > 0.0:
        raise ValueError(f"max_displacement_m must be > 0, got {max_displacement_m}")
    return [s for s in samples if s.displacement_m < max_displacement_m]


def mean_contact_force(
    samples: Sequence[LabelledSample], contact_threshold: float = BINS_THRESHOLD
) -> float:
    """The training mean contact force, newtons: the mean labelled force over every point of
    ``samples`` with labelled contact likelihood above ``contact_threshold`` (the protocol's 0.22,
    as for the force bins), zero-force points included. The paper's "average predictor" predicts
    this value everywhere; NaN when no point is in contact."""
    f = np.concatenate([np.asarray(s.force, dtype=np.float64).reshape(-1) for s in samples])
    c = np.concatenate([np.asarray(s.contact, dtype=np.float64).reshape(-1) for s in samples])
    sel = c > contact_threshold
    return float(f[sel].mean()) if sel.any() else float("nan")


def stack_samples(
    samples: Sequence[LabelledSample], bins: ForceBins, n_points: int | None = None
) -> dict[str, torch.Tensor]:
    """The first ``n_points`` (default: the fewest any sample has) of each sample as a batch:
    ``points, normals (B, N, 3)``, ``contact, force (B, N)``, ``part (B, N)`` long, ``weight (B,)``
    and ``force_onehot (B, N, S)`` (``bins.encode`` of the forces)."""
    n = n_points or min(len(s.points) for s in samples)
    if any(len(s.points) < n for s in samples):
        raise ValueError(f"every sample needs at least {n} points")
    t = {
        "points": torch.as_tensor(np.stack([s.points[:n] for s in samples]), dtype=torch.float32),
        "normals": torch.as_tensor(np.stack([s.normals[:n] for s in samples]), dtype=torch.float32),
        "contact": torch.as_tensor(np.stack([s.contact[:n] for s in samples]), dtype=torch.float32),
        "part": torch.as_tensor(np.stack([s.part[:n] for s in samples]), dtype=torch.long),
        "force": torch.as_tensor(np.stack([s.force[:n] for s in samples]), dtype=torch.float32),
        "weight": torch.as_tensor([s.weight for s in samples], dtype=torch.float32),
    }
    onehot = bins.encode(t["force"])
    assert isinstance(onehot, torch.Tensor)
    t["force_onehot"] = onehot.to(torch.float32)
    return t


class GroupingCache:
    """PointNet++ groupings per object-rotation: samples with the same ``geometry_key`` (same
    points) share one, computed on first use (``PointNet2.grouping``)."""

    def __init__(self, model: ForceAwareGenerator, points: torch.Tensor, keys: np.ndarray):
        self.model, self.points, self.keys = model, points, keys
        self._by_key: dict[int, Grouping] = {}

    def take(self, rows: torch.Tensor) -> Grouping:
        """The grouping of each sample of ``rows``."""
        ks = self.keys[rows.numpy()]
        missing = sorted({int(k) for k in ks} - set(self._by_key))
        if missing:
            first = {int(k): int(np.flatnonzero(self.keys == k)[0]) for k in missing}
            g = self.model.backbone.grouping(self.points[[first[k] for k in missing]])
            for j, k in enumerate(missing):
                self._by_key[k] = g.take(torch.tensor([j]))
        return Grouping.cat([self._by_key[int(k)] for k in ks])


def _keys(samples: Sequence[LabelledSample]) -> np.ndarray:
    from forcegrasp.model.data.reader import geometry_index

    return geometry_index(samples)


def _batch_loss(
    model: ForceAwareGenerator,
    bins: ForceBins,
    b: dict[str, torch.Tensor],
    grouping: Grouping | None,
    kl_w: float,
    weights: LossWeights,
) -> tuple[torch.Tensor, dict[str, float]]:
    out = model(b["points"], b["normals"], b["contact"], b["part"], b["force_onehot"], grouping)
    return generator_loss(
        out, bins, b["points"], b["normals"], b["contact"], b["part"], b["force"],
        b["weight"], kl_w, weights,
    )  # fmt: skip


def evaluate_loss(
    model: ForceAwareGenerator,
    bins: ForceBins,
    data: dict[str, torch.Tensor],
    cfg: TrainConfig,
    cache: GroupingCache | None = None,
) -> dict[str, float]:
    """Mean loss and terms over ``data`` (no gradient; the full KL weight; the cVAE draws from a
    fixed seed, so the number is the same every time for the same weights)."""
    n = int(data["points"].shape[0])
    sums: dict[str, float] = {}
    batches = 0
    with torch.random.fork_rng(devices=[]), torch.no_grad():
        torch.manual_seed(cfg.seed + 1)
        for start in range(0, n, cfg.batch_size):
            idx = torch.arange(start, min(n, start + cfg.batch_size))
            b = {k: v[idx] for k, v in data.items()}
            gr = cache.take(idx) if cache is not None else None
            loss, terms = _batch_loss(model, bins, b, gr, cfg.weights.kl_end, cfg.weights)
            for k, v in {"loss": float(loss), **terms}.items():
                sums[k] = sums.get(k, 0.0) + v
            batches += 1
    return {k: v / max(1, batches) for k, v in sums.items()}


def train_generator(
    samples: Sequence[LabelledSample],
    config: TrainConfig | None = None,
    model_config: GeneratorConfig | None = None,
    bins: ForceBins | None = None,
    on_epoch: Callable[[int, dict[str, float]], None] | None = None,
    save_every: int = 0,
    save_path: str | Path | None = None,
    val_samples: Sequence[LabelledSample] = (),
    csv_path: str | Path | None = None,
    resume: bool = False,
) -> TrainResult:
    """Train a generator on labelled samples.

    ``bins`` default: fitted on the samples' forces. ``on_epoch(epoch, row)`` reports progress.
    ``save_every`` > 0 with ``save_path``: write a checkpoint every that many epochs (with the
    optimiser and random states, so ``resume`` continues exactly where it stopped; the result is
    the same as an uninterrupted run). ``val_samples`` (e.g. ``reader.split_by_object``): their loss
    is computed after every epoch (``val_*`` columns), and the best one so far is also saved as
    ``<save_path stem>.best.pt``. ``csv_path``: one row per epoch appended (loss terms, seconds).
    """
    import time

    cfg = config or TrainConfig()
    if not samples:
        raise ValueError("no training samples")
    samples = held_samples(samples, cfg.max_displacement_m)
    val_samples = held_samples(val_samples, cfg.max_displacement_m)
    if not samples:
        raise ValueError(
            f"no training sample has a labelling displacement below {cfg.max_displacement_m} m"
        )
    torch.manual_seed(cfg.seed)
    rng = np.random.default_rng(cfg.seed)
    state: dict[str, Any] | None = None
    if resume:
        if save_path is None or not Path(save_path).exists():
            raise FileNotFoundError(f"nothing to resume: no checkpoint at {save_path}")
        ckpt = torch.load(save_path, map_location="cpu", weights_only=True)
        state = ckpt.get("train_state")
        if state is None:
            raise ValueError(f"{save_path} holds no training state (written by an older version)")
        bins = ForceBins.from_dict(ckpt["bins"])
        model = _model_from(ckpt)
        model.train()
    else:
        model = ForceAwareGenerator(model_config)
    if bins is None:
        bins = ForceBins.fit(
            np.concatenate([s.force for s in samples]), np.concatenate([s.contact for s in samples])
        )
    mean_f = mean_contact_force(samples)
    data_info = _data_info(samples, val_samples)
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr)
    data = stack_samples(samples, bins, cfg.n_points)
    cache = GroupingCache(model, data["points"], _keys(samples)) if cfg.cache_grouping else None
    val_data = stack_samples(val_samples, bins, cfg.n_points) if val_samples else None
    val_cache = (
        GroupingCache(model, val_data["points"], _keys(val_samples))
        if val_data is not None and cfg.cache_grouping
        else None
    )
    n = len(samples)
    steps_per_epoch = max(1, int(np.ceil(n / cfg.batch_size)))
    step, first_epoch = 0, 0
    history: list[dict[str, float]] = []
    best = float("inf")
    if state is not None:
        opt.load_state_dict(state["optimizer"])
        step, first_epoch = int(state["step"]), int(state["epoch"])
        history = [dict(r) for r in state["history"]]
        best = float(state.get("best_val", best))
        rng.bit_generator.state = state["numpy_rng"]
        torch.set_rng_state(state["torch_rng"])
    for epoch in range(first_epoch, cfg.epochs):
        t0 = time.perf_counter()
        order = rng.permutation(n)
        sums: dict[str, float] = {}
        for start in range(0, n, cfg.batch_size):
            idx = torch.as_tensor(order[start : start + cfg.batch_size])
            b = {k: v[idx] for k, v in data.items()}
            gr = cache.take(idx) if cache is not None else None
            kl_w = kl_weight(step, steps_per_epoch, cfg.weights)
            loss, terms = _batch_loss(model, bins, b, gr, kl_w, cfg.weights)
            opt.zero_grad()
            loss.backward()
            opt.step()
            step += 1
            for k, v in {"loss": float(loss.detach()), **terms}.items():
                sums[k] = sums.get(k, 0.0) + v
        row = {k: v / steps_per_epoch for k, v in sums.items()}
        if val_data is not None:
            row.update(
                {
                    f"val_{k}": v
                    for k, v in evaluate_loss(model, bins, val_data, cfg, val_cache).items()
                }
            )
        history.append(row)
        if on_epoch is not None:
            on_epoch(epoch, row)
        if csv_path is not None:  # the CSV also has the epoch's time (kept out of the history,
            # which is the same for the same seed)
            _append_csv(csv_path, epoch + 1, {**row, "seconds": time.perf_counter() - t0})
        if save_path is not None and val_data is not None and row["val_loss"] < best:
            best = row["val_loss"]
            save_checkpoint(
                _best_path(save_path), model, bins, mean_contact_force_n=mean_f, data=data_info,
                train_summary=_summary(_train_state(epoch + 1, step, opt, history, best, rng, cfg)),
            )  # fmt: skip
        if save_every > 0 and save_path is not None and (epoch + 1) % save_every == 0:
            now = _train_state(epoch + 1, step, opt, history, best, rng, cfg)
            save_checkpoint(
                save_path, model, bins, now, mean_contact_force_n=mean_f, data=data_info
            )
    if save_path is not None:  # the end: weights plus the state to go on with more epochs
        end = _train_state(max(first_epoch, cfg.epochs), step, opt, history, best, rng, cfg)
        save_checkpoint(save_path, model, bins, end, mean_contact_force_n=mean_f, data=data_info)
    return TrainResult(model, bins, history, mean_f)


def _data_info(train: Sequence[LabelledSample], val: Sequence[LabelledSample]) -> dict[str, Any]:
    """What a checkpoint records of its data: counts and the held-out (validation) objects."""
    return {
        "train_samples": len(train),
        "val_samples": len(val),
        "train_objects": len({s.object for s in train}),
        "val_objects": sorted({s.object for s in val}),
    }


def _train_state(
    epoch: int,
    step: int,
    opt: torch.optim.Optimizer,
    history: list[dict[str, float]],
    best: float,
    rng: np.random.Generator,
    cfg: TrainConfig,
) -> dict[str, Any]:
    """What ``resume`` needs to go on exactly as an uninterrupted run would."""
    return {
        "epoch": epoch,
        "step": step,
        "optimizer": opt.state_dict(),
        "history": history,
        "best_val": best,
        "numpy_rng": rng.bit_generator.state,
        "torch_rng": torch.get_rng_state(),
        "config": _jsonable(dataclasses.asdict(cfg)),
        "machine": machine_info(),
    }


_RESUME_ONLY = ("optimizer", "numpy_rng", "torch_rng", "step")


def _summary(train_state: dict[str, Any]) -> dict[str, Any]:
    """A training state without what only ``resume`` needs (optimiser moments, random states):
    epoch, history, best validation loss, recipe, machine."""
    return {k: v for k, v in train_state.items() if k not in _RESUME_ONLY}


def export_checkpoint(src: str | Path, dst: str | Path) -> None:
    """Copy checkpoint ``src`` to ``dst`` for shipping: the weights and every record about them
    (config, bins, mean force, data, epochs, history, machine), without the optimiser and random
    states (``dst`` cannot be resumed; it is a third of the size for Adam)."""
    import os

    ckpt: dict[str, Any] = torch.load(src, map_location="cpu", weights_only=True)
    if ckpt.get("format") != "forcegrasp-generator/1":
        raise ValueError(f"{src}: not a forcegrasp generator checkpoint")
    state = ckpt.pop("train_state", None)
    if state is not None:
        ckpt["train_summary"] = _summary(state)
    p = Path(dst)
    tmp = p.with_name(f".{p.name}.tmp")
    torch.save(ckpt, tmp)
    os.replace(tmp, p)


def machine_info() -> dict[str, Any]:
    """The machine a checkpoint is written on (for its model card): platform, processor, cores,
    torch threads, Python and torch versions."""
    import os
    import platform

    return {
        "platform": platform.platform(),
        "processor": platform.processor() or platform.machine(),
        "cpu_count": os.cpu_count(),
        "torch_threads": torch.get_num_threads(),
        "python": platform.python_version(),
        "torch": str(torch.__version__),
    }


def _best_path(path: str | Path) -> Path:
    p = Path(path)
    return p.with_name(f"{p.stem}.best{p.suffix or '.pt'}")


def _jsonable(d: Any) -> Any:
    if isinstance(d, dict):
        return {str(k): _jsonable(v) for k, v in d.items()}
    if isinstance(d, list | tuple):
        return [_jsonable(v) for v in d]
    return d


def _append_csv(path: str | Path, epoch: int, row: dict[str, float]) -> None:
    """One line per epoch; the header (``epoch`` then the row's keys) when the file is new."""
    import csv

    p = Path(path)
    new = not p.exists() or p.stat().st_size == 0
    cols = ["epoch", *row.keys()]
    with open(p, "a", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        if new:
            w.writerow(cols)
        w.writerow([epoch, *(f"{v:.6g}" for v in row.values())])


def save_checkpoint(
    path: str | Path,
    model: ForceAwareGenerator,
    bins: ForceBins,
    train_state: dict[str, Any] | None = None,
    mean_contact_force_n: float | None = None,
    data: dict[str, Any] | None = None,
    train_summary: dict[str, Any] | None = None,
) -> None:
    """Write the checkpoint atomically (a temporary file, then a rename): a kill while saving
    leaves the previous checkpoint whole. ``train_state``: what ``resume`` needs;
    ``train_summary``: the same without the optimiser and random states (the best checkpoint's).
    ``mean_contact_force_n``: the training mean contact force (``mean_contact_force``), newtons.
    ``data``: counts and held-out objects of the training data (``train_generator`` writes it)."""
    import os

    ckpt: dict[str, Any] = {
        "state_dict": model.state_dict(),
        "config": dataclasses.asdict(model.config),
        "bins": bins.to_dict(),
        "format": "forcegrasp-generator/1",
    }
    if mean_contact_force_n is not None and np.isfinite(mean_contact_force_n):
        ckpt["mean_contact_force_n"] = float(mean_contact_force_n)
    if data is not None:
        ckpt["data"] = data
    if train_state is not None:
        ckpt["train_state"] = train_state
    elif train_summary is not None:
        ckpt["train_summary"] = train_summary
    p = Path(path)
    tmp = p.with_name(f".{p.name}.tmp")
    torch.save(ckpt, tmp)
    os.replace(tmp, p)


def load_checkpoint(path: str | Path) -> tuple[ForceAwareGenerator, ForceBins]:
    """Load a checkpoint written by ``save_checkpoint`` (weights only: no pickled code is run)."""
    ckpt: dict[str, Any] = torch.load(path, map_location="cpu", weights_only=True)
    if ckpt.get("format") != "forcegrasp-generator/1":
        raise ValueError(f"{path}: not a forcegrasp generator checkpoint")
    model = _model_from(ckpt)
    model.eval()
    return model, ForceBins.from_dict(ckpt["bins"])


@dataclass(frozen=True)
class CheckpointInfo:
    """What a checkpoint says about itself (no network is built).

    Attributes:
        config: the GeneratorConfig fields as a dict (``force_branch`` filled in as True for files
            written before it existed).
        bins: ``ForceBins.to_dict()``.
        mean_contact_force_n: the training mean contact force, newtons; None in older files.
        epochs: epochs trained (None without a training state or summary).
        history: one row per epoch (``train_generator``'s) up to ``epochs``, empty without one.
        train_config: the TrainConfig as a dict, or None.
        data: ``train_samples``, ``val_samples``, ``train_objects`` (counts) and ``val_objects``
            (the held-out object names) of the training run; None in older files.
        machine: ``machine_info()`` of the machine that wrote the training state, or None.
    """

    config: dict[str, Any]
    bins: dict[str, Any]
    mean_contact_force_n: float | None
    epochs: int | None
    history: list[dict[str, float]]
    train_config: dict[str, Any] | None
    data: dict[str, Any] | None = None
    machine: dict[str, Any] | None = None

    @property
    def force_branch(self) -> bool:
        return bool(self.config.get("force_branch", True))


def checkpoint_info(path: str | Path) -> CheckpointInfo:
    """Read a checkpoint's metadata (weights only: no pickled code is run)."""
    ckpt: dict[str, Any] = torch.load(path, map_location="cpu", weights_only=True)
    if ckpt.get("format") != "forcegrasp-generator/1":
        raise ValueError(f"{path}: not a forcegrasp generator checkpoint")
    state = ckpt.get("train_state") or ckpt.get("train_summary") or {}
    mean = ckpt.get("mean_contact_force_n")
    return CheckpointInfo(
        config={"force_branch": True, **dict(ckpt["config"])},
        bins=dict(ckpt["bins"]),
        mean_contact_force_n=None if mean is None else float(mean),
        epochs=int(state["epoch"]) if "epoch" in state else None,
        history=[dict(r) for r in state.get("history", [])],
        train_config=state.get("config"),
        data=ckpt.get("data"),
        machine=state.get("machine"),
    )


def _model_from(ckpt: dict[str, Any]) -> ForceAwareGenerator:
    cfg = dict(ckpt["config"])
    pn = cfg.pop("pointnet")
    pointnet = PointNet2Config(sa1=tuple(pn["sa1"]), sa2=tuple(pn["sa2"]), out_dim=pn["out_dim"])
    model = ForceAwareGenerator(GeneratorConfig(**cfg, pointnet=pointnet))
    model.load_state_dict(ckpt["state_dict"])
    return model


def print_progress(epoch: int, row: dict[str, float]) -> None:
    terms = " ".join(f"{k}={v:.4g}" for k, v in row.items())
    print(f"epoch {epoch + 1}: {terms}", file=sys.stderr)
